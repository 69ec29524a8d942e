"""The README's picture: the matched models drawn over one real frame's RGB image.

    .venv/bin/python bench/realdata/overlay.py ../shared/realdata/lmo --out bench/realdata/lmo_overlay.png

For every annotated object of the frame, ours (the PPF + ICP matcher, `match_near`: the inspection
case, a nominal pose known to a few mm and degrees, as bench/realdata/run.py's prior trials) finds
the object in the frame's depth. Each matched model is ray cast at the pose found; its silhouette is
filled and outlined over the RGB image (upsampled 1.5 x): green when the pose is correct (ADD, or ADI for the
symmetric objects, < 0.1 d) and accepted (score >= --min-score), amber when correct but rejected
by the score, red when wrong. The label gives the object, the error and the score; the title the
counts and the objects not found.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bestview_drake.geometry.pinhole import backproject  # noqa: E402
from bestview_drake.io import bop  # noqa: E402
from bestview_drake.perception import metrics  # noqa: E402
from bestview_drake.perception.backends import make_backend  # noqa: E402
from bestview_drake.perception.model import load_model  # noqa: E402
from bestview_drake.scenario.matching import MatcherConfig  # noqa: E402

_log = logging.getLogger("overlay")

#: The LM-O objects' names (BOP's LM ids).
NAMES = {1: "ape", 5: "can", 6: "cat", 8: "driller", 9: "duck", 10: "eggbox", 11: "glue", 12: "holepuncher"}
#: BGR colours: correct and accepted, correct but rejected by the score, wrong.
GREEN, AMBER, RED = (60, 200, 60), (0, 170, 255), (40, 40, 230)
#: The picture is drawn at this multiple of the frame's size (the RGB upsampled, bicubic).
SCALE = 1.5


def silhouette(mesh, X_CP: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
    """(H, W) bool: the pixels the mesh covers at pose X_CP (ray cast, pixel centres at integers)."""
    import open3d as o3d

    posed = mesh.copy().apply_transform(X_CP)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(posed.vertices.astype(np.float32)), o3d.core.Tensor(posed.faces.astype(np.uint32)))
    v, u = np.mgrid[0:height, 0:width]
    directions = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((height, width))], axis=-1)
    rays = np.concatenate([np.zeros_like(directions), directions], axis=-1).astype(np.float32)
    return np.isfinite(scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy())


def draw(image: np.ndarray, mask: np.ndarray, colour) -> None:
    """Tints the mask and outlines it, in place (BGR uint8)."""
    import cv2

    tint = image.copy()
    tint[mask] = colour
    image[:] = cv2.addWeighted(tint, 0.35, image, 0.65, 0)
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    cv2.drawContours(image, contours, -1, colour, 3, cv2.LINE_AA)


def write_label(image: np.ndarray, mask: np.ndarray, colour, label: str) -> None:
    """The label in a dark box at the mask's centre, in place."""
    import cv2

    v, u = np.nonzero(mask)
    if not len(v):
        return
    (w, h), _ = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    x = int(np.clip(u.mean() - w / 2, 2, image.shape[1] - w - 2))
    y = int(np.clip(v.mean() + h / 2, h + 30, image.shape[0] - 4))
    cv2.rectangle(image, (x - 3, y - h - 4), (x + w + 3, y + 5), (20, 20, 20), -1)
    cv2.putText(image, label, (x, y), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)


def main(argv: list[str] | None = None) -> int:
    import cv2
    from run import perturbed  # bench/realdata/run.py: the prior trials' nominal poses

    from bestview_drake.perception.matcher import match_near

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", type=Path, help="a BOP folder (../shared/realdata/lmo)")
    parser.add_argument("--frame", default=None, help="SCENE/IM (default: the folder's first frame)")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    parser.add_argument("--min-score", type=float, default=0.2, help="acceptance threshold (online min_score)")
    parser.add_argument("--nominal-offset-mm", type=float, default=5.0, help="as bench/realdata/run.py")
    parser.add_argument("--nominal-offset-deg", type=float, default=5.0, help="as bench/realdata/run.py")
    parser.add_argument("--seed", type=int, default=0, help="as bench/realdata/run.py")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", datefmt="%H:%M:%S")
    warnings.filterwarnings("ignore", category=RuntimeWarning)

    scene_id, im_id = map(int, args.frame.split("/")) if args.frame else bop.list_frames(args.dataset)[0]
    frame = bop.load_frame(args.dataset, scene_id, im_id)
    rgb_path = frame.scene_dir / "rgb" / f"{im_id:06d}.png"
    image = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    if image is None:
        raise SystemExit(f"{rgb_path}: missing or not an image; the picture needs the frame's RGB")
    H, W = frame.depth_m.shape
    size = (round(SCALE * W), round(SCALE * H))
    image = cv2.resize(image, size, interpolation=cv2.INTER_CUBIC)
    labels = []
    p_CQ = backproject(frame.depth_m, frame.K)
    config = dataclasses.replace(MatcherConfig(), backend="ppf")
    correct_count, accepted_count, missing = 0, 0, []
    for obj in frame.objects:
        truth = bop.load_model(args.dataset, obj.obj_id)
        model = load_model(truth.mesh, config)
        nominal = perturbed(obj.X_CP, args.nominal_offset_mm / 1000, args.nominal_offset_deg,
                            args.seed + 1000 * scene_id + 100 * im_id + obj.gt_index)
        match = match_near(model, p_CQ, nominal, config=config, backend=make_backend(model, config))
        error = metrics.add_or_adi(match.X_CP, obj.X_CP, truth.mesh.vertices, truth.symmetric)
        correct = bool(match.found and error < 0.1 * truth.diameter_m)
        accepted = correct and match.score >= args.min_score
        correct_count += correct
        accepted_count += accepted
        colour = GREEN if accepted else AMBER if correct else RED
        name = NAMES.get(obj.obj_id, f"obj {obj.obj_id}")
        label = f"{name} {1000 * error:.0f} mm, {match.score:.2f}" if match.found else f"{name}: not found"
        _log.info("%s: found %s, %s %.1f mm, score %.3f, %.2f s", name, match.found,
                  "ADI" if truth.symmetric else "ADD", 1000 * error, match.score, match.time_s)
        if match.found:
            mask = cv2.resize(silhouette(truth.mesh, match.X_CP, frame.K, W, H).astype(np.uint8), size,
                              interpolation=cv2.INTER_NEAREST) > 0
            draw(image, mask, colour)
            labels.append((mask, colour, label))
        else:
            missing.append(f"{name} ({100 * obj.visib_fract:.0f} % visible)")
    for mask, colour, label in labels:  # on top of every silhouette
        write_label(image, mask, colour, label)
    W = size[0]
    title = (f"LM-O {scene_id}/{im_id} (Kinect v1): {correct_count} of {len(frame.objects)} correct, "
             f"{accepted_count} accepted (score >= {args.min_score:g})" + (f"; not found: {', '.join(missing)}" if missing else ""))
    cv2.rectangle(image, (0, 0), (W, 26), (0, 0, 0), -1)
    cv2.putText(image, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(args.out), image, [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise SystemExit(f"{args.out}: cannot write the PNG")
    print(f"{title}; written to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
