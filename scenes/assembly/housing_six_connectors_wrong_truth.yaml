# The real housing_six_connectors, mounted wrong: conn_1 shifted 4 mm along x; conn_2 missing; conn_3 turned 20 deg about its axis.
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
parts:
  - {name: conn_1, X_WP: {translation: [0.4290, -0.0300, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}}}
  - {name: conn_2, present: false}
  - {name: conn_3, X_WP: {translation: [0.5750, -0.0300, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, -160.00]}}}
seed: 1
