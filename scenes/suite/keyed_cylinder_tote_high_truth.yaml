# The real cell behind keyed_cylinder_tote_high.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 5.0 mm along x, 4.4 mm along y and 2.4 deg about z (nominal: {translation: [0.5000, -0.0670, 0.2705], rotation: !Rpy {deg: [0.0, 0.0, 48.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.5050, -0.0626, 0.2705], rotation: !Rpy {deg: [0.0, 0.0, 50.40]}}
obstacles: []
seed: 1
