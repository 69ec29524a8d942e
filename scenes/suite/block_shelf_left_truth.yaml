# The real cell behind block_shelf_left.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# -3.7 mm along x, 2.7 mm along y and -2.7 deg about z (nominal: {translation: [0.3070, 0.3990, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -136.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.3033, 0.4017, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, -138.70]}}
obstacles:   # a box the CAD does not know, above the cell's open side
  - name: unknown_box
    box: [0.092, 0.115, 0.120]
    X_WO: {translation: [0.346, 0.290, 0.434]}
    color: [0.85, 0.2, 0.2, 1.0]
seed: 1
