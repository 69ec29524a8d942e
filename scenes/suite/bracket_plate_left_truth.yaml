# The real cell behind bracket_plate_left.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 3.2 mm along x, 4.8 mm along y and -3.2 deg about z (nominal: {translation: [0.2940, 0.4090, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -172.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.2972, 0.4138, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -175.20]}}
obstacles: []
seed: 1
