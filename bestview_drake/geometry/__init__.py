"""Geometry: pure functions of poses, directions, voxels and normals (the bottom layer, beside io/).

    poses.py       (4, 4) poses: inverse, apply, rotation angle and pose error (m, deg), angle-axis,
                   [x, y, z, qx, qy, qz, qw] <-> (4, 4)
    transforms.py  Drake's side of the same: RigidTransform <-> [x, y, z, qx, qy, qz, qw], the
                   schema Transform (YAML) of a pose or of xyz + roll-pitch-yaw
    viewpoints.py  the view sphere: (phi, theta) -> direction e_r and sensor pose X_WS (eq. 4.3-4.6)
    voxels.py      a voxel set covered by few axis-aligned boxes
    normals.py     PCA normals of a cloud, turned towards the sensors
    overlap.py     parts of an assembly that share volume in the CAD (touching ones do not)
"""
