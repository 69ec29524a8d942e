"""Hand-eye calibration of the sensor on the flange with an AprilTag (thesis section 5.2).

Modules, in pipeline order: `target` (the tag and its board model), `config` (settings),
`poses` (robot poses around the tag), `simulation` (the planning model and the digital twin),
`detection` (tag corners and pose), `solve` (AX = XB and the least-squares refinement), `io`
(the calibration file and recorded data), `workflow` (the simulated and recorded paths).
"""
