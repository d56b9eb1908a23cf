"""Trajectories, their costs and feature counts (CONVENTIONS.md, "Trajectories and costs").

A trajectory ``xi = (s_0, a_0, s_1, ..., a_{L-1}, s_L)`` holds ``L + 1`` states and ``L``
actions.  Its cost is ``sum_{t<L} discount**t c(s_t, a_t) + discount**L c_T(s_L)``; a path that
reaches a terminal state ends there and pays that state's terminal cost.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._validation import (
    FrozenArrays,
    as_float_array,
    check_cost,
    check_discount,
    check_features,
    check_horizon,
    check_terminal_cost,
    cost_steps,
    readonly,
)
from .mdp import TabularMDP, check_mdp

__all__ = [
    "Trajectory",
    "check_trajectory",
    "trajectory_cost",
    "feature_counts",
    "expected_feature_counts",
]


#: Indices are stored as int64: values outside ``[-2**63, 2**63)`` cannot be indices.
_INT64_BOUND = 2**63


def _out_of_int64(name: str, value: Any) -> ValueError:
    return ValueError(f"{name} holds {value!r}, beyond the int64 range of indices.")


def _as_index_array(value: Any, name: str) -> np.ndarray:
    # booleans are not indices: [True, False] would silently become states [1, 0]
    if isinstance(value, list | tuple) and any(isinstance(v, bool | np.bool_) for v in value):
        raise TypeError(f"{name} must hold integers, got a boolean.")
    array = np.asarray(value)
    if array.ndim != 1:
        raise ValueError(f"{name} has shape {array.shape}, expected a 1-D sequence of integers.")
    if array.size == 0:
        return np.zeros(0, dtype=np.int64)
    if array.dtype == bool:
        raise TypeError(f"{name} must hold integers, got dtype bool.")
    if array.dtype == object:
        # numpy keeps Python integers beyond int64 (and mixtures) as objects
        items = array.tolist()
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in items):
            raise TypeError(f"{name} must hold integers, got dtype object.")
        big = [v for v in items if not -_INT64_BOUND <= v < _INT64_BOUND]
        if big:
            raise _out_of_int64(name, big[0])
        return np.array(items, dtype=np.int64)
    if not np.issubdtype(array.dtype, np.integer):
        if array.dtype.kind != "f" or not np.all(np.isfinite(array)):
            raise TypeError(f"{name} must hold integers, got dtype {array.dtype}.")
        if not np.all(np.mod(array, 1) == 0):
            raise TypeError(f"{name} must hold integers, got non-integral values.")
        # an integral float such as 1e20 (or 2**63, which [0, 2**63] becomes) overflows the
        # cast to int64: numpy warns and makes it negative
        big = (array < -_INT64_BOUND) | (array >= _INT64_BOUND)
        if big.any():
            raise _out_of_int64(name, float(array[np.argmax(big)]))
    elif array.dtype == np.uint64 and (array >= _INT64_BOUND).any():
        raise _out_of_int64(name, int(array[np.argmax(array >= _INT64_BOUND)]))
    return array.astype(np.int64)


@dataclass(frozen=True, eq=False)
class Trajectory(FrozenArrays):
    """A state-action path ``(s_0, a_0, ..., a_{L-1}, s_L)``.

    Parameters
    ----------
    states : array_like of int, shape (L + 1,)
    actions : array_like of int, shape (L,)

    Examples
    --------
    >>> import maxent_grid as mg
    >>> xi = mg.Trajectory(states=[0, 1, 2], actions=[1, 1])
    >>> len(xi)
    2
    """

    states: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        states = _as_index_array(self.states, "states")
        actions = _as_index_array(self.actions, "actions")
        if states.size != actions.size + 1:
            raise ValueError(
                f"a trajectory needs len(states) == len(actions) + 1, got {states.size} states "
                f"and {actions.size} actions."
            )
        for which, values in (("states", states), ("actions", actions)):
            if (values < 0).any():
                t = int(np.argmax(values < 0))
                raise ValueError(
                    f"{which} must be non-negative indices, got {int(values[t])} at position {t}."
                )
        object.__setattr__(self, "states", readonly(states))
        object.__setattr__(self, "actions", readonly(actions))

    def __len__(self) -> int:
        """The number of actions ``L``."""
        return int(self.actions.size)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Trajectory):
            return NotImplemented
        return np.array_equal(self.states, other.states) and np.array_equal(
            self.actions, other.actions
        )

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return f"Trajectory(states={self.states.tolist()}, actions={self.actions.tolist()})"


def _as_trajectory_list(
    trajectories: Any, name: str = "trajectories"
) -> tuple[list[Trajectory], bool]:
    """Return ``(list, was_single)``; accepts a Trajectory or a sequence of them."""
    if isinstance(trajectories, Trajectory):
        return [trajectories], True
    if not isinstance(trajectories, Sequence) or isinstance(trajectories, str | bytes):
        raise TypeError(
            f"{name} must be a Trajectory or a sequence of Trajectory, "
            f"got {type(trajectories).__name__}."
        )
    items = list(trajectories)
    if not items:
        raise ValueError(f"{name} is empty; need at least one trajectory.")
    for i, item in enumerate(items):
        if not isinstance(item, Trajectory):
            raise TypeError(f"{name}[{i}] must be a Trajectory, got {type(item).__name__}.")
    return items, False


def check_trajectory(
    mdp: TabularMDP,
    trajectory: Trajectory,
    *,
    horizon: int | None = None,
    name: str = "trajectory",
) -> None:
    """Raise ``ValueError`` unless ``trajectory`` is possible under ``mdp``.

    Checks state and action ranges, that no action is taken from a terminal state, that every
    step has non-zero transition probability, and (if given) that ``len(trajectory) <=
    horizon``.  The message names the trajectory and the step.

    Parameters
    ----------
    mdp : TabularMDP
    trajectory : Trajectory
    horizon : int, optional
        An integer in ``1..2**63 - 1`` (:func:`~maxent_grid._validation.check_horizon`): a
        float, ``nan`` or ``inf`` is a ``TypeError``, not a bound.
    name : str, default "trajectory"
        How the messages name the trajectory.

    Raises
    ------
    TypeError
        If ``mdp`` is not a TabularMDP, ``trajectory`` not a Trajectory or ``horizon`` not
        an integer (or None).
    ValueError
        For an impossible trajectory, or a ``horizon`` below 1 or beyond int64.
    """
    mdp = check_mdp(mdp)
    if not isinstance(trajectory, Trajectory):
        raise TypeError(f"{name} must be a Trajectory, got {type(trajectory).__name__}.")
    horizon = check_horizon(horizon, allow_none=True)  # an integer >= 1, or None
    states, actions = trajectory.states, trajectory.actions
    if (states >= mdp.n_states).any():
        t = int(np.argmax(states >= mdp.n_states))
        raise ValueError(
            f"{name}: state {int(states[t])} at step {t} is out of range 0..{mdp.n_states - 1}."
        )
    if (actions >= mdp.n_actions).any():
        t = int(np.argmax(actions >= mdp.n_actions))
        raise ValueError(
            f"{name}: action {int(actions[t])} at step {t} is out of range 0..{mdp.n_actions - 1}."
        )
    if horizon is not None and len(trajectory) > horizon:
        raise ValueError(f"{name} has {len(trajectory)} steps, more than horizon == {horizon}.")
    if len(trajectory) == 0:
        return
    # the first impossible step is reported, whichever its kind
    from_terminal = mdp.terminal[states[:-1]]
    impossible = from_terminal | (step_probabilities(mdp, trajectory) <= 0)
    if impossible.any():
        t = int(np.argmax(impossible))
        if from_terminal[t]:
            raise ValueError(
                f"{name}: step {t} takes an action in terminal state {int(states[t])}; "
                "a path that reaches a terminal state ends there."
            )
        raise ValueError(
            f"{name}: step {t} moves from state {int(states[t])} to {int(states[t + 1])} with "
            f"action {int(actions[t])}, which the dynamics give probability 0 "
            "(e.g. through a wall or off the grid)."
        )


def step_probabilities(mdp: TabularMDP, trajectory: Trajectory) -> np.ndarray:
    """``P(s_{t+1} | s_t, a_t)`` for every step, shape ``(L,)`` (indices must be in range)."""
    s, a, nxt = trajectory.states[:-1], trajectory.actions, trajectory.states[1:]
    match = mdp.successors[s, a] == nxt[:, None]
    return (mdp.probabilities[s, a] * match).sum(axis=1)


def trajectory_cost(
    mdp: TabularMDP,
    cost: Any,
    trajectory: Trajectory | Sequence[Trajectory],
    *,
    terminal_cost: Any = None,
    discount: float = 1.0,
) -> float | np.ndarray:
    """``cost(xi) = sum_t discount**t c(s_t, a_t) + discount**L c_T(s_L)``.

    Parameters
    ----------
    mdp : TabularMDP
    cost : array_like, shape (n_states,), (n_states, n_actions) or (H, n_states, n_actions)
        A 3-D cost is time-varying: step ``t`` pays ``cost[t, s_t, a_t]``, as in
        :func:`~maxent_grid.soft_value_iteration`; trajectories may not be longer than
        ``H`` steps.
    trajectory : Trajectory or sequence of Trajectory
    terminal_cost : array_like, shape (n_states,), optional
        Paid at the last state (defaults to 0).
    discount : float, default 1.0

    Returns
    -------
    float, or ndarray of shape (N,) for a sequence.
    """
    mdp = check_mdp(mdp)
    items, single = _as_trajectory_list(trajectory, "trajectory")
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions, steps=cost_steps(cost))
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    gamma = check_discount(discount)
    out = np.empty(len(items))
    for i, xi in enumerate(items):
        name = f"trajectory {i}" if not single else "trajectory"
        check_trajectory(mdp, xi, name=name)
        steps = len(xi)
        running = 0.0
        if cost_arr.ndim == 3 and steps > cost_arr.shape[0]:
            raise ValueError(
                f"{name} takes {steps} action{'s' if steps != 1 else ''}, but the "
                "time-varying cost covers "
                f"{cost_arr.shape[0]} (its first axis): give a cost for every step."
            )
        if steps:
            if cost_arr.ndim == 3:
                paid = cost_arr[np.arange(steps), xi.states[:-1], xi.actions]
            else:
                paid = cost_arr[xi.states[:-1], xi.actions]
            running = float(gamma ** np.arange(steps) @ paid)
        out[i] = running + gamma**steps * float(c_term[xi.states[-1]])
    return float(out[0]) if single else out


def feature_counts(
    features: Any,
    trajectories: Trajectory | Sequence[Trajectory],
    *,
    discount: float = 1.0,
) -> np.ndarray:
    """Empirical feature counts ``phi(xi) = sum_t discount**t phi(s_t, a_t)``.

    Parameters
    ----------
    features : array_like, shape (n_states, n_features) or (n_states, n_actions, n_features)
    trajectories : Trajectory or sequence of Trajectory
    discount : float, default 1.0

    Returns
    -------
    ndarray of shape (n_features,) for one trajectory, (N, n_features) for a sequence.
        The terminal state contributes nothing (it takes no action).

    Examples
    --------
    >>> import numpy as np
    >>> import maxent_grid as mg
    >>> phi = np.eye(3)                       # one indicator feature per state
    >>> mg.feature_counts(phi, mg.Trajectory([0, 1, 2], [1, 1]))
    array([1., 1., 0.])
    """
    phi = check_features(features)
    items, single = _as_trajectory_list(trajectories)
    gamma = check_discount(discount)
    out = np.zeros((len(items), phi.shape[-1]))
    for i, xi in enumerate(items):
        if xi.states.max() >= phi.shape[0] or (
            phi.ndim == 3 and len(xi) and xi.actions.max() >= phi.shape[1]
        ):
            raise ValueError(
                f"trajectory {i} indexes a state or action beyond features of shape {phi.shape}."
            )
        if len(xi) == 0:
            continue
        s = xi.states[:-1]
        rows = phi[s] if phi.ndim == 2 else phi[s, xi.actions]
        out[i] = (gamma ** np.arange(len(xi))) @ rows
    return out[0] if single else out


def expected_feature_counts(features: Any, visitation: Any) -> np.ndarray:
    """Model feature counts ``sum_{t,s,a} rho_t(s, a) phi(s, a)``.

    Parameters
    ----------
    features : array_like, shape (n_states, n_features) or (n_states, n_actions, n_features)
    visitation : Visitation, ExpectedVisitation, or array of shape (n_states, n_actions) or
        (horizon, n_states, n_actions)
        State-action visitation; a time axis is summed over.

    Returns
    -------
    ndarray, shape (n_features,)
    """
    phi = check_features(features)
    rho = getattr(visitation, "state_actions", visitation)
    rho = as_float_array(rho, "visitation")
    if rho.ndim == 3:
        rho = rho.sum(axis=0)
    if (
        rho.ndim != 2
        or rho.shape[0] != phi.shape[0]
        or (phi.ndim == 3 and rho.shape[1] != phi.shape[1])
    ):
        raise ValueError(
            f"visitation has shape {rho.shape}, which does not match features of shape "
            f"{phi.shape} (expected (n_states, n_actions) with matching n_states)."
        )
    if not np.isfinite(rho).all() or (rho < 0).any():
        bad = "a NaN" if np.isnan(rho).any() else "an inf" if np.isinf(rho).any() else "a negative"
        raise ValueError(
            f"visitation contains {bad} entry; expected visit counts are finite and "
            "non-negative (a state_actions array or a Visitation result)."
        )
    if phi.ndim == 2:
        return rho.sum(axis=1) @ phi
    return np.tensordot(rho, phi, axes=([0, 1], [0, 1]))
