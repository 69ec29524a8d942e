"""What a calibration records at one robot pose."""

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform


@dataclass(frozen=True)
class Observation:
    """One recorded pose.

    Fields:
        name: the pose's name (the image file's stem).
        image: (H, W, 3) RGB or (H, W) grey uint8 colour image.
        X_BE: pose of the end effector E (panda_link8) in the robot base B (panda_link0).
    """

    name: str
    image: np.ndarray
    X_BE: RigidTransform
