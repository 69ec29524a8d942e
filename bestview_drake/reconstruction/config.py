"""Compatibility: the reconstruction's settings moved to `bestview_drake.scenario.reconstruction`.

Kept for the reconstruction modules that import them from here.
"""

from bestview_drake.errors import ReconstructionError
from bestview_drake.scenario.checks import Where
from bestview_drake.scenario.reconstruction import IcpConfig, PathConfig, ReconstructionConfig, check_reconstruction

__all__ = ["IcpConfig", "PathConfig", "ReconstructionConfig", "ReconstructionError", "check_reconstruction_config"]


def check_reconstruction_config(config: ReconstructionConfig, where: str = "reconstruction") -> None:
    """Checks reconstruction settings (load_scenario does it already for a scenario's);
    `where` is "FILE: reconstruction" or "reconstruction". Raises ReconstructionError."""
    check_reconstruction(config, Where(key=where, error=ReconstructionError))
