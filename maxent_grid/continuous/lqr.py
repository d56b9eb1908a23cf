"""Soft (MaxEnt) LQR: the exact Gaussian policy, log-partition and marginals.

For linear deterministic dynamics and a quadratic cost the MaxEnt distribution over
trajectories ``p(xi) ∝ exp(-cost(xi) / temperature)`` is Gaussian, and the Laplace
approximation of the chapter ("Scaling to continuous trajectory generation") is exact.

The problem
-----------
::

    x_{t+1} = A_t x_t + B_t u_t                                     (deterministic)
    cost(xi) = sum_{t<H} [ x_t'Q_t x_t / 2 + u_t'R_t u_t / 2 + u_t'N_t x_t + q_t'x_t + r_t'u_t ]
               + x_H'Qf x_H / 2 + qf'x_H

The **factor 1/2** is part of the convention: ``Q``, ``R`` and ``Qf`` are the Hessians of the
cost.  The cross term ``N`` (shape ``(m, n)``) and the linear terms ``q``, ``r``, ``qf`` are
optional (zero by default); they are what lets iLQR reuse this backward pass on deviations
from a nominal trajectory.  Every matrix may be time-invariant or given per step (a leading
axis of length ``horizon``).

The soft backward pass
----------------------
The soft value ``V_t(x) = -temperature log int exp(-Q_t(x, u) / temperature) du`` of a
quadratic ``Q_t`` is quadratic, ``V_t(x) = x'P_t x / 2 + p_t'x + v_t``, with the ordinary
(hard) Riccati recursion for ``P_t``, ``p_t`` and

.. math::

    v_t = v_{t+1} - \\tfrac12 Q_u' Q_{uu}^{-1} Q_u
          + \\tfrac{\\tau}{2} \\log\\det\\big(Q_{uu,t} / (2\\pi\\tau)\\big),

i.e. *soft value = hard value + temperature * (log-det terms)*.  The policy is the
Gaussian

.. math::

    u_t \\mid x_t \\sim \\mathcal N\\big(k_t + K_t x_t,\\ \\tau\\, Q_{uu,t}^{-1}\\big),

``K_t = -Q_uu^-1 Q_ux``, ``k_t = -Q_uu^-1 Q_u``; gains and curvatures do not depend on the
temperature, only the covariance does.  ``log Z(x_0) = -V_0(x_0) / temperature`` is the
exact log-partition ``log int exp(-cost(xi) / temperature) du_0 ... du_{H-1}`` over the
controls (Lebesgue measure; the states follow from the dynamics).

References
----------
B. D. Ziebart, J. A. Bagnell, A. K. Dey. Modeling interaction via the principle of maximum
causal entropy. ICML 2010.

Y. Tassa, T. Erez, E. Todorov. Synthesis and stabilization of complex behaviors through
online trajectory optimization. IROS 2012.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import (
    FrozenArrays,
    check_horizon,
    check_memory,
    check_temperature,
    memory_error,
    readonly,
)
from ..dp import MSG_LOG_PARTITION_AT_ZERO
from . import _lq
from ._checks import (
    as_real_array,
    check_positive_definite,
    check_sequence,
    check_states,
    check_step,
    check_symmetric,
    check_vector,
)
from .dynamics import LinearDynamics

__all__ = ["GaussianMarginals", "SoftLQRResult", "soft_lqr"]

MSG_QUU_NOT_PD = (
    "the cost-to-go is unbounded below in the controls: make Q and Qf positive "
    "semi-definite or R larger."
)
MSG_RICCATI_OVERFLOW = (
    "the Riccati recursion overflows float64 at step {step} (the value function's "
    "coefficients exceed 1.8e308: A, B or the costs are too large for this horizon); "
    "rescale the states, the controls or the cost."
)
MSG_QUU_INVERSE_OVERFLOW = (
    "Quu = R + B'P B at step {step} is too small to invert in float64 (smallest eigenvalue "
    "{eig:.3g}: its inverse, the controls' covariance / temperature, exceeds 1.8e308); R is "
    "too small there: rescale the controls or the cost."
)
MSG_VALUE_OVERFLOW = (
    "{what} overflows float64 at {arg} == {point}: the true value is finite but beyond "
    "+-1.8e308 (the quadratic x'P x / 2 of a large state or a large cost), so it is not "
    "representable; rescale the states or the cost."
)


@dataclass(frozen=True, eq=False)
class GaussianMarginals(FrozenArrays):
    """Gaussian marginals of states and controls under a linear-Gaussian policy.

    Attributes
    ----------
    state_mean : ndarray, shape (horizon + 1, n_state)
    state_cov : ndarray, shape (horizon + 1, n_state, n_state)
    control_mean : ndarray, shape (horizon, n_control)
    control_cov : ndarray, shape (horizon, n_control, n_control)
    state_control_cov : ndarray, shape (horizon, n_state, n_control)
        ``Cov(x_t, u_t)``.
    """

    state_mean: np.ndarray
    state_cov: np.ndarray
    control_mean: np.ndarray
    control_cov: np.ndarray
    state_control_cov: np.ndarray

    @property
    def state_std(self) -> np.ndarray:
        """Marginal standard deviations of the state variables, ``(horizon + 1, n_state)``."""
        return np.sqrt(np.clip(np.diagonal(self.state_cov, axis1=-2, axis2=-1), 0.0, None))

    @property
    def control_std(self) -> np.ndarray:
        """Marginal standard deviations of the controls, ``(horizon, n_control)``."""
        return np.sqrt(np.clip(np.diagonal(self.control_cov, axis1=-2, axis2=-1), 0.0, None))


def _marginals_from(moments: _lq.Moments, x_nominal=None, u_nominal=None) -> GaussianMarginals:
    xm, um = moments.x_mean, moments.u_mean
    if x_nominal is not None:
        xm = xm + x_nominal
        um = um + u_nominal
    return GaussianMarginals(
        readonly(xm),
        readonly(moments.x_cov),
        readonly(um),
        readonly(moments.u_cov),
        readonly(moments.xu_cov),
    )


def _check_initial(x0: Any, n: int, cov0: Any) -> tuple[np.ndarray, np.ndarray]:
    mean = check_vector(x0, "x0", n)
    if cov0 is None:
        return mean, np.zeros((n, n))
    cov = check_sequence(cov0, "cov0", 1, (n, n), "n_state, n_state")[0]
    check_symmetric(cov, "cov0")
    if np.linalg.eigvalsh(cov)[0] < -1e-12 * max(1.0, float(np.abs(cov).max())):
        raise ValueError("cov0 must be positive semi-definite.")
    return mean, cov


@dataclass(frozen=True, eq=False)
class SoftLQRResult(FrozenArrays):
    """The result of :func:`soft_lqr`: the exact MaxEnt policy and soft value function.

    Attributes
    ----------
    K : ndarray, shape (horizon, n_control, n_state)
        Feedback gains.
    k : ndarray, shape (horizon, n_control)
        Feedforward terms; the policy is ``u_t ~ N(k_t + K_t x_t, temperature Quu_t^-1)``.
    Quu : ndarray, shape (horizon, n_control, n_control)
        Curvature of the action value in the controls (positive definite).
    value_hessian : ndarray, shape (horizon + 1, n_state, n_state)
        ``P_t`` of ``V_t(x) = x'P_t x / 2 + p_t'x + v_t``; ``P_H = Qf``.
    value_gradient : ndarray, shape (horizon + 1, n_state)
        ``p_t``.
    value_offset : ndarray, shape (horizon + 1,)
        ``v_t`` (soft: it includes the log-det terms).
    A, B : ndarray, shapes (horizon, n_state, n_state), (horizon, n_state, n_control)
        The dynamics, per step.
    temperature : float
    horizon : int
    """

    K: np.ndarray
    k: np.ndarray
    Quu: np.ndarray
    value_hessian: np.ndarray
    value_gradient: np.ndarray
    value_offset: np.ndarray
    A: np.ndarray
    B: np.ndarray
    temperature: float
    horizon: int

    #: Solvers starting at absolute time 0 (the soft-LQR arrays are indexed from 0).
    start_time: int = 0

    @property
    def n_state(self) -> int:
        return int(self.A.shape[-1])

    @property
    def n_control(self) -> int:
        return int(self.B.shape[-1])

    @property
    def dynamics(self) -> LinearDynamics:
        """The linear dynamics as a :class:`~maxent_grid.continuous.LinearDynamics`."""
        return LinearDynamics(self.A, self.B)

    @property
    def covariance(self) -> np.ndarray:
        """Control covariances ``temperature * Quu_t^-1``, shape ``(horizon, m, m)``."""
        return readonly(_lq.control_covariance(self.Quu, self.temperature))

    @property
    def x_nominal(self) -> np.ndarray:
        """The nominal states the gains act on: zeros (LQR works in absolute coordinates)."""
        return np.zeros((self.horizon + 1, self.n_state))

    @property
    def u_nominal(self) -> np.ndarray:
        """The nominal controls: zeros."""
        return np.zeros((self.horizon, self.n_control))

    def value(self, x: Any, t: int = 0) -> np.ndarray:
        """Soft value ``V_t(x)`` for states ``x (..., n_state)``, shape ``(...)``.

        Raises ``ValueError`` where the value overflows float64 (it is finite, but too
        large to represent), rather than returning ``+-inf`` or NaN.
        """
        x = check_states(x, "x", self.n_state)
        t = check_step(t, "t", self.horizon + 1)
        return self._value(x, t, "x", f"V_{t}(x)")

    def _value(self, x: np.ndarray, t: int, arg: str, what: str, log_partition: bool = False):
        """``V_t(x)`` (or ``-V_0(x) / temperature``), checked for overflow."""
        P, p, v = self.value_hessian[t], self.value_gradient[t], self.value_offset[t]
        with np.errstate(over="ignore", invalid="ignore"):
            out = 0.5 * np.sum(x * (x @ P), -1) + x @ p + v
            if log_partition:
                out = -out / self.temperature
        bad = ~np.isfinite(out)
        if bad.any():
            point = x[np.unravel_index(int(np.argmax(bad)), bad.shape)] if bad.ndim else x
            raise ValueError(MSG_VALUE_OVERFLOW.format(what=what, arg=arg, point=point))
        return out

    def log_partition(self, x0: Any) -> np.ndarray:
        """``log Z(x_0) = -V_0(x_0) / temperature`` (exact); raises at temperature 0.

        Examples
        --------
        One step, ``x_1 = x_0 + u``, cost ``u^2/2 + x_1^2/2``: ``Z = int exp(-u^2/2 -
        (1 + u)^2/2) du = sqrt(pi) exp(-1/4)`` from ``x_0 = 1``.

        >>> import numpy as np
        >>> from maxent_grid.continuous import soft_lqr
        >>> sol = soft_lqr([[1.0]], [[1.0]], [[0.0]], [[1.0]], horizon=1, Qf=[[1.0]])
        >>> bool(np.isclose(sol.log_partition([1.0]), 0.5 * np.log(np.pi) - 0.25))
        True
        """
        if self.temperature == 0:
            raise ValueError(MSG_LOG_PARTITION_AT_ZERO)
        x0 = check_states(x0, "x0", self.n_state)
        return self._value(x0, 0, "x0", "log_partition(x0)", log_partition=True)

    def mean_control(self, x: Any, t: int) -> np.ndarray:
        """The policy mean ``k_t + K_t x`` for states ``x (..., n_state)``."""
        x = check_states(x, "x", self.n_state)
        t = check_step(t, "t", self.horizon)
        return self.k[t] + x @ self.K[t].T

    def marginals(self, x0: Any, cov0: Any = None) -> GaussianMarginals:
        """Exact Gaussian marginals of states and controls from ``x_0`` (or ``N(x0, cov0)``).

        ``x_{t+1} = (A + B K) x_t + B k + B e_t``, ``e_t ~ N(0, temperature Quu^-1)``.

        Parameters
        ----------
        x0 : array_like, shape (n_state,)
            The initial state (the mean of the initial distribution when ``cov0`` is given).
        cov0 : array_like, shape (n_state, n_state), optional
            Initial covariance; zero (a fixed start) by default.
        """
        mean0, c0 = _check_initial(x0, self.n_state, cov0)
        moments = _lq.propagate(self.A, self.B, self.K, self.k, self.covariance, mean0, c0)
        return _marginals_from(moments)


def _per_step(value: Any, name: str, horizon: int, tail: tuple[int, ...], what: str):
    return np.ascontiguousarray(check_sequence(value, name, horizon, tail, what))


def soft_lqr(
    A: Any,
    B: Any,
    Q: Any,
    R: Any,
    *,
    horizon: int,
    temperature: float = 1.0,
    Qf: Any = None,
    q: Any = None,
    r: Any = None,
    N: Any = None,
    qf: Any = None,
) -> SoftLQRResult:
    """Exact MaxEnt (soft) LQR over a finite horizon.

    Parameters
    ----------
    A : array_like, shape (n, n) or (horizon, n, n)
    B : array_like, shape (n, m) or (horizon, n, m)
    Q : array_like, shape (n, n) or (horizon, n, n)
        Symmetric state-cost Hessian (cost ``x'Qx / 2``).
    R : array_like, shape (m, m) or (horizon, m, m)
        Symmetric positive-definite control-cost Hessian (cost ``u'Ru / 2``).
    horizon : int
        Number of controls ``H >= 1``.
    temperature : float, default 1.0
        ``>= 0``; 0 is the hard LQR (no log-det terms, zero covariance).
    Qf : array_like, shape (n, n), optional
        Terminal Hessian (cost ``x_H'Qf x_H / 2``); zero by default.
    q, r : array_like, shapes (n,), (m,) or per step, optional
        Linear cost terms ``q'x + r'u``.
    N : array_like, shape (m, n) or per step, optional
        Cross term ``u'N x``.
    qf : array_like, shape (n,), optional
        Terminal linear term.

    Returns
    -------
    SoftLQRResult
        ``K``, ``k``, ``Quu``, the soft value function, ``log_partition(x0)``,
        ``marginals(x0)``.

    Raises
    ------
    ValueError
        On shape mismatches, non-finite entries, non-symmetric ``Q``/``R``/``Qf``, a
        non-positive-definite ``R``, a ``Quu_t`` that is not positive definite (the cost is
        unbounded below), ``temperature < 0``.
    TypeError
        For non-numeric input: text, ``None``, complex values, or booleans (a boolean
        matrix such as ``np.eye(2, dtype=bool)`` as ``A``, ``B``, ``Q``, ``R``, ``Qf``,
        ``N``, or boolean ``q``, ``r``, ``qf``: give real (float) arrays).

    Notes
    -----
    The chapter ("Scaling to continuous trajectory generation"): "Under linear dynamics and
    a quadratic cost function, the true distribution on both actions ``p(u_t|x_t)`` and on
    states are Gaussian and thus the approximation is actually exact."  See the module
    docstring for the recursion.

    Examples
    --------
    A double integrator pushed to the origin; the gains do not depend on the temperature:

    >>> import numpy as np
    >>> from maxent_grid.continuous import soft_lqr
    >>> A = [[1.0, 0.1], [0.0, 1.0]]; B = [[0.0], [0.1]]
    >>> sol = soft_lqr(A, B, np.eye(2), [[0.1]], horizon=20, temperature=0.5, Qf=10 * np.eye(2))
    >>> sol.K.shape, sol.Quu.shape
    ((20, 1, 2), (20, 1, 1))
    >>> hard = soft_lqr(A, B, np.eye(2), [[0.1]], horizon=20, temperature=0.0, Qf=10 * np.eye(2))
    >>> bool(np.allclose(sol.K, hard.K))
    True
    >>> sol.marginals([1.0, 0.0]).state_mean.shape
    (21, 2)
    """
    horizon = check_horizon(horizon)
    temperature = check_temperature(temperature)
    a_arr = as_real_array(A, "A")
    b_arr = as_real_array(B, "B")
    if a_arr.ndim not in (2, 3) or a_arr.shape[-1] != a_arr.shape[-2]:
        raise ValueError(f"A has shape {a_arr.shape}, expected (n, n) or (horizon, n, n).")
    n = a_arr.shape[-1]
    if b_arr.ndim not in (2, 3) or b_arr.shape[-2] != n:
        raise ValueError(
            f"B has shape {b_arr.shape}, expected ({n}, m) or (horizon, {n}, m) (A is {n}x{n})."
        )
    m = b_arr.shape[-1]
    if m < 1:
        raise ValueError(f"B has shape {b_arr.shape}; it needs at least one control column.")
    n_bytes = _soft_lqr_bytes(horizon, n, m)
    what = f"soft_lqr's per-step arrays (n_state={n}, n_control={m})"
    check_memory(n_bytes, "horizon", horizon, what)
    try:
        return _soft_lqr(a_arr, b_arr, Q, R, horizon, temperature, Qf, q, r, N, qf, n, m)
    except MemoryError:  # the check passed, but other programs hold the memory
        raise memory_error(n_bytes, "horizon", horizon, what) from None


def _soft_lqr_bytes(horizon: int, n: int, m: int) -> int:
    """Bytes of :func:`soft_lqr`'s per-step arrays: the per-step copies of ``A, B, Q, R, q,
    r, N``, the backward pass's ``K, k, Quu, Qu, Vx, Vxx, v`` and the result's ``A, B``."""
    per_step = 4 * n * n + 4 * n * m + 2 * m * m + 2 * n + 3 * m + 1
    return 8 * (horizon + 1) * per_step


def _soft_lqr(a_arr, b_arr, Q, R, horizon, temperature, Qf, q, r, N, qf, n, m) -> SoftLQRResult:
    """:func:`soft_lqr` once the sizes are checked."""
    A_t = _per_step(a_arr, "A", horizon, (n, n), "n_state, n_state")
    B_t = _per_step(b_arr, "B", horizon, (n, m), "n_state, n_control")
    Q_t = _per_step(Q, "Q", horizon, (n, n), "n_state, n_state")
    R_t = _per_step(R, "R", horizon, (m, m), "n_control, n_control")
    check_symmetric(Q_t, "Q")
    check_symmetric(R_t, "R")
    check_positive_definite(R_t, "R", "the control cost u'Ru/2 must be positive definite.")
    Qf_m = check_sequence(np.zeros((n, n)) if Qf is None else Qf, "Qf", 1, (n, n), "n, n")[0]
    check_symmetric(Qf_m, "Qf")
    q_t = _per_step(np.zeros(n) if q is None else q, "q", horizon, (n,), "n_state,")
    r_t = _per_step(np.zeros(m) if r is None else r, "r", horizon, (m,), "n_control,")
    N_t = _per_step(
        np.zeros((m, n)) if N is None else N, "N", horizon, (m, n), "n_control, n_state"
    )
    qf_v = check_vector(np.zeros(n) if qf is None else qf, "qf", n)

    with np.errstate(all="ignore"):  # overflow is detected below, by step
        back = _lq.backward_pass(
            A_t[None],
            B_t[None],
            np.zeros((1, horizon)),
            q_t[None],
            r_t[None],
            Q_t[None],
            R_t[None],
            N_t[None],
            np.zeros(1),
            qf_v[None],
            Qf_m[None],
            temperature=temperature,
        )
    finite = np.logical_and.reduce(
        [
            np.isfinite(back.Vxx[0]).all(axis=(-2, -1)),
            np.isfinite(back.Vx[0]).all(axis=-1),
            np.isfinite(back.v[0]),
        ]
    )
    if back.singular[0]:
        raise ValueError(
            MSG_QUU_INVERSE_OVERFLOW.format(step=int(back.failed_at[0]), eig=float(back.min_eig[0]))
        )
    if not finite.all():  # the last step (counting down from the horizon) that overflowed
        raise ValueError(MSG_RICCATI_OVERFLOW.format(step=int(np.flatnonzero(~finite)[-1])))
    if not back.ok[0]:
        raise ValueError(_lq_not_pd_message(int(back.failed_at[0]), float(back.min_eig[0])))
    return SoftLQRResult(
        K=readonly(back.K[0]),
        k=readonly(back.k[0]),
        Quu=readonly(back.Quu[0]),
        value_hessian=readonly(back.Vxx[0]),
        value_gradient=readonly(back.Vx[0]),
        value_offset=readonly(back.v[0]),
        A=readonly(np.array(A_t)),
        B=readonly(np.array(B_t)),
        temperature=temperature,
        horizon=horizon,
    )


def _lq_not_pd_message(step: int, eig: float) -> str:
    return (
        f"Quu is not positive definite (smallest eigenvalue {eig:.6g} at step {step}); "
        + MSG_QUU_NOT_PD
    )
