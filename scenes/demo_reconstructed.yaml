# The demo cell with its scene reconstructed from five noisy scans of the twin instead of the CAD
# (thesis sections 5.3 and 6.7). The cloud was made by
#
#   bestview reconstruct scenes/demo.yaml --truth scenes/demo_truth.yaml --auto --scans 5 --voxel 0.003 --out out/recon_demo
#   cp out/recon_demo/scene.ply scenes/recon/demo_scene.ply
#
# (the spherical path at phi 45 deg, radius 0.45 m around the part; the part's nominal region cut
# out: the station adds the part at X_WP). The station renders the cloud as a trimmed screened
# Poisson mesh and collides with its occupied 1 cm voxels merged into boxes (see
# bestview_drake/reconstruction/meshing.py); both are cached by the cloud's content.
# Everything else is scenes/demo.yaml's. Lengths in metres, angles in degrees.
scene:
  file: recon/demo_scene.ply              # points and normals in the robot base frame
  collision_file: recon/demo_scene.ply    # a cloud as collision_file: its voxel boxes
  units: m
  X_WA: {translation: [0.0, 0.0, 0.0]}    # the cloud is in the robot base: X_WA = X_WB
part:
  file: meshes/demo_part.obj
  units: m
  X_WP:
    translation: [0.50, 0.02, 0.0205]
    rotation: !Rpy {deg: [0.0, 0.0, 30.0]}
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
