"""The HTML report of an offline run, with its PNG figures (thesis figures 6.12, 6.13, 6.17-6.19, 6.22).

- score surface over (phi, theta), interpolated from a grid run (the run's own views if no grid
  run is given), with the run's views on it (figure 6.12);
- the cost surface (6.13);
- score and cost per iteration (6.17 to 6.19);
- the best views as arrows on the sphere, pointing at the part (6.22).

The page opens with the run's summary and the best view as tables, then the best views with why
each scores what it does (`records.why`), then the figures, each with a caption in words.

Drawing only: the numbers come from the records, taken once into arrays; each class of points is
one `scatter` call and both surfaces share one triangulation, so a report of a few thousand
records takes a fraction of a second. Files are written atomically.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import LinearNDInterpolator  # noqa: E402
from scipy.spatial import QhullError  # noqa: E402

from bestview_drake.io.atomic import atomic_path, write_text_atomic  # noqa: E402
from bestview_drake.io.views_csv import ViewRecord, objective, ranked  # noqa: E402
from bestview_drake.offline.records import why  # noqa: E402

FIGURES = ("score_surface.png", "cost_surface.png", "iterations.png", "best_views.png")

# The summary's fields in the order shown, with their labels; others follow under their own names.
_FACTS = {
    "scenario": "scenario", "method": "method", "thesis_mode": "thesis mode (unreachable views in the GP)",
    "seed": "seed", "evaluations": "evaluations (views rendered)", "reachability_checks": "reachability checks",
    "views_recorded": "views recorded", "reachable_views": "reachable views", "correct_matches": "correct matches",
    "wall_time_s": "wall time (s)",
}


def write_report(out_dir: Path, records: list[ViewRecord], summary: dict, p_WC: np.ndarray,
                 surface_records: list[ViewRecord] | None = None) -> Path:
    """Writes out_dir/report.html and its figures; returns the HTML path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    views = _Views.of(records)
    surfaces = _surfaces(_Views.of(surface_records) if surface_records else views)
    best = next((r for r in ranked(records) if r.reach == 1), None)
    _surface(out_dir / FIGURES[0], surfaces, 0, views, best, "objective score (0 if the match is wrong)")
    _surface(out_dir / FIGURES[1], surfaces, 1, views, best, "cost")
    _iterations(out_dir / FIGURES[2], views)
    _best_views(out_dir / FIGURES[3], records, views, np.asarray(p_WC, dtype=float))
    return write_text_atomic(out_dir / "report.html", _html(records, summary, surface_records is not None))


@dataclass(frozen=True)
class _Views:
    """The records' columns as arrays (N,): what the figures draw."""

    phi: np.ndarray
    theta: np.ndarray
    reachable: np.ndarray  # bool
    objective: np.ndarray  # the score if the match is correct, else 0
    cost: np.ndarray
    iteration: np.ndarray
    p_WS: np.ndarray  # (N, 3)

    @staticmethod
    def of(records: list[ViewRecord]) -> _Views:
        table = np.array([(r.phi_deg, r.theta_deg, r.reach, objective(r), r.cost, r.iteration,
                           r.x, r.y, r.z) for r in records], dtype=float).reshape(-1, 9)
        return _Views(table[:, 0], table[:, 1], table[:, 2] == 1, table[:, 3], table[:, 4], table[:, 5],
                      table[:, 6:9])


@dataclass(frozen=True)
class _Surfaces:
    """Objective and cost interpolated on one (phi, theta) grid: T, P (100, 150), Z (2, 100, 150)."""

    T: np.ndarray
    P: np.ndarray
    Z: np.ndarray


def _surfaces(background: _Views) -> _Surfaces | None:
    """Both surfaces from one Delaunay triangulation of the background views (None: too few)."""
    phi, theta = background.phi, background.theta
    if len(phi) < 4 or np.ptp(phi) == 0 or np.ptp(theta) == 0:
        return None
    T, P = np.meshgrid(np.linspace(theta.min(), theta.max(), 150), np.linspace(phi.min(), phi.max(), 100))
    try:
        interpolate = LinearNDInterpolator(np.column_stack([theta, phi]),
                                           np.column_stack([background.objective, background.cost]))
    except QhullError:  # all views on one line
        return None
    return _Surfaces(T, P, np.moveaxis(interpolate(T, P), -1, 0))


def _surface(path: Path, surfaces: _Surfaces | None, which: int, views: _Views, best: ViewRecord | None,
             label: str) -> None:
    fig, ax = plt.subplots(figsize=(7, 4.5))
    if surfaces is not None:
        image = ax.contourf(surfaces.T, surfaces.P, surfaces.Z[which], levels=20, cmap="viridis")
        fig.colorbar(image, ax=ax, label=label)
    reachable = views.reachable
    ax.scatter(views.theta[reachable], views.phi[reachable], s=14, c="white", edgecolors="black", linewidths=0.5,
               label="evaluated views")
    if not reachable.all():
        ax.scatter(views.theta[~reachable], views.phi[~reachable], s=10, marker="x", c="red", linewidths=0.8,
                   label="unreachable")
    if best is not None:
        ax.scatter([best.theta_deg], [best.phi_deg], s=120, marker="*", c="gold", edgecolors="black", label="best")
    ax.set_xlabel("theta (deg)")
    ax.set_ylabel("phi (deg)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{label} over the view sphere")
    _save(fig, path)


def _iterations(path: Path, views: _Views) -> None:
    order = np.argsort(views.iteration, kind="stable")
    it, objective, cost = views.iteration[order], views.objective[order], views.cost[order]
    reachable = views.reachable[order]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for axis, value in ((top, objective), (bottom, cost)):
        axis.scatter(it[~reachable], value[~reachable], marker="x", c="red", s=14)
        axis.scatter(it[reachable], value[reachable], marker="o", c="green", s=14)
    if len(it):
        top.plot(it, np.maximum.accumulate(objective), c="black", lw=1, label="best so far")
        top.legend(fontsize=7)
    top.set_ylabel("score")
    bottom.set_ylabel("cost")
    bottom.set_xlabel("view (green: reachable, red: unreachable)")
    top.set_title("score and cost per view")
    _save(fig, path)


#: The colours of the five best views' arrows, by rank (the best red, as the thesis's figure 6.22).
RANK_COLORS = ("#d62728", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2")


def _best_views(path: Path, records: list[ViewRecord], views: _Views, p_WC: np.ndarray, count: int = 5):
    """Figure 4: the reachable views in 3D coloured by objective (with its colour bar), the `count`
    best correct views as arrows from the sensor to the part's centre, each named in a legend
    beside the plot (rank, score, phi, theta): no labels in the plot to overlap. Returns the figure's
    label texts (matplotlib Text artists: their boxes must not meet) and the arrows' (start, end)
    points (3,) in W, after it is saved."""
    fig = plt.figure(figsize=(10, 6))
    ax = fig.add_axes((0.08, 0.05, 0.55, 0.9), projection="3d")
    p = views.p_WS[views.reachable]
    labels = []
    if len(p):
        score = views.objective[views.reachable]
        dots = ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=score, cmap="viridis", s=12, vmin=0,
                          vmax=max(float(score.max()), 1e-3), depthshade=False)
        bar = fig.colorbar(dots, ax=ax, shrink=0.55, pad=0.02, location="left")
        bar.set_label("objective score (0: wrong match)")
        labels.append(bar.ax.yaxis.label)
    handles, arrows = [], []
    for rank, r in enumerate([r for r in ranked(records) if r.reach == 1 and r.correct][:count]):
        start = np.array([r.x, r.y, r.z])
        arrows.append((start, p_WC))  # to the part's marker, the arrowhead on it
        handles.append(ax.quiver(*start, *(p_WC - start), color=RANK_COLORS[rank], linewidth=2.5 if rank == 0 else 1.5,
                                 arrow_length_ratio=0.12,
                                 label=f"{rank + 1}: score {r.score:.2f}, phi {r.phi_deg:.0f}, "
                                 f"theta {r.theta_deg:.0f}"))
    handles.append(ax.scatter(*p_WC, c="black", s=40, marker="s", depthshade=False, label="the part (sphere centre)"))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    legend = fig.legend(handles=handles, loc="center left", bbox_to_anchor=(0.68, 0.5), fontsize=9, frameon=True,
                        title="best correct views (rank: score, deg)", title_fontsize=9)
    title = fig.suptitle("best views, pointing at the part", x=0.38)
    labels += [title, ax.xaxis.label, ax.yaxis.label, ax.zaxis.label, legend.get_title(), *legend.get_texts()]
    _save(fig, path)
    return labels, arrows


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def _captions(has_grid: bool) -> dict[str, str]:
    """Each figure's caption: what it shows and the thesis figure it mirrors."""
    source = "a grid run's views" if has_grid else "this run's views"
    marks = "White dots: the views this run rendered; red crosses: views out of reach; gold star: the best view."
    return {
        FIGURES[0]: f"Objective score over the view sphere (phi, theta), interpolated from {source}: the matcher's "
                    f"score where the match is correct, 0 where it is wrong or nothing is found. {marks} "
                    "Thesis figure 6.12.",
        FIGURES[1]: f"Cost of each view (J1 or J2 of the score and the reachability) over the view sphere, "
                    f"interpolated from {source}; the optimizer minimizes it. {marks} Thesis figure 6.13.",
        FIGURES[2]: "Score (top) and cost (bottom) of each view in the order the planner evaluated them, reachable "
                    "views green, unreachable red; the black line is the best score so far. "
                    "Thesis figures 6.17 to 6.19.",
        FIGURES[3]: "The reachable views in 3D (x, y, z of the sensor), coloured by objective score (the colour "
                    "bar, left), and the five best correct views as arrows from the sensor to the part (black "
                    "square), the best in red; the legend, right, gives each arrow's rank, score, phi and theta. "
                    "Thesis figure 6.22.",
    }


def _html(records: list[ViewRecord], summary: dict, has_grid: bool) -> str:
    rows = []
    for r in ranked(records)[:15]:
        error = ("" if math.isnan(r.translation_error_mm) or r.found == 0
                 else f"{r.translation_error_mm:.2f} mm / {r.rotation_error_deg:.2f} deg")
        rows.append(
            f"<tr><td>{r.phi_deg:.1f}</td><td>{r.theta_deg:.1f}</td><td>{r.reach}</td><td>{r.score:.3f}</td>"
            f"<td>{'yes' if r.correct else 'no'}</td><td>{error}</td><td>{r.cost:.0f}</td><td>{r.iteration}</td>"
            f"<td>{_detectable(r)}</td><td>{html.escape(why(r), quote=False)}</td></tr>"
        )
    captions = _captions(has_grid)
    figures = "".join(
        f'<figure><img src="{name}" alt="{html.escape(captions[name])}" onload="this.dataset.state=\'loaded\'" '
        f'onerror="this.dataset.state=\'missing\';this.parentNode.querySelector(\'figcaption\')'
        f'.prepend(\'missing: {name}. \')">'
        f"<figcaption>Figure {i + 1}. {html.escape(captions[name], quote=False)}</figcaption></figure>"
        for i, name in enumerate(FIGURES)
    )
    config = summary.get("config")
    config_html = (f"<details><summary>planner settings</summary><pre>{html.escape(str(config))}</pre></details>"
                   if config else "")
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>bestview plan report</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;margin:0.5em 0}}
td,th{{border:1px solid #aaa;padding:2px 6px;text-align:left}} th{{background:#eee}}
.figures{{display:flex;flex-wrap:wrap;gap:1em}} figure{{margin:0;width:46%;min-width:320px}}
figure img{{width:100%}} figcaption{{font-size:0.9em;color:#333}}</style></head>
<body><h1>Offline plan</h1>
<h2>Summary</h2>{_facts_table(summary)}
<h3>Best view</h3>{_best_view_table(summary.get("best_view"))}{config_html}
<h2>Best views</h2><p>"why": why the view scores what it does (ok: a usable correct match). "detectable
error": the smallest mounting error the view detects along and about its worst axis of the part frame
(3 sigma; "free": a motion its scan leaves unconstrained; views.csv has each axis).</p>
<table id="best-views"><tr><th>phi (deg)</th><th>theta (deg)</th><th>reach</th><th>score</th><th>correct</th>
<th>pose error</th><th>cost</th><th>view</th><th>detectable error</th><th>why</th></tr>{''.join(rows)}</table>
<p><a href="scene.html">3D view (Meshcat): the views coloured by score, the best camera's frustum</a></p>
<h2>Figures</h2><div class="figures">{figures}</div></body></html>
"""


def _facts_table(summary: dict) -> str:
    shown_apart = ("best_view", "config")
    keys = [k for k in _FACTS if k in summary] + [k for k in summary if k not in _FACTS and k not in shown_apart]
    rows = "".join(f"<tr><th>{html.escape(_FACTS.get(k, k.replace('_', ' ')))}</th>"
                   f"<td>{html.escape(_text(summary[k]), quote=False)}</td></tr>"
                   for k in keys)
    return f'<table id="summary">{rows}</table>'


def _best_view_table(best: dict | None) -> str:
    """The best view of the summary (run.py's `best_view`) as one row; numpy scalars are fine."""
    head = ("<tr><th>phi (deg)</th><th>theta (deg)</th><th>score</th><th>pose error</th>"
            "<th>position x, y, z (m)</th><th>quaternion qx, qy, qz, qw</th><th>view</th></tr>")
    if not best:
        return f'<table id="best-view">{head}<tr><td colspan="7">none: no view gave a correct match</td></tr></table>'
    pose = best.get("pose", {})
    position = ", ".join(_number(pose.get(k), 4, "f") for k in ("x", "y", "z"))
    quaternion = ", ".join(_number(pose.get(k), 4, "f") for k in ("qx", "qy", "qz", "qw"))
    error = (f"{_number(best.get('translation_error_mm'), 2, 'f')} mm / "
             f"{_number(best.get('rotation_error_deg'), 2, 'f')} deg")
    cells = (_number(best.get("phi_deg"), 1, "f"), _number(best.get("theta_deg"), 1, "f"),
             _number(best.get("score"), 3, "f"), error, position, quaternion, _text(best.get("iteration")))
    return f'<table id="best-view">{head}<tr>{"".join(f"<td>{html.escape(c)}</td>" for c in cells)}</tr></table>'


def _detectable(record: ViewRecord) -> str:
    """The worst axis's detectable error, translation and rotation: "0.08 mm / 0.18 deg"; "" if not computed."""
    mm = max(record.detectable_x_mm, record.detectable_y_mm, record.detectable_z_mm)
    deg = max(record.detectable_rx_deg, record.detectable_ry_deg, record.detectable_rz_deg)
    if math.isnan(mm) or math.isnan(deg):
        return ""
    return " / ".join("free" if math.isinf(v) else f"{v:.2f} {unit}" for v, unit in ((mm, "mm"), (deg, "deg")))


def _number(value, digits: int, kind: str = "g") -> str:
    """A number for the page: `digits` decimals ("f") or significant digits ("g"); "" if missing."""
    if value is None:
        return ""
    value = float(value)
    if math.isnan(value):
        return ""
    return f"{value:.{digits}{kind}}"


def _text(value) -> str:
    """A summary value as plain text: numpy scalars as numbers, dicts as "key: value" lists, never a repr."""
    if isinstance(value, np.generic):
        value = value.item()
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return _number(value, 6)
    if isinstance(value, dict):
        return "; ".join(f"{k}: {_text(v)}" for k, v in value.items())
    if isinstance(value, (list, tuple, np.ndarray)):
        return ", ".join(_text(v) for v in value)
    return str(value)
