# The real cell behind flange_plate_center.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -2.5 mm along x, 4.6 mm along y and -2.0 deg about z (nominal: {translation: [0.4920, 0.0080, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 128.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.4895, 0.0126, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 126.00]}}
obstacles: []
seed: 1
