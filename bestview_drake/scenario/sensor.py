"""The depth camera and its view sphere (scenario keys `sensor`, `view_sphere`).

Lengths are metres, angles degrees. This module must not use `from __future__ import
annotations`: `yaml_load_typed` reads the annotations as types.
"""

import typing
from dataclasses import dataclass, field

from pydrake.common.schema import Transform

from bestview_drake.geometry.transforms import rpy_transform
from bestview_drake.scenario.checks import Where, check_pose, check_range, fail, finite


@dataclass(frozen=True)
class RealSensePreset:
    """The depth stream of one RealSense model, from table 2.1 of the thesis.

    Fields:
        width, height: depth image size in pixels.
        hfov_deg, vfov_deg: horizontal and vertical field of view in degrees.
        baseline_m: distance between the two IR imagers' optical centres (B), metres.
        depth_min_m, depth_max_m: measurement range, metres.
        housing_model: the SDFormat file in models/ of the camera housing.
    """

    width: int
    height: int
    hfov_deg: float
    vfov_deg: float
    baseline_m: float
    depth_min_m: float
    depth_max_m: float
    housing_model: str


PRESETS: dict[str, RealSensePreset] = {
    "D415": RealSensePreset(1280, 720, 69.4, 42.5, 0.055, 0.3, 10.0, "realsense_d415.sdf"),
    "D435": RealSensePreset(1280, 720, 91.2, 65.5, 0.050, 0.2, 10.0, "realsense_d435.sdf"),
}


@dataclass
class NoiseConfig:
    """The D400 effects the thesis's hidden point removal leaves out (see sensing/d400.py).

    Fields:
        enabled: master switch; off gives the ideal rendered depth.
        sigma_disparity_px: subpixel disparity noise; sigma_z = z^2 sigma_d / (f_px B).
        left_band: blank the stereo non-overlap band at the left edge (f_px B / z pixels).
        grazing_dropout: drop returns at grazing incidence.
        grazing_start_deg, grazing_full_deg: dropout probability rises linearly from 0 to 1
            between these angles between the viewing ray and the surface normal.
    """

    enabled: bool = True
    sigma_disparity_px: float = 0.08
    left_band: bool = True
    grazing_dropout: bool = True
    grazing_start_deg: float = 75.0
    grazing_full_deg: float = 88.0


@dataclass
class SensorConfig:
    """The depth camera.

    Fields:
        preset: "D415" or "D435" (table 2.1).
        width, height, hfov_deg, vfov_deg, baseline_m, depth_min_m, depth_max_m: overrides of
            the preset; unset (null) keeps the preset's value.
        X_ES: pose of the sensor (depth optical) frame S in the end-effector frame E
            (panda_link8). Default: the analytic flange transform of equation 4.5.
        calibration_file: optional calibration file written by `bestview calibrate`, relative
            to the YAML file. When set, X_ES is read from it (and replaces any X_ES given here).
        noise: the D400 effects.
    """

    preset: str = "D415"
    width: typing.Optional[int] = None
    height: typing.Optional[int] = None
    hfov_deg: typing.Optional[float] = None
    vfov_deg: typing.Optional[float] = None
    baseline_m: typing.Optional[float] = None
    depth_min_m: typing.Optional[float] = None
    depth_max_m: typing.Optional[float] = None
    X_ES: Transform = field(default_factory=lambda: rpy_transform((-0.02, 0.0, 0.05285)))
    calibration_file: str = ""
    noise: NoiseConfig = field(default_factory=NoiseConfig)

    def resolved(self, name: str) -> float:
        """The value of an overridable field: the override if set, else the preset's."""
        value = getattr(self, name)
        return getattr(PRESETS[self.preset], name) if value is None else value


@dataclass
class ViewSphereConfig:
    """The sphere of candidate sensor positions (thesis figure 4.3, table 6.1).

    Fields:
        center: sphere centre in W, metres; empty = the centre of the part's bounding box.
        radius: rho, metres.
        phi_deg: [min, max] polar angle from the world z axis, degrees.
        theta_deg: [min, max] azimuth from the world x axis, degrees.
        roll_deg: rotation of the sensor about its optical axis, degrees.
        roll_range_deg: [min, max]: roll becomes a dimension of the search (BO, random), within
            these limits, degrees; empty = fixed at roll_deg. The grid stays at roll_deg.
        radius_range: [min, max]: the radius becomes a dimension of the search, metres, within
            the sensor's depth range; empty = fixed at radius. The grid stays at radius.
    """

    center: list[float] = field(default_factory=list)
    radius: float = 0.5
    phi_deg: list[float] = field(default_factory=lambda: [5.0, 90.0])
    theta_deg: list[float] = field(default_factory=lambda: [-150.0, 150.0])
    roll_deg: float = 0.0
    roll_range_deg: list[float] = field(default_factory=list)
    radius_range: list[float] = field(default_factory=list)


#: The sensor's fields that override its preset.
PRESET_FIELDS = ("width", "height", "hfov_deg", "vfov_deg", "baseline_m", "depth_min_m", "depth_max_m")


def check_sensor(sensor: SensorConfig, where: Where) -> None:
    if sensor.preset not in PRESETS:
        fail(where, "preset", f"one of {', '.join(sorted(PRESETS))}", sensor.preset)
    for name in PRESET_FIELDS:
        value = sensor.resolved(name)
        if not (finite(value) and value > 0):
            fail(where, name, "a value > 0", value)
    if not sensor.resolved("depth_min_m") < sensor.resolved("depth_max_m"):
        fail(where, "depth_min_m", f"depth_min_m < depth_max_m ({sensor.resolved('depth_max_m')})",
             sensor.resolved("depth_min_m"))
    check_pose(sensor.X_ES, where, "X_ES")
    noise, at = sensor.noise, where.at("noise")
    if not (finite(noise.sigma_disparity_px) and noise.sigma_disparity_px >= 0):
        fail(at, "sigma_disparity_px", "a standard deviation >= 0 px", noise.sigma_disparity_px)
    if not 0 <= noise.grazing_start_deg < noise.grazing_full_deg <= 90:
        fail(at, "grazing_start_deg", "0 <= grazing_start_deg < grazing_full_deg <= 90",
             got=f"{noise.grazing_start_deg} and {noise.grazing_full_deg}")


def check_view_sphere(sphere: ViewSphereConfig, where: Where, sensor: SensorConfig) -> None:
    """The sphere; its radius range must lie in the (checked) sensor's depth range."""
    if not (finite(sphere.radius) and sphere.radius > 0):
        fail(where, "radius", "a radius > 0 m", sphere.radius)
    if sphere.center and (len(sphere.center) != 3 or not all(finite(x) for x in sphere.center)):
        fail(where, "center", "[x, y, z] in metres or []", sphere.center)
    if not finite(sphere.roll_deg):
        fail(where, "roll_deg", "an angle in degrees", sphere.roll_deg)
    check_range(where, "phi_deg", sphere.phi_deg, 0.0, 180.0, "degrees")
    check_range(where, "theta_deg", sphere.theta_deg, -360.0, 360.0, "degrees")
    if sphere.roll_range_deg:  # [] = roll fixed at roll_deg
        check_range(where, "roll_range_deg", sphere.roll_range_deg, -180.0, 180.0, "degrees")
    if sphere.radius_range:  # [] = radius fixed
        check_range(where, "radius_range", sphere.radius_range, sensor.resolved("depth_min_m"),
                    sensor.resolved("depth_max_m"), "m", "the sensor's depth range")
