"""OpenCV's PPF (`cv2.ppf_match_3d`, opencv-contrib): Drost et al. 2010 as OpenCV implements it.

The detector samples the model and the scene by quantizing their bounding boxes
(`relativeSamplingStep`, `relativeSceneDistance`), votes with every `1 / relativeSceneSampleStep`-th
scene point as reference, clusters the poses and returns them by votes; OpenCV's own ICP
(Picky ICP, a point-to-plane variant on a multi-resolution pyramid) refines them. The settings are
mapped from ours: the same sampling distance relative to d, angle step and reference stride.
"""

from __future__ import annotations

import time

import numpy as np

from bestview_drake.perception.backends.base import Hypothesis
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.perception.nominal import Nominal
from bestview_drake.perception.scene import SceneCloud
from bestview_drake.scenario.matching import MatcherConfig

#: OpenCV's ICP settings: iterations, tolerance, rejection scale, pyramid levels.
_ICP = (100, 0.005, 2.5, 6)


class OpenCvPpfBackend:
    """Trains a `cv2.ppf_match_3d.PPF3DDetector` on the model's samples and matches with it.

    OpenCV's training time grows fast with the size of the cloud it is given (about 5 s for 1,000
    points and 70 s for 6,000 on this project's 2-core machine), so it is given the samples at
    `sampling_rel` x d, which its own sampling then keeps; its ICP gets the dense samples.

    Args:
        model: the part.
        config: sampling_rel, angle_step_deg, reference_stride, refine_top.

    Attributes:
        train_time_s: seconds OpenCV's training took.
    """

    name = "opencv"

    def __init__(self, model: SurfaceModel, config: MatcherConfig):
        import cv2

        self._config, self._model = config, model
        self._model_cloud = np.hstack([model.p_PD, model.n_PD]).astype(np.float32)
        samples = np.hstack([model.p_PM, model.n_PM]).astype(np.float32)
        self._detector = cv2.ppf_match_3d.PPF3DDetector(
            config.sampling_rel, config.sampling_rel, int(round(360.0 / config.angle_step_deg)))
        start = time.perf_counter()
        self._detector.trainModel(samples)
        self.train_time_s = time.perf_counter() - start
        self._icp = cv2.ppf_match_3d.ICP(*_ICP)

    def hypotheses(self, scene: SceneCloud, near: Nominal | None = None) -> list[Hypothesis]:
        """OpenCV's refine_top best poses by votes, refined by OpenCV's ICP (`near` is not used: the
        matcher keeps the near-nominal hypotheses)."""
        sampled = np.hstack([scene.p_CS, scene.n_CS]).astype(np.float32)
        # OpenCV samples the scene relative to its bounding box: scale our step to it.
        extent = float(np.max(np.ptp(scene.p_CS, axis=0)))
        relative = min(1.0, self._config.sampling_rel * self._model.diameter_m / max(extent, 1e-9))
        results = self._detector.match(sampled, 1.0 / self._config.reference_stride, relative)
        results = list(results)[: self._config.refine_top]
        if not results:
            return []
        cloud = np.hstack([scene.p_CQ, scene.n_CQ]).astype(np.float32)
        _, refined = self._icp.registerModelToScene(self._model_cloud, cloud, results)
        return [Hypothesis(np.asarray(r.pose, dtype=float), float(r.numVotes)) for r in refined]
