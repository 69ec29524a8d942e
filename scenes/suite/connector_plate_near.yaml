# Suite scene connector_plate_near: pin_connector in a bolted_plate, placement near, 0 occluder(s), seed 118.
# Fixture parameters: clearance 0.029, upright_height 1.822, side 1, bolts 4, cover_depth 0.659.
# Made by `python -m bestview_drake.suite scenes/suite` from suite.yaml: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/connector_plate_near_assembly.obj
  collision_file: meshes/connector_plate_near_assembly_collision.obj   # 14 convex pieces
  units: m
  X_WA: {translation: [0.3610, 0.0070, 0.0000], rotation: !Rpy {deg: [0.0, 0.0, 25.00]}}
part:
  file: meshes/part_pin_connector.obj
  units: m
  X_WP: {translation: [0.3610, 0.0070, 0.0205], rotation: !Rpy {deg: [0.0, 0.0, 180.00]}}
view_sphere:
  radius: 0.5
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
