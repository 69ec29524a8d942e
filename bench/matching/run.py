"""Benchmark of the surface matcher against OpenCV's PPF on simulated D415 scans.

    .venv/bin/python bench/matching/run.py --out bench/matching

For each part (the demo part in the demo cell, and the two shapes of parts.py mounted at the same
spot) every reachable view of an n x n grid on the view sphere (table 6.1) is scanned by the
station's RgbdSensor with the D400 effects on. The ground truth is the part's nominal pose; the
visible fraction is the share of the model's dense samples the ideal depth image sees. Each backend
matches the world-frame cloud cropped to the region of interest around the nominal part (the
offline planner's use); ours also matches the whole 1280 x 720 cloud of every `--full-every`-th
view. Writes results.md (the tables, with the command), score_surface.png (score over the demo's
phi/theta grid, like the thesis's figure 6.8) and views.csv (one row per view and backend).

A quicker recall check matches only the views of an earlier views.csv that see enough of the part
(no figure then):

    .venv/bin/python bench/matching/run.py --backends ppf --only-views bench/matching/views.csv --min-visible 0.1 --out OUT
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import logging
import math
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from parts import write_scenarios  # noqa: E402

from bestview_drake.geometry.viewpoints import sphere_grid  # noqa: E402
from bestview_drake.io.meshes import load_mesh  # noqa: E402
from bestview_drake.paths import SCENES_DIR  # noqa: E402
from bestview_drake.perception import metrics  # noqa: E402
from bestview_drake.perception.backends import make_backend  # noqa: E402
from bestview_drake.perception.matcher import match_surface, nominal_roi  # noqa: E402
from bestview_drake.perception.model import build_model  # noqa: E402
from bestview_drake.perception.visibility import visible_in_depth  # noqa: E402
from bestview_drake.planning.reachability import ReachabilityChecker  # noqa: E402
from bestview_drake.scenario import load_scenario, pose  # noqa: E402
from bestview_drake.sensing.scan import take_scan  # noqa: E402
from bestview_drake.station.builder import camera_model, make_station  # noqa: E402
from bestview_drake.views import view_sphere  # noqa: E402

_log = logging.getLogger("bench.matching")

BINS = ((0.0, 0.1), (0.1, 0.3), (0.3, 1.01))
FALSE_POSITIVE_SCORE = 0.3
GOOD_ADD_REL = 0.1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder for results.md, score_surface.png, views.csv")
    parser.add_argument("--work", type=Path, default=Path("out/bench_matching"), help="folder for the extra part meshes")
    parser.add_argument("--grid", type=int, default=20, help="n x n views of the demo part (default 20, table 6.1)")
    parser.add_argument("--other-grid", type=int, default=10, help="n x n views of each other part (default 10)")
    parser.add_argument("--backends", default="ppf,opencv,fpfh,ppf@1.0",
                        help="comma-separated backends, NAME or NAME@ROI_RADIUS_REL (default ppf,opencv,fpfh,ppf@1.0)")
    parser.add_argument("--full-every", type=int, default=10, help="match the whole cloud of every k-th view (ours)")
    parser.add_argument("--only-views", type=Path, default=None,
                        help="match only the views of this views.csv that see >= --min-visible of the part (no figure)")
    parser.add_argument("--min-visible", type=float, default=0.3, help="with --only-views (default 0.3)")
    parser.add_argument("--from-csv", type=Path, default=None,
                        help="redo the report and the figure from a folder's views.csv and training.csv")
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    backends = args.backends.split(",")
    if args.from_csv:
        rows, training = _read_csv(args.from_csv / "views.csv"), _read_csv(args.from_csv / "training.csv")
        backends = list(dict.fromkeys(t["backend"] for t in training))
    else:
        rows, training = [], []
        scenarios = {"demo_part": SCENES_DIR / "demo.yaml", **write_scenarios(args.work)}
        for part, path in scenarios.items():
            grid_n = args.grid if part == "demo_part" else args.other_grid
            part_rows, part_training = _run_part(part, path, grid_n, backends, args.full_every,
                                                 _selected(args.only_views, args.min_visible, part))
            rows += part_rows
            training += part_training
        for t in training:
            t.update(command=_command(), load=os.getloadavg()[0])
    demo = [r for r in rows if r["part"] == "demo_part"]
    surfaces = None if args.only_views else _surfaces(demo, int(round(math.sqrt(len({r["view"] for r in demo})))), backends)
    text = _report(rows, training, backends, args)
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "results.md").write_text(text)
        _write_csv(args.out / "views.csv", rows)
        _write_csv(args.out / "training.csv", training)
        if surfaces:
            _plot(surfaces, args.out / "score_surface.png")
    return 0


def _selected(views_csv: Path | None, min_visible: float, part: str) -> set[int] | None:
    """The view indices of `part` in an earlier views.csv that see >= min_visible; None = all views."""
    if views_csv is None:
        return None
    with views_csv.open() as f:
        return {int(r["view"]) for r in csv.DictReader(f) if r["part"] == part and r["backend"] == "ppf"
                and float(r["visible"]) >= min_visible}


def _run_part(part: str, path: Path, grid_n: int, backends: list[str], full_every: int, only: set[int] | None):
    scenario = load_scenario(path)
    mesh = load_mesh(Path(scenario.part.file), units=scenario.part.units, field="part.file", source=path)
    X_WP = pose(scenario.part.X_WP).GetAsMatrix4()
    diagram = make_station(scenario)
    context = diagram.CreateDefaultContext()
    checker = ReachabilityChecker(diagram, scenario.reachability, scenario.robot.q_home, scenario.seed)
    sphere = view_sphere(scenario)
    camera = camera_model(scenario)
    ideal_port = diagram.GetOutputPort("camera.depth_image_ideal")
    models, matchers, training = {}, {}, []
    for name in backends:
        backend, _, radius = name.partition("@")
        config = dataclasses.replace(scenario.matching, backend=backend)
        if radius:
            config = dataclasses.replace(config, roi_radius_rel=float(radius))
        start = time.perf_counter()
        model = build_model(mesh, config)
        build_s = time.perf_counter() - start
        matcher = make_backend(model, config)
        train_s = getattr(matcher, "train_time_s", build_s)
        models[name], matchers[name] = (model, config), matcher
        training.append({"part": part, "backend": name, "train_s": train_s, "diameter_mm": 1000 * model.diameter_m,
                         "model_points": len(model.p_PM)})
        _log.info("%s %s: trained in %.2f s", part, name, train_s)
    rows = []
    grid = sphere_grid(sphere.limits, grid_n, grid_n)
    reachable = 0
    for index, (phi, theta) in enumerate(grid):
        if only is not None and index not in only:
            continue
        X_WS = sphere.sensor_pose(phi, theta)
        reach = checker.check(X_WS)
        base = {"part": part, "view": index, "phi_deg": math.degrees(phi), "theta_deg": math.degrees(theta),
                "reachable": reach.reachable}
        if not reach.reachable:
            rows.append({**base, "backend": ""})
            continue
        reachable += 1
        scan = take_scan(diagram, context, reach.q)
        ideal = ideal_port.Eval(context).data[:, :, 0]
        X_SW = scan.X_WS.inverse().GetAsMatrix4()
        any_model = next(iter(models.values()))[0]
        X_SP = X_SW @ X_WP
        p_SM = any_model.p_PD @ X_SP[:3, :3].T + X_SP[:3, 3]
        visible = visible_in_depth(p_SM, any_model.n_PD @ X_SP[:3, :3].T, ideal, camera.K, 0.002)
        base.update(visible=float(visible.mean()), points=len(scan.p_WQ))
        p_WV = scan.X_WS.translation()
        for name in backends:
            model, config = models[name]
            roi = nominal_roi(model, X_WP, config)
            match = match_surface(model, scan.p_WQ, None, p_WV, config, roi, matchers[name])
            row = {**base, "backend": name, **_errors(match.X_CP, X_WP, model), "score": match.score,
                   "score_visible": match.score_visible, "votes": match.votes, "hypotheses": match.hypotheses,
                   "time_s": match.time_s, "full_time_s": math.nan}
            if name == "ppf" and reachable % full_every == 1:
                full = match_surface(model, scan.p_WQ, None, p_WV, config, None, matchers[name])
                row.update(full_time_s=full.time_s, full_ok=_errors(full.X_CP, X_WP, model)["ok"])
            rows.append(row)
        if reachable % 10 == 1:
            _log.info("%s: view %d/%d, %d reachable; last: visible %.2f, %s", part, index + 1, len(grid), reachable,
                      base["visible"], ", ".join(f"{r['backend']} ok={r['ok']} t={r['time_s']:.2f}s"
                                                 for r in rows[-len(backends):]))
    return rows, training


def _errors(X_est: np.ndarray, X_gt: np.ndarray, model) -> dict:
    add = metrics.add(X_est, X_gt, model.p_PD)
    return {"add_mm": 1000 * add, "ok": add < GOOD_ADD_REL * model.diameter_m,
            "te_mm": 1000 * metrics.translation_error(X_est[:3, 3], X_gt[:3, 3]),
            "re_deg": metrics.rotation_error_deg(X_est[:3, :3], X_gt[:3, :3]),
            "mssd_mm": 1000 * metrics.mssd(X_est, X_gt, model.p_PD)}


def _median(values) -> str:
    values = [v for v in values if not (isinstance(v, float) and math.isnan(v))]
    return f"{np.median(values):.2f}" if values else "-"


def _command() -> str:
    return ".venv/bin/python bench/matching/run.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def _report(rows, training, backends, args) -> str:
    matched = [r for r in rows if r.get("backend")]
    command = training[0].get("command", _command()) if training else _command()
    load = training[0].get("load", math.nan) if args.from_csv and training else os.getloadavg()[0]
    lines = [
        "# Surface matching benchmark", "",
        f"Command: `{command}`" + (f" (this report redone from its CSV files by `{_command()}`)" if args.from_csv else ""),
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
        f"load average at the end of the run {load:.2f} (1 min): other work shared the 2 cores, so the match times "
        "here are inflated; see timing.md for times on a quieter machine.", "",
        "Simulated D415 scans (1280 x 720, D400 noise on) from the reachable views of an n x n grid on the view "
        "sphere of table 6.1; ground truth is the part's nominal pose. Each backend matches the world cloud "
        "cropped to the region of interest, a sphere of radius `roi_radius_rel` x d around the nominal part centre "
        "(0.75 d; `ppf@1.0`: ours with 1.0 d). FPFH's training time is its model features'. "
        "Recall: ADD < 0.1 d. Errors and times are medians over all views of the row. "
        "Visible: share of the part's surface samples the ideal depth image sees. A view where nothing is found "
        "counts as a miss at the identity pose (te about 500 mm in the hidden rows).", "",
        "| part | visible | views | backend | recall | te mm | re deg | MSSD mm | match s | score |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    parts = list(dict.fromkeys(r["part"] for r in matched))
    groups = [(part, low, high) for part in parts for low, high in BINS] + [("all parts", 0.3, 1.01)]
    figures = {}
    for part, low, high in groups:
        for name in backends:
            sel = [r for r in matched if r["backend"] == name and low <= r["visible"] < high
                   and (part == "all parts" or r["part"] == part)]
            if not sel:
                continue
            label = f">= {low:.0%}" if high > 1 else f"{low:.0%}-{high:.0%}"
            row = {"recall": np.mean([r["ok"] for r in sel]), "te mm": np.median([r["te_mm"] for r in sel]),
                   "re deg": np.median([r["re_deg"] for r in sel]), "MSSD mm": np.median([r["mssd_mm"] for r in sel]),
                   "match s": np.median([r["time_s"] for r in sel])}
            figures[(part, label, name)] = row
            lines.append(f"| {part} | {label} | {len(sel)} | {name} | {row['recall']:.1%} | {row['te mm']:.2f} | "
                         f"{row['re deg']:.2f} | {row['MSSD mm']:.2f} | {row['match s']:.2f} | "
                         f"{_median([r['score'] for r in sel])} |")
    if "opencv" in backends and "ppf" in backends:
        better = [f"{part} {label}: {key} {row[key]:.3g} vs ours {figures[(part, label, 'ppf')][key]:.3g}"
                  for (part, label, name), row in figures.items() if name == "opencv"
                  for key in row if (row[key] > figures[(part, label, "ppf")][key] if key == "recall"
                                     else row[key] < figures[(part, label, "ppf")][key])]
        lines += ["", "Where OpenCV's PPF beats ours (same rows): " + ("; ".join(better) if better else "nowhere") + "."]
    lines += ["", "| part | backend | d mm | model points | training s |", "|---|---|---|---|---|"]
    lines += [f"| {t['part']} | {t['backend']} | {t['diameter_mm']:.1f} | {t['model_points']} | {t['train_s']:.2f} |"
              for t in training]
    full = [r for r in matched if r["backend"] == "ppf" and not math.isnan(r["full_time_s"])]
    if full:
        seen = [r for r in full if r["visible"] >= 0.3]
        lines += ["", f"Ours on the whole 1280 x 720 cloud (no region of interest), every {args.full_every}-th reachable "
                  f"view, {len(full)} views (median {int(np.median([r['points'] for r in full]))} valid points): median "
                  f"{_median([r['full_time_s'] for r in full])} s; recall {sum(r['full_ok'] for r in seen)} of {len(seen)} "
                  f"on the views that see >= 30 %, {sum(r['full_ok'] for r in full)} of {len(full)} on all."]
    lines += ["", f"False positives (score >= {FALSE_POSITIVE_SCORE} but ADD >= 0.1 d), all parts and views:"]
    for name in backends:
        sel = [r for r in matched if r["backend"] == name]
        fp = [r for r in sel if r["score"] >= FALSE_POSITIVE_SCORE and not r["ok"]]
        high = [r for r in sel if r["score"] >= FALSE_POSITIVE_SCORE]
        lines.append(f"- {name}: {len(fp)} of {len(high)} views scoring >= {FALSE_POSITIVE_SCORE} "
                     f"({len(sel)} views matched).")
    lines.append("")
    return "\n".join(lines)


def _surfaces(rows, grid_n: int, backends: list[str]) -> dict:
    shape = (grid_n, grid_n)
    surfaces = {}
    for name in backends:
        score, votes, wrong = np.full(shape, np.nan), np.full(shape, np.nan), np.zeros(shape, bool)
        visible = np.full(shape, np.nan)
        for r in rows:
            if r.get("backend") == name:
                i, j = divmod(r["view"], grid_n)
                score[i, j], votes[i, j], visible[i, j] = r["score"], r["votes"], r["visible"]
                wrong[i, j] = r["hypotheses"] > 0 and not r["ok"]
        surfaces[name] = (score, votes, wrong)
        surfaces["visible"] = visible
    surfaces["phi"] = np.unique([r["phi_deg"] for r in rows])
    surfaces["theta"] = np.unique([r["theta_deg"] for r in rows])
    return surfaces


def roughness(values: np.ndarray, visible: np.ndarray) -> float:
    """Mean |difference| between grid neighbours that both see >= 10 % of the part, over the largest value."""
    pairs = [(np.s_[1:], np.s_[:-1]), (np.s_[:, 1:], np.s_[:, :-1])]
    steps = np.concatenate([np.abs(values[i] - values[j])[(visible[i] >= 0.1) & (visible[j] >= 0.1)] for i, j in pairs])
    top = np.nanmax(values)
    return float(np.mean(steps) / top) if len(steps) and top > 0 else math.nan


def peaks(values: np.ndarray) -> int:
    """The number of strict local maxima (over the 8 neighbours with a value) above 10 % of the largest value."""
    padded = np.pad(values, 1, constant_values=np.nan)
    count = 0
    for i, j in zip(*np.nonzero(np.isfinite(values) & (values > 0.1 * np.nanmax(values)))):
        around = padded[i:i + 3, j:j + 3].ravel()
        around = np.delete(around, 4)
        count += bool(np.all(~np.isfinite(around) | (values[i, j] > around)))
    return count


def _plot(surfaces: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    phi, theta = surfaces["phi"], surfaces["theta"]
    T, P = np.meshgrid(theta, phi)
    panels = [("ppf", 0, "ours: score (fraction of the part on the scene)")]
    if "opencv" in surfaces:
        panels.append(("opencv", 1, "OpenCV PPF: votes / max votes"))
    fig = plt.figure(figsize=(6 * len(panels), 10))
    for column, (name, which, title) in enumerate(panels):
        score, votes, wrong = surfaces[name]
        values = score if which == 0 else votes / np.nanmax(votes)
        ax = fig.add_subplot(2, len(panels), column + 1, projection="3d")
        ax.plot_surface(T, P, np.nan_to_num(values), cmap="viridis", linewidth=0, antialiased=True)
        ax.set_xlabel("theta deg")
        ax.set_ylabel("phi deg")
        ax.set_title(f"{title}\n{peaks(values)} local peaks; roughness {roughness(values, surfaces['visible']):.3f}",
                     fontsize=10)
        ax = fig.add_subplot(2, len(panels), len(panels) + column + 1)
        cmap = matplotlib.colormaps["viridis"].copy()
        cmap.set_bad("lightgrey")
        step_t, step_p = theta[1] - theta[0], phi[1] - phi[0]
        image = ax.imshow(values, origin="lower", aspect="auto", cmap=cmap, vmin=0,
                          extent=(theta[0] - step_t / 2, theta[-1] + step_t / 2, phi[0] - step_p / 2, phi[-1] + step_p / 2))
        ii, jj = np.nonzero(wrong & (np.nan_to_num(values) > 0))
        ax.scatter(theta[jj], phi[ii], marker="x", color="red", s=18, label="pose found but wrong (ADD >= 0.1 d)")
        ax.set_xlabel("theta deg")
        ax.set_ylabel("phi deg")
        ax.set_title("grey: unreachable view; roughness: mean step between views that see >= 10 %", fontsize=9)
        ax.legend(loc="upper right", fontsize=8)
        fig.colorbar(image, ax=ax, shrink=0.8)
    fig.suptitle("Demo part: match score over the 20 x 20 view grid (cf. thesis figure 6.8)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _read_csv(path: Path) -> list[dict]:
    """Rows written by `_write_csv`, with numbers and booleans parsed back."""

    def value(text: str):
        if text in ("True", "False"):
            return text == "True"
        try:
            number = float(text)
        except ValueError:
            return text
        return int(number) if number.is_integer() and "." not in text and "e" not in text else number

    with path.open() as f:
        return [{k: value(v) for k, v in row.items() if v != ""} for row in csv.DictReader(f)]


def _write_csv(path: Path, rows) -> None:
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)


if __name__ == "__main__":
    sys.exit(main())
