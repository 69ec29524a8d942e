"""The FR3 beside the Panda, and the Franka driver against franka-sim (issue 25).

franka-sim (PyPI) serves libfranka's network protocol from MuJoCo; it pins numpy 1.26, so it runs
from its own environment, `.venv-franka-sim` (the Makefile builds it), with the FR3 model
`FR3_MJCF` (default `../shared/robots/fr3_nomesh.xml` beside the repository). pylibfranka takes a
host and no port: one sim at a time on libfranka's port 1337, so the tests that use it share one
xdist group and one module-scoped server (started once, restarted after the test that kills it,
killed at the end).
"""

import gc
import json
import re
import os
import signal
import socket
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pydrake.math import RigidTransform

from bestview_drake.station.arms import ARMS, dh_X_BE
from bestview_drake.twin.kinematics import ArmModel

ROOT = Path(__file__).resolve().parents[1]
SIM_PYTHON = ROOT / ".venv-franka-sim" / "bin" / "python"
FR3_MJCF = Path(os.environ.get("FR3_MJCF", ROOT.parent / "shared" / "robots" / "fr3_nomesh.xml"))
HOST = "127.0.0.1"
SIM_HOME = [0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785]  # where franka-sim starts


def _sim_missing() -> str:
    if not SIM_PYTHON.is_file():
        return f"franka-sim's environment {SIM_PYTHON} is missing (make .venv-franka-sim)"
    if not FR3_MJCF.is_file():
        return f"the FR3 model {FR3_MJCF} is missing (set FR3_MJCF, or put shared/ beside the repository)"
    return ""


def _config(**changes):
    from bestview_drake.scenario.hardware import FrankaConfig

    values = dict(realtime="ignore", reported_frame="link7")  # speed factor 0.2, settle_s 1
    values.update(changes)
    return FrankaConfig(**values)


# The FR3's and the Panda's kinematics against their references.

def test_each_model_s_kinematics_matches_its_reference():
    rng = np.random.default_rng(3)
    for model in ("panda", "fr3"):
        arm = ArmModel(RigidTransform(), model=model)
        spec = ARMS[model]
        qs = rng.uniform(spec.lower, spec.upper, (20, 7))
        for q in qs:  # the DH table of Franka's documentation
            np.testing.assert_allclose(arm.X_BE(q).GetAsMatrix4(), dh_X_BE(q), atol=1e-12)
    # The Drake FR3's limits are its planning limits: the datasheet's, tightened to where the FCI's
    # position-based velocity limits still let each joint move at a tenth of its speed towards them.
    plant, spec = arm._plant, ARMS["fr3"]
    np.testing.assert_allclose(plant.GetPositionLowerLimits(), spec.planning_lower, atol=1e-5)
    np.testing.assert_allclose(plant.GetPositionUpperLimits(), spec.planning_upper, atol=1e-5)
    assert np.all(spec.planning_lower > spec.lower) and np.all(spec.planning_upper < spec.upper)
    low, high = spec.envelope.bounds(np.vstack([spec.planning_lower, spec.planning_upper]), spec.velocity)
    np.testing.assert_allclose(high[1], 0.1 * spec.velocity)
    np.testing.assert_allclose(low[0], -0.1 * spec.velocity)
    np.testing.assert_allclose(ARMS["panda"].planning_lower, ARMS["panda"].lower)
    assert not np.allclose(ARMS["panda"].lower, ARMS["fr3"].lower)
    missing = _sim_missing()
    if missing:
        pytest.skip(missing)
    # franka-sim's model: MuJoCo's forward kinematics of the MJCF, the flange at attachment_site.
    script = (
        "import json, sys, mujoco, numpy as np\n"
        "m = mujoco.MjModel.from_xml_path(sys.argv[1]); d = mujoco.MjData(m)\n"
        "site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, 'attachment_site'); out = []\n"
        "rng = [[m.jnt_range[i][0], m.jnt_range[i][1]] for i in range(7)]\n"
        "for q in json.loads(sys.stdin.read()):\n"
        "    d.qpos[:7] = q; mujoco.mj_kinematics(m, d)\n"
        "    X = np.eye(4); X[:3, :3] = d.site_xmat[site].reshape(3, 3); X[:3, 3] = d.site_xpos[site]\n"
        "    out.append(X.tolist())\n"
        "print(json.dumps({'X': out, 'range': rng}))\n")
    run = subprocess.run([str(SIM_PYTHON), "-c", script, str(FR3_MJCF)], input=json.dumps(qs.tolist()),
                         capture_output=True, text=True, timeout=60, check=True)
    reference = json.loads(run.stdout)
    for q, X in zip(qs, reference["X"]):
        np.testing.assert_allclose(arm.X_BE(q).GetAsMatrix4(), X, atol=1e-9)
    np.testing.assert_allclose(np.array(reference["range"]), np.c_[ARMS["fr3"].lower, ARMS["fr3"].upper], atol=1e-4)


def test_the_trajectory_follows_the_path_s_lines_within_the_limits():
    from bestview_drake.hardware.trajectory import JointLimitError, JointTrajectory, merge_collinear

    spec = ARMS["fr3"]
    a, b, c = np.array(SIM_HOME), np.array(SIM_HOME) + 0.3, np.array(SIM_HOME) - [0.2, 0, 0.1, 0.2, 0, 0.3, 0]
    path = np.array([a, (a + b) / 2, b, c])  # (a + b) / 2 lies on the first line: merged
    assert len(merge_collinear(path)) == 3
    trajectory = JointTrajectory(path, spec.velocity, spec.acceleration, spec.jerk, 0.2, spec.lower, spec.upper)
    t = np.arange(0.0, trajectory.duration + 1e-3, 1e-3)
    q = np.array([trajectory.at(s) for s in t])
    dq = np.array([trajectory.velocity_at(s) for s in t])
    np.testing.assert_allclose(q[0], a, atol=1e-12)
    np.testing.assert_allclose(q[-1], c, atol=1e-9)
    assert np.all(np.abs(dq) <= spec.velocity * 0.2 + 1e-9)
    ddq = np.diff(dq, axis=0) / 1e-3
    assert np.all(np.abs(ddq) <= spec.acceleration * 0.2 * 1.01 + 1e-6)
    # Every sample lies on one of the two lines.
    def distance_to_segment(p, u, v):
        s = np.clip(np.dot(p - u, v - u) / np.dot(v - u, v - u), 0, 1)
        return np.max(np.abs(u + s * (v - u) - p))
    assert max(min(distance_to_segment(p, a, b), distance_to_segment(p, b, c)) for p in q) < 1e-9
    # Faster at speed factor 1 (velocity, acceleration and jerk all five times higher): 2.5 times here.
    fast = JointTrajectory(path, spec.velocity, spec.acceleration, spec.jerk, 1.0, spec.lower, spec.upper)
    assert trajectory.duration / fast.duration == pytest.approx(2.5, abs=0.2)
    bad = np.array([a, b, np.r_[b[:3], 0.1, b[4:]]])
    with pytest.raises(JointLimitError, match=r"waypoint 2 of 3: joint 4 at 0.1000 rad is beyond its limits"):
        JointTrajectory(bad, spec.velocity, spec.acceleration, spec.jerk, 0.2, spec.lower, spec.upper)
    # The FR3's position-based velocity limits: a goal at the datasheet's joint-4 limit is 6 mrad from
    # the FCI's, where the joint may not move towards it: refused. One at the planning limit is
    # reached, slower, and every sample stays inside the envelope's allowance.
    from bestview_drake.hardware.trajectory import ENVELOPE_SHARE, VELOCITY_MARGIN_RAD_S

    at_limit = np.r_[a[:3], spec.lower[3], a[4:]]
    with pytest.raises(JointLimitError, match=r"segment 1 of 1 .*: joint 4 cannot move within its position-based "
                                              r"velocity limit \(at -3.0421 rad, 6.0 mrad from its FCI limit -3.0481"):
        JointTrajectory(np.array([a, at_limit]), spec.velocity, spec.acceleration, spec.jerk, 0.5, spec.lower,
                        spec.upper, spec.envelope)
    near = np.r_[a[:3], spec.planning_lower[3], a[4:]]
    plain = JointTrajectory(np.array([a, near]), spec.velocity, spec.acceleration, spec.jerk, 0.5, spec.lower, spec.upper)
    kept = JointTrajectory(np.array([a, near]), spec.velocity, spec.acceleration, spec.jerk, 0.5, spec.lower,
                           spec.upper, spec.envelope)
    assert kept.retimed[0] < 1.0 and kept.duration > plain.duration and plain.retimed == [1.0]
    t = np.arange(0.0, kept.duration, 1e-3)
    q, dq = np.array([kept.at(s) for s in t]), np.array([kept.velocity_at(s) for s in t])
    low, _ = spec.envelope.bounds(q, spec.velocity)
    assert np.all(dq[:, 3] >= np.minimum(0.0, ENVELOPE_SHARE * low[:, 3] + VELOCITY_MARGIN_RAD_S) - 1e-9)
    q, dq = np.array([plain.at(s) for s in t if s <= plain.duration]), np.array([plain.velocity_at(s) for s in t if s <= plain.duration])
    assert np.any(dq[:, 3] < spec.envelope.bounds(q, spec.velocity)[0][:, 3])  # untimed, it would leave the envelope


def test_the_goal_hold_brings_a_joint_stuck_off_its_goal_in_and_stays_smooth():
    from bestview_drake.hardware.settle import ACCELERATION, GoalHold

    spec, dt = ARMS["fr3"], 1e-3
    goal = np.array(SIM_HOME)

    def run(hold, q, stuck=None, cycles=3000):
        """A servo that moves only when its command is more than 2 mrad off (friction), then at
        20/s; `stuck` joints do not move at all (held by a contact). The commands and q."""
        commands = []
        for k in range(cycles):
            command = hold.command(q, dt) if hold is not None else goal
            commands.append(command)
            if hold is not None and hold.settled:
                break
            off = command - q
            q = q + dt * 20.0 * np.sign(off) * np.maximum(np.abs(off) - 2e-3, 0.0) * (stuck is None or ~stuck)
        return np.array(commands), q

    start = goal + np.array([1.8, -1.5, 0.5, 0.0, -1.9, 1.0, 1.9]) * 1e-3  # inside the 2 mrad dead band
    _, q = run(None, start)
    assert np.max(np.abs(q - goal)) == pytest.approx(1.9e-3)  # the goal alone leaves them where they are
    hold = GoalHold(goal, 2e-4, 5.0, 5e-3, spec.lower, spec.upper)
    commands, q = run(hold, start)
    assert hold.settled and np.max(np.abs(q - goal)) <= 2e-4 and len(commands) < 3000
    np.testing.assert_allclose(commands[0], goal, atol=1e-6)  # no jump from the trajectory's end
    acceleration = np.diff(commands, 2, axis=0) / dt ** 2
    assert np.max(np.abs(acceleration)) <= ACCELERATION + 1e-6
    # A joint held 10 mrad off (a contact): the correction approaches its bound and no further.
    stuck = np.array([False] * 6 + [True])
    hold = GoalHold(goal, 2e-4, 5.0, 5e-3, spec.lower, spec.upper)
    commands, q = run(hold, goal + [0, 0, 0, 0, 0, 0, -10e-3], stuck, cycles=4000)
    assert not hold.settled and 5e-3 <= hold.correction[6] < 6e-3 and abs(commands[-1][6] - commands[-2][6]) < 1e-9
    np.testing.assert_allclose(q[:6], goal[:6], atol=2e-4)


def test_a_host_that_does_not_answer_is_one_line_and_exit_2(tmp_path, capsys):
    from bestview_drake.cli import main
    from bestview_drake.hardware.franka import FrankaError, FrankaRobot

    pytest.importorskip("pylibfranka")
    start = time.monotonic()
    with pytest.raises(FrankaError, match=r"franka:192.0.2.1: the robot does not answer on port 1337 within 1 s"):
        FrankaRobot("192.0.2.1", ARMS["fr3"], _config(connect_timeout_s=1.0))
    assert time.monotonic() - start < 3.0
    # The command line: the scenario's 5 s, then one line, exit 2, no output written.
    plan = _fr3_plan(tmp_path)
    capsys.readouterr()
    start = time.monotonic()
    status = main(["inspect", str(_fr3_scenario(tmp_path)), "--plan", str(plan), "--robot", "franka:192.0.2.1",
                   "--no-meshcat", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2 and len(err) == 1 and "does not answer on port 1337 within 5 s" in err[0], err
    assert time.monotonic() - start < 20.0 and not (tmp_path / "out").exists()
    # calibrate and reconstruct take the same flags.
    for command in (["calibrate", str(_fr3_scenario(tmp_path)), "--poses", "6"],
                    ["reconstruct", str(_fr3_scenario(tmp_path)), "--auto", "--scans", "2", "--no-mesh"]):
        assert main([*command, "--robot", "franka:192.0.2.1", "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "franka:192.0.2.1: the robot does not answer on port 1337 within 5 s" in err[0], err
    assert not (tmp_path / "out").exists()
    # --dry-run reads a real robot: without one it is an input error.
    assert main(["inspect", str(_fr3_scenario(tmp_path)), "--plan", str(plan), "--dry-run", "--no-meshcat",
                 "--out", str(tmp_path / "out")]) == 2
    assert "give --robot franka:HOST" in capsys.readouterr().err


# franka-sim.

def _own_group() -> None:
    """In the child: its own process group (signals to pytest do not reach it), killed when pytest
    dies however it dies (Linux's parent-death signal), so no sim outlives the tests."""
    import ctypes

    os.setsid()
    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


class FrankaSim:
    """franka-sim on libfranka's port: started, stopped (SIGINT, then SIGKILL), restarted."""

    def __init__(self):
        self.process = None
        self.log = Path(tempfile.mkdtemp(prefix="franka-sim-")) / "server.log"

    def start(self, timeout_s: float = 90.0) -> None:
        import pylibfranka as pf

        env = dict(os.environ, FR3_MJCF=str(FR3_MJCF))
        with open(self.log, "a") as log:
            self.process = subprocess.Popen(
                [str(SIM_PYTHON), "-m", "franka_sim.run_server", "--physics", "mujoco", "--no-gripper",
                 "--enforce-motion-limits"], stdout=log, stderr=subprocess.STDOUT, env=env, preexec_fn=_own_group)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"franka-sim exited ({self.process.returncode}): {self.log.read_text()[-2000:]}")
            try:
                pf.Robot(HOST, pf.RealtimeConfig.kIgnore).read_once()
                return
            except Exception:
                time.sleep(0.5)
        self.stop()
        raise RuntimeError(f"franka-sim not ready within {timeout_s} s: {self.log.read_text()[-2000:]}")

    def kill(self) -> None:
        if self.process is not None and self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process is None or self.process.poll() is not None:
            return
        os.killpg(self.process.pid, signal.SIGINT)
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.kill()


@pytest.fixture(scope="module")
def sim():
    missing = _sim_missing()
    if missing:
        pytest.skip(missing)
    pytest.importorskip("pylibfranka")
    with socket.socket() as probe:
        if probe.connect_ex((HOST, 1337)) == 0:
            pytest.skip("port 1337 is taken (another franka-sim or robot server runs here)")
    server = FrankaSim()
    server.start()
    yield server
    server.stop()


_OPEN = []  # the robots a test connected: franka-sim serves one client at a time


def _assert_still(q: np.ndarray, q0: np.ndarray) -> None:
    """Nothing moved: joints 1-6 within 0.3 mrad, joint 7 within 3 mrad (with no client in control
    franka-sim's own hold lets joint 7 wander up to about 2 mrad: its servo, hardware/settle.py)."""
    off = np.abs(np.asarray(q) - q0)
    assert np.max(off[:6]) < 3e-4 and off[6] < 3e-3, off


@pytest.fixture(autouse=True)
def _close_robots():
    yield
    while _OPEN:
        _OPEN.pop().close()
    gc.collect()


def _robot(**changes):
    from bestview_drake.hardware.franka import FrankaRobot

    robot = FrankaRobot(HOST, ARMS["fr3"], _config(**changes))
    _OPEN.append(robot)
    return robot


@pytest.mark.xdist_group("franka_sim")
def test_the_driver_executes_a_path_and_reports_the_flange(sim):
    robot = _robot()
    q0 = robot.joints()
    goal = np.array([0.25, -0.3, 0.1, -1.9, 0.15, 1.8, 0.9])
    path = np.array([q0, (q0 + goal) / 2 + [0, 0.1, 0, 0, 0, 0, 0], goal])
    execution = robot.execute(path)
    assert execution.completed, execution.reason
    q = robot.joints()
    # Every joint within 1 mrad (franka-sim's joint 7 wanders 2 mrad under the goal alone: the hold's
    # integral brings it in), the Execution's final error what the robot reports.
    assert np.max(np.abs(q - goal)) < 1e-3 and execution.goal_error_rad <= 1e-3
    assert execution.goal_error_rad == pytest.approx(np.max(np.abs(execution.q - goal)), abs=1e-12)
    np.testing.assert_allclose(execution.q, q, atol=1e-4)
    # X_BE: the robot's own flange pose (franka-sim's float32), the model's kinematics of the joints.
    X_BE, X_model = robot.X_BE().GetAsMatrix4(), dh_X_BE(robot.joints())
    np.testing.assert_allclose(X_BE[:3, 3], X_model[:3, 3], atol=2e-5)
    np.testing.assert_allclose(X_BE[:3, :3], X_model[:3, :3], atol=2e-4)
    assert execution.configurations > 500  # streamed at 1 kHz: the trajectory lasts > 0.5 s
    back = robot.move_to(q0)
    assert back.completed and np.max(np.abs(robot.joints() - q0)) < 1e-3


@pytest.mark.xdist_group("franka_sim")
def test_the_first_motion_waits_for_the_operator(sim):
    from bestview_drake.hardware.confirm import ConfirmedRobot, NotConfirmed

    robot = _robot()
    q0 = robot.joints()
    path = np.array([q0, q0 + [0.05, 0, 0, 0, 0, 0, 0]])
    asked = []
    for answer in ("n", "", EOFError):  # no, nothing, no terminal (the command without --yes)
        def ask(prompt, answer=answer):
            asked.append(prompt)
            if answer is EOFError:
                raise EOFError
            return answer
        with pytest.raises(NotConfirmed, match=r"the first motion of franka:127.0.0.1 .* was not confirmed .*nothing moved"):
            ConfirmedRobot(robot, f"franka:{HOST} (fr3)", ask).execute(path)
    assert len(asked) == 3 and "Move it? [y/N]" in asked[0]
    _assert_still(robot.joints(), q0)
    confirmed = ConfirmedRobot(robot, f"franka:{HOST} (fr3)", lambda prompt: asked.append(prompt) or "yes")
    assert confirmed.execute(path).completed and confirmed.move_to(q0).completed
    assert len(asked) == 4  # asked once, before the first motion


@pytest.mark.xdist_group("franka_sim")
def test_calibrate_dry_run_reads_the_robot_and_calibrates_the_twin(sim, tmp_path):
    from bestview_drake.io.calibration_file import load_calibrated_X_ES
    from bestview_drake.cli import main

    q0 = _joints()
    assert main(["calibrate", str(_fr3_scenario(tmp_path)), "--robot", f"franka:{HOST}", "--dry-run", "--poses", "6",
                 "--render-size", "640", "360", "--out", str(tmp_path / "calib")]) == 0
    X_ES = load_calibrated_X_ES(tmp_path / "calib" / "calibration.yaml")
    assert np.linalg.norm(X_ES.translation() - [-0.02, 0.0, 0.05285]) < 0.01  # the twin's mounting, about
    _assert_still(_joints(), q0)


@pytest.mark.xdist_group("franka_sim")
def test_a_path_through_a_joint_limit_is_refused_before_anything_moves(sim):
    robot = _robot()
    q0 = robot.joints()
    beyond = np.r_[q0[:3], 0.05, q0[4:]]  # joint 4 of the FR3 stops at -0.1518 rad
    execution = robot.execute(np.array([q0, q0 + 0.1 * (beyond - q0), beyond]))
    assert not execution.completed and execution.configurations == 0
    assert "refused, nothing moved: waypoint 2 of 3: joint 4 at 0.0500 rad is beyond its limits" in execution.reason
    time.sleep(0.2)
    _assert_still(robot.joints(), q0)
    far = robot.execute(np.array([q0 + 0.1, q0]))  # a path that does not start where the robot is
    assert not far.completed and re.search(r"the path starts 0\.1\d* rad from where the robot is \(tolerance 0.01\)", far.reason)


@pytest.mark.xdist_group("franka_sim")
def test_a_robot_in_a_reflex_is_refused_and_nothing_moves(sim):
    import pylibfranka as pf

    from bestview_drake.hardware.franka import FrankaError

    robot = _robot()
    q0 = robot.joints()
    # A first command 0.2 rad from the robot, on the driver's own connection: a reflex, latched
    # (franka-sim starts every connection afresh, so the reflex must be on this one).
    control = robot._robot.start_joint_position_control(pf.ControllerMode.JointImpedance)
    with pytest.raises(pf.ControlException):
        for _ in range(20):
            control.readOnce()
            control.writeOnce(pf.JointPositions((q0 + [0.2, 0, 0, 0, 0, 0, 0]).tolist()))
    del control
    execution = robot.execute(np.array([robot.joints(), q0 + [0.1, 0, 0, 0, 0, 0, 0]]))
    assert not execution.completed and execution.configurations == 0
    assert execution.reason.startswith("refused, nothing moved: the robot is in mode Reflex (")
    assert "motion_generator" in execution.reason and "a reflex is latched" in execution.reason  # libfranka's error named
    with pytest.raises(FrankaError, match=r"franka:127.0.0.1: the robot is in mode Reflex .*; nothing moved$"):
        robot.check_ready()  # what connecting checks
    np.testing.assert_allclose(robot.joints(), q0, atol=2e-3)  # the reflex stopped it at once
    robot._robot.automatic_error_recovery()
    robot.check_ready()


@pytest.mark.xdist_group("franka_sim")
def test_the_sim_killed_mid_motion_gives_an_execution_with_the_reason(sim):
    robot = _robot(speed_factor=0.1)
    q0 = robot.joints()
    goal = q0 + [1.2, 0, 0, 0, 0, 0, 0]  # about 6 s at this speed: the kill lands mid-motion on a busy machine
    result = {}
    worker = threading.Thread(target=lambda: result.update(execution=robot.execute(np.array([q0, goal]))))
    worker.start()
    time.sleep(1.0)
    try:
        sim.kill()
        worker.join(timeout=30)
        assert not worker.is_alive()
        execution = result["execution"]
        assert not execution.completed and execution.configurations > 100
        assert execution.reason.startswith("network error after"), execution.reason
        assert 0 < abs(execution.q[0] - q0[0]) < 1.2  # stopped part of the way, and says so
        again = robot.execute(np.array([execution.q, q0]))
        assert not again.completed and "lost" in again.reason
    finally:
        sim.start()  # the next tests need it, whatever happened here


def _joints() -> np.ndarray:
    """The joints franka-sim reports, read on a connection closed at once."""
    robot = _robot()
    q = robot.joints()
    _OPEN.remove(robot)
    robot.close()
    gc.collect()
    return q


def _fr3_scenario(tmp_path: Path) -> Path:
    """The demo cell with an FR3 at franka-sim's home: no mapping scan."""
    import dataclasses

    from bestview_drake.paths import SCENES_DIR
    from bestview_drake.scenario import dump_scenario, load_scenario

    path = tmp_path / "fr3.yaml"
    if not path.is_file():
        scenario = load_scenario(SCENES_DIR / "demo.yaml", [{
            "robot": {"model": "fr3", "q_home": SIM_HOME},
            "inspection": {"scan": {"waypoints": []}, "motion": {"time_limit_s": 3.0}},
            "hardware": {"franka": {"realtime": "ignore", "reported_frame": "link7", "speed_factor": 0.5}}}])
        path.write_text(dump_scenario(dataclasses.replace(scenario)))
    return path


def _fr3_plan(tmp_path: Path) -> Path:
    from bestview_drake.online.manual_plan import write_manual_plan
    from bestview_drake.scenario import load_scenario

    plan = tmp_path / "plan"
    if not (plan / "views.csv").is_file():
        write_manual_plan(load_scenario(_fr3_scenario(tmp_path)), [(55, -116, 0.30), (55, -96, 0.29)], plan)
    return plan


@pytest.mark.xdist_group("franka_sim")
def test_inspect_on_franka_sim_with_the_twin_camera_gives_the_twin_s_verdict(sim, tmp_path, monkeypatch):
    from bestview_drake.cli import main
    from bestview_drake.hardware.record import MANIFEST
    from bestview_drake.online.verdict_file import load_verdict_json
    scenario, plan = _fr3_scenario(tmp_path), _fr3_plan(tmp_path)
    truth = tmp_path / "truth.yaml"  # demo_truth.yaml's part, 5 mm and 3 deg off (a fail), without its obstacle
    truth.write_text("part_X_WP:\n  translation: [0.503, 0.016, 0.0205]\n  rotation: !Rpy {deg: [0.0, 0.0, 33.0]}\n")
    truth = str(truth)
    common = ["inspect", str(scenario), "--plan", str(plan), "--truth", truth, "--no-meshcat"]
    q0 = _joints()
    # --dry-run: the twin alone, started where the robot is (franka-sim's home, the scenario's
    # q_home), plans and plays the motions; the robot stays.
    assert main([*common, "--robot", f"franka:{HOST}", "--dry-run", "--out", str(tmp_path / "twin")]) == 1
    _assert_still(_joints(), q0)
    # The real (simulated) robot moves, the twin renders where it reports itself.
    status = main([*common, "--robot", f"franka:{HOST}", "--camera", "twin", "--yes",
                   "--record", str(tmp_path / "rec"), "--out", str(tmp_path / "real")])
    twin, real = load_verdict_json(tmp_path / "twin" / "verdict.json"), load_verdict_json(tmp_path / "real" / "verdict.json")
    assert status == 1 and real.status == twin.status == "fail"
    assert real.deviation.distance_mm == pytest.approx(twin.deviation.distance_mm, abs=0.3)
    assert real.deviation.angle_deg == pytest.approx(twin.deviation.angle_deg, abs=0.1)
    assert np.max(np.abs(_joints() - q0)) > 0.1  # it moved
    steps = json.loads((tmp_path / "rec" / MANIFEST).read_text())["steps"]
    assert any(s["step"] == "capture" for s in steps) and all(s["completed"] for s in steps if s["step"] == "move")
    # Recorded on the robot, replayed: the same verdict.
    assert main(["inspect", str(scenario), "--plan", str(plan), "--replay", str(tmp_path / "rec"), "--no-meshcat",
                 "--out", str(tmp_path / "replay")]) == 1
    replay = load_verdict_json(tmp_path / "replay" / "verdict.json")
    assert replay.deviation.distance_mm == pytest.approx(real.deviation.distance_mm, abs=1e-9)
    # Home again for the next test.
    assert _robot().move_to(q0).completed


@pytest.mark.xdist_group("franka_sim")
def test_calibrate_on_franka_sim_with_the_twin_camera_gives_the_twin_s_mounting(sim, tmp_path):
    from bestview_drake.io.calibration_file import load_calibrated_X_ES
    from bestview_drake.cli import main

    scenario = str(_fr3_scenario(tmp_path))
    common = ["calibrate", scenario, "--poses", "4", "--render-size", "640", "360", "--pixel-noise", "0"]
    q0 = _joints()
    # The twin alone, started where the robot is (--dry-run: only read), then franka-sim moving.
    assert main([*common, "--robot", f"franka:{HOST}", "--dry-run", "--out", str(tmp_path / "twin")]) == 0
    assert main([*common, "--robot", f"franka:{HOST}", "--camera", "twin", "--yes", "--out", str(tmp_path / "real")]) == 0
    twin, real = (load_calibrated_X_ES(tmp_path / name / "calibration.yaml") for name in ("twin", "real"))
    assert np.max(np.abs(_joints() - q0)) > 0.1  # it moved
    # The same mounting: the arm ends within 1 mrad of each pose, the twin renders where it reports.
    assert np.linalg.norm(real.translation() - twin.translation()) < 5e-4
    assert np.degrees(real.rotation().InvertAndCompose(twin.rotation()).ToAngleAxis().angle()) < 0.05
    assert _robot().move_to(q0).completed


@pytest.mark.xdist_group("franka_sim")
def test_reconstruct_on_franka_sim_with_the_twin_camera_gives_the_twin_s_cloud(sim, tmp_path):
    from bestview_drake.cli import main

    scenario = str(_fr3_scenario(tmp_path))
    common = ["reconstruct", scenario, "--auto", "--scans", "2", "--no-mesh"]
    q0 = _joints()
    assert main([*common, "--robot", f"franka:{HOST}", "--dry-run", "--out", str(tmp_path / "twin")]) == 0
    assert main([*common, "--robot", f"franka:{HOST}", "--camera", "twin", "--yes", "--out", str(tmp_path / "real")]) == 0
    from scipy.spatial import cKDTree

    from bestview_drake.io.pointclouds import load_ply

    twin, real = (json.loads((tmp_path / name / "summary.json").read_text()) for name in ("twin", "real"))
    assert np.max(np.abs(_joints() - q0)) > 0.1  # it moved
    # The same scans: the flange where the twin put it (within 0.2 mm, 0.1 deg), as many points.
    assert len(real["scans"]) == len(twin["scans"]) == 2
    for a, b in zip(twin["scans"], real["scans"]):
        p_a, p_b = (np.array([s["X_BE"][k] for k in "xyz"]) for s in (a, b))
        q_a, q_b = (np.array([s["X_BE"][k] for k in ("qx", "qy", "qz", "qw")]) for s in (a, b))
        assert np.linalg.norm(p_a - p_b) < 2e-4 and np.degrees(2 * np.arccos(min(1.0, abs(q_a @ q_b)))) < 0.1
        assert b["points"] == pytest.approx(a["points"], rel=0.01)
    # The same cloud: each point's nearest in the other within a fraction of the 2 mm voxel.
    clouds = [load_ply(tmp_path / name / "scene.ply")[0] for name in ("twin", "real")]
    for p, q in (clouds, clouds[::-1]):
        distance = cKDTree(q).query(p)[0]
        assert np.median(distance) < 5e-4 and np.percentile(distance, 95) < 1.5e-3
    assert _robot().move_to(q0).completed
