"""The page's sliders and buttons as data: their names, ranges and values, and the settings they
read as (`read_settings`). Pure: the page (`page.py`) adds them to Meshcat and reads them back.

Sliders, by group (lengths metres, angles degrees):

    view    phi, theta; roll and radius only in the 4-D view space (the scenario's
            `view_sphere.roll_range_deg` / `radius_range`: the sliders span those ranges)
    cell    scene x, y, z, yaw (the part moves with the scene)
    sphere  centre x, y, z, radius, phi min / max, theta min / max; radius min / max in 4-D
"""

from __future__ import annotations

from dataclasses import dataclass

from bestview_drake.gui.settings import CellPose, Settings, SphereSettings, ViewSettings

VIEW_PHI, VIEW_THETA = "view phi (deg)", "view theta (deg)"
VIEW_ROLL, VIEW_RADIUS = "view roll (deg)", "view radius (m)"
SCENE_X, SCENE_Y, SCENE_Z, SCENE_YAW = "scene x (m)", "scene y (m)", "scene z (m)", "scene yaw (deg)"
CENTER_X, CENTER_Y, CENTER_Z = "sphere centre x (m)", "sphere centre y (m)", "sphere centre z (m)"
RADIUS = "sphere radius (m)"
PHI_MIN, PHI_MAX, THETA_MIN, THETA_MAX = "phi min (deg)", "phi max (deg)", "theta min (deg)", "theta max (deg)"
RADIUS_MIN, RADIUS_MAX = "radius min (m)", "radius max (m)"

#: The buttons (Meshcat shows the name as the label).
PLAN_BO, PLAN_GRID = "run plan: BO", "run plan: grid"
NEXT_VIEW, PREVIOUS_VIEW = "next ranked view", "previous ranked view"
INSPECT, SAVE, STOP = "run inspection", "save scenario", "stop server"
BUTTONS = (PLAN_BO, PLAN_GRID, PREVIOUS_VIEW, NEXT_VIEW, INSPECT, SAVE, STOP)

#: How far the cell and the sphere centre may be moved from where they start, metres.
MOVE_RANGE_M = 0.3
#: The sliders' steps: positions and radii (metres), view angles, limits and yaw (degrees).
LENGTH_STEP, RADIUS_STEP, VIEW_STEP, ANGLE_STEP = 0.001, 0.005, 0.5, 1.0
STEPS = {
    VIEW_PHI: VIEW_STEP, VIEW_THETA: VIEW_STEP, VIEW_ROLL: ANGLE_STEP, VIEW_RADIUS: RADIUS_STEP,
    SCENE_X: LENGTH_STEP, SCENE_Y: LENGTH_STEP, SCENE_Z: LENGTH_STEP, SCENE_YAW: ANGLE_STEP,
    CENTER_X: LENGTH_STEP, CENTER_Y: LENGTH_STEP, CENTER_Z: LENGTH_STEP, RADIUS: RADIUS_STEP,
    PHI_MIN: ANGLE_STEP, PHI_MAX: ANGLE_STEP, THETA_MIN: ANGLE_STEP, THETA_MAX: ANGLE_STEP,
    RADIUS_MIN: RADIUS_STEP, RADIUS_MAX: RADIUS_STEP,
}


@dataclass(frozen=True)
class Slider:
    """One slider: Meshcat's AddSlider(name, min, max, step, value)."""

    name: str
    min: float
    max: float
    step: float
    value: float


@dataclass(frozen=True)
class Space:
    """The view space's extra dimensions: (min, max) of roll (degrees) and radius (metres), or
    None where fixed."""

    roll_range_deg: tuple[float, float] | None = None
    radius_range: tuple[float, float] | None = None


def sliders(settings: Settings, space: Space, center: tuple[float, float, float],
            depth_range_m: tuple[float, float]) -> list[Slider]:
    """The sliders for `settings`, in page order.

    Args:
        center: the sphere's centre as shown (the part's centre where settings.sphere.center is None).
        depth_range_m: the sensor's depth range, which bounds the radius sliders' spans (a value
            inside the span can still be a bad setting: a radius range out of order).
    """
    view, cell, sphere = settings.view, settings.cell, settings.sphere
    result = [_slider(VIEW_PHI, 0.0, 180.0, view.phi_deg), _slider(VIEW_THETA, -180.0, 180.0, view.theta_deg)]
    if space.roll_range_deg is not None:
        result.append(_slider(VIEW_ROLL, *space.roll_range_deg, view.roll_deg))
    if space.radius_range is not None:
        result.append(_slider(VIEW_RADIUS, *space.radius_range, view.radius_m))
    result += [_around(SCENE_X, cell.x), _around(SCENE_Y, cell.y), _around(SCENE_Z, cell.z),
               _slider(SCENE_YAW, -180.0, 180.0, cell.yaw_deg)]
    radius_span = (0.05, max(2.0, depth_range_m[1] + 0.5))
    result += [_around(CENTER_X, center[0]), _around(CENTER_Y, center[1]), _around(CENTER_Z, center[2]),
               _slider(RADIUS, *radius_span, sphere.radius),
               _slider(PHI_MIN, 0.0, 180.0, sphere.phi_deg[0]), _slider(PHI_MAX, 0.0, 180.0, sphere.phi_deg[1]),
               _slider(THETA_MIN, -360.0, 360.0, sphere.theta_deg[0]),
               _slider(THETA_MAX, -360.0, 360.0, sphere.theta_deg[1])]
    if sphere.radius_range is not None:
        result += [_slider(RADIUS_MIN, 0.0, radius_span[1], sphere.radius_range[0]),
                   _slider(RADIUS_MAX, 0.0, radius_span[1], sphere.radius_range[1])]
    return result


def _slider(name: str, low: float, high: float, value: float) -> Slider:
    return Slider(name, low, high, STEPS[name], value)


def _around(name: str, value: float) -> Slider:
    return _slider(name, round(value - MOVE_RANGE_M, 3), round(value + MOVE_RANGE_M, 3), value)


def read_settings(values: dict[str, float], previous: Settings, shown_center: tuple[float, float, float]) -> Settings:
    """The settings the slider values say (a slider not in `values` keeps `previous`'s value).

    The sphere's centre stays None (the part's centre) unless a centre slider was moved off
    `shown_center`, the centre the page shows.
    """
    def get(name: str, default: float) -> float:
        # Meshcat rounds a slider's value to its step: a value within half a step is the setting.
        value = round(float(values.get(name, default)), 9)  # 0.7000000000000001 is 0.7
        return default if abs(value - default) <= 0.5 * STEPS.get(name, 0.0) + 1e-12 else value

    v, c, s = previous.view, previous.cell, previous.sphere
    sphere_radius = get(RADIUS, s.radius)
    view = ViewSettings(get(VIEW_PHI, v.phi_deg), get(VIEW_THETA, v.theta_deg), get(VIEW_ROLL, v.roll_deg),
                        get(VIEW_RADIUS, sphere_radius if VIEW_RADIUS not in values else v.radius_m))
    cell = CellPose(get(SCENE_X, c.x), get(SCENE_Y, c.y), get(SCENE_Z, c.z), get(SCENE_YAW, c.yaw_deg))
    shown = s.center if s.center is not None else shown_center
    center = (get(CENTER_X, shown[0]), get(CENTER_Y, shown[1]), get(CENTER_Z, shown[2]))
    if s.center is None and all(abs(a - b) <= 0.5 * LENGTH_STEP + 1e-12 for a, b in zip(center, shown_center)):
        center = None
    radius_range = s.radius_range
    if radius_range is not None:
        radius_range = (get(RADIUS_MIN, radius_range[0]), get(RADIUS_MAX, radius_range[1]))
    sphere = SphereSettings(center, sphere_radius, (get(PHI_MIN, s.phi_deg[0]), get(PHI_MAX, s.phi_deg[1])),
                            (get(THETA_MIN, s.theta_deg[0]), get(THETA_MAX, s.theta_deg[1])), radius_range)
    return Settings(cell, sphere, view)


def slider_values(settings: Settings, center: tuple[float, float, float]) -> dict[str, float]:
    """The slider values that show `settings` (the inverse of `read_settings`), by name."""
    v, c, s = settings.view, settings.cell, settings.sphere
    shown = s.center if s.center is not None else center
    values = {VIEW_PHI: v.phi_deg, VIEW_THETA: v.theta_deg, VIEW_ROLL: v.roll_deg, VIEW_RADIUS: v.radius_m,
              SCENE_X: c.x, SCENE_Y: c.y, SCENE_Z: c.z, SCENE_YAW: c.yaw_deg,
              CENTER_X: shown[0], CENTER_Y: shown[1], CENTER_Z: shown[2], RADIUS: s.radius,
              PHI_MIN: s.phi_deg[0], PHI_MAX: s.phi_deg[1], THETA_MIN: s.theta_deg[0], THETA_MAX: s.theta_deg[1]}
    if s.radius_range is not None:
        values.update({RADIUS_MIN: s.radius_range[0], RADIUS_MAX: s.radius_range[1]})
    return values
