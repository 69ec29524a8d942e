# The real cell behind valve_tote_near.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.2 mm along x, 4.5 mm along y and -3.1 deg about z (nominal: {translation: [0.3750, 0.0100, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 133.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3718, 0.0145, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 129.90]}}
obstacles: []
seed: 1
