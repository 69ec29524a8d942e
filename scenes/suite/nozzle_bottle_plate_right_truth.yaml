# The real cell behind nozzle_bottle_plate_right.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 2.7 mm along x, 2.5 mm along y and 2.9 deg about z (nominal: {translation: [0.2850, -0.3950, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -81.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.2877, -0.3925, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -78.10]}}
obstacles: []
seed: 1
