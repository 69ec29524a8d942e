# The real cell behind connector_plate_near.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.3 mm along x, -2.2 mm along y and 3.4 deg about z (nominal: {translation: [0.3610, 0.0070, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 180.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3577, 0.0048, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -176.60]}}
obstacles: []
seed: 1
