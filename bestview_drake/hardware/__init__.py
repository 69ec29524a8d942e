"""The hardware seam: the robot and the camera as every workflow (inspect, calibrate, reconstruct) sees them.

    interfaces.py  `Robot` and `Camera` (typing.Protocols), what they return (`Execution`,
                   `Capture`), the camera's `CameraIntrinsics`, and `depth_points` (depth image
                   -> cloud); frames and units documented there
    record.py      `Recording`: wraps any Robot and Camera and writes what they did into a folder
    replay.py      `ReplayCell`: a Robot and a Camera that serve a recorded folder in order

Implementations: the digital twin (`twin.sim.SimCell`), the replay of a recorded folder
(`replay.ReplayCell`), and a real driver, which implements the two protocols and plugs in
without touching the workflows.

Layering: below the workflows (online/, calibration/, reconstruction/, twin/), beside station/;
it imports only errors, io/ and geometry/.
"""
