"""Our backend: PPF voting (Drost 2010, Vidal 2018), pose clustering, point-to-plane ICP.

With a nominal pose (`nominal.py`) every `nominal_reference_stride`-th scene sample is a reference
point and each takes its peak among the near-nominal cells of its accumulator only (`vote_mask`).
"""

from __future__ import annotations

import math

import numpy as np

from bestview_drake.perception.backends.base import Hypothesis
from bestview_drake.perception.clustering import cluster_poses
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.nominal import Nominal, vote_mask
from bestview_drake.perception.ppf import Votes, local_frames, poses_from_votes, reference_stride, vote
from bestview_drake.perception.refine import icp_target, refine_pose
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.perception.score import surface_matches
from bestview_drake.scenario.matching import MatcherConfig

#: The coarse ICP stages of every hypothesis use every 3rd dense model point and about 1000 scene
#: points (the fine stage all of both): they only bring a PPF pose into the fine stage's reach, and
#: Open3D's ICP spends most of its time building the target's KD-tree and the first correspondences.
COARSE_TARGET_EVERY = 3
COARSE_POINTS = 1000


class PpfBackend:
    """Votes with the model's PPF table, clusters the peaks and refines the heaviest clusters.

    Args:
        model: the part, with its trained table.
        config: the matcher settings.
    """

    name = "ppf"

    def __init__(self, model: SurfaceModel, config: MatcherConfig):
        self._model, self._config = model, config
        self._target = icp_target(model)
        self._coarse_target = icp_target(model, COARSE_TARGET_EVERY)
        self._R_M = local_frames(model.n_PM)

    def hypotheses(self, scene: SceneCloud, near: Nominal | None = None) -> list[Hypothesis]:
        """The refine_top heaviest pose clusters, refined; [] for an empty scene.

        Every cluster gets the coarse ICP stages; the one with the most model points on the
        scene surface then gets the fine stage (HALCON's sparse, then dense refinement). With
        `near`, the votes are restricted to poses near the nominal (see the module docstring).
        """
        model, config = self._model, self._config
        stride = config.reference_stride if near is None else config.nominal_reference_stride
        if near is None:  # the nominal search's crop is small; a whole scan's voting is bounded
            stride = reference_stride(scene.p_CS, model.diameter_m, stride)
        references = np.arange(0, len(scene.p_CS), stride)
        allowed = None
        if near is not None:
            allowed = vote_mask(near, model, scene.p_CS[references], local_frames(scene.n_CS[references]), self._R_M,
                                model.table.n_alpha, 0.5 if config.spread_margin > 0 else 0.0,
                                config.sampling_rel * model.diameter_m, math.radians(config.angle_step_deg))
        votes = vote(model.table, len(model.p_PM), scene.p_CS, scene.n_CS, references, model.diameter_m,
                     config.max_votes_per_pair, config.spread_margin, allowed)
        keep = votes.votes > 0
        votes = Votes(votes.reference[keep], votes.model_index[keep], votes.alpha_rad[keep], votes.votes[keep])
        if len(votes.votes) == 0:
            return []
        X = poses_from_votes(votes, model.p_PM, model.n_PM, scene.p_CS, scene.n_CS)
        clusters, weights, _ = cluster_poses(X, votes.votes, config.cluster_distance_rel * model.diameter_m,
                                             math.radians(config.cluster_angle_deg), config.refine_top)
        refined = [refine_pose(X_CP, model, scene, config, self._coarse_target, fine=False,
                               coarse_points=COARSE_POINTS) for X_CP in clusters]
        fits = [surface_matches(X_CP, model, scene, scene.tree_Q, config).sum() for X_CP in refined]
        best = int(np.argmax(fits))
        refined[best] = refine_pose(refined[best], model, scene, config, self._target, fine=True)
        return [Hypothesis(X_CP, float(w)) for X_CP, w in zip(refined, weights)]
