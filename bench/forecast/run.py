"""The seen-fraction forecast against the rendered view (issue 26): does it know where the shadows fall?

    .venv/bin/python bench/forecast/run.py --out bench/forecast/results.md [--views 30] [--roll-range -90 90] [--only NAME...]

For every scene (default: `SCENES`, the three tote scenes among them), `--views` reachable views
drawn at random (seeded: uniform on the sphere's cap within its limits, roll uniform in
`--roll-range` or the scenario's roll) are rendered through the station (IK, the arm at the view,
Drake's depth, the D400 effects) and compared, sample by sample, with the forecast
(`offline.proxy.samples_seen`) on the same samples of the part (the forecast's, `forecast_samples`):
- truth: a sample counts as seen when it projects into the depth image onto a pixel with depth,
  within `TOL_M` of its own depth; "ideal" is the rendered depth without the effects, "D400" with
  them (shadows, left band, grazing dropout, noise, mixed pixels);
- forecast "before": main's before issue 26 (`forecast_before`, a copy); "one imager": this
  forecast without the second imager (`stereo=False`); "after": both imagers (the planner's).
Per scene: Pearson r and mean absolute error of the forecast seen fraction against the D400
truth, over the views, for all samples and, for a near-symmetric part, for the samples that tell
it from its twin (`symmetry.telling_samples`, the smallest share over the near-symmetries, as the
margin forecast uses them). The forecast is cast from the planned pose; the truth from the pose
the camera reached.
"""

from __future__ import annotations

import argparse
import logging
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from bestview_drake.lifetimes import owned
from bestview_drake.offline.proxy import cell_triangles, forecast_samples, samples_seen
from bestview_drake.perception.model import part_model, symmetry_distance_m
from bestview_drake.perception.symmetry import telling_samples
from bestview_drake.planning.reachability import reachability_checker
from bestview_drake.scenario import load_scenario, pose
from bestview_drake.sensing.scan import take_scan
from bestview_drake.sensing.view_proxy import raycasting_scene
from bestview_drake.station.assets import prepare_assets
from bestview_drake.station.builder import camera_model, make_station
from bestview_drake.views import view_sphere

_log = logging.getLogger("bench.forecast")
ROOT = Path(__file__).resolve().parents[2]
SUITE = ROOT / "scenes" / "suite"
#: The three tote scenes (the D400 shadows hide their features) and four others.
SCENES = ("bottle_tote_low", "keyed_cylinder_tote_high", "valve_tote_near", "demo_plate_low",
          "keyed_cylinder_plate_right", "bottle_shelf_right", "valve_shelf_high")
#: The forecasts compared: main's before issue 26, this one with the depth frame's imager alone,
#: and with both imagers (the planner's).
KINDS = ("before", "one imager", "after")
#: A sample is seen when the depth at its pixel is within this of its own depth, metres (the
#: samples lie up to 0.5 mm off the surface; the noise is 0.4 mm at 0.5 m).
TOL_M = 0.002


def rendered_seen(p_WM: np.ndarray, n_WM: np.ndarray, depth: np.ndarray, K: np.ndarray, X_WS) -> np.ndarray:
    """(M,) bool: the samples p_WM (M, 3) facing the camera at X_WS (normals n_WM (M, 3)) whose
    pixel (OpenCV convention, K) of its depth image (H, W) holds a depth within TOL_M of theirs."""
    p_SM = X_WS.inverse().multiply(p_WM.T).T
    facing = np.einsum("mk,mk->m", X_WS.translation() - p_WM, n_WM) > 0
    z = p_SM[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(K[0, 0] * p_SM[:, 0] / z + K[0, 2])
        v = np.rint(K[1, 1] * p_SM[:, 1] / z + K[1, 2])
    H, W = depth.shape
    inside = facing & (z > 0) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    seen = np.zeros(len(p_WM), dtype=bool)
    d = depth[v[inside].astype(int), u[inside].astype(int)]
    seen[inside] = np.isfinite(d) & (d > 0) & (np.abs(d - z[inside]) < TOL_M)
    return seen


def forecast_before(p_WM, n_WM, p_WC, p_WT, triangles_W, half_fov_rad, depth_range_m, max_incidence_deg):
    """`sensing.view_proxy.seen_mask` as it was before issue 26 (code e93db58), verbatim but for
    its docstring and its ray-casting scene (`view_proxy.raycasting_scene`, the same code): one
    imager, rays started 0.1 mm off the sample along the ray, the incidence cut at the dropout's
    start. The bench's "before"."""
    import open3d as o3d

    chunk = 200_000
    p_WC = np.atleast_2d(np.asarray(p_WC, dtype=np.float64))
    p_WT = np.broadcast_to(np.asarray(p_WT, dtype=np.float64), p_WC.shape)
    scene = raycasting_scene(triangles_W)
    axis = p_WT - p_WC
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    to_camera = p_WC[:, None, :] - p_WM[None, :, :]
    distance = np.linalg.norm(to_camera, axis=2)
    direction = to_camera / np.maximum(distance, 1e-12)[..., None]
    facing = np.einsum("vmk,mk->vm", direction, n_WM) > np.cos(np.radians(max_incidence_deg))
    along = np.einsum("vmk,vk->vm", -to_camera, axis)
    in_cone = along > distance * np.cos(half_fov_rad)
    in_range = (along >= depth_range_m[0]) & (along <= depth_range_m[1])
    candidate = facing & in_cone & in_range
    seen = np.zeros_like(candidate)
    v_index, m_index = np.nonzero(candidate)
    offset = 1e-4
    for start in range(0, len(v_index), chunk):
        v, m = v_index[start:start + chunk], m_index[start:start + chunk]
        origins = p_WM[m] + offset * direction[v, m]
        rays = np.concatenate([origins, direction[v, m]], axis=1).astype(np.float32)
        hit = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        seen[v, m] = hit >= distance[v, m] - offset
    return seen


def draw_views(sphere, rng: np.random.Generator, roll_range_deg):
    """An endless stream of (phi, theta, roll) radians: uniform on the cap, roll uniform in the range."""
    lim = sphere.limits
    while True:
        c = rng.uniform(np.cos(lim.phi_max), np.cos(lim.phi_min))
        theta = rng.uniform(lim.theta_min, lim.theta_max)
        roll = np.radians(rng.uniform(*roll_range_deg)) if roll_range_deg else sphere.roll
        yield float(np.arccos(c)), float(theta), float(roll)


def measure_scene(name: str, n_views: int, roll_range_deg, seed: int) -> dict:
    """The forecast and the truth per view of one scene: arrays (V,) under 'all' and 'telling'."""
    scenario = load_scenario(SUITE / f"{name}.yaml")
    assets = prepare_assets(scenario)
    model = part_model(scenario)
    sphere = view_sphere(scenario)
    checker = reachability_checker(scenario, assets=assets)
    station = make_station(scenario, assets=assets)
    context = owned(station.CreateDefaultContext())
    triangles = cell_triangles(scenario, assets)
    K = camera_model(scenario).K
    X_WP = pose(scenario.part.X_WP)
    sets = {"all": forecast_samples(len(model.p_PM))}
    if model.symmetries:
        distance = symmetry_distance_m(model, scenario.matching)
        for i, S in enumerate(model.symmetries):
            telling = np.flatnonzero(telling_samples(model.p_PM, model.n_PM, S, distance,
                                                     scenario.matching.score_normal_deg))
            if len(telling):
                sets[f"telling{i}"] = telling[forecast_samples(len(telling))]
    camera = camera_model(scenario)
    half_fov = min(np.arctan2(camera.width / 2, K[0, 0]), np.arctan2(camera.height / 2, K[1, 1]))
    grazing_before = scenario.sensor.noise.grazing_start_deg if scenario.sensor.noise.enabled else 89.0
    rows = {key: {kind: [] for kind in KINDS + ("ideal", "d400")} for key in sets}
    views = draw_views(sphere, np.random.default_rng(seed), roll_range_deg)
    tries, start = 0, time.perf_counter()
    while len(rows["all"]["d400"]) < n_views and tries < 8 * n_views:
        phi, theta, roll = next(views)
        tries += 1
        X_WS = sphere.sensor_pose(phi, theta, roll)
        reach = checker.check(X_WS)
        if not reach.reachable:
            continue
        scan = take_scan(station, context, reach.q)
        ideal = np.array(station.GetOutputPort("camera.depth_image_ideal").Eval(context).data[:, :, 0])
        p_WC, R_WS = X_WS.translation()[None], X_WS.rotation().matrix()[None]
        for key, index in sets.items():
            p_PM, n_PM = model.p_PM[index], model.n_PM[index]
            p_WM = X_WP.multiply(p_PM.T).T
            n_WM = (X_WP.rotation().matrix() @ n_PM.T).T
            before = forecast_before(p_WM, n_WM, p_WC, sphere.p_WC, triangles, half_fov,
                                     (camera.depth_min_m, camera.depth_max_m), grazing_before)
            rows[key]["before"].append(before.mean())
            for kind, stereo in (("one imager", False), ("after", True)):
                mask = samples_seen(scenario, p_PM, n_PM, p_WC, sphere.p_WC, triangles, R_WS=R_WS, stereo=stereo)
                rows[key][kind].append(mask.mean())
            rows[key]["ideal"].append(rendered_seen(p_WM, n_WM, ideal, K, scan.X_WS).mean())
            rows[key]["d400"].append(rendered_seen(p_WM, n_WM, scan.depth, K, scan.X_WS).mean())
    _log.info("%s: %d views of %d tried, %.0f s", name, len(rows["all"]["d400"]), tries, time.perf_counter() - start)
    result = {key: {kind: np.array(values) for kind, values in table.items()} for key, table in rows.items()}
    telling = [key for key in result if key.startswith("telling")]
    if telling:  # the margin forecast's smallest share over the near-symmetries, per view
        result["telling"] = {kind: np.min([result[key][kind] for key in telling], axis=0) for kind in result["all"]}
    return {key: value for key, value in result.items() if not key.startswith("telling") or key == "telling"}


def _r(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a, b)[0, 1]) if len(a) > 2 and a.std() > 0 and b.std() > 0 else float("nan")


def row(name: str, key: str, t: dict) -> str:
    truth = t["d400"]
    cells = [name, key, str(len(truth)), f"{truth.mean():.3f}", f"{t['ideal'].mean():.3f}"]
    for kind in KINDS:
        cells += [f"{t[kind].mean():.3f}", f"{_r(t[kind], truth):.2f}", f"{np.abs(t[kind] - truth).mean():.3f}"]
    return "| " + " | ".join(cells) + " |"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the results table (markdown)")
    parser.add_argument("--views", type=int, default=30, help="reachable views per scene")
    parser.add_argument("--roll-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                        help="draw each view's roll uniformly in [LO, HI] degrees (default: the scenario's roll)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="these scenes of scenes/suite instead")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    names = args.only or SCENES
    missing = [n for n in names if not (SUITE / f"{n}.yaml").is_file()]
    if missing:
        print(f"bench/forecast: no scene {', '.join(missing)} in {SUITE}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    lines, pooled = [], {}
    for name in names:
        for key, t in measure_scene(name, args.views, args.roll_range, args.seed).items():
            lines.append(row(name, key, t))
            for kind, values in t.items():
                pooled.setdefault(key, {}).setdefault(kind, []).append(values)
    for key, t in pooled.items():
        lines.append(row("**pooled**", key, {kind: np.concatenate(v) for kind, v in t.items()}))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip()
    command = " ".join(["bench/forecast/run.py", *(argv if argv is not None else sys.argv[1:])])
    text = "\n".join([
        "# The seen-fraction forecast against the rendered view",
        "",
        f"`.venv/bin/python {command}` (code {commit}, {platform.node()}, "
        f"{time.perf_counter() - start:.0f} s). See the script's docstring for the method.",
        "",
        "Per scene and sample set (`all`: the forecast's samples of the part; `telling`: those that tell a "
        "near-symmetric part from its twin, the smallest share over its near-symmetries): the views, the "
        "mean seen fraction in the D400 depth (truth) and in the ideal depth, then each forecast's mean, "
        "Pearson r and mean absolute error against the D400 truth: before (main at e93db58: one imager), "
        "one imager (this forecast without the second imager) and after (both imagers, the planner's).",
        "",
        "| scene | samples | views | truth D400 | truth ideal | mean before | r before | MAE before "
        "| mean one imager | r one imager | MAE one imager | mean after | r after | MAE after |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        *lines,
        "",
    ])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
