"""Shared fixtures: small scenarios made of boxes, written into a temporary folder."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import trimesh

from bestview_drake.paths import SCENES_DIR


def write_box(path: Path, extents, center=(0.0, 0.0, 0.0), scale: float = 1.0) -> Path:
    """A box mesh file of the given extents (m) and centre, multiplied by `scale` (1000 for mm)."""
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(center)
    box.apply_scale(scale)
    box.export(path)
    return path


@pytest.fixture
def box_scenario(tmp_path: Path):
    """Writes a scenario: a 0.4 x 0.4 x 0.1 m block at x = 0.6 m and a 60 mm cube part on top of it.

    Returns a function taking YAML text to append/override and giving the scenario path.
    """
    write_box(tmp_path / "block.stl", (0.4, 0.4, 0.1), center=(0.0, 0.0, 0.05))
    write_box(tmp_path / "part.obj", (0.06, 0.06, 0.06), center=(0.0, 0.0, 0.03))

    def make(extra: str = "", name: str = "box.yaml", base: str | None = None) -> Path:
        text = base if base is not None else textwrap.dedent(
            """\
            scene:
              file: block.stl
              X_WA: {translation: [0.6, 0.0, 0.0]}
            part:
              file: part.obj
              X_WP: {translation: [0.6, 0.0, 0.1]}
            sensor:
              noise: {enabled: false}
            """
        )
        path = tmp_path / name
        path.write_text(text + textwrap.dedent(extra))
        return path

    return make


@pytest.fixture(scope="session")
def demo_yaml() -> Path:
    return SCENES_DIR / "demo.yaml"
