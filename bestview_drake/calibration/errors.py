"""The calibration's user-facing error."""

from bestview_drake.errors import BestviewError


class CalibrationError(BestviewError):
    """Calibration input that cannot give a transform: too few or too similar poses, a bad
    recorded file (images, robot poses, intrinsics) or a bad calibration file. The message names
    the file or field and what to change."""
