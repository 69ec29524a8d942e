# Suite scene valve_shelf_high: valve_body in a shelf, placement high, 1 occluder(s), seed 110.
# Fixture parameters: clearance 0.023, board_gap 0.051, second_board 1.
# Made by `python -m bestview_drake.suite scenes/suite` from suite.yaml: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/valve_shelf_high_assembly.obj
  collision_file: meshes/valve_shelf_high_assembly_collision.obj   # 8 convex pieces
  units: m
  X_WA: {translation: [0.5010, -0.0590, 0.2500], rotation: !Rpy {deg: [0.0, 0.0, -26.00]}}
part:
  file: meshes/part_valve_body.obj
  units: m
  X_WP: {translation: [0.5010, -0.0590, 0.2705], rotation: !Rpy {deg: [0.0, 0.0, 129.00]}}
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
