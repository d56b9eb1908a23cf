"""Anomaly detection, gradient diagnostics and forecasting (chapter Sec. 7.4).

Once a MaxEnt model ``p(xi) ∝ exp(-cost(xi)/tau)`` is fitted, the chapter uses it in four ways,
all implemented here on tabular MDPs and grid worlds:

Anomaly scores
    :func:`anomaly_scores` (one score per demonstration, *higher = more normal*, the
    scikit-learn sign convention) with ``method="exact"``, the log-likelihood
    ``log p(xi) = -cost(xi)/tau - log Z(s_0)``, or ``method="min-cost"``, the chapter's "rough
    and ready approximation" ``-(cost(xi) - min_xi' cost(xi'))/tau`` that needs only the
    optimal (temperature-0) planner.  :func:`score_demonstrations` returns both and the
    pieces they are made of, :func:`step_surprise` the per-step surprise
    ``-log pi_t(a_t|s_t)``, :func:`fit_anomaly_detector` a threshold from a contamination
    quantile (``decision = score - offset``), and :func:`anomaly_roc_auc` the ROC AUC
    (Mann-Whitney) of a score against known labels.
Per-axis "k sigma" tests
    :func:`axis_deviations`: for each demonstration step, how many standard deviations the
    move taken is from the model's expected move along each grid axis, the tabular analogue
    of the chapter's Laplace-approximation test ("3 sigma away in negative longitudinal
    control").
Gradient diagnostics
    :func:`gradient_diagnostics`: per feature, the distribution over demonstrations of
    ``phi(demo) - phi(sample)``, the unbiased gradient estimate of Eq. (7.2.8), which averages
    to 0 for a well-fitted model; features with a significant gap (mean over its standard
    error) signal under-fitting.
Forecasting
    :func:`forecast_goals` (the posterior over goals given a partial trajectory, destination
    prediction after Ziebart et al. 2008) and :func:`forecast_visitation` (the same posterior
    and the predicted future visitation conditioned on the prefix).

Which way the approximation errs: for deterministic dynamics the min-cost score is an
**upper bound** of the log-likelihood (it errs towards "normal") by ``log Z(s_0) + min
cost/tau >= 0``, a constant per start state, so from one start both rank demonstrations
alike.  With stochastic dynamics no per-path bound holds (a path with lucky transitions can
cost less than the optimal *expected* cost), but averaged over the model's own paths it
still over-estimates the policy part of the log-likelihood, by ``(V*_0 - V_0)/tau >= 0``.

Every function here solves the finite-horizon problem (``horizon`` actions, discount 1) of
CONVENTIONS.md; the scores and forecasts need ``temperature > 0``.  Loops run over time and,
where unavoidable (validation, sampling per start state), over demonstrations; never over
states.  The scores keep only the rows of ``Q_t`` and ``pi_t`` the demonstrations read, so
their memory does not grow with the horizon; with ``backend="numba"`` (and by default on
large problems) their backward pass runs on the compiled kernels of
:func:`~maxent_grid.expected_visitation`, and so do the diagnostics' count moments (at
512 x 512 with horizon 1024: scores in 4.6 s against 28 s, diagnostics in 26 s against
144 s; ``benchmarks/scoring.py``).

References
----------
B. D. Ziebart, A. L. Maas, A. K. Dey, J. A. Bagnell. Navigate like a cabbie: probabilistic
reasoning from observed context-aware behavior. UbiComp 2008.

B. D. Ziebart, J. A. Bagnell, A. K. Dey. Modeling interaction via the principle of maximum
causal entropy. ICML 2010.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import (
    SUM_TOLERANCE,
    FrozenArrays,
    as_float_array,
    check_cost,
    check_features,
    check_flag,
    check_horizon,
    check_horizon_size,
    check_memory,
    check_no_nan,
    check_rng,
    check_scalar,
    check_temperature,
    check_terminal_cost,
    readonly,
    scalar_of,
)
from .dp import (
    SoftSolution,
    _backup,
    _backup_rows,
    _check_mdp,
    _compiled_backend,
    _operators,
    soft_value_iteration,
)
from .grid import GridWorld
from .irl._checks import power_of_two_scale, scaled_std
from .mdp import TabularMDP
from .sampling import (
    SAMPLE_SOLUTION_BUDGET,
    paths_bytes,
    sample_from_cost,
    sample_trajectories,
    solution_bytes,
)
from .softmin import _log_policy_entries, _softmin_rows
from .trajectories import (
    Trajectory,
    _as_trajectory_list,
    check_trajectory,
    feature_counts,
)

__all__ = [
    "METHODS",
    "AnomalyScores",
    "AnomalyDetector",
    "AxisDeviations",
    "GradientDiagnostics",
    "GoalForecast",
    "score_demonstrations",
    "anomaly_scores",
    "step_surprise",
    "fit_anomaly_detector",
    "contamination_offset",
    "anomaly_roc_auc",
    "axis_deviations",
    "gradient_diagnostics",
    "forecast_goals",
    "forecast_visitation",
]

#: The scoring methods of :func:`anomaly_scores`.
METHODS = ("exact", "min-cost")
#: Move conventions of :func:`axis_deviations`.
MOVES = ("realised", "intended")

MSG_METHOD = "method == {method!r}, must be 'exact' or 'min-cost'."
MSG_TEMPERATURE_ZERO = (
    "temperature == 0 has no likelihood (log Z diverges and every sub-optimal path has "
    "probability 0); anomaly scores and forecasts need temperature > 0."
)
MSG_INCOMPLETE = (
    "{name} has {length} steps and ends in non-terminal state {state}; with horizon == "
    "{horizon} every demonstration must have {horizon} steps or end in a terminal state."
)
MSG_CONTAMINATION = "contamination == {value!r}, must lie in (0, 0.5]."
MSG_LABELS = "is_anomaly must be a boolean mask (or 0/1 values), got {value!r}."
MSG_AUC_CLASSES = (
    "is_anomaly must contain both classes (some True and some False), got {n_anomalies} "
    "anomalies out of {n}."
)
MSG_MOVES = "moves == {moves!r}, must be 'realised' or 'intended'."
MSG_TOO_FEW = "demonstrations has {n} trajectory; gradient diagnostics need at least 2."
MSG_ZERO_POSTERIOR = (
    "prefix has probability 0 under every candidate goal (no goal with non-zero prior can be "
    "reached from the prefix's last state {state} within the remaining {remaining} steps, or "
    "the prefix passes through every goal); add goals, raise the horizon, or give a finite "
    "miss_cost (needed with stochastic dynamics, where a slip can always miss the deadline)."
)

#: Standard deviations at or below this are treated as zero in :func:`axis_deviations`.
ZERO_STD = 1e-12


# =============================================================================== helpers
def _check_positive_temperature(temperature: Any) -> float:
    tau = check_temperature(temperature)
    if tau == 0.0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    return tau


def _check_method(method: Any) -> str:
    if method not in METHODS:
        raise ValueError(MSG_METHOD.format(method=method))
    return method


def _demonstration_list(demonstrations: Any, name: str = "demonstrations") -> list[Trajectory]:
    items, _ = _as_trajectory_list(getattr(demonstrations, "trajectories", demonstrations), name)
    return items


@dataclass(frozen=True)
class _Steps:
    """All steps of a list of trajectories, concatenated (``M`` steps in total)."""

    lengths: np.ndarray  # (N,)
    index: np.ndarray  # (M,) which trajectory
    time: np.ndarray  # (M,) t
    states: np.ndarray  # (M,) s_t
    actions: np.ndarray  # (M,) a_t
    next_states: np.ndarray  # (M,) s_{t+1}
    first: np.ndarray  # (N,) s_0
    last: np.ndarray  # (N,) s_L

    @property
    def n(self) -> int:
        return int(self.lengths.size)


def _steps(
    mdp: TabularMDP,
    items: list[Trajectory],
    horizon: int,
    *,
    name: str = "demonstrations",
    complete: bool = False,
    single: bool = False,
) -> _Steps:
    """Validate every trajectory against ``mdp`` and ``horizon`` and concatenate the steps."""
    for i, xi in enumerate(items):
        label = name if single else f"{name}[{i}]"
        check_trajectory(mdp, xi, horizon=horizon, name=label)
        if complete and len(xi) < horizon and not mdp.terminal[xi.states[-1]]:
            raise ValueError(
                MSG_INCOMPLETE.format(
                    name=label, length=len(xi), state=int(xi.states[-1]), horizon=horizon
                )
            )
    lengths = np.array([len(xi) for xi in items], dtype=np.int64)

    def cat(parts: list[np.ndarray]) -> np.ndarray:
        return np.concatenate(parts).astype(np.int64) if parts else np.zeros(0, np.int64)

    return _Steps(
        lengths=lengths,
        index=np.repeat(np.arange(len(items)), lengths),
        time=cat([np.arange(len(xi)) for xi in items]),
        states=cat([xi.states[:-1] for xi in items]),
        actions=cat([xi.actions for xi in items]),
        next_states=cat([xi.states[1:] for xi in items]),
        first=np.array([xi.states[0] for xi in items], dtype=np.int64),
        last=np.array([xi.states[-1] for xi in items], dtype=np.int64),
    )


def _log_policy(solution: SoftSolution, steps: _Steps) -> np.ndarray:
    """``log pi_t(a_t|s_t)`` of every step, in log space from ``Q``
    (:func:`~maxent_grid.softmin._log_policy_entries`): finite where the policy underflows
    to 0; ``-inf`` only for forbidden actions (``Q = inf``)."""
    t, s, a = steps.time, steps.states, steps.actions
    return _log_policy_entries(solution.q_values[t, s], a, solution.temperature)


def _log_dynamics(mdp: TabularMDP, steps: _Steps) -> np.ndarray:
    """``log P(s_{t+1}|s_t, a_t)`` of every step (0 for deterministic dynamics)."""
    s, a = steps.states, steps.actions
    match = mdp.successors[s, a] == steps.next_states[:, None]
    prob = (mdp.probabilities[s, a] * match).sum(axis=1)
    with np.errstate(divide="ignore"):
        return np.log(prob)


def _per_trajectory(values: np.ndarray, steps: _Steps) -> np.ndarray:
    """Sum per-step ``values`` into one number per trajectory (``-inf`` propagates)."""
    out = np.zeros(steps.n)
    np.add.at(out, steps.index, values)
    return out


def _exact(mdp, solution, steps, include_dynamics: bool) -> np.ndarray:
    """Exact ``log p(xi)``; ``-inf`` for a path that ends where ``V_L = +inf`` (no allowed
    completion, or a forbidden terminal state).  For a path with steps the policy already
    gives such an ending probability 0 (an action that risks it has ``Q = +inf``); for a
    path of no steps this rule is the only factor (the empty product would score 0)."""
    per_step = _log_policy(solution, steps)
    if include_dynamics:
        per_step = per_step + _log_dynamics(mdp, steps)
    scores = _per_trajectory(per_step, steps)
    scores[np.isposinf(solution.values[steps.lengths, steps.last])] = -np.inf
    return scores


def _running_costs(cost: np.ndarray, steps: _Steps) -> np.ndarray:
    return _per_trajectory(cost[steps.states, steps.actions], steps)


def _min_cost(planner: SoftSolution, cost: np.ndarray, steps: _Steps, tau: float) -> np.ndarray:
    """``-(sum_t c(s_t, a_t) + V*_L(s_L) - V*_0(s_0)) / tau`` with the hard-min values ``V*``.

    For a complete path ``V*_L(s_L) = c_T(s_L)``, so this is ``-(cost(xi) - min cost)/tau``.
    ``-inf`` where the path's cost or the min cost ``V*_0(s_0)`` is infinite: a start from
    which every policy may end in a forbidden state (stochastic dynamics, a ``+inf``
    terminal cost) has infinite soft value too, so the exact score is ``-inf`` there, and a
    lucky finite-cost path must not score ``+inf``, "most normal".
    """
    total = _running_costs(cost, steps) + planner.values[steps.lengths, steps.last]
    best = planner.values[0, steps.first]
    out = np.full(steps.n, -np.inf)
    ok = np.isfinite(total) & np.isfinite(best)
    out[ok] = (best[ok] - total[ok]) / tau
    return out


def _score(
    mdp: TabularMDP,
    solution: SoftSolution,
    cost: np.ndarray,
    steps: _Steps,
    method: str,
    tau: float,
    include_dynamics: bool,
    per_step: bool,
) -> np.ndarray:
    """Scores with a precomputed solution (soft for "exact", hard-min for "min-cost")."""
    if method == "exact":
        scores = _exact(mdp, solution, steps, include_dynamics)
    else:
        scores = _min_cost(solution, cost, steps, tau)
    if per_step:
        scores = scores / np.maximum(steps.lengths, 1)
    return scores


class _AtSteps:
    """Rows of a ``(H + 1, S, ...)`` array kept only at the ``(t, s)`` pairs a score reads;
    indexed like the full array, ``rows[t, s]`` with index arrays ``t`` and ``s``."""

    def __init__(self, keys: np.ndarray, rows: np.ndarray, n_states: int) -> None:
        self.keys, self.rows, self.n_states = keys, rows, n_states

    def __getitem__(self, index: tuple) -> np.ndarray:
        t, s = (np.asarray(i, dtype=np.int64) for i in index)
        key = t * self.n_states + s
        position = np.minimum(np.searchsorted(self.keys, key), self.keys.size - 1)
        if not np.array_equal(self.keys[position], key):  # only the pairs kept can be read
            raise KeyError("a (t, s) pair that the scored steps do not read")
        return self.rows[position]


@dataclass(frozen=True, eq=False)
class _StepSolution:
    """The parts of a :class:`SoftSolution` the scores read, at the demonstrations' own
    ``(t, s)`` only: one backward pass in ``O(S A)`` memory instead of ``(H, S, A)`` arrays
    (20 GB on the 512 x 512 built-in map)."""

    values: _AtSteps
    q_values: _AtSteps
    policy: _AtSteps
    temperature: float

    @property
    def log_partition(self) -> _StartValues:
        return _StartValues(self.values, self.temperature)


@dataclass(frozen=True, eq=False)
class _StartValues:
    values: _AtSteps
    temperature: float

    def __getitem__(self, states: Any) -> np.ndarray:
        s = np.asarray(states, dtype=np.int64)
        return -self.values[np.zeros_like(s), s] / self.temperature


def _keys(t: np.ndarray, s: np.ndarray, n_states: int) -> np.ndarray:
    return np.unique(np.asarray(t, dtype=np.int64) * n_states + np.asarray(s, dtype=np.int64))


def _solve(
    mdp, cost, horizon, tau, terminal_cost, steps: _Steps | None = None, compiled: bool = False
):
    """The soft (``tau > 0``) or hard-min (``tau = 0``) solution: in full, or with
    ``steps`` only where those steps read it (their ``Q_t`` and ``pi_t`` rows, ``V`` at
    their ends and starts): the same numbers, from the same backups.  With ``compiled``
    (and ``steps``), each ``V_t`` comes from the compiled kernels
    (:func:`maxent_grid._kernels.backward_values`, equal to the numpy backups' to
    rounding) and the rows read from ``V_{t+1}`` by the numpy backup's arithmetic."""
    if steps is None:
        return soft_value_iteration(
            mdp, cost, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
        )
    n_states = mdp.n_states
    at_q = _keys(steps.time, steps.states, n_states)
    at_v = np.union1d(
        _keys(steps.lengths, steps.last, n_states),
        _keys(np.zeros_like(steps.first), steps.first, n_states),
    )
    q_rows = np.empty((at_q.size, mdp.n_actions))
    p_rows = np.empty((at_q.size, mdp.n_actions))
    v_rows = np.empty(at_v.size)
    matrix, _, terminal_index = _operators(mdp)

    def keep(t: int, values: np.ndarray, q: np.ndarray | None, pi: np.ndarray | None) -> None:
        lo, hi = np.searchsorted(at_v, [t * n_states, (t + 1) * n_states])
        v_rows[lo:hi] = values[at_v[lo:hi] - t * n_states]
        if q is not None:
            lo, hi = np.searchsorted(at_q, [t * n_states, (t + 1) * n_states])
            q_rows[lo:hi] = q[at_q[lo:hi] - t * n_states]
            p_rows[lo:hi] = pi[at_q[lo:hi] - t * n_states]

    values = np.array(terminal_cost, dtype=np.float64)
    keep(horizon, values, None, None)
    if compiled:
        from . import _kernels

        for t, values_t in _kernels.backward_values(mdp, cost, terminal_cost, horizon, tau, 1.0):
            lo, hi = np.searchsorted(at_q, [t * n_states, (t + 1) * n_states])
            if hi > lo:
                _, q_rows[lo:hi], p_rows[lo:hi] = _backup_rows(
                    matrix, cost, values, tau, 1.0, mdp.terminal, terminal_cost,
                    at_q[lo:hi] - t * n_states,
                )  # fmt: skip
            keep(t, values_t, None, None)
            values = values_t
    else:
        for t in range(horizon - 1, -1, -1):
            values, q, pi = _backup(matrix, cost, values, tau, 1.0, terminal_index, terminal_cost)
            keep(t, values, q, pi)
    return _StepSolution(
        values=_AtSteps(at_v, v_rows, n_states),
        q_values=_AtSteps(at_q, q_rows, n_states),
        policy=_AtSteps(at_q, p_rows, n_states),
        temperature=tau,
    )


# ================================================================================ scores
@dataclass(frozen=True, eq=False)
class AnomalyScores(FrozenArrays):
    """The result of :func:`score_demonstrations`: exact and approximate scores, and parts.

    All arrays have one entry per demonstration, shape ``(N,)``.  Higher scores are more
    normal.

    Attributes
    ----------
    log_likelihood : ndarray
        The exact score ``log p(xi | s_0)`` (``-cost(xi)/tau - log Z(s_0)`` for deterministic
        dynamics; the causal likelihood for stochastic ones).  See :func:`anomaly_scores`.
    min_cost_score : ndarray
        The chapter's approximation ``-(cost(xi) - min cost from s_0) / tau``.
    lengths : ndarray of int
        Number of actions ``L`` of each demonstration.
    complete : ndarray of bool
        Whether the demonstration has ``horizon`` steps or ends in a terminal state (a
        complete sample of the model).  Incomplete ones are scored as prefixes.
    costs : ndarray
        ``sum_t c(s_t, a_t)``, plus the terminal cost ``c_T(s_L)`` for complete paths.
    min_costs : ndarray
        The hard-min value ``V*_0(s_0)`` of the start: ``min_xi' cost(xi')`` over paths from
        the same start for deterministic dynamics; for stochastic ones the optimal
        *expected* cost, which a path with lucky transitions can undercut.
    log_partition : ndarray
        ``log Z(s_0) = -V_0(s_0) / tau``.
    temperature : float
    horizon : int
    include_dynamics : bool
        Whether ``log_likelihood`` includes ``log P(s_{t+1}|s_t, a_t)``.
    """

    log_likelihood: np.ndarray
    min_cost_score: np.ndarray
    lengths: np.ndarray
    complete: np.ndarray
    costs: np.ndarray
    min_costs: np.ndarray
    log_partition: np.ndarray
    temperature: float
    horizon: int
    include_dynamics: bool = True

    @property
    def log_likelihood_per_step(self) -> np.ndarray:
        """``log_likelihood / max(L, 1)``: the score normalised per step."""
        return readonly(self.log_likelihood / np.maximum(self.lengths, 1))

    @property
    def min_cost_score_per_step(self) -> np.ndarray:
        """``min_cost_score / max(L, 1)``."""
        return readonly(self.min_cost_score / np.maximum(self.lengths, 1))

    @property
    def approximation_error(self) -> np.ndarray:
        """``min_cost_score - log_likelihood``.

        For deterministic dynamics and complete paths it is ``log Z(s_0) + min cost / tau >=
        0`` (the log of the "effective number" of near-optimal paths): the approximation is
        an upper bound that errs towards "normal".  ``inf - inf`` (a path of probability 0)
        gives 0.
        """
        same = self.min_cost_score == self.log_likelihood
        with np.errstate(invalid="ignore"):
            gap = np.where(same, 0.0, self.min_cost_score - self.log_likelihood)
        return readonly(gap)


def score_demonstrations(
    mdp: TabularMDP,
    cost: Any,
    demonstrations: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    terminal_cost: Any = None,
    include_dynamics: bool = True,
    backend: str = "auto",
) -> AnomalyScores:
    """Exact and approximate anomaly scores of each demonstration, with their parts.

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,) or (n_states, n_actions)
        The (fitted) cost ``c(s, a)``.
    demonstrations : Trajectory, sequence of Trajectory, or DemonstrationSet
        Each with at most ``horizon`` steps.  One that stops early in a non-terminal state is
        scored as a prefix (its marginal probability, and for the approximation
        ``-(cost so far + V*_L(s_L) - V*_0(s_0))/tau``).
    horizon : int
        Number of actions ``H >= 1`` of the model.
    temperature : float, default 1.0
        ``tau > 0``.
    terminal_cost : array_like, shape (n_states,), optional
        ``c_T`` (default 0).
    include_dynamics : bool, default True
        Add ``log P(s_{t+1}|s_t, a_t)`` to the exact score (no effect for deterministic
        dynamics); ``False`` gives the policy part ``sum_t log pi_t(a_t|s_t)`` only.
    backend : {"auto", "numpy", "numba"}, default "auto"
        Where the backward pass runs, as in :func:`~maxent_grid.expected_visitation`
        (``"numba"``: the compiled kernels, several times faster on large grids, equal to
        ``"numpy"`` to rounding).

    Returns
    -------
    AnomalyScores
        ``log_likelihood``, ``min_cost_score``, their per-step versions, and the costs,
        optimal costs and log partition functions they are made of.

    Notes
    -----
    Chapter Sec. 7.4: ``log p(xi) = -cost(xi) - log sum_xi' exp(-cost(xi'))`` and the
    approximation ``log p(xi) ≈ -cost(xi) + min_xi' cost(xi')``, here at temperature ``tau``
    (the chapter's formulas are ``tau = 1``).  For deterministic dynamics
    ``log Z(s_0) >= -min cost / tau`` (the sum contains the best path), so the approximation
    is an **upper bound** of the exact log-likelihood, tight when one path dominates.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import score_demonstrations
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> cost = grid.cost({"water": 5.0, "step_length": 1.0})
    >>> straight = mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2])   # right, right, down, down
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])        # through the water
    >>> result = score_demonstrations(grid.mdp, cost, [straight, wet], horizon=4)
    >>> result.min_cost_score.tolist()
    [0.0, -5.0]
    >>> bool((result.approximation_error >= 0).all())
    True
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    tau = _check_positive_temperature(temperature)
    include_dynamics = check_flag(include_dynamics, "include_dynamics")
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    compiled = _compiled_backend(mdp, horizon, backend, "score_demonstrations")
    steps = _steps(mdp, _demonstration_list(demonstrations), horizon)
    soft = _solve(mdp, cost_arr, horizon, tau, c_term, steps, compiled)
    hard = _solve(mdp, cost_arr, horizon, 0.0, c_term, steps, compiled)
    complete = (steps.lengths == horizon) | mdp.terminal[steps.last]
    costs = _running_costs(cost_arr, steps) + np.where(complete, c_term[steps.last], 0.0)
    return AnomalyScores(
        log_likelihood=readonly(_exact(mdp, soft, steps, include_dynamics)),
        min_cost_score=readonly(_min_cost(hard, cost_arr, steps, tau)),
        lengths=readonly(steps.lengths),
        complete=readonly(complete),
        costs=readonly(costs),
        min_costs=readonly(np.array(hard.values[0, steps.first])),
        log_partition=readonly(np.array(soft.log_partition[steps.first])),
        temperature=tau,
        horizon=horizon,
        include_dynamics=include_dynamics,
    )


def anomaly_scores(
    mdp: TabularMDP,
    cost: Any,
    demonstrations: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    method: str = "exact",
    per_step: bool = False,
    terminal_cost: Any = None,
    include_dynamics: bool = True,
    backend: str = "auto",
) -> np.ndarray:
    """One anomaly score per demonstration; higher is more normal (scikit-learn's sign).

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,) or (n_states, n_actions)
    demonstrations : Trajectory, sequence of Trajectory, or DemonstrationSet
        At most ``horizon`` steps each; see :func:`score_demonstrations` for prefixes.
    horizon : int
    temperature : float, default 1.0
        ``tau > 0``.
    method : {"exact", "min-cost"}, default "exact"
        ``"exact"``: the log-likelihood ``log p(xi | s_0)``, equal to
        :func:`~maxent_grid.trajectory_log_likelihood` under the soft solution;
        ``-cost(xi)/tau - log Z(s_0)`` for deterministic dynamics, the causal likelihood
        ``sum_t log pi_t(a_t|s_t) + log P(s_{t+1}|s_t, a_t)`` for stochastic ones.
        ``"min-cost"``: the chapter's approximation ``-(cost(xi) - min cost)/tau``, which
        needs only the optimal planner (``temperature=0`` value iteration).  The "min cost"
        is the hard-min value ``V*_0(s_0)``: the cheapest path for deterministic dynamics,
        the optimal expected cost for stochastic ones.
    per_step : bool, default False
        Divide each score by the number of steps ``max(L, 1)`` (compares paths of different
        lengths).
    terminal_cost : array_like, shape (n_states,), optional
    include_dynamics : bool, default True
        Exact method only: include the transition log-probabilities.
    backend : {"auto", "numpy", "numba"}, default "auto"
        Where the backward pass runs, as in :func:`~maxent_grid.expected_visitation`
        (``"numba"``: the compiled kernels, several times faster on large grids, equal to
        ``"numpy"`` to rounding).

    Returns
    -------
    ndarray, shape (n_demonstrations,)
        ``-inf`` for a path of probability 0 (e.g. an action of infinite cost).

    Notes
    -----
    Chapter Sec. 7.4: "Demonstrations that have highly negative log-probabilities should be
    considered as outliers."  The approximation at temperature ``tau`` is scaled by
    ``1/tau`` to be comparable with the log-likelihood (for ``tau = 1`` it is the chapter's
    ``-cost(xi) + min cost``).  For deterministic dynamics it is an upper bound of the exact
    score (it errs towards "normal" by ``log Z(s_0) + min cost/tau``, a quantity that
    depends only on the start state, so with a single start state both methods rank
    demonstrations identically).  With stochastic dynamics there is no per-path bound in
    either direction (on average over the model's paths it over-estimates the policy part
    by ``(V*_0 - V_0)/tau``), and the exact score also charges the dynamics' own
    log-probabilities (``include_dynamics``).  Computed
    in log space (``(V_t - Q_t)/tau`` per step), finite even where ``pi_t`` underflows.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> cost = grid.cost({"water": 5.0, "step_length": 1.0})
    >>> straight = mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2])
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> from maxent_grid.anomaly import anomaly_scores   # also mg.anomaly_scores
    >>> scores = anomaly_scores(grid.mdp, cost, [straight, wet], horizon=4)
    >>> bool(scores[0] > scores[1])
    True
    >>> anomaly_scores(grid.mdp, cost, [straight, wet], horizon=4, method="min-cost")
    array([ 0., -5.])
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    tau = _check_positive_temperature(temperature)
    method = _check_method(method)
    per_step = check_flag(per_step, "per_step")
    include_dynamics = check_flag(include_dynamics, "include_dynamics")
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    compiled = _compiled_backend(mdp, horizon, backend, "anomaly_scores")
    steps = _steps(mdp, _demonstration_list(demonstrations), horizon)
    # the min-cost method needs only the optimal (temperature-0) planner
    solve_tau = tau if method == "exact" else 0.0
    solution = _solve(mdp, cost_arr, horizon, solve_tau, c_term, steps, compiled)
    return _score(mdp, solution, cost_arr, steps, method, tau, include_dynamics, per_step)


def step_surprise(
    mdp: TabularMDP,
    cost: Any,
    trajectory: Trajectory,
    *,
    horizon: int,
    temperature: float = 1.0,
    terminal_cost: Any = None,
    backend: str = "auto",
) -> np.ndarray:
    """Per-step surprise ``-log pi_t(a_t | s_t)`` of one trajectory.

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,) or (n_states, n_actions)
    trajectory : Trajectory
        At most ``horizon`` steps.
    horizon : int
    temperature : float, default 1.0
        ``tau > 0``.
    terminal_cost : array_like, shape (n_states,), optional
    backend : {"auto", "numpy", "numba"}, default "auto"
        Where the backward pass runs, as in :func:`~maxent_grid.expected_visitation`
        (``"numba"``: the compiled kernels, several times faster on large grids, equal to
        ``"numpy"`` to rounding).

    Returns
    -------
    ndarray, shape (len(trajectory),)
        Non-negative; ``inf`` for a forbidden action.  Its sum is minus the policy part of
        the exact score (:func:`anomaly_scores` with ``include_dynamics=False``), which for
        deterministic dynamics is the whole score.

    Notes
    -----
    ``-log pi_t(a|s) = (Q_t(s, a) - V_t(s)) / tau``: how much more the move taken costs,
    in units of temperature, than the soft optimum at that step (chapter Sec. 7.4,
    "identify important actions").

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import step_surprise
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> cost = grid.cost({"water": 5.0, "step_length": 1.0})
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> surprise = step_surprise(grid.mdp, cost, wet, horizon=4)
    >>> int(surprise.argmax())                  # stepping into the water
    1
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    tau = _check_positive_temperature(temperature)
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}.")
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    compiled = _compiled_backend(mdp, horizon, backend, "step_surprise")
    steps = _steps(mdp, [trajectory], horizon, name="trajectory", single=True)
    solution = _solve(mdp, cost_arr, horizon, tau, c_term, steps, compiled)
    return 0.0 - _log_policy(solution, steps)  # no -0.0


# ============================================================================= detection
def _check_contamination(contamination: Any) -> float:
    value = check_scalar(contamination, "contamination")
    if not 0.0 < value <= 0.5:
        raise ValueError(MSG_CONTAMINATION.format(value=contamination))
    return float(value)


def _reject_booleans(values: Any, name: str) -> None:
    """Raise ``TypeError`` for booleans where numbers are expected (``True`` is no score 1)."""
    if isinstance(values, np.ndarray):
        boolean = values.dtype == bool
    elif isinstance(values, list | tuple):
        boolean = any(isinstance(v, bool | np.bool_) for v in values)
    else:
        boolean = isinstance(values, bool | np.bool_)
    if boolean:
        raise TypeError(f"{name} must hold numbers, got booleans.")


def _check_labels(is_anomaly: Any, shape: tuple[int, ...]) -> np.ndarray:
    """``is_anomaly`` as a boolean array of ``shape``: booleans, or the numbers 0 and 1.

    Truthiness is not a label: ``"no"``, ``2`` and ``nan`` are refused, not read as True.
    Shared by :func:`anomaly_roc_auc` and :func:`~maxent_grid.plot_anomaly.plot_anomaly_scores`.
    """
    labels = np.asarray(is_anomaly)
    if labels.shape != shape:
        raise ValueError(
            f"is_anomaly has shape {labels.shape}, expected {shape} (one label per score)."
        )
    if labels.dtype == bool:
        return labels
    if labels.dtype.kind in "iuf":  # 0/1 numbers (NaN is neither)
        bad = ~np.isin(labels, (0, 1))
        if bad.any():
            raise ValueError(MSG_LABELS.format(value=labels[bad][0].item()))
        return labels != 0
    flat = labels.ravel().tolist()  # strings, objects: each must be a bool or 0/1
    for value in flat:
        is_bool = isinstance(value, bool | np.bool_)
        if not is_bool and not (isinstance(value, numbers.Real) and value in (0, 1)):
            raise ValueError(MSG_LABELS.format(value=value))
    return np.array([bool(v) for v in flat], dtype=bool).reshape(shape)


def _check_scores(scores: Any, name: str = "scores") -> np.ndarray:
    _reject_booleans(scores, name)
    array = as_float_array(scores, name)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name} has shape {array.shape}, expected a non-empty 1-D array.")
    check_no_nan(array, name)
    if np.isposinf(array).any():
        raise ValueError(f"{name} contains +inf; log-likelihood scores are <= 0 or -inf.")
    return array


def contamination_offset(scores: Any, contamination: float = 0.1) -> float:
    """The score threshold below which a fraction ``contamination`` of ``scores`` lies.

    Parameters
    ----------
    scores : array_like, shape (n,)
        Scores with higher = more normal (e.g. :func:`anomaly_scores`); ``-inf`` allowed.
    contamination : float in (0, 0.5], default 0.1
        Expected fraction of anomalies.

    Returns
    -------
    float
        ``np.percentile(scores, 100 * contamination)`` (linear interpolation, falling back to
        the lower neighbour next to ``-inf``), scikit-learn's ``offset_``.

    Examples
    --------
    >>> from maxent_grid.anomaly import contamination_offset
    >>> contamination_offset([-9.0, -3.0, -2.0, -1.0, -1.0], contamination=0.25)
    -3.0
    """
    array = _check_scores(scores)
    q = _check_contamination(contamination)
    with np.errstate(invalid="ignore"):
        offset = float(np.quantile(array, q))
    if math.isnan(offset):
        offset = float(np.quantile(array, q, method="lower"))
    return offset


@dataclass(frozen=True, eq=False)
class AnomalyDetector(FrozenArrays):
    """A fitted anomaly threshold with scikit-learn's conventions (:func:`fit_anomaly_detector`).

    Attributes
    ----------
    mdp : TabularMDP
    cost : ndarray, shape (n_states, n_actions)
    terminal_cost : ndarray, shape (n_states,)
    horizon : int
    temperature : float
    method : {"exact", "min-cost"}
    per_step : bool
    include_dynamics : bool
    contamination : float
    offset : float
        ``decision_function = score_samples - offset``.
    training_scores : ndarray, shape (n_demonstrations,)
        Scores of the demonstrations the threshold was fitted on.
    solution : SoftSolution
        The soft solution (exact method) or the hard-min planner (min-cost method) used to
        score, computed once.
    """

    mdp: TabularMDP
    cost: np.ndarray
    terminal_cost: np.ndarray
    horizon: int
    temperature: float
    method: str
    per_step: bool
    include_dynamics: bool
    contamination: float
    offset: float
    training_scores: np.ndarray
    solution: SoftSolution

    def score_samples(self, demonstrations: Any) -> np.ndarray:
        """Scores of ``demonstrations`` (higher = more normal), shape ``(N,)``."""
        return _detector_scores(self, demonstrations)

    def decision_function(self, demonstrations: Any) -> np.ndarray:
        """``score_samples - offset``: negative for anomalies, shape ``(N,)``.

        A score within the rounding of its sum from the offset (``4 (horizon + 1)`` units
        of float64 epsilon of ``max(1, |offset|)``: a score adds up to ``horizon`` per-step
        terms of one sign) gives exactly 0, on the threshold.  Paths of equal likelihood,
        such as equally long shortest paths under deterministic dynamics, differ only by
        that rounding, so ``predict`` does not split them.
        """
        return _decision(self.score_samples(demonstrations), self.offset, self.horizon)

    def predict(self, demonstrations: Any) -> np.ndarray:
        """``+1`` for inliers (``decision >= 0``) and ``-1`` for anomalies, shape ``(N,)``."""
        return np.where(self.decision_function(demonstrations) >= 0, 1, -1)


def _decision(scores: np.ndarray, offset: float, horizon: int) -> np.ndarray:
    """``scores - offset``, 0 within the rounding tolerance of :meth:`decision_function`."""
    tol = 0.0
    if math.isfinite(offset):
        tol = 4.0 * (horizon + 1) * np.finfo(np.float64).eps * max(1.0, abs(offset))
    with np.errstate(invalid="ignore"):
        difference = scores - offset
        return np.where((scores == offset) | (np.abs(difference) <= tol), 0.0, difference)


def _detector_scores(detector: AnomalyDetector, demonstrations: Any) -> np.ndarray:
    steps = _steps(detector.mdp, _demonstration_list(demonstrations), detector.horizon)
    return _score(
        detector.mdp,
        detector.solution,
        detector.cost,
        steps,
        detector.method,
        detector.temperature,
        detector.include_dynamics,
        detector.per_step,
    )


def fit_anomaly_detector(
    mdp: TabularMDP,
    cost: Any,
    demonstrations: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    method: str = "exact",
    per_step: bool = False,
    contamination: float = 0.1,
    terminal_cost: Any = None,
    include_dynamics: bool = True,
) -> AnomalyDetector:
    """Fit an anomaly threshold: the ``contamination`` quantile of the training scores.

    Parameters
    ----------
    mdp, cost, demonstrations, horizon, temperature, method, per_step, terminal_cost,
    include_dynamics
        As in :func:`anomaly_scores`; ``demonstrations`` are the training set.
    contamination : float in (0, 0.5], default 0.1
        Expected fraction of anomalies in the training set.

    Returns
    -------
    AnomalyDetector
        With ``score_samples``, ``decision_function`` (``score - offset``) and ``predict``
        (``+1`` normal, ``-1`` anomaly), as scikit-learn's outlier detectors.

    Notes
    -----
    The score is the chapter's log-probability (Sec. 7.4) or its min-cost approximation;
    ``offset = percentile(training scores, 100 * contamination)``.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import fit_anomaly_detector
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> cost = grid.cost({"water": 5.0, "step_length": 1.0})
    >>> straight = mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2])
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> detector = fit_anomaly_detector(grid.mdp, cost, [straight] * 9 + [wet], horizon=4,
    ...                                 contamination=0.1)
    >>> detector.predict([straight, wet]).tolist()
    [1, -1]
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    # the full soft solution (V, Q and pi of every step) is kept
    check_horizon_size(
        horizon, mdp.n_states, mdp.n_actions,
        stored_per_step=mdp.n_states * (2 * mdp.n_actions + 1),
    )  # fmt: skip
    tau = _check_positive_temperature(temperature)
    method = _check_method(method)
    per_step = check_flag(per_step, "per_step")
    include_dynamics = check_flag(include_dynamics, "include_dynamics")
    q = _check_contamination(contamination)
    cost_arr = readonly(np.array(check_cost(cost, mdp.n_states, mdp.n_actions)))
    c_term = readonly(np.array(check_terminal_cost(terminal_cost, mdp.n_states)))
    steps = _steps(mdp, _demonstration_list(demonstrations), horizon)
    # in full: the detector keeps it to score new demonstrations
    solution = _solve(mdp, cost_arr, horizon, tau if method == "exact" else 0.0, c_term)
    scores = _score(mdp, solution, cost_arr, steps, method, tau, include_dynamics, per_step)
    return AnomalyDetector(
        mdp=mdp,
        cost=cost_arr,
        terminal_cost=c_term,
        horizon=horizon,
        temperature=tau,
        method=method,
        per_step=per_step,
        include_dynamics=include_dynamics,
        contamination=q,
        offset=contamination_offset(scores, q),
        training_scores=readonly(scores),
        solution=solution,
    )


def anomaly_roc_auc(scores: Any, is_anomaly: Any) -> float:
    """ROC AUC of anomaly detection by a score where higher means more normal.

    Parameters
    ----------
    scores : array_like, shape (n,)
        E.g. :func:`anomaly_scores`; ``-inf`` allowed.
    is_anomaly : array_like of bool, shape (n,)
        The known labels: booleans, or the numbers 0 and 1 (``"no"``, ``2`` or NaN are
        refused, not read by truthiness); both classes must occur.

    Returns
    -------
    float
        ``P(score of a random normal > score of a random anomaly)``, ties counting 1/2: the
        Mann-Whitney ``U`` statistic over ``n_normal * n_anomalies``.  1 is a perfect ranking,
        0.5 chance.  It equals scikit-learn's ``roc_auc_score(is_anomaly, -scores)``.

    Examples
    --------
    >>> from maxent_grid.anomaly import anomaly_roc_auc
    >>> anomaly_roc_auc([-1.0, -2.0, -5.0, -3.0], [False, False, True, False])
    1.0
    >>> anomaly_roc_auc([-1.0, -2.0, -5.0, -3.0], [False, True, False, True])
    0.5
    """
    array = _check_scores(scores)
    labels = _check_labels(is_anomaly, array.shape)
    n_anomalies = int(labels.sum())
    n_normal = labels.size - n_anomalies
    if n_anomalies == 0 or n_normal == 0:
        raise ValueError(MSG_AUC_CLASSES.format(n_anomalies=n_anomalies, n=labels.size))
    from scipy import stats  # imported on use: scipy.stats costs 0.3 s at import

    ranks = stats.rankdata(array)  # average ranks for ties (-inf ties included)
    u_statistic = ranks[~labels].sum() - n_normal * (n_normal + 1) / 2.0
    return float(u_statistic / (n_normal * n_anomalies))


# ======================================================================= per-axis tests
@dataclass(frozen=True, eq=False)
class AxisDeviations(FrozenArrays):
    """The result of :func:`axis_deviations`: one row per demonstration step.

    ``M`` is the total number of steps of all demonstrations; axis 0 is the grid row
    (positive = down), axis 1 the column (positive = right).

    Attributes
    ----------
    observed : ndarray, shape (M, 2)
        The move taken, ``(d_row, d_col)``.
    expected : ndarray, shape (M, 2)
        The model's mean move at that state and time.
    std : ndarray, shape (M, 2)
        The model's standard deviation of the move along each axis.
    z : ndarray, shape (M, 2)
        ``(observed - expected) / std``: signed number of standard deviations.  Where the
        model is certain (``std == 0``) it is 0 for the expected move and ``+-inf``
        otherwise.
    trajectory : ndarray of int, shape (M,)
        Index of the demonstration each row belongs to.
    time : ndarray of int, shape (M,)
        Step ``t`` within the demonstration.
    states : ndarray of int, shape (M,)
        ``s_t``.
    cells : ndarray of int, shape (M, 2)
        ``(row, col)`` of ``s_t``.
    n_trajectories : int
    moves : {"realised", "intended"}
    axis_names : tuple of str
        ``("row", "col")``.
    """

    observed: np.ndarray
    expected: np.ndarray
    std: np.ndarray
    z: np.ndarray
    trajectory: np.ndarray
    time: np.ndarray
    states: np.ndarray
    cells: np.ndarray
    n_trajectories: int
    moves: str
    axis_names: tuple[str, str] = ("row", "col")

    def flagged(self, k: float = 3.0) -> np.ndarray:
        """Boolean mask ``|z| >= k`` of shape ``(M, 2)``: steps ``k`` sigma from the model."""
        k = float(check_scalar(k, "k", min_value=0.0, include_min=False))
        return np.abs(self.z) >= k

    @property
    def max_sigma(self) -> np.ndarray:
        """Largest ``|z|`` of each demonstration over its steps and axes, shape ``(N,)``.

        0 for a demonstration without steps.
        """
        out = np.zeros(self.n_trajectories)
        if self.z.size:
            np.maximum.at(out, self.trajectory, np.abs(self.z).max(axis=1))
        return readonly(out)

    def report(self, k: float = 3.0) -> str:
        """One line per step and axis at least ``k`` sigma from the model, worst first.

        E.g. ``"demonstration 0, t=3, cell (5, 4): col move -1 (model +0.93 +- 0.26): -7.4
        sigma"``; a single "no step is ..." line when nothing is flagged.
        """
        flags = self.flagged(k)
        rows, axes = np.nonzero(flags)
        if rows.size == 0:
            return f"no step is {k:g} sigma or more from the model"
        order = np.argsort(-np.abs(self.z[rows, axes]), kind="stable")
        lines = []
        for m, axis in zip(rows[order], axes[order], strict=True):
            row, col = (int(v) for v in self.cells[m])
            lines.append(
                f"demonstration {int(self.trajectory[m])}, t={int(self.time[m])}, cell "
                f"({row}, {col}): {self.axis_names[axis]} move {self.observed[m, axis]:+.3g} "
                f"(model {self.expected[m, axis]:+.2f} +- {self.std[m, axis]:.2f}): "
                f"{self.z[m, axis]:+.1f} sigma"
            )
        return "\n".join(lines)

    def for_trajectory(self, i: int) -> np.ndarray:
        """``z`` of demonstration ``i``, shape ``(L_i, 2)``.

        ``i`` is an integer in ``0..n_trajectories - 1`` (not a bool, float or string).
        """
        i = int(check_scalar(i, "i", kind=int))
        if not 0 <= i < self.n_trajectories:
            raise ValueError(f"i == {i!r}, must lie in 0..{self.n_trajectories - 1}.")
        return readonly(self.z[self.trajectory == i])


def axis_deviations(
    grid: GridWorld,
    cost: Any,
    demonstrations: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    terminal_cost: Any = None,
    moves: str = "realised",
    backend: str = "auto",
) -> AxisDeviations:
    """How many standard deviations each demonstration move is from the model, per grid axis.

    Parameters
    ----------
    grid : GridWorld
    cost : array_like, shape (n_states,) or (n_states, n_actions)
    demonstrations : Trajectory, sequence of Trajectory, or DemonstrationSet
        At most ``horizon`` steps each.
    horizon : int
    temperature : float, default 1.0
        ``tau >= 0`` (at 0 the planner's moves are often certain, so any deviation is
        ``inf`` sigma).
    terminal_cost : array_like, shape (n_states,), optional
    moves : {"realised", "intended"}, default "realised"
        ``"realised"``: the change of cell ``cell(s_{t+1}) - cell(s_t)`` (a state-variable
        test; a move blocked by a wall is 0, and slip is part of the model's spread).
        ``"intended"``: the action's displacement ``grid.actions[a_t]`` (a control-variable
        test), against ``E_pi[actions[a]]``.
    backend : {"auto", "numpy", "numba"}, default "auto"
        As in :func:`anomaly_scores`.

    Returns
    -------
    AxisDeviations
        ``z`` of shape ``(M, 2)`` over all steps, ``flagged(k)`` and ``max_sigma``.

    Notes
    -----
    The chapter (Sec. 7.4, "Refined estimates via Laplace Approximation") uses the Gaussian
    approximation of the controls to find plans "k standard deviations away from the mean in
    one control or state variable axis".  On a grid the model's next move at ``(t, s_t)`` is
    a finite distribution, ``P(move) = sum_a pi_t(a|s_t) P(s'|s_t, a)``, so its mean and
    standard deviation per axis are computed exactly and the Gaussian is the moment-matched
    one: ``z = (observed - mean) / std``.  A reversal (moving away from where the model
    heads) gives a large negative ``z`` along the axis of travel, a hard detour a large
    ``z`` across it.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import axis_deviations
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     ...
    ...     ..G
    ... ''')
    >>> cost = grid.cost({"step_length": 1.0})
    >>> back = mg.Trajectory([0, 1, 0, 3], [1, 3, 2])      # right, back left, down
    >>> dev = axis_deviations(grid, cost, back, horizon=8, temperature=0.2)
    >>> dev.z[1].round(1)                                   # the reversal: (row, col) sigmas
    array([-1.4, -2.8])
    >>> dev.flagged(2.5)[:, 1].tolist()
    [False, True, False]
    >>> print(dev.report(2.5))
    demonstration 0, t=1, cell (0, 1): col move -1 (model +0.33 +- 0.47): -2.8 sigma
    """
    if not isinstance(grid, GridWorld):
        raise TypeError(f"grid must be a GridWorld, got {type(grid).__name__}.")
    if moves not in MOVES:
        raise ValueError(MSG_MOVES.format(moves=moves))
    mdp = grid.mdp
    horizon = check_horizon(horizon)
    check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    tau = check_temperature(temperature)
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    compiled = _compiled_backend(mdp, horizon, backend, "axis_deviations")
    items = _demonstration_list(demonstrations)
    steps = _steps(mdp, items, horizon)
    solution = _solve(mdp, cost_arr, horizon, tau, c_term, steps, compiled)
    cells = grid.state_cells.astype(np.float64)
    s, t = steps.states, steps.time
    policy = solution.policy[t, s]  # (M, A)
    if moves == "realised":
        succ = mdp.successors[s]  # (M, A, K)
        weights = policy[:, :, None] * mdp.probabilities[s]  # (M, A, K)
        displacement = cells[succ] - cells[s][:, None, None, :]  # (M, A, K, 2)
        mean = np.einsum("mak,makd->md", weights, displacement)
        second = np.einsum("mak,makd->md", weights, displacement**2)
        observed = cells[steps.next_states] - cells[s]
    else:
        action_moves = np.asarray(grid.actions, dtype=np.float64)  # (A, 2)
        mean = policy @ action_moves
        second = policy @ action_moves**2
        observed = action_moves[steps.actions]
    std = np.sqrt(np.maximum(second - mean**2, 0.0))
    diff = observed - mean
    certain = std <= ZERO_STD
    z = np.zeros_like(diff)
    z[~certain] = diff[~certain] / std[~certain]
    off = certain & (np.abs(diff) > 1e-9)
    z[off] = np.copysign(np.inf, diff[off])
    return AxisDeviations(
        observed=readonly(observed),
        expected=readonly(mean),
        std=readonly(std),
        z=readonly(z),
        trajectory=readonly(steps.index),
        time=readonly(steps.time),
        states=readonly(steps.states),
        cells=readonly(grid.state_cells[steps.states]),
        n_trajectories=steps.n,
        moves=moves,
    )


# ================================================================== gradient diagnostics
@dataclass(frozen=True, eq=False)
class GradientDiagnostics(FrozenArrays):
    """The result of :func:`gradient_diagnostics`: the per-feature moment gap and its test.

    Attributes
    ----------
    differences : ndarray, shape (n_demonstrations, n_features)
        ``phi(demo_i) - phi(sample_i)`` (or minus the model's expectation from the same
        start, ``method == "exact"``).
    mean : ndarray, shape (n_features,)
        The average gap (``temperature *`` the MaxEnt gradient, Eq. 7.2.8 averaged).
    standard_error : ndarray, shape (n_features,)
        The larger of ``empirical_standard_error`` and ``model_standard_error``.
    z : ndarray, shape (n_features,)
        ``mean / standard_error`` (0 where both are 0, ``+-inf`` where only the error is:
        the model's own paths never vary in the feature, yet the mean gap is not 0).
    p_value : ndarray, shape (n_features,)
        Two-sided p-value of ``z`` under Student's t with ``n_demonstrations - 1`` degrees
        of freedom (the standard error is estimated from the same differences).
    significant : ndarray of bool, shape (n_features,)
        ``p_value < alpha / n_features`` (Bonferroni over the features); equivalently
        ``|z| > critical_value``.
    feature_names : tuple of str
    alpha : float
    method : {"exact", "sampled"}
    temperature : float
    empirical_standard_error : ndarray, shape (n_features,)
        ``std(differences, ddof=1) / sqrt(n_demonstrations)``, the spread the
        demonstrations show.  (This and the next are ``None`` in a result built by hand
        from ``standard_error`` alone.)
    model_standard_error : ndarray, shape (n_features,)
        ``sqrt(sum_i Var(F | s_0^i)) / n_demonstrations``: the standard error the mean gap
        would have if the demonstrations were the model's own paths (``F`` the feature
        count of a path, its variance from the model's exact second moments; times
        ``1 + 1/n_samples`` for sampled expectations).
    """

    differences: np.ndarray
    mean: np.ndarray
    standard_error: np.ndarray
    z: np.ndarray
    p_value: np.ndarray
    significant: np.ndarray
    feature_names: tuple[str, ...]
    alpha: float
    method: str
    temperature: float
    empirical_standard_error: np.ndarray | None = None
    model_standard_error: np.ndarray | None = None

    @property
    def degrees_of_freedom(self) -> int:
        """Degrees of freedom of the t test: ``n_demonstrations - 1`` (at least 1)."""
        return _t_degrees_of_freedom(self.differences.shape[0])

    @property
    def critical_value(self) -> float:
        """The two-sided Bonferroni critical value of ``|z|``.

        ``t.isf(alpha / (2 * n_features), degrees_of_freedom)`` (Student's t, as
        ``p_value``): a feature is significant exactly when ``|z|`` exceeds it, i.e. when
        ``mean +- critical_value * standard_error`` does not contain 0.
        """
        from scipy import stats

        n_features = len(self.feature_names)
        return float(stats.t.isf(self.alpha / (2 * n_features), self.degrees_of_freedom))

    @property
    def flagged_features(self) -> tuple[str, ...]:
        """Names of the features with a significant gap, largest ``|z|`` first."""
        order = np.argsort(-np.abs(self.z), kind="stable")
        return tuple(self.feature_names[k] for k in order if self.significant[k])

    @property
    def gradient(self) -> np.ndarray:
        """``mean / temperature``: the gradient of the MaxEnt loss (to be minimised)."""
        if self.temperature == 0.0:
            raise ValueError("gradient is undefined at temperature 0; use mean (the moment gap).")
        return readonly(self.mean / self.temperature)

    def table(self) -> str:
        """A plain-text table: feature, mean gap, standard error, z, p-value and a flag.

        Significant rows are marked ``*``; the footer names them and says what the sign
        means.
        """
        width = max(len("feature"), *(len(n) for n in self.feature_names))
        header = (
            f"{'feature':<{width}}  {'mean gap':>10}  {'std err':>9}  {'z':>8}  "
            f"{'p-value':>9}  flag"
        )
        lines = [header, "-" * len(header)]
        for k, name in enumerate(self.feature_names):
            p = self.p_value[k]
            p_text = f"{p:9.2g}" if p >= 1e-16 else f"{'<1e-16':>9}"
            lines.append(
                f"{name:<{width}}  {self.mean[k]:>10.4g}  {self.standard_error[k]:>9.3g}  "
                f"{self.z[k]:>8.2f}  {p_text}  {'*' if self.significant[k] else ''}".rstrip()
            )
        flagged = self.flagged_features
        lines.append("")
        lines.append(
            f"* significant at alpha={self.alpha:g} (Bonferroni over {len(self.feature_names)} "
            f"features; {len(self.differences)} demonstrations, {self.method} expectations)"
        )
        lines.append("flagged: " + (", ".join(flagged) if flagged else "none"))
        lines.append(
            "mean gap > 0: the demonstrations accumulate more of the feature than the model\n"
            "(its cost is too high); < 0: less (its cost is too low)."
        )
        return "\n".join(lines)


def _t_degrees_of_freedom(n_demonstrations: int) -> int:
    """Degrees of freedom of the gap test: the standard error comes from ``N`` differences."""
    return max(int(n_demonstrations) - 1, 1)


def _check_features(features: Any, mdp: TabularMDP) -> np.ndarray:
    phi = check_features(features, mdp.n_states, mdp.n_actions)
    if phi.ndim == 2:
        phi = np.broadcast_to(phi[:, None, :], (mdp.n_states, mdp.n_actions, phi.shape[1]))
    return phi


def _backward_policies(mdp, cost, horizon, tau, terminal_cost):
    """``pi_t`` for ``t = H - 1, ..., 0``, from the backups of :func:`_solve`, one step at
    a time: nothing of the solution is kept (the moments need each ``pi_t`` once)."""
    matrix, _, terminal_index = _operators(mdp)
    values = np.array(terminal_cost, dtype=np.float64)
    for _ in range(horizon):
        values, _, pi = _backup(matrix, cost, values, tau, 1.0, terminal_index, terminal_cost)
        yield pi


def _count_moments_from(
    mdp: TabularMDP, policies: Iterable[np.ndarray], phi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and variance of ``F = sum_t phi(s_t, a_t)`` under the model, from each state.

    ``M_t(s) = E[F_t | s_t = s]`` and ``G_t(s) = E[F_t**2 | s_t = s]`` (per feature, ``F_t``
    the count from step ``t`` on) by the backward recursions

        M_t(s) = sum_a pi_t(a|s) (phi(s, a) + (P M_{t+1})(s, a))
        G_t(s) = sum_a pi_t(a|s) (phi(s, a)**2 + 2 phi(s, a) (P M_{t+1})(s, a)
                                  + (P G_{t+1})(s, a)),

    ``M_H = G_H = 0``; terminal states have a zero policy row, so both are 0 there.
    ``policies`` gives ``pi_t`` in the order the recursion reads them, ``t = H - 1`` down
    to ``0``.  Returns ``M_0``, ``max(G_0 - M_0**2, 0) / scale**2`` (each of shape ``(S, d)``) and
    ``scale`` (shape ``(d,)``): the recursions run on each feature divided by a power of 2
    near its largest magnitude (exact), so the second moments of features
    up to ``1e300`` do not overflow; ``sqrt(variance) * scale`` is the standard deviation,
    with the bits of the unscaled computation wherever that one is finite.
    """
    matrix = _operators(mdp)[0]
    n_states, n_actions, d = phi.shape
    scale, scaled = _scaled_features(phi)
    mean = np.zeros((n_states, d))
    second = np.zeros((n_states, d))
    for policy in policies:
        both = matrix @ np.concatenate([mean, second], axis=1)
        future = both[:, :d].reshape(n_states, n_actions, d)
        future_second = both[:, d:].reshape(n_states, n_actions, d)
        second = np.einsum("sa,sad->sd", policy, scaled * (scaled + 2.0 * future) + future_second)
        mean = np.einsum("sa,sad->sd", policy, scaled + future)
    return mean * scale, np.maximum(second - mean**2, 0.0), scale


def _scaled_features(phi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each feature divided by a power of 2 near its largest magnitude (exact): scaled
    features lie within +-2, so counts stay within +-2 horizon and their squares far from
    overflow for any horizon a backward pass can take."""
    d = phi.shape[-1]
    scale = power_of_two_scale(np.abs(phi).reshape(-1, d).max(axis=0, initial=0.0))
    return scale, phi / scale


def _count_moments_compiled(mdp, cost, horizon, tau, terminal_cost, phi):
    """:func:`_count_moments_from` of the soft model's own policies, on the compiled
    kernels (:func:`maxent_grid._kernels.count_moments`): equal to rounding."""
    from . import _kernels

    scale, scaled = _scaled_features(phi)
    mean, second = _kernels.count_moments(mdp, cost, terminal_cost, horizon, tau, scaled)
    return mean * scale, np.maximum(second - mean**2, 0.0), scale


def _check_samples_memory(n_samples: int, first: np.ndarray, horizon: int) -> None:
    """Refuse ``n_samples`` whose sampled paths (``n_samples`` per demonstration, drawn for
    the demonstrations of one start state at a time) would not fit in memory, naming
    ``n_samples`` (the sampler's own check names its ``n``): ``8 n (2 width + 6)`` bytes
    for ``n`` paths of the sampler's first ``width = min(horizon, 64)`` columns."""
    largest_group = int(np.bincount(first).max(initial=0))
    n = n_samples * largest_group
    n_bytes, width = paths_bytes(n, horizon)
    check_memory(
        n_bytes,
        "n_samples",
        n_samples,
        f"sampling {n} paths from one start state ({n_samples} per demonstration, {width} "
        "steps each at first)",
        "; use a smaller n_samples, or n_samples=None for the exact expectations",
    )


def gradient_diagnostics(
    mdp: TabularMDP,
    cost: Any,
    features: Any,
    demonstrations: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    terminal_cost: Any = None,
    feature_names: Sequence[str] | None = None,
    n_samples: int | None = None,
    rng: Any = None,
    alpha: float = 0.05,
    backend: str = "auto",
) -> GradientDiagnostics:
    """Per-feature distribution of ``phi(demo) - phi(sample)`` and which gaps are significant.

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,) or (n_states, n_actions)
        The fitted model's cost.  It need not be linear in ``features``: test features the
        model does not use to find what it is missing.
    features : array_like, shape (n_states, n_features) or (n_states, n_actions, n_features)
        The features to test, e.g. ``grid.features``.
    demonstrations : sequence of Trajectory, or DemonstrationSet
        At least 2, each with ``horizon`` steps or ending in a terminal state.
    horizon : int
    temperature : float, default 1.0
        ``tau >= 0`` (0 compares with the optimal planner, the max-margin gradient).
    terminal_cost : array_like, shape (n_states,), optional
    feature_names : sequence of str, optional
        Defaults to ``"feature 0"``, ``"feature 1"``, ...
    n_samples : int, optional
        ``None`` (default): compare each demonstration with the model's *exact* expected
        counts from its start state (a Rao-Blackwellised, noise-free sample side), from one
        backward sweep that keeps no step's solution (memory ``O(S A d)``).  An integer: the
        chapter's literal estimator, ``n_samples`` model trajectories sampled from each
        demonstration's start state (their mean is the sample side); needs ``rng``.  The
        paths come from the full soft solution where it fits
        :data:`~maxent_grid.sampling.SAMPLE_SOLUTION_BUDGET`, else from checkpointed
        policies (:func:`~maxent_grid.sample_from_cost`, the same paths for the same rng;
        on large problems, where it takes the compiled backups, the same to rounding).
        One whose paths would not fit in memory is a ``ValueError`` naming ``n_samples``.
    rng : int or numpy.random.Generator, optional
        Required with ``n_samples``.  Without it nothing is random: an ``rng`` is still
        checked (an int seed ``>= 0`` or a Generator), then unused.
    alpha : float in (0, 1), default 0.05
        Family-wise significance level (Bonferroni-corrected over the features).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Where the backward sweep of the model's moments (and, with ``n_samples`` beyond
        the budget, the sampling) runs, as in :func:`anomaly_scores`; equal to rounding.

    Returns
    -------
    GradientDiagnostics
        ``differences`` (N, d), ``mean``, ``standard_error``, ``z``, ``p_value``,
        ``significant``, ``flagged_features`` and a printable ``table()``.

    Notes
    -----
    Chapter Sec. 7.4, "Gradients estimates": ``phi(x_example, u_example) - phi(x_sample,
    u_sample)`` is an unbiased estimate of the gradient (Eq. 7.2.8), so "it should on
    average be 0 if our model is well fit"; plots of its elements "provide clear signal of
    model under-fitting".  The mean over demonstrations is ``tau`` times the gradient of
    :func:`~maxent_grid.maxent_loss_and_gradient` (empirical minus expected counts, from the
    demonstrations' start states), and each feature is tested with ``z = mean /
    standard_error``.  The standard error is the larger of the demonstrations' own,
    ``sd / sqrt(N)``, and the one the model predicts for its own paths from the same
    starts (exact second moments of the counts): demonstrations that all happen to agree
    in a feature have ``sd = 0``, and a correct model whose rare branches shift its
    expected count by 1e-4 would otherwise be flagged at ``z = inf``.  At the optimum of a
    fit every *used* feature has gap 0 (Eq. 7.2.1), so a significant gap names a feature
    the cost is missing or mis-weighting.

    Examples
    --------
    >>> import numpy as np
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import gradient_diagnostics
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> dry = mg.Trajectory([0, 3, 6, 7, 8], [2, 2, 1, 1])
    >>> diag = gradient_diagnostics(grid.mdp, grid.cost({"water": 5.0, "step_length": 1.0}),
    ...                             grid.features, [wet, dry] * 5, horizon=4,
    ...                             feature_names=grid.feature_names)
    >>> diag.z.round(1)                     # free + water = 4 on every path of 4 steps
    array([-3.,  3.,  0.])
    >>> sorted(diag.flagged_features)       # more water, less dry floor than the model
    ['terrain:free', 'terrain:water']
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    # one step of the solution at a time (the sampled form keeps all of them only where
    # they fit SAMPLE_SOLUTION_BUDGET)
    check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    tau = check_temperature(temperature)
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    phi = _check_features(features, mdp)
    d = phi.shape[-1]
    if feature_names is None:
        names = tuple(f"feature {k}" for k in range(d))
    else:
        if isinstance(feature_names, str) or not isinstance(feature_names, Sequence):
            raise TypeError("feature_names must be a sequence of str.")
        names = tuple(str(n) for n in feature_names)
        if len(names) != d:
            raise ValueError(
                f"feature_names has {len(names)} names, expected {d} (one per feature)."
            )
    alpha = float(
        check_scalar(
            alpha, "alpha", min_value=0.0, max_value=1.0, include_min=False, include_max=False
        )
    )
    items = _demonstration_list(demonstrations)
    if len(items) < 2:
        raise ValueError(MSG_TOO_FEW.format(n=len(items)))
    steps = _steps(mdp, items, horizon, complete=True)
    # With n_samples the paths come from the full solution where it fits the budget, else
    # from checkpointed policies (sample_from_cost: the same paths for the same rng, to
    # rounding where "auto" takes the compiled backend)
    compiled = _compiled_backend(mdp, horizon, backend, "gradient_diagnostics")
    solution = None
    if n_samples is not None and solution_bytes(mdp, horizon) <= SAMPLE_SOLUTION_BUDGET:
        solution = _solve(mdp, cost_arr, horizon, tau, c_term)
        policies = (solution.policy[t] for t in range(horizon - 1, -1, -1))
    elif not compiled:
        policies = _backward_policies(mdp, cost_arr, horizon, tau, c_term)
    demo_counts = np.zeros((steps.n, d))
    np.add.at(demo_counts, steps.index, phi[steps.states, steps.actions])
    if solution is None and compiled:
        moments = _count_moments_compiled(mdp, cost_arr, horizon, tau, c_term, phi)
    else:
        moments = _count_moments_from(mdp, policies, phi)
    model_mean, model_variance, variance_scale = moments
    # The variance of each difference if the demonstrations were the model's own paths:
    # Var(F | s_0), plus that of the mean of n_samples sampled counts (in units of
    # variance_scale**2, which keeps the squares of huge features finite).
    null_variance = model_variance[steps.first]

    if n_samples is None:
        if rng is not None:  # checked even though nothing is sampled (rng=0 by habit is fine)
            check_rng(rng)
        model_counts = model_mean[steps.first]
        method = "exact"
    else:
        n_samples = int(check_scalar(n_samples, "n_samples", kind=int, min_value=1))
        if rng is None:
            raise TypeError("rng is required with n_samples (an int seed or a Generator).")
        generator = check_rng(rng)
        _check_samples_memory(n_samples, steps.first, horizon)
        model_counts = np.empty((steps.n, d))
        for start in np.unique(steps.first):
            which = np.flatnonzero(steps.first == start)
            initial = np.zeros(mdp.n_states)
            initial[start] = 1.0
            if solution is not None:
                samples = sample_trajectories(
                    mdp, solution, which.size * n_samples, generator, initial=initial
                )
            else:
                samples = sample_from_cost(
                    mdp, cost_arr, which.size * n_samples, generator, horizon=horizon,
                    temperature=tau, terminal_cost=c_term, initial=initial,
                    backend="numba" if compiled else "numpy",
                )  # fmt: skip
            counts = feature_counts(phi, samples).reshape(which.size, n_samples, d)
            model_counts[which] = counts.mean(axis=1)
        method = "sampled"
        null_variance = null_variance * (1.0 + 1.0 / n_samples)

    differences = demo_counts - model_counts
    mean = differences.mean(axis=0)
    # (on values divided by a power of 2 per feature: the squares of counts of features
    # near 1e155 and beyond overflowed to inf, and gave NaN standard errors)
    empirical_se = scaled_std(differences, axis=0, ddof=1) / math.sqrt(steps.n)
    model_se = np.sqrt(null_variance.sum(axis=0)) * variance_scale / steps.n
    # The larger of the two: N demonstrations that happen to agree in a feature have zero
    # spread, and a gap of 1e-4 from a rare branch of the model would be "infinitely"
    # significant although the model's own paths vary by more than that.
    se = np.maximum(empirical_se, model_se)
    # Rounding of the exact expectations is relative to the counts themselves (a path of
    # 60 steps carries ~1e-12 error), not to their differences.
    scale = np.maximum(
        1.0, np.maximum(np.abs(demo_counts).max(axis=0), np.abs(model_counts).max(axis=0))
    )
    tiny = se <= 1e-9 * scale
    zero_mean = np.abs(mean) <= 1e-9 * scale
    z = np.zeros(d)
    z[~tiny] = mean[~tiny] / se[~tiny]
    infinite = tiny & ~zero_mean
    z[infinite] = np.copysign(np.inf, mean[infinite])
    from scipy import stats

    # Student's t with N - 1 degrees of freedom: the standard error is estimated from the
    # N differences, and normal p-values from few demonstrations flagged 3.75 times as
    # often as alpha promises at N = 3, 2.1 times at N = 5.
    p_value = 2.0 * stats.t.sf(np.abs(z), df=_t_degrees_of_freedom(steps.n))
    significant = p_value < alpha / d
    return GradientDiagnostics(
        differences=readonly(differences),
        mean=readonly(mean),
        standard_error=readonly(se),
        empirical_standard_error=readonly(empirical_se),
        model_standard_error=readonly(model_se),
        z=readonly(z),
        p_value=readonly(p_value),
        significant=readonly(significant),
        feature_names=names,
        alpha=alpha,
        method=method,
        temperature=tau,
    )


# =========================================================================== forecasting
@dataclass(frozen=True, eq=False)
class GoalForecast(FrozenArrays):
    """The result of :func:`forecast_visitation`.

    Attributes
    ----------
    goals : ndarray of int, shape (n_goals,)
        The candidate goal states.
    prior : ndarray, shape (n_goals,)
    log_likelihood : ndarray, shape (n_goals,)
        ``log p(prefix | goal)``: the prefix's marginal log-likelihood under each goal's
        MaxEnt model (including the dynamics' log-probabilities); ``-inf`` where impossible.
    posterior : ndarray, shape (n_goals,)
        ``p(goal | prefix)``, summing to 1.
    future_states : ndarray, shape (horizon - L + 1, n_states)
        ``P(s_t = s | prefix)`` for ``t = L .. horizon`` (row 0 is the prefix's last state);
        each row sums to 1.
    future_visits : ndarray, shape (n_states,)
        Expected number of visits to each state after the prefix (its last state included),
        with a goal counted once, on arrival (the :class:`~maxent_grid.Visitation` occupancy
        convention): the forecast map.
    prefix_length : int
        ``L``, the number of actions of the prefix.
    horizon : int
    temperature : float
    """

    goals: np.ndarray
    prior: np.ndarray
    log_likelihood: np.ndarray
    posterior: np.ndarray
    future_states: np.ndarray
    future_visits: np.ndarray
    prefix_length: int
    horizon: int
    temperature: float

    @property
    def most_likely_goal(self) -> int:
        """The candidate goal with the highest posterior probability."""
        return int(self.goals[int(np.argmax(self.posterior))])


def _check_goals(goals: Any, n_states: int) -> np.ndarray:
    array = np.atleast_1d(np.asarray(goals))
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"goals has shape {np.shape(goals)}, expected a non-empty 1-D sequence.")
    if not np.issubdtype(array.dtype, np.integer):
        raise TypeError(f"goals must hold integer states, got dtype {array.dtype}.")
    if (array < 0).any() or (array >= n_states).any():
        bad = int(array[(array < 0) | (array >= n_states)][0])
        raise ValueError(f"goals contains state {bad}, out of range 0..{n_states - 1}.")
    if np.unique(array).size != array.size:
        raise ValueError(f"goals == {array.tolist()} has duplicates; list each goal once.")
    return array.astype(np.int64)


def _check_prior(prior: Any, n_goals: int) -> np.ndarray:
    if prior is None:
        return np.full(n_goals, 1.0 / n_goals)
    array = as_float_array(prior, "prior")
    if array.shape != (n_goals,):
        raise ValueError(f"prior has shape {array.shape}, expected ({n_goals},) (one per goal).")
    check_no_nan(array, "prior")
    if (array < 0).any() or not np.isfinite(array).all():
        raise ValueError("prior must hold finite, non-negative probabilities.")
    if abs(array.sum() - 1.0) > SUM_TOLERANCE:
        raise ValueError(f"prior sums to {float(array.sum())!r}, must sum to 1.")
    return array


def _check_miss_cost(miss_cost: Any) -> float:
    """A real number ``>= 0`` or ``+inf`` (the default: the goal must be reached).

    ``miss_cost`` is the terminal cost of a path that misses goal ``g``, paid instead of
    the 0 of reaching it: a negative value would make missing the goal cheaper than
    reaching it, a model of avoiding ``g`` rather than heading there.  0 is the limit of a
    soft deadline that does not care whether the goal is reached (well defined, and
    continuous with small positive values), so it is allowed.
    """
    miss_cost = scalar_of(miss_cost)  # a 0-d array, np.array(np.inf), is its scalar
    if isinstance(miss_cost, numbers.Real) and not isinstance(miss_cost, bool):
        if miss_cost == math.inf:
            return math.inf
    value = float(check_scalar(miss_cost, "miss_cost")) + 0.0  # -0.0 -> 0.0
    if value < 0:
        raise ValueError(
            f"miss_cost == {value!r}, must be >= 0 (or inf): it is the terminal cost of "
            "missing the goal, paid instead of the goal's 0, so a negative value would make "
            "missing the goal cheaper than reaching it."
        )
    return value


class _GoalModels:
    """Soft value iteration for every candidate goal at once (arrays ``(S, G)``).

    For goal ``g``: the terminal states are the MDP's own plus ``g``; the terminal cost is 0
    at ``g`` and ``miss_cost`` everywhere else, so with ``miss_cost = inf`` the model is
    ``p(xi | g) ∝ exp(-cost(xi)/tau)`` over the paths that reach ``g`` within the horizon
    (and stop there).
    """

    def __init__(
        self, mdp: TabularMDP, cost: np.ndarray, goals: np.ndarray, tau: float, miss_cost: float
    ):
        self.mdp, self.cost, self.goals, self.tau = mdp, cost, goals, tau
        self.matrix, self.transpose, _ = _operators(mdp)
        n_states = mdp.n_states
        own = np.arange(n_states)[:, None] == goals[None, :]
        self.terminal = mdp.terminal[:, None] | own  # (S, G)
        self.terminal_values = np.where(own, 0.0, miss_cost)  # (S, G)

    def backup(self, next_values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``V_t (S, G)``, ``Q_t (S, G, A)`` and ``pi_t (S, G, A)`` from ``V_{t+1}``."""
        n_states, n_actions = self.cost.shape
        n_goals = self.goals.size
        expected = (self.matrix @ next_values).reshape(n_states, n_actions, n_goals)
        q_values = np.ascontiguousarray((expected + self.cost[:, :, None]).transpose(0, 2, 1))
        flat = q_values.reshape(n_states * n_goals, n_actions)
        values, policy = _softmin_rows(flat, self.tau)
        values = values.reshape(n_states, n_goals)
        policy = policy.reshape(n_states, n_goals, n_actions)
        values[self.terminal] = self.terminal_values[self.terminal]
        policy[self.terminal] = 0.0
        q_values[self.terminal] = np.inf
        return values, q_values, policy


def _forecast(
    mdp: Any,
    cost: Any,
    prefix: Any,
    goals: Any,
    horizon: Any,
    temperature: Any,
    prior: Any,
    miss_cost: Any,
    visitation: bool,
) -> GoalForecast:
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon)
    tau = _check_positive_temperature(temperature)
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    if not isinstance(prefix, Trajectory):
        raise TypeError(f"prefix must be a Trajectory, got {type(prefix).__name__}.")
    goal_states = _check_goals(goals, mdp.n_states)
    miss = _check_miss_cost(miss_cost)
    prior_arr = _check_prior(prior, goal_states.size)
    # one backward pass per goal; the forecast map keeps V_t of every goal and step
    check_horizon_size(
        horizon, mdp.n_states, mdp.n_actions, n_models=goal_states.size,
        stored_per_step=(goal_states.size + 1) * mdp.n_states if visitation else 0,
        what="the values of every goal",
    )  # fmt: skip
    steps = _steps(mdp, [prefix], horizon, name="prefix", single=True)
    length = int(steps.lengths[0])
    last = int(steps.last[0])
    models = _GoalModels(mdp, cost_arr, goal_states, tau, miss)

    # Backward pass over all goals; keep what the prefix needs and, for the forecast map,
    # the values V_{L+1..H}.
    log_policy = np.zeros((length, goal_states.size))
    values = models.terminal_values.copy()
    kept: dict[int, np.ndarray] = {horizon: values}
    values_at_end = values  # V_L, for the feasibility of the prefix's last state
    for t in range(horizon - 1, -1, -1):
        values, q_values, _ = models.backup(values)
        if visitation and t > length:
            kept[t] = values
        if t == length:
            values_at_end = values
        if t < length:
            s, a = int(prefix.states[t]), int(prefix.actions[t])
            q = q_values[s, :, a]
            with np.errstate(invalid="ignore"):
                log_policy[t] = np.where(
                    np.isfinite(q), np.minimum((values[s] - q) / tau, 0.0), -np.inf
                )
    dynamics = float(_log_dynamics(mdp, steps).sum())
    log_likelihood = log_policy.sum(axis=0) + dynamics
    log_likelihood[~np.isfinite(values_at_end[last])] = -np.inf

    with np.errstate(divide="ignore"):
        log_joint = np.log(prior_arr) + log_likelihood
    if not np.isfinite(log_joint).any():
        raise ValueError(MSG_ZERO_POSTERIOR.format(state=last, remaining=horizon - length))
    from scipy import special

    posterior = np.exp(log_joint - special.logsumexp(log_joint))
    posterior /= posterior.sum()

    n_states = mdp.n_states
    if visitation:
        live = posterior > 0
        dist = np.zeros((n_states, goal_states.size))
        dist[last, live] = 1.0
        future = np.empty((horizon - length + 1, n_states))
        future[0] = dist @ posterior
        visits = np.where(models.terminal, 0.0, dist)
        for t in range(length, horizon):
            policy = models.backup(kept[t + 1])[2]  # (S, G, A)
            flow = (dist[:, :, None] * policy).transpose(0, 2, 1).reshape(-1, goal_states.size)
            self_loop = np.where(models.terminal, dist, 0.0)
            dist = self_loop + models.transpose @ flow
            future[t - length + 1] = dist @ posterior
            visits += np.where(models.terminal, 0.0, dist)
        visits += np.where(models.terminal, dist, 0.0)  # a goal counts once, on arrival
        future_visits = visits @ posterior
    else:
        future = np.zeros((0, n_states))
        future_visits = np.zeros(0)
    return GoalForecast(
        goals=readonly(goal_states),
        prior=readonly(np.array(prior_arr)),
        log_likelihood=readonly(log_likelihood),
        posterior=readonly(posterior),
        future_states=readonly(future),
        future_visits=readonly(future_visits),
        prefix_length=length,
        horizon=horizon,
        temperature=tau,
    )


def forecast_goals(
    mdp: TabularMDP,
    cost: Any,
    prefix: Trajectory,
    goals: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    prior: Any = None,
    miss_cost: float = math.inf,
) -> np.ndarray:
    """Posterior over candidate goals given a partial trajectory (destination prediction).

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,) or (n_states, n_actions)
    prefix : Trajectory
        The path observed so far, ``L <= horizon`` actions from its start state.
    goals : sequence of int, shape (n_goals,)
        Candidate goal states (distinct).
    horizon : int
        The total number of actions allowed from the prefix's start.
    temperature : float, default 1.0
        ``tau > 0``.
    prior : array_like, shape (n_goals,), optional
        ``p(goal)``; uniform by default.
    miss_cost : float, default inf
        Terminal cost of ending anywhere but the goal (after ``horizon`` actions, or in
        another terminal state of the MDP), ``>= 0`` (reaching the goal costs 0 there, so a
        negative value would make missing it cheaper).  ``inf``: the goal must be reached
        within the horizon.  Give a finite value with stochastic dynamics (see Notes).

    Returns
    -------
    ndarray, shape (n_goals,)
        ``p(goal | prefix)``, summing to 1.

    Notes
    -----
    *What a goal is with a finite horizon.*  Goal ``g``'s model is the MaxEnt distribution
    ``p(xi | g) ∝ exp(-cost(xi)/tau)`` over the paths that **reach g within the horizon and
    stop there**: ``g`` is made terminal (absorbing, terminal cost 0) and every other state
    gets terminal cost ``miss_cost = +inf``, so a path that has not arrived after
    ``horizon`` actions has probability 0.  The MDP's own terminal states stay absorbing
    (with terminal cost ``miss_cost``), so a path to ``g`` cannot pass through another
    terminal state.  With stochastic dynamics a hard deadline is (almost always) infeasible,
    since a slip on the last step misses the goal whatever the policy does, so every
    ``V^g`` is ``+inf``: give a finite ``miss_cost``, a soft deadline ("missing the goal
    costs as much as ``miss_cost`` steps").

    *Bayes' rule.*  ``p(g | prefix) ∝ p(g) p(prefix | g)``, where ``p(prefix | g)`` is the
    prefix's marginal under ``g``'s model, ``prod_t pi^g_t(a_t|s_t) P(s_{t+1}|s_t, a_t)``
    (a valid marginal, because the soft policy factorises ``p(xi | g)``; the dynamics terms
    are common to all goals and cancel).  For deterministic dynamics it is Ziebart et al.'s
    ratio form ``exp(-cost(prefix)/tau) Z_g(s_L, L) / Z_g(s_0, 0)``, i.e.
    ``p(g | prefix) ∝ p(g) exp((V^g_0(s_0) - V^g_L(s_L)) / tau)``.  A goal the prefix has
    passed through (and left) has probability 0, and so has a goal that cannot be reached
    from ``s_L`` in the remaining ``horizon - L`` actions.  This is the chapter's
    forecasting use of the model (Sec. 7.4, "Forecasting").

    All goals are solved together, arrays ``(n_states, n_goals)``, in ``O(horizon *
    n_states * n_actions * n_goals)`` time and ``O(n_states * n_actions * n_goals)`` memory.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text('''
    ...     ...
    ...     .S.
    ...     ...
    ... ''')
    >>> cost = grid.cost({"step_length": 1.0})
    >>> corners = [0, 2, 8]                               # top-left, top-right, bottom-right
    >>> prefix = mg.Trajectory([4, 5], [1])               # one step right from the centre
    >>> from maxent_grid.anomaly import forecast_goals   # also mg.forecast_goals
    >>> posterior = forecast_goals(grid.mdp, cost, prefix, corners, horizon=4)
    >>> round(float(posterior.sum()), 12), int(posterior.argmax()) in (1, 2)
    (1.0, True)
    >>> bool(posterior[0] < posterior[1])
    True
    """
    return _forecast(
        mdp, cost, prefix, goals, horizon, temperature, prior, miss_cost, False
    ).posterior


def forecast_visitation(
    mdp: TabularMDP,
    cost: Any,
    prefix: Trajectory,
    goals: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    prior: Any = None,
    miss_cost: float = math.inf,
) -> GoalForecast:
    """Goal posterior and the predicted future visitation map, conditioned on a prefix.

    Parameters
    ----------
    mdp, cost, prefix, goals, horizon, temperature, prior, miss_cost
        As in :func:`forecast_goals`.

    Returns
    -------
    GoalForecast
        ``posterior`` over ``goals``, ``future_states`` ``(horizon - L + 1, n_states)`` and
        the forecast map ``future_visits`` ``(n_states,)``.

    Notes
    -----
    The future is a mixture over goals: ``P(s_t = s | prefix) = sum_g p(g | prefix)
    D^g_t(s)``, where ``D^g`` is the forward visitation of goal ``g``'s model (see
    :func:`forecast_goals`) started at the prefix's last state ``s_L`` at time ``L`` and run
    for the remaining ``horizon - L`` actions with the time-varying policy
    ``pi^g_L .. pi^g_{horizon-1}``.  Because the soft policy is Markov, this is exactly
    ``p(future | prefix)`` under the goal-mixture model (chapter Sec. 7.4, "Forecasting").
    The recursion is ``D_{t+1}(s') = sum_{s,a} D_t(s) pi^g_t(a|s) P(s'|s,a) + [s'
    terminal] D_t(s')``, batched over goals.  Memory ``O((horizon - L) n_states n_goals)``.

    Examples
    --------
    >>> import numpy as np
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import forecast_visitation
    >>> grid = mg.GridWorld.from_text('''
    ...     ...
    ...     .S.
    ...     ...
    ... ''')
    >>> cost = grid.cost({"step_length": 1.0})
    >>> fc = forecast_visitation(grid.mdp, cost, mg.Trajectory([4, 5], [1]), [0, 2, 8],
    ...                          horizon=4)
    >>> fc.future_states.shape, bool(np.allclose(fc.future_states.sum(axis=1), 1.0))
    ((4, 9), True)
    >>> round(float(fc.future_states[-1, [0, 2, 8]].sum()), 12)   # all paths end at a goal
    1.0
    """
    return _forecast(mdp, cost, prefix, goals, horizon, temperature, prior, miss_cost, True)
