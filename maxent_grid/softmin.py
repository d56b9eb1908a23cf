"""The one soft reduction: softmin over actions, and the policy it induces.

For action costs-to-go ``Q(s, .)`` and a temperature ``tau > 0``

.. math::

    V(s) = \\operatorname{softmin}_\\tau Q(s, \\cdot) = -\\tau \\log \\sum_a e^{-Q(s, a)/\\tau},
    \\qquad \\pi(a \\mid s) = e^{(V(s) - Q(s, a))/\\tau},

the "value iteration with the min replaced by log-sum-exp" of the chapter (Sec. 7.2, Markov
structure).  ``tau = 0`` is the exact hard-min limit, with ties split evenly.

Everything is computed in log space around the row minimum, so costs of ``1e6`` and
temperatures of ``1e-6`` neither overflow nor underflow, and the policy is normalised
explicitly so its rows sum to 1 to rounding even when ``Q`` carries rounding error far
larger than ``tau``.  A ``+inf`` entry means "forbidden"; a row with no finite entry has value
``+inf`` and a zero policy row (never NaN).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._validation import as_float_array, check_no_nan, check_temperature

__all__ = ["softmin", "softmin_policy", "TIE_RTOL"]

#: At temperature 0, actions whose ``Q`` is within ``TIE_RTOL * max(1, |min Q|)`` of the row
#: minimum count as tied and share the policy mass evenly.  The tolerance absorbs the rounding
#: of sums of costs taken in different orders (e.g. diagonal and straight moves on a grid).
TIE_RTOL = 1e-10


def _row_min(q_values: np.ndarray) -> np.ndarray:
    """``q_values.min(axis=1)`` of a 2-D array, as a chain of column minima.

    Same values; several times faster than numpy's reduction over a short last axis
    (31 us against 7 us for 819 x 8, 490 us against 56 us for 13107 x 8).
    """
    if q_values.shape[1] == 1:
        return q_values[:, 0].copy()
    row_min = np.minimum(q_values[:, 0], q_values[:, 1])
    for a in range(2, q_values.shape[1]):
        np.minimum(row_min, q_values[:, a], out=row_min)
    return row_min


def _row_sum(weights: np.ndarray) -> np.ndarray:
    """``weights.sum(axis=1)`` of a finite 2-D array, as a matrix-vector product (the same
    sum up to rounding; a reduction over a short last axis is several times slower)."""
    return weights @ np.ones(weights.shape[1])


def _softmin_rows(q_values: np.ndarray, temperature: float) -> tuple[np.ndarray, np.ndarray]:
    """Softmin and policy over the last axis of a 2-D array (trusted input, no checks)."""
    row_min = _row_min(q_values)
    finite = np.isfinite(row_min)
    all_finite = bool(finite.all())
    shift = row_min if all_finite else np.where(finite, row_min, 0.0)
    if temperature == 0.0:
        tol = TIE_RTOL * np.maximum(1.0, np.abs(shift))
        weights = (q_values - shift[:, None] <= tol[:, None]).astype(np.float64)
        if not all_finite:
            weights[~finite] = 0.0
        counts = _row_sum(weights)
        policy = weights / np.where(counts > 0, counts, 1.0)[:, None]
        return row_min, policy
    with np.errstate(over="ignore"):  # gaps beyond float64 (1.7e308 - -1.7e308, or a gap
        # of 1e6 at temperature 2e-308) become -inf here, whose exp is the right 0
        weights = q_values - shift[:, None]
        weights *= -1.0 / temperature
    np.exp(weights, out=weights)
    total = _row_sum(weights)
    if all_finite:
        values = shift - temperature * np.log(total)
        weights /= total[:, None]
        return values, weights
    with np.errstate(divide="ignore"):
        values = shift - temperature * np.log(total)  # total == 0 -> +inf
    weights /= np.where(total > 0, total, 1.0)[:, None]
    return values, weights


def _log_policy_entries(q_rows: np.ndarray, chosen: np.ndarray, temperature: float) -> np.ndarray:
    """``log pi(a | s)`` of the ``chosen`` action of each row of ``Q`` (trusted input,
    ``temperature > 0``), from ``Q`` alone.

    ``log pi_a = -(Q_a - m) / tau - log sum_b exp(-(Q_b - m) / tau)`` with ``m`` the row
    minimum: ``Q_a - m`` is exact for close values, so this keeps its accuracy where the
    form ``(V - Q_a) / tau`` divides the rounding of two large numbers by a small
    temperature (costs 1e6 and temperature 1e-6: ``log 0.5`` came out as -0.6931368).
    Finite where the policy underflows to 0; ``-inf`` for a forbidden action (``Q = inf``)
    and in a row with no finite entry.
    """
    row_min = _row_min(q_rows)
    live = np.isfinite(row_min)
    shift = np.where(live, row_min, 0.0)
    with np.errstate(invalid="ignore"):
        z = (q_rows - shift[:, None]) * (-1.0 / temperature)  # inf entries -> -inf
    z[~live] = -np.inf
    with np.errstate(divide="ignore"):
        log_total = np.log(_row_sum(np.exp(z)))  # >= 0 in a live row (its minimum gives 1)
    out = np.full(q_rows.shape[0], -np.inf)
    pick = z[np.arange(q_rows.shape[0]), chosen]
    out[live] = np.minimum(pick[live] - log_total[live], 0.0)
    return out


def softmin_policy(q_values: Any, temperature: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Soft minimum over the last axis and the Boltzmann policy it induces.

    Parameters
    ----------
    q_values : array_like, shape (..., n_actions)
        Costs-to-go of each action; ``+inf`` marks a forbidden action.
    temperature : float, default 1.0
        ``tau >= 0``.  ``0`` gives the hard minimum and the greedy policy (ties split evenly).

    Returns
    -------
    values : ndarray, shape (...)
        ``-tau log sum_a exp(-Q/tau)``; ``+inf`` where every action is forbidden.
    policy : ndarray, shape (..., n_actions)
        ``exp((V - Q)/tau)``, rows summing to 1, or all zeros where every action is forbidden.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.softmin import softmin_policy
    >>> values, policy = softmin_policy([[0.0, np.log(3.0)]], temperature=1.0)
    >>> bool(np.isclose(values[0], -np.log(1 + 1 / 3)))
    True
    >>> policy.round(3)
    array([[0.75, 0.25]])
    """
    tau = check_temperature(temperature)
    q = as_float_array(q_values, "q_values")
    if q.ndim < 1 or q.shape[-1] < 1:
        raise ValueError(
            f"q_values has shape {q.shape}; need at least one action on the last axis."
        )
    check_no_nan(q, "q_values")
    if np.isneginf(q).any():
        raise ValueError("q_values contains -inf; costs-to-go must be > -inf.")
    lead = q.shape[:-1]
    values, policy = _softmin_rows(np.array(q.reshape(-1, q.shape[-1])), tau)
    return values.reshape(lead), policy.reshape(q.shape)


def softmin(q_values: Any, temperature: float = 1.0) -> np.ndarray:
    """Soft minimum ``-tau log sum_a exp(-Q/tau)`` over the last axis (hard min at ``tau=0``).

    See :func:`softmin_policy` for the conventions.

    Examples
    --------
    >>> from maxent_grid.softmin import softmin
    >>> float(softmin([1.0, 1.0], temperature=1.0))  # two equal options: 1 - log 2
    0.3068528194400547
    """
    return softmin_policy(q_values, temperature)[0]
