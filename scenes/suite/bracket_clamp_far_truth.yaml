# The real cell behind bracket_clamp_far.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.5 mm along x, -4.4 mm along y and -3.2 deg about z (nominal: {translation: [0.6530, 0.0010, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -4.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.6495, -0.0034, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -7.20]}}
obstacles: []
seed: 1
