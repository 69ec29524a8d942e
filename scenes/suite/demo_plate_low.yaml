# Suite scene demo_plate_low: demo_part in a bolted_plate, placement low, 1 occluder(s), seed 106.
# Fixture parameters: clearance 0.016, upright_height 1.698, side 1, bolts 5, cover_depth 0.789.
# Made by `python -m bestview_drake.suite scenes/suite` from suite.yaml: regenerate, do not edit.
# Lengths in metres, angles in degrees.
scene:
  file: meshes/demo_plate_low_assembly.obj
  collision_file: meshes/demo_plate_low_assembly_collision.obj   # 16 convex pieces
  units: m
  X_WA: {translation: [0.5050, 0.0330, -0.2500], rotation: !Rpy {deg: [0.0, 0.0, 29.00]}}
part:
  file: meshes/part_demo_part.obj
  units: m
  X_WP: {translation: [0.5050, 0.0330, -0.2295], rotation: !Rpy {deg: [0.0, 0.0, -157.00]}}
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
