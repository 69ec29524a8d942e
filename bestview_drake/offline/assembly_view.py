"""The assembly plan drawn (issue 27): its route in scene.html, its cycle as a timeline in report.html.

    write_route_scene(out_dir / "scene.html", scenario, plan, grid, q, X_WS_home, names)
    bars = write_timeline(out_dir / "cycle_timeline.png", stops)   # stops: assembly_plan.csv's rows
    write_report(out_dir / "report.html", summary, stops, parts)

scene.html (no server: `offline.static_meshcat.StaticMeshcat`) holds the cell, every part at its
nominal pose, the robot at the first stop, each chosen view's camera frustum (`FRUSTUM_PATH`, one
object per stop, coloured from dark to light in route order and numbered by a seven-segment label
`LABEL_PATH` facing the viewer) and the route (`ROUTE_PATH`): one line through the sensor's
positions, from home through the stops in route order and back home (views + 2 vertices; the arm's
sensor moves along a curve between them, the line only gives the order).

The timeline (cycle_timeline.png): one bar per stop and one for the way home, each split into its
motion, settle, capture and match seconds, laid end to end from 0 to the cycle time.

Units: metres, seconds.
"""

from __future__ import annotations

import html
import logging
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import colormaps  # noqa: E402
from pydrake.geometry import Rgba  # noqa: E402
from pydrake.perception import PointCloud  # noqa: E402

from bestview_drake.io.atomic import atomic_path, write_text_atomic  # noqa: E402
from bestview_drake.lifetimes import owned  # noqa: E402
from bestview_drake.offline.meshcat_view import frustum_segments  # noqa: E402
from bestview_drake.offline.static_meshcat import StaticMeshcat, legend  # noqa: E402
from bestview_drake.station.builder import PART_COLOR, SCENE_COLOR, camera_model, make_station  # noqa: E402

_log = logging.getLogger(__name__)

ROUTE_PATH = "/route/path"
FRUSTUM_PATH = "/route/frustum_{stop}"
LABEL_PATH = "/route/label_{stop}"
HOME_PATH = "/route/home"
STOPS_PATH = "/route/stops"
#: How far the frusta reach, metres (the parts' view spheres are 0.3-0.5 m).
FRUSTUM_DEPTH_M = 0.25
#: The stop numbers' height, metres.
LABEL_HEIGHT_M = 0.04
#: The timeline's phases, in the order a stop spends them, with their colours.
PHASES = (("motion_s", "motion", "#4c72b0"), ("settle_s", "settle", "#dd8452"),
          ("capture_s", "capture", "#55a868"), ("match_s", "match", "#c44e52"))
TIMELINE_PNG = "cycle_timeline.png"

# Seven-segment strokes in a 0.6 x 1 box: (u0, v0, u1, v1) per segment a..g.
_SEGMENTS = {"a": (0, 1, .6, 1), "b": (.6, 1, .6, .5), "c": (.6, .5, .6, 0), "d": (0, 0, .6, 0),
             "e": (0, 0, 0, .5), "f": (0, .5, 0, 1), "g": (0, .5, .6, .5)}
_DIGITS = {"0": "abcdef", "1": "bc", "2": "abged", "3": "abgcd", "4": "fgbc", "5": "afgcd", "6": "afgedc",
           "7": "abc", "8": "abcdefg", "9": "abcdfg"}


def label_segments(text: str, p_W: np.ndarray, right_W: np.ndarray, up_W: np.ndarray, height: float):
    """The digits of `text` as seven-segment strokes, (3, K) start and end points in W: the
    label's lower left corner at p_W, its glyphs `height` metres high in the plane of the unit
    vectors right_W and up_W."""
    starts, ends = [], []
    for i, char in enumerate(text):
        for segment in _DIGITS[char]:
            u0, v0, u1, v1 = _SEGMENTS[segment]
            offset = i * 0.9
            starts.append(p_W + height * ((u0 + offset) * right_W + v0 * up_W))
            ends.append(p_W + height * ((u1 + offset) * right_W + v1 * up_W))
    return np.array(starts).T, np.array(ends).T


def stop_colors(count: int) -> np.ndarray:
    """(count, 4) RGBA of the stops in route order: plasma from dark (first) to light (last)."""
    return colormaps["plasma"](np.linspace(0.0, 0.85, max(count, 1)))[:count]


def draw_route(meshcat: StaticMeshcat, scenario, plan, grid, q: np.ndarray, X_WS_home, names: list[str]) -> dict:
    """Draws the cell, the parts, the robot at the first stop, the stops' frusta and the route
    into `meshcat`; returns the drawing's figures ({"frusta", "route_vertices"})."""
    from bestview_drake.offline.assembly import part_scenario

    whole = part_scenario(scenario, 0)
    diagram = owned(make_station(whole, None, render=False))
    context = owned(diagram.CreateDefaultContext())
    if plan.views:
        plant = diagram.GetSubsystemByName("plant")
        plant.SetPositions(plant.GetMyMutableContextFromRoot(context), plant.GetModelInstanceByName("panda"),
                           q[plan.views[0]])
    scene_graph = diagram.GetSubsystemByName("scene_graph")
    meshcat.draw_illustration(scene_graph, scene_graph.GetMyContextFromRoot(context))

    p_WP = np.array([np.asarray(_part_position(p)) for p in scenario.parts])
    p_home = np.asarray(X_WS_home.translation(), dtype=float)
    route = np.column_stack([p_home, *[grid[v].X_WS.translation() for v in plan.views], p_home])
    target = 0.5 * (p_WP.mean(axis=0) + route.mean(axis=1))  # the parts and the stops in sight
    eye = target + np.array([0.2, -0.8, 0.45])
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)

    camera = camera_model(scenario)
    colors = stop_colors(len(plan.views))
    for k, view in enumerate(plan.views, start=1):
        X_WS = grid[view].X_WS
        rgba = Rgba(*colors[k - 1][:3], 1.0)
        start, end = frustum_segments(X_WS, camera.K, camera.width, camera.height, depth=FRUSTUM_DEPTH_M)
        meshcat.SetLineSegments(FRUSTUM_PATH.format(stop=k), start, end, 2.0, rgba)
        start, end = label_segments(str(k), X_WS.translation() + 0.03 * up + 0.02 * right, right, up,
                                    LABEL_HEIGHT_M)
        meshcat.SetLineSegments(LABEL_PATH.format(stop=k), start, end, 3.0, rgba)
    meshcat.SetPolyline(ROUTE_PATH, route, 3.0, Rgba(0.05, 0.05, 0.05, 1.0))
    cloud = PointCloud(route.shape[1])
    cloud.mutable_xyzs()[:] = route
    meshcat.SetObject(STOPS_PATH, cloud, point_size=0.015, rgba=Rgba(0.05, 0.05, 0.05, 1.0))
    start, end = label_segments("0", p_home + 0.03 * up + 0.02 * right, right, up, LABEL_HEIGHT_M)
    meshcat.SetLineSegments(HOME_PATH, start, end, 3.0, Rgba(0.05, 0.05, 0.05, 1.0))
    meshcat.SetCameraPose(eye, target)
    return {"frusta": len(plan.views), "route_vertices": route.shape[1]}


def _part_position(part) -> np.ndarray:
    """A part's nominal position p_WP (3,), metres."""
    from bestview_drake.scenario import pose

    return pose(part.X_WP).translation()


def route_legend(plan, grid, stops: list[dict], names: list[str]) -> str:
    """scene.html's legend: each stop's colour, view and the parts it judges."""
    css = lambda c: "rgb({},{},{})".format(*(int(255 * x) for x in c[:3]))  # noqa: E731
    colors = stop_colors(len(plan.views))
    items = [("#0d0d0d", f"the route (black squares on the sensor's positions): home (0) through the "
                         f"{len(plan.views)} stops and back, {stops[-1]['cumulative_s']:.2f} s")] if stops else []
    for k, (view, row) in enumerate(zip(plan.views, stops), start=1):
        judges = str(row["judges"]).replace(";", ", ") or "none first (rescans only)"
        items.append((css(colors[k - 1]), f"stop {k}: view {view} (made for {names[grid[view].owner]}), "
                                          f"judges {judges}; {row['total_s']:.2f} s"))
    items += [("#f2f2f2", "the robot, at stop 1"), (css(SCENE_COLOR), "the fixture"),
              (css(PART_COLOR), f"the parts ({len(names)}), at their nominal poses")]
    return legend(items, "bestview plan: the assembly's route",
                  "Frusta to 0.25 m, numbered in route order. report.html has the cycle's timeline.")


def write_route_scene(path: Path, scenario, plan, grid, q: np.ndarray, X_WS_home, names: list[str],
                      stops: list[dict]) -> dict:
    """scene.html of the assembly plan (module docstring); returns `draw_route`'s figures."""
    static = StaticMeshcat()
    figures = draw_route(static, scenario, plan, grid, q, X_WS_home, names)
    write_text_atomic(path, static.StaticHtml(route_legend(plan, grid, stops, names)))
    return figures


@dataclass(frozen=True)
class Bar:
    """One phase of one stop on the timeline: the stop's label, the phase, its start and length, s."""

    stop: str
    phase: str
    start_s: float
    duration_s: float


def timeline_bars(stops: list[dict]) -> list[Bar]:
    """The timeline's bars from assembly_plan.csv's rows (the last one the way home): each stop's
    phases end to end from where the previous stop ended."""
    bars, t = [], 0.0
    for row in stops:
        label = "home" if row["view"] == "home" else f"stop {row['stop']}"
        for key, phase, _ in PHASES:
            duration = float(row[key])
            if duration > 0:
                bars.append(Bar(label, phase, t, duration))
            t += duration
    return bars


def write_timeline(path: Path, stops: list[dict]) -> list[Bar]:
    """Draws the timeline into the PNG `path`; returns the bars as drawn (read back from the axes)."""
    bars = timeline_bars(stops)
    labels = list(dict.fromkeys(b.stop for b in bars))
    colors = {phase: color for _, phase, color in PHASES}
    fig, ax = plt.subplots(figsize=(8.0, 0.45 * len(labels) + 1.4))
    for bar in bars:
        ax.barh(labels.index(bar.stop), bar.duration_s, left=bar.start_s, height=0.6, color=colors[bar.phase],
                label=bar.phase, gid=f"{bar.stop}|{bar.phase}")
    handles = {h.get_label(): h for h in ax.containers}
    ax.legend([handles[p] for _, p, _ in PHASES if p in handles], [p for _, p, _ in PHASES if p in handles],
              loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_yticks(range(len(labels)), labels)
    ax.invert_yaxis()
    ax.set_xlabel("time from the cycle's start (s)")
    total = sum(b.duration_s for b in bars)
    ax.set_title(f"Cycle {total:.2f} s: {len(labels) - 1} stops and the way home")
    ax.grid(axis="x", alpha=0.3)
    drawn = [Bar(p.get_gid().split("|")[0], p.get_gid().split("|")[1], p.get_x(), p.get_width())
             for p in ax.patches if p.get_gid()]
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, bbox_inches="tight", format="png")
    plt.close(fig)
    return drawn


def write_report(path: Path, summary: dict, stops: list[dict], parts: list[dict]) -> None:
    """report.html: the plan's figures, the cycle's timeline (TIMELINE_PNG, beside it), the stops
    and the parts."""
    def table(rows: list[dict], keys: list[str]) -> str:
        head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
        body = "".join("<tr>" + "".join(f"<td>{html.escape(_text(r.get(k, '')))}</td>" for k in keys) + "</tr>"
                       for r in rows)
        return f"<table><tr>{head}</tr>{body}</table>"

    facts = [("parts", len(summary["parts"])), ("views chosen", summary["views_chosen"]),
             ("set cover", f"{summary['set_cover']['method']}, lower bound {summary['set_cover']['lower_bound']}"),
             ("unjudged", ", ".join(summary["unjudged"]) or "none"), ("cycle (s)", summary["cycle_s"]),
             ("naive plan's cycle (s)", summary["naive"]["cycle_s"]),
             ("candidates / renders / matches",
              "{candidates} / {renders} / {matches}".format(**summary["evaluations"])),
             ("wall time (s)", summary["time_s"]["wall_s"])]
    facts_html = "".join(f"<tr><th>{html.escape(k)}</th><td>{html.escape(_text(v))}</td></tr>" for k, v in facts)
    page = f"""<!DOCTYPE html>
<html><head><meta charset="utf-8"><title>bestview assembly plan</title>
<style>body{{font-family:sans-serif;margin:2em}} table{{border-collapse:collapse;margin:0.5em 0}}
td,th{{border:1px solid #aaa;padding:2px 6px;text-align:left}} th{{background:#eee}} img{{max-width:100%}}</style>
</head><body><h1>Assembly plan</h1><table id="summary">{facts_html}</table>
<h2>Cycle timeline</h2><figure><img id="timeline" src="{TIMELINE_PNG}" alt="cycle timeline">
<figcaption>One bar per stop in route order and the way home: motion, settle, capture and match
seconds end to end; their total is the cycle.</figcaption></figure>
<p><a href="scene.html">3D view (Meshcat): the route, the frusta numbered in route order</a></p>
<h2>Stops</h2>{table(stops, ["stop", "view", "made_for", "judges", "rescans", "motion_s", "settle_s",
                                "capture_s", "match_s", "total_s", "cumulative_s"])}
<h2>Parts</h2>{table(parts, ["part", "status", "stop", "objective", "best_objective", "detectable_mm",
                                "tolerance_mm", "detectable_deg", "tolerance_deg", "reason"])}
</body></html>
"""
    write_text_atomic(path, page)


def _text(value) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):.3g}" if np.isfinite(value) else ""
    return str(value)
