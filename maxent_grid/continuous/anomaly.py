"""k-sigma anomaly tests under the Laplace approximation (chapter Sec. 7.4).

"Refined estimates via Laplace Approximation": the Gaussian approximation tells "how many
standard deviations a particular control variable is from the expected (mode/mean)
control", so plans that are, say, ``k`` standard deviations away on one control or state
axis can be flagged; "if we have a robotic system with a clear longitudinal control mode,
we can identify points that are 3 sigma away in negative longitudinal control. Such
anomalies (hard deceleration) can be important to identify."

* :func:`control_deviations` computes the z-scores of demonstrated controls, either
  *conditional* on the demonstrated state (the Gaussian policy
  ``N(u_bar_t + k_t + K_t (x_t - x_bar_t), temperature Quu_t^-1)``, the default: it judges
  each action given where the agent was) or against the *marginal* Gaussian of ``u_t``.
* :func:`detect_control_anomalies` flags the steps beyond ``k`` sigma on one control axis,
  on one side (``"lower"`` for hard braking on the acceleration axis) or both.
* :func:`state_deviations` gives the z-scores of demonstrated states against the Gaussian
  marginals of the state variables ("test how far wrong our current model is on any
  individual state variable").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import (
    FrozenArrays,
    check_flag,
    check_scalar,
    check_temperature,
    readonly,
)
from . import _lq
from ._checks import as_real_array, check_finite, check_int
from .ddp import ILQRResult
from .lqr import SoftLQRResult

__all__ = [
    "ControlDeviations",
    "ControlAnomalies",
    "control_deviations",
    "detect_control_anomalies",
    "state_deviations",
    "SIDES",
]

#: Which tail(s) :func:`detect_control_anomalies` flags.
SIDES = ("lower", "upper", "both")


@dataclass(frozen=True, eq=False)
class ControlDeviations(FrozenArrays):
    """Standardised control deviations under the Gaussian approximation.

    Attributes
    ----------
    zscores : ndarray, shape (n_demos, horizon, n_control)
        ``(u - mean) / std`` per control axis.
    mean : ndarray, shape (n_demos, horizon, n_control)
        The Gaussian mean each control is compared with.
    std : ndarray, shape (n_demos, horizon, n_control) or (horizon, n_control)
        Its standard deviation per axis.
    conditional : bool
        Whether the Gaussian was conditioned on the demonstrated states.
    """

    zscores: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    conditional: bool


@dataclass(frozen=True, eq=False)
class ControlAnomalies(FrozenArrays):
    """The steps flagged by a k-sigma test on one control axis.

    Attributes
    ----------
    flags : ndarray of bool, shape (n_demos, horizon)
    zscores : ndarray, shape (n_demos, horizon)
        z-scores on the tested axis.
    axis : int
    k : float
    side : str
    anomalous : ndarray of bool, shape (n_demos,)
        Demonstrations with at least one flagged step.
    first_step : ndarray of int, shape (n_demos,)
        First flagged step, ``-1`` if none.
    """

    flags: np.ndarray
    zscores: np.ndarray
    axis: int
    k: float
    side: str
    anomalous: np.ndarray
    first_step: np.ndarray

    @property
    def n_flagged(self) -> int:
        """Number of flagged steps."""
        return int(self.flags.sum())


def _check_solution(solution: Any) -> None:
    if not isinstance(solution, ILQRResult | SoftLQRResult):
        raise TypeError(
            f"solution must be an ILQRResult or a SoftLQRResult, got {type(solution).__name__}."
        )


def _demos(solution, states, controls):
    horizon, m = np.shape(solution.u_nominal)
    n = np.shape(solution.x_nominal)[1]
    x = as_real_array(states, "states")
    u = as_real_array(controls, "controls")
    if x.ndim == 2:
        x = x[None]
    if u.ndim == 2:
        u = u[None]
    if x.shape[1:] != (horizon + 1, n) or u.shape[1:] != (horizon, m) or x.shape[0] != u.shape[0]:
        raise ValueError(
            f"states has shape {x.shape} and controls {u.shape}; expected (n_demos, "
            f"{horizon + 1}, {n}) and (n_demos, {horizon}, {m}) (the solution's horizon and "
            "dimensions)."
        )
    check_finite(x, "states")
    check_finite(u, "controls")
    return x, u


def _states(solution, states) -> np.ndarray:
    """Demonstrated states ``(n_demos, horizon + 1, n_state)`` (a single one promoted)."""
    horizon = np.shape(solution.u_nominal)[0]
    n = np.shape(solution.x_nominal)[1]
    x = as_real_array(states, "states")
    if x.ndim == 2:
        x = x[None]
    if x.ndim != 3 or x.shape[1:] != (horizon + 1, n):
        raise ValueError(
            f"states has shape {x.shape}, expected (n_demos, {horizon + 1}, {n}) or "
            f"({horizon + 1}, {n}) (the solution's horizon + 1 states, n_state == {n})."
        )
    check_finite(x, "states")
    return x


def control_deviations(
    solution: ILQRResult | SoftLQRResult,
    states: Any,
    controls: Any,
    *,
    conditional: bool = True,
    temperature: float | None = None,
) -> ControlDeviations:
    """z-scores of demonstrated controls under the Gaussian (Laplace) policy.

    Parameters
    ----------
    solution : ILQRResult or SoftLQRResult
    states : array_like, shape (n_demos, horizon + 1, n_state) or (horizon + 1, n_state)
    controls : array_like, shape (n_demos, horizon, n_control) or (horizon, n_control)
    conditional : bool, default True
        Compare ``u_t`` with the policy given the demonstrated ``x_t``; otherwise with the
        marginal Gaussian of ``u_t`` from the solution's start (for a
        :class:`SoftLQRResult`, from each demonstration's own ``x_0``).
    temperature : float, optional
        Override the solution's temperature (``> 0``).

    Returns
    -------
    ControlDeviations
    """
    _check_solution(solution)
    x, u = _demos(solution, states, controls)
    tau = solution.temperature if temperature is None else check_temperature(temperature)
    if tau == 0:
        raise ValueError("temperature == 0 has zero covariance: no z-scores; give tau > 0.")
    x_nom, u_nom = np.asarray(solution.x_nominal), np.asarray(solution.u_nominal)
    cov = _lq.control_covariance(np.asarray(solution.Quu), tau)
    conditional = check_flag(conditional, "conditional")
    if conditional:
        dx = x[:, :-1] - x_nom[:-1]
        mean = u_nom + solution.k + np.einsum("tmn,btn->btm", solution.K, dx)
        std = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
    else:
        if isinstance(solution, ILQRResult):
            # the linearised closed loop from the mode's x_0, at the temperature asked for
            n = x.shape[2]
            moments = _lq.propagate(
                solution.fx, solution.fu, solution.K, solution.k, cov, np.zeros(n),
                np.zeros((n, n)),
            )  # fmt: skip
            mean = np.broadcast_to(u_nom + moments.u_mean, u.shape)
            std = np.sqrt(np.clip(np.diagonal(moments.u_cov, axis1=-2, axis2=-1), 0.0, None))
        else:
            moments = _lq.propagate(
                solution.A,
                solution.B,
                solution.K,
                solution.k,
                cov,
                x[:, 0],
                np.zeros((x.shape[2],) * 2),
            )
            mean = moments.u_mean
            std = np.sqrt(np.diagonal(moments.u_cov, axis1=-2, axis2=-1))[0]
    z = (u - mean) / std
    return ControlDeviations(
        readonly(np.asarray(z)),
        readonly(np.array(mean)),
        readonly(np.array(std)),
        conditional,
    )


def detect_control_anomalies(
    solution: ILQRResult | SoftLQRResult,
    states: Any,
    controls: Any,
    *,
    axis: int = 0,
    k: float = 3.0,
    side: str = "lower",
    conditional: bool = True,
    temperature: float | None = None,
) -> ControlAnomalies:
    """Flag steps whose control is more than ``k`` sigma from the Gaussian mean on one axis.

    Parameters
    ----------
    solution, states, controls, conditional, temperature
        As in :func:`control_deviations`.
    axis : int, default 0
        The control axis (0 is the acceleration of the lane example's car).
    k : float, default 3.0
    side : {"lower", "upper", "both"}, default "lower"
        ``"lower"`` flags ``z < -k`` (hard deceleration on a longitudinal axis).

    Returns
    -------
    ControlAnomalies

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.continuous import soft_lqr, sample_laplace
    >>> from maxent_grid.continuous.anomaly import detect_control_anomalies
    >>> sol = soft_lqr([[1.0]], [[1.0]], [[1.0]], [[1.0]], horizon=10)
    >>> draws = sample_laplace(sol.dynamics, sol, rng=0, n_samples=5, x0=[0.0])
    >>> u = draws.u.copy(); u[2, 4, 0] -= 10.0   # slam the brakes once
    >>> x = sol.dynamics.rollout(draws.x[:, 0], u)
    >>> found = detect_control_anomalies(sol, x, u, axis=0, k=3.0)
    >>> found.anomalous.tolist(), int(found.first_step[2])
    ([False, False, True, False, False], 4)
    """
    _check_solution(solution)
    m = np.shape(solution.u_nominal)[1]
    axis = check_int(axis, "axis", min_value=0)
    if axis >= m:
        raise ValueError(f"axis == {axis}, must be < n_control == {m}.")
    k = float(check_scalar(k, "k", min_value=0.0, include_min=False))
    if side not in SIDES:
        raise ValueError(f"side == {side!r}, must be one of {SIDES}.")
    dev = control_deviations(
        solution, states, controls, conditional=conditional, temperature=temperature
    )
    z = np.asarray(dev.zscores[..., axis])
    if side == "lower":
        flags = z < -k
    elif side == "upper":
        flags = z > k
    else:
        flags = np.abs(z) > k
    anomalous = flags.any(axis=1)
    first = np.where(anomalous, np.argmax(flags, axis=1), -1)
    return ControlAnomalies(
        readonly(flags), readonly(z.copy()), axis, k, side, readonly(anomalous), readonly(first)
    )


def state_deviations(solution: ILQRResult | SoftLQRResult, states: Any) -> np.ndarray:
    """z-scores of demonstrated states against the Gaussian marginals, ``(n_demos, H + 1, n)``.

    For an :class:`ILQRResult` the marginals start from its mode's ``x_0``; for a
    :class:`SoftLQRResult`, from each demonstration's own ``x_0``.  The start state itself
    (zero variance) gets z-score 0.  A solution at temperature 0 has no spread at all, so
    it raises ``ValueError``, as :func:`control_deviations` does.
    """
    _check_solution(solution)
    if solution.temperature == 0:
        raise ValueError("temperature == 0 has zero covariance: no z-scores; give tau > 0.")
    x = _states(solution, states)
    if isinstance(solution, ILQRResult):
        marg = solution.marginals()
        mean, std = marg.state_mean, marg.state_std
    else:
        cov = _lq.control_covariance(np.asarray(solution.Quu), solution.temperature)
        moments = _lq.propagate(
            solution.A,
            solution.B,
            solution.K,
            solution.k,
            cov,
            x[:, 0],
            np.zeros((x.shape[2],) * 2),
        )
        mean = moments.x_mean
        std = np.sqrt(np.clip(np.diagonal(moments.x_cov, axis1=-2, axis2=-1), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(std > 0, (x - mean) / np.where(std > 0, std, 1.0), 0.0)
    return readonly(z)
