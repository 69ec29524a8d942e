"""The station: one Drake Diagram of the robot, the camera and the cell (`builder.make_station`).

    builder.py         the one builder (plant, scene graph, camera, D400 effects)
    assets.py          the meshes' files a station loads, prepared once per command
    panda.py           the Panda from example-robot-data, converted for Drake
    robot_geometry.py  the robot's bodies and proximity geometries (arm, flange, camera)
    drake_meshes.py    scene and part meshes as OBJ files Drake reads, cached
    cloud_meshes.py    a point-cloud scene as a render mesh (Poisson) and collision boxes
    convex_pieces.py   collision meshes as convex pieces
"""
