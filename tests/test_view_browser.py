"""`bestview view` in a real browser: headless Chromium loads the Meshcat page and the screenshot
must show the station (robot, scene, part) and the candidate views as green and red points.

The colour classes below were calibrated on screenshots of the demo (1280 x 800 px, Chromium's
SwiftShader): the page background is a grey with blue 4-16 levels above red, the scene
(RGBA 0.55, 0.62, 0.70, lit) has blue 18-70 above red, the Panda is neutral white and black, the
part orange, and the points unlit (0.1, 0.8, 0.2) and (0.9, 0.1, 0.1) squares of 4-6 px.
"""

from __future__ import annotations

import os
import queue
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

CHROMIUM = Path("/usr/bin/chromium")
STARTUP_TIMEOUT_S = 90.0
CHROMIUM_TIMEOUT_S = 60.0

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is not installed"),
]


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


@pytest.fixture(scope="module")
def view_server(request, demo_yaml, tmp_path_factory):
    """Runs `bestview view` on the demo; returns (Meshcat URL, its stdout lines up to the URL)."""
    stderr_path = tmp_path_factory.mktemp("view") / "stderr.txt"
    command = [
        sys.executable, "-m", "bestview_drake.cli", "view", str(demo_yaml),
        "--n-phi", "6", "--n-theta", "8", "--duration", "120", "--port", str(_free_port()),
    ]
    with open(stderr_path, "w") as stderr:
        process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=stderr, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )
    request.addfinalizer(lambda: _stop(process))

    lines: queue.Queue = queue.Queue()

    def read() -> None:
        for line in process.stdout:
            lines.put(line.rstrip("\n"))
        lines.put(None)  # end of output: the process exited

    threading.Thread(target=read, daemon=True).start()
    seen = []
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while True:
        try:
            line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            line, why = None, f"no 'Meshcat:' line within {STARTUP_TIMEOUT_S:.0f} s"
        else:
            why = f"exited with status {process.poll()} before printing 'Meshcat:'"
        if line is not None and line.startswith("Meshcat: "):
            return line.split(" ", 1)[1].strip(), seen
        if line is None:
            _stop(process)
            pytest.fail(
                f"`{' '.join(command)}` {why}\nstdout:\n" + "\n".join(seen)
                + f"\nstderr:\n{stderr_path.read_text()}"
            )
        seen.append(line)


def _screenshot(url: str, png: Path) -> np.ndarray:
    """The page at `url` in headless Chromium, as an H x W x 3 uint8 array."""
    with tempfile.TemporaryDirectory() as profile:
        result = subprocess.run(
            [
                str(CHROMIUM), "--headless", "--no-sandbox", "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                "--virtual-time-budget=8000", "--window-size=1280,800", f"--screenshot={png}", url,
            ],
            capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S,
        )
    assert png.exists(), f"Chromium wrote no screenshot (status {result.returncode}):\n{result.stderr[-3000:]}"
    return np.asarray(Image.open(png).convert("RGB"))


def colour_masks(image: np.ndarray) -> dict[str, np.ndarray]:
    """Boolean H x W masks of the colour classes of the view page (see the module docstring)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    lo, hi = image.min(axis=2).astype(int), image.max(axis=2).astype(int)
    return {
        "background": (b - r >= 4) & (b - r <= 16) & (abs(g - r) <= 2) & (r >= 60),
        "scene": (b - r >= 18) & (b - r <= 70) & (g - r >= 5) & (b - g >= 5) & (b - g <= 35) & (r >= 40),
        "robot_white": (lo >= 200) & (hi - lo <= 4),
        "robot_dark": (lo >= 15) & (hi <= 80) & (hi - lo <= 4),
        "part": (r >= 120) & (r - g >= 50) & (g - b >= 40),
        "green": (g >= 120) & (g - r >= 80) & (g - b >= 60),
        "red": (r >= 120) & (r - g >= 90) & (r - b >= 90) & (g <= b + 10),
    }


def compact_blobs(mask: np.ndarray, min_side: int = 3, max_side: int = 20) -> list[int]:
    """Areas (px) of the connected blobs of `mask` that are roughly square, 3-20 px a side.

    Drawn points are such squares; the world axes (red, green and orange lines) are not.
    """
    labels, _ = ndimage.label(mask)
    areas = []
    for index, box in enumerate(ndimage.find_objects(labels), start=1):
        h, w = box[0].stop - box[0].start, box[1].stop - box[1].start
        area = int((labels[box] == index).sum())
        if min_side <= h <= max_side and min_side <= w <= max_side and area >= 0.5 * h * w:
            areas.append(area)
    return areas


def test_view_page_shows_the_station_and_the_candidate_views(view_server, tmp_path):
    url, stdout = view_server
    counts = re.search(r"(\d+) of (\d+) candidate views reachable \(green\), (\d+) not", "\n".join(stdout))
    assert counts, f"no reachability summary in the output: {stdout}"
    n_green, n_total, n_red = map(int, counts.groups())
    assert n_total == 6 * 8 and n_green > 0 and n_red > 0

    # Meshcat sends the scene over a websocket, which Chromium's virtual time does not wait for:
    # on a busy machine the first screenshot can come too early, so take up to three.
    for attempt in range(3):
        png = tmp_path / f"view_{attempt}.png"
        failures, found = _check_screenshot(_screenshot(url, png), n_green, n_red, png)
        if not failures:
            break
    assert not failures, f"{failures}: {found}"


def _check_screenshot(image: np.ndarray, n_green: int, n_red: int, png: Path) -> tuple[list[str], str]:
    """The assertions on one screenshot: the names of those that fail, and what was measured."""
    assert image.shape == (800, 1280, 3)
    masks = colour_masks(image)
    pixels = {name: int(mask.sum()) for name, mask in masks.items()}
    green, red = compact_blobs(masks["green"]), compact_blobs(masks["red"])
    part = [area for area in compact_blobs(masks["part"]) if area >= 20]
    found = f"{pixels}, {len(green)} green and {len(red)} red points, part blobs {part} ({png})"
    checks = {
        # The Meshcat page, not a blank or error page (measured: 95 % of the pixels).
        "background": pixels["background"] > 0.5 * image.shape[0] * image.shape[1],
        # The scene, the robot (white links, black joints) and the part (measured: 9282, 20401,
        # 2380 px and one blob of 51 px; without the station under 400 px each and no blob).
        "scene": pixels["scene"] >= 3000,
        "robot": pixels["robot_white"] >= 5000 and pixels["robot_dark"] >= 500,
        "part": bool(part),
        # The candidate views, half of each colour at least (measured: 22 of 29 green and 18 of
        # 19 red; the others are hidden by the robot or merge near the pole).
        "candidate views": len(green) >= n_green // 2 and len(red) >= n_red // 2,
    }
    return [name for name, ok in checks.items() if not ok], found
