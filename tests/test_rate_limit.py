"""Lost cycles on the Franka's command stream (hardware/rate_limit.py): the FCI extrapolates its
reference with the acceleration frozen while no command comes; a command taken from the
trajectory at the robot's time then breaks the jerk limit by orders of magnitude, and the
catch-up brings it back within every limit and onto the trajectory."""

import numpy as np

from bestview_drake.hardware.rate_limit import DELTA_T, CatchUp, rates
from bestview_drake.hardware.trajectory import JointTrajectory
from bestview_drake.station.arms import ARMS

FR3 = ARMS["fr3"]


def _run(gaps: dict[int, int], catch_up: bool):
    """Streams a 0.4 rad move on every joint (speed factor 0.5) as the driver does, the FCI's
    reference extrapolated through `gaps` ({cycle: cycles lost}). Returns the worst rates of the
    commands the FCI received (velocity, acceleration, jerk, over the limits: < 1 is within), the
    largest distance from the trajectory in the last 100 ms, and the commands caught up."""
    q0 = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
    trajectory = JointTrajectory(np.vstack([q0, q0 + 0.4]), FR3.velocity, FR3.acceleration, FR3.jerk, 0.5,
                                 FR3.lower, FR3.upper, FR3.envelope)
    follower = CatchUp(FR3.acceleration, FR3.jerk)
    q, dq, ddq = q0.copy(), np.zeros(7), np.zeros(7)
    worst, t, cycle, late = np.zeros(3), 0.0, 0, 0.0
    while t < trajectory.duration + 0.3:
        lost = gaps.get(cycle, 0)
        for _ in range(lost):  # the FCI goes on without commands: acceleration frozen
            dq = dq + ddq * DELTA_T
            q = q + dq * DELTA_T
        t += (1 + lost) * DELTA_T
        command = trajectory.at(t)
        lower, upper = FR3.envelope.bounds(q, FR3.velocity)
        if catch_up:
            command = follower.command(command, lambda: trajectory.state_at(t)[1:], q, dq, ddq, lower, upper,
                                       lost=lost > 0)
        v, a, j = rates(command, q, dq, ddq)
        worst = np.maximum(worst, [np.max(np.abs(v) / FR3.velocity), np.max(np.abs(a) / FR3.acceleration),
                                   np.max(np.abs(j) / FR3.jerk)])
        q, dq, ddq = command, v, a
        if t > trajectory.duration + 0.2:
            late = max(late, float(np.max(np.abs(q - trajectory.at(t)))))
        cycle += 1
    return worst, late, follower.caught


def test_a_stream_without_gaps_is_sent_as_is():
    worst, late, caught = _run({}, catch_up=True)
    assert caught == 0 and np.all(worst < 1.0) and late < 1e-9


def test_lost_cycles_break_the_jerk_limit_and_the_catch_up_keeps_every_limit():
    gaps = {150: 3, 300: 12, 420: 5, 700: 19}  # in the accelerating, cruising and braking phases
    raw, _, _ = _run(gaps, catch_up=False)
    assert raw[2] > 20.0  # the jerk of the resumed commands, unlimited: the reflex franka-sim raised
    worst, late, caught = _run(gaps, catch_up=True)
    assert caught > 0
    assert np.all(worst < 1.0), worst  # velocity, acceleration and jerk within the FCI's limits
    assert late < 1e-6  # back on the trajectory, and at rest on its end (no ringing)


def test_a_stopped_motion_resumes_from_where_it_stopped_on_its_path():
    from bestview_drake.hardware.franka import remaining_path

    waypoints = np.array([[0.0] * 7, [0.4] + [0.0] * 6, [0.4, 0.3] + [0.0] * 5])
    q = np.array([0.4, 0.1001] + [0.0] * 5)  # on the second segment
    rest = remaining_path(waypoints, q, 1e-3)
    assert np.allclose(rest, [q, waypoints[2]])
    q = np.array([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0005])  # on the first, within the tolerance
    assert np.allclose(remaining_path(waypoints, q, 1e-3), [q, waypoints[1], waypoints[2]])
    assert remaining_path(waypoints, np.array([0.2, 0.05] + [0.0] * 5), 1e-3) is None  # off the path
