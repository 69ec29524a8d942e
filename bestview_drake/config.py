"""Compatibility: the scenario moved to `bestview_drake.scenario`; import from there.

Kept, one name a line, for the modules that still import `bestview_drake.config`.
"""

from bestview_drake.scenario.cell import FixedModelConfig  # noqa: F401
from bestview_drake.scenario.cell import PartConfig  # noqa: F401
from bestview_drake.scenario.cell import ReachabilityConfig  # noqa: F401
from bestview_drake.scenario.cell import RobotConfig  # noqa: F401
from bestview_drake.scenario.cell import SceneConfig  # noqa: F401
from bestview_drake.scenario.loading import Scenario  # noqa: F401
from bestview_drake.scenario.loading import apply_overlay  # noqa: F401
from bestview_drake.scenario.loading import dump_scenario  # noqa: F401
from bestview_drake.scenario.loading import load_scenario  # noqa: F401
from bestview_drake.scenario.loading import pose  # noqa: F401
from bestview_drake.scenario.loading import scenario_from_text  # noqa: F401
from bestview_drake.scenario.sensor import NoiseConfig  # noqa: F401
from bestview_drake.scenario.sensor import SensorConfig  # noqa: F401
from bestview_drake.scenario.sensor import ViewSphereConfig  # noqa: F401
