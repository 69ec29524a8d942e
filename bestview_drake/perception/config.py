"""Compatibility: the matcher's settings moved to `bestview_drake.scenario.matching`.

Kept for the perception modules and benches that import them from here.
"""

from bestview_drake.errors import MatchingError
from bestview_drake.scenario.checks import Where
from bestview_drake.scenario.matching import BACKENDS, MatcherConfig, check_matching

__all__ = ["BACKENDS", "MatcherConfig", "MatchingError", "check_matcher_config"]


def check_matcher_config(config: MatcherConfig) -> None:
    """Checks matcher settings outside a scenario (`bestview match`); raises MatchingError."""
    check_matching(config, Where(error=MatchingError))
