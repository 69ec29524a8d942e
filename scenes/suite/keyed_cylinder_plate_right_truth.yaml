# The real cell behind keyed_cylinder_plate_right.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -2.1 mm along x, -3.5 mm along y and 2.6 deg about z (nominal: {translation: [0.3200, -0.4000, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 42.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3179, -0.4035, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 44.60]}}
obstacles: []
seed: 1
