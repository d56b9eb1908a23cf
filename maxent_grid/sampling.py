"""Sampling trajectories from a policy, and exact trajectory likelihoods.

Sampling is ancestral: ``a_t ~ pi_t(. | s_t)``, then ``s_{t+1} ~ P(. | s_t, a_t)``, the
"ancestral sampling procedure" the chapter describes once the backward pass has turned the
undirected model into a directed one (Sec. 7.2).  All ``n`` trajectories advance together, so
the only Python loop is over time.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ._validation import (
    check_cost,
    check_discount,
    check_flag,
    check_horizon,
    check_horizon_size,
    check_memory,
    check_rng,
    check_scalar,
    check_temperature,
    check_terminal_cost,
    memory_error,
)
from .dp import (
    SoftSolution,
    _backup,
    _backup_rows,
    _check_checkpoint_memory,
    _check_initial,
    _check_mdp,
    _check_policy,
    _compiled_backend,
    _operators,
    _policies_forward,
)
from .mdp import TabularMDP
from .softmin import _log_policy_entries
from .trajectories import (
    Trajectory,
    _as_trajectory_list,
    check_trajectory,
    step_probabilities,
)

__all__ = ["sample_from_cost", "sample_trajectories", "trajectory_log_likelihood"]


def _sample_rows(probabilities: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Inverse-CDF sampling of one category per row."""
    cdf = np.cumsum(probabilities, axis=1)
    cdf /= cdf[:, -1:]
    index = (cdf < uniforms[:, None]).sum(axis=1)
    return np.minimum(index, probabilities.shape[1] - 1)


#: Columns of the path arrays allocated at first; they double as paths run longer.
FIRST_WIDTH = 64


#: Above this many bytes of full soft solution (V, Q and the policy of every step), the
#: functions that sample from a cost they solve themselves (sampled LEARCH rounds, sampled
#: gradient diagnostics) draw their paths with :func:`sample_from_cost` instead: the same
#: paths for the same rng, about three backups per step rather than one (512 x 512 at
#: horizon 1024 would need 27 GiB).
SAMPLE_SOLUTION_BUDGET = 1536 * 2**20


def solution_bytes(mdp: TabularMDP, horizon: int) -> int:
    """Bytes of a full finite-horizon soft solution: ``V`` (H + 1, S), ``Q`` and ``pi``
    (H, S, A), float64."""
    return 8 * ((horizon + 1) * mdp.n_states + 2 * horizon * mdp.n_states * mdp.n_actions)


def paths_bytes(n: int, steps: int) -> tuple[int, int]:
    """``(bytes, width)``: what the sampler allocates at first for ``n`` paths of up to
    ``steps`` steps, its ``(n, width + 1)`` states and ``(n, width)`` actions
    (``width = min(steps, 64)``) and per-path bookkeeping, ``8 n (2 width + 6)`` bytes.
    The callers that sample many paths check it against the memory first."""
    width = min(steps, FIRST_WIDTH)
    return 8 * n * (2 * width + 6), width


def _check_paths_memory(n: int, steps: int) -> None:
    """Refuse ``n`` paths whose first ``(n, min(steps, 64))`` state and action arrays (and
    per-path bookkeeping) would not fit in memory, naming ``n``."""
    n_bytes, width = paths_bytes(n, steps)
    check_memory(n_bytes, "n", n, f"the arrays of {n} paths ({width} steps each, at first)")


def sample_trajectories(
    mdp: TabularMDP,
    policy: Any,
    n: int,
    rng: Any,
    *,
    horizon: int | None = None,
    initial: Any = None,
) -> list[Trajectory]:
    """Draw ``n`` trajectories by ancestral sampling.

    Parameters
    ----------
    mdp : TabularMDP
    policy : array_like or SoftSolution
        Time-varying ``(H, S, A)`` or stationary ``(S, A)``.
    n : int
        Number of trajectories.
    rng : int or numpy.random.Generator
        The only source of randomness; the same seed gives the same trajectories.
    horizon : int, optional
        Required for a stationary policy; must match a time-varying one.
    initial : array_like, shape (n_states,), optional
        Start distribution (defaults to ``mdp.initial``).

    Returns
    -------
    list of Trajectory
        Each of ``horizon`` steps, or fewer if it reached a terminal state (where it ends).

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4,
    ...                               temperature=0.0)
    >>> mg.sample_trajectories(grid.mdp, sol, 1, rng=0)[0].states
    array([0, 1, 2])
    """
    mdp = _check_mdp(mdp)
    pol = _check_policy(policy, mdp)
    n = int(check_scalar(n, "n", kind=int, min_value=1))
    generator = check_rng(rng)
    dist0 = _check_initial(initial, mdp)
    if pol.ndim == 3:
        steps = pol.shape[0]
        if horizon is not None and check_horizon(horizon) != steps:
            raise ValueError(f"horizon == {horizon} but the policy has {steps} time steps.")
    else:
        if horizon is None:
            raise TypeError("horizon is required to sample from a stationary policy.")
        steps = check_horizon(horizon)

    _check_paths_memory(n, steps)
    if pol.ndim == 3:
        policies = ((t, pol[t]) for t in range(steps))
    else:
        policies = ((t, pol) for t in range(steps))
    return _sample(mdp, policies, steps, n, generator, dist0)


def _sample(
    mdp: TabularMDP,
    policies: Iterable[tuple[int, np.ndarray]],
    steps: int,
    n: int,
    generator: np.random.Generator,
    dist0: np.ndarray,
) -> list[Trajectory]:
    """Ancestral sampling of ``n`` paths; ``policies`` yields ``(t, pi_t)`` in time order
    (consumed only while some path is still running)."""
    # Columns are added as the paths go (doubling): memory follows the longest path drawn,
    # not ``steps``, which for a first-exit model is only a cap.
    width = min(steps, FIRST_WIDTH)
    try:
        states = np.empty((n, width + 1), dtype=np.int64)
        actions = np.full((n, width), -1, dtype=np.int64)
        lengths = np.full(n, steps, dtype=np.int64)
    except MemoryError:
        raise memory_error(paths_bytes(n, steps)[0], "n", n, f"the arrays of {n} paths") from None
    # the start states by inverse CDF, as _sample_rows draws them, from one (S,) CDF
    # instead of n copies of it (the same cumulative sums, so the same states)
    cdf = np.cumsum(dist0)
    cdf /= cdf[-1:]
    current = np.minimum(np.searchsorted(cdf, generator.random(n), side="left"), cdf.size - 1)
    current = current.astype(np.int64)
    states[:, 0] = current
    alive = ~mdp.terminal[current]
    lengths[~alive] = 0
    for t, pol_t in policies:
        if not alive.any():
            break
        if t == width:
            extra = min(width, steps - width)
            try:
                states = np.concatenate([states, np.empty((n, extra), dtype=np.int64)], axis=1)
                actions = np.concatenate([actions, np.full((n, extra), -1, dtype=np.int64)], axis=1)
            except MemoryError:
                raise memory_error(
                    16 * n * (width + extra),
                    "horizon",
                    steps,
                    f"the arrays of {n} paths that are still running after {width} steps",
                    "; give a smaller horizon (or fewer paths)",
                ) from None
            width += extra
        idx = np.flatnonzero(alive)
        here = current[idx]
        rows = pol_t[here]
        if (rows.sum(axis=1) <= 0).any():
            bad = int(here[np.argmax(rows.sum(axis=1) <= 0)])
            raise ValueError(
                f"sampling reached state {bad} at time {t}, where the policy row is all zeros "
                "(no allowed action)."
            )
        act = _sample_rows(rows, generator.random(idx.size))
        slot = _sample_rows(mdp.probabilities[here, act], generator.random(idx.size))
        nxt = mdp.successors[here, act, slot].astype(np.int64)
        actions[idx, t] = act
        states[idx, t + 1] = nxt
        current[idx] = nxt
        ended = mdp.terminal[nxt]
        lengths[idx[ended]] = t + 1
        alive[idx[ended]] = False
    return [Trajectory(states[i, : lengths[i] + 1], actions[i, : lengths[i]]) for i in range(n)]


class _PolicyRows:
    """``pi_t``'s rows computed from ``V_{t+1}`` on demand, for the compiled values of
    :func:`sample_from_cost`: ``rows[states]`` is ``pi_t[states]`` of the numpy backup of
    those values, to rounding (:func:`~maxent_grid.dp._backup_rows`)."""

    def __init__(self, matrix, cost, temperature, discount, terminal, terminal_cost) -> None:
        self.parts = (matrix, cost, temperature, discount, terminal, terminal_cost)
        self.next_values: np.ndarray | None = None

    def each(self, values: Iterable[tuple[int, np.ndarray]]):
        """``(t, self)`` for each ``(t, V_{t+1})`` of ``values``, set to that step."""
        for t, next_values in values:
            self.next_values = next_values
            yield t, self

    def __getitem__(self, states: np.ndarray) -> np.ndarray:
        matrix, cost, tau, gamma, terminal, c_term = self.parts
        unique, inverse = np.unique(states, return_inverse=True)
        _, _, policy = _backup_rows(
            matrix, cost, self.next_values, tau, gamma, terminal, c_term, unique
        )
        return policy[inverse]


def sample_from_cost(
    mdp: TabularMDP,
    cost: Any,
    n: int,
    rng: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    initial: Any = None,
    checkpoint_every: int | None = None,
    backend: str = "auto",
) -> list[Trajectory]:
    """Sample ``n`` paths of the soft-optimal (MaxEnt) model of ``cost``, in little memory.

    The same paths, for the same ``rng``, as
    ``sample_trajectories(mdp, soft_value_iteration(mdp, cost, horizon=..., ...), n, rng)``,
    but without the ``(H, S, A)`` arrays of a full solution: the backward pass keeps values
    at checkpoints and recomputes each stretch of policies just before the paths need it
    (as :func:`~maxent_grid.expected_visitation` does), so a 512 x 512 map with horizon
    1322 takes a few hundred MB instead of 20 GB, for one extra backup per step.

    Parameters
    ----------
    mdp, cost, horizon, temperature, discount, terminal_cost
        As in :func:`~maxent_grid.soft_value_iteration` (a finite horizon only).
    n, rng, initial
        As in :func:`sample_trajectories`.
    checkpoint_every : int, optional
        Spacing of the stored values (default: every step if they fit 256 MiB, else
        ``ceil(sqrt(horizon))``; with the compiled backend, every step if they fit 1.5 GiB,
        which recomputes nothing, else the spacing of least memory,
        :func:`maxent_grid._kernels.plan_segments`).
    backend : {"auto", "numpy", "numba"}, default "auto"
        Where the backups run, as in :func:`~maxent_grid.expected_visitation`: ``"numba"``
        computes every ``V_t`` in the compiled kernels and each step's policy rows at the
        paths' states from ``V_{t+1}`` (3.5x faster at 256 x 256, 8x at 512 x 512; ``V``
        agrees with ``"numpy"`` to rounding, so the paths are the same unless a uniform
        draw falls within rounding of a boundary between two outcomes).  ``"auto"`` takes it
        on large problems only (``n_states * n_actions * horizon >= 2**25``).  The promise
        of the same paths as :func:`sample_trajectories` is that of ``backend="numpy"``.

    Returns
    -------
    list of Trajectory

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> cost = grid.cost({"step_length": 1.0})
    >>> a = mg.sample_from_cost(grid.mdp, cost, 3, rng=1, horizon=4, checkpoint_every=2)
    >>> sol = mg.soft_value_iteration(grid.mdp, cost, horizon=4)
    >>> a == mg.sample_trajectories(grid.mdp, sol, 3, rng=1)
    True
    """
    mdp = _check_mdp(mdp)
    steps = check_horizon(horizon)
    tau = check_temperature(temperature)
    gamma = check_discount(discount)
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    n = int(check_scalar(n, "n", kind=int, min_value=1))
    generator = check_rng(rng)
    dist0 = _check_initial(initial, mdp)
    if checkpoint_every is not None:
        checkpoint_every = int(
            check_scalar(checkpoint_every, "checkpoint_every", kind=int, min_value=1)
        )
    compiled = _compiled_backend(mdp, steps, backend, "sample_from_cost")
    _check_checkpoint_memory(steps, mdp.n_states, mdp.n_actions, checkpoint_every)
    check_horizon_size(steps, mdp.n_states, mdp.n_actions)  # the work: 2**44 entries
    _check_paths_memory(n, steps)
    matrix, _, terminal_index = _operators(mdp)
    if compiled:
        from . import _kernels

        values = _kernels.forward_values(mdp, cost_arr, c_term, steps, tau, gamma, checkpoint_every)
        rows = _PolicyRows(matrix, cost_arr, tau, gamma, mdp.terminal, c_term)
        return _sample(mdp, rows.each(values), steps, n, generator, dist0)

    def backup(next_values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _backup(matrix, cost_arr, next_values, tau, gamma, terminal_index, c_term)

    values0, policies = _policies_forward(
        backup, c_term, steps, mdp.n_states, mdp.n_actions, checkpoint_every
    )
    del values0  # (not needed: the paths start where the rng puts them)
    return _sample(mdp, policies, steps, n, generator, dist0)


def _log_policy(solution: SoftSolution, xi: Trajectory) -> np.ndarray:
    """``log pi_t(a_t | s_t)`` per step, in log space from ``Q``
    (:func:`~maxent_grid.softmin._log_policy_entries`).

    Taking ``log`` of the stored policy would underflow to ``-inf`` for improbable but
    possible moves at low temperature; the log-space form does not.
    """
    t = np.arange(len(xi))
    s, a = xi.states[:-1], xi.actions
    if solution.horizon is None:
        q_rows, policy = solution.q_values[s], solution.policy[s, a]
    else:
        q_rows, policy = solution.q_values[t, s], solution.policy[t, s, a]
    if solution.temperature == 0.0:
        with np.errstate(divide="ignore"):
            return np.log(policy.astype(np.float64))
    # in float64 whatever the solution's dtype: a float32 Q divided by a small temperature
    # would overflow (Q = 1e33 at tau = 1e-6)
    return _log_policy_entries(q_rows.astype(np.float64), a, solution.temperature)


def trajectory_log_likelihood(
    mdp: TabularMDP,
    solution: SoftSolution,
    trajectory: Trajectory | Sequence[Trajectory],
    *,
    include_dynamics: bool = True,
) -> float | np.ndarray:
    """Exact ``log p(xi | s_0)`` under a MaxEnt solution.

    .. math::

        \\log p(\\xi \\mid s_0) = \\sum_t \\log \\pi_t(a_t \\mid s_t)
                                 + \\sum_t \\log P(s_{t+1} \\mid s_t, a_t)

    With deterministic dynamics the second sum is 0 and, for ``discount == 1``, this equals
    ``-cost(xi)/tau - log Z(s_0)`` (chapter Sec. 7.4); with stochastic dynamics it is the
    causal likelihood of the maximum causal entropy model.  A trajectory shorter than the
    horizon that does not end in a terminal state is scored as a prefix (its marginal
    probability).

    Parameters
    ----------
    mdp : TabularMDP
    solution : SoftSolution
        From :func:`soft_value_iteration` on ``mdp``.
    trajectory : Trajectory or sequence of Trajectory
    include_dynamics : bool, default True
        Whether to add the transition log-probabilities (``False`` gives the policy part
        ``sum_t log pi_t(a_t|s_t)`` only).  ``True`` or ``False``: the string ``"False"``
        is refused, not read as true.

    Returns
    -------
    float, or ndarray of shape (N,) for a sequence; ``-inf`` for a path the policy never
    takes (e.g. a non-optimal move at temperature 0) and for one that ends where
    ``V = +inf`` (a start with no allowed path, a forbidden terminal state).

    Examples
    --------
    >>> import numpy as np
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=2)
    >>> xi = mg.Trajectory([0, 1, 2], [1, 1])   # right, right
    >>> bool(np.isclose(mg.trajectory_log_likelihood(grid.mdp, sol, xi),
    ...                 -2.0 - sol.log_partition[0]))
    True
    """
    mdp = _check_mdp(mdp)
    if not isinstance(solution, SoftSolution):
        raise TypeError(f"solution must be a SoftSolution, got {type(solution).__name__}.")
    if solution.policy.shape[-2:] != (mdp.n_states, mdp.n_actions):
        raise ValueError(
            f"solution has policy shape {solution.policy.shape}, which does not match the MDP "
            f"({mdp.n_states} states, {mdp.n_actions} actions)."
        )
    include_dynamics = check_flag(include_dynamics, "include_dynamics")
    items, single = _as_trajectory_list(trajectory, "trajectory")
    out = np.empty(len(items))
    for i, xi in enumerate(items):
        check_trajectory(
            mdp, xi, horizon=solution.horizon, name="trajectory" if single else f"trajectory {i}"
        )
        values = solution.values if solution.values.ndim == 1 else solution.values[len(xi)]
        if values[int(xi.states[-1])] == np.inf:
            # No allowed completion (or a forbidden terminal state): probability 0.  After
            # a step the policy already says so; for a path of no steps it is the only factor.
            out[i] = -np.inf
            continue
        if len(xi) == 0:
            out[i] = 0.0
            continue
        total = float(_log_policy(solution, xi).sum())
        with np.errstate(divide="ignore"):
            if include_dynamics:
                total += float(np.log(step_probabilities(mdp, xi)).sum())
        out[i] = total
    return float(out[0]) if single else out
