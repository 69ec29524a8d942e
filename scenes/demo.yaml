# The demo cell: a bracket assembly 0.5 m in front of the Panda with a flanged boss part mounted
# inside it, hidden from many directions (thesis section 6.2). Made by bestview_drake/demo_scene.py.
# Lengths in metres, angles in degrees. Every key is optional except the mesh files.
scene:
  file: meshes/demo_assembly.obj
  collision_file: meshes/demo_assembly_collision.obj   # convex pieces for collision queries
  units: m
  X_WA: {translation: [0.50, 0.0, 0.0]}
part:
  file: meshes/demo_part.obj
  units: m
  # X_WA * X_AP_NOMINAL of demo_scene.py: on the base plate, turned 30 deg about z.
  X_WP:
    translation: [0.50, 0.02, 0.0205]
    rotation: !Rpy {deg: [0.0, 0.0, 30.0]}
view_sphere:          # table 6.1; the centre defaults to the part's bounding-box centre
  radius: 0.5
  phi_deg: [5.0, 90.0]
  theta_deg: [-150.0, 150.0]
sensor:
  preset: D415        # table 2.1
  X_ES: {translation: [-0.02, 0.0, 0.05285]}   # equation 4.5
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
