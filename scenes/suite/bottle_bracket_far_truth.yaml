# The real cell behind bottle_bracket_far.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.6 mm along x, -5.0 mm along y and 3.3 deg about z (nominal: {translation: [0.6480, -0.0140, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -36.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.6444, -0.0190, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -32.70]}}
obstacles:   # a box the CAD does not know, above the cell's open side
  - name: unknown_box
    box: [0.106, 0.108, 0.118]
    X_WO: {translation: [0.505, -0.036, 0.498]}
    color: [0.85, 0.2, 0.2, 1.0]
seed: 1
