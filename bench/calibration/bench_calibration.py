"""Benchmark of the hand-eye calibration: error against the twin's true mounting.

    .venv/bin/python bench/calibration/bench_calibration.py --out bench/calibration/results.md

Plans 25 poses around the tag on the demo scene and renders them once on the digital twin
(1280 x 720, the true mounting of equation 5.4), and detects the tag's corners in each image.
Then, for each pixel noise (0.1, 0.3, 1.0 px) and number of poses (5, 10, 15, 25), it draws
--trials seeded trials: a random subset of the poses (all of them for 25) and Gaussian noise on
each corner coordinate, estimates the tag poses (IPPE_SQUARE) and solves with every
cv2.calibrateHandEye method and the least-squares refinement. Reports the median and the 90th
percentile of the translation error (mm) and rotation error (deg) of X_ES against the truth.
Writes a Markdown file with the command that made it.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.calibration.detection import detect_corners, estimate_tag_pose
from bestview_drake.calibration.solve import METHODS, REFINED, HandEyeSample, calibrate
from bestview_drake.calibration.workflow import simulate_observations
from bestview_drake.errors import CalibrationError
from bestview_drake.geometry.poses import pose_error
from bestview_drake.io.atomic import write_text_atomic
from bestview_drake.paths import SCENES_DIR
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.scenario import overlay_of
from bestview_drake.scenario.calibration import calibration_settings

_log = logging.getLogger("bench.calibration")

POSES = (5, 10, 15, 25)
NOISES = (0.1, 0.3, 1.0)
ALL = (*METHODS, REFINED)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=SCENES_DIR / "demo.yaml")
    parser.add_argument("--trials", type=int, default=30, help="trials per (poses, noise) cell")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    logging.getLogger("bestview_drake.calibration.solve").setLevel(logging.WARNING)

    start = time.perf_counter()
    scenario = load_scenario(args.scenario)
    config = calibration_settings([overlay_of({"seed": args.seed, "poses.num_poses": max(POSES), "poses.max_candidates": 150})])
    simulated = simulate_observations(scenario, config)
    intrinsics, size = simulated.intrinsics, config.target.size_m
    detected = [(o, detect_corners(o.image, config.target.tag_id)) for o in simulated.observations]
    detected = [(o, c) for o, c in detected if c is not None]
    if len(detected) < max(POSES):
        _log.error("only %d of %d poses see the tag", len(detected), max(POSES))
        return 1
    setup_s = time.perf_counter() - start

    # errors[(n, noise)][method] -> list of (mm, deg); failures[(n, noise)] -> count
    errors, failures = {}, {}
    for k_noise, noise in enumerate(NOISES):
        for n in POSES:
            cell = errors.setdefault((n, noise), {m: [] for m in ALL})
            failures[(n, noise)] = 0
            for trial in range(args.trials):
                rng = np.random.default_rng([args.seed, k_noise, n, trial])
                subset = np.sort(rng.choice(len(detected), n, replace=False))
                samples = []
                for index in subset:
                    observation, corners = detected[index]
                    noisy = corners + rng.normal(0.0, noise, corners.shape)
                    X_CT, _ = estimate_tag_pose(noisy, intrinsics, size)
                    samples.append(HandEyeSample(observation.name, observation.X_BE, X_CT, noisy))
                try:
                    result = calibrate(samples, intrinsics, size, pose(config.X_SC))
                except CalibrationError as e:
                    failures[(n, noise)] += 1
                    _log.warning("n=%d noise=%.1f trial %d: %s", n, noise, trial, e)
                    continue
                for method, estimate in result.estimates.items():
                    dp, dr = pose_error(estimate.X_ES, simulated.X_ES_true)
                    cell[method].append((1000 * dp, dr))
            _log.info("noise %.1f px, %d poses: %d trials", noise, n, args.trials)
    total_s = time.perf_counter() - start

    text = _markdown(args, errors, failures, len(detected), setup_s, total_s)
    if args.out:
        write_text_atomic(args.out, text)
        _log.info("written %s", args.out)
    else:
        sys.stdout.write(text)
    return 0


def _stats(values) -> tuple[str, str]:
    if not values:
        return "-", "-"
    v = np.array(values)
    mm, deg = v[:, 0], v[:, 1]
    return (f"{np.median(mm):.3g} ({np.quantile(mm, 0.9):.3g})", f"{np.median(deg):.3g} ({np.quantile(deg, 0.9):.3g})")


def _table(title: str, rows, errors) -> list[str]:
    lines = [f"### {title}", "", "| " + " | ".join(["", *ALL]) + " |", "|" + "---|" * (len(ALL) + 1)]
    for label, key in rows:
        cells = [_stats(errors[key][m]) for m in ALL]
        lines.append(f"| {label} | " + " | ".join(f"{t} mm<br>{r} deg" for t, r in cells) + " |")
    return [*lines, ""]


def _markdown(args, errors, failures, n_detected, setup_s, total_s) -> str:
    command = "python bench/calibration/bench_calibration.py " + " ".join(sys.argv[1:])
    lines = [
        "# Hand-eye calibration benchmark",
        "",
        f"Made by `{command}`",
        f"on {platform.node() or 'unknown'} ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores), Python {platform.python_version()}; setup (planning 25 poses, "
        f"rendering, detection) {setup_s:.1f} s, total {total_s:.1f} s.",
        "",
        "Digital twin of `scenes/demo.yaml`: the poses are planned with the analytic mounting "
        "(equation 4.5), the D415 colour images (1280 x 720) are rendered with the true one "
        "(equation 5.4). Tag: tag36h11 id 0, 80 mm, flat on the table at (0.30, 0.42, 0) m. "
        f"{n_detected} poses rendered; the tag's corners are detected once (edge refinement: "
        "within 0.01 px RMS of their true projection), then each trial draws a random subset "
        "of the poses (all 25 for 25) and Gaussian noise of the given standard deviation on "
        f"every corner coordinate. {args.trials} trials per cell, seed {args.seed}.",
        "",
        "Each cell: error of X_ES against the true mounting, translation (mm) and rotation (deg), "
        "as the median (90th percentile) over the trials. `tsai` ... `daniilidis`: "
        "cv2.calibrateHandEye from all pairs of poses; `refined`: the least-squares refinement of "
        "the corners' reprojection error over all poses, started from the best of them.",
        "",
    ]
    lines += _table("Against the number of poses, at 0.3 px", [(f"{n} poses", (n, 0.3)) for n in POSES], errors)
    lines += _table("Against the pixel noise, with 15 poses", [(f"{s} px", (15, s)) for s in NOISES], errors)
    lines += _table(
        "All cells", [(f"{n} poses, {s} px", (n, s)) for s in NOISES for n in POSES], errors)
    failed = {k: v for k, v in failures.items() if v}
    lines.append(
        "Trials refused by the solve (too little rotation between the poses): "
        + (", ".join(f"{n} poses at {s} px: {v}" for (n, s), v in failed.items()) if failed else "none")
        + "."
    )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
