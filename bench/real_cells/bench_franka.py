"""Benchmark of the Franka driver on franka-sim: how far the arm ends from its goals, how long the
motions take against their ruckig plans, how often a motion is stopped.

    .venv/bin/python bench/real_cells/bench_franka.py --trials 20 --out bench/real_cells/results.md

Starts franka-sim (`.venv-franka-sim`, `FR3_MJCF`; as tests/test_franka.py) with its motion-limit
checks on, connects the driver (FR3, realtime ignore, reported frame link7) and, per speed
factor (0.2, 0.5) and seed, executes a path of 3 random waypoints (each joint drawn within
0.5 rad of franka-sim's home, inside the FR3's limits) and returns home. Reports per speed
factor: the final error per joint (median and max over the motions, mrad), the motion's wall
time over its trajectory's duration, the cycles streamed and the motions stopped (with why).
After each motion home it also waits --idle-s and reads the joints again: franka-sim's own hold of
where the driver left the arm (no client in control). Writes a Markdown table with the command
that made it.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bestview_drake.hardware.franka import FrankaRobot  # noqa: E402
from bestview_drake.hardware.trajectory import JointTrajectory  # noqa: E402
from bestview_drake.io.atomic import write_text_atomic  # noqa: E402
from bestview_drake.scenario.hardware import FrankaConfig  # noqa: E402
from bestview_drake.station.arms import ARMS  # noqa: E402

_log = logging.getLogger("bench.real_cells")
HOME = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
SPEEDS = (0.2, 0.5)


def start_sim(mjcf: Path, log: Path) -> subprocess.Popen:
    import pylibfranka as pf

    process = subprocess.Popen([str(ROOT / ".venv-franka-sim" / "bin" / "python"), "-m", "franka_sim.run_server",
                                "--physics", "mujoco", "--no-gripper", "--enforce-motion-limits"],
                               stdout=open(log, "w"), stderr=subprocess.STDOUT, env=dict(os.environ, FR3_MJCF=str(mjcf)),
                               start_new_session=True)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            pf.Robot("127.0.0.1", pf.RealtimeConfig.kIgnore).read_once()
            return process
        except Exception:
            time.sleep(0.5)
    os.killpg(process.pid, signal.SIGKILL)
    raise SystemExit(f"franka-sim did not start: {log.read_text()[-2000:]}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--idle-s", type=float, default=1.0, help="wait after each motion home, then read again")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "real_cells" / "results.md")
    parser.add_argument("--mjcf", type=Path, default=Path(os.environ.get("FR3_MJCF", ROOT.parent / "shared" / "robots" /
                                                                         "fr3_nomesh.xml")))
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    logging.getLogger("bestview_drake.hardware.franka").setLevel(logging.WARNING)
    spec = ARMS["fr3"]
    log = Path(tempfile.mkdtemp(prefix="bench-franka-")) / "sim.log"
    process = start_sim(args.mjcf, log)
    rows = []
    started = time.monotonic()
    try:
        for speed in SPEEDS:
            config = FrankaConfig(realtime="ignore", reported_frame="link7", speed_factor=speed)
            robot = FrankaRobot("127.0.0.1", spec, config)
            errors, ratios, cycles, stopped, holds, idle = [], [], [], [], [], []
            for seed in range(args.trials):
                rng = np.random.default_rng([25, seed])
                waypoints = np.clip(HOME + rng.uniform(-0.5, 0.5, (3, 7)), spec.lower + 0.05, spec.upper - 0.05)
                for path in (np.vstack([robot.joints(), waypoints]), np.vstack([waypoints[-1], HOME])):
                    path[0] = robot.joints()
                    planned = JointTrajectory(path, spec.velocity, spec.acceleration, spec.jerk, speed, spec.lower,
                                              spec.upper, spec.envelope).duration  # as the driver times it
                    t0 = time.monotonic()
                    execution = robot.execute(path)
                    wall = time.monotonic() - t0
                    if not execution.completed and not execution.reason.startswith("the robot ended"):
                        stopped.append(execution.reason.split(":")[0] + ": " + execution.reason.split("[")[-1][:60])
                        robot.check_ready() if "reflex" not in execution.reason else robot._robot.automatic_error_recovery()
                        continue
                    errors.append(np.abs(robot.joints() - path[-1]))
                    ratios.append(wall / planned)
                    cycles.append(execution.configurations / planned / 1000)
                    holds.append(execution.configurations / 1000 - planned)  # about: 1 kHz cycles
                    if np.array_equal(path[-1], HOME):
                        time.sleep(args.idle_s)
                        idle.append(np.abs(robot.joints() - HOME))
                _log.info("speed %g, seed %d: %d motions, %d stopped", speed, seed, len(errors), len(stopped))
            errors = np.array(errors) * 1e3
            rows.append((speed, len(errors) + len(stopped), errors, np.array(ratios), np.array(cycles), stopped,
                         np.array(holds), np.array(idle) * 1e3))
            robot.close()
    finally:
        os.killpg(process.pid, signal.SIGINT)
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
    minutes = (time.monotonic() - started) / 60
    lines = [
        "# The Franka driver on franka-sim (FR3)", "",
        f"Made by `.venv/bin/python bench/real_cells/bench_franka.py --trials {args.trials} --out {args.out.relative_to(ROOT) if args.out.is_relative_to(ROOT) else args.out}` "
        f"({minutes:.1f} min on {os.cpu_count()} shared cores, {platform.python_version()}; franka-sim with "
        "`--enforce-motion-limits`, the driver at realtime ignore).", "",
        f"Per speed factor: {args.trials} seeds x 2 motions (3 random waypoints within 0.5 rad of home, then home). "
        "Final error |q - goal| when the driver lets go (the goal held until every joint is within 0.2 mrad and "
        "still, at most settle_s 1): median and max over the motions, mrad, joints 1-7. "
        "Hold: the cycles streamed past the trajectory's duration (1 kHz), s. "
        f"Idle: max |q - home| over the motions home after {args.idle_s:g} s more without a client (franka-sim's own "
        "hold), mrad, joints 1-7. "
        "Wall / planned: the motion's wall time (streaming, the hold, reading it back) over its ruckig duration. "
        "Commands / ms: the commands streamed (the hold included) per millisecond of the trajectory.", "",
        "| speed factor | motions | median error j1..j7 (mrad) | max error j1..j7 (mrad) | hold s (median, max) "
        f"| idle {args.idle_s:g} s max j1..j7 (mrad) | wall / planned (median, max) | commands / ms (median) | stopped |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for speed, count, errors, ratios, cycles, stopped, holds, idle in rows:
        median = " ".join(f"{v:.2f}" for v in np.median(errors, axis=0)) if len(errors) else "-"
        worst = " ".join(f"{v:.2f}" for v in errors.max(axis=0)) if len(errors) else "-"
        idle_worst = " ".join(f"{v:.2f}" for v in idle.max(axis=0)) if len(idle) else "-"
        lines.append(f"| {speed:g} | {count} | {median} | {worst} | {np.median(holds):.2f}, {holds.max():.2f} | "
                     f"{idle_worst} | {np.median(ratios):.2f}, {ratios.max():.2f} | "
                     f"{np.median(cycles):.2f} | {len(stopped)}{': ' + '; '.join(sorted(set(stopped))) if stopped else ''} |")
    lines += ["", "franka-sim's joint-7 servo (KD 200 N m s/rad at its 1 ms step on 0.074 kg m^2: kd dt / I = 2.7, past "
              "the explicit step's bound of 2) oscillates at 500 Hz against its 12 N m limit, so its stiffness averages "
              "away and the joint wanders up to about 2 mrad from whatever it is told to hold. The driver's hold "
              "(`hardware/settle.py`: the goal plus a bounded, acceleration-limited integral of the remaining error) "
              "brings every joint within `goal_tolerance_rad` 1 mrad before it lets go; the idle column is the "
              "sim's own hold afterwards, which no client command reaches.", ""]
    write_text_atomic(args.out, "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
