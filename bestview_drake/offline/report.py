"""The HTML report of an offline run, with its PNG figures (thesis figures 6.12, 6.13, 6.17-6.19, 6.22).

- score surface over (phi, theta), interpolated from a grid run (the run's own views if no grid
  run is given), with the run's views on it (figure 6.12);
- the cost surface (6.13);
- score and cost per iteration (6.17 to 6.19);
- the best views as arrows on the sphere, pointing at the part (6.22).

Drawing only: the numbers come from the records. Files are written atomically.
"""

from __future__ import annotations

import html
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.interpolate import griddata  # noqa: E402

from bestview_drake.io.atomic import atomic_path, write_text_atomic  # noqa: E402
from bestview_drake.offline.records import ViewRecord, ranked  # noqa: E402

FIGURES = ("score_surface.png", "cost_surface.png", "iterations.png", "best_views.png")


def write_report(out_dir: Path, records: list[ViewRecord], summary: dict, p_WC: np.ndarray,
                 surface_records: list[ViewRecord] | None = None) -> Path:
    """Writes out_dir/report.html and its figures; returns the HTML path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    background = surface_records if surface_records else records
    _surface(out_dir / FIGURES[0], background, records, "score", "objective score (0 if the match is wrong)")
    _surface(out_dir / FIGURES[1], background, records, "cost", "cost")
    _iterations(out_dir / FIGURES[2], records)
    _best_views(out_dir / FIGURES[3], records, p_WC)
    return write_text_atomic(out_dir / "report.html", _html(records, summary, surface_records is not None))


def _objective(record: ViewRecord) -> float:
    return record.score if record.correct else 0.0


def _surface(path: Path, background: list[ViewRecord], points: list[ViewRecord], what: str, label: str) -> None:
    value = _objective if what == "score" else (lambda r: r.cost)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    phi = np.array([r.phi_deg for r in background])
    theta = np.array([r.theta_deg for r in background])
    z = np.array([value(r) for r in background])
    if len(background) >= 4 and np.ptp(phi) > 0 and np.ptp(theta) > 0:
        T, P = np.meshgrid(np.linspace(theta.min(), theta.max(), 150), np.linspace(phi.min(), phi.max(), 100))
        Z = griddata((theta, phi), z, (T, P), method="linear")
        image = ax.contourf(T, P, Z, levels=20, cmap="viridis")
        fig.colorbar(image, ax=ax, label=label)
    evaluated = [r for r in points if r.reach == 1]
    unreachable = [r for r in points if r.reach != 1]
    ax.scatter([r.theta_deg for r in evaluated], [r.phi_deg for r in evaluated], s=14, c="white",
               edgecolors="black", linewidths=0.5, label="evaluated views")
    if unreachable:
        ax.scatter([r.theta_deg for r in unreachable], [r.phi_deg for r in unreachable], s=10, marker="x",
                   c="red", linewidths=0.8, label="unreachable")
    best = ranked(points)[0] if points else None
    if best is not None and best.reach == 1:
        ax.scatter([best.theta_deg], [best.phi_deg], s=120, marker="*", c="gold", edgecolors="black", label="best")
    ax.set_xlabel("theta (deg)")
    ax.set_ylabel("phi (deg)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(f"{label} over the view sphere")
    _save(fig, path)


def _iterations(path: Path, records: list[ViewRecord]) -> None:
    ordered = sorted(records, key=lambda r: r.iteration)
    it = np.array([r.iteration for r in ordered])
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for r in ordered:
        marker, color = ("o", "green") if r.reach == 1 else ("x", "red")
        top.scatter(r.iteration, _objective(r), marker=marker, c=color, s=14)
        bottom.scatter(r.iteration, r.cost, marker=marker, c=color, s=14)
    if len(ordered):
        top.plot(it, np.maximum.accumulate([_objective(r) for r in ordered]), c="black", lw=1, label="best so far")
        top.legend(fontsize=7)
    top.set_ylabel("score")
    bottom.set_ylabel("cost")
    bottom.set_xlabel("view (green: reachable, red: unreachable)")
    top.set_title("score and cost per view")
    _save(fig, path)


def _best_views(path: Path, records: list[ViewRecord], p_WC: np.ndarray, count: int = 5) -> None:
    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    reachable = [r for r in records if r.reach == 1]
    p = np.array([[r.x, r.y, r.z] for r in reachable]) if reachable else np.zeros((0, 3))
    if len(p):
        ax.scatter(p[:, 0], p[:, 1], p[:, 2], c=[_objective(r) for r in reachable], cmap="viridis", s=10, vmin=0, vmax=1)
    for rank, r in enumerate([r for r in ranked(records) if r.reach == 1 and r.correct][:count]):
        start = np.array([r.x, r.y, r.z])
        arrow = 0.6 * (p_WC - start)
        ax.quiver(*start, *arrow, color="red" if rank == 0 else "orange", linewidth=2 if rank == 0 else 1)
        ax.text(*start, f"{rank + 1}: {r.score:.2f}", fontsize=7)
    ax.scatter(*p_WC, c="black", s=30, marker="s")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title("best views, pointing at the part")
    _save(fig, path)


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)


def _html(records: list[ViewRecord], summary: dict, has_grid: bool) -> str:
    rows = []
    for r in ranked(records)[:15]:
        error = "" if math.isnan(r.translation_error_mm) else f"{r.translation_error_mm:.2f} mm / {r.rotation_error_deg:.2f} deg"
        rows.append(
            f"<tr><td>{r.phi_deg:.1f}</td><td>{r.theta_deg:.1f}</td><td>{r.reach}</td><td>{r.score:.3f}</td>"
            f"<td>{'yes' if r.correct else 'no'}</td><td>{error}</td><td>{r.cost:.0f}</td><td>{r.iteration}</td></tr>"
        )
    facts = "".join(f"<li><b>{html.escape(str(k))}</b>: {html.escape(str(v))}</li>" for k, v in summary.items() if k != "config")
    surface_note = "interpolated from the grid run" if has_grid else "interpolated from this run's views"
    figures = "".join(
        f'<figure><img src="{name}" alt="{name}" onload="this.dataset.state=\'loaded\'" '
        f'onerror="this.dataset.state=\'missing\';this.nextSibling.textContent=\'missing: {name}\'">'
        f"<figcaption>{name}</figcaption></figure>"
        for name in FIGURES
    )
    return f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>bestview plan report</title>
<style>body{{font-family:sans-serif;margin:2em}} img{{max-width:46%;float:left;margin:0.5em}}
table{{border-collapse:collapse}} td,th{{border:1px solid #aaa;padding:2px 6px}} figure{{margin:0}}</style></head>
<body><h1>Offline plan</h1><ul>{facts}</ul>
<h2>Best views</h2><table><tr><th>phi</th><th>theta</th><th>reach</th><th>score</th><th>correct</th>
<th>pose error</th><th>cost</th><th>view</th></tr>{''.join(rows)}</table>
<p><a href="scene.html">3D view (Meshcat): the views coloured by score, the best camera's frustum</a></p>
<h2>Figures</h2><p>Surfaces {surface_note}.</p>{figures}</body></html>
"""
