"""What every matcher backend is: a `Backend` (typing.Protocol) that gives refined `Hypothesis`es.

`matcher.match_scene` scores each hypothesis alike (`score.score_pose`), so the backends' scores
compare; a backend only proposes poses. Frames: P the part's (mesh) frame, C the scene cloud's.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from bestview_drake.perception.nominal import Nominal
from bestview_drake.perception.scene import SceneCloud


@dataclass(frozen=True)
class Hypothesis:
    """A refined pose X_CP (4, 4) and the backend's raw confidence (PPF votes, RANSAC inliers)."""

    X_CP: np.ndarray
    votes: float


class Backend(Protocol):
    """What a matcher backend does: refined pose hypotheses of the part in a prepared scene."""

    name: str

    def hypotheses(self, scene: SceneCloud, near: Nominal | None = None) -> list[Hypothesis]:
        """Refined poses, best first by the backend's own measure; [] when nothing is found.
        With `near` the backend may restrict its search to poses near the nominal."""
