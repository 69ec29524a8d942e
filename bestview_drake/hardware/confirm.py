"""The operator's go before a real robot's first motion (`--yes` skips it).

`ConfirmedRobot` wraps a Robot: the first `execute` or `move_to` asks (`ask`, the terminal's
`input` by default) and moves only after "y" or "yes"; anything else, or no terminal (end of
input), is `NotConfirmed` (exit status 2) and nothing moves. Later motions do not ask again.
"""

from __future__ import annotations

import logging

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.errors import BestviewError
from bestview_drake.hardware.interfaces import Execution, Robot

_log = logging.getLogger(__name__)


class NotConfirmed(BestviewError):
    """The operator did not confirm the first motion; nothing moved."""


class ConfirmedRobot:
    """A Robot whose first motion waits for the operator's yes (module docstring).

    Args:
        robot: the real robot.
        what: how the prompt names it, e.g. "franka:172.16.0.2 (fr3, speed factor 0.2)".
        ask: a function of the prompt returning the answer (raises EOFError without input).
    """

    def __init__(self, robot: Robot, what: str, ask=input):
        self._robot, self._what, self._ask, self._confirmed = robot, what, ask, False

    def _confirm(self) -> None:
        if self._confirmed:
            return
        try:
            answer = self._ask(f"bestview: the next step moves the robot {self._what}. Move it? [y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            raise NotConfirmed(f"the first motion of {self._what} was not confirmed (answer {answer.strip()!r}); "
                               "nothing moved (--yes moves without asking)")
        self._confirmed = True
        _log.info("the operator confirmed the motions of %s", self._what)

    def joints(self) -> np.ndarray:
        return self._robot.joints()

    def X_BE(self) -> RigidTransform:
        return self._robot.X_BE()

    def execute(self, path: np.ndarray) -> Execution:
        self._confirm()
        return self._robot.execute(path)

    def move_to(self, q: np.ndarray) -> Execution:
        self._confirm()
        return self._robot.move_to(q)
