"""Where the project's data folders are: models/ and scenes/ beside the package (editable install)."""

import os
from pathlib import Path

REPO_DIR = Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_DIR / "models"
SCENES_DIR = REPO_DIR / "scenes"


def cache_dir() -> Path:
    """Where converted models, convex pieces, surface models and samples are cached:
    $BESTVIEW_CACHE, or ~/.cache/bestview_drake."""
    return Path(os.environ.get("BESTVIEW_CACHE", Path.home() / ".cache" / "bestview_drake"))
