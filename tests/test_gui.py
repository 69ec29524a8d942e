"""`bestview gui`: the pure parts (controls -> settings -> scenario overlay, candidate colours, the
save round trip, the sign), the control loop on a Meshcat (a slider moves the robot and the
scan, a bad setting is a message and the server lives on, a grid plan and its ranked views, the
save button), and the page in headless Chromium (it loads; a view change changes the screenshot
where the robot and the scan are; a bad setting turns the sign red).

    BESTVIEW_GUI_SCREENSHOT=docs/gui.png .venv/bin/python -m pytest -q tests/test_gui.py -k browser

writes the README's picture (the page at a view that sees the part)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from bestview_drake.errors import ScenarioError
from bestview_drake.gui import controls as ui
from bestview_drake.gui.candidates import REACHABLE, SCORED, UNKNOWN, UNREACHABLE, Candidates, candidate_colors
from bestview_drake.gui.settings import (
    apply_settings, changed_groups, moved_part, overlay, save_scenario, scene_pose, settings_of,
)
from bestview_drake.gui.sign import ERROR_RED, WHITE, sign_image, sign_pose
from bestview_drake.scenario import dump_scenario, load_scenario, pose

#: A small grid of candidates: the page checks them all within a few steps.
SMALL = {"planner": {"grid_n_phi": 3, "grid_n_theta": 4}}
#: Two reachable views of the demo far apart (the arm turns to the other side).
VIEW_A, VIEW_B = (55.0, -116.0), (55.0, 120.0)

# The tests share one GuiServer and run in this order (the page file, then save, then stop): one
# xdist worker takes them all.
pytestmark = pytest.mark.xdist_group("gui")


@pytest.fixture(scope="module")
def demo(demo_yaml):
    return load_scenario(demo_yaml, [SMALL])


# The pure parts.


def test_settings_read_back_from_their_scenario(demo):
    settings = settings_of(demo)
    assert settings.sphere.center is None and settings.sphere.radius == demo.view_sphere.radius
    assert settings.sphere.phi_deg == (5.0, 90.0) and settings.cell.x == pytest.approx(0.5)
    assert settings_of(apply_settings(demo, settings)).cell == settings.cell


def test_moving_the_cell_keeps_the_part_mounted(demo):
    settings = settings_of(demo)
    moved = dataclasses.replace(settings, cell=dataclasses.replace(settings.cell, x=0.55, y=-0.05, yaw_deg=20.0))
    scenario = apply_settings(demo, moved)
    X_WA_old, X_WA = pose(demo.scene.X_WA), pose(scenario.scene.X_WA)
    assert np.allclose(X_WA.translation(), [0.55, -0.05, 0.0])
    X_AP_old = X_WA_old.inverse() @ pose(demo.part.X_WP)
    X_AP = X_WA.inverse() @ pose(scenario.part.X_WP)
    assert np.allclose(X_AP.GetAsMatrix4(), X_AP_old.GetAsMatrix4(), atol=1e-9)
    assert settings_of(scenario).cell.yaw_deg == pytest.approx(20.0)
    # The pure pieces on their own.
    assert np.allclose(moved_part(X_WA_old, X_WA_old, pose(demo.part.X_WP)).GetAsMatrix4(),
                       pose(demo.part.X_WP).GetAsMatrix4())
    assert np.allclose(scene_pose(settings.cell, X_WA_old).GetAsMatrix4(), X_WA_old.GetAsMatrix4())


def test_controls_to_overlay(demo):
    settings = settings_of(demo)
    shown = (0.5, 0.02, 0.05)
    values = ui.slider_values(settings, shown)
    assert ui.read_settings(values, settings, shown) == settings  # nothing moved: nothing changes
    # Meshcat rounds to the slider's step: within half a step is no change.
    values[ui.SCENE_X] += 0.0004
    assert ui.read_settings(values, settings, shown) == settings
    values.update({ui.PHI_MIN: 20.0, ui.CENTER_Z: 0.1, ui.VIEW_THETA: 30.0})
    new = ui.read_settings(values, settings, shown)
    assert changed_groups(settings, new) == {"sphere", "view"}
    assert new.sphere.phi_deg == (20.0, 90.0) and new.sphere.center == (0.5, 0.02, 0.1)
    assert overlay(new, demo)["view_sphere"]["phi_deg"] == [20.0, 90.0]
    assert overlay(new, demo)["view_sphere"]["center"] == [0.5, 0.02, 0.1]
    assert overlay(settings, demo)["view_sphere"]["center"] == []  # the part's centre, following the part
    names = [s.name for s in ui.sliders(settings, ui.Space(), shown, (0.16, 10.0))]
    assert ui.VIEW_ROLL not in names and ui.VIEW_RADIUS not in names
    names = [s.name for s in ui.sliders(settings, ui.Space((-90.0, 90.0), (0.3, 0.6)), shown, (0.16, 10.0))]
    assert ui.VIEW_ROLL in names and ui.VIEW_RADIUS in names  # the 4-D view space
    four_d = dataclasses.replace(settings, sphere=dataclasses.replace(settings.sphere, radius_range=(0.35, 0.6)))
    values = {**ui.slider_values(four_d, shown), ui.VIEW_ROLL: 30.0, ui.VIEW_RADIUS: 0.45,
              ui.RADIUS_MAX: 0.7000000000000001}
    new = ui.read_settings(values, four_d, shown)
    assert (new.view.roll_deg, new.view.radius_m, new.sphere.radius_range) == (30.0, 0.45, (0.35, 0.7))
    assert overlay(new, demo)["view_sphere"]["radius_range"] == [0.35, 0.7]


@pytest.mark.parametrize("change, field", [
    ({"phi_deg": (60.0, 40.0)}, "view_sphere.phi_deg: expected min < max"),
    ({"theta_deg": (100.0, -100.0)}, "view_sphere.theta_deg: expected min < max"),
    ({"radius": 0.0}, "view_sphere.radius"),
    ({"radius_range": (0.05, 0.6)}, "view_sphere.radius_range: expected limits within the sensor's depth range"),
])
def test_a_bad_setting_is_the_scenario_checks_error(demo, change, field):
    settings = settings_of(demo)
    bad = dataclasses.replace(settings, sphere=dataclasses.replace(settings.sphere, **change))
    with pytest.raises(ScenarioError, match=field.replace("(", r"\(")) as error:
        apply_settings(demo, bad)
    assert "the GUI's settings" in str(error.value)


def test_saved_scenario_loads_back_equal(demo, tmp_path):
    settings = settings_of(demo)
    settings = dataclasses.replace(
        settings, cell=dataclasses.replace(settings.cell, y=0.03, yaw_deg=-15.0),
        sphere=dataclasses.replace(settings.sphere, center=(0.5, 0.0, 0.06), radius=0.45, theta_deg=(-120.0, 140.0)))
    scenario = apply_settings(demo, settings)
    path = save_scenario(tmp_path / "saved" / "cell.yaml", scenario)
    assert "meshes/" in path.read_text() and str(tmp_path) not in path.read_text()  # relative mesh paths
    loaded = load_scenario(path)
    assert dump_scenario(loaded) == dump_scenario(scenario)
    assert settings_of(loaded, settings.view) == settings


def test_candidate_colours():
    status = np.array([UNKNOWN, REACHABLE, UNREACHABLE, SCORED, SCORED])
    colors = candidate_colors(status, np.array([np.nan, np.nan, np.nan, 0.4, 0.2]))
    assert np.allclose(colors[:3], [(0.6, 0.6, 0.6), (0.1, 0.8, 0.2), (0.9, 0.1, 0.1)])
    assert colors[3, 1] > 0.8 and colors[3, 2] < 0.3  # the best scored: viridis' yellow
    assert not np.allclose(colors[3], colors[4])
    candidates = Candidates(np.array([[0.5, 0.0], [0.5, 1.0]]), np.zeros((2, 3)))
    assert candidates.next_unknown() == 0
    candidates.set_score(0, 0.3)
    candidates.set_reach(0, True)  # a scored candidate stays scored
    candidates.set_reach(1, False, "collision")
    assert candidates.counts() == {"unchecked": 0, "reachable": 0, "unreachable": 1, "scored": 1}
    assert candidates.nearest(0.5, 1.0 + 2 * math.pi) == 1 and candidates.nearest(0.4, 0.0) is None


def test_sign():
    image, used = sign_image(["view phi 55.0: reachable", "candidates: 3 reachable"])
    assert image.size == (1024, 1024) and 0 < used < 1024 and image.getpixel((1000, 500)) == WHITE
    assert sign_image(["bad setting: x"])[0].getpixel((1000, 500)) == ERROR_RED
    X = sign_pose(np.zeros(3), np.array([-1.0, -1.0, 1.0])).rotation().matrix()
    assert np.allclose(X[:, 0], np.array([-1.0, -1.0, 1.0]) / math.sqrt(3)) and X[2, 2] > 0.8


# The control loop on a Meshcat.


@pytest.fixture(scope="module")
def server(demo, tmp_path_factory):
    from bestview_drake.station.meshcats import open_meshcat
    from bestview_drake.gui.server import GuiServer, ServerOptions

    out = tmp_path_factory.mktemp("gui")
    # An ephemeral port: under xdist another worker's Meshcat may hold 7000 on the other address family
    # (IPv4 and IPv6 'localhost'), and Chromium would connect to that one.
    gui = GuiServer(demo, open_meshcat(0), ServerOptions(out_dir=out, reach_cache=False))
    gui._button(ui.PLAN_GRID)  # the button's action (a click is counted by the browser): the plan
    # of the 3 x 4 grid runs in its process while the tests below use the page
    yield gui
    gui.close()


def _view(server, phi: float, theta: float) -> None:
    server.page.meshcat.SetSliderValue(ui.VIEW_PHI, phi)
    server.page.meshcat.SetSliderValue(ui.VIEW_THETA, theta)
    server.step()


def _q(server) -> np.ndarray:
    plant = server.cell.station.GetSubsystemByName("plant")
    return plant.GetPositions(plant.GetMyContextFromRoot(server.cell.context), plant.GetModelInstanceByName("panda"))


def test_a_slider_moves_the_robot_and_the_scan(server):
    for _ in range(400):  # the small grid checked meanwhile, a time budget a tick (more ticks on a busy machine)
        if server.candidates.counts()["unchecked"] == 0:
            break
        server.step()
    assert server.candidates.counts()["unchecked"] == 0
    _view(server, *VIEW_A)
    a = server.look
    q_a = _q(server)
    assert a.outcome.correct and "score" in server.messages[0] and "pose error" in server.messages[0]
    _view(server, *VIEW_B)
    b = server.look
    assert a.reach.reachable and b.reach.reachable
    assert np.allclose(q_a, a.reach.q) and np.allclose(_q(server), b.reach.q) and not np.allclose(q_a, b.reach.q)
    assert len(a.p_WQ) > 1000 and len(b.p_WQ) > 1000
    assert abs(np.mean(a.p_WQ[:, 1]) - np.mean(b.p_WQ[:, 1])) > 0.02  # the scan seen from the other side
    assert "the part not found" in server.messages[0]  # B looks at the bracket's back
    # Within a second on a quiet machine (measured 0.4-0.7 s); the machine running the tests is
    # shared, so the bound here is looser.
    assert server.update_times_s[-1] < 3.0, server.update_times_s


def test_an_unreachable_view_says_why(server):
    _view(server, 40.0, 0.0)
    assert not server.look.reach.reachable
    assert "unreachable: joint limits" in server.messages[0]


def test_a_bad_setting_is_a_message_and_the_server_lives_on(server):
    server.page.meshcat.SetSliderValue(ui.PHI_MIN, 120.0)
    server.step()
    assert server.messages[0].startswith("bad setting") and "view_sphere.phi_deg" in server.messages[0]
    _view(server, *VIEW_A)  # the view still answers, on the last good sphere
    assert server.look.reach.reachable and server.messages[0].startswith("bad setting")
    assert server.save() is None
    server.step()
    assert any(m.startswith("not saved") for m in server.messages)
    server.page.meshcat.SetSliderValue(ui.PHI_MIN, 5.0)
    server.step()
    assert not any(m.startswith("bad setting") for m in server.messages)


def test_grid_plan_then_step_through_its_ranked_views(server):
    meshcat = server.page.meshcat
    job = server._plan_job  # started with the server (the fixture)
    assert job.wait(120) and job.error is None, job.error
    server.step()
    assert any(m.startswith("plan: grid done") for m in server.messages), server.messages
    assert (server.options.out_dir / "plan_grid" / "views.csv").is_file()
    ranked = server._ranked
    assert ranked and all(r.reach == 1 for r in ranked)
    server._button(ui.NEXT_VIEW)
    server.step()
    assert meshcat.GetSliderValue(ui.VIEW_PHI) == pytest.approx(ranked[0].phi_deg, abs=0.25)
    assert server.settings.view.theta_deg == pytest.approx(ranked[0].theta_deg, abs=0.25)
    assert any(m.startswith("ranked view #1") for m in server.messages)


def test_save_button_writes_a_scenario_the_cli_reads(server):
    server._button(ui.SAVE)
    server.step()
    path = server.options.save_file
    assert path.is_file() and any(m.startswith("saved") for m in server.messages)
    assert dump_scenario(load_scenario(path)) == dump_scenario(server.scenario)
    assert settings_of(load_scenario(path), server.settings.view) == server.settings


# The page in headless Chromium.


@pytest.fixture(scope="module")
def screenshot():
    from test_view_browser import CHROMIUM, _screenshot

    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is not installed")
    return _screenshot


def _masks(image: np.ndarray) -> dict[str, np.ndarray]:
    """What the page draws over the background and the scene: the robot (neutral white and
    black), the sign (white or pink), the scan (blue points), the match, frustum and candidates
    (saturated yellow, magenta, green, red)."""
    r, g, b = (image[..., i].astype(int) for i in range(3))
    lo, hi = image.min(axis=2).astype(int), image.max(axis=2).astype(int)
    return {
        "bright": (lo >= 190) & (hi - lo <= 60),
        "dark": (hi <= 80) & (hi - lo <= 6),
        "scan": (b >= 150) & (b - r >= 90) & (b - g >= 40),
        "saturated": hi - lo >= 110,
        "pink": (r >= 200) & (r - g >= 8) & (r - b >= 8) & (abs(g - b) <= 4),
    }


def _drawn(image: np.ndarray) -> np.ndarray:
    m = _masks(image)
    return m["bright"] | m["dark"] | m["scan"] | m["saturated"]


def _shot(screenshot, server, path: Path, ok) -> np.ndarray:
    """A screenshot of the page that passes `ok` (the websocket may deliver the scene after
    Chromium's virtual time: up to three tries)."""
    for attempt in range(3):
        image = screenshot(server.page.meshcat.web_url(), path.with_name(f"{path.stem}_{attempt}.png"))
        if ok(image):
            return image
    return image


@pytest.mark.browser
def test_page_in_a_browser(server, screenshot, tmp_path):
    _view(server, *VIEW_A)
    def ready(image):  # the scan and the sign drawn (its texture arrives over HTTP, after the mesh)
        masks = _masks(image)
        return masks["scan"].sum() > 500 and masks["bright"].sum() > 40000

    a = _shot(screenshot, server, tmp_path / "a.png", ready)
    masks_a = _masks(a)
    if os.environ.get("BESTVIEW_GUI_SCREENSHOT"):  # the README's picture: docs/gui.png
        Image.fromarray(a).save(os.environ["BESTVIEW_GUI_SCREENSHOT"])
    assert ready(a), {k: int(v.sum()) for k, v in masks_a.items()}  # the page loaded: robot, sign, scan

    _view(server, *VIEW_B)
    b = _shot(screenshot, server, tmp_path / "b.png", ready)
    masks_b = _masks(b)
    changed = np.abs(a.astype(int) - b.astype(int)).max(axis=2) > 40
    # Where the robot, the scan, the sign and the frustum are in either screenshot.
    region = ndimage.binary_dilation(_drawn(a) | _drawn(b), iterations=6)
    moved_scan = masks_a["scan"] ^ masks_b["scan"]
    moved_robot = (masks_a["bright"] | masks_a["dark"]) ^ (masks_b["bright"] | masks_b["dark"])
    assert changed.sum() > 3000, changed.sum()
    assert (changed & region).sum() >= 0.95 * changed.sum(), ((changed & region).sum(), changed.sum())
    assert moved_scan.sum() > 500 and moved_robot.sum() > 2000, (moved_scan.sum(), moved_robot.sum())

    server.page.meshcat.SetSliderValue(ui.PHI_MIN, 120.0)
    server.step()
    try:
        c = _shot(screenshot, server, tmp_path / "c.png", lambda image: _masks(image)["pink"].sum() > 20000)
        assert _masks(c)["pink"].sum() > 20000 and _masks(b)["pink"].sum() < 2000  # the sign turned red
        with urllib.request.urlopen(server.page.meshcat.web_url(), timeout=10) as page:  # the server answers
            assert page.status == 200
    finally:  # the module's server is shared: the next test gets a good setting even if this one failed
        server.step()
        server.page.meshcat.SetSliderValue(ui.PHI_MIN, 5.0)
        server.step()
    assert not server.messages[0].startswith("bad setting")


# Issue 28: the page explains itself: it opens on a reachable view, the controls open, a hint and a legend.


def test_the_page_opens_on_a_reachable_view_with_a_hint(server):
    from bestview_drake.gui.server import HINT

    first = server.first_look
    assert first.reach.reachable, first.reach.reason  # not the middle of the limits (unreachable on the demo)
    assert HINT in server.messages and "controls are top right" in HINT


@pytest.mark.browser
def test_the_page_file_has_its_controls_open_and_a_legend(server, screenshot, tmp_path):
    from test_view_browser import dump_dom, element_boxes, overlapping

    from bestview_drake.gui.server import HINT

    page = server.page.write_page(HINT)
    for attempt in range(8):  # the sliders come over the websocket, which virtual time does not wait for
        dom = dump_dom(page.as_uri())  # (on a loaded machine they may take several page loads to arrive)
        if ui.VIEW_PHI in dom:
            break
        time.sleep(0.5 * (attempt + 1))
    import re

    button = re.search(r'<div class="close-button[^"]*"[^>]*>([^<]*)</div>', dom)  # dat.GUI's fold button
    assert button and button.group(1) == "Close Controls", button  # the controls open, not folded away
    assert ui.VIEW_PHI in dom and ui.PLAN_BO in dom  # connected to the server: its controls are there
    boxes = element_boxes(page, "#legend .legend-title, #legend .legend-item, #legend .legend-note")
    assert len(boxes) == 9 and not overlapping(boxes), boxes
    assert HINT in boxes[-1][0][:60] or boxes[-1][0] == HINT[:60]
    if os.environ.get("BESTVIEW_GUI_SCREENSHOT"):  # the README's picture of the page file, at view A
        _view(server, *VIEW_A)
        image = screenshot(page.as_uri(), tmp_path / "page.png")
        Image.fromarray(image).save(os.environ["BESTVIEW_GUI_SCREENSHOT"].replace(".png", "_page.png"))


def test_moving_the_cell_rebuilds_it_and_the_candidates(server):
    before = server.cell
    x = server.settings.cell.x
    server.page.meshcat.SetSliderValue(ui.SCENE_X, x + 0.02)
    server.step()
    assert server.cell is not before
    assert pose(server.scenario.scene.X_WA).translation()[0] == pytest.approx(x + 0.02)
    assert server.settings.sphere.center is None  # the centre follows the part
    assert server.sphere.p_WC[0] == pytest.approx(server.page.meshcat.GetSliderValue(ui.CENTER_X), abs=1e-3)


def test_stop_button_ends_the_loop(server):
    server._button(ui.STOP)
    server.serve(max_seconds=30)  # returns at once
    assert server.stopped and "server stopped" in server.messages


def test_inspection_path_from_its_recording(demo, tmp_path):
    from bestview_drake.gui.jobs import recorded_path

    X_BE = np.eye(4)
    X_BE[:3, 3] = [0.3, 0.0, 0.5]
    moved = X_BE.copy()
    moved[:3, 3] = [0.4, 0.1, 0.4]
    manifest = tmp_path / "recording.json"
    manifest.write_text(json.dumps({"initial": {"X_BE": X_BE.tolist()}, "steps": [
        {"step": "move", "X_BE": moved.tolist()}, {"step": "capture"}]}))
    X_ES = pose(demo.sensor.X_ES).GetAsMatrix4()
    path = recorded_path(manifest, demo)  # the demo's base is at the world origin
    assert np.allclose(path, [(X_BE @ X_ES)[:3, 3], (moved @ X_ES)[:3, 3]])


def test_command_line_serves_and_stops(demo_yaml, server, tmp_path, capsys):
    from bestview_drake.cli import main

    plan = server.options.out_dir / "plan_grid"  # the fixture's plan, browsed from its best view
    status = main(["gui", str(demo_yaml), "--no-browser", "--max-seconds", "0.5", "--out", str(tmp_path / "gui"),
                   "--plan", str(plan), "--no-reach-cache"])
    assert status == 0 and "Meshcat: http" in capsys.readouterr().out
    assert main(["gui", str(demo_yaml), "--no-browser", "--truth", str(tmp_path / "missing.yaml")]) == 2

