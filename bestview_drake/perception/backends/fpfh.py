"""Open3D's global registration: FPFH features, RANSAC on feature matches, then our ICP.

Rusu, Blodow and Beetz, "Fast point feature histograms (FPFH) for 3D registration" (ICRA 2009);
Open3D's `registration_ransac_based_on_feature_matching` (Zhou, Park and Koltun, "Open3D",
2018). No PPF: free of MVTec's patents on Drost's method (see the package docstring). The model and
the scene are the clouds sampled at `sampling_rel` x d; features use a radius of 5 samples.
"""

from __future__ import annotations

import time

import numpy as np
import open3d as o3d

from bestview_drake.perception.backends.base import Hypothesis
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.nominal import Nominal
from bestview_drake.perception.refine import icp_target, refine_pose
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.scenario.matching import MatcherConfig

_FEATURE_RADIUS = 5.0  # x the sampling distance
_RANSAC_ITERATIONS = 100_000
_RANSAC_CONFIDENCE = 0.999


class FpfhBackend:
    """Matches FPFH features of the model's and the scene's samples with RANSAC.

    Args:
        model: the part.
        config: sampling_rel, seed and the ICP settings.

    Attributes:
        train_time_s: seconds the model's features took.
    """

    name = "fpfh"

    def __init__(self, model: SurfaceModel, config: MatcherConfig):
        self._model, self._config = model, config
        self._step = config.sampling_rel * model.diameter_m
        start = time.perf_counter()
        self._source = _oriented(model.p_PM, model.n_PM)
        self._source_features = self._features(self._source)
        self.train_time_s = time.perf_counter() - start
        self._target = icp_target(model)

    def _features(self, cloud: o3d.geometry.PointCloud):
        return o3d.pipelines.registration.compute_fpfh_feature(
            cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=_FEATURE_RADIUS * self._step, max_nn=100))

    def hypotheses(self, scene: SceneCloud, near: Nominal | None = None) -> list[Hypothesis]:
        """One pose: RANSAC's best, refined by the coarse and fine ICP stages (`near` is not used:
        the matcher keeps the near-nominal hypotheses)."""
        reg = o3d.pipelines.registration
        target = _oriented(scene.p_CS, scene.n_CS)
        o3d.utility.random.seed(self._config.seed)
        result = reg.registration_ransac_based_on_feature_matching(
            self._source, target, self._source_features, self._features(target), False, 1.5 * self._step,
            reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
             reg.CorrespondenceCheckerBasedOnDistance(1.5 * self._step)],
            reg.RANSACConvergenceCriteria(_RANSAC_ITERATIONS, _RANSAC_CONFIDENCE))
        if len(result.correspondence_set) < 3:
            return []
        X_CP = np.asarray(result.transformation, dtype=float)
        X_CP = refine_pose(X_CP, self._model, scene, self._config, self._target, fine=False)
        X_CP = refine_pose(X_CP, self._model, scene, self._config, self._target, fine=True)
        return [Hypothesis(X_CP, float(len(result.correspondence_set)))]


def _oriented(p: np.ndarray, n: np.ndarray) -> o3d.geometry.PointCloud:
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p))
    cloud.normals = o3d.utility.Vector3dVector(n)
    return cloud
