"""The temperature limit: MaxEnt at decreasing temperatures and max-margin at 0 (Sec. 7.3)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import check_horizon, check_temperature, readonly
from ..dp import expected_visitation, soft_value_iteration
from ..sampling import trajectory_log_likelihood
from ..trajectories import Trajectory, _as_trajectory_list, check_trajectory
from .functional import fit_max_margin
from .linear import fit_maxent_linear

__all__ = ["TemperatureSweep", "temperature_sweep", "empirical_visits"]


def empirical_visits(n_states: int, trajectories: Sequence[Trajectory]) -> np.ndarray:
    """Average number of visits of each state per trajectory (every state of the path)."""
    items, _ = _as_trajectory_list(list(trajectories))
    counts = np.zeros(n_states)
    for xi in items:
        np.add.at(counts, xi.states, 1.0)
    return counts / len(items)


@dataclass(frozen=True, eq=False)
class TemperatureSweep:
    """One fit per temperature and how well each explains held-out demonstrations.

    Attributes
    ----------
    temperatures : ndarray, shape (n,)
    visitation_error : ndarray, shape (n,)
        L1 distance between the model's expected state visits (at its own temperature,
        started where the held-out demonstrations start) and their empirical visits.
    held_out_nll : ndarray, shape (n,)
        Mean negative log-likelihood of the held-out demonstrations; ``inf`` at temperature
        0 (a deterministic planner gives sub-optimal paths probability 0).
    cost_spread : ndarray, shape (n,)
        ``max - min`` of the learned cost over non-terminal state-actions, divided by the
        temperature (1 at 0): a collapsing cost has a small spread.
    fits : tuple
        The fit results.
    """

    temperatures: np.ndarray
    visitation_error: np.ndarray
    held_out_nll: np.ndarray
    cost_spread: np.ndarray
    fits: tuple


def temperature_sweep(
    mdp: Any,
    features: Any,
    demonstrations: Sequence[Trajectory],
    temperatures: Sequence[float],
    *,
    horizon: int,
    held_out: Sequence[Trajectory],
    terminal_cost: Any = None,
    margin: float = 1.0,
    n_rounds: int = 60,
) -> TemperatureSweep:
    """Fit MaxEnt at each ``temperature > 0`` and max-margin planning at ``0``.

    Shows the chapter's claim (Sec. 7.3, "MaxEnt Relation to Maximum Margin Planning"): with
    sub-optimal demonstrations the ``temperature -> 0`` limit collapses the cost and explains
    held-out behaviour poorly, while MaxEnt stays well fitted.

    ``horizon`` is a finite number of actions: the sweep compares the forms on one
    finite-horizon problem (the stationary forms have their own failure modes at
    temperature 0, e.g. zero-cost cycles of max-margin's collapsed cost).
    """
    horizon = check_horizon(horizon)
    if np.ndim(temperatures) != 1:
        raise TypeError(
            f"temperatures must be a sequence of temperatures, got {temperatures!r}; "
            "write [1.0] for one."
        )
    temps = np.array([check_temperature(t) for t in temperatures], dtype=np.float64)
    if temps.size == 0:
        raise ValueError("temperatures is empty.")
    held, _ = _as_trajectory_list(list(held_out), "held_out")
    for i, xi in enumerate(held):
        check_trajectory(mdp, xi, horizon=horizon, name=f"held_out {i}")
    empirical = empirical_visits(mdp.n_states, held)
    # the model is compared with the held-out paths from where they start
    starts = np.bincount([int(xi.states[0]) for xi in held], minlength=mdp.n_states)
    held_starts = starts / len(held)
    errors, nlls, spreads, fits = [], [], [], []
    live = ~mdp.terminal
    for tau in temps:
        if tau == 0.0:
            fit = fit_max_margin(
                mdp,
                features,
                demonstrations,
                horizon=horizon,
                terminal_cost=terminal_cost,
                margin=margin,
                n_rounds=n_rounds,
            )
            nll = np.inf
        else:
            fit = fit_maxent_linear(
                mdp,
                features,
                demonstrations,
                horizon=horizon,
                temperature=float(tau),
                terminal_cost=terminal_cost,
            )
            sol = soft_value_iteration(
                mdp, fit.cost, horizon=horizon, temperature=float(tau), terminal_cost=terminal_cost
            )
            nll = -float(np.mean(trajectory_log_likelihood(mdp, sol, held)))
        visits = expected_visitation(
            mdp, fit.cost, horizon=horizon, temperature=float(tau), terminal_cost=terminal_cost,
            initial=held_starts,
        ).states  # fmt: skip
        cost = np.asarray(fit.cost)
        cost = cost[live] if cost.ndim == 1 else cost[live].ravel()
        errors.append(float(np.abs(visits - empirical).sum()))
        nlls.append(nll)
        spreads.append(float(np.ptp(cost)) / (tau if tau > 0 else 1.0))
        fits.append(fit)
    return TemperatureSweep(
        readonly(temps),
        readonly(np.array(errors)),
        readonly(np.array(nlls)),
        readonly(np.array(spreads)),
        tuple(fits),
    )
