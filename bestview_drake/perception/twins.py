"""A scenario's part twins as its inspection sees them (`symmetry.twins` at the scenario's distance).

A near-symmetry is exact when it maps the part's surface onto itself within the sensor's depth
noise at the working range (the view sphere's radius) and well under the translation tolerance
(`symmetry.exact_distance_m`); the deviation is then taken modulo it. Any other near-symmetry is a
twin to tell apart: the part turned to it is a defect.
"""

from __future__ import annotations

import math

from bestview_drake.perception.symmetry import Twin, exact_distance_m, twins

#: The depth noise at 1 m assumed for a sensor simulated without noise (a D415's is 1.55 mm).
FALLBACK_SIGMA_1M_M = 0.0016


def depth_sigma_1m(scenario) -> float:
    """The depth noise at 1 m, metres: the matcher's preset (`matching.depth_sigma_1m_m`), else the
    D400's stereo noise of the scenario's sensor (`sensing.d400.depth_sigma_m`, its focal length
    `sensing.realsense.intrinsics`), else (a sensor simulated without noise) FALLBACK_SIGMA_1M_M."""
    from bestview_drake.sensing.d400 import depth_sigma_m
    from bestview_drake.sensing.realsense import intrinsics

    if scenario.matching.depth_sigma_1m_m > 0:
        return float(scenario.matching.depth_sigma_1m_m)
    sensor = scenario.sensor
    if not sensor.noise.enabled or sensor.noise.sigma_disparity_px <= 0:
        return FALLBACK_SIGMA_1M_M
    fx = intrinsics(sensor.resolved("width"), sensor.resolved("height"), sensor.resolved("hfov_deg"),
                    sensor.resolved("vfov_deg"))[0, 0]
    return float(depth_sigma_m(1.0, fx, sensor.resolved("baseline_m"), sensor.noise.sigma_disparity_px))


def part_twins(scenario, model) -> list[Twin]:
    """The `Twin` of each of the model's near-symmetries (`model.symmetries`) for the scenario:
    exact within min(depth noise at the view sphere's radius, a quarter of the translation
    tolerance)."""
    radius = scenario.view_sphere.radius
    distance = exact_distance_m(1e-3 * scenario.inspection.tolerance.translation_mm,
                                depth_sigma_1m(scenario) * radius**2)
    return twins(model.p_PD, model.n_PD, model.symmetries, distance, scenario.matching.score_normal_deg)


#: A view tells the part from its twins when its match's margin is at least this share of the
#: smallest telling share of the twins (`symmetry.Twin.telling`): a view sees at most about half
#: of a part, so half of what it could see of the feature that tells.
TELL_SHARE = 0.25


def tell_margin(twins) -> float:
    """The margin (`matcher.Match.margin`) a view needs to tell the part from its twins (those not
    exact): TELL_SHARE x the smallest telling share; 0 without such twins."""
    telling = [t.telling for t in twins if not t.exact]
    return TELL_SHARE * min(telling) if telling else 0.0


def told_apart(margin: float, twins) -> bool:
    """Whether a match's margin tells the part from its twins (`tell_margin`), the one rule the
    plan's report and the inspection's verdict both apply."""
    return bool(math.isfinite(margin) and margin >= tell_margin(twins))
