# The real housing_connectors, mounted wrong: conn_top_a shifted 4 mm along x; conn_top_b missing; conn_front turned 20 deg about its axis.
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
parts:
  - {name: conn_top_a, X_WP: {translation: [0.4590, 0.0000, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}}}
  - {name: conn_top_b, present: false}
  - {name: conn_front, X_WP: {translation: [0.5000, -0.0500, 0.0300], rotation: !Rpy {deg: [90.00, -20.00, 0.00]}}}
seed: 1
