# The real cell behind demo_plate_low.yaml, for `bestview inspect --truth`: the part is mis-mounted by
# 2.5 mm along x, -2.2 mm along y and -2.8 deg about z (nominal: {translation: [0.5050, 0.0330, -0.2295], rotation: !Rpy {deg: [0.0, 0.0, -157.00]}}).
# Made by `python -m bestview_drake.suite scenes/suite`: regenerate, do not edit.
part_present: true
part_X_WP: {translation: [0.5075, 0.0308, -0.2295], rotation: !Rpy {deg: [0.0, 0.0, -159.80]}}
obstacles:   # a box the CAD does not know, above the cell's open side
  - name: unknown_box
    box: [0.101, 0.063, 0.076]
    X_WO: {translation: [0.547, -0.068, 0.158]}
    color: [0.85, 0.2, 0.2, 1.0]
seed: 1
