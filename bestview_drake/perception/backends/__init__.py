"""Matcher backends behind one interface (`base.Backend`); each is imported only when made."""

from __future__ import annotations

from bestview_drake.errors import MatchingError
from bestview_drake.perception.backends.base import Backend
from bestview_drake.perception.model import SurfaceModel
from bestview_drake.scenario.matching import BACKENDS, MatcherConfig


def make_backend(model: SurfaceModel, config: MatcherConfig) -> Backend:
    """The backend config.backend for this model: "ppf", "opencv" or "fpfh".

    Making one may train (OpenCV's detector trains its own table); reuse it between matches.
    """
    if config.backend == "ppf":
        from bestview_drake.perception.backends.ppf import PpfBackend

        return PpfBackend(model, config)
    if config.backend == "opencv":
        from bestview_drake.perception.backends.opencv_ppf import OpenCvPpfBackend

        return OpenCvPpfBackend(model, config)
    if config.backend == "fpfh":
        from bestview_drake.perception.backends.fpfh import FpfhBackend

        return FpfhBackend(model, config)
    raise MatchingError(f"backend: expected one of {', '.join(BACKENDS)}, got {config.backend!r}")
