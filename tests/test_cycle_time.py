"""Motion times under the arm's limits (planning/motion_time.py) and a route's cycle time
(planning/cycle_time.py)."""

import math

import numpy as np
import pytest

from bestview_drake.hardware.trajectory import JointLimitError
from bestview_drake.planning.cycle_time import cycle_time
from bestview_drake.planning.motion_time import motion_times, path_time, straight_path
from bestview_drake.station.arms import ARMS

PANDA = ARMS["panda"]
HOME = np.array([0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398])


def _moved(joint: int, distance: float) -> np.ndarray:
    q = HOME.copy()
    q[joint] += distance
    return q


def test_a_short_move_is_limited_by_acceleration_a_long_one_by_velocity():
    # 0.1 rad of joint 1: bang-bang acceleration 2 sqrt(d / a) = 0.163 s, plus at most the jerk ramps.
    short = path_time(straight_path(HOME, _moved(0, 0.1)), PANDA, 1.0)
    bang = 2 * math.sqrt(0.1 / 15.0)
    assert bang <= short <= bang + 4 * 15.0 / 7500.0
    # 2 rad at half speed: cruise at 1.0875 rad/s, 7.5 rad/s^2: d / v + v / a = 1.984 s (+ the ramps).
    long = path_time(straight_path(HOME, _moved(0, 2.0)), PANDA, 0.5)
    v, a = 0.5 * 2.175, 0.5 * 15.0
    assert long == pytest.approx(2.0 / v + v / a, abs=0.01)


def test_the_slowest_joint_sets_the_pace():
    one = path_time(straight_path(HOME, _moved(0, 0.3)), PANDA, 1.0)   # joint 1: 15 rad/s^2
    two = path_time(straight_path(HOME, _moved(1, 0.3)), PANDA, 1.0)   # joint 2: 7.5 rad/s^2
    both = HOME.copy()
    both[[0, 1]] += 0.3
    assert two > 1.3 * one
    assert path_time(straight_path(HOME, both), PANDA, 1.0) == pytest.approx(two, rel=1e-6)


def test_a_path_beyond_the_limits_is_refused():
    with pytest.raises(JointLimitError, match="joint 4"):
        path_time(straight_path(HOME, _moved(3, 3.0)), PANDA, 1.0)


def test_motion_times_with_a_blocked_pair_and_a_detour():
    q = np.array([HOME, _moved(0, 0.5), _moved(0, -0.5), _moved(1, 0.3)])
    detour = _moved(2, 0.4)

    def planner(a, b):
        if np.allclose(a, q[1]) and np.allclose(b, q[2]) or np.allclose(a, q[2]) and np.allclose(b, q[1]):
            return np.vstack([a, detour, b])  # the straight line is "blocked": around through joint 3
        if np.allclose(b, q[3]) and np.allclose(a, q[2]):
            return None
        return straight_path(a, b)

    times, paths = motion_times(q, PANDA, 0.5, planner)
    assert np.allclose(times, times.T) and np.all(np.diag(times) == 0)
    assert times[2, 3] == np.inf and (2, 3) not in paths
    assert times[1, 2] == pytest.approx(path_time(np.vstack([q[1], detour, q[2]]), PANDA, 0.5))
    assert times[1, 2] > path_time(straight_path(q[1], q[2]), PANDA, 0.5)
    assert paths[(0, 1)].shape == (2, 7)


def test_the_cycle_adds_motion_settle_capture_and_match():
    times = np.array([[0, 1.0, 2.0], [1.0, 0, 0.5], [2.0, 0.5, 0]])
    cycle = cycle_time([2, 1], times, match_s=[0.2, 0.3], settle_s=0.25, capture_s=0.1)
    assert [v.motion_s for v in cycle.views] == [2.0, 0.5] and cycle.return_s == 1.0
    assert cycle.views[0].total_s == pytest.approx(2.0 + 0.25 + 0.1 + 0.2)
    assert cycle.total_s == pytest.approx(3.5 + 2 * 0.35 + 0.5)
    assert cycle.motion_s == pytest.approx(3.5)
    rows = cycle.as_rows()
    assert [r["node"] for r in rows] == [2, 1, 0]
    assert rows[1]["start_s"] == pytest.approx(2.55) and rows[2]["start_s"] == pytest.approx(2.55 + 0.5 + 0.35 + 0.3)
    with pytest.raises(ValueError, match="one match time per stop"):
        cycle_time([1], times, [0.1, 0.2], 0.2, 0.1)


def test_the_fr3_is_timed_as_its_driver_times_it():
    from bestview_drake.hardware.trajectory import JointTrajectory

    fr3 = ARMS["fr3"]
    q_a = np.clip(HOME, fr3.lower + 0.1, fr3.upper - 0.1)
    q_b = q_a.copy()
    q_b[0] = fr3.upper[0] - 0.05  # towards joint 1's limit, where the envelope slows it
    driver = JointTrajectory(straight_path(q_a, q_b), fr3.velocity, fr3.acceleration, fr3.jerk, 0.5, fr3.lower,
                             fr3.upper, fr3.envelope)
    assert path_time(straight_path(q_a, q_b), fr3, 0.5) == pytest.approx(driver.duration, rel=1e-9)
    unlimited = JointTrajectory(straight_path(q_a, q_b), fr3.velocity, fr3.acceleration, fr3.jerk, 0.5, fr3.lower,
                                fr3.upper)
    assert driver.duration > 1.3 * unlimited.duration  # the envelope counts here (3.78 s against 2.32 s)
