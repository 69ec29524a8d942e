"""Bayesian optimization of the view on the sphere (thesis sections 4.2, 6.4 and 6.5).

The candidates are a Fibonacci-sphere set inside the limits; the Gaussian process (scikit-learn,
Matern 5/2 on the unit view direction: no seam, no pole) is fit to standardized costs, and the
acquisition (UCB with kappa = alpha / std(costs), `ucb_kappa`, or EI) is maximized over the
candidates. Reachability is a known constraint: the caller's `feasible` checks a proposal and an
infeasible one is never fed to the GP (`thesis_mode`: fed with the penalty instead); the interior
of a region already found unreachable is skipped unchecked (`FeasibilityMemory`). Batches use the
kriging believer (Ginsbourger et al. 2010). `BoState` is immutable, kept in the controller's
Context. The README's "The offline planner" says why each choice was made.
"""


import logging
import warnings
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from threadpoolctl import threadpool_limits

from bestview_drake.geometry.viewpoints import SphereLimits, angles
from bestview_drake.scenario.planner import BoConfig

_log = logging.getLogger(__name__)


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (n, 3) on the sphere (the golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(1.0 - z * z)
    azimuth = np.pi * (1.0 + 5**0.5) * i
    return np.column_stack([r * np.cos(azimuth), r * np.sin(azimuth), z])


@dataclass(frozen=True)
class Candidates:
    """The candidate views: phi, theta (n,) in radians, unit directions d (n, 3), and roll (n,,
    radians) and rho (n,, metres).

    `Z` (n, 3 to 6) embeds a view for distances: the direction, then (cos roll, sin roll) x 0.5
    and the radius scaled to [0, 0.5] where they are dimensions of the search (`dims`: "roll",
    "rho"). `spacing` is the median distance in Z to the nearest other candidate. `forecast`
    (n,) is an optional cheap forecast of each view's score in [0, 1] (the part's seen fraction,
    offline/proxy.py, scaled by its maximum): a GP input and the initial design's aim.
    """

    phi: np.ndarray
    theta: np.ndarray
    d: np.ndarray
    spacing: float = 0.05
    forecast: np.ndarray | None = None
    roll: np.ndarray | None = None
    rho: np.ndarray | None = None
    Z: np.ndarray | None = None

    @property
    def X(self) -> np.ndarray:
        """The GP's inputs: Z, and the forecast if there is one."""
        Z = self.d if self.Z is None else self.Z
        if self.forecast is None:
            return Z
        return np.column_stack([Z, self.forecast])

    def neighbours(self, radius: float) -> list[np.ndarray]:
        """For each candidate, the indices of the others within `radius` in Z."""
        from scipy.spatial import cKDTree

        Z = self.d if self.Z is None else self.Z
        lists = cKDTree(Z).query_ball_point(Z, radius)
        return [np.array([j for j in row if j != i], dtype=int) for i, row in enumerate(lists)]


#: Weights of roll's (cos, sin) and of the scaled radius in the embedding Z (the direction's
#: chordal distance is the unit): a quarter turn of roll is about 20 degrees of direction.
ROLL_WEIGHT, RHO_WEIGHT = 0.5, 0.5


def candidate_views(limits: SphereLimits, n_sphere: int, roll_range=None, rho_range=None, *,
                    roll: float = 0.0, rho: float = 0.5, per_direction: int = 4) -> Candidates:
    """The Fibonacci points of an n_sphere-point sphere that lie inside the limits.

    With a roll and/or radius range (the 4-D view space), each direction appears `per_direction`
    times with (roll, radius) from the additive recurrence of the plastic number (Roberts' R2
    sequence): low-discrepancy in the (roll, radius) box, the same for every run.
    """
    d = fibonacci_sphere(n_sphere)
    phi, theta = angles(d)
    inside = ((phi >= limits.phi_min) & (phi <= limits.phi_max)
              & (theta >= limits.theta_min) & (theta <= limits.theta_max))
    if not inside.any():
        raise ValueError("no candidate view lies inside the phi/theta limits: widen them or add candidates")
    phi, theta, d = phi[inside], theta[inside], d[inside]
    n = len(d)
    if roll_range is None and rho_range is None:
        return Candidates(phi, theta, d, float(np.sqrt(4 * np.pi / n_sphere)), roll=np.full(n, roll),
                          rho=np.full(n, rho))
    k = max(1, per_direction)
    phi, theta, d = np.repeat(phi, k), np.repeat(theta, k), np.repeat(d, k, axis=0)
    plastic = 1.324717957244746
    i = np.arange(len(d)) + 1
    u = np.mod(0.5 + i / plastic, 1.0)
    v = np.mod(0.5 + i / plastic**2, 1.0)
    columns = [d]
    roll_values, rho_values = np.full(len(d), roll), np.full(len(d), rho)
    if roll_range is not None:
        roll_values = roll_range[0] + u * (roll_range[1] - roll_range[0])
        columns.append(ROLL_WEIGHT * np.column_stack([np.cos(roll_values), np.sin(roll_values)]))
    if rho_range is not None:
        rho_values = rho_range[0] + v * (rho_range[1] - rho_range[0])
        columns.append(RHO_WEIGHT * ((rho_values - rho_range[0]) / (rho_range[1] - rho_range[0]))[:, None])
    Z = np.column_stack(columns)
    from scipy.spatial import cKDTree

    nearest = cKDTree(Z).query(Z, k=2)[0][:, 1]
    return Candidates(phi, theta, d, float(np.median(nearest)), roll=roll_values, rho=rho_values, Z=Z)


def farthest_point_design(d: np.ndarray, k: int, rng: np.random.Generator, exclude=()) -> list[int]:
    """k indices into d (n, 3) spread out by greedy farthest-point sampling from a random start."""
    available = np.ones(len(d), dtype=bool)
    available[list(exclude)] = False
    if not available.any():
        return []
    start = rng.choice(np.flatnonzero(available))
    chosen = [int(start)]
    distance = np.linalg.norm(d - d[start], axis=1)
    distance[~available] = -1.0
    while len(chosen) < k:
        nxt = int(np.argmax(distance))
        if distance[nxt] <= 0:
            break
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(d - d[nxt], axis=1))
        distance[~available] = -1.0
    return chosen


# scikit-learn is imported where a GP is fitted: the scenario's config imports this module, and
# every command (and every worker process) would pay a second for it.


def fit_gp(X: np.ndarray, y: np.ndarray, seed: int, restarts: int, theta0=()):
    """A GP (sklearn GaussianProcessRegressor) with a Matern 5/2 kernel, amplitude and noise
    learned, on standardized targets.

    `theta0`: log-hyperparameters of an earlier fit to start from; the fit is then a local one
    (no restarts): one more view moves the optimum little, and a warm local fit costs a third of
    a fit from the default start plus `restarts` random ones.
    """
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    # The direction's three coordinates share a length scale by symmetry, but sklearn ties none:
    # with a forecast input the kernel is anisotropic (one scale per input).
    length = 0.5 if X.shape[1] == 3 else np.full(X.shape[1], 0.5)
    kernel = (
        ConstantKernel(1.0, (1e-2, 1e2)) * Matern(length_scale=length, length_scale_bounds=(0.05, 5.0), nu=2.5)
        + WhiteKernel(1e-2, (1e-6, 1.0))
    )
    if len(theta0):
        kernel, restarts = kernel.clone_with_theta(np.asarray(theta0, dtype=float)), 0
    gp = GaussianProcessRegressor(kernel, normalize_y=True, n_restarts_optimizer=restarts, random_state=seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gp.fit(X, y)
    return gp


def ucb_kappa(config: BoConfig, y: np.ndarray) -> float:
    """The UCB weight on standardized targets: kappa, or alpha / std(y) (see the module docstring)."""
    if config.kappa > 0:
        return config.kappa
    spread = float(np.std(y))
    return config.alpha / spread if spread > 0 else 1.0


def acquisition(gp, X: np.ndarray, y: np.ndarray, config: BoConfig) -> np.ndarray:
    """The acquisition values (n,) at candidate inputs X (n, dim), on standardized targets."""
    from scipy.stats import norm

    mu, sigma = gp.predict(X, return_std=True)
    scale = float(np.std(y)) or 1.0
    mu_z, sigma_z = (mu - np.mean(y)) / scale, sigma / scale
    if config.acquisition == "ucb":
        return mu_z + ucb_kappa(config, y) * sigma_z
    if config.acquisition == "ei":
        best = (np.max(y) - np.mean(y)) / scale
        improvement = mu_z - best - config.xi
        z = np.divide(improvement, sigma_z, out=np.zeros_like(improvement), where=sigma_z > 0)
        return improvement * norm.cdf(z) + sigma_z * norm.pdf(z)
    raise ValueError(f"acquisition must be 'ucb' or 'ei', got {config.acquisition!r}")


@dataclass(frozen=True)
class BoState:
    """The optimizer's state: observed candidate indices and costs, candidates found infeasible.

    Fields:
        observed: indices into the candidates of the views in the GP, in order.
        costs: their costs (same length).
        infeasible: indices found unreachable (known-constraint mode: never in the GP).
        design: the initial design's indices still to evaluate.
        evaluations: views evaluated (rendered, or fed to the GP as penalties in thesis mode).
        theta: the log-hyperparameters of the last GP fit (the next fit starts from them).
    """

    observed: tuple[int, ...] = ()
    costs: tuple[float, ...] = ()
    infeasible: frozenset[int] = frozenset()
    design: tuple[int, ...] = ()
    evaluations: int = 0
    theta: tuple[float, ...] = ()


def initial_state(candidates: Candidates, config: BoConfig, seed: int) -> BoState:
    """The state before the first view: the space-filling design drawn.

    With a forecast, the design is spread over the candidates forecast to see at least
    `design_forecast` of the best forecast (all of them when fewer than the design's size).
    """
    rng = np.random.default_rng(seed)
    exclude = ()
    if candidates.forecast is not None and config.design_forecast > 0:
        low = np.flatnonzero(candidates.forecast < config.design_forecast * np.max(candidates.forecast))
        if len(candidates.d) - len(low) >= config.initial_views:
            exclude = low
    Z = candidates.d if candidates.Z is None else candidates.Z
    return BoState(design=tuple(farthest_point_design(Z, config.initial_views, rng, exclude)))


def budget_spent(state: BoState, config: BoConfig) -> bool:
    return state.evaluations >= config.budget


@dataclass(frozen=True)
class Proposal:
    """The next view to evaluate: its candidate index, and the feasibility answer (any type)."""

    index: int
    feasibility: object
    state: BoState


class FeasibilityMemory:
    """Which candidates lie inside a region known to be unreachable (the walk's skip rule).

    Keeps, for every candidate, how many of its neighbours (within `skip_radius` spacings) were
    found feasible and infeasible; `start` sets the counts from a state, `feasible` and
    `infeasible` add one answer.

    Args:
        candidates: the candidate set.
        config: `skip_neighbours` and `skip_radius`.
    """

    def __init__(self, candidates: Candidates, config: BoConfig):
        from scipy.sparse import csr_matrix

        self.enabled = config.skip_neighbours > 0 and not config.thesis_mode
        self._minimum = config.skip_neighbours
        n = len(candidates.d)
        self._bad = np.zeros(n, dtype=np.int32)
        self._good = np.zeros(n, dtype=np.int32)
        self._rows = candidates.neighbours(config.skip_radius * candidates.spacing) if self.enabled else []
        if self.enabled:
            cols = np.concatenate(self._rows) if n else np.zeros(0, int)
            rows = np.repeat(np.arange(n), [len(r) for r in self._rows])
            self._adjacency = csr_matrix((np.ones(len(cols), np.int32), (rows, cols)), shape=(n, n))

    def start(self, feasible: set[int], infeasible: set[int]) -> None:
        """Counts the neighbours' answers of every candidate from scratch."""
        if not self.enabled:
            return
        n = len(self._bad)
        good, bad = np.zeros(n, np.int32), np.zeros(n, np.int32)
        good[list(feasible)] = 1
        bad[list(infeasible)] = 1
        self._good = self._adjacency @ good
        self._bad = self._adjacency @ bad

    def feasible(self, index: int) -> None:
        if self.enabled:
            self._good[self._rows[index]] += 1

    def infeasible(self, index: int) -> None:
        if self.enabled:
            self._bad[self._rows[index]] += 1

    def skip(self, index: int) -> bool:
        """Whether `index` lies inside a region of checked, all unreachable candidates."""
        return self.enabled and self._good[index] == 0 and self._bad[index] >= self._minimum


def propose_batch(
    state: BoState,
    candidates: Candidates,
    config: BoConfig,
    feasible: Callable[[int], tuple[bool, object]],
    seed: int,
    size: int,
    on_infeasible: Callable[[int, object], None] | None = None,
    memory: FeasibilityMemory | None = None,
    score_of: Callable[[np.ndarray], np.ndarray] | None = None,
) -> list[Proposal]:
    """Up to `size` views to evaluate together (kriging believer, see the module docstring).

    Each proposal's `state` is the state after choosing it (the design and the infeasible set
    updated); the last one's is the state to observe the batch into. Fewer than `size` when the
    candidates run out; none when BO stops early (`nothing_better_left`, with `score_of`, the
    scores of costs: `costs.score_of_cost`; None: no early stop).
    """
    proposals: list[Proposal] = []
    pending: list[int] = []
    fantasies: list[float] = []
    gp = None
    infeasible = set(state.infeasible)
    if memory is not None:
        memory.start(set(state.observed), infeasible)
    while len(proposals) < size:
        excluded = set(state.observed) | infeasible | set(pending)
        design = [i for i in state.design if i not in excluded]
        if design:
            order = design
        else:
            order, gp = _acquisition_order(state, candidates, config, seed, excluded, pending, fantasies, gp)
            if not pending and gp is not None and nothing_better_left(state, candidates, config, excluded, seed,
                                                                      score_of):
                _log.info("BO stops after %d views: the GP's upper bound (%.1f sigma) nowhere exceeds the best found",
                          state.evaluations, config.stop_sigmas)
                break
        chosen = None
        for index in order:
            if index in infeasible:
                continue
            if memory is not None and index not in design and memory.skip(index):
                continue
            ok, answer = feasible(index)
            if ok or config.thesis_mode:
                chosen = (index, answer)
                if memory is not None:
                    memory.feasible(index)
                break
            infeasible.add(index)
            if memory is not None:
                memory.infeasible(index)
            if on_infeasible is not None:
                on_infeasible(index, answer)
        if chosen is None:
            if not design:
                break
            continue  # the whole design was unreachable: on to the acquisition
        index, answer = chosen
        rest = tuple(i for i in state.design if i != index)
        theta = tuple(float(t) for t in gp.kernel_.theta) if gp is not None else state.theta
        state = replace(state, infeasible=frozenset(infeasible), design=rest, theta=theta)
        proposals.append(Proposal(index, answer, state))
        pending.append(index)
        fantasies.append(_believed_cost(gp, candidates, index, state))
    if proposals:  # infeasible candidates found after the last proposal belong to the state too
        last = proposals[-1]
        proposals[-1] = replace(last, state=replace(last.state, infeasible=frozenset(infeasible)))
    return proposals


def nothing_better_left(state: BoState, candidates: Candidates, config: BoConfig, excluded: set, seed: int,
                        score_of: Callable[[np.ndarray], np.ndarray] | None) -> bool:
    """The early stop: whether, after at least `stop_after` views, no candidate left (not
    observed, not known unreachable) has an upper bound above the best found.

    The bound is in score units: a GP fitted to the observed views' scores (`score_of` their costs;
    the cost's penalty below S_p spans tens of thousands where the scores that matter differ by
    hundredths, and a GP of the costs bounds nothing), its mean plus `stop_sigmas` of its latent
    standard deviation (the observation noise left out). The best found is the largest GP mean at
    the views observed (their noise averaged out). Never with `stop_sigmas` 0 or no `score_of`.

    Nor when the GP cannot tell: where its prior bound (`prior_bound`: the bound at a view far from
    every view seen) does not exceed the best either, a bound under the best says nothing of the
    views not seen. Scores are heavy-tailed (most views see too little of the part and score 0): a
    GP of 20 views with one good one fits short length scales and a prior about the zeros, and the
    one good view stands above every bound however little of the space was seen.
    """
    if score_of is None or config.stop_sigmas <= 0 or state.evaluations < config.stop_after:
        return False
    remaining = np.array([i for i in range(len(candidates.d)) if i not in excluded], dtype=int)
    if candidates.forecast is not None and config.design_forecast > 0:  # where the forecast allows a good view
        remaining = remaining[candidates.forecast[remaining] >= config.design_forecast * np.max(candidates.forecast)]
    if len(remaining) == 0:
        return True
    observed = list(state.observed)
    y = np.asarray(score_of(np.asarray(state.costs, dtype=float)), dtype=float)
    if np.ptp(y) <= 0:
        return False
    with threadpool_limits(limits=1, user_api="blas"):
        gp = fit_gp(candidates.X[observed], y, seed, 0)
        best = float(np.max(gp.predict(candidates.X[observed])))
        prior = prior_bound(gp, config.stop_sigmas)
        if best >= prior:  # the GP cannot tell
            _log.debug("no early stop after %d views: prior bound %.4f, best %.4f", state.evaluations, prior, best)
            return False
        mu, sd = gp.predict(candidates.X[remaining], return_std=True)
    bound = float(np.max(mu + config.stop_sigmas * latent_sd(gp, sd)))
    _log.debug("early stop after %d views: upper bound %.4f, prior bound %.4f, best %.4f", state.evaluations, bound,
               prior, best)
    return bound <= best


def prior_bound(gp, sigmas: float) -> float:
    """A `fit_gp` GP's upper bound far from its data, in the targets' units: the targets' mean plus
    `sigmas` of the latent prior standard deviation (the Matern term's amplitude)."""
    amplitude = float(gp.kernel_.k1.k1.constant_value)
    mean = float(np.atleast_1d(gp._y_train_mean)[0])
    return mean + sigmas * np.sqrt(amplitude) * float(np.atleast_1d(gp._y_train_std)[0])


def latent_sd(gp, sd: np.ndarray) -> np.ndarray:
    """The latent function's standard deviation from a `fit_gp` GP's predictive one (noise
    included): the WhiteKernel's variance, in the targets' units, taken off."""
    noise = float(gp.kernel_.k2.noise_level) * float(np.atleast_1d(gp._y_train_std)[0]) ** 2
    return np.sqrt(np.maximum(np.asarray(sd, dtype=float) ** 2 - noise, 0.0))


def _believed_cost(gp, candidates: Candidates, index: int, state: BoState) -> float:
    """The kriging believer's stand-in for a pending view: the GP mean, or the mean cost."""
    if gp is not None:
        return float(gp.predict(candidates.X[[index]])[0])
    return float(np.mean(state.costs)) if state.costs else 0.0


def observe(state: BoState, index: int, cost: float) -> BoState:
    """The state after the view `index` was evaluated with `cost` (enters the GP)."""
    return replace(
        state,
        observed=state.observed + (index,),
        costs=state.costs + (float(cost),),
        evaluations=state.evaluations + 1,
    )


def _acquisition_order(state: BoState, candidates: Candidates, config: BoConfig, seed: int, excluded: set,
                       pending=(), fantasies=(), gp=None):
    """Candidate indices not yet excluded, best acquisition value first (random if no data), and
    the GP fitted for them (None without data).

    `pending` views enter the GP with the costs `fantasies` (kriging believer); a given `gp`
    lends its fitted hyperparameters (no new hyperparameter fit).
    """
    remaining = np.array([i for i in range(len(candidates.d)) if i not in excluded], dtype=int)
    if len(remaining) == 0:
        return [], gp
    observed = list(state.observed) + list(pending)
    if len(observed) < 2:
        rng = np.random.default_rng([seed, len(observed), len(excluded)])
        return [int(i) for i in rng.permutation(remaining)], gp
    remaining = _trust_region(remaining, state, candidates, config, len(pending))
    X = candidates.X[observed]
    y = np.array(list(state.costs) + list(fantasies))
    # Tens of points: multithreaded BLAS only costs here (5x slower on a busy 2-core machine).
    with threadpool_limits(limits=1, user_api="blas"):
        if gp is None or not pending:
            gp = fit_gp(X, y, seed, config.gp_restarts, state.theta)
        else:
            gp = refit_gp(gp, X, y)
        values = acquisition(gp, candidates.X[remaining], y, config)
    return [int(i) for i in remaining[np.argsort(-values, kind="stable")]], gp


def _trust_region(remaining: np.ndarray, state: BoState, candidates: Candidates, config: BoConfig,
                  pending: int) -> np.ndarray:
    """The remaining candidates the acquisition may choose from: all of them, except in the last
    `local_iterations` iterations, where only those near the best views observed (all of them
    when none is left there)."""
    if config.local_iterations <= 0 or state.evaluations + pending < config.budget - config.local_iterations:
        return remaining
    best = [state.observed[i] for i in np.argsort(-np.asarray(state.costs), kind="stable")[:config.local_best]]
    Z = candidates.d if candidates.Z is None else candidates.Z
    distance = np.min(np.linalg.norm(Z[remaining][:, None, :] - Z[best][None, :, :], axis=2), axis=1)
    near = remaining[distance <= config.local_radius * candidates.spacing]
    return near if len(near) else remaining


def refit_gp(gp, X: np.ndarray, y: np.ndarray):
    """The GP conditioned on (X, y) with `gp`'s fitted hyperparameters kept (no optimizer)."""
    from sklearn.gaussian_process import GaussianProcessRegressor

    fixed = GaussianProcessRegressor(gp.kernel_, normalize_y=True, optimizer=None)
    return fixed.fit(X, y)
