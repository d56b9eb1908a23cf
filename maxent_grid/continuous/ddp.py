"""iLQR and DDP: the mode of the MaxEnt trajectory distribution and its Laplace curvature.

For nonlinear deterministic dynamics ``x_{t+1} = f(x_t, u_t, t)`` and a cost
``sum_t c(x_t, u_t, t) + c_H(x_H)``, :func:`ilqr` finds a locally most probable trajectory
``xi*`` of ``p(xi) ∝ exp(-cost(xi) / temperature)`` (its mode does not depend on the
temperature) by iterating the soft LQ backward pass of :func:`~maxent_grid.continuous.soft_lqr`
on the local quadratic model of the cost around a nominal trajectory, then a forward line
search.  Notation follows Tassa, Erez & Todorov (2012), as the chapter does: the policy
acts on *deviations* from the nominal ``(x_bar, u_bar)``,

.. math::

    u_t = \\bar u_t + \\alpha k_t + K_t (x_t - \\bar x_t),

with feedforward ``k_t``, feedback gain ``K_t`` and curvature ``Q_uu,t``.  At convergence
``k ≈ 0`` and ``N(u_bar_t + K_t (x_t - x_bar_t), temperature Q_uu,t^-1)`` is the Laplace
(Gaussian) approximation of the MaxEnt policy (chapter, "Scaling to continuous trajectory
generation"); ``log_partition = -V_0 / temperature`` with ``V_0 = cost(xi*) + (temperature
/ 2) sum_t log det(Q_uu,t / (2 pi temperature))`` is the Laplace estimate of ``log Z(x_0)``.

``method="ilqr"`` uses the Gauss-Newton model (first-order dynamics); ``method="ddp"`` adds
the second-order dynamics terms ``V_x' . f_xx`` etc. (full differential dynamic
programming), computed by the dynamics' ``second_order`` method.

Regularisation and line search (Tassa et al. 2012, Sec. II-F)
-------------------------------------------------------------
``Q_uu = l_uu + f_u'(V_xx' + mu I) f_u`` and ``Q_ux = l_ux + f_u'(V_xx' + mu I) f_x``; ``mu``
starts at ``regularization`` (0 by default, so an LQ problem is solved exactly in one
step), grows by a factor schedule when ``Q_uu`` is not positive definite or the line search
fails, and shrinks after each accepted step.  The line search tries ``alpha`` in
``line_search`` (default ``10 ** linspace(0, -3, 11)``) and accepts the first step whose
actual reduction is positive and at least ``1e-4`` times the expected one,
``-(alpha sum k'Q_u + alpha^2 sum k'Q_uu k / 2)``; so the cost decreases monotonically.
The iteration stops (converged) when, with ``mu <= 1e-5``, the Newton decrement
``sum_t Q_u' Q_uu^-1 Q_u`` or the actual reduction of an accepted step falls below
``tol * (1 + |cost|)``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import FrozenArrays, check_scalar, check_temperature, readonly
from ..dp import MSG_LOG_PARTITION_AT_ZERO
from ..exceptions import ConvergenceWarning
from . import _lq
from ._checks import (
    as_real_array,
    check_finite,
    check_int,
    check_positive,
    check_start_time,
    check_states,
    check_step,
    check_vector,
)
from .costs import Cost, as_cost, trial_points
from .dynamics import Dynamics, as_dynamics
from .lqr import GaussianMarginals, _check_initial, _marginals_from

__all__ = ["ILQRResult", "ilqr", "DEFAULT_LINE_SEARCH", "METHODS"]

#: Step sizes tried by the line search, largest first (Tassa et al. 2012).
DEFAULT_LINE_SEARCH: tuple[float, ...] = tuple(float(a) for a in 10.0 ** np.linspace(0, -3, 11))
#: Solver variants.
METHODS = ("ilqr", "ddp")
#: Armijo fraction of the expected reduction a step must achieve.
ARMIJO = 1e-4
#: Regularisation schedule: minimum, growth factor.
MU_MIN = 1e-6
MU_FACTOR = 2.0
#: Convergence is declared only when the regularisation is at most this (Tassa et al.).
MU_CONVERGED = 1e-5

MSG_NOT_CONVERGED = (
    "ilqr did not converge in max_iter={max_iter} iterations (last relative reduction "
    "{reduction:.3g} > tol={tol:g}); raise max_iter, loosen tol, or start from a better u_init."
)
MSG_NO_LAPLACE = (
    "the curvature Quu at the ilqr solution{element} is not positive definite: the Laplace "
    "approximation does not exist there (log Z would be +inf). A control the cost does not "
    "penalise, a cost unbounded below in the controls, or a saddle: Quu = R + f_u' V_xx "
    "f_u (f_u the dynamics' control Jacobian) also carries the state cost through the "
    "value, so make the state costs (Q, Qf) positive semi-definite, or the control cost R "
    "larger."
)
MSG_NO_LAPLACE_SINGULAR = (
    "the curvature Quu at the ilqr solution{element} is positive definite but too small to "
    "invert in float64 (smallest eigenvalue {eig:.3g}: the Laplace covariance / temperature "
    "would exceed 1.8e308); the control cost is too small there (a subnormal R): rescale the "
    "controls or the cost."
)
MSG_LAPLACE_OVERFLOW = (
    "the soft value at the ilqr solution{element} overflows float64 (the cost plus the "
    "Laplace log-determinant terms exceed 1.8e308); rescale the cost."
)
MSG_REGULARIZATION = (
    "ilqr stopped: the regularization reached max_regularization={mu_max:g} without an "
    "improving step; the problem may be ill-conditioned (check the cost curvature) or "
    "raise max_regularization."
)


class _NoLaplaceError(ValueError):
    """The curvature at a solution is not positive definite: no Laplace approximation.

    A ``ValueError`` (what :func:`ilqr` documents); the learner catches this subclass to
    treat such weights as outside the model's domain (loss ``+inf``).  ``element`` is the
    first offending batch element.
    """

    def __init__(self, message: str, element: int) -> None:
        super().__init__(message)
        self.element = element


def _soft_values(cost: np.ndarray, Quu: np.ndarray, temperature: float) -> np.ndarray:
    """``cost + (temperature / 2) sum_t log det(Quu_t / (2 pi temperature))`` per element.

    The documented ``soft_value`` of :class:`ILQRResult`, from the cost of the returned
    trajectory and the (unregularised, positive-definite) curvature there; the backward
    pass's own ``v_0`` also holds the predicted reduction ``sum_t (k'Q_u + k'Q_uu k / 2)``
    of a further Newton step, which is not zero before convergence.
    """
    if temperature == 0:
        return np.array(cost, dtype=np.float64)
    m = Quu.shape[-1]
    chol = np.linalg.cholesky(_lq.symmetric(Quu))
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=(-2, -1))
    n_steps = Quu.shape[-3]
    return cost + 0.5 * temperature * (logdet - n_steps * m * (_lq.LOG_2PI + np.log(temperature)))


# ------------------------------------------------------------------------------ result
@dataclass(frozen=True, eq=False)
class ILQRResult(FrozenArrays):
    """The result of :func:`ilqr`: the mode and the Laplace (Gaussian) policy around it.

    Attributes
    ----------
    x : ndarray, shape (horizon + 1, n_state)
        The nominal (mode) states ``x_bar``; ``x[0] = x0``.
    u : ndarray, shape (horizon, n_control)
        The nominal (mode) controls ``u_bar``.
    K : ndarray, shape (horizon, n_control, n_state)
        Feedback gains on state deviations.
    k : ndarray, shape (horizon, n_control)
        Feedforward deviations of the last backward pass (about 0 at convergence).
    Quu : ndarray, shape (horizon, n_control, n_control)
        Curvature of the action value (Gauss-Newton for ``"ilqr"``, full for ``"ddp"``),
        unregularised (see ``regularization``).
    fx, fu : ndarray, shapes (horizon, n_state, n_state), (horizon, n_state, n_control)
        The dynamics linearised along the mode.
    cost : float
        ``cost(xi*)``.
    soft_value : float
        ``V_0 = cost(xi*) + (temperature / 2) sum_t log det(Quu_t / (2 pi temperature))``
        with ``cost(xi*)`` the ``cost`` of the returned trajectory and ``Quu`` the
        curvature there (equal to ``cost`` at temperature 0), whether or not the solve
        converged.
    temperature : float
    start_time : int
        Absolute time of step 0 (costs and dynamics were evaluated at
        ``start_time + t``).
    method : str
    converged : bool
    n_iterations : int
        Accepted steps (an LQ problem needs exactly 1).
    cost_history : ndarray, shape (n_iterations + 1,)
        Cost after each accepted step, starting with the cost of ``u_init``; it is
        non-increasing.
    gradient : ndarray, shape (horizon, n_control)
        ``d cost / d u_t`` at the solution (by the adjoint recursion).
    gradient_norm : float
        Euclidean norm of ``gradient``.
    regularization : float
        The ``mu`` in the reported ``Quu``: always 0, the Laplace quantities are
        unregularised (where the curvature at the solution is not positive definite there
        is no Laplace approximation, and :func:`ilqr` raises ``ValueError``).
    message : str
    """

    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    k: np.ndarray
    Quu: np.ndarray
    fx: np.ndarray
    fu: np.ndarray
    cost: float
    soft_value: float
    temperature: float
    start_time: int
    method: str
    converged: bool
    n_iterations: int
    cost_history: np.ndarray
    gradient: np.ndarray
    gradient_norm: float
    regularization: float
    message: str

    @property
    def horizon(self) -> int:
        return int(self.u.shape[0])

    @property
    def x_nominal(self) -> np.ndarray:
        return self.x

    @property
    def u_nominal(self) -> np.ndarray:
        return self.u

    @property
    def covariance(self) -> np.ndarray:
        """Laplace control covariances ``temperature * Quu_t^-1``, ``(horizon, m, m)``."""
        return readonly(_lq.control_covariance(self.Quu, self.temperature))

    @property
    def log_partition(self) -> float:
        """Laplace estimate of ``log Z(x_0) = -soft_value / temperature``; raises at 0."""
        if self.temperature == 0:
            raise ValueError(MSG_LOG_PARTITION_AT_ZERO)
        with np.errstate(over="ignore"):
            value = -self.soft_value / self.temperature
        if not np.isfinite(value):
            raise ValueError(
                f"log_partition = -soft_value / temperature = -{self.soft_value:.6g} / "
                f"{self.temperature:.6g} overflows float64 (finite, but beyond +-1.8e308)."
            )
        return value

    def mean_control(self, x: Any, t: int) -> np.ndarray:
        """The Gaussian policy's mean ``u_bar_t + k_t + K_t (x - x_bar_t)``."""
        x = check_states(x, "x", self.x.shape[1])
        t = check_step(t, "t", self.u.shape[0])
        return self.u[t] + self.k[t] + (x - self.x[t]) @ self.K[t].T

    def marginals(self, cov0: Any = None) -> GaussianMarginals:
        """Gaussian marginals of states and controls of the linearised closed loop.

        The Laplace approximation's marginals: deviations follow ``dx_{t+1} = fx dx + fu
        du``, ``du ~ N(k + K dx, temperature Quu^-1)`` from ``dx_0 ~ N(0, cov0)`` (a fixed
        start by default), and are added to the mode.  "We can also plot (or statistically
        test) the Gaussian approximation of any state variable" (Sec. 7.4).
        """
        _, c0 = _check_initial(self.x[0], self.x.shape[1], cov0)
        moments = _lq.propagate(
            self.fx, self.fu, self.K, self.k, self.covariance, np.zeros(self.x.shape[1]), c0
        )
        return _marginals_from(moments, self.x, self.u)


# ---------------------------------------------------------------------------- batch core
@dataclass
class _Batch:
    """Per-element solver output (leading batch axis)."""

    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    k: np.ndarray
    Quu: np.ndarray
    fx: np.ndarray
    fu: np.ndarray
    cost: np.ndarray
    soft_value: np.ndarray
    converged: np.ndarray
    n_iterations: np.ndarray
    histories: list[list[float]]
    gradient: np.ndarray
    regularization: np.ndarray
    messages: list[str]
    last_reduction: np.ndarray


def _rollout(dyn: Dynamics, x0, u_nom, x_nom, K, k, alpha, start_time):
    b, horizon, m = u_nom.shape
    x = np.empty((b, horizon + 1, x0.shape[-1]))
    u = np.empty((b, horizon, m))
    x[:, 0] = x0
    with np.errstate(all="ignore"):
        for t in range(horizon):
            dx = x[:, t] - x_nom[:, t]
            u[:, t] = u_nom[:, t] + alpha[:, None] * k[:, t] + (K[:, t] @ dx[..., None])[..., 0]
            x[:, t + 1] = dyn.step(x[:, t], u[:, t], start_time + t)
    return x, u


def _total(cost: Cost, x, u, start_time) -> np.ndarray:
    """Trial costs: a non-finite one (a diverged rollout, or NaN from a user's cost function
    outside its domain) is ``+inf``, so the line search rejects that step."""
    with np.errstate(all="ignore"), trial_points():
        j = cost.total(x, u, start_time=start_time)
    return np.where(np.isfinite(j), j, np.inf)


def _derivatives(dyn: Dynamics, cost: Cost, x, u, start_time):
    horizon = u.shape[1]
    times = start_time + np.arange(horizon)
    fx, fu = dyn.jacobians(x[:, :horizon], u, times)
    sd = cost.stage_derivatives(x[:, :horizon], u, times)
    td = cost.terminal_derivatives(x[:, horizon])
    b, n, m = x.shape[0], x.shape[2], u.shape[2]
    shape = (b, horizon)
    return dict(
        fx=np.broadcast_to(fx, shape + (n, n)),
        fu=np.broadcast_to(fu, shape + (n, m)),
        l=np.broadcast_to(sd.l, shape),
        lx=np.broadcast_to(sd.lx, shape + (n,)),
        lu=np.broadcast_to(sd.lu, shape + (m,)),
        lxx=np.broadcast_to(sd.lxx, shape + (n, n)),
        luu=np.broadcast_to(sd.luu, shape + (m, m)),
        lux=np.broadcast_to(sd.lux, shape + (m, n)),
        lf=np.broadcast_to(td.l, (b,)),
        lfx=np.broadcast_to(td.lx, (b, n)),
        lfxx=np.broadcast_to(td.lxx, (b, n, n)),
    )


def _subset(d: dict, idx: np.ndarray) -> dict:
    return {key: value[idx] for key, value in d.items()}


def _backward(dyn, d, x, u, start_time, temperature, mu, method):
    second = None
    if method == "ddp":

        def second(t, vx):
            return dyn.second_order(x[:, t], u[:, t], start_time + t, vx)

    return _lq.backward_pass(
        d["fx"],
        d["fu"],
        d["l"],
        d["lx"],
        d["lu"],
        d["lxx"],
        d["luu"],
        d["lux"],
        d["lf"],
        d["lfx"],
        d["lfxx"],
        temperature=temperature,
        mu=mu,
        second_order=second,
    )


def _gradient(d: dict) -> np.ndarray:
    lam = np.array(d["lfx"])
    horizon = d["lu"].shape[1]
    grad = np.empty(d["lu"].shape)
    for t in range(horizon - 1, -1, -1):
        grad[:, t] = d["lu"][:, t] + (np.swapaxes(d["fu"][:, t], -1, -2) @ lam[..., None])[..., 0]
        lam = d["lx"][:, t] + (np.swapaxes(d["fx"][:, t], -1, -2) @ lam[..., None])[..., 0]
    return grad


def _solve_batch(
    dyn: Dynamics,
    cost: Cost,
    x0: np.ndarray,
    u_init: np.ndarray,
    *,
    start_time: int,
    temperature: float,
    method: str,
    max_iter: int,
    tol: float,
    regularization: float,
    max_regularization: float,
    line_search: Sequence[float],
) -> _Batch:
    b, horizon, m = u_init.shape
    alphas = np.asarray(line_search, dtype=np.float64)
    u = np.array(u_init, dtype=np.float64)
    x, _ = _rollout(
        dyn,
        x0,
        u,
        np.zeros((b, horizon + 1, x0.shape[1])),
        np.zeros((b, horizon, m, x0.shape[1])),
        np.zeros((b, horizon, m)),
        np.zeros(b),
        start_time,
    )
    J = _total(cost, x, u, start_time)
    if not np.all(np.isfinite(J)):
        bad = int(np.flatnonzero(~np.isfinite(J))[0])
        raise ValueError(
            f"the rollout of u_init from x0 (batch element {bad}) has a non-finite cost or "
            "state; start from controls that keep the dynamics finite."
        )
    mu = np.full(b, float(regularization))
    delta = np.ones(b)
    done = np.zeros(b, dtype=bool)
    converged = np.zeros(b, dtype=bool)
    n_iter = np.zeros(b, dtype=np.int64)
    histories = [[float(j)] for j in J]
    messages = ["" for _ in range(b)]
    last_red = np.full(b, np.inf)

    def grow(i: np.ndarray) -> None:
        delta[i] = np.maximum(MU_FACTOR, delta[i] * MU_FACTOR)
        mu[i] = np.maximum(MU_MIN, mu[i] * delta[i])

    for _ in range(max_iter):
        idx = np.flatnonzero(~done)
        if idx.size == 0:
            break
        xs, us = x[idx], u[idx]
        d = _derivatives(dyn, cost, xs, us, start_time)
        back = _backward(dyn, d, xs, us, start_time, temperature, mu[idx], method)
        # Regularise the elements whose Quu is not positive definite, and retry them.
        while not back.ok.all():
            bad = np.flatnonzero(~back.ok)
            grow(idx[bad])
            over = mu[idx[bad]] > max_regularization
            if over.any():
                for i in idx[bad[over]]:
                    done[i] = True
                    messages[i] = MSG_REGULARIZATION.format(mu_max=max_regularization)
            retry = bad[~over]
            if retry.size:
                sub = _backward(
                    dyn,
                    _subset(d, retry),
                    xs[retry],
                    us[retry],
                    start_time,
                    temperature,
                    mu[idx[retry]],
                    method,
                )
                for field in ("K", "k", "Quu", "Qu", "Vx", "Vxx", "v", "dV1", "dV2", "ok"):
                    getattr(back, field)[retry] = getattr(sub, field)
            back.ok[bad[over]] = True  # dropped: done, handled above
            if not retry.size:
                break
        keep = ~done[idx]
        idx, back_idx = idx[keep], np.flatnonzero(keep)
        if idx.size == 0:
            continue
        dV1 = back.dV1[back_idx]
        Jc = J[idx]
        with np.errstate(over="ignore"):  # a huge tol: every decrement is below it
            scale = tol * (1.0 + np.abs(Jc))
        # Converged when the Newton decrement -k'Q_u = Q_u' Q_uu^-1 Q_u is below tol, with
        # (almost) no regularisation (a large mu shrinks k without the gradient being 0).
        expected_full = -dV1
        stop = (expected_full < scale) & (mu[idx] <= MU_CONVERGED)
        for i in idx[stop]:
            done[i] = converged[i] = True
            messages[i] = "converged: the Newton decrement is below tol."
        last_red[idx[stop]] = np.maximum(expected_full[stop], 0.0) / (1.0 + np.abs(Jc[stop]))
        search = np.flatnonzero(~stop)
        accepted = np.zeros(search.size, dtype=bool)
        for alpha in alphas:
            todo = np.flatnonzero(~accepted)
            if todo.size == 0:
                break
            sel = search[todo]  # positions within idx
            ii = idx[sel]
            bi = back_idx[sel]
            a = np.full(ii.size, alpha)
            xn, un = _rollout(dyn, x0[ii], u[ii], x[ii], back.K[bi], back.k[bi], a, start_time)
            Jn = _total(cost, xn, un, start_time)
            expected = -(alpha * back.dV1[bi] + alpha**2 * back.dV2[bi])
            actual = J[ii] - Jn
            ok = (actual > 0) & ((expected <= 0) | (actual >= ARMIJO * expected))
            for pos in np.flatnonzero(ok):
                i = ii[pos]
                x[i], u[i] = xn[pos], un[pos]
                rel = actual[pos] / (1.0 + abs(J[i]))
                J[i] = Jn[pos]
                histories[i].append(float(Jn[pos]))
                n_iter[i] += 1
                last_red[i] = rel
                small_mu = mu[i] <= MU_CONVERGED
                delta[i] = min(1.0 / MU_FACTOR, delta[i] / MU_FACTOR)
                mu[i] = mu[i] * delta[i] if mu[i] * delta[i] > MU_MIN else 0.0
                if rel < tol and small_mu:
                    done[i] = converged[i] = True
                    messages[i] = "converged: the reduction of the cost is below tol."
            accepted[todo[ok]] = True
        failed = idx[search[~accepted]]
        if failed.size:
            grow(failed)
            for i in failed:
                if mu[i] > max_regularization:
                    done[i] = True
                    messages[i] = MSG_REGULARIZATION.format(mu_max=max_regularization)
    for i in np.flatnonzero(~done):
        messages[i] = MSG_NOT_CONVERGED.format(max_iter=max_iter, reduction=last_red[i], tol=tol)

    # The Laplace quantities at the final nominal, unregularised: a curvature that needs
    # regularising there (a control the cost does not penalise, a cost unbounded below in
    # the controls, a saddle) means the Laplace approximation does not exist, and any
    # regularised numbers would be artefacts of mu (log Z = 9.16 for a free control).
    d = _derivatives(dyn, cost, x, u, start_time)
    mu_final = np.zeros(b)
    back = _backward(dyn, d, x, u, start_time, temperature, mu_final, method)
    if not back.ok.all():
        i = int(np.flatnonzero(~back.ok)[0])
        element = f" (element {i} of the batch)" if b > 1 else ""
        if back.singular[i]:
            message = MSG_NO_LAPLACE_SINGULAR.format(element=element, eig=float(back.min_eig[i]))
        else:
            message = MSG_NO_LAPLACE.format(element=element)
        raise _NoLaplaceError(message, i)
    with np.errstate(all="ignore"):
        soft_value = _soft_values(J, back.Quu, temperature)
    if not np.isfinite(soft_value).all():
        i = int(np.flatnonzero(~np.isfinite(soft_value))[0])
        raise ValueError(
            MSG_LAPLACE_OVERFLOW.format(element=f" (element {i} of the batch)" if b > 1 else "")
        )
    return _Batch(
        x=x,
        u=u,
        K=back.K,
        k=back.k,
        Quu=back.Quu,
        fx=np.array(d["fx"]),
        fu=np.array(d["fu"]),
        cost=J,
        soft_value=soft_value,
        converged=converged,
        n_iterations=n_iter,
        histories=histories,
        gradient=_gradient(d),
        regularization=mu_final,
        messages=messages,
        last_reduction=last_red,
    )


# ------------------------------------------------------------------------- validation
def _check_line_search(line_search: Any) -> tuple[float, ...]:
    if line_search is None:
        return DEFAULT_LINE_SEARCH
    values = as_real_array(line_search, "line_search")
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"line_search has shape {values.shape}, expected a non-empty 1-D list.")
    if not np.all((values > 0) & (values <= 1)):
        raise ValueError("line_search step sizes must be in (0, 1].")
    return tuple(float(a) for a in values)


def _check_problem(dynamics, cost, x0, u_init, start_time, *, batch: bool = False):
    x0 = as_real_array(x0, "x0")
    if batch:
        if x0.ndim != 2:
            raise ValueError(f"x0 has shape {x0.shape}, expected (n_batch, n_state).")
    else:
        x0 = check_vector(x0, "x0")
    check_finite(x0, "x0")
    u = as_real_array(u_init, "u_init")
    want = 3 if batch else 2
    if u.ndim != want or u.shape[-2] < 1 or u.shape[-1] < 1:
        shape = "(n_batch, horizon, n_control)" if batch else "(horizon, n_control)"
        raise ValueError(f"u_init has shape {u.shape}, expected {shape} with horizon >= 1.")
    check_finite(u, "u_init")
    n, m, horizon = x0.shape[-1], u.shape[-1], u.shape[-2]
    dyn = as_dynamics(dynamics, n, m)
    cost = as_cost(cost)
    cost.check_sizes(
        n, m, name="cost", problem="x0 has {n_state} entries and u_init {n_control} per step"
    )
    start_time = check_start_time(start_time, horizon)
    cost.check_times(start_time + horizon - 1, what="this solve")
    dyn.check_times(start_time + horizon - 1, what="this solve")
    return dyn, cost, x0, u, start_time


def _check_method(method: Any) -> str:
    if method not in METHODS:
        raise ValueError(f"method == {method!r}, must be one of {METHODS}.")
    return method


def _solver_options(
    temperature, method, max_iter, tol, regularization, max_regularization, line_search
) -> dict:
    regularization = float(check_scalar(regularization, "regularization", min_value=0.0))
    mu_max = check_positive(max_regularization, "max_regularization")
    if regularization > mu_max:
        raise ValueError(
            f"regularization == {regularization!r} exceeds max_regularization == {mu_max!r}."
        )
    return dict(
        temperature=check_temperature(temperature),
        method=_check_method(method),
        max_iter=check_int(max_iter, "max_iter", min_value=1),
        tol=check_positive(tol, "tol"),
        regularization=regularization,
        max_regularization=mu_max,
        line_search=_check_line_search(line_search),
    )


def _result(batch: _Batch, i: int, options: dict, start_time: int) -> ILQRResult:
    grad = batch.gradient[i]
    return ILQRResult(
        x=readonly(batch.x[i].copy()),
        u=readonly(batch.u[i].copy()),
        K=readonly(batch.K[i].copy()),
        k=readonly(batch.k[i].copy()),
        Quu=readonly(batch.Quu[i].copy()),
        fx=readonly(batch.fx[i].copy()),
        fu=readonly(batch.fu[i].copy()),
        cost=float(batch.cost[i]),
        soft_value=float(batch.soft_value[i]),
        temperature=options["temperature"],
        start_time=start_time,
        method=options["method"],
        converged=bool(batch.converged[i]),
        n_iterations=int(batch.n_iterations[i]),
        cost_history=readonly(np.array(batch.histories[i])),
        gradient=readonly(grad.copy()),
        gradient_norm=float(np.linalg.norm(grad)),
        regularization=float(batch.regularization[i]),
        message=batch.messages[i],
    )


def ilqr(
    dynamics: Any,
    cost: Any,
    x0: Any,
    u_init: Any,
    *,
    start_time: int = 0,
    temperature: float = 1.0,
    method: str = "ilqr",
    max_iter: int = 100,
    tol: float = 1e-9,
    regularization: float = 0.0,
    max_regularization: float = 1e10,
    line_search: Sequence[float] | None = None,
) -> ILQRResult:
    """The mode of ``p(xi) ∝ exp(-cost(xi)/temperature)`` by iLQR or DDP, with its curvature.

    Parameters
    ----------
    dynamics : Dynamics or callable
        ``f(x, u, t)`` (a :class:`~maxent_grid.continuous.Dynamics`; analytic or
        finite-difference Jacobians) or a plain callable ``f(x, u)`` on 1-D arrays
        (finite differences).
    cost : Cost or callable
        A :class:`~maxent_grid.continuous.Cost` or a callable ``c(x, u, t)``.
    x0 : array_like, shape (n_state,)
    u_init : array_like, shape (horizon, n_control)
        Initial controls; their horizon is the problem's.
    start_time : int, default 0
        Absolute time of step 0: costs and dynamics are evaluated at ``start_time + t``.
        Times are int64: ``start_time + horizon - 1 <= 2**63 - 1``.
    temperature : float, default 1.0
        Used for the Laplace quantities (``soft_value``, ``log_partition``,
        ``covariance``), not for the mode.
    method : {"ilqr", "ddp"}, default "ilqr"
    max_iter : int, default 100
        Maximum number of backward passes.
    tol : float, default 1e-9
        Relative tolerance on the (expected or actual) cost reduction.
    regularization : float, default 0.0
        Initial ``mu``.
    max_regularization : float, default 1e10
    line_search : sequence of float, optional
        Step sizes in ``(0, 1]``, largest first.

    Returns
    -------
    ILQRResult

    Raises
    ------
    ValueError
        For bad input, ``regularization > max_regularization``, and when the curvature
        ``Quu`` at the solution is not positive definite: no Laplace approximation exists
        (e.g. a zero control cost, or a cost unbounded below in the controls).
    TypeError
        For non-numeric ``x0``, ``u_init`` or ``line_search`` (text, ``None``, complex
        values, booleans).

    Warns
    -----
    ConvergenceWarning
        When ``max_iter`` is reached or the regularisation exceeds ``max_regularization``.

    Examples
    --------
    On a linear-quadratic problem iLQR takes exactly one step, to the soft-LQR mode:

    >>> import numpy as np
    >>> from maxent_grid.continuous import LinearDynamics, QuadraticCost, ilqr, soft_lqr
    >>> A, B = [[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]]
    >>> cost = QuadraticCost(np.eye(2), [[0.1]], Qf=10 * np.eye(2))
    >>> sol = ilqr(LinearDynamics(A, B), cost, [1.0, 0.0], np.zeros((20, 1)))
    >>> sol.converged, sol.n_iterations
    (True, 1)
    >>> lqr = soft_lqr(A, B, np.eye(2), [[0.1]], horizon=20, Qf=10 * np.eye(2))
    >>> bool(np.allclose(sol.K, lqr.K) and np.allclose(sol.Quu, lqr.Quu))
    True
    >>> bool(np.isclose(sol.log_partition, lqr.log_partition([1.0, 0.0])))
    True
    """
    dyn, cost, x0, u, start_time = _check_problem(dynamics, cost, x0, u_init, start_time)
    options = _solver_options(
        temperature, method, max_iter, tol, regularization, max_regularization, line_search
    )
    batch = _solve_batch(dyn, cost, x0[None], u[None], start_time=start_time, **options)
    result = _result(batch, 0, options, start_time)
    if not result.converged:
        warnings.warn(result.message, ConvergenceWarning, stacklevel=2)
    return result
