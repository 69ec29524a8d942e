"""An assembly's parts (scenario key `parts`) and the settings of its plan (`assembly`).

A scenario inspects one part (`part:`, the one-part shorthand) or several (`parts:`, a list):

    parts:
      - {name: bolt_1, file: meshes/bolt.obj, X_WP: {translation: [0.45, -0.05, 0.02]}}
      - {name: bolt_2, file: meshes/bolt.obj, X_WP: {translation: [0.45, 0.05, 0.02]},
         tolerance: {translation_mm: 1.0, rotation_deg: 0.5}}
      - {name: plate, file: meshes/plate.stl, units: mm, X_WP: {translation: [0.5, 0, 0]}}

The same mesh may appear more than once (four bolts of one CAD). A part without `tolerance`
takes the inspection's (`inspection.tolerance`). Loading (`scenario.loading`) normalises the two
forms: `part:` alone becomes the one-element list named `SHORTHAND_NAME`, and `parts:` alone
sets `part` to its first element, so code that inspects one part reads `scenario.part` either
way and code that inspects an assembly reads `scenario.parts`.

The `assembly` section says when a view judges a part (`CoverConfig`, `optimization.set_cover`)
and what a view costs in the cycle besides its motion (`CycleConfig`, `planning.cycle_time`).

Lengths metres, angles degrees, times seconds. This module must not use
`from __future__ import annotations`: `yaml_load_typed` reads the annotations as types.
"""

import re
import typing
from dataclasses import dataclass, field

from pydrake.common.schema import Transform

from bestview_drake.geometry.transforms import rpy_transform
from bestview_drake.scenario.checks import Where, check_pose, check_positive, fail, finite
from bestview_drake.scenario.inspection import ToleranceConfig

#: The name the one-part shorthand `part:` gets in `parts` (and the station's model instance of it).
SHORTHAND_NAME = "part"
#: A part's name: a model instance name and a CSV cell, so letters, digits, `_` and `-`.
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
#: Model instance names the station gives itself that no part may take ("part" may: the shorthand's).
RESERVED_NAMES = ("scene", "panda", "flange")
#: Where an assembly's candidates come from (`SearchConfig.method`).
SEARCH_METHODS = ("bo", "grid")


@dataclass
class AssemblyPartConfig:
    """One part of the assembly.

    Fields:
        name: unique in the scenario (NAME_PATTERN); the verdict's row and the truth's key.
        file: the part's CAD mesh, relative to the YAML file (the same file may serve several parts).
        units: "m" or "mm".
        X_WP: the nominal pose of this part's frame P in the world W.
        tolerance: the pass/fail tolerances of this part's pose; null: `inspection.tolerance`.
    """

    name: str = ""
    file: str = ""
    units: str = "m"
    X_WP: Transform = field(default_factory=rpy_transform)
    tolerance: typing.Optional[ToleranceConfig] = None


@dataclass
class CoverConfig:
    """When a view judges a part (a verdict-grade view, `optimization.set_cover.verdict_grade`), and
    how the fewest such views are chosen.

    Fields:
        objective_fraction: the view's objective for the part is at least this fraction of the
            part's best objective over the candidates, in (0, 1].
        error_fraction: its largest detectable error (translation and rotation, each against its
            tolerance) is under this fraction of the part's tolerance, in (0, 1].
        exact_max_candidates: up to this many candidates (and as many parts) the set cover is
            solved exactly (an integer program, HiGHS through scipy.optimize.milp); beyond, greedily.
    """

    objective_fraction: float = 0.8
    error_fraction: float = 0.5
    exact_max_candidates: int = 300


@dataclass
class CycleConfig:
    """What a view costs in the cycle besides its motion (`planning.cycle_time`).

    Fields:
        settle_s: after the arm stops, until its joints settle and the camera may capture.
        capture_s: the capture: the depth frames one scan averages (a D400 at 30 fps).
        match_s: the match of one part seen in a view, when the plan measured none.
        speed_factor: the fraction of the arm's velocity, acceleration and jerk limits the route
            uses, in (0, 1].
        exact_max_views: routes through up to this many views are ordered exactly (Held-Karp
            dynamic programming); beyond, by OR-Tools' routing solver (guided local search).
        budget_s: the cycle time the route must fit (`bestview plan --cycle-budget-s`); null: none.
            Shorter than one view is an input error: under one stop's settle and capture here
            (`least_budget_s`), under the plan's cheapest view alone once planned.
    """

    settle_s: float = 0.3
    capture_s: float = 0.1
    match_s: float = 0.1
    speed_factor: float = 0.5
    exact_max_views: int = 12
    budget_s: typing.Optional[float] = None


@dataclass
class SearchConfig:
    """Where an assembly's candidate views come from (`offline.assembly_search`).

    Fields:
        method: "bo": one Bayesian optimization per part on its view sphere, every view judged
            for every part it sees (the default); "grid": `grid_n_phi` x `grid_n_theta` on each
            part's view sphere, every reachable one rendered.
        views_per_part: the most views each part's BO renders.
        initial_views: of them, the space-filling initial design's.
        stop_after: the fewest views before a part's BO may stop early (`bo.nothing_better_left`).
    """

    method: str = "bo"
    views_per_part: int = 12
    initial_views: int = 5
    stop_after: int = 8


@dataclass
class AssemblyConfig:
    """The assembly's plan (issue 27).

    Fields:
        cover: when a view judges a part (CoverConfig); cycle: what a view costs (CycleConfig).
        search: where the candidates come from (SearchConfig: BO per part, or the grid below).
        grid_n_phi, grid_n_theta: the candidates of `search.method: grid`: a phi x theta grid on
            each part's view sphere (`offline.assembly.candidate_grid`; each candidate is rendered
            once and judged for every part it sees, so the cost grows as parts x phi x theta).
    """

    cover: CoverConfig = field(default_factory=CoverConfig)
    cycle: CycleConfig = field(default_factory=CycleConfig)
    search: SearchConfig = field(default_factory=SearchConfig)
    grid_n_phi: int = 3
    grid_n_theta: int = 5


def check_parts(parts: list[AssemblyPartConfig], where: Where, taken: typing.Iterable[str] = ()) -> None:
    """Each part: a valid name unique among the parts and none of `taken` (the extra models'),
    units, a pose and positive tolerances. `where` is the scenario's top level (fields read
    `parts[2].X_WP`)."""
    taken = set(taken)
    names: dict[str, int] = {}
    for index, part in enumerate(parts):
        at = where.at(f"parts[{index}]")
        if not NAME_PATTERN.match(part.name):
            fail(at, "name", "a name of letters, digits, '_' and '-' starting with a letter", part.name)
        if part.name in names:
            fail(at, "name", f"a name unique among the parts (parts[{names[part.name]}] is {part.name!r} too)",
                 part.name)
        if part.name in RESERVED_NAMES or part.name in taken:
            fail(at, "name", f"a name other than the station's {list(RESERVED_NAMES)} and the extra models'",
                 part.name)
        names[part.name] = index
        if part.units not in ("m", "mm"):
            fail(at, "units", "'m' or 'mm'", part.units)
        check_pose(part.X_WP, at, "X_WP")
        if part.tolerance is not None:
            check_positive(part.tolerance, ("translation_mm", "rotation_deg"), at.at("tolerance"), "a tolerance > 0")


def check_assembly(config: AssemblyConfig, where: Where) -> None:
    """Checks the values types cannot express."""
    cover, at = config.cover, where.at("cover")
    for name in ("objective_fraction", "error_fraction"):
        value = getattr(cover, name)
        if not (finite(value) and 0 < value <= 1):
            fail(at, name, "a fraction in (0, 1]", value)
    if cover.exact_max_candidates < 0:
        fail(at, "exact_max_candidates", "an integer >= 0", cover.exact_max_candidates)
    cycle, at = config.cycle, where.at("cycle")
    for name in ("settle_s", "capture_s", "match_s"):
        value = getattr(cycle, name)
        if not (finite(value) and 0 <= value <= 60):
            fail(at, name, "a time in [0, 60] seconds", value)
    if not (finite(cycle.speed_factor) and 0 < cycle.speed_factor <= 1):
        fail(at, "speed_factor", "a fraction in (0, 1]", cycle.speed_factor)
    search, at_search = config.search, where.at("search")
    if search.method not in SEARCH_METHODS:
        fail(at_search, "method", f"one of {', '.join(SEARCH_METHODS)}", search.method)
    if not 1 <= search.views_per_part <= 1000:
        fail(at_search, "views_per_part", "an integer in [1, 1000]", search.views_per_part)
    if not 1 <= search.initial_views <= search.views_per_part:
        fail(at_search, "initial_views", f"an integer in [1, views_per_part = {search.views_per_part}]",
             search.initial_views)
    if search.stop_after < 1:
        fail(at_search, "stop_after", "an integer >= 1", search.stop_after)
    for name in ("grid_n_phi", "grid_n_theta"):
        if not 1 <= getattr(config, name) <= 100:
            fail(where, name, "an integer in [1, 100]", getattr(config, name))
    if cycle.budget_s is not None and not (finite(cycle.budget_s) and cycle.budget_s >= least_budget_s(cycle)):
        least = least_budget_s(cycle)
        fail(at, "budget_s", f"null or seconds of at least one view's settle and capture ({least:.2f} s)",
             cycle.budget_s)
    if not 1 <= cycle.exact_max_views <= 16:
        fail(at, "exact_max_views", "an integer in [1, 16] (Held-Karp's time grows as 2^n n^2)", cycle.exact_max_views)


def least_budget_s(cycle: CycleConfig) -> float:
    """The least cycle budget, seconds: one stop's settle and capture (a view costs at least those,
    besides its motion and its match)."""
    return cycle.settle_s + cycle.capture_s


def part_tolerance(part: AssemblyPartConfig, default: ToleranceConfig) -> ToleranceConfig:
    """The part's tolerances: its own, or `default` (the scenario's `inspection.tolerance`)."""
    return part.tolerance if part.tolerance is not None else default
