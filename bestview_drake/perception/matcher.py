"""Surface matching: the pose of a part in a scene cloud, with a normalized score.

`match_surface(model, p_CQ, ...)` prepares the scene (`scene.prepare_scene`), asks a backend for
refined pose hypotheses, scores each (`score.score_pose`, HALCON-like) and keeps the best score.
`match_near(model, p_CQ, X_CP_nominal, ...)` is the inspection's search near a known nominal pose
(`nominal.py`): a crop, votes restricted to near-nominal poses, the nominal refined as one more
hypothesis, and "not found" when no refined pose lies within the limits. A match is `found` when
its best pose passes the calibrated decision of `found.py` (what the view can see of it on the
scan, free space, the silhouette against the depth edges; never found with score 0).
The backends (`backends.make_backend`, each a `backends.base.Backend`): ours, "ppf" (point pair
features after Drost et al. 2010 with the improvements of Vidal et al. 2018, and point-to-plane ICP);
"opencv" (OpenCV's `cv2.ppf_match_3d`, Drost's method, and its ICP); "fpfh" (Open3D's FPFH features,
RANSAC and our ICP). All are scored alike, so their scores compare.

Frames: P is the part's (mesh) frame, C the frame the scene cloud is given in (the camera frame
of a scan, or the world).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass

import numpy as np

from bestview_drake.geometry.poses import pose_error
from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.backends.base import Backend, Hypothesis
from bestview_drake.perception.found import FoundEvidence, decide, found_evidence
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.noise import DepthNoise
from bestview_drake.perception.nominal import Nominal, near_roi, nominal_of
from bestview_drake.perception.refine import icp_target, refine_pose
from bestview_drake.perception.scene import Roi, SceneCloud, prepare_scene
from bestview_drake.perception.score import score_pose, surface_matches
from bestview_drake.scenario.matching import MatcherConfig

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Match:
    """The result of matching a part in a scene.

    Fields:
        X_CP: (4, 4) estimated pose of the part frame P in the cloud frame C (identity if none).
        score: fraction of the model's points on the scene surface, in [0, 1] (HALCON-like).
        score_visible: fraction of the model points the viewpoint sees that are on the surface.
        votes: the backend's raw confidence of the chosen pose (PPF votes, RANSAC inliers).
        hypotheses: how many refined hypotheses were scored.
        time_s: wall time of the match (scene preparation included, model training not).
        backend: the backend's name.
        margin: how much more of the model the chosen pose lays on the scene than its best
            rival does (fractions of the model's points): the hypotheses far from it in pose
            (`far_in_pose`) and its twins under the part's near-symmetries (a backwards part);
            0 when the chosen score is 0; NaN when nothing was found.
            A small margin means the view cannot tell the part from its twin.
        found: whether a pose was found: the calibrated decision of `found.decide` on the best
            hypothesis (its score at least `min_found_score` and above 0, what the view can see of
            it supported, free space and the silhouette); the pose and scores are reported either way.
        evidence: the `found.FoundEvidence` of the chosen pose (None when nothing was scored).
        telling: for a near-symmetric part, the share of the model's dense samples that tell the
            part from its twin (`SurfaceModel.telling_PD`, the fewest over the twins) lying on the
            scan at the chosen pose: how much of the telling feature the view shows (a count, where
            the margin is a difference of two fits); NaN for a part with no near-symmetry.
        margin_sigma: the margin's noise, sqrt(discordant samples) / samples (`_telling_and_noise`);
            NaN with no rival or nothing found.
    """

    X_CP: np.ndarray
    score: float
    score_visible: float
    votes: float
    hypotheses: int
    time_s: float
    backend: str
    margin: float = float("nan")
    found: bool = False
    evidence: FoundEvidence | None = None
    telling: float = float("nan")
    margin_sigma: float = float("nan")


def match_scene(backend: Backend, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig,
                near: Nominal | None = None) -> Match:
    """Matches in a prepared scene: the backend's hypothesis with the best score.

    With `near` (the nominal search) the nominal pose, refined, is one more hypothesis and only
    the refined hypotheses within its limits (`Nominal.admits`) are kept; none kept: not found.
    """
    start = time.perf_counter()
    if scene.empty:
        return Match(np.eye(4), 0.0, 0.0, 0.0, 0, time.perf_counter() - start, backend.name)
    hypotheses = backend.hypotheses(scene, near)
    if near is not None:
        hypotheses = [h for h in hypotheses + [_from_nominal(near, model, scene, config)] if near.admits(h.X_CP, model)]
    if not hypotheses:
        return Match(np.eye(4), 0.0, 0.0, 0.0, 0, time.perf_counter() - start, backend.name)
    scores = [score_pose(h.X_CP, model, scene, config, visibility=False) for h in hypotheses]
    best = max(range(len(hypotheses)), key=lambda i: (scores[i].score, hypotheses[i].votes))
    _log.debug("%s: %d hypotheses, scores %s", backend.name, len(hypotheses),
               ", ".join(f"{s.score:.3f}" for s in scores))
    chosen = score_pose(hypotheses[best].X_CP, model, scene, config)
    # The margin compares how much of the model each pose lays on the scene (matched / total,
    # before the score's constraint test: a twin explains the data as well or it does not).
    fit = lambda s: s.matched / s.total if s.total else 0.0  # noqa: E731
    rivals = [(fit(scores[i]), h.X_CP) for i, h in enumerate(hypotheses)
              if far_in_pose(h.X_CP, hypotheses[best].X_CP, model.diameter_m)]
    # The chosen pose's twins under the part's near-symmetries, refined as a hypothesis is (the
    # coarse ICP stages): what a backwards part would score.
    X_best = hypotheses[best].X_CP
    target = icp_target(model) if model.symmetries else None
    # (`fit` reads only the matched count: `surface_matches` is all of the score it needs.)
    for S in model.symmetries:
        X_twin = refine_pose(X_best @ S, model, scene, config, target, fine=False)
        rivals.append((int(surface_matches(X_twin, model, scene, None, config).sum()) / len(model.p_PD), X_twin))
    rival = max(rivals, key=lambda r: r[0], default=(0.0, None))
    margin = fit(scores[best]) - rival[0] if chosen.score > 0 else 0.0
    telling, margin_sigma = (_telling_and_noise(X_best, rival[1], model, scene, config) if chosen.score > 0
                             else (0.0 if model.telling_PD else float("nan"), float("nan")))
    evidence = found_evidence(X_best, model, scene, config, chosen.score)
    return Match(X_best, chosen.score, chosen.score_visible, float(hypotheses[best].votes),
                 len(hypotheses), time.perf_counter() - start, backend.name, float(margin), decide(evidence, config),
                 evidence, telling, margin_sigma)


def _telling_and_noise(X_best: np.ndarray, X_rival: np.ndarray | None, model: SurfaceModel, scene: SceneCloud,
                       config: MatcherConfig) -> tuple[float, float]:
    """(`Match.telling`, `Match.margin_sigma`) of the chosen pose X_best (4, 4) against its best
    rival X_rival (4, 4; None: no rival).

    The margin is a difference of two fits: the model samples on the scan at the chosen pose and
    not at the rival's (b), less those on it at the rival's and not at the chosen one (c), over
    the samples. Under "the two explain the scan alike" each of the b + c discordant samples falls
    either way: the difference's noise is sqrt(b + c) / total (McNemar's test). The telling share
    is a count, not a difference: the samples that tell the part from its twin (`model.telling_PD`,
    the fewest over the twins) on the scan at the chosen pose.
    """
    total = len(model.p_PD)
    on_best = surface_matches(X_best, model, scene, None, config)
    telling = min((int(np.count_nonzero(on_best & mask)) / total for mask in model.telling_PD), default=float("nan"))
    if X_rival is None:
        return telling, float("nan")
    on_rival = surface_matches(X_rival, model, scene, None, config)
    discordant = int(np.count_nonzero(on_best != on_rival))
    return telling, math.sqrt(max(discordant, 1)) / total


#: Two poses are "far" apart when they differ by more than this rotation or this fraction of the
#: part's diameter: far enough to be a different placement, not a refinement of the same one.
FAR_ANGLE_DEG, FAR_DISTANCE_REL = 30.0, 0.1


def far_in_pose(X_a: np.ndarray, X_b: np.ndarray, diameter_m: float) -> bool:
    """Whether two part poses (4, 4) differ by more than FAR_ANGLE_DEG or FAR_DISTANCE_REL x d."""
    distance_m, angle_deg = pose_error(X_a, X_b)
    return bool(angle_deg > FAR_ANGLE_DEG or distance_m > FAR_DISTANCE_REL * diameter_m)


def match_surface(model: SurfaceModel, p_CQ: np.ndarray, n_CQ: np.ndarray | None = None,
                  p_CV: np.ndarray | None = None, config: MatcherConfig | None = None,
                  roi: Roi | None = None, backend: Backend | None = None) -> Match:
    """Finds the part in a scene cloud.

    Args:
        model: the part (`model.load_model`).
        p_CQ: (N, 3) scene points in the cloud frame C, metres; rows with NaN are dropped.
        n_CQ: (N, 3) normals or None (estimated, turned towards p_CV).
        p_CV: (3,) the viewpoint (the sensor's position) in C; None = the origin, right for a
            camera-frame scan.
        config: the matcher settings (default MatcherConfig()).
        roi: optional crop around the nominal part centre (`nominal_roi`).
        backend: a backend made for this model (`backends.make_backend`), reused between calls;
            default: one made for config.backend.

    Returns:
        The match; score 0 and `found` false when the scene is empty or nothing is found.

    Raises:
        PointCloudError: the cloud or normals have the wrong shape.
    """

    config = config or MatcherConfig()
    start = time.perf_counter()
    scene = prepare_scene(p_CQ, n_CQ, np.zeros(3) if p_CV is None else p_CV, model.diameter_m, config, roi)
    backend = backend or make_backend(model, config)
    result = match_scene(backend, model, scene, config)
    return dataclasses.replace(result, time_s=time.perf_counter() - start)


def match_near(model: SurfaceModel, p_CQ: np.ndarray, X_CP_nominal: np.ndarray, n_CQ: np.ndarray | None = None,
               p_CV: np.ndarray | None = None, config: MatcherConfig | None = None, backend: Backend | None = None,
               noise: DepthNoise | None = None) -> Match:
    """Finds the part near its nominal pose, or says it is not there (the inspection case, `nominal.py`).

    Args:
        model: the part.
        p_CQ: (N, 3) scene points in C, metres (the whole scan: it is cropped here).
        X_CP_nominal: (4, 4) the nominal pose of the part in C.
        n_CQ, p_CV, backend: as `match_surface`.
        config: the matcher settings; nominal_distance_m and nominal_angle_deg are the limits.
        noise: the scan's depth noise; default: the preset of config, else measured on the crop.

    Returns:
        The best match within the limits; `found` false when no refined pose lies within them
        (score 0, identity pose) or the best scores below `min_found_score`.
    """

    config = config or MatcherConfig()
    start = time.perf_counter()
    near = nominal_of(model, X_CP_nominal, config)
    scene = prepare_scene(p_CQ, n_CQ, np.zeros(3) if p_CV is None else p_CV, model.diameter_m, config,
                          near_roi(model, near), noise)
    backend = backend or make_backend(model, config)
    result = match_scene(backend, model, scene, config, near)
    return dataclasses.replace(result, time_s=time.perf_counter() - start)


def _from_nominal(near: Nominal, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig) -> Hypothesis:
    """The nominal pose refined by the coarse and fine ICP stages, a hypothesis with no votes."""
    target = icp_target(model)
    X_CP = refine_pose(near.X_CP, model, scene, config, target, fine=False)
    return Hypothesis(refine_pose(X_CP, model, scene, config, target, fine=True), 0.0)


def nominal_roi(model: SurfaceModel, X_CP_nominal: np.ndarray, config: MatcherConfig) -> Roi:
    """The region of interest around a nominal part pose: the part's centre, roi_radius_rel x d."""
    centre = X_CP_nominal[:3, :3] @ model.p_PO + X_CP_nominal[:3, 3]
    return Roi(centre, config.roi_radius_rel * model.diameter_m)
