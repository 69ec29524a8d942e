# The real tote_parts, mounted wrong: keyed_flange shifted 4 mm along x; plate missing; valve turned 20 deg about its axis.
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
parts:
  - {name: keyed_flange, X_WP: {translation: [0.3615, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 15.00]}}}
  - {name: plate, present: false}
  - {name: valve, X_WP: {translation: [0.5475, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 110.00]}}}
seed: 1
