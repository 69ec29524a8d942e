# The real cell behind lmo_duck_plate_center.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.7 mm along x, -2.4 mm along y and -2.4 deg about z (nominal: {translation: [0.4810, 0.0030, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 135.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.4773, 0.0006, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 132.60]}}
obstacles: []
seed: 1
