"""A LeafSystem that finds the part in a point cloud: the pose and the score of the match."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.perception import PointCloud
from pydrake.systems.framework import BasicVector, Context, LeafSystem, ValueProducer

from bestview_drake.perception.backends import make_backend
from bestview_drake.perception.matcher import Match, match_surface, nominal_roi
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.scenario.matching import MatcherConfig


class SurfaceMatcher(LeafSystem):
    """Wraps `perception.matcher.match_surface`; matching runs once per context (one cache entry).

    Input ports:
        point_cloud: a pydrake PointCloud in frame C (the world, for the station's
            camera.point_cloud); its normals are used when it has them, NaN points are dropped.
        X_WS: optional RigidTransform, the sensor pose in C; the estimated normals face its
            origin. Unconnected: the origin of C (right for a camera-frame cloud).

    Output ports:
        pose: RigidTransform X_CP, the part in C (identity when nothing is found).
        score: BasicVector [score] in [0, 1].
        match: the whole `Match` (score_visible, votes, hypotheses, time_s).

    Args:
        model: the part (`perception.model.load_model`).
        config: the matcher settings.
        X_CP_nominal: optional (4, 4) nominal pose of the part in C: the scene is then cropped to
            the region of interest around it (`nominal_roi`), as the offline planner may.
    """

    def __init__(self, model: SurfaceModel, config: MatcherConfig, X_CP_nominal: np.ndarray | None = None):
        super().__init__()
        self._model, self._config = model, config
        self._backend = make_backend(model, config)
        self._roi = None if X_CP_nominal is None else nominal_roi(model, np.asarray(X_CP_nominal, dtype=float), config)
        self._cloud = self.DeclareAbstractInputPort("point_cloud", AbstractValue.Make(PointCloud()))
        self._X_WS = self.DeclareAbstractInputPort("X_WS", AbstractValue.Make(RigidTransform()))
        self._match = self.DeclareCacheEntry(
            "match", ValueProducer(allocate=lambda: AbstractValue.Make(_empty(config)), calc=self._calc),
            {self._cloud.ticket(), self._X_WS.ticket()})
        tickets = {self._match.ticket()}
        self.DeclareAbstractOutputPort("pose", lambda: AbstractValue.Make(RigidTransform()), self._pose, tickets)
        self.DeclareVectorOutputPort("score", 1, self._score, tickets)
        self.DeclareAbstractOutputPort("match", lambda: AbstractValue.Make(_empty(config)), self._whole, tickets)

    def _calc(self, context: Context, value: AbstractValue) -> None:
        cloud = self._cloud.Eval(context)
        p_WV = self._X_WS.Eval(context).translation() if self._X_WS.HasValue(context) else np.zeros(3)
        normals = cloud.normals().T if cloud.has_normals() else None
        value.set_value(match_surface(self._model, cloud.xyzs().T, normals, p_WV, self._config, self._roi,
                                      self._backend))

    def _pose(self, context: Context, output: AbstractValue) -> None:
        output.set_value(RigidTransform(self._match.Eval(context).X_CP))

    def _score(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._match.Eval(context).score)

    def _whole(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._match.Eval(context))


def _empty(config: MatcherConfig) -> Match:
    return Match(np.eye(4), 0.0, 0.0, 0.0, 0, 0.0, config.backend)
