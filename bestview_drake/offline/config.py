"""Compatibility: the planner's settings moved to `bestview_drake.scenario.planner`."""

from bestview_drake.scenario.planner import METHODS, PlannerConfig  # noqa: F401
