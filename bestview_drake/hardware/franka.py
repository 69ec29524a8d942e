"""A Franka arm (FR3 or Panda on a libfranka that serves it) as a `Robot`, with pylibfranka.

    FrankaRobot(host, ARMS[model], config)    connects (the host must answer within
                                              config.connect_timeout_s), checks the robot's mode
                                              and sets the collision behaviour's thresholds
    joints()  q (7,) rad from the robot's state; X_BE() the flange F (= E, link8) in the base:
              the robot's own O_T_EE with its F_T_EE taken off, X_BE = O_T_EE F_T_EE^-1
    execute(path (K, 7)) / move_to(q)        a `trajectory.JointTrajectory` (ruckig: jerk-limited,
              time-optimal under the arm's limits times config.speed_factor, on the path's lines)
              streamed at 1 kHz through libfranka's joint position interface (joint impedance),
              each command kept within the FCI's rates (`rate_limit`: after lost cycles the
              command rejoins the trajectory by a jerk-limited catch-up, not a reflex),
              then its end held (`settle.GoalHold`: the goal plus a bounded integral of the
              remaining error) until every joint is within settle_tolerance_rad and still, or
              settle_s; completed when the joints then are within goal_tolerance_rad, the
              Execution's goal_error_rad the final error either way

Nothing raises through a workflow once connected: a path beyond the joint limits (refused
before anything moves), a reflex (libfranka's ControlException: a collision threshold, a limit)
or a lost connection (NetworkException) ends the motion and comes back as an Execution that is
not completed, with the reason. What is an input error (`FrankaError`, exit status 2, nothing
moves) is a host that does not answer and a robot not ready to move (a latched reflex, the user
stop engaged, guiding).

The Panda with a system version before 5 speaks an older FCI than pylibfranka's libfranka 0.21:
libfranka 0.9's own Python bindings (or franky, panda-py, which bundle such a libfranka) serve
it; see the README's "Real cells".
"""

from __future__ import annotations

import dataclasses
import logging
import math
import socket
import time
from collections import deque

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from bestview_drake.errors import BestviewError
from bestview_drake.hardware.interfaces import Execution
from bestview_drake.hardware.rate_limit import CatchUp
from bestview_drake.hardware.settle import WINDOW, GoalHold
from bestview_drake.hardware.trajectory import JointLimitError, JointTrajectory
from bestview_drake.scenario.hardware import FrankaConfig

#: How often a motion stopped by a discontinuity reflex (lost control cycles) is resumed.
DISCONTINUITY_RETRIES = 2

_log = logging.getLogger(__name__)

#: libfranka's TCP command port (fixed: pylibfranka takes a host, no port).
FCI_PORT = 1337

#: The flange E (link8) along link7's z, metres.
FLANGE_OFFSET_M = 0.107

#: The robot modes a motion may start from; each other one is refused with its advice.
READY_MODES = ("Idle",)
ADVICE = {
    "Reflex": "a reflex is latched: clear it in Desk (or with automatic error recovery) and check the cell first",
    "UserStopped": "the user stop is engaged: release it",
    "Guiding": "the robot is being guided by hand: release the guiding button",
    "AutomaticErrorRecovery": "the robot is recovering from an error: wait until it is idle",
    "Move": "another client is moving the robot",
    "Other": "the robot is not ready (joints locked, FCI not active in Desk?)",
}


class FrankaError(BestviewError):
    """The robot cannot be used: no answer, or not ready to move (exit status 2, nothing moved)."""


def probe(host: str, timeout_s: float) -> None:
    """Raises FrankaError unless host accepts a TCP connection on FCI_PORT within timeout_s."""
    try:
        with socket.create_connection((host, FCI_PORT), timeout=timeout_s):
            pass
    except OSError as error:
        reason = "no answer" if isinstance(error, TimeoutError) else str(error)
        raise FrankaError(f"--robot franka:{host}: the robot does not answer on port {FCI_PORT} within "
                          f"{timeout_s:g} s ({reason}); is it on, FCI activated in Desk, the address right?") from None


def pose_of(column_major: list[float]) -> RigidTransform:
    """A libfranka pose (16 values, column-major) as a RigidTransform, its rotation projected onto
    SO(3) (a float32 pose, as franka-sim sends, is orthonormal only to 1e-7)."""
    X = np.asarray(column_major, dtype=float).reshape(4, 4).T
    return RigidTransform(RotationMatrix.ProjectToRotationMatrix(X[:3, :3]), X[:3, 3])


def mode_name(state) -> str:
    return str(state.robot_mode).rsplit(".", 1)[-1]


def errors_text(errors) -> str:
    """The names of the active errors of a libfranka Errors ("" for none)."""
    text = str(errors).strip()
    return "" if text in ("", "[]") else text


def _connect(pf, host: str, realtime, timeout_s: float):
    """pylibfranka's Robot and its first state, or FrankaError if libfranka's handshake (which has
    no timeout of its own) does not end within timeout_s: a server that accepts the connection but
    does not serve it (another client connected, a busy controller)."""
    import threading

    result: dict = {}

    def handshake():
        try:
            robot = pf.Robot(host, realtime)
            result["robot"], result["state"] = robot, robot.read_once()
        except pf.FrankaException as error:
            result["error"] = error

    worker = threading.Thread(target=handshake, name=f"franka-connect-{host}", daemon=True)
    worker.start()
    worker.join(timeout_s)
    if worker.is_alive():
        raise FrankaError(f"--robot franka:{host}: the robot accepted the connection on port {FCI_PORT} but did not "
                          f"answer within {timeout_s:g} s (another client connected to it?)")
    if "error" in result:
        raise FrankaError(f"--robot franka:{host}: {result['error']}")
    return result["robot"], result["state"]


class FrankaRobot:
    """A Franka arm through libfranka (module docstring).

    Args:
        host: the robot's (or franka-sim's) address.
        arm: the arm's limits (`station.arms.ARMS[robot.model]`).
        config: the scenario's `hardware.franka`.

    Raises:
        FrankaError: the host does not answer within config.connect_timeout_s, or the robot is
            not in a mode to move from (named, with what to do).
    """

    def __init__(self, host: str, arm, config: FrankaConfig):
        import pylibfranka as pf

        self.host, self._arm, self._config = host, arm, config
        self._pf = pf
        self._lost = ""
        probe(host, config.connect_timeout_s)
        realtime = pf.RealtimeConfig.kEnforce if config.realtime == "enforce" else pf.RealtimeConfig.kIgnore
        self._robot, self._state = _connect(pf, host, realtime, config.connect_timeout_s)
        self.check_ready()
        self._check_frame()
        try:
            self._robot.set_collision_behavior(config.lower_torque_thresholds_nm, config.upper_torque_thresholds_nm,
                                               config.lower_force_thresholds, config.upper_force_thresholds)
        except pf.FrankaException as error:
            raise FrankaError(f"--robot franka:{host}: the collision thresholds were refused: {error}") from None
        _log.info("franka:%s: connected (%s, q %s rad), speed factor %g", host, arm.name,
                  np.round(self.joints(), 4).tolist(), config.speed_factor)

    def check_ready(self) -> None:
        """Raises FrankaError unless the robot's mode lets a motion start (`READY_MODES`)."""
        self._read()
        reason = self._not_ready()
        if reason:
            raise FrankaError(f"--robot franka:{self.host}: {reason}; nothing moved")

    def _check_frame(self) -> None:
        """Raises FrankaError if the flange pose the robot reports is not the model's forward
        kinematics of its joints (`station.arms.dh_X_BE`) within 1 mm and 1 mrad."""
        from bestview_drake.station.arms import dh_X_BE

        X_reported, X_model = self.X_BE().GetAsMatrix4(), dh_X_BE(self.joints())
        offset = float(np.linalg.norm(X_reported[:3, 3] - X_model[:3, 3]))
        turn = float(np.arccos(np.clip((np.trace(X_model[:3, :3].T @ X_reported[:3, :3]) - 1) / 2, -1, 1)))
        if offset > 1e-3 or turn > 1e-3:
            raise FrankaError(
                f"--robot franka:{self.host}: the robot reports its flange {offset * 1e3:.1f} mm and "
                f"{turn * 1e3:.1f} mrad from the {self._arm.name} model's kinematics of its joints; "
                f"is hardware.franka.reported_frame ({self._config.reported_frame!r}) right (franka-sim: 'link7')?")

    def _not_ready(self) -> str:
        mode = mode_name(self._state)
        if mode in READY_MODES:
            return ""
        errors = errors_text(self._state.current_errors) or errors_text(self._state.last_motion_errors)
        return (f"the robot is in mode {mode}{' (' + errors + ')' if errors else ''}: "
                f"{ADVICE.get(mode, ADVICE['Other'])}")

    def _read(self):
        if not self._lost:
            try:
                self._state = self._robot.read_once()
            except self._pf.FrankaException as error:
                self._lost = f"the connection to franka:{self.host} was lost ({error})"
                _log.error("%s", self._lost)
        return self._state

    def joints(self) -> np.ndarray:
        return np.asarray(self._read().q, dtype=float)

    def X_BE(self) -> RigidTransform:
        state = self._read()
        X_BF = pose_of(state.O_T_EE) @ pose_of(state.F_T_EE).inverse()
        return X_BF @ RigidTransform([0.0, 0.0, FLANGE_OFFSET_M]) if self._config.reported_frame == "link7" else X_BF

    def close(self) -> None:
        """Lets go of the connection (the robot holds where it is)."""
        self._lost = self._lost or f"franka:{self.host} was closed"
        self._robot = None

    def move_to(self, q: np.ndarray) -> Execution:
        return self.execute(np.vstack([self.joints(), np.asarray(q, dtype=float)]))

    def execute(self, path: np.ndarray) -> Execution:
        path = np.atleast_2d(np.asarray(path, dtype=float))
        q0 = self.joints()  # reads the state (and its mode)
        if self._lost:
            return Execution(False, 0, 0, math.nan, q0, self._lost)
        reason = self._not_ready()
        if reason:
            return Execution(False, 0, 0, math.nan, q0, f"refused, nothing moved: {reason}")
        start = float(np.max(np.abs(path[0] - q0))) if path.shape[1:] == q0.shape else math.inf
        if not start <= self._config.start_tolerance_rad:
            return Execution(False, 0, 0, math.nan, q0, f"refused, nothing moved: the path starts {start:.4g} rad from "
                             f"where the robot is (tolerance {self._config.start_tolerance_rad:g})")
        arm = self._arm
        waypoints = np.vstack([q0, path[1:]])
        try:
            trajectory = JointTrajectory(waypoints, arm.velocity, arm.acceleration, arm.jerk,
                                         self._config.speed_factor, arm.lower, arm.upper, arm.envelope)
        except JointLimitError as error:
            return Execution(False, 0, 0, math.nan, q0, f"refused, nothing moved: {error}")
        result = self._stream(trajectory)
        configurations = result.configurations
        for _ in range(DISCONTINUITY_RETRIES):
            # A discontinuity reflex is the stream's (cycles lost on this host), not a contact: the
            # arm stopped on its path, so the reflex is cleared and the rest of the path streamed.
            if result.completed or "discontinuity" not in result.reason or "collision" in result.reason:
                break
            rest = remaining_path(waypoints, result.q, self._config.start_tolerance_rad)
            if rest is None:
                break
            _log.warning("franka:%s: %s; the reflex cleared and the rest of the path streamed again", self.host,
                         result.reason)
            try:
                self._robot.automatic_error_recovery()
                trajectory = JointTrajectory(rest, arm.velocity, arm.acceleration, arm.jerk,
                                             self._config.speed_factor, arm.lower, arm.upper, arm.envelope)
            except (self._pf.FrankaException, JointLimitError) as error:
                _log.error("franka:%s: could not resume: %s", self.host, error)
                break
            result = self._stream(trajectory)
            configurations += result.configurations
        return dataclasses.replace(result, configurations=configurations)

    def _stream(self, trajectory: JointTrajectory) -> Execution:
        """Streams the trajectory, then holds its end (`settle.GoalHold`) until the arm has settled
        there or settle_s passed; the Execution carries the final error."""
        pf, config, arm = self._pf, self._config, self._arm
        goal = trajectory.at(trajectory.duration)
        _log.info("franka:%s: %d segments, %.2f s", self.host, len(trajectory.corners) - 1, trajectory.duration)
        cycles, t, reason, contacts, hold = 0, 0.0, "", 0, None
        catch_up = CatchUp(arm.acceleration, arm.jerk)
        try:
            control = self._robot.start_joint_position_control(pf.ControllerMode.JointImpedance)
            state, period = control.readOnce()
            while True:
                dt = period.to_sec()
                t += dt
                finished = False
                if t < trajectory.duration:
                    q_command = trajectory.at(t)
                else:
                    if hold is None:
                        hold = GoalHold(goal, config.settle_tolerance_rad, config.settle_gain,
                                        config.settle_correction_rad, arm.lower, arm.upper)
                    q_command = hold.command(state.q, dt)
                    finished = hold.settled or t >= trajectory.duration + config.settle_s
                lower, upper = ((-arm.velocity, arm.velocity) if arm.envelope is None
                                else arm.envelope.bounds(np.asarray(state.q_d, dtype=float), arm.velocity))
                # cycles lost: the command rejoins the trajectory by a jerk-limited catch-up (`rate_limit`)
                q_command = catch_up.command(q_command, _target_rates(trajectory, t, hold), state.q_d, state.dq_d,
                                             state.ddq_d, lower, upper, lost=dt > 1.5e-3)
                command = pf.JointPositions(q_command.tolist())
                command.motion_finished = finished
                control.writeOnce(command)
                cycles += 1
                if finished:
                    break
                state, period = control.readOnce()
                self._state = state  # the last state reported, should the connection drop
        except pf.ControlException as error:  # a reflex: the robot stopped itself
            last = self._state
            _log.error("franka:%s: reflex %.3f s into a %.3f s trajectory; last state q %s rad, dq %s rad/s; goal %s",
                       self.host, t, trajectory.duration, np.round(last.q, 4).tolist(), np.round(last.dq, 3).tolist(),
                       np.round(goal, 4).tolist())
            state = self._read()
            errors = errors_text(state.last_motion_errors) or errors_text(state.current_errors)
            contacts = int("reflex" in errors or "collision" in str(error).lower())
            reason = f"reflex after {t:.2f} s: {error}{' (' + errors + ')' if errors else ''}"
        except pf.NetworkException as error:
            self._lost = f"the connection to franka:{self.host} was lost ({error})"
            reason = f"network error after {t:.2f} s: {error}"
        except pf.FrankaException as error:
            reason = f"libfranka error after {t:.2f} s: {error}"
        if reason:
            q = self._settle()
            _log.error("franka:%s: the motion stopped: %s", self.host, reason)
            return Execution(False, cycles, contacts, math.nan, q, reason, float(np.max(np.abs(q - goal))))
        q = np.asarray(self._read().q, dtype=float)  # the robot holds where the hold left it
        off = np.abs(q - goal)
        held = t - trajectory.duration
        _log.info("franka:%s: %s after %.3f s of hold, %.3f mrad from the goal (joint %d)%s", self.host,
                  "settled" if hold.settled else "not settled", held, off.max() * 1e3, int(np.argmax(off)) + 1,
                  f"; {catch_up.caught} commands caught up after lost cycles" if catch_up.caught else "")
        if off.max() > config.goal_tolerance_rad:
            return Execution(False, cycles, 0, math.nan, q, f"the robot ended {off.max() * 1e3:.2f} mrad from the goal "
                             f"(joint {int(np.argmax(off)) + 1}, tolerance {config.goal_tolerance_rad * 1e3:g} mrad) "
                             f"after holding it {held:.2f} s", float(off.max()))
        return Execution(True, cycles, 0, math.nan, q, "", float(off.max()))

    def _settle(self) -> np.ndarray:
        """After a stopped motion: reads the state until the arm is still (the spread of the last
        `settle.WINDOW` reads within settle_tolerance_rad) or settle_s passed; the joints."""
        deadline = time.monotonic() + self._config.settle_s
        window = deque(maxlen=WINDOW)
        while True:
            window.append(np.asarray(self._read().q, dtype=float))
            if (self._lost or time.monotonic() > deadline
                    or (len(window) == WINDOW
                        and np.max(np.ptp(np.array(window), axis=0)) <= self._config.settle_tolerance_rad)):
                return window[-1]
            time.sleep(0.001)


def remaining_path(waypoints: np.ndarray, q: np.ndarray, tolerance_rad: float) -> np.ndarray | None:
    """The rest of the joint path `waypoints` (K, 7) from q (7,), an arm stopped on it: q and the
    waypoints after the segment q lies on; None when q is farther than tolerance_rad (the largest
    joint's) from every segment (the arm left the path: not to be resumed blindly)."""
    waypoints = np.asarray(waypoints, dtype=float)
    q = np.asarray(q, dtype=float)
    best, index = math.inf, -1
    for i in range(len(waypoints) - 1):
        a, b = waypoints[i], waypoints[i + 1]
        d = b - a
        s = float(np.clip(np.dot(q - a, d) / max(float(np.dot(d, d)), 1e-18), 0.0, 1.0))
        off = float(np.max(np.abs(a + s * d - q)))
        if off < best:
            best, index = off, i
    if index < 0 or best > tolerance_rad:
        return None
    return np.vstack([q, waypoints[index + 1:]])


def _target_rates(trajectory: JointTrajectory, t: float, hold):
    """The trajectory's velocity and acceleration at t, (7,) each, for a catch-up (`rate_limit.CatchUp`);
    zero once the end is held."""
    def rates():
        if hold is not None:
            return np.zeros(7), np.zeros(7)
        _, dq, ddq = trajectory.state_at(t)
        return dq, ddq
    return rates
