"""Checks shared by the learners: features, weights, and demonstrations the model can take.

Private to :mod:`maxent_grid.irl`; every public entry point of the learners calls these at
its boundary, so that the messages (module-level constants, which tests and autograders may
match) are the same whichever learner is called.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .._validation import (
    MAX_ABS_COST,
    _refuse_booleans,
    check_features,
    check_horizon_size,  # noqa: F401  (the learners import it from here)
)
from ..dp import _operators, first_exit_support
from ..mdp import TabularMDP
from ..trajectories import Trajectory, _as_trajectory_list

#: Largest magnitude of a feature: feature counts (sums of features along a path) and the
#: gradients built from them overflow float64 beyond it, as path costs do beyond
#: :data:`~maxent_grid._validation.MAX_ABS_COST`.
MAX_ABS_FEATURE = MAX_ABS_COST

#: A demonstration step the model gives probability 0 (``{reason}`` says why).
MSG_DEMO_PROBABILITY_ZERO = (
    "{name} takes action {action} in state {state} at step {step}, which the model gives "
    "probability 0: {reason}. A demonstration must be a path the model can take; check "
    "terminal_cost (+inf forbids a state) and that action's dynamics."
)
#: Why: the action risks (with positive probability) a state with no feasible path.
REASON_RISKY_ACTION = (
    "with positive probability it leads to a state from which every path is forbidden "
    "(e.g. a state whose terminal_cost is +inf)"
)
#: Why: no action of that state is feasible at that step.
REASON_NO_FEASIBLE_ACTION = (
    "no path from state {state} at step {step} is feasible (every action risks, with "
    "positive probability, a state from which every path is forbidden, e.g. one whose "
    "terminal_cost is +inf)"
)
#: Why (first exit): the action risks never reaching a terminal state.
REASON_FIRST_EXIT = (
    "with positive probability it leads to a state from which a terminal state of finite "
    "terminal_cost cannot be reached for sure (the first-exit form gives such states "
    "infinite value)"
)
#: A demonstration with no steps that starts where no path is feasible.
MSG_DEMO_START_INFEASIBLE = (
    "{name} starts in state {state}, from which no path is feasible (infinite value): the "
    "model gives it probability 0."
)


class CostOverflowError(ValueError):
    """A learned cost (or a built-in predictor's prediction) beyond float64's finite
    range: the boosted learners add "after round k ... rescale the features or lower
    step_size" to it, and only to it (a predictor's own ``ValueError`` passes unchanged)."""


def check_feature_array(
    features: Any,
    n_states: int | None = None,
    n_actions: int | None = None,
    name: str = "features",
) -> np.ndarray:
    """Features of shape ``(S, d)`` or ``(S, A, d)``: finite, at least one feature, and no
    entry beyond ``+-MAX_ABS_FEATURE`` (whose sums along a path overflow to inf and NaN).
    """
    phi = check_features(features, n_states, n_actions, name)
    check_feature_values(phi, name)
    return phi


def check_feature_values(phi: np.ndarray, name: str = "features") -> None:
    """At least one feature (a last axis of length >= 1) and magnitudes within
    :data:`MAX_ABS_FEATURE`; ``phi`` is already a finite float array."""
    if phi.shape[-1] == 0:
        raise ValueError(
            f"{name} has shape {phi.shape}: zero features; the last axis (n_features) must "
            "have length >= 1."
        )
    if phi.size and np.abs(phi).max() > MAX_ABS_FEATURE:
        index = tuple(int(i) for i in np.argwhere(np.abs(phi) > MAX_ABS_FEATURE)[0])
        raise ValueError(
            f"{name}[{', '.join(map(str, index))}] == {float(phi[index])!r}: features must lie "
            f"within +-{MAX_ABS_FEATURE:g} (feature counts, sums of features along a path, "
            "overflow float64 beyond; rescale the features)."
        )


def refuse_boolean_weights(value: Any, name: str) -> None:
    """A boolean weight vector is a mask, not weights (as :meth:`GridWorld.cost` says)."""
    _refuse_booleans(value, name, "a weight is a number (one per feature)")


def as_demonstration_list(demonstrations: Any, name: str = "demonstrations") -> list[Trajectory]:
    """A Trajectory, a DemonstrationSet or a sequence of Trajectory, as a list (non-empty)."""
    items, _ = _as_trajectory_list(getattr(demonstrations, "trajectories", demonstrations), name)
    return items


def _pattern(mdp: TabularMDP):
    """The transitions as a csr matrix ``(S * A, S)``, the one the solvers use (cached on
    the MDP): ``P @ unsafe > 0`` exactly where a successor of positive probability is
    unsafe, and :func:`~maxent_grid.dp.first_exit_support` reads the same structure."""
    return _operators(mdp)[0]


def _actions_ok(pattern, allowed: np.ndarray, safe_next: np.ndarray) -> np.ndarray:
    """``(S * A,)``: allowed, and every successor (of positive probability) safe."""
    risky = pattern @ (~safe_next).astype(np.float64)
    return allowed & ~(risky > 0)


def check_demonstrations_feasible(
    mdp: TabularMDP,
    demonstrations: Sequence[Trajectory],
    terminal_cost: np.ndarray,
    *,
    horizon: int | None,
    discount: float,
    cost: np.ndarray | None = None,
    label: str = "",
    what: str = "demonstration",
) -> None:
    """Raise ``ValueError`` if the model gives a demonstration probability 0.

    The model gives a step ``(s_t, a_t)`` probability 0 exactly when ``Q_t(s_t, a_t) =
    +inf``: the action's cost is ``+inf``, or with positive probability it leads to a state
    of infinite value.  Which values are infinite does not depend on the finite costs, only
    on where ``cost`` and ``terminal_cost`` are ``+inf``, the horizon, and the form:

    * finite horizon: ``V_horizon = terminal_cost`` on every state, and a terminal state
      keeps ``V_t = terminal_cost`` at every ``t``;
    * stationary, ``discount < 1``: a terminal state's value is its terminal cost (the
      terminal cost of a non-terminal state plays no part); a non-terminal state's value
      is infinite iff each of its actions risks such a state (the greatest fixed point);
    * first exit (``horizon=None``, ``discount == 1``): infinite outside
      :func:`~maxent_grid.dp.first_exit_support`.

    This is a boolean pass over the transitions' sparsity pattern (one sparse product per
    step), far cheaper than the soft values; the message names the demonstration, the step,
    the state and the action (``label`` prefixes it, ``what`` names the paths).  ``cost``
    of ``None`` means every cost is finite.
    """
    n_states, n_actions = mdp.n_states, mdp.n_actions
    terminal = mdp.terminal
    acts = ~np.repeat(terminal, n_actions)  # rows that take an action
    if cost is None:
        allowed = acts.copy()
    else:
        full = np.broadcast_to(np.asarray(cost).reshape(n_states, -1), (n_states, n_actions))
        allowed = np.isfinite(full).ravel() & acts
    finite_term = np.isfinite(terminal_cost)
    first_exit = horizon is None and discount == 1.0
    # where every value is finite, every step of a valid path has probability > 0
    if not first_exit and np.array_equal(allowed, acts):
        if (finite_term if horizon is not None else finite_term[terminal]).all():
            return
    demos = list(demonstrations)
    lengths = np.array([len(xi) for xi in demos])
    owner = np.repeat(np.arange(len(demos)), lengths)  # every step: its demonstration,
    step = np.concatenate([np.arange(n) for n in lengths])  # its time,
    state = np.concatenate([xi.states[:-1] for xi in demos]).astype(np.int64)  # its state
    flat = state * n_actions + np.concatenate([xi.actions for xi in demos]).astype(np.int64)
    empty = np.flatnonzero(lengths == 0)
    empty_start = np.array([int(demos[i].states[0]) for i in empty], dtype=np.int64)
    failures: list[tuple[int, int, str]] = []  # (demonstration, step, reason)

    def record(at: np.ndarray, ok: np.ndarray, safe: np.ndarray, reason: str) -> None:
        for k in at[~ok[flat[at]]]:
            why = reason if safe[state[k]] else REASON_NO_FEASIBLE_ACTION
            failures.append((int(owner[k]), int(step[k]), why))

    pattern = _pattern(mdp)
    if horizon is not None:
        ends = np.array([int(xi.states[-1]) for xi in demos], dtype=np.int64)
        single = np.diff(pattern.indptr) == 1
        if single[flat].all() and allowed[flat].all() and finite_term[ends].all():
            # Every step has one successor: the demonstration's own rest, of finite cost
            # down to a finite terminal cost, keeps each next value finite.
            return
        by_time = np.argsort(step, kind="stable")  # the steps grouped by time, once
        starts = np.searchsorted(step[by_time], np.arange(horizon + 1))
        safe_next = finite_term.copy()  # V_horizon = terminal_cost on every state
        for t in range(horizon - 1, -1, -1):
            ok = _actions_ok(pattern, allowed, safe_next)
            safe = np.where(terminal, finite_term, ok.reshape(n_states, n_actions).any(axis=1))
            record(by_time[starts[t] : starts[t + 1]], ok, safe, REASON_RISKY_ACTION)
            if np.array_equal(safe, safe_next):
                # a fixed point: every earlier time has the same sets (the recursion does
                # not depend on t), so one more pass records all the earlier steps
                record(by_time[: starts[t]], ok, safe, REASON_RISKY_ACTION)
                break
            safe_next = safe
    else:
        if first_exit:
            cost_mask = np.where(allowed.reshape(n_states, n_actions), 0.0, np.inf)
            safe = first_exit_support(pattern, cost_mask, terminal_cost, terminal)
            reason = REASON_FIRST_EXIT
        else:
            # a terminal state's value is its terminal cost; the rest shrinks to the
            # greatest fixed point (value iteration's), in at most n_states rounds
            safe = np.where(terminal, finite_term, True)
            while True:
                ok = _actions_ok(pattern, allowed, safe)
                new = np.where(terminal, finite_term, ok.reshape(n_states, n_actions).any(axis=1))
                if np.array_equal(new, safe):
                    break
                safe = new
            reason = REASON_RISKY_ACTION
        record(np.arange(step.size), _actions_ok(pattern, allowed, safe), safe, reason)
    # (safe is now the set of states of finite V_0)
    failures += [(int(i), -1, "") for i, s0 in zip(empty, empty_start, strict=True) if not safe[s0]]
    if not failures:
        return
    i, at, reason = min(failures, key=lambda f: (f[0], f[1]))
    xi = demos[i]
    name = f"{label}{what} {i}"
    if at < 0:
        raise ValueError(MSG_DEMO_START_INFEASIBLE.format(name=name, state=int(xi.states[0])))
    s = int(xi.states[at])
    raise ValueError(
        MSG_DEMO_PROBABILITY_ZERO.format(
            name=name,
            action=int(xi.actions[at]),
            state=s,
            step=at,
            reason=reason.format(state=s, step=at),
        )
    )


# ------------------------------------------------------------- overflow-free spreads and norms
def power_of_two_scale(largest: Any) -> np.ndarray:
    """A power of 2 within a factor 2 of ``largest`` (elementwise; 1 where it is 0 or not
    finite): dividing by it is exact, so sums of squares of the scaled values neither
    overflow nor underflow, and scaling the result back gives the same bits as the plain
    computation wherever that one does not overflow."""
    largest = np.asarray(largest, dtype=np.float64)
    usable = np.isfinite(largest) & (largest > 0)
    exponent = np.frexp(np.where(usable, largest, 1.0))[1]
    return np.where(usable, np.ldexp(1.0, exponent - 1), 1.0)


def scaled_std(values: np.ndarray, axis: int = 0, ddof: int = 1) -> np.ndarray:
    """``values.std(axis=axis, ddof=ddof)`` computed on the values divided by a power of 2
    near each column's largest magnitude, then scaled back: no overflow for values up to
    ``1e300`` (whose squares are beyond float64), the same bits as the plain ``std``
    elsewhere."""
    scale = power_of_two_scale(np.abs(values).max(axis=axis, initial=0.0))
    scale_b = np.expand_dims(scale, axis)
    return (values / scale_b).std(axis=axis, ddof=ddof) * scale


def stable_norm(values: Any) -> float:
    """``numpy.linalg.norm(values)`` (the L2 norm) computed on the values divided by a
    power of 2 near their largest magnitude: finite for every finite input whose norm is
    finite, the same bits as ``numpy.linalg.norm`` where that one does not overflow."""
    array = np.asarray(values, dtype=np.float64)
    scale = float(power_of_two_scale(np.abs(array).max(initial=0.0)))
    return float(np.linalg.norm(array / scale) * scale)


def unique_rows(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a 2-D float array, sorted, and where each row went.

    The same as ``np.unique(flat, axis=0, return_inverse=True)`` (rows in lexicographic
    order, first column first; ``rows[inverse] == flat``), by one ``np.lexsort`` over the
    columns.  numpy's version sorts the rows as opaque records: 8.8 s for the 6.4 million
    state-action rows of a 1000 x 1000 8-connected grid, against about 1 s here.
    """
    n = flat.shape[0]
    if n == 0:
        return flat.copy(), np.zeros(0, dtype=np.intp)
    order = np.lexsort(flat.T[::-1])  # the last key is the primary one: column 0
    ordered = flat[order]
    starts = np.empty(n, dtype=bool)
    starts[0] = True
    np.any(ordered[1:] != ordered[:-1], axis=1, out=starts[1:])
    inverse = np.empty(n, dtype=np.intp)
    inverse[order] = np.cumsum(starts) - 1
    return ordered[starts], inverse
