"""Benchmark of the foundation: one reachability check, one render + D400 effects + cloud.

    .venv/bin/python bench/foundation.py --out bench/foundation.md
    .venv/bin/python bench/foundation.py --only render    # the render rows only (prints them)
    .venv/bin/python bench/foundation.py --only meshes --out bench/foundation.md   # the huge mesh only

Checks every view of the 20 x 20 sphere grid of table 6.1 on the demo scene for reachability,
then renders the reachable ones (up to --renders) and times the depth image with the D400
effects and the world-frame point cloud. Writes a Markdown table with the command that made it.
With --only render, grid views are checked only until --renders are reachable, and only the
render rows are timed. Budgets (issue 2): reachability <= 10 ms median, render + cloud <= 80 ms
median at 1280 x 720.

The mesh part (issue 17; `--only meshes` runs it alone and replaces only its section of --out)
writes the issue's scene, a tote and a pillar, with a torus of about `--mesh-faces` triangles in
the tote, as a binary STL, and times in fresh processes (peak memory from getrusage, less the
memory after the imports): reading, repairing and decimating it into Drake's OBJ, its convex
pieces (CoACD on the torus), then the two station builds of `bestview sense` on the warm cache.
"""

from __future__ import annotations

import argparse
import collections
import logging
import multiprocessing
import os
import platform
import resource
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.paths import SCENES_DIR
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import load_scenario
from bestview_drake.station.builder import make_station
from bestview_drake.views import view_sphere

_log = logging.getLogger("bench.foundation")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", type=Path, default=SCENES_DIR / "demo.yaml")
    parser.add_argument("--renders", type=int, default=40, help="reachable views to render")
    parser.add_argument("--out", type=Path, default=None, help="Markdown file to write")
    parser.add_argument("--only", choices=("all", "render", "meshes"), default="all",
                        help="render: skip the reachability timings, time the render rows only; "
                             "meshes: the huge-mesh rows only")
    parser.add_argument("--mesh-faces", type=int, default=2_000_000, help="triangles of the huge mesh's torus")
    args = parser.parse_args()
    if args.only == "render" and args.out:
        parser.error("--only render prints the render rows; it does not write --out (which would "
                     "lose the reachability rows)")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    old = args.out.read_text() if args.out and args.out.is_file() else ""
    mesh_section = _mesh_bench(args.mesh_faces) if args.only in ("all", "meshes") else (
        _MESH_HEADER + old.split(_MESH_HEADER)[1] if _MESH_HEADER in old else "")
    if args.only == "meshes":
        print(mesh_section)
        if args.out:
            args.out.write_text((old.split(_MESH_HEADER)[0].rstrip("\n") or "# Foundation benchmark") + "\n\n"
                                + mesh_section)
        return 0
    load_start = os.getloadavg()[0]

    scenario = load_scenario(args.scenario)
    diagram = make_station(scenario)
    sphere = view_sphere(scenario)
    checker = reachability_checker(scenario)
    grid = sphere_grid(sphere.limits, 20, 20)
    checker.check(sphere.sensor_pose(*grid[0]))  # warm-up
    results = []
    for index, (phi, theta) in enumerate(grid):
        results.append(checker.check(sphere.sensor_pose(phi, theta)))
        if args.only == "render" and sum(r.reachable for r in results) == args.renders:
            break
        if (index + 1) % 100 == 0:
            _log.info("reachability: %d/%d", index + 1, len(grid))
    times = np.array([r.time_s for r in results]) * 1000
    reasons = collections.Counter(r.reason for r in results)
    reach_times = np.array([r.time_s for r in results if r.reachable]) * 1000
    unreach_times = np.array([r.time_s for r in results if not r.reachable]) * 1000

    context = diagram.CreateDefaultContext()
    plant = diagram.GetSubsystemByName("plant")
    plant_context = plant.GetMyMutableContextFromRoot(context)
    panda = plant.GetModelInstanceByName("panda")
    depth_port = diagram.GetOutputPort("camera.depth_image_ideal")
    effects_port = diagram.GetOutputPort("camera.depth_image")
    cloud_port = diagram.GetOutputPort("camera.point_cloud")
    render_ms, effects_ms, cloud_ms, total_ms, points = [], [], [], [], []
    reachable = [r for r in results if r.reachable][: args.renders]
    if reachable:  # Warm-up: the renderer's first image, the effects' compiled code.
        plant.SetPositions(plant_context, panda, reachable[-1].q)
        cloud_port.Eval(context)
    for r in reachable:
        plant.SetPositions(plant_context, panda, r.q)
        start = time.perf_counter()
        depth_port.Eval(context)
        rendered = time.perf_counter()
        effects_port.Eval(context)
        effected = time.perf_counter()
        xyzs = cloud_port.Eval(context).xyzs()
        done = time.perf_counter()
        render_ms.append(1000 * (rendered - start))
        effects_ms.append(1000 * (effected - rendered))
        cloud_ms.append(1000 * (done - effected))
        total_ms.append(1000 * (done - start))
        points.append(int(np.isfinite(xyzs[0]).sum()))

    camera = diagram.GetSubsystemByName("camera").default_depth_render_camera().core().intrinsics()
    reach_rows = [
        ("reachability check, all 400 grid views", f"{np.median(times):.1f}", f"{np.percentile(times, 90):.1f}", "<= 10"),
        ("reachability check, reachable views", _median(reach_times), _p90(reach_times), ""),
        ("reachability check, unreachable views", _median(unreach_times), _p90(unreach_times), ""),
    ]
    render_rows = [
        (f"render depth ({camera.width()}x{camera.height()})", _median(render_ms), _p90(render_ms), ""),
        ("D400 effects", _median(effects_ms), _p90(effects_ms), ""),
        ("world cloud (from the effects' depth)", _median(cloud_ms), _p90(cloud_ms), ""),
        ("render + effects + world cloud", _median(total_ms), _p90(total_ms), "<= 80"),
    ]
    rows = render_rows if args.only == "render" else reach_rows + render_rows
    command = "bench/foundation.py" + (" --only render" if args.only == "render" else "") + (
        f" --out {args.out}" if args.out else "")  # --only render has no --out.
    lines = [
        "# Foundation benchmark",
        "",
        f"Command: `.venv/bin/python {command}` "
        f"(scenario `{os.path.relpath(args.scenario)}`, 20 x 20 grid of table 6.1).",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python {sys.version.split()[0]}; "
        f"load average (1 min) at the start {load_start:.1f}, at the end {os.getloadavg()[0]:.1f}.",
        "",
        "| step | median ms | p90 ms | budget ms |",
        "|---|---|---|---|",
        *[f"| {a} | {b} | {c} | {d} |" for a, b, c, d in rows],
        "",
        f"Grid views{' checked' if args.only == 'render' else ''}: {len(results)}; "
        + ", ".join(f"{k}: {v}" for k, v in sorted(reasons.items())) + ".",
        f"Rendered views: {len(total_ms)}, valid points per cloud: median {int(np.median(points)) if points else 0}.",
        "",
    ]
    text = "\n".join(lines) + "\n" + mesh_section
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


def _median(values) -> str:
    return f"{np.median(values):.1f}" if len(values) else "-"


def _p90(values) -> str:
    return f"{np.percentile(values, 90):.1f}" if len(values) else "-"


_MESH_HEADER = "## A huge scene mesh"


def _huge_scene(path: Path, torus_faces: int) -> int:
    """Writes the tote, the pillar and a torus of about torus_faces triangles as a binary STL; its triangles."""
    import trimesh

    def box(lo, hi):
        b = trimesh.creation.box(extents=np.subtract(hi, lo))
        b.apply_translation(np.add(lo, hi) / 2.0)
        return b

    walls = [box((-0.15, -0.10, 0.00), (0.15, 0.10, 0.01)), box((-0.15, -0.10, 0.01), (-0.14, 0.10, 0.12)),
             box((0.14, -0.10, 0.01), (0.15, 0.10, 0.12)), box((-0.14, -0.10, 0.01), (0.14, -0.09, 0.12)),
             box((-0.14, 0.09, 0.01), (0.14, 0.10, 0.12))]
    pillar = trimesh.creation.cylinder(radius=0.03, height=0.3, sections=64)
    pillar.apply_translation((0.25, 0.0, 0.15))
    sections = max(int(round(np.sqrt(torus_faces / 2))), 3)
    torus = trimesh.creation.torus(major_radius=0.07, minor_radius=0.02, major_sections=sections,
                                   minor_sections=sections)
    torus.apply_translation((0.0, 0.0, 0.03))
    scene = trimesh.util.concatenate([*walls, pillar, torus])
    scene.export(path)
    return len(scene.faces)


def _rss_mb() -> float:
    """Peak resident memory of this process so far, MB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def _mesh_steps(scenario_path: Path, cache_dir: Path, cold: bool, queue) -> None:
    """In a fresh process: times (s) and peak memory (MB above the imports) of the mesh steps."""
    from bestview_drake.scenario import load_scenario
    from bestview_drake.station.convex_pieces import convex_pieces
    from bestview_drake.station.drake_meshes import drake_obj
    from bestview_drake.station.panda import panda_urdf

    scenario = load_scenario(scenario_path)
    panda_urdf(cache_dir)  # converted once, outside the timings
    base, result = _rss_mb(), {}
    if cold:
        start = time.perf_counter()
        obj = drake_obj(scenario.scene.file, units="m", field="scene.file", source=scenario_path, cache_dir=cache_dir)
        result["drake_obj"] = (time.perf_counter() - start, _rss_mb() - base)
        start = time.perf_counter()
        pieces = convex_pieces(obj, cache_dir / "convex")
        result["pieces"] = (time.perf_counter() - start, _rss_mb() - base, len(pieces))
    start = time.perf_counter()
    make_station(scenario, cache_dir=cache_dir)
    reachability_checker(scenario, cache_dir)
    result["builds"] = (time.perf_counter() - start, _rss_mb() - base)
    queue.put(result)


def _in_process(scenario_path: Path, cache_dir: Path, cold: bool) -> dict:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_mesh_steps, args=(scenario_path, cache_dir, cold, queue))
    process.start()
    result = queue.get()
    process.join()
    return result


def _mesh_bench(torus_faces: int) -> str:
    """The huge-mesh section of the Markdown report."""
    from bestview_drake.io.meshes import MAX_FACES
    from bestview_drake.station.convex_pieces import DEFAULT_COACD

    with tempfile.TemporaryDirectory(prefix="bestview_mesh_bench_") as tmp:
        folder = Path(tmp)
        faces = _huge_scene(folder / "tote_pillar_torus.stl", torus_faces)
        trimesh_box = "v 0 0 0\nv 0.05 0 0\nv 0 0.05 0\nv 0 0 0.05\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
        (folder / "part.obj").write_text(trimesh_box)
        scenario = folder / "huge.yaml"
        scenario.write_text(textwrap.dedent("""\
            scene: {file: tote_pillar_torus.stl, X_WA: {translation: [0.45, 0.0, 0.0]}}
            part: {file: part.obj, X_WP: {translation: [0.45, 0.0, 0.2]}}
            """))
        size_mb = (folder / "tote_pillar_torus.stl").stat().st_size / 1e6
        _log.info("huge mesh: %d triangles, %.0f MB; cold run", faces, size_mb)
        cold = _in_process(scenario, folder / "cache", cold=True)
        _log.info("huge mesh: warm run")
        warm = _in_process(scenario, folder / "cache", cold=False)
    t_obj, m_obj = cold["drake_obj"]
    t_pieces, m_pieces, n_pieces = cold["pieces"]
    rows = [
        (f"read, repair{f', decimate to {MAX_FACES:,} triangles' if faces > MAX_FACES else ''}, write Drake's OBJ "
         "(`drake_obj`)", t_obj, m_obj),
        (f"convex pieces: parse, bodies, CoACD on the torus decimated to {DEFAULT_COACD.max_faces:,} "
         f"triangles ({n_pieces} pieces)", t_pieces, m_pieces),
        ("then `bestview sense`'s two station builds (render + reachability), same process", *cold["builds"]),
        ("`bestview sense`'s two station builds, a new process, warm cache", *warm["builds"]),
    ]
    return "\n".join([
        _MESH_HEADER,
        "",
        "Command: `.venv/bin/python bench/foundation.py --only meshes --out bench/foundation.md` "
        f"(issue 17). The scene: the tote (a floor and four walls), the pillar and a torus in the tote, "
        f"{faces:,} triangles, a {size_mb:.0f} MB binary STL. Each run in a fresh process; memory is the "
        "peak resident memory less the memory after the imports and the Panda's conversion.",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores; "
        f"load average at the end {os.getloadavg()[0]:.1f}.",
        "",
        "| step | seconds | peak memory MB |",
        "|---|---|---|",
        *[f"| {name} | {seconds:.1f} | {memory:.0f} |" for name, seconds, memory in rows],
        "",
    ])


if __name__ == "__main__":
    sys.exit(main())
