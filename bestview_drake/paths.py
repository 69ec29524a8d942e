"""Where the project's data folders are: models/ and scenes/ beside the package (editable install)."""

from pathlib import Path

REPO_DIR = Path(__file__).resolve().parent.parent
MODELS_DIR = REPO_DIR / "models"
SCENES_DIR = REPO_DIR / "scenes"
