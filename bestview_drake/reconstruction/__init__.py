"""Scene reconstruction from scans (thesis section 5.3), and point-cloud scenes.

    acquisition.py  the scan poses (manual list or spherical path, each checked for reachability)
                    and the scans, taken on the digital twin; the robot's reported poses
    scans_io.py     recorded scans: a folder of sensor-frame PLY files and a poses CSV
    merging.py      scans to the robot frame (X_BE X_ES), merged, voxel-averaged, outliers
                    removed, normals estimated; optional ICP between scans
    meshing.py      a cloud as a renderable mesh (screened Poisson, trimmed) and as collision boxes
    evaluation.py   the reconstruction error against a known surface
    workflow.py     `bestview reconstruct`: the whole thing, with its output files
    config.py       the typed settings (scenario key `reconstruction`)

This package's __init__ imports nothing: the scenario's config module imports config.py.
"""
