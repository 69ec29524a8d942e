"""The Meshcat page: the controls added and read, and the drawings (thin wiring, no maths).

Meshcat has no text element, so the page's messages (the view's answer, a bad setting, the
plan's progress, the verdict) are a sign in the scene (`sign.py`: a textured quad right of the cell,
parallel to the page camera's image), redrawn when they change.

Paths drawn (besides the station's own /drake/visualizer):

    /gui/frustum        the camera's frustum at the view (green reachable, red not)
    /gui/scan           the simulated scan (blue points)
    /gui/match          the part's samples at the matched pose (yellow correct, magenta wrong)
    /gui/candidates     the planner's grid (grey unchecked, green / red, viridis scored)
    /gui/plan           the plan's views, viridis by objective
    /gui/sign           the messages
    /gui/inspection     the inspection's OctoMap (occupied voxels, obstacle boxes) and last scan
    /gui/path           the inspection's path (the sensor's positions after each move)
"""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Mesh, Meshcat, Rgba
from pydrake.math import RigidTransform
from pydrake.perception import BaseField, Fields, PointCloud

from bestview_drake.gui.controls import BUTTONS, Slider
from bestview_drake.gui.sign import sign_pose, write_sign
from bestview_drake.offline.static_meshcat import legend, viewer_page

_log = logging.getLogger(__name__)

#: Where the sign stands: right of the sphere's centre as the page's camera sees it (the robot is
#: on the left) and a little above, metres.
SIGN_OFFSET_W = np.array([0.78, -0.57, 0.42])
#: The page camera's eye, from the point it looks at (metres).
EYE_OFFSET_W = np.array([-0.8, -1.1, 0.8])
#: Clouds drawn with more points are thinned to this many.
MAX_POINTS = 30000

SCAN_COLOR = Rgba(0.15, 0.45, 1.0, 1.0)
CORRECT_COLOR = Rgba(1.0, 0.85, 0.0, 1.0)
WRONG_COLOR = Rgba(0.9, 0.0, 0.9, 1.0)
REACHABLE_COLOR = Rgba(0.1, 0.8, 0.2, 1.0)
UNREACHABLE_COLOR = Rgba(0.9, 0.1, 0.1, 1.0)
PATH_COLOR = Rgba(1.0, 0.5, 0.0, 1.0)
OCCUPIED_COLOR = Rgba(0.55, 0.55, 0.55, 0.6)
OBSTACLE_COLOR = Rgba(0.9, 0.15, 0.1, 0.5)
INSPECTION_SCAN_COLOR = Rgba(0.0, 0.75, 0.75, 1.0)




class Page:
    """The page's controls and messages on a Meshcat.

    Args:
        meshcat: the server the page is on.
    """

    def __init__(self, meshcat: Meshcat):
        self.meshcat = meshcat
        self._sliders: dict[str, Slider] = {}
        self._clicks: dict[str, int] = {}
        self._messages: list[str] = []
        self._folder = Path(tempfile.mkdtemp(prefix="bestview-gui-"))
        self._signs = 0
        self._p_WC = np.zeros(3)
        # Meshcat's grid and world axes explain nothing here (a grey fan, an orange and a cyan segment).
        meshcat.SetProperty("/Grid", "visible", False)
        meshcat.SetProperty("/Axes", "visible", False)

    def write_page(self, hint: str) -> Path:
        """The page to open: Meshcat's viewer as a file connected to this server, its controls open,
        `hint` and a legend of the colours over the scene; returns its path."""
        items = [("rgb(38,115,255)", "the scan of the current view (camera.point_cloud)"),
                 ("rgb(255,217,0)", "the part at the matched pose: correct"),
                 ("rgb(230,0,230)", "the part at the matched pose: wrong"),
                 ("rgb(26,204,51)", "candidate views reachable"), ("rgb(230,26,26)", "candidate views out of reach"),
                 ("rgb(140,140,140)", "candidate views not checked yet"),
                 ("linear-gradient(to right, #440154, #21918c, #fde725)", "views scored by a plan (objective)")]
        body = (legend(items, "bestview gui", hint)
                + "<style>#stats-plot{display:none !important}</style>"  # the sim's realtime rate: none here
                + "<script>viewer.gui.open();</script>")  # the controls shown, not folded away
        page = viewer_page(body_html=body, ws_url=self.meshcat.ws_url())
        # Meshcat's files (the sign's texture) by relative URL, from the server.
        page = page.replace("<head>", f'<head>\n  <base href="{self.meshcat.web_url()}/">', 1)
        path = self._folder / "page.html"
        path.write_text(page)
        return path

    # Controls.

    def set_sliders(self, sliders: list[Slider]) -> None:
        """Adds the sliders not on the page yet and removes those no longer asked for (in order)."""
        wanted = {s.name for s in sliders}
        for name in [n for n in self._sliders if n not in wanted]:
            self.meshcat.DeleteSlider(name)
            del self._sliders[name]
        for slider in sliders:
            if slider.name not in self._sliders:
                self.meshcat.AddSlider(slider.name, slider.min, slider.max, slider.step, slider.value)
                self._sliders[slider.name] = slider

    def add_buttons(self) -> None:
        """The buttons (`controls.BUTTONS`), below the sliders."""
        for name in BUTTONS:
            self.meshcat.AddButton(name)
            self._clicks[name] = 0

    def values(self) -> dict[str, float]:
        """Every slider's value, by name."""
        return {name: self.meshcat.GetSliderValue(name) for name in self._sliders}

    def set_values(self, values: dict[str, float]) -> None:
        """Moves the page's sliders that `values` names (a value outside a slider's span is
        clamped there by Meshcat)."""
        for name, value in values.items():
            if name in self._sliders:
                self.meshcat.SetSliderValue(name, float(value))

    def clicked(self) -> list[str]:
        """The buttons clicked since the last call, in `BUTTONS` order."""
        found = []
        for name in BUTTONS:
            clicks = self.meshcat.GetButtonClicks(name)
            if clicks > self._clicks[name]:
                found.append(name)
            self._clicks[name] = clicks
        return found

    # Messages.

    def say(self, lines: list[str]) -> None:
        """Shows these lines on the sign (redrawn only when they change)."""
        if lines == self._messages:
            return
        self._signs += 1
        obj = write_sign(self._folder, f"sign_{self._signs}", lines)
        self.meshcat.SetObject("/gui/sign", Mesh(str(obj)))
        p_WG = self._p_WC + SIGN_OFFSET_W
        self.meshcat.SetTransform("/gui/sign", sign_pose(p_WG, EYE_OFFSET_W))
        for old in self._folder.glob(f"sign_{self._signs - 1}.*"):
            old.unlink()
        self._messages = list(lines)

    @property
    def messages(self) -> list[str]:
        """The lines shown."""
        return list(self._messages)

    # Drawings.

    def frustum(self, start: np.ndarray, end: np.ndarray, reachable: bool) -> None:
        """The camera's frustum edges, (3, K) start and end points."""
        color = REACHABLE_COLOR if reachable else UNREACHABLE_COLOR
        self.meshcat.SetLineSegments("/gui/frustum", start, end, 3.0, color)

    def points(self, path: str, p_WQ: np.ndarray | None, color: Rgba, size: float = 0.003) -> None:
        """(N, 3) points at `path` (none: deleted)."""
        if p_WQ is None or not len(p_WQ):
            self.meshcat.Delete(path)
            return
        p_WQ = np.asarray(p_WQ, dtype=float)
        if len(p_WQ) > MAX_POINTS:
            p_WQ = p_WQ[:: int(np.ceil(len(p_WQ) / MAX_POINTS))]
        cloud = PointCloud(len(p_WQ))
        cloud.mutable_xyzs()[:] = p_WQ.T
        self.meshcat.SetObject(path, cloud, point_size=size, rgba=color)

    def colored_points(self, path: str, p_WQ: np.ndarray, rgb: np.ndarray, size: float) -> None:
        """(N, 3) points with (N, 3) colours in [0, 1] at `path` (none: deleted)."""
        if not len(p_WQ):
            self.meshcat.Delete(path)
            return
        cloud = PointCloud(len(p_WQ), Fields(BaseField.kXYZs | BaseField.kRGBs))
        cloud.mutable_xyzs()[:] = np.asarray(p_WQ, dtype=float).T
        cloud.mutable_rgbs()[:] = (255 * np.clip(rgb, 0, 1).T).astype(np.uint8)
        self.meshcat.SetObject(path, cloud, point_size=size)

    def path(self, p_WP: np.ndarray) -> None:
        """A polyline through (N, 3) points at /gui/path."""
        if len(p_WP) < 2:
            self.meshcat.Delete("/gui/path")
            return
        self.meshcat.SetLine("/gui/path", np.asarray(p_WP, dtype=float).T, 4.0, PATH_COLOR)

    def obstacle_map(self, occupied_W: np.ndarray, resolution_m: float, lower_W: np.ndarray,
                     upper_W: np.ndarray) -> None:
        """The inspection's OctoMap: occupied voxel centres (grey points), obstacle boxes (red)."""
        self.meshcat.Delete("/gui/inspection/octomap")
        self.points("/gui/inspection/octomap/occupied", occupied_W, OCCUPIED_COLOR, resolution_m / 2)
        for index, (lo, hi) in enumerate(zip(lower_W, upper_W)):
            path = f"/gui/inspection/octomap/obstacles/box_{index}"
            self.meshcat.SetObject(path, Box(*(hi - lo)), OBSTACLE_COLOR)
            self.meshcat.SetTransform(path, RigidTransform((lo + hi) / 2))

    def look_at(self, p_WC: np.ndarray) -> None:
        """The page's camera on a point from the front left, above (the sign above it), turned a
        little towards the sign, so that the controls (top right) do not hide it."""
        self._p_WC = np.asarray(p_WC, dtype=float)
        target = self._p_WC + 0.3 * SIGN_OFFSET_W
        self.meshcat.SetCameraPose(target + EYE_OFFSET_W, target)

    def delete(self, path: str) -> None:
        self.meshcat.Delete(path)

