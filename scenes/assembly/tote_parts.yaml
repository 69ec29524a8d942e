# Assembly tote_parts: twelve library parts on the floor of a tote with 70 mm walls (12 parts).
# Made by `python -m bestview_drake.suite.assemblies scenes/assembly`: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/tote_parts_fixture.obj
  collision_file: meshes/tote_parts_fixture_collision.obj   # 5 convex pieces
  units: m
  X_WA: {translation: [0.5000, 0.0000, 0.0000]}
parts:
  - {name: keyed_flange, file: meshes/keyed_flange.obj, X_WP: {translation: [0.3575, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 15.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: plate, file: meshes/demo_part.obj, X_WP: {translation: [0.4525, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: valve, file: meshes/valve_body.obj, X_WP: {translation: [0.5475, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 90.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: bracket, file: meshes/angle_bracket.obj, X_WP: {translation: [0.6425, -0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 180.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: bottle_tab, file: meshes/tabbed_bottle.obj, X_WP: {translation: [0.3575, 0.0000, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: connector_a, file: meshes/pin_connector.obj, X_WP: {translation: [0.4525, 0.0000, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: bottle_nozzle, file: meshes/nozzle_bottle.obj, X_WP: {translation: [0.5475, 0.0000, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 45.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: block, file: meshes/chamfered_block.obj, X_WP: {translation: [0.6425, 0.0000, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 90.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: cylinder, file: meshes/keyed_cylinder.obj, X_WP: {translation: [0.3575, 0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 30.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: oval, file: meshes/tabbed_oval.obj, X_WP: {translation: [0.4525, 0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 0.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 4.0}}
  - {name: connector_b, file: meshes/pin_connector.obj, X_WP: {translation: [0.5475, 0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 90.00]}},
     tolerance: {translation_mm: 2.0, rotation_deg: 6.0}}
  - {name: bolt, file: meshes/tab_bolt.obj, X_WP: {translation: [0.6425, 0.0930, 0.0060], rotation: !Rpy {deg: [0.00, 0.00, 60.00]}},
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
