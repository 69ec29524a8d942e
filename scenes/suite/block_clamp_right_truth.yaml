# The real cell behind block_clamp_right.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.1 mm along x, -3.9 mm along y and 3.1 deg about z (nominal: {translation: [0.3040, -0.4160, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -6.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3009, -0.4199, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -2.90]}}
obstacles: []
seed: 1
