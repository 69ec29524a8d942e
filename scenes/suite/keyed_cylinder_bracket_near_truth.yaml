# The real cell behind keyed_cylinder_bracket_near.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -4.7 mm along x, 3.2 mm along y and 3.3 deg about z (nominal: {translation: [0.3870, -0.0010, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 122.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3823, 0.0022, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 125.30]}}
obstacles: []
seed: 1
