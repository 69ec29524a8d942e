"""The digital twin of a real cell, shared by the workflows (inspect, calibrate, reconstruct).

The twin is the scenario as the real cell has it: the part where it really sits (or missing), the
obstacles the CAD does not know, and the errors of the real robot, sensor and part, all seeded:

    truth.py        the truth file (`--truth`): part pose, obstacles, the `errors` section; its checks
    error_model.py  the errors' magnitudes, the levels (none, realistic, severe), one cell's draw
                    from a seed, the depth scale and bias, the part's scale (pure numpy)
    kinematics.py   the arm with its kinematic errors (a perturbed URDF) and the robot's model of
                    itself (forward kinematics of the exact Panda: the X_BE it reports)
    cell.py         real_cell(): the RealCell the workflows build their stations and readings from
    sim.py          SimCell: the RealCell's station simulated as a Robot and a Camera (the
                    hardware seam, hardware.interfaces), the one way the workflows reach it

Layering: the twin builds on station/ (the one builder), config, io/ and the calibration file
format (calibration/io.py, read only for a truth that names a calibration file); the workflows
(online/, calibration/, reconstruction/) import it, never the other way round.
"""
