# The real cell behind bottle_shelf_right.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 4.9 mm along x, 2.3 mm along y and -2.1 deg about z (nominal: {translation: [0.2990, -0.3900, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 141.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3039, -0.3877, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 138.90]}}
obstacles: []
seed: 1
