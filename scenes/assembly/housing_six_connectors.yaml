# Assembly housing_six_connectors: a housing with four connectors on top, one on its front face and one on its end (6 parts).
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/housing_six_connectors_fixture.obj
  collision_file: meshes/housing_six_connectors_fixture_collision.obj   # 1 convex pieces
  units: m
  X_WA: {translation: [0.5000, 0.0000, 0.0000]}
parts:
  - {name: conn_1, file: meshes/pin_connector.obj, X_WP: {translation: [0.4250, -0.0300, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: conn_2, file: meshes/pin_connector.obj, X_WP: {translation: [0.5000, 0.0300, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 90.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: conn_3, file: meshes/pin_connector.obj, X_WP: {translation: [0.5750, -0.0300, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 180.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: conn_4, file: meshes/pin_connector.obj, X_WP: {translation: [0.5750, 0.0330, 0.0600], rotation: !Rpy {deg: [0.00, 0.00, 270.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: conn_front, file: meshes/pin_connector.obj, X_WP: {translation: [0.4600, -0.0600, 0.0300], rotation: !Rpy {deg: [90.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: conn_end, file: meshes/pin_connector.obj, X_WP: {translation: [0.3800, 0.0000, 0.0300], rotation: !Rpy {deg: [0.00, -90.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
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
