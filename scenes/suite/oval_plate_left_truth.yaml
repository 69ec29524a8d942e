# The real cell behind oval_plate_left.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -2.9 mm along x, 3.0 mm along y and -3.9 deg about z (nominal: {translation: [0.3040, 0.3920, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -146.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3011, 0.3950, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -149.90]}}
obstacles: []
seed: 1
