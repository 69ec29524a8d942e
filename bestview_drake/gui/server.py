"""The page's control loop: poll the controls at about 10 Hz, recompute only what changed.

    step():
        buttons      plan (background), step through the ranked views, inspect (background),
                     save the scenario, stop
        sliders      -> Settings (`controls.read_settings`)
          cell or sphere changed -> the scenario overlaid and checked (`settings.apply_settings`;
                     a bad setting is a message, the last good scenario stays); the cell (station,
                     checker, matcher) rebuilt only when the scene moved; the candidates anew
          view changed (or the cell or sphere) -> IK, scan, match, drawn; the time logged
        candidates   a few more checked (the disk cache first), within a time budget per tick
        jobs         progress shown; a finished plan drawn and its ranked views made steppable,
                     a finished inspection's OctoMap, path and verdict drawn

A BestviewError anywhere in a step is a message on the page, never a dead server (any other
exception too, with its traceback in the log).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bestview_drake.errors import BestviewError
from bestview_drake.geometry.viewpoints import sphere_grid
from bestview_drake.gui import controls as ui
from bestview_drake.gui.candidates import Candidates, candidate_colors
from bestview_drake.gui.jobs import Job, start_inspection, start_plan
from bestview_drake.gui.page import CORRECT_COLOR, INSPECTION_SCAN_COLOR, SCAN_COLOR, WRONG_COLOR, Page
from bestview_drake.gui.session import Cell, Look
from bestview_drake.gui.settings import apply_settings, changed_groups, save_scenario, settings_of
from bestview_drake.io.views_csv import ViewRecord, objective
from bestview_drake.offline.meshcat_view import frustum_segments
from bestview_drake.planning.reachability import COLLISION, JOINT_LIMITS, OUT_OF_WORKSPACE
from bestview_drake.scenario import Scenario
from bestview_drake.views import view_sphere

_log = logging.getLogger(__name__)

#: Seconds between two polls of the controls.
POLL_S = 0.1
#: Seconds per step spent checking the candidates' reachability.
CHECK_BUDGET_S = 0.15
#: At most this many candidates are checked for the view the page opens on (most promising first).
OPENING_CHECKS = 40
#: ... and at most this many reachable ones looked through (IK, scan, match: about 0.2 s each).
OPENING_LOOKS = 4
#: The page's one-line hint (the sign's first line).
HINT = ("the controls are top right: move view phi / theta, or run plan: BO, then next ranked view; "
        "drag to turn, scroll to zoom")

#: A view this close to a candidate (radians) is that candidate: half the view sliders' step.
ON_GRID_RAD = math.radians(0.5 * ui.VIEW_STEP)

#: What each unreachable reason means, for the page.
REASONS = {
    OUT_OF_WORKSPACE: "out of workspace (beyond the arm's reach)",
    JOINT_LIMITS: "joint limits (the position is reachable, not with this orientation)",
    COLLISION: "collision (every solution found touches the cell or the arm itself)",
}


@dataclass(frozen=True)
class ServerOptions:
    """What the command line sets.

    Fields:
        out_dir: where plans (OUT/plan_<method>), inspections (OUT/inspect) and the saved
            scenario (OUT/scenario.yaml unless save_path) go.
        truth: the truth file of the inspection (None: the cell as designed).
        plan_dir: a plan folder to start from (its ranked views steppable, inspectable).
        save_path: where `save scenario` writes.
        workers: the plan's worker count.
        reach_cache: keep reachability answers on disk.
    """

    out_dir: Path = Path("out/gui")
    truth: Path | None = None
    plan_dir: Path | None = None
    save_path: Path | None = None
    workers: int = 1
    reach_cache: bool = True

    @property
    def save_file(self) -> Path:
        return self.save_path or self.out_dir / "scenario.yaml"


class GuiServer:
    """The page of one scenario on a Meshcat (see the module docstring).

    Args:
        scenario: the loaded scenario (the settings start from it; saved scenarios are it
            with the page's settings applied).
        meshcat: the page's Meshcat.
        options: the command line's options.
    """

    def __init__(self, scenario: Scenario, meshcat, options: ServerOptions = ServerOptions()):
        self.base = scenario
        self.options = options
        self.page = Page(meshcat)
        self.scenario = scenario  # the last good one
        self.settings = settings_of(scenario)
        self.stopped = False
        self.update_times_s: list[float] = []  # control change -> page drawn, per view update
        self._lines: dict[str, str] = {"hint": HINT}
        self._plan_job: Job | None = None
        self._plan_budget = 0
        self._inspect_job: Job | None = None
        self._ranked: list[ViewRecord] = []
        self._rank = -1
        self._ranked_view: tuple[float, float] | None = None
        self._plan_dir: Path | None = options.plan_dir
        self.cell = Cell(scenario, meshcat, options.reach_cache)
        _log.info("renderer and matcher warmed up in %.2f s", self.cell.warm_up())
        self.sphere = view_sphere(scenario)
        self.candidates = self._grid()
        self.look: Look | None = None
        self.page.set_sliders(self._sliders())
        self.page.add_buttons()
        if self._plan_dir is not None:
            self._load_plan(self._plan_dir)
            self._step_ranked(1)  # the first step shows the plan's best view
        else:
            self._open_on_best_reachable()
        self.page.look_at(self.sphere.p_WC)
        self._update_view()
        self.first_look = self.look  # what the page opened on
        self._draw_candidates()
        self._say()

    def _open_on_best_reachable(self) -> None:
        """Sets the view to the best of the first OPENING_LOOKS reachable grid candidates, taken in
        the order of their forecast share of the part seen (`offline.proxy`: ray casting, no
        render): each is looked through (IK, scan, match) and the best correct match wins, else the
        first reachable one. At most OPENING_CHECKS reachability checks; none reachable among them:
        the view stays at the middle of the limits."""
        from dataclasses import replace

        from bestview_drake.offline.proxy import candidate_forecast

        tic = time.perf_counter()
        forecast = candidate_forecast(self.scenario, self.cell.model, self.candidates.p_WV,
                                      np.asarray(self.sphere.p_WC, dtype=float))
        v = self.settings.view
        best, looks = None, 0
        for index in np.argsort(-forecast, kind="stable")[:OPENING_CHECKS]:
            phi, theta = self.candidates.phi_theta[index]
            X_WS = self.cell.sensor_pose(self.sphere, math.degrees(phi), math.degrees(theta), v.roll_deg, v.radius_m)
            answer = self.cell.reach(X_WS)
            self.candidates.set_reach(index, answer.reachable, answer.reason)
            if not answer.reachable:
                continue
            look = self.cell.look(X_WS)
            value = look.outcome.objective_score if look.outcome is not None and look.outcome.correct else -1.0
            if best is None or value > best[0]:
                best = (value, phi, theta)
            looks += 1
            if looks == OPENING_LOOKS:
                break
        if best is None:
            _log.info("none of the %d most promising candidates is reachable: opening on the middle of the limits",
                      min(OPENING_CHECKS, len(forecast)))
            return
        value, phi, theta = best
        view = replace(v, phi_deg=float(np.degrees(phi)), theta_deg=float(np.degrees(theta)))
        self.settings = replace(self.settings, view=view)
        self.page.set_values(ui.slider_values(self.settings, tuple(self.sphere.p_WC)))
        _log.info("opening on phi %.1f, theta %.1f deg: the best of %d reachable candidates (objective %s; %.2f s)",
                  view.phi_deg, view.theta_deg, looks, f"{value:.3f}" if value >= 0 else "none correct",
                  time.perf_counter() - tic)

    # The loop.

    def serve(self, max_seconds: float = math.inf) -> None:
        """Steps every POLL_S until the stop button or max_seconds."""
        deadline = time.monotonic() + max_seconds
        while not self.stopped and time.monotonic() < deadline:
            tic = time.monotonic()
            self.step()
            time.sleep(max(0.0, min(POLL_S - (time.monotonic() - tic), deadline - time.monotonic())))
        self._lines["server"] = "server stopped"
        self._say()
        self.close()

    def step(self) -> None:
        """One poll of the controls (module docstring); a BestviewError becomes a message."""
        try:
            for button in self.page.clicked():
                self._button(button)
            self._sliders_moved()
            self._check_candidates()
            self._poll_jobs()
        except BestviewError as e:
            self._lines["error"] = f"error: {e}"
            _log.warning("%s", e)
        except Exception as e:  # a bug must not take the page down with it: logged, shown, served on
            _log.exception("the step failed")
            self._lines["error"] = f"error: {type(e).__name__}: {e} (the log has the traceback)"
        self._say()

    def close(self) -> None:
        """Keeps the reachability answers; ends a plan or inspection still running."""
        self.cell.close()
        for job in (self._plan_job, self._inspect_job):
            if job is not None:
                job.stop()

    # Controls.

    def _sliders(self) -> list[ui.Slider]:
        sensor = self.scenario.sensor
        space = ui.Space(tuple(self.base.view_sphere.roll_range_deg) or None,
                         tuple(self.base.view_sphere.radius_range) or None)
        return ui.sliders(self.settings, space, tuple(self.sphere.p_WC),
                          (sensor.resolved("depth_min_m"), sensor.resolved("depth_max_m")))

    def _sliders_moved(self) -> None:
        new = ui.read_settings(self.page.values(), self.settings, tuple(self.sphere.p_WC))
        groups = changed_groups(self.settings, new)
        if not groups:
            return
        tic = time.perf_counter()
        self._lines.pop("error", None)  # an earlier failure's message stays until the next change
        self.settings = new
        if groups & {"cell", "sphere"}:
            try:
                scenario = apply_settings(self.base, new)
            except BestviewError as e:
                self._lines["bad"] = f"bad setting: {e}"
                _log.warning("bad setting: %s", e)
                return
            self._lines.pop("bad", None)
            self._set_scenario(scenario, "cell" in groups)
        self._update_view(tic)  # a bad cell or sphere setting leaves the last good one in place

    def _set_scenario(self, scenario: Scenario, cell_moved: bool) -> None:
        """The scenario of good settings: the cell rebuilt if it moved, the sphere and its
        candidates anew, the centre sliders following the part where the centre is the part's."""
        self.scenario = scenario
        if cell_moved:
            self.cell.close()
            self.page.delete("/drake/visualizer")
            self.cell = Cell(scenario, self.page.meshcat, self.options.reach_cache)
            self.cell.warm_up()
        self.sphere = view_sphere(scenario)
        if self.settings.sphere.center is None:
            self.page.set_values({ui.CENTER_X: self.sphere.p_WC[0], ui.CENTER_Y: self.sphere.p_WC[1],
                                  ui.CENTER_Z: self.sphere.p_WC[2]})
        self.candidates = self._grid()
        self._draw_candidates()

    def _button(self, name: str) -> None:
        self._lines.pop("error", None)
        if name == ui.STOP:
            self.stopped = True
        elif name in (ui.PLAN_BO, ui.PLAN_GRID):
            self._start_plan("bo" if name == ui.PLAN_BO else "grid")
        elif name in (ui.NEXT_VIEW, ui.PREVIOUS_VIEW):
            self._step_ranked(1 if name == ui.NEXT_VIEW else -1)
        elif name == ui.INSPECT:
            self._start_inspection()
        elif name == ui.SAVE:
            self.save()

    # The view.

    def _update_view(self, tic: float | None = None) -> None:
        tic = time.perf_counter() if tic is None else tic
        v = self.settings.view
        X_WS = self.cell.sensor_pose(self.sphere, v.phi_deg, v.theta_deg, v.roll_deg, v.radius_m)
        look = self.cell.look(X_WS)
        self.look = look
        self.cell.show(look.reach.q if look.reach.reachable else None)
        camera = self.cell.camera
        start, end = frustum_segments(X_WS, camera.K, camera.width, camera.height, depth=min(0.3, v.radius_m))
        self.page.frustum(start, end, look.reach.reachable)
        self.page.points("/gui/scan", look.p_WQ, SCAN_COLOR, 0.002)
        if look.match is not None and look.match.found:
            X = look.match.X_CP
            p_WM = self.cell.model.p_PD @ X[:3, :3].T + X[:3, 3]
            self.page.points("/gui/match", p_WM, CORRECT_COLOR if look.outcome.correct else WRONG_COLOR, 0.005)
        else:
            self.page.delete("/gui/match")
        index = self.candidates.nearest(math.radians(v.phi_deg), math.radians(v.theta_deg), ON_GRID_RAD)
        if index is not None and self._on_grid(v.roll_deg, v.radius_m):
            if look.outcome is not None:
                self.candidates.set_score(index, look.outcome.objective_score)
            else:
                self.candidates.set_reach(index, False, look.reach.reason)
            self._draw_candidates()
        total = time.perf_counter() - tic
        self.update_times_s.append(total)
        stages = ", ".join(f"{k} {t:.2f}" for k, t in look.times_s.items())
        _log.info("view phi %.1f theta %.1f: %s in %.2f s (%s)", v.phi_deg, v.theta_deg, look.reach.reason, total,
                  stages)
        self._lines["view"] = _view_line(v, look, total, self.sphere.dimensions > 2)
        if self._ranked_view is not None and max(abs(v.phi_deg - self._ranked_view[0]),
                                                 abs(v.theta_deg - self._ranked_view[1])) > ui.VIEW_STEP:
            self._ranked_view = None  # the view left the ranked one
            self._lines.pop("ranked", None)

    def _on_grid(self, roll_deg: float, radius_m: float) -> bool:
        """Whether a view is at the grid's roll and radius (the candidates' own; NaN: a file
        written before the 4-D columns, at the grid's)."""
        return ((math.isnan(roll_deg) or abs(math.radians(roll_deg) - self.sphere.roll) <= ON_GRID_RAD)
                and (math.isnan(radius_m) or abs(radius_m - self.sphere.rho) <= 1e-6))

    # The candidates.

    def _grid(self) -> Candidates:
        planner = self.scenario.planner
        grid = sphere_grid(self.sphere.limits, planner.grid_n_phi, planner.grid_n_theta)
        p_WV = np.array([self.sphere.sensor_pose(phi, theta).translation() for phi, theta in grid]).reshape(-1, 3)
        return Candidates(grid, p_WV)

    def _check_candidates(self) -> None:
        """Checks unknown candidates until CHECK_BUDGET_S is spent; redraws if any was checked."""
        start, checked = time.perf_counter(), 0
        while time.perf_counter() - start < CHECK_BUDGET_S:
            index = self.candidates.next_unknown()
            if index is None:
                break
            phi, theta = self.candidates.phi_theta[index]
            answer = self.cell.reach(self.sphere.sensor_pose(phi, theta))
            self.candidates.set_reach(index, answer.reachable, answer.reason)
            checked += 1
        if checked:
            self._draw_candidates()

    def _draw_candidates(self) -> None:
        c = self.candidates
        self.page.colored_points("/gui/candidates", c.p_WV, candidate_colors(c.status, c.objective), 0.015)
        counts = c.counts()
        self._lines["candidates"] = (f"candidates ({len(c)}): {counts['reachable']} reachable, {counts['unreachable']} "
                                     f"unreachable, {counts['scored']} scored, {counts['unchecked']} unchecked")

    # Plans.

    def _start_plan(self, method: str) -> None:
        if self._plan_job is not None and not self._plan_job.done:
            self._lines["plan"] = f"{self._plan_job.name} is still running"
            return
        if "bad" in self._lines:
            self._lines["plan"] = "plan not started: fix the bad setting first"
            return
        out = self.options.out_dir / f"plan_{method}"
        self._plan_job, self._plan_budget = start_plan(self.scenario, method, out, self.options.workers,
                                                       self.options.reach_cache)
        self._plan_dir = None
        self._lines["plan"] = f"{self._plan_job.name}: started, writing {out}"
        _log.info("plan %s started into %s", method, out)

    def _load_plan(self, plan_dir: Path) -> None:
        from bestview_drake.io.views_csv import load_views_csv, ranked

        records = ranked(load_views_csv(Path(plan_dir) / "views.csv"))
        self._show_plan(records, plan_dir)

    def _show_plan(self, records: list[ViewRecord], plan_dir: Path) -> None:
        self._plan_dir = Path(plan_dir)
        self._ranked = [r for r in records if r.reach == 1]
        self._rank = -1
        scored = [r for r in records if r.reach == 1]
        if scored:
            values = np.array([objective(r) for r in scored])
            status = np.full(len(scored), 3)
            p = np.array([[r.x, r.y, r.z] for r in scored])
            self.page.colored_points("/gui/plan", p, candidate_colors(status, values), 0.022)
        for record in records:  # a plan of the page's grid scores its candidates
            index = self.candidates.nearest(math.radians(record.phi_deg), math.radians(record.theta_deg))
            if index is None or not self._on_grid(record.roll_deg, record.radius_m):
                continue
            if record.reach == 1:
                self.candidates.set_score(index, objective(record))
            else:
                self.candidates.set_reach(index, False, record.reason)
        self._draw_candidates()
        best = self._ranked[0] if self._ranked else None
        self._lines["plan"] = (f"plan {Path(plan_dir).name}: {len(records)} views, {len(self._ranked)} reachable"
                               + (f"; best phi {best.phi_deg:.1f}, theta {best.theta_deg:.1f}, objective "
                                  f"{objective(best):.3f}" if best else ""))

    def _step_ranked(self, step: int) -> None:
        if not self._ranked:
            self._lines["plan"] = "no ranked views yet: run a plan first"
            return
        self._rank = (self._rank + step) % len(self._ranked)
        record = self._ranked[self._rank]
        values = {ui.VIEW_PHI: record.phi_deg, ui.VIEW_THETA: record.theta_deg}
        if not math.isnan(record.roll_deg):
            values[ui.VIEW_ROLL] = record.roll_deg
        if not math.isnan(record.radius_m):
            values[ui.VIEW_RADIUS] = record.radius_m
        self.page.set_values(values)
        self._ranked_view = (record.phi_deg, record.theta_deg)
        self._lines["ranked"] = (f"ranked view #{self._rank + 1} of {len(self._ranked)}: phi {record.phi_deg:.1f}, "
                                 f"theta {record.theta_deg:.1f}, plan objective {objective(record):.3f}")

    # Inspections.

    def _start_inspection(self) -> None:
        if self._inspect_job is not None and not self._inspect_job.done:
            self._lines["inspection"] = "the inspection is still running"
            return
        if self._plan_dir is None:
            self._lines["inspection"] = "inspection needs a plan: run one (or start with --plan DIR)"
            return
        out = self.options.out_dir / "inspect"
        self._inspect_job = start_inspection(self.scenario, self._plan_dir, self.options.truth, out)
        self._lines["inspection"] = f"inspection: started (plan {self._plan_dir}, truth {self.options.truth or 'none'})"

    def _poll_jobs(self) -> None:
        job = self._plan_job
        if job is not None:
            if not job.done:
                self._lines["plan"] = (f"{job.name}: {job.progress.value}/{self._plan_budget} views, "
                                       f"{time.monotonic() - job.started:.0f} s")
            else:
                self._plan_job = None
                if job.error:
                    self._lines["plan"] = f"plan failed: {job.error}"
                else:
                    self._load_plan(job.result.out_dir)
                    self._lines["plan"] = f"{job.name} done in {job.elapsed_s:.0f} s; " + self._lines["plan"]
        job = self._inspect_job
        if job is not None and job.done:
            self._inspect_job = None
            if job.error:
                self._lines["inspection"] = f"inspection failed: {job.error}"
            else:
                self._show_inspection(job.result)

    def _show_inspection(self, answer) -> None:
        self.page.obstacle_map(answer.occupied_W, answer.resolution_m, answer.lower_W, answer.upper_W)
        self.page.points("/gui/inspection/scan", answer.p_WQ, INSPECTION_SCAN_COLOR, 0.002)
        self.page.path(answer.p_WS_path)
        if answer.q is not None:
            self.cell.show(answer.q)
        self._lines["inspection"] = f"inspection: {answer.summary}"
        _log.info("inspection written to %s: %s", answer.out_dir, answer.summary)

    # Saving.

    def save(self) -> Path | None:
        """Writes the scenario of the current settings (`options.save_file`); None when a
        setting is bad (the message says so)."""
        if "bad" in self._lines:
            self._lines["saved"] = "not saved: fix the bad setting first"
            return None
        path = save_scenario(self.options.save_file, self.scenario)
        self._lines["saved"] = f"saved {path}"
        _log.info("scenario saved to %s", path)
        return path

    # Messages.

    def _say(self) -> None:
        order = ("bad", "error", "view", "inspection", "ranked", "plan", "candidates", "saved", "server", "hint")
        self.page.say([self._lines[k] for k in order if k in self._lines])

    @property
    def messages(self) -> list[str]:
        """The page's message lines, as shown."""
        return self.page.messages


def _view_line(v, look: Look, total_s: float, four_d: bool = False) -> str:
    where = f"view phi {v.phi_deg:.1f}, theta {v.theta_deg:.1f}"
    if four_d:
        where += f", roll {v.roll_deg:.0f}, radius {v.radius_m:.3f} m"
    if not look.reach.reachable:
        return f"{where}: unreachable: {REASONS.get(look.reach.reason, look.reach.reason)} ({total_s:.2f} s)"
    o = look.outcome
    if not look.match.found:
        return f"{where}: reachable; {len(look.p_WQ)} points, the part not found ({total_s:.2f} s)"
    return (f"{where}: reachable; {len(look.p_WQ)} points; score {o.score:.3f} "
            f"({'correct' if o.correct else 'wrong'}), pose error {o.translation_error_mm:.2f} mm, "
            f"{o.rotation_error_deg:.2f} deg; {total_s:.2f} s")
