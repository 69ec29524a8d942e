"""Whether a pose is the part: the calibrated "found" decision of a match.

The score (`score.score_pose`) is the share of the whole model on the scan: a half-hidden part
cannot reach much, a wrong pose laid on clutter can reach as much. The decision looks at a pose
the way hypothesis verification does (Aldoma et al., "A global hypotheses verification method for
3D object recognition", ECCV 2012), with three cues, each relative to what the view can see:

- support: of the model's samples the view is predicted to see at the pose (`visibility.visible_from`:
  facing the camera within SQUARE_FACING_DEG, in front of the rest of the part, not behind a scan
  point clearly in front),
  the share on the scan surface (`score.surface_matches`), with at least `found_min_samples` of
  them, the whole-model score at least `min_found_score` and at least `found_min_unoccluded` of
  what the view would see of the part not hidden by the scan in front (a minimum of evidence: a
  pose sunk into a table is "seen" only where it sticks out);
- free space: the share of those predicted-visible samples the sensor saw through (the scan's
  depth in their pixel clearly behind the model's rendered depth, `visibility.seen_through`):
  evidence against, since the part at that pose would have hidden what was measured;
- silhouette: of the model's silhouette pixels the view sees, the share that lies on a depth edge
  of the scan (`visibility.silhouette_edges`): a part really there ends where the depth jumps; a
  pose drawn on a continuous surface (fitted into a table, shifted along a face) does not.

`decide(evidence, config)` compares them with the thresholds of `MatcherConfig` (`found_*`),
calibrated on simulated and real positives and negatives (bench/found/results.md says how).

Frames: P the part, C the cloud's frame. Poses (4, 4), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from bestview_drake.geometry.poses import apply
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.perception.score import inlier_tolerance_m, surface_matches
from bestview_drake.perception.visibility import depth_buffers, silhouette_edges, through_in, visible_in
from bestview_drake.scenario.matching import MatcherConfig


@dataclass(frozen=True)
class FoundEvidence:
    """What the scan says of a pose (module docstring).

    Fields:
        visible: model samples the view is predicted to see at the pose.
        supported: those on the scan surface.
        through: those the sensor saw through (free-space violations).
        silhouette_supported, silhouette_contradicted: silhouette pixels on a depth edge / on a
            continuous surface.
        score: the match's whole-model score (matched less seen-through over all samples).
        unhidden: the samples the view would see at the pose with nothing in front (the part's
            own surface the only occluder).
    """

    visible: int
    supported: int
    through: int
    silhouette_supported: int
    silhouette_contradicted: int
    score: float
    unhidden: int = 0

    @property
    def unoccluded(self) -> float:
        """visible / unhidden: the share of what the view would see of the part that no scan point
        in front hides (0 when nothing would be seen)."""
        return self.visible / self.unhidden if self.unhidden else 0.0

    @property
    def support(self) -> float:
        """supported / visible (0 when nothing is visible)."""
        return self.supported / self.visible if self.visible else 0.0

    @property
    def free_space(self) -> float:
        """through / visible: the share of what the view should see that it saw through (1 when nothing is visible)."""
        return self.through / self.visible if self.visible else 1.0

    @property
    def silhouette(self) -> float:
        """The share of the tested silhouette on a depth edge (0 when none was tested)."""
        tested = self.silhouette_supported + self.silhouette_contradicted
        return self.silhouette_supported / tested if tested else 0.0

    def words(self) -> str:
        return (f"support {self.support:.2f} of {self.visible} visible samples ({self.unoccluded:.2f} of the "
                f"unoccluded), seen through {self.free_space:.2f}, "
                f"silhouette on depth edges {self.silhouette:.2f}, score {self.score:.3f}")


#: The samples counted as what the view can see face the sensor within this angle of the ray:
#: more grazing ones sit where depth sensors drop out (the D400's grazing dropout starts at 75
#: deg) and mixed pixels see past any surface.
SQUARE_FACING_DEG = 70.0

NO_EVIDENCE = FoundEvidence(0, 0, 0, 0, 0, 0.0, 0)


def found_evidence(X_CP: np.ndarray, model: SurfaceModel, scene: SceneCloud, config: MatcherConfig,
                   score: float) -> FoundEvidence:
    """The evidence for the pose X_CP (4, 4) of the part in the prepared scene; `score` is its
    score (`score.score_pose`), carried along for the minimum of evidence."""
    if len(scene.p_CQ) == 0:
        return NO_EVIDENCE
    p_CM, n_CM = apply(X_CP, model.p_PD), model.n_PD @ X_CP[:3, :3].T
    tolerance = float(np.median(inlier_tolerance_m(p_CM, model, scene, config)))
    range_m = float(np.linalg.norm(p_CM.mean(axis=0) - scene.p_CV))
    pixel_m = 2 * max(config.scene_voxel_rel * model.diameter_m, scene.noise.spacing_1m_m * range_m)
    ray = scene.p_CV - p_CM
    square = np.einsum("ij,ij->i", n_CM, ray) > math.cos(math.radians(SQUARE_FACING_DEG)) * np.linalg.norm(ray, axis=1)
    buffers = depth_buffers(p_CM, n_CM, scene.p_CQ, scene.p_CV, pixel_m)  # one splat for the three masks
    unhidden = visible_in(buffers, tolerance, np.inf) & square
    visible = visible_in(buffers, tolerance) & square
    matched = surface_matches(X_CP, model, scene, scene.tree_Q, config)
    through = through_in(buffers, 2 * tolerance) & visible
    jump_m = max(config.found_edge_rel * model.diameter_m, tolerance)
    good, bad = silhouette_edges(p_CM, n_CM, scene.p_CQ, scene.p_CV, pixel_m, tolerance, jump_m)
    return FoundEvidence(int(visible.sum()), int((matched & visible).sum()), int(through.sum()), good, bad,
                         float(score), int(unhidden.sum()))


def decide(evidence: FoundEvidence, config: MatcherConfig) -> bool:
    """Whether the evidence says the part is at the pose: enough evidence (score >=
    min_found_score, above 0, supported >= found_min_samples, unoccluded >= found_min_unoccluded),
    support >= found_min_support,
    free space <= found_max_through, silhouette >= found_min_silhouette."""
    return bool(evidence.score > 0 and evidence.score >= config.min_found_score
                and evidence.supported >= config.found_min_samples
                and evidence.unoccluded >= config.found_min_unoccluded
                and evidence.support >= config.found_min_support
                and evidence.free_space <= config.found_max_through
                and evidence.silhouette >= config.found_min_silhouette)
