"""The roll rule: whether a cell needs the camera's roll (about its optical axis) in the view space.

A D400 measures only what both its imagers see, so turning the camera about its optical axis turns
its stereo baseline and the side its occlusion shadows fall on (sensing/d400.py); the seen-fraction
forecast knows where they fall (offline/proxy.py). With the roll fixed (`view_sphere.roll_range_deg`
empty) and `planner.auto_roll` on, the rule forecasts (`candidate_forecast`, scaled by the margin
forecast as BO's is) the `SWEEP_DIRECTIONS`-point Fibonacci directions inside the limits at
`view_sphere.roll_deg` + `SWEEP_ROLLS_DEG`. When the best forecast over the sweep beats the best at
the fixed roll by more than `planner.auto_roll_gain` (relative; or the fixed roll sees nothing and
another roll does), roll becomes a dimension of the search over roll_deg +- 90 deg (half a turn:
with the other half the baseline points the same ways, reversed). No render, no IK: about a second.
Deterministic (a fixed sweep). The grid stays at roll_deg, as with `roll_range_deg`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import numpy as np

from bestview_drake.offline.proxy import candidate_forecast
from bestview_drake.optimization.bo import candidate_views
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.scenario import Scenario
from bestview_drake.station.assets import StationAssets
from bestview_drake.station.builder import d400_effects
from bestview_drake.views import ViewSphere

_log = logging.getLogger(__name__)

#: Fibonacci points on the whole sphere of the sweep (about 165 inside the default limits).
SWEEP_DIRECTIONS = 400
#: The sweep's rolls, degrees from view_sphere.roll_deg.
SWEEP_ROLLS_DEG = (-90.0, -45.0, 0.0, 45.0, 90.0)


@dataclass(frozen=True)
class RollDecision:
    """The rule's answer: the best forecast at the fixed roll and over the sweep (in [0, 1]),
    the roll (degrees) of the best over the sweep, their relative gain, and whether roll opens."""

    best_fixed: float
    best_swept: float
    best_roll_deg: float
    gain: float
    opened: bool


def roll_decision(scenario: Scenario, model: SurfaceModel, sphere: ViewSphere,
                  assets: StationAssets | None = None) -> RollDecision:
    """The sweep of the module docstring and its decision (`planner.auto_roll_gain`)."""
    directions = candidate_views(sphere.limits, SWEEP_DIRECTIONS, roll=sphere.roll, rho=sphere.rho)
    rolls = sphere.roll + np.radians(SWEEP_ROLLS_DEG)
    forecast = []
    for roll in rolls:
        X_WS = [sphere.sensor_pose(phi, theta, roll) for phi, theta in zip(directions.phi, directions.theta)]
        forecast.append(candidate_forecast(scenario, model, np.array([X.translation() for X in X_WS]), sphere.p_WC,
                                           scenario.planner.min_margin, assets,
                                           R_WS=np.array([X.rotation().matrix() for X in X_WS])))
    forecast = np.array(forecast)  # (rolls, directions)
    fixed = float(forecast[SWEEP_ROLLS_DEG.index(0.0)].max())
    swept = float(forecast.max())
    gain = swept / fixed - 1 if fixed > 0 else (np.inf if swept > 0 else 0.0)
    best_roll = float(np.degrees(rolls[np.unravel_index(forecast.argmax(), forecast.shape)[0]]))
    return RollDecision(fixed, swept, best_roll, float(gain), gain > scenario.planner.auto_roll_gain)


def with_roll_rule(sphere: ViewSphere, scenario: Scenario, model: SurfaceModel | None,
                   assets: StationAssets | None = None) -> ViewSphere:
    """The sphere of the search: `sphere` with roll opened over roll_deg +- 90 deg where the rule
    says so; as it is when roll is already a dimension, the rule is off, there is no model or
    the sensor has no second imager (the D400's shadows off)."""
    if (sphere.roll_range is not None or not scenario.planner.auto_roll or model is None
            or not d400_effects(scenario).shadows):
        return sphere
    decision = roll_decision(scenario, model, sphere, assets)
    _log.info("roll rule: best forecast %.3f at roll %.0f deg, %.3f over the sweep (at %.0f deg): gain %.2f, %s",
              decision.best_fixed, np.degrees(sphere.roll), decision.best_swept, decision.best_roll_deg,
              decision.gain, "roll opened over +-90 deg" if decision.opened else "roll stays fixed")
    if not decision.opened:
        return sphere
    lo, hi = max(sphere.roll - np.pi / 2, -np.pi), min(sphere.roll + np.pi / 2, np.pi)
    return replace(sphere, roll_range=(lo, hi))
