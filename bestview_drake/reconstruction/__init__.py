"""Scene reconstruction from scans (thesis section 5.3).

    acquisition.py  the scan poses (manual list or spherical path, each checked for reachability)
                    and the scans, taken on the digital twin; the robot's reported poses
    scans_io.py     recorded scans: a folder of sensor-frame PLY files and a poses CSV
    merging.py      scans to the robot frame (X_BE X_ES), merged, voxel-averaged, outliers
                    removed, normals estimated; optional ICP between scans
    meshing.py      (moved: a cloud scene as a renderable mesh and as collision boxes is
                    `station.cloud_meshes`, which the station reads it with)
    evaluation.py   the reconstruction error against a known surface
    workflow.py     `bestview reconstruct`: the whole thing, with its output files
    config.py       the typed settings (scenario key `reconstruction`)

This package's __init__ imports nothing: the scenario's config module imports config.py.
"""
