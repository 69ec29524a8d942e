# The real cell behind lmo_cat_clamp_left.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 3.6 mm along x, -2.4 mm along y and 2.3 deg about z (nominal: {translation: [0.2880, 0.4020, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 91.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.2916, 0.3996, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 93.30]}}
obstacles: []
seed: 1
