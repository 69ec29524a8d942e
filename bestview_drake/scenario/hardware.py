"""The real cell's drivers (scenario key `hardware`: `franka`, `realsense`): what `--robot
franka:HOST` and `--camera realsense[:SERIAL]` use. The arm itself is `robot.model`, the camera's
model `sensor.preset`.

Units: seconds, radians, newtons and newton metres. This module must not use `from __future__
import annotations`: `yaml_load_typed` reads the annotations as types.
"""

from dataclasses import dataclass, field

from bestview_drake.scenario.checks import Where, fail, finite

#: librealsense's visual presets of the D400 (rs2_rs400_visual_preset), by the name the YAML gives.
VISUAL_PRESETS = ("custom", "default", "hand", "high_accuracy", "high_density", "medium_density")


@dataclass
class FrankaConfig:
    """The Franka driver (`hardware.franka`).

    Fields:
        speed_factor: (0, 1]: the model's joint velocity, acceleration and jerk limits are each
            scaled by it (Franka's examples use 0.2 to 0.5 near parts).
        lower_torque_thresholds_nm, upper_torque_thresholds_nm: (7,) the collision behaviour's
            joint torque thresholds (contact above the lower, a reflex above the upper).
        lower_force_thresholds, upper_force_thresholds: (6,) the same for the Cartesian wrench
            (N, N m).
        goal_tolerance_rad: when a motion ends the reported joints must be this close to its
            goal, per joint, or the Execution is not completed and says how far they ended.
        settle_tolerance_rad: after the trajectory the goal is held until every joint is within
            this of it (a 30 ms mean) and still (30 ms spread below it), or settle_s passed; less
            than goal_tolerance_rad, so the hold aims inside what the Execution accepts.
        settle_gain: (1/s) during the hold the command is the goal plus the integral of the
            remaining error times this (a servo's steady-state error: friction, a load the
            robot's model lacks); 0 holds the goal alone.
        settle_correction_rad: that correction's bound per joint; an arm held farther off (a
            contact) is not pushed harder, the Execution says how far it ended.
        start_tolerance_rad: a path's first configuration must be this close to where the robot
            is (the plan started there), else nothing moves.
        settle_s: at most this long after the trajectory for the arm to settle at the goal.
        connect_timeout_s: a host that does not answer within it is an input error.
        realtime: "enforce" (a real-time kernel, as Franka requires) or "ignore" (a simulator,
            or a test bench).
        reported_frame: the frame the robot's O_T_EE F_T_EE^-1 is: "flange" (the FCI's
            definition) or "link7" (franka-sim 1.1 reports link7, 0.107 m short of the flange).
            The driver checks it against the model's kinematics when it connects.
    """

    speed_factor: float = 0.2
    lower_torque_thresholds_nm: list[float] = field(default_factory=lambda: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0])
    upper_torque_thresholds_nm: list[float] = field(default_factory=lambda: [20.0, 20.0, 18.0, 18.0, 16.0, 14.0, 12.0])
    lower_force_thresholds: list[float] = field(default_factory=lambda: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0])
    upper_force_thresholds: list[float] = field(default_factory=lambda: [20.0, 20.0, 20.0, 25.0, 25.0, 25.0])
    goal_tolerance_rad: float = 0.001
    settle_tolerance_rad: float = 0.0002
    settle_gain: float = 20.0
    settle_correction_rad: float = 0.005
    start_tolerance_rad: float = 0.01
    settle_s: float = 1.0
    connect_timeout_s: float = 5.0
    realtime: str = "enforce"
    reported_frame: str = "flange"


@dataclass
class RealSenseConfig:
    """The RealSense driver (`hardware.realsense`).

    Fields:
        visual_preset: one of VISUAL_PRESETS (librealsense's; "high_accuracy" drops uncertain
            depth, what a measurement wants).
        spatial, temporal, hole_filling: apply librealsense's filter of that name to the depth.
        frames: frames averaged per capture (pixels without a return in any frame left out).
        settle_s: how long the robot must have been still before a capture, seconds.
        fps: the stream's frame rate.
        color: also stream colour (the calibration needs it).
        timeout_s: a frame that does not come within it stops the capture (an error).
    """

    visual_preset: str = "high_accuracy"
    spatial: bool = False
    temporal: bool = False
    hole_filling: bool = False
    frames: int = 1
    settle_s: float = 0.5
    fps: int = 30
    color: bool = True
    timeout_s: float = 5.0


@dataclass
class HardwareConfig:
    """The drivers of a real cell."""

    franka: FrankaConfig = field(default_factory=FrankaConfig)
    realsense: RealSenseConfig = field(default_factory=RealSenseConfig)


def _check_vector(where: Where, name: str, values: list[float], size: int, expected: str) -> None:
    if len(values) != size or not all(finite(v) and v > 0 for v in values):
        fail(where, name, f"{size} {expected} > 0", values)


def check_hardware(hardware: HardwareConfig, where: Where) -> None:
    franka, at = hardware.franka, where.at("franka")
    if not (finite(franka.speed_factor) and 0 < franka.speed_factor <= 1):
        fail(at, "speed_factor", "a factor in (0, 1]", franka.speed_factor)
    _check_vector(at, "lower_torque_thresholds_nm", franka.lower_torque_thresholds_nm, 7, "torques in N m")
    _check_vector(at, "upper_torque_thresholds_nm", franka.upper_torque_thresholds_nm, 7, "torques in N m")
    _check_vector(at, "lower_force_thresholds", franka.lower_force_thresholds, 6, "forces and torques (N, N m)")
    _check_vector(at, "upper_force_thresholds", franka.upper_force_thresholds, 6, "forces and torques (N, N m)")
    for lower, upper, name in ((franka.lower_torque_thresholds_nm, franka.upper_torque_thresholds_nm, "torque"),
                               (franka.lower_force_thresholds, franka.upper_force_thresholds, "force")):
        if any(lo > up for lo, up in zip(lower, upper)):
            fail(at, f"upper_{name}_thresholds" + ("_nm" if name == "torque" else ""),
                 f"each upper {name} threshold >= its lower one", upper)
    for name in ("goal_tolerance_rad", "settle_tolerance_rad", "settle_correction_rad", "start_tolerance_rad",
                 "settle_s", "connect_timeout_s"):
        value = getattr(franka, name)
        if not (finite(value) and value > 0):
            fail(at, name, "a value > 0", value)
    if not (finite(franka.settle_gain) and franka.settle_gain >= 0):
        fail(at, "settle_gain", "a gain >= 0 (1/s)", franka.settle_gain)
    if franka.settle_tolerance_rad > franka.goal_tolerance_rad:
        fail(at, "settle_tolerance_rad", f"a tolerance <= goal_tolerance_rad ({franka.goal_tolerance_rad:g})",
             franka.settle_tolerance_rad)
    if franka.realtime not in ("enforce", "ignore"):
        fail(at, "realtime", "'enforce' or 'ignore'", franka.realtime)
    if franka.reported_frame not in ("flange", "link7"):
        fail(at, "reported_frame", "'flange' or 'link7'", franka.reported_frame)
    sense, at = hardware.realsense, where.at("realsense")
    if sense.visual_preset not in VISUAL_PRESETS:
        fail(at, "visual_preset", f"one of {', '.join(VISUAL_PRESETS)}", sense.visual_preset)
    if not 1 <= sense.frames <= 100:
        fail(at, "frames", "1 to 100 frames averaged", sense.frames)
    if sense.fps not in (6, 15, 30, 60, 90):
        fail(at, "fps", "6, 15, 30, 60 or 90 frames per second", sense.fps)
    for name in ("settle_s", "timeout_s"):
        value = getattr(sense, name)
        if not (finite(value) and value >= 0 and (name == "settle_s" or value > 0)):
            fail(at, name, "seconds >= 0" if name == "settle_s" else "seconds > 0", value)
