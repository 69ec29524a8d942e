"""The simulator against reality: the same depth statistics on a real frame and on our D400 scans.

    .venv/bin/python bench/realdata/sensor_stats.py ../shared/realdata/lmo [--frame 2/3] [--out bench/realdata/sensor_stats.md]

Rows (statistics of `bestview_drake/sensing/depth_stats.py`, all from the depth alone):
- the real BOP frame (LM-O: a Kinect v1, structured light, 640 x 480);
- the same scene re-rendered: the ground-truth objects at their poses on the table plane fitted to
  the real depth (seeded RANSAC), ray cast with the frame's K (the unannotated clutter is missing),
  ideal and with the D400 effects at that K (a D415's baseline and noise: the D400 model is not
  fitted to the Kinect), before (`D400Effects.edges_off()`, the thesis's effects) and now;
- the demo station's scan (`bestview sense scenes/demo.yaml --phi 55 --theta 244`: the D415 at
  1280 x 720, ~0.5 m), its ideal render with the same two sets of effects.

The Kinect frame tests the form of the effects (where holes lie, whether depth is quantised in
disparity), not the D400's numbers.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from bestview_drake.io import bop  # noqa: E402
from bestview_drake.sensing import depth_stats  # noqa: E402
from bestview_drake.sensing.d400 import D400Effects, apply_d400_effects, rng_for_image  # noqa: E402

_log = logging.getLogger("sensor_stats")

#: Depth bins (m) of the inverse-depth steps, per row kind.
STEP_BINS = {"lmo": ((0.9, 1.0), (1.0, 1.1), (1.1, 1.3)), "demo": ((0.4, 0.45), (0.45, 0.5), (0.5, 0.6))}


def back_project(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points of the valid pixels."""
    v, u = np.nonzero(depth_stats.valid_mask(depth_m))
    z = depth_m[v, u]
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)


def ransac_plane(p: np.ndarray, tolerance_m: float = 0.01, iterations: int = 300, seed: int = 0) -> np.ndarray:
    """The plane (a, b, c, e) with a x + b y + c z + e = 0, |(a, b, c)| = 1, that most points lie on."""
    rng = np.random.default_rng(seed)
    sample = p[rng.choice(len(p), min(len(p), 20000), replace=False)]
    best, plane = -1, None
    for _ in range(iterations):
        q = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(q[1] - q[0], q[2] - q[0])
        if np.linalg.norm(n) < 1e-9:
            continue
        n /= np.linalg.norm(n)
        count = int(np.sum(np.abs((sample - q[0]) @ n) < tolerance_m))
        if count > best:
            best, plane = count, np.r_[n, -n @ q[0]]
    return plane


def raycast(meshes, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W) float32 ideal depth (m, +inf = no hit) of meshes (vertices, faces) in the camera frame."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for vertices, faces in meshes:
        scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)), o3d.core.Tensor(np.asarray(faces, np.uint32)))
    v, u = np.mgrid[0:height, 0:width]
    directions = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((height, width))], axis=-1)
    rays = np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()  # the directions have z = 1: t is the depth
    return np.where(np.isfinite(t), t, np.inf).astype(np.float32)


def lmo_rerender(dataset: Path, frame: bop.BopFrame) -> np.ndarray:
    """The frame's scene as ground truth and the fitted table give it, ideal depth (m, +inf = none)."""
    meshes = []
    for obj in frame.objects:
        mesh = bop.load_model(dataset, obj.obj_id).mesh.copy().apply_transform(obj.X_CP)
        meshes.append((mesh.vertices, mesh.faces))
    plane = ransac_plane(back_project(frame.depth_m, frame.K))
    n = plane[:3]
    centre = -plane[3] * n
    a = np.cross(n, [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    quad = np.array([centre + 5.0 * (sa * a + sb * b) for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
    meshes.append((quad, np.array([[0, 1, 2], [0, 2, 3]])))
    H, W = frame.depth_m.shape
    return raycast(meshes, frame.K, W, H)


def demo_render(scenario_path: Path, phi_deg: float, theta_deg: float):
    """(ideal depth, K, the scenario's D400 effects) of the station's view, as `bestview sense` takes it."""
    from bestview_drake.geometry.viewpoints import wrap_angle
    from bestview_drake.planning.reachability import reachability_checker
    from bestview_drake.scenario import load_scenario
    from bestview_drake.sensing.scan import take_scan
    from bestview_drake.station.builder import camera_model, d400_effects, make_station
    from bestview_drake.views import view_sphere

    scenario = load_scenario(scenario_path)
    X_WS = view_sphere(scenario).sensor_pose(math.radians(phi_deg), wrap_angle(math.radians(theta_deg)))
    reach = reachability_checker(scenario).check(X_WS)
    if not reach.reachable:
        raise SystemExit(f"the view phi={phi_deg} theta={theta_deg} is not reachable ({reach.reason})")
    diagram = make_station(scenario)
    context = diagram.CreateDefaultContext()
    take_scan(diagram, context, reach.q)  # sets the arm
    ideal = np.array(diagram.GetOutputPort("camera.depth_image_ideal").Eval(context).data[:, :, 0])
    return ideal, camera_model(scenario).K, d400_effects(scenario), scenario.seed


def statistics(depth_m: np.ndarray, bins, within: np.ndarray | None = None) -> dict:
    """The row of one depth image; holes counted among the pixels `within` (default all)."""
    band = depth_stats.edge_band(depth_m)
    holes = depth_stats.hole_fractions(depth_m, band, within)
    z, rms = depth_stats.plane_residuals(depth_m, band)
    flying, flying_count = depth_stats.flying_fraction(depth_m, band)
    left, right = depth_stats.shadow_sides(depth_m, within=within)
    steps = []
    for lo, hi in bins:
        gaps = depth_stats.inverse_depth_steps(depth_m, lo, hi)
        steps.append(float(np.median(gaps)) if len(gaps) else float("nan"))
    valid = depth_stats.valid_mask(depth_m)
    return {"median_z": float(np.median(depth_m[valid])), "rms_z2_mm": 1000 * float(np.median(rms / z**2)) if len(z) else float("nan"),
            "tiles": len(z), "holes": holes.overall, "holes_band": holes.in_band, "holes_off": holes.off_band,
            "left": left, "right": right, "flying": flying, "flying_count": flying_count, "steps": steps}


def table(rows: list[tuple[str, dict]], bins) -> list[str]:
    head = ("| depth image | median z (m) | plane-fit RMS / z^2 (mm at 1 m) | holes: all / edge band / off it | "
            "holes around edges, foreground right / left | flying pixels (% of valid band px, count) | "
            + " | ".join(f"median step of 1/z, {lo}-{hi} m (1e-3 / m)" for lo, hi in bins) + " |")
    lines = [head, "|" + "---|" * (6 + len(bins))]
    for name, r in rows:
        steps = " | ".join(f"{1000 * s:.3g}" for s in r["steps"])
        lines.append(f"| {name} | {r['median_z']:.3f} | {r['rms_z2_mm']:.2f} | {100 * r['holes']:.1f} / "
                     f"{100 * r['holes_band']:.1f} / {100 * r['holes_off']:.1f} % | {100 * r['left']:.1f} / "
                     f"{100 * r['right']:.1f} % | {100 * r['flying']:.2f} ({r['flying_count']}) | {steps} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="a BOP folder (../shared/realdata/lmo)")
    parser.add_argument("--frame", default=None, help="SCENE/IM (default: the folder's first frame)")
    parser.add_argument("--scenario", type=Path, default=ROOT / "scenes" / "demo.yaml", help="the station's scenario")
    parser.add_argument("--view", type=float, nargs=2, default=(55.0, 244.0), metavar=("PHI", "THETA"))
    parser.add_argument("--out", type=Path, default=None, help="write the Markdown table here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    warnings.filterwarnings("ignore", category=RuntimeWarning)

    scene_id, im_id = map(int, args.frame.split("/")) if args.frame else bop.list_frames(args.dataset)[0]
    frame = bop.load_frame(args.dataset, scene_id, im_id)
    ideal = lmo_rerender(args.dataset, frame)
    d400 = D400Effects.d415(float(frame.K[0, 0]))
    rng = rng_for_image(0, ideal)
    lmo_rows = [
        (f"real: LM-O {scene_id}/{im_id} (Kinect v1)", statistics(frame.depth_m, STEP_BINS["lmo"])),
        ("re-rendered, ideal", statistics(np.where(np.isfinite(ideal), ideal, 0.0), STEP_BINS["lmo"])),
        ("re-rendered + D400 effects before", statistics(apply_d400_effects(ideal, frame.K, d400.edges_off(), rng), STEP_BINS["lmo"])),
        ("re-rendered + D400 effects now", statistics(apply_d400_effects(ideal, frame.K, d400, rng_for_image(0, ideal)), STEP_BINS["lmo"])),
    ]
    demo_ideal, K_demo, effects, seed = demo_render(args.scenario, *args.view)
    surface = np.isfinite(demo_ideal) & (demo_ideal > 0)  # the cell leaves part of the view empty
    demo_rows = [
        ("demo station, ideal", statistics(np.where(surface, demo_ideal, 0.0), STEP_BINS["demo"], surface)),
        ("demo station + D400 effects before", statistics(apply_d400_effects(
            demo_ideal, K_demo, effects.edges_off(), rng_for_image(seed, demo_ideal)), STEP_BINS["demo"], surface)),
        ("demo station + D400 effects now", statistics(apply_d400_effects(
            demo_ideal, K_demo, effects, rng_for_image(seed, demo_ideal)), STEP_BINS["demo"], surface)),
    ]
    fb_lmo, fb_demo = d400.fx_px * d400.baseline_m, effects.fx_px * effects.baseline_m
    lines = ["# The simulator against reality: depth statistics", "",
             "Command (from the repository root):", "",
             "    .venv/bin/python bench/realdata/sensor_stats.py ../shared/realdata/lmo --out bench/realdata/sensor_stats.md", "",
             f"## LM-O frame {scene_id}/{im_id} and its re-rendering (K of the frame, fx = {frame.K[0, 0]:.1f} px; "
             f"the D400 rows: a D415's B = {1000 * d400.baseline_m:.0f} mm, sigma_d = {d400.sigma_disparity_px} px, so "
             f"f B = {fb_lmo:.1f} px m)", ""]
    lines += table(lmo_rows, STEP_BINS["lmo"])
    lines += ["", f"## The demo station's view (phi {args.view[0]:g}, theta {args.view[1]:g}; D415 1280 x 720, "
              f"fx = {effects.fx_px:.1f} px, f B = {fb_demo:.1f} px m; holes among the {100 * surface.mean():.0f} % "
              "of the pixels where the ideal render has a surface: the cell leaves the rest empty)", ""]
    lines += table(demo_rows, STEP_BINS["demo"])
    real = lmo_rows[0][1]
    lines += ["", "Expected steps of 1/z: a disparity step delta_d gives delta_d / (f B) at every depth; the D400's "
              f"1/32 px gives {1000 / 32 / fb_lmo:.3g}e-3 / m at the LM-O K and {1000 / 32 / fb_demo:.3g}e-3 / m on the "
              f"station; the real Kinect's {1000 * real['steps'][0]:.3g}-{1000 * real['steps'][-1]:.3g}e-3 / m is 1/8 px at "
              "its f B = 572 px x 75 mm (2.9e-3 / m), the same at every depth: quantised in disparity, not in depth."]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text + NOTES)
        _log.info("wrote %s", args.out)
    return 0


NOTES = """
## Reading the table

- **Plane-fit residuals.** The median over 6 x 6 px tiles off the edges of the RMS of z about the
  plane 1/z = a u + b v + c, over z^2. The Kinect's 1.1 mm at 1 m is its quantisation (a 2.9 mm
  step: 0.8 mm RMS) and noise; the D400 rows give the D415's sigma_z / z^2 = sigma_d / (f B) at this
  K (2.5 mm for the 640 px-wide K, 1.6 mm at the station's 1280 px), as the model is meant to: a
  Kinect is not a D400, and nothing here is fitted to it.
- **Holes.** Real: 5 % of the frame, twice as dense in the edge band (pixels within 3 px of a depth
  jump of more than 3 % of z) as off it, and more around edges whose foreground is on the right, i.e.
  on the left of objects: the shadow of a sensor whose second eye (the Kinect's projector, the
  D400's right imager) is to the right. The thesis's effects had no side (their edge holes come from
  the grazing dropout at depth steps, on both sides alike); the occlusion shadow gives the D400 its
  side (the right imager sits at +B, so shadows fall left of objects). The dropout still makes the
  simulated edge band holier than the Kinect's (a form the Kinect cannot settle for a D400).
- **Flying pixels.** Pixels between the two sides of a jump (more than 20 % of the jump from both
  neighbours at 1 or 2 px along u or v). The ideal render has some: steep, curved silhouettes are
  really between, a pixel apart; the sensors lose most of those to grazing dropout, so compare the
  sensor rows with each other. The thesis's effects had fewer than the Kinect; the mixed pixels at
  disparity jumps (probability 0.3, an assumption: no D400 frame was at hand) bring the D400 rows to
  the Kinect's order of magnitude.
- **Steps of 1/z.** The real frame's depth takes discrete values whose spacing in 1/z is the same at
  every depth (a disparity step); the simulated depth was continuous (steps ~1e-6 / m: float32
  rounding among ~10^5 values) and is now quantised to 1/32 px of disparity.

The statistics' code: `bestview_drake/sensing/depth_stats.py`; the effects: `bestview_drake/sensing/d400.py`
(tests: `tests/test_d400_edges.py`).
"""


if __name__ == "__main__":
    sys.exit(main())
