# The real cell behind demo_clamp_center.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -4.4 mm along x, 4.3 mm along y and 2.7 deg about z (nominal: {translation: [0.5190, 0.0000, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -157.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.5146, 0.0043, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -154.30]}}
obstacles:   # a box the CAD does not know, above the cell's open side
  - name: unknown_box
    box: [0.106, 0.071, 0.062]
    X_WO: {translation: [0.467, -0.140, 0.443]}
    color: [0.85, 0.2, 0.2, 1.0]
seed: 1
