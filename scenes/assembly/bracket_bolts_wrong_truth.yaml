# The real bracket_bolts, mounted wrong: bolt_1 shifted 4 mm along x; bolt_2 missing; bolt_3 turned 20 deg about its axis.
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
parts:
  - {name: bolt_1, X_WP: {translation: [0.4390, -0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 20.00]}}}
  - {name: bolt_2, present: false}
  - {name: bolt_3, X_WP: {translation: [0.5650, 0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, -140.00]}}}
seed: 1
