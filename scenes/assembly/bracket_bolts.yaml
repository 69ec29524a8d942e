# Assembly bracket_bolts: a bracket plate with a rib and four tab-washer bolts (4 parts).
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/bracket_bolts_fixture.obj
  collision_file: meshes/bracket_bolts_fixture_collision.obj   # 2 convex pieces
  units: m
  X_WA: {translation: [0.5000, 0.0000, 0.0000]}
parts:
  - {name: bolt_1, file: meshes/tab_bolt.obj, X_WP: {translation: [0.4350, -0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 20.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 8.0}}
  - {name: bolt_2, file: meshes/tab_bolt.obj, X_WP: {translation: [0.5650, -0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 110.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 8.0}}
  - {name: bolt_3, file: meshes/tab_bolt.obj, X_WP: {translation: [0.5650, 0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 200.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 8.0}}
  - {name: bolt_4, file: meshes/tab_bolt.obj, X_WP: {translation: [0.4350, 0.0350, 0.0100], rotation: !Rpy {deg: [0.00, 0.00, 290.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 8.0}}
view_sphere:          # closer than the demo's 0.5 m: the parts are small
  radius: 0.4
  phi_deg: [5.0, 90.0]
  theta_deg: [-150.0, 150.0]
sensor:
  preset: D415
  X_ES: {translation: [-0.02, 0.0, 0.05285]}
  noise: {enabled: true, sigma_disparity_px: 0.08}
robot:
  X_WB: {translation: [0.0, 0.0, 0.0]}
  q_home: [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398]
reachability:
  position_tolerance_m: 0.001
  orientation_tolerance_deg: 0.5
  min_distance_m: 0.01
  restarts: 3
seed: 0
