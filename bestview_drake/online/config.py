"""Compatibility: the inspection's settings moved to `bestview_drake.scenario.inspection`.

Kept for the online modules that import them from here.
"""

from bestview_drake.errors import InspectionConfigError
from bestview_drake.scenario.checks import Where
from bestview_drake.scenario.inspection import (
    DEFAULT_SCAN_WAYPOINTS, PLANNERS, FixtureConfig, InspectionConfig, MotionConfig, OctomapConfig, ScanConfig,
    ToleranceConfig, check_inspection,
)

__all__ = [
    "DEFAULT_SCAN_WAYPOINTS", "PLANNERS", "FixtureConfig", "InspectionConfig", "InspectionConfigError",
    "MotionConfig", "OctomapConfig", "ScanConfig", "ToleranceConfig", "check_inspection_config",
]


def check_inspection_config(config: InspectionConfig, source: str = "") -> None:
    """Checks an inspection section (load_scenario does it already); raises InspectionConfigError."""
    check_inspection(config, Where(source, "inspection", InspectionConfigError))
