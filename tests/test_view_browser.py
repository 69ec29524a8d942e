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


def _chromium(url: str, *flags: str) -> subprocess.CompletedProcess:
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [str(CHROMIUM), "--headless", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={profile}", "--virtual-time-budget=8000", "--window-size=1280,800", *flags, url],
            capture_output=True, text=True, timeout=CHROMIUM_TIMEOUT_S)


def dump_dom(url: str) -> str:
    """The page's DOM after its scripts ran (headless Chromium's --dump-dom)."""
    return _chromium(url, "--dump-dom").stdout


BOXES = """<html><body style="margin:0"><iframe id="f" src="{url}" width="1280" height="800" style="border:0"></iframe>
<script>document.getElementById("f").onload = () => setTimeout(() => {{
  const d = document.getElementById("f").contentDocument;
  const boxes = [...d.querySelectorAll({selector!r})].map(e => {{
    const r = e.getBoundingClientRect(); return [e.textContent.trim().slice(0, 60), r.left, r.top, r.right, r.bottom]; }});
  const pre = document.createElement("pre"); pre.id = "boxes"; pre.textContent = JSON.stringify(boxes);
  document.body.appendChild(pre); }}, 500);</script></body></html>"""


def element_boxes(page: Path, selector: str) -> list[tuple[str, float, float, float, float]]:
    """(text, left, top, right, bottom) in CSS px of the elements `selector` picks in the page
    file `page`, laid out by headless Chromium at 1280 x 800 (the page framed by one beside it)."""
    import html
    import json

    wrapper = page.parent / f".boxes_{page.stem}.html"
    wrapper.write_text(BOXES.format(url=page.resolve().as_uri(), selector=selector))
    try:
        dom = _chromium(wrapper.as_uri(), "--allow-file-access-from-files", "--dump-dom").stdout
    finally:
        wrapper.unlink()
    found = re.search(r'<pre id="boxes">(.*?)</pre>', dom, re.S)
    assert found, f"no boxes measured in {page}: {dom[-2000:]}"
    return [tuple(b) for b in json.loads(html.unescape(found.group(1)))]


def overlapping(boxes) -> list[tuple[str, str]]:
    """The pairs of `element_boxes` whose rectangles intersect (by more than half a pixel)."""
    pairs = []
    for i, (a, *ra) in enumerate(boxes):
        for b, *rb in boxes[i + 1:]:
            if min(ra[2], rb[2]) - max(ra[0], rb[0]) > 0.5 and min(ra[3], rb[3]) - max(ra[1], rb[1]) > 0.5:
                pairs.append((a, b))
    return pairs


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


# Issue 28: the plan's pages explain themselves, and `plan` starts no Meshcat server.


@pytest.fixture(scope="module")
def plan_pages(tmp_path_factory):
    """A small grid plan of a box cell through the real entry point: (its folder, its output)."""
    from tests.conftest import write_box

    folder = tmp_path_factory.mktemp("plan_pages")
    write_box(folder / "block.stl", (0.4, 0.4, 0.1), center=(0.0, 0.0, 0.05))
    write_box(folder / "part.obj", (0.06, 0.06, 0.06), center=(0.0, 0.0, 0.03))
    (folder / "box.yaml").write_text(
        "scene: {file: block.stl, X_WA: {translation: [0.6, 0.0, 0.0]}}\n"
        "part: {file: part.obj, X_WP: {translation: [0.6, 0.0, 0.1]}}\n"
        "sensor: {noise: {enabled: false}}\nplanner: {grid_n_phi: 2, grid_n_theta: 3}\n")
    out = folder / "plan"
    result = subprocess.run([sys.executable, "-m", "bestview_drake.cli", "plan", str(folder / "box.yaml"),
                             "--method", "grid", "--workers", "1", "--out", str(out)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    return out, result.stdout + result.stderr


def test_plan_starts_no_meshcat_server(plan_pages):
    out, output = plan_pages
    assert "Meshcat listening" not in output and "localhost:70" not in output, output
    page = (out / "scene.html").read_text()
    assert "CONNECTION BLOCK" not in page  # the page holds the scene; it connects to no server
    assert 'id="legend"' in page


def test_scene_page_has_a_legend_and_draws_the_cell(plan_pages, tmp_path):
    out, _ = plan_pages
    boxes = element_boxes(out / "scene.html", "#legend .legend-title, #legend .legend-item, #legend .legend-note")
    assert len(boxes) == 8 and not overlapping(boxes), boxes  # title, six colours, the note
    assert "coloured by objective score" in boxes[1][0] and all(b[3] > b[1] and b[4] > b[2] for b in boxes)
    image = _screenshot((out / "scene.html").as_uri(), tmp_path / "scene.png")
    masks = colour_masks(image)
    legend = np.zeros(image.shape[:2], bool)
    left, top, right, bottom = (int(round(v)) for v in boxes[0][1:])
    legend[: int(max(b[4] for b in boxes)) + 12, : right + 12] = True
    assert masks["robot_white"][~legend].sum() >= 5000 and masks["robot_dark"].sum() >= 500  # the Panda
    assert masks["scene"][~legend].sum() >= 2000  # the block (the cell's colour)
    assert masks["part"].sum() >= 20  # the part


def test_report_page_figures_load_and_do_not_overlap(plan_pages):
    out, _ = plan_pages
    dom = dump_dom((out / "report.html").as_uri())
    assert dom.count('data-state="loaded"') == 4, dom[-3000:]  # every figure's PNG displayed
    boxes = element_boxes(out / "report.html", "figure img, figcaption")
    assert len(boxes) == 8 and not overlapping(boxes), boxes
