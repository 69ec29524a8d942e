"""Our backend: PPF voting (Drost 2010, Vidal 2018), pose clustering, point-to-plane ICP."""

from __future__ import annotations

import math

import numpy as np

from bestview_drake.perception.config import MatcherConfig
from bestview_drake.perception.matcher import Hypothesis
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.poses import cluster_poses
from bestview_drake.perception.ppf import poses_from_votes, vote
from bestview_drake.perception.refine import icp_target, refine_pose
from bestview_drake.perception.scene import SceneCloud

#: The coarse ICP stages of every hypothesis use every 3rd dense model point and about 1000 scene
#: points (the fine stage all of both): they only bring a PPF pose into the fine stage's reach, and
#: Open3D's ICP spends most of its time building the target's KD-tree and the first correspondences.
COARSE_TARGET_EVERY = 3
COARSE_POINTS = 1000
from bestview_drake.perception.score import surface_matches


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

    def hypotheses(self, scene: SceneCloud) -> list[Hypothesis]:
        """The refine_top heaviest pose clusters, refined; [] for an empty scene.

        Every cluster gets the coarse ICP stages; the one with the most model points on the
        scene surface then gets the fine stage (HALCON's sparse, then dense refinement).
        """
        model, config = self._model, self._config
        references = np.arange(0, len(scene.p_CS), config.reference_stride)
        votes = vote(model.table, len(model.p_PM), scene.p_CS, scene.n_CS, references, model.diameter_m,
                     config.max_votes_per_pair, config.spread_margin)
        if len(votes.votes) == 0:
            return []
        X = poses_from_votes(votes, model.p_PM, model.n_PM, scene.p_CS, scene.n_CS)
        clusters, weights, _ = cluster_poses(X, votes.votes, config.cluster_distance_rel * model.diameter_m,
                                             math.radians(config.cluster_angle_deg), config.refine_top)
        refined = [refine_pose(X_CP, model, scene, config, self._coarse_target, fine=False,
                               coarse_points=COARSE_POINTS) for X_CP in clusters]
        fits = [surface_matches(X_CP, model, scene, scene.tree_Q, config.score_distance_rel * model.diameter_m,
                                config.score_normal_deg).sum() for X_CP in refined]
        best = int(np.argmax(fits))
        refined[best] = refine_pose(refined[best], model, scene, config, self._target, fine=True)
        return [Hypothesis(X_CP, float(w)) for X_CP, w in zip(refined, weights)]
