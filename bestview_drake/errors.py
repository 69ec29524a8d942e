"""User-facing errors.

Every error a user can cause (a bad scenario file, a broken mesh, an empty point cloud) is raised
as a subclass of `BestviewError`. The CLI prints its message and exits with status 2, without a
traceback. Messages name the file, the field and what was expected.
"""


class BestviewError(Exception):
    """Base class of the errors caused by user input."""


class ScenarioError(BestviewError):
    """A scenario YAML file is invalid: unknown key, wrong type, bad value, missing file."""


class MeshError(BestviewError):
    """A mesh file is missing, unreadable, empty or has implausible units."""


class PointCloudError(BestviewError):
    """A point cloud is empty or malformed."""


class InspectionConfigError(ScenarioError):
    """A scenario's `inspection` section is out of range (raised by check_inspection_config)."""


class MatchingError(BestviewError):
    """A matcher setting or input is invalid: a value out of range, unusable intrinsics."""


class ReconstructionError(BestviewError):
    """Reconstruction input that cannot give a scene: a bad setting, an empty scan, a scan in the
    wrong units, a pose file that does not match the scans. The message names the file or field."""


class CalibrationError(BestviewError):
    """Calibration input that cannot give a transform: too few or too similar poses, a bad
    recorded file (images, robot poses, intrinsics) or a bad calibration file. The message names
    the file or field and what to change."""
