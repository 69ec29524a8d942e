# The scene suite (issue 11): `python -m bestview_drake.suite scenes/suite` writes every scene below
# (meshes/, <name>.yaml, <name>_truth.yaml) from its seed; see bestview_drake/suite/generate.py.
# Parts: bestview_drake/suite/parts.py; fixture kinds and their parameters: fixtures.py.
#
# Placements: A's origin in the world (the Panda's base), metres, and the azimuth range of the
# fixture's open side, degrees (world, from +x towards +y). Every placement keeps the part where
# some views on the 0.5 m sphere are reachable (bench/suite/check.py counts them).
placements:
  center: {position: [0.50, 0.00, 0.00], jitter: 0.02, opening_deg: [-120.0, -60.0]}
  near:   {position: [0.38, 0.00, 0.00], jitter: 0.02, opening_deg: [-130.0, -60.0]}
  far:    {position: [0.66, 0.00, 0.00], jitter: 0.02, opening_deg: [-155.0, -130.0]}
  left:   {position: [0.30, 0.40, 0.00], jitter: 0.02, opening_deg: [-140.0, -100.0]}
  right:  {position: [0.30, -0.40, 0.00], jitter: 0.02, opening_deg: [100.0, 140.0]}
  low:    {position: [0.50, 0.05, -0.25], jitter: 0.02, opening_deg: [-120.0, -60.0]}
  high:   {position: [0.50, -0.05, 0.25], jitter: 0.02, opening_deg: [-120.0, -60.0]}
scenes:
  - {name: keyed_cylinder_bracket_near, seed: 101, part: keyed_cylinder, fixture: u_bracket, placement: near, occluders: 1}
  - {name: block_shelf_left, seed: 102, part: chamfered_block, fixture: shelf, placement: left, occluders: 0, obstacle: true}
  - {name: bottle_shelf_right, seed: 103, part: tabbed_bottle, fixture: shelf, placement: right, occluders: 1}
  - {name: valve_tote_near, seed: 104, part: valve_body, fixture: tote, placement: near, occluders: 0}
  - {name: bracket_clamp_far, seed: 105, part: angle_bracket, fixture: clamp, placement: far, occluders: 1}
  - {name: demo_plate_low, seed: 106, part: demo_part, fixture: bolted_plate, placement: low, occluders: 1, obstacle: true}
  - {name: keyed_cylinder_tote_high, seed: 107, part: keyed_cylinder, fixture: tote, placement: high, occluders: 0}
  - {name: block_clamp_right, seed: 108, part: chamfered_block, fixture: clamp, placement: right, occluders: 2}
  - {name: bottle_bracket_far, seed: 109, part: tabbed_bottle, fixture: u_bracket, placement: far, occluders: 0, obstacle: true}
  - {name: valve_shelf_high, seed: 110, part: valve_body, fixture: shelf, placement: high, occluders: 1}
  - {name: bracket_plate_left, seed: 111, part: angle_bracket, fixture: bolted_plate, placement: left, occluders: 1}
  - {name: demo_clamp_center, seed: 112, part: demo_part, fixture: clamp, placement: center, occluders: 1, obstacle: true}
  - {name: keyed_cylinder_plate_right, seed: 113, part: keyed_cylinder, fixture: bolted_plate, placement: right, occluders: 0}
  - {name: bottle_tote_low, seed: 114, part: tabbed_bottle, fixture: tote, placement: low, occluders: 1}
  # Issue 23: near-symmetric parts whose difference is one small feature.
  - {name: nozzle_bottle_plate_right, seed: 115, part: nozzle_bottle, fixture: bolted_plate, placement: right, occluders: 0}
  - {name: oval_plate_left, seed: 116, part: tabbed_oval, fixture: bolted_plate, placement: left, occluders: 0}
  - {name: flange_plate_center, seed: 117, part: keyed_flange, fixture: bolted_plate, placement: center, occluders: 0}
  - {name: connector_plate_near, seed: 118, part: pin_connector, fixture: bolted_plate, placement: near, occluders: 0}
  # Issue 23: scanned meshes of real objects (LM-O models, scenes/suite/lmo/make_lmo_parts.py).
  - {name: lmo_duck_plate_center, seed: 119, part: lmo/lmo_duck.obj, units: m, fixture: bolted_plate, placement: center, occluders: 0}
  - {name: lmo_cat_clamp_left, seed: 120, part: lmo/lmo_cat.obj, units: m, fixture: clamp, placement: left, occluders: 1}
