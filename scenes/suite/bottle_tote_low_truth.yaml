# The real cell behind bottle_tote_low.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 2.5 mm along x, -5.0 mm along y and -2.2 deg about z (nominal: {translation: [0.4860, 0.0300, -0.2295], rotation: !Rpy {deg: [0.0, 0.0, 85.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.4885, 0.0250, -0.2295], rotation: !Rpy {deg: [0.0, 0.0, 82.80]}}
obstacles: []
seed: 1
