"""The one way a section check reports a bad value: `Where` it is and `fail`.

Every section of a scenario (and the calibration settings) has a `check(section, where)` that
raises through `fail`, so every message reads the same:

    scenes/demo.yaml: planner.bo.alpha: expected a number >= 0, got -5.0

`Where` carries the file, the section's dotted key and the error class to raise (ScenarioError
unless a caller outside the scenario asks for its own, e.g. the matcher's MatchingError).
"""

import math
import typing
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Transform

from bestview_drake.errors import BestviewError, ScenarioError


@dataclass(frozen=True)
class Where:
    """Where a section was read.

    Fields:
        file: the file (or "file + its overlays"); "" when the values come from code.
        key: the section's dotted key in it, e.g. "inspection.octomap"; "" at the top level.
        error: the BestviewError subclass that `fail` raises.
    """

    file: str = ""
    key: str = ""
    error: type[BestviewError] = ScenarioError

    def at(self, name: str) -> "Where":
        """The place of a field or subsection below this one."""
        if not name:
            return self
        joined = f"{self.key}{'' if name.startswith('[') else '.'}{name}" if self.key else name
        return Where(self.file, joined, self.error)

    def __str__(self) -> str:
        return ": ".join(part for part in (self.file, self.key) if part)


def fail(where: Where, name: str, expected: str, value: object = None, *, got: str | None = None) -> typing.NoReturn:
    """Raises where.error: "{file}: {key}.{name}: expected {expected}, got {value!r}".

    Args:
        got: what was found, in words, instead of repr(value).
    """
    found = got if got is not None else repr(value)
    raise where.error(f"{where.at(name)}: expected {expected}, got {found}")


def finite(value: float) -> bool:
    """True for a real number that is neither NaN nor infinite."""
    return isinstance(value, (int, float)) and math.isfinite(value)


def check_positive(section: object, names: typing.Iterable[str], where: Where, expected: str = "a value > 0") -> None:
    """Each named field of `section` must be finite and > 0."""
    for name in names:
        value = getattr(section, name)
        if not (finite(value) and value > 0):
            fail(where, name, expected, value)


def check_range(where: Where, name: str, limits: list[float], low: float, high: float, unit: str,
                within: str = "") -> None:
    """`limits` must be [min, max], finite, min < max, inside [low, high] (`within` names it)."""
    if len(limits) != 2 or not all(finite(x) for x in limits):
        fail(where, name, f"[min, max] in {unit}", limits)
    if not limits[0] < limits[1]:
        fail(where, name, "min < max (limits out of order)", limits)
    if limits[0] < low or limits[1] > high:
        fail(where, name, f"limits within {within + ' ' if within else ''}[{low}, {high}] {unit}", limits)


def check_pose(transform: Transform, where: Where, name: str) -> None:
    """A pose of the scenario: fixed (not random), a finite translation and a proper rotation.

    Drake reads `!AngleAxis {axis: [0, 0, 0]}` without complaint and makes of it a rotation
    "matrix" cos(angle) I, which scales the model; NaN angles fail only when the pose is used.
    """
    if not transform.IsDeterministic():
        fail(where, name, "a fixed pose", got="a random one")
    translation = np.asarray(transform.translation, dtype=float)
    if translation.shape != (3,) or not np.all(np.isfinite(translation)):
        fail(where, f"{name}.translation", "[x, y, z] in metres", translation.tolist())
    rotation = transform.rotation.value
    kind = type(rotation).__name__
    if kind == "Rpy" and not np.all(np.isfinite(rotation.deg)):
        fail(where, f"{name}.rotation.deg", "[roll, pitch, yaw] in degrees", np.asarray(rotation.deg).tolist())
    if kind == "AngleAxis":
        axis = np.asarray(rotation.axis, dtype=float)
        if not finite(rotation.angle_deg):
            fail(where, f"{name}.rotation.angle_deg", "an angle in degrees", rotation.angle_deg)
        if not (np.all(np.isfinite(axis)) and np.linalg.norm(axis) > 1e-9):
            fail(where, f"{name}.rotation.axis", "a non-zero axis [x, y, z]", axis.tolist())
