"""File formats, a `load_*` / `save_*` pair each, written atomically (the bottom layer).

    meshes.py            mesh files (units check, repairs)
    pointclouds.py       point clouds (PLY) and a scan's pose file
    bop.py               BOP datasets
    views_csv.py         views.csv, the planner's ranked views (`ViewRecord`)
    robot_poses.py       the robot poses CSV (image or scan, X_BE), of calibration and reconstruction
    calibration_file.py  the hand-eye calibration's result (X_ES)
    typed_yaml.py        typed YAML loading, errors naming the file and the field
    atomic.py            atomic writes of files and folders
"""
