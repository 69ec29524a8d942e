# The real cell behind scenes/demo.yaml, for `bestview inspect --truth` (the digital twin stands in
# for the hardware): what the CAD does not know. Lengths in metres, angles in degrees.
#
# The part is mis-mounted: 3 mm along x and -4 mm along y off its nominal position (5 mm) and
# turned 3 deg further about z (nominal: [0.50, 0.02, 0.0205], yaw 30 deg), so the inspection
# must fail it.
part_present: true
part_X_WP:
  translation: [0.503, 0.016, 0.0205]
  rotation: !Rpy {deg: [0.0, 0.0, 33.0]}
# A box the CAD does not contain (a cable tray, say) hangs above the front right of the cell,
# across the straight joint-space path from the home configuration to the best view (phi 55,
# theta -116 deg). The OctoMap built along the default scan trajectory sees it, and the motion
# planner goes around it.
obstacles:
  - name: cable_tray
    box: [0.10, 0.10, 0.10]
    X_WO: {translation: [0.38, -0.20, 0.47]}
    color: [0.85, 0.20, 0.20, 1.0]
seed: 1
