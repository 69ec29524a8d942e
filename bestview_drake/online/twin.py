"""The inspection's robot and camera: the hardware seam's interfaces and the twin, under their old names.

The interfaces are `hardware.interfaces` (`Robot`, `Camera`, `Capture`, `Execution`), shared by
every workflow; the digital twin that implements them is `twin.sim.SimCell`. This module keeps
the names the inspection's modules import (`online.sequence`, `online.mapping`).
"""

from bestview_drake.hardware.interfaces import Camera, Capture, Execution, Robot
from bestview_drake.twin.sim import SimCamera, SimCell, SimRobot

__all__ = ["Camera", "Capture", "Execution", "Robot", "SimCamera", "SimCell", "SimRobot"]
