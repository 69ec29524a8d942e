# The real cell behind valve_shelf_high.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 3.9 mm along x, 3.9 mm along y and -3.4 deg about z (nominal: {translation: [0.5010, -0.0590, 0.2705], rotation: !Rpy {deg: [0.0, 0.0, 129.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.5049, -0.0551, 0.2705], rotation: !Rpy {deg: [0.0, 0.0, 125.60]}}
obstacles: []
seed: 1
