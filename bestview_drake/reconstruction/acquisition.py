"""The scans of a reconstruction: where to take them, and taking them on a cell (section 5.3).

The scan poses come either from a list (manual mode: the operator's sensor poses) or from a
spherical path around a rough object position (automatic mode, `spherical_path`). Every pose is
checked for reachability (`planning.reachability`) on what is known of the cell (the scenario);
unreachable ones are replaced or left out, with a warning.

`acquire` takes them through the Robot and Camera interfaces (`hardware.interfaces`): the robot
is commanded the joint vector IK found (`move_to`); a protective stop there (the arm touched an
obstacle the scenario does not know) counts as unreachable, so the path moves on to the next
view of its slot. The reconstruction uses the pose the robot reports, forward kinematics of the
joints it reports on its own model (as the thesis asks the robot server), never the commanded
one. On the digital twin (`twin.sim.SimCell`, built by `workflow.twin`) the joints land
`twin_joint_error_rad` off their commands (seeded per move: the thesis's "some tenths of
millimeter"), the links are at those plus the truth's joint offsets, and the scan is rendered
from where the sensor actually is, with the truth's depth scale and bias; the arm is placed at
each scan configuration (the motions between the scans are the online inspection's business,
`online.motion`). On a replay (`hardware.replay.ReplayCell`) the recorded joints and scans come
back in order.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform

from bestview_drake.errors import ReconstructionError
from bestview_drake.geometry.viewpoints import sensor_pose, sphere_frame, wrap_angle
from bestview_drake.hardware.interfaces import Camera, Robot
from bestview_drake.reconstruction.merging import SensorScan, check_scan
from bestview_drake.scenario.reconstruction import PathConfig

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ScanPose:
    """A planned scan.

    Fields:
        name: the scan's name ("scan_00", ...), also its file stem.
        X_WS: the commanded sensor pose in the world.
        q: the commanded joints (IK of X_WS), (7,) radians.
        phi_deg, theta_deg: the view on the path's sphere (NaN for a manual pose).
    """

    name: str
    X_WS: RigidTransform
    q: np.ndarray
    phi_deg: float = math.nan
    theta_deg: float = math.nan


def path_slots(config: PathConfig) -> list[tuple[float, float, float]]:
    """The automatic path's azimuths: (theta, theta_low, theta_high) per scan, radians.

    The `scans` azimuths are evenly spaced from theta_deg[0] to theta_deg[1] (both included; the
    middle one for a single scan); each owns the arc halfway to its neighbours, where a
    replacement may be searched.
    """
    first, last = np.radians(config.theta_deg)
    n = config.scans
    thetas = np.array([(first + last) / 2]) if n == 1 else np.linspace(first, last, n)
    half = (last - first) / (2 * (n - 1)) if n > 1 else (last - first) / 2
    return [(float(t), float(t - half), float(t + half)) for t in thetas]


def _candidates(phi: float, theta: float, low: float, high: float, step: float) -> list[tuple[float, float]]:
    """The views of a slot, nearest to (phi, theta) on the sphere first: azimuths within [low, high]
    every `step`, at phi and at polar angles `step` apart above it (towards the pole), radians."""
    offsets = np.arange(-math.floor((theta - low) / step + 1e-9), math.floor((high - theta) / step + 1e-9) + 1) * step
    phis = phi - np.arange(0, math.floor(phi / step + 1e-9) + 1) * step
    views = [(float(p), float(theta + o)) for p in phis for o in offsets]

    def angle(view: tuple[float, float]) -> float:
        a, b = sphere_frame(*view)[0], sphere_frame(phi, theta)[0]
        return float(np.arccos(np.clip(a @ b, -1.0, 1.0)))

    return sorted(views, key=lambda v: (round(angle(v), 9), -v[0], v[1]))


def spherical_path(check, p_WC: np.ndarray, config: PathConfig) -> list[ScanPose]:
    """The automatic mode's scan poses: a circle around p_WC, each reachable (see `PathConfig`).

    A view the robot cannot reach is replaced by the reachable view of its slot (its share of
    the azimuths, at its polar angle or higher up towards the pole, every `search_step_deg`)
    nearest to it on the sphere; a slot without one is left out (logged).

    Args:
        check: X_WS -> Reachability (`ReachabilityChecker.check`).
        p_WC: the rough object position (3,) in the world, metres.
        config: the path.

    Raises:
        ReconstructionError: no view of the path is reachable.
    """
    phi = math.radians(config.phi_deg)
    step = math.radians(config.search_step_deg)
    poses = []
    for theta, low, high in path_slots(config):
        for view_phi, view_theta in _candidates(phi, theta, low, high, step):
            X_WS = sensor_pose(view_phi, view_theta, p_WC, config.radius)
            reach = check(X_WS)
            if reach.reachable:
                if (view_phi, view_theta) != (phi, theta):
                    _log.info("path: view (phi %.1f, theta %.1f deg) unreachable; scanning from (%.1f, %.1f) deg",
                              config.phi_deg, math.degrees(theta), math.degrees(view_phi), math.degrees(view_theta))
                poses.append(ScanPose(f"scan_{len(poses):02d}", X_WS, reach.q, math.degrees(view_phi),
                                      math.degrees(wrap_angle(view_theta))))
                break
        else:
            _log.warning("path: no reachable view within %.1f .. %.1f deg of azimuth above phi %.1f deg; left out",
                         math.degrees(low), math.degrees(high), config.phi_deg)
    if not poses:
        raise ReconstructionError(
            f"reconstruction.path: none of the {config.scans} views (phi {config.phi_deg} deg, radius "
            f"{config.radius} m around {np.round(p_WC, 3).tolist()}) is reachable; "
            "expected a path the robot can follow (change phi_deg, radius or theta_deg)"
        )
    return poses


def manual_poses(check, sensor_poses: list[RigidTransform]) -> list[ScanPose]:
    """The manual mode's scan poses, in order; unreachable ones are left out with a warning.

    Raises:
        ReconstructionError: the list is empty or none is reachable.
    """
    if not sensor_poses:
        raise ReconstructionError("reconstruction.sensor_poses: empty; expected the sensor poses X_WS to scan from "
                                  "(or pass --auto for the spherical path)")
    poses = []
    for index, X_WS in enumerate(sensor_poses):
        reach = check(X_WS)
        if reach.reachable:
            poses.append(ScanPose(f"scan_{len(poses):02d}", X_WS, reach.q))
        else:
            _log.warning("reconstruction.sensor_poses[%d]: unreachable (%s); left out", index, reach.reason)
    if not poses:
        raise ReconstructionError("reconstruction.sensor_poses: none is reachable; expected poses the robot can take")
    return poses


def acquire(robot: Robot, camera: Camera, reach_check,
            plan) -> tuple[list[ScanPose], list[SensorScan], list[np.ndarray]]:
    """Plans the scans and takes them on a cell: (the poses taken, their scans, the joints reported).

    Each pose the plan checks is checked for reachability on the known cell (reach_check); a
    reachable one is then taken: the robot moves there (`Robot.move_to`), and a protective stop
    (it touched what the scenario does not know) makes it unreachable, so the plan moves on to
    the next candidate; else the camera captures. The scan is the capture's cloud in the sensor
    frame with the X_BE the robot reports at the joints it reports, never the commanded ones.

    Args:
        robot, camera: the cell (the twin's, a replay's, a driver's).
        reach_check: X_WS -> Reachability (`ReachabilityChecker.check`).
        plan: check -> list[ScanPose] (`spherical_path` or `manual_poses`, their other arguments bound).

    Raises:
        ReconstructionError: a scan with no points; the plan's own errors (no pose reachable).
    """
    taken = []

    def check(X_WS):
        reach = reach_check(X_WS)
        if not reach.reachable:
            return reach
        execution = robot.move_to(reach.q)
        if not execution.completed:
            _log.info("the robot stopped there (%s)", execution.reason)
            return dataclasses.replace(reach, reachable=False, reason=f"the robot stopped ({execution.reason})")
        taken.append((camera.capture(), robot.X_BE(), execution.q))
        return reach

    poses = plan(check)
    scans = []
    for planned, (capture, X_BE, _) in zip(poses, taken, strict=True):
        label = planned.name if math.isnan(planned.phi_deg) else (
            f"{planned.name} (phi {planned.phi_deg:.1f}, theta {planned.theta_deg:.1f} deg)")
        check_scan(capture.p_SQ, label)
        scans.append(SensorScan(f"{planned.name}.ply", capture.p_SQ, X_BE))
        _log.info("%s: %d points", planned.name, len(capture.p_SQ))
    return poses, scans, [q for _, _, q in taken]


def commanded_X_BE(pose: ScanPose, X_WB: RigidTransform, X_ES: RigidTransform) -> RigidTransform:
    """The end-effector pose that was commanded for a scan: X_BE = X_WB^-1 X_WS X_ES^-1."""
    return X_WB.inverse() @ pose.X_WS @ X_ES.inverse()
