"""Learning continuous cost weights by the Laplace-approximate MaxEnt likelihood.

For demonstrations ``xi_1..xi_N`` (states and controls of a deterministic system) and a
linear cost ``cost_theta = sum_j theta_j phi_j`` (a :class:`~maxent_grid.continuous.WeightedCost`
whose terms are the features), the objective is the one of CONVENTIONS.md, with the
log-partition replaced by its Laplace estimate from iLQR (chapter, "Scaling to continuous
trajectory generation"):

.. math::

    L(\\theta) = \\frac1N \\sum_i \\Big[\\frac{\\mathrm{cost}_\\theta(\\xi_i)}{\\tau}
                 + \\log \\hat Z_\\theta(x_0^i)\\Big],\\qquad
    \\log \\hat Z = -\\frac{\\mathrm{cost}_\\theta(\\xi^*)}{\\tau}
                    - \\frac12 \\sum_t \\log\\det\\frac{Q_{uu,t}}{2\\pi\\tau},

a loss to *minimise* (the average negative log-likelihood of the demonstrations under the
Gaussian approximation, exact for linear dynamics and quadratic features).  Its gradient is
the moment gap of Eq. (7.2.1) with the model expectation taken under the Gaussian
approximation:

.. math::

    \\nabla L = \\frac1\\tau\\Big(\\frac1N \\sum_i \\phi(\\xi_i)
                - \\frac1N \\sum_i \\hat E_\\theta[\\phi \\mid x_0^i]\\Big),\\qquad
    \\hat E[\\phi_j] = \\sum_t \\Big[\\phi_j(\\bar z_t) + g_{j,t}' m_t
                 + \\tfrac12 \\mathrm{tr}\\big(H_{j,t} (\\Sigma_t + m_t m_t')\\big)\\Big],

where ``z_t = (x_t, u_t)``, ``m_t``, ``Sigma_t`` are the mean and covariance of the deviation
of ``z_t`` from the mode under the linearised closed loop
(:meth:`~maxent_grid.continuous.ILQRResult.marginals`), and ``g``, ``H`` the gradient and
(Gauss-Newton) curvature of feature ``j`` there.  By the envelope theorem this is the exact
gradient of ``L`` up to the change of the curvature with the mode (zero for quadratic
features on linear dynamics, where the whole approximation is exact).

Demonstrations that share a start state share one iLQR solve; each solve is warm-started
from the previous one during a fit.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from .._validation import FrozenArrays, check_scalar, check_temperature, readonly
from ..exceptions import ConvergenceWarning
from . import _lq
from ._checks import (
    as_real_array,
    check_finite,
    check_int,
    check_positive,
    check_start_time,
    check_vector,
)
from .costs import Cost, WeightedCost
from .ddp import ILQRResult, _NoLaplaceError, _result, _solve_batch, _solver_options
from .dynamics import as_dynamics

__all__ = [
    "LaplaceObjective",
    "LaplaceFit",
    "laplace_loss_and_gradient",
    "fit_laplace",
    "expected_features",
]

#: Relative tolerance of the check that demonstrations follow the dynamics.
DYNAMICS_TOL = 1e-6

MSG_TEMPERATURE_ZERO = (
    "temperature == 0 has no likelihood (log Z diverges); give a temperature > 0."
)
MSG_WEIGHTS_NO_LAPLACE = (
    "the Laplace approximation does not exist at {name} == {weights}: with these weights the "
    "curvature Quu at the iLQR solution from start state {start} is not positive definite "
    "(log Z = +inf, the loss is +inf there). Weights that leave a control unpenalised or "
    "make the cost concave in the controls (a zero or negative control-cost weight) are "
    "outside the model's domain; use weights whose cost is positive definite in the controls."
)
MSG_FIT_NO_LAPLACE = (
    "fit_laplace with lower_bound={lower_bound} ended at weights == {weights}, where the "
    "Laplace approximation does not exist (Quu at the iLQR solution from start state {start} "
    "is not positive definite). The optimiser tried {n_tried} weights outside that domain "
    "(the last: {tried}); keep a lower_bound (the default 1e-6 keeps the costs of "
    "non-negative features convex in the controls) or start from other initial_weights."
)


@dataclass(frozen=True, eq=False)
class LaplaceObjective(FrozenArrays):
    """The Laplace-approximate MaxEnt loss at some weights, and its pieces.

    Attributes
    ----------
    loss : float
        ``L(theta)`` (average negative log-likelihood under the Gaussian approximation).
    gradient : ndarray, shape (n_features,)
        ``(empirical_features - expected_features) / temperature``.
    empirical_features : ndarray, shape (n_features,)
        Mean feature totals of the demonstrations.
    expected_features : ndarray, shape (n_features,)
        Mean (over demonstrations) of the Gaussian-approximate model expectations.
    solutions : tuple of ILQRResult
        One per distinct start state.
    start_index : ndarray of int, shape (n_demonstrations,)
        Which solution each demonstration's start state uses.
    feature_names : tuple of str
    """

    loss: float
    gradient: np.ndarray
    empirical_features: np.ndarray
    expected_features: np.ndarray
    solutions: tuple[ILQRResult, ...]
    start_index: np.ndarray
    feature_names: tuple[str, ...]


@dataclass(frozen=True, eq=False)
class LaplaceFit(FrozenArrays):
    """The result of :func:`fit_laplace`.

    Attributes
    ----------
    weights : ndarray, shape (n_features,)
    cost : WeightedCost
        The features with the fitted weights.
    loss : float
    gradient : ndarray, shape (n_features,)
    loss_history : ndarray
        Loss at each objective evaluation of the optimiser (``inf`` at weights where the
        Laplace approximation does not exist, see :func:`fit_laplace`).
    converged : bool
    n_iterations : int
    message : str
    objective : LaplaceObjective
        The objective at the fitted weights.
    """

    weights: np.ndarray
    cost: WeightedCost
    loss: float
    gradient: np.ndarray
    loss_history: np.ndarray
    converged: bool
    n_iterations: int
    message: str
    objective: LaplaceObjective


# ---------------------------------------------------------------------------- preparation
@dataclass
class _Data:
    dynamics: Any
    terms: tuple[Cost, ...]
    names: tuple[str, ...]
    states: np.ndarray
    controls: np.ndarray
    starts: np.ndarray
    start_index: np.ndarray
    empirical: np.ndarray  # (N, F)
    start_time: int
    warm: np.ndarray  # (G, H, m)


def _as_terms(features: Any) -> tuple[tuple[Cost, ...], tuple[str, ...]]:
    if isinstance(features, WeightedCost):
        return features.terms, features.names
    if isinstance(features, Cost):
        return (features,), (features.name or "term0",)
    if isinstance(features, Sequence) and features and all(isinstance(f, Cost) for f in features):
        terms = tuple(features)
        return terms, tuple(t.name or f"term{j}" for j, t in enumerate(terms))
    raise TypeError(
        "features must be a WeightedCost or a non-empty sequence of Cost terms, got "
        f"{type(features).__name__}."
    )


def _check_terms(
    terms: Sequence[Cost], names: Sequence[str], n_state: int, n_control: int, problem: str
) -> None:
    """Every feature fits the problem's state and control sizes (the message names it)."""
    for j, (term, name) in enumerate(zip(terms, names, strict=True)):
        label = f"features[{j}]" if name == term.name else f"features[{j}] ({name!r})"
        term.check_sizes(n_state, n_control, name=label, problem=problem)


def _prepare(dynamics, features, states, controls, start_time) -> _Data:
    terms, names = _as_terms(features)
    x = as_real_array(states, "states")
    u = as_real_array(controls, "controls")
    if x.ndim == 2:
        x = x[None]
    if u.ndim == 2:
        u = u[None]
    if x.ndim != 3 or u.ndim != 3:
        raise ValueError(
            f"states has shape {x.shape} and controls {u.shape}; expected (n_demos, horizon + 1, "
            "n_state) and (n_demos, horizon, n_control)."
        )
    if x.shape[0] != u.shape[0] or x.shape[1] != u.shape[1] + 1 or u.shape[1] < 1:
        raise ValueError(
            f"states has shape {x.shape} but controls has {u.shape}: each demonstration of "
            "horizon H >= 1 has H controls and H + 1 states, and both need one entry per "
            "demonstration."
        )
    check_finite(x, "states")
    check_finite(u, "controls")
    n_demos, horizon, m = u.shape
    sizes = "states have {n_state} entries and controls {n_control}"
    dyn = as_dynamics(dynamics, x.shape[2], m, sizes)
    _check_terms(terms, names, x.shape[2], m, sizes)
    start_time = check_start_time(start_time, horizon)
    for term in terms:
        term.check_times(start_time + horizon - 1, what="learning from these demonstrations")
    dyn.check_times(start_time + horizon - 1, what="learning from these demonstrations")
    times = start_time + np.arange(horizon)
    predicted = dyn.step(x[:, :-1], u, times)
    gap = np.abs(predicted - x[:, 1:]) / (1.0 + np.abs(x[:, 1:]))
    if gap.max() > DYNAMICS_TOL:
        i, t, _ = (int(v) for v in np.argwhere(gap > DYNAMICS_TOL)[0])
        raise ValueError(
            f"demonstration {i} does not follow the dynamics at step {t}: f(x_t, u_t) differs "
            f"from x_(t+1) by {float(np.abs(predicted - x[:, 1:])[i, t].max()):.3g} (relative "
            f"tolerance {DYNAMICS_TOL:g}); Laplace learning needs deterministic, consistent "
            "demonstrations."
        )
    starts, start_index = np.unique(x[:, 0], axis=0, return_inverse=True)
    start_index = np.asarray(start_index).reshape(-1)
    warm = np.stack([u[start_index == g].mean(axis=0) for g in range(starts.shape[0])])
    empirical = np.stack([t.total(x, u, start_time=start_time) for t in terms], axis=-1)
    return _Data(dyn, terms, names, x, u, starts, start_index, empirical, start_time, warm)


def expected_features(solution: ILQRResult, features: Any) -> np.ndarray:
    """Feature expectations ``E[phi_j(xi)]`` under the Laplace (Gaussian) approximation.

    Second-order (delta-method) expectation around the mode, with the Gaussian marginals of
    the linearised closed loop; exact for quadratic features on linear dynamics.

    Parameters
    ----------
    solution : ILQRResult
        The mode and curvature (its temperature sets the covariance).
    features : WeightedCost or sequence of Cost

    Returns
    -------
    ndarray, shape (n_features,)
    """
    if not isinstance(solution, ILQRResult):
        raise TypeError(f"solution must be an ILQRResult, got {type(solution).__name__}.")
    terms, names = _as_terms(features)
    n_state, n_control = solution.x.shape[1], solution.u.shape[1]
    sizes = "the solution's states have {n_state} entries and its controls {n_control}"
    _check_terms(terms, names, n_state, n_control, sizes)
    for term in terms:
        term.check_times(solution.start_time + solution.horizon - 1, what="the solution")
    batch = _BatchView.of(solution)
    return _expected(batch, terms, solution.temperature, solution.start_time)[0]


@dataclass
class _BatchView:
    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    k: np.ndarray
    Quu: np.ndarray
    fx: np.ndarray
    fu: np.ndarray

    @classmethod
    def of(cls, sol: ILQRResult) -> _BatchView:
        return cls(
            *(np.asarray(a)[None] for a in (sol.x, sol.u, sol.K, sol.k, sol.Quu, sol.fx, sol.fu))
        )


def _expected(batch, terms, temperature, start_time) -> np.ndarray:
    """``(G, F)`` Gaussian-approximate expectations of each term's trajectory total."""
    g, horizon, m = batch.u.shape
    n = batch.x.shape[2]
    cov_u = _lq.control_covariance(batch.Quu, temperature)
    moments = _lq.propagate(
        batch.fx, batch.fu, batch.K, batch.k, cov_u, np.zeros((g, n)), np.zeros((g, n, n))
    )
    mx, mu = moments.x_mean[:, :horizon], moments.u_mean
    sxx = moments.x_cov[:, :horizon] + mx[..., :, None] * mx[..., None, :]
    suu = moments.u_cov + mu[..., :, None] * mu[..., None, :]
    sxu = moments.xu_cov + mx[..., :, None] * mu[..., None, :]
    mxf = moments.x_mean[:, horizon]
    sf = moments.x_cov[:, horizon] + mxf[..., :, None] * mxf[..., None, :]
    times = start_time + np.arange(horizon)
    out = np.zeros((g, len(terms)))
    for j, term in enumerate(terms):
        d = term.stage_derivatives(batch.x[:, :horizon], batch.u, times)
        stage = (
            d.l
            + np.sum(d.lx * mx, -1)
            + np.sum(d.lu * mu, -1)
            + 0.5 * np.einsum("...ij,...ji->...", d.lxx, sxx)
            + 0.5 * np.einsum("...ij,...ji->...", d.luu, suu)
            + np.einsum("...ij,...ji->...", d.lux, sxu)
        )
        total = np.broadcast_to(stage, (g, horizon)).sum(-1)
        if term.has_terminal:
            td = term.terminal_derivatives(batch.x[:, horizon])
            total = (
                total
                + td.l
                + np.sum(td.lx * mxf, -1)
                + 0.5 * np.einsum("...ij,...ji->...", td.lxx, sf)
            )
        out[:, j] = total
    return out


def _evaluate(data: _Data, weights: np.ndarray, temperature: float, options: dict):
    cost = WeightedCost(data.terms, weights, data.names)
    batch = _solve_batch(
        data.dynamics,
        cost,
        data.starts,
        data.warm,
        start_time=data.start_time,
        temperature=temperature,
        **options,
    )
    data.warm = batch.u.copy()
    log_z = -batch.soft_value / temperature  # (G,)
    expected = _expected(batch, data.terms, temperature, data.start_time)  # (G, F)
    demo_cost = data.empirical @ weights  # (N,)
    loss = float(np.mean(demo_cost / temperature + log_z[data.start_index]))
    empirical = data.empirical.mean(axis=0)
    model = expected[data.start_index].mean(axis=0)
    grad = (empirical - model) / temperature
    return loss, grad, empirical, model, batch


def _check_weights(weights: Any, n_features: int, name: str = "weights") -> np.ndarray:
    return check_vector(weights, name, n_features)


def _text(array: np.ndarray) -> str:
    """A compact one-line rendering of a weight vector or a state, for messages."""
    return np.array2string(np.asarray(array), precision=6, separator=", ", max_line_width=10**6)


def _no_laplace(data: _Data, weights: np.ndarray, error: _NoLaplaceError, name: str) -> str:
    return MSG_WEIGHTS_NO_LAPLACE.format(
        name=name, weights=_text(weights), start=_text(data.starts[error.element])
    )


def _wall(w: np.ndarray, feasible: dict) -> tuple[float, np.ndarray]:
    """The loss and gradient reported at weights ``w`` where the Laplace approximation does
    not exist (the true loss is ``+inf``).

    L-BFGS-B does not backtrack from ``+inf`` (scipy takes it as "no further decrease" and
    stops early), so ``w`` gets a steep finite wall instead: the quadratic
    ``f_f + g_f's + c |s|^2 / 2`` in ``s = w - w_f`` through the last feasible point
    ``(w_f, f_f, g_f)``, whose curvature ``c > 0`` lifts it at ``w`` above every loss seen
    so far.  So the line search never accepts ``w``, and its interpolation, with a
    gradient consistent with the wall, steps back towards ``w_f``.
    """
    step = w - feasible["w"]
    slope = float(feasible["grad"] @ step)
    top = feasible["top"]
    height = top + 1.0 + abs(top) + 2.0 * abs(slope)
    squared = float(step @ step)
    curvature = 2.0 * (height - feasible["loss"] - slope) / squared if squared > 0 else 0.0
    return height, feasible["grad"] + curvature * step


def laplace_loss_and_gradient(
    dynamics: Any,
    features: Any,
    states: Any,
    controls: Any,
    weights: Any,
    *,
    temperature: float = 1.0,
    start_time: int = 0,
    method: str = "ilqr",
    max_iter: int = 100,
    tol: float = 1e-10,
) -> LaplaceObjective:
    """The Laplace-approximate MaxEnt loss and its gradient (module docstring).

    Parameters
    ----------
    dynamics : Dynamics or callable
    features : WeightedCost or sequence of Cost
        The feature terms (a WeightedCost's own weights are ignored).
    states : array_like, shape (n_demos, horizon + 1, n_state)
    controls : array_like, shape (n_demos, horizon, n_control)
        Demonstrations; they must follow the dynamics.
    weights : array_like, shape (n_features,)
    temperature : float, default 1.0
        ``> 0``.
    start_time : int, default 0
    method, max_iter, tol
        Options of the inner iLQR solves.

    Returns
    -------
    LaplaceObjective
        ``loss`` and ``gradient`` (of a loss to minimise).

    Examples
    --------
    On a scalar LQ problem the loss is the exact negative log-likelihood:

    >>> import numpy as np
    >>> from maxent_grid.continuous import LinearDynamics, TrackingCost, soft_lqr, sample_laplace
    >>> from maxent_grid.continuous import laplace_loss_and_gradient
    >>> dyn = LinearDynamics([[1.0]], [[1.0]])
    >>> feats = [TrackingCost([1.0], n_control=1, name="x"),
    ...          TrackingCost([0.0], control_weight=[1.0], name="u")]
    >>> lqr = soft_lqr([[1.0]], [[1.0]], [[2.0]], [[1.0]], horizon=5)
    >>> demo = sample_laplace(dyn, lqr, rng=0, n_samples=4, x0=[1.0])
    >>> obj = laplace_loss_and_gradient(dyn, feats, demo.x, demo.u, [2.0, 1.0])
    >>> obj.gradient.shape, obj.feature_names
    ((2,), ('x', 'u'))
    """
    temperature = check_temperature(temperature)
    if temperature == 0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    data = _prepare(dynamics, features, states, controls, start_time)
    w = _check_weights(weights, len(data.terms))
    options = _solver_options(temperature, method, max_iter, tol, 0.0, 1e10, None)
    options.pop("temperature")
    try:
        loss, grad, emp, model, batch = _evaluate(data, w, temperature, options)
    except _NoLaplaceError as error:
        raise ValueError(_no_laplace(data, w, error, "weights")) from error
    if not batch.converged.all():
        warnings.warn(
            f"{int(np.sum(~batch.converged))} iLQR solve(s) did not converge; the Laplace "
            "loss is approximate: raise max_iter or loosen tol.",
            ConvergenceWarning,
            stacklevel=2,
        )
    full = dict(options, temperature=temperature)
    sols = tuple(_result(batch, i, full, data.start_time) for i in range(data.starts.shape[0]))
    return LaplaceObjective(
        loss=loss,
        gradient=readonly(grad),
        empirical_features=readonly(emp),
        expected_features=readonly(model),
        solutions=sols,
        start_index=readonly(data.start_index.copy()),
        feature_names=data.names,
    )


def fit_laplace(
    dynamics: Any,
    features: Any,
    states: Any,
    controls: Any,
    *,
    temperature: float = 1.0,
    initial_weights: Any = None,
    lower_bound: float | None = 1e-6,
    start_time: int = 0,
    tol: float = 1e-6,
    max_iter: int = 200,
    method: str = "ilqr",
    solver_max_iter: int = 100,
    solver_tol: float = 1e-10,
) -> LaplaceFit:
    """Fit cost weights by minimising the Laplace-approximate MaxEnt loss (L-BFGS-B).

    Parameters
    ----------
    dynamics, features, states, controls, temperature, start_time
        As in :func:`laplace_loss_and_gradient`.
    initial_weights : array_like, shape (n_features,), optional
        Defaults to ones.
    lower_bound : float or None, default 1e-6
        Lower bound of every weight (costs made of non-negative features stay
        non-negative and ``Quu`` positive definite); ``None`` leaves the weights free
        (see Notes).
    tol : float, default 1e-6
        L-BFGS-B's ``gtol`` on the projected gradient (max-norm).  ``converged`` is True
        when L-BFGS-B reports success, by this rule or by its ``ftol`` rule (the loss no
        longer decreases at float64 precision: the loss comes from inner iLQR solves to
        ``solver_tol``, which limit how small the gradient can get); ``message`` says
        which, and ``objective.gradient`` holds the gradient at the result.
    max_iter : int, default 200
        L-BFGS-B iterations.
    method, solver_max_iter, solver_tol
        Options of the inner iLQR solves.

    Returns
    -------
    LaplaceFit

    Raises
    ------
    ValueError
        For bad input; when the Laplace approximation does not exist at
        ``initial_weights``; and when, with ``lower_bound=None``, the fit cannot end inside
        the domain where it exists (the message lists the weights tried).

    Warns
    -----
    ConvergenceWarning
        When L-BFGS-B stops before ``tol`` or an inner solve does not converge.

    Notes
    -----
    Learning from continuous demonstrations with the Laplace approximation (chapter,
    "Scaling to continuous trajectory generation" and "Learning cost functions from
    samples"): the only model computations are one iLQR solve per start state and the
    Gaussian marginals around its mode, so "sampling from the model is no more expensive
    than optimization".

    The loss is finite only where the curvature ``Quu`` at the iLQR solution is positive
    definite, and it grows to ``+inf`` at the edge of that domain (``log det Quu -> -inf``).
    Outside it (``lower_bound=None`` lets L-BFGS-B try, say, a negative control weight) the
    loss is ``+inf``; such points are recorded as ``inf`` in ``loss_history`` and reported
    to L-BFGS-B as a steep wall above every loss seen, so that its line search backtracks
    into the domain (scipy's L-BFGS-B stops, without converging, at a literal ``inf``).
    An interior minimum is therefore found as with a bound.
    """
    temperature = check_temperature(temperature)
    if temperature == 0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    tol = check_positive(tol, "tol")
    if lower_bound is not None:
        lower_bound = float(check_scalar(lower_bound, "lower_bound"))
    data = _prepare(dynamics, features, states, controls, start_time)
    n_features = len(data.terms)
    w0 = (
        np.ones(n_features)
        if initial_weights is None
        else _check_weights(initial_weights, n_features, "initial_weights")
    )
    if lower_bound is not None and (w0 < lower_bound).any():
        raise ValueError(
            f"initial_weights == {_text(w0)}: every weight must be >= lower_bound == "
            f"{lower_bound:g}."
        )
    options = _solver_options(temperature, method, solver_max_iter, solver_tol, 0.0, 1e10, None)
    options.pop("temperature")
    history: list[float] = []
    unconverged = [0]
    tried: list[np.ndarray] = []  # weights outside the Laplace domain
    feasible: dict[str, Any] = dict(w=None, loss=None, grad=None, top=-np.inf)

    def fun(w: np.ndarray):
        w = np.array(w, dtype=np.float64)
        try:
            loss, grad, *_rest, batch = _evaluate(data, w, temperature, options)
        except _NoLaplaceError as error:
            if feasible["w"] is None:  # the initial weights: nowhere to go back to
                raise ValueError(_no_laplace(data, w, error, "initial_weights")) from error
            tried.append(w)
            history.append(np.inf)
            return _wall(w, feasible)
        unconverged[0] += int(np.sum(~batch.converged))
        history.append(loss)
        feasible.update(w=w, loss=loss, grad=grad, top=max(feasible["top"], loss))
        return loss, grad

    result = optimize.minimize(
        fun,
        w0,
        jac=True,
        method="L-BFGS-B",
        bounds=None if lower_bound is None else [(lower_bound, None)] * n_features,
        options=dict(
            maxiter=check_int(max_iter, "max_iter", min_value=1), gtol=float(tol), ftol=1e-15
        ),
    )
    weights = np.asarray(result.x, dtype=np.float64)
    try:
        loss, grad, emp, model, batch = _evaluate(data, weights, temperature, options)
    except _NoLaplaceError as error:  # not expected: L-BFGS-B accepts no wall point
        raise ValueError(
            MSG_FIT_NO_LAPLACE.format(
                lower_bound=lower_bound,
                weights=_text(weights),
                start=_text(data.starts[error.element]),
                n_tried=len(tried),
                tried=_text(tried[-1]) if tried else "none",
            )
        ) from error
    full = dict(options, temperature=temperature)
    sols = tuple(_result(batch, i, full, data.start_time) for i in range(data.starts.shape[0]))
    objective = LaplaceObjective(
        loss=loss,
        gradient=readonly(grad),
        empirical_features=readonly(emp),
        expected_features=readonly(model),
        solutions=sols,
        start_index=readonly(data.start_index.copy()),
        feature_names=data.names,
    )
    converged = bool(result.success)
    if not converged:
        warnings.warn(
            f"fit_laplace stopped before tol={tol:g}: {result.message}; raise max_iter or "
            "loosen tol.",
            ConvergenceWarning,
            stacklevel=2,
        )
    if unconverged[0]:
        warnings.warn(
            f"{unconverged[0]} inner iLQR solve(s) did not converge; raise solver_max_iter "
            "or loosen solver_tol.",
            ConvergenceWarning,
            stacklevel=2,
        )
    return LaplaceFit(
        weights=readonly(weights),
        cost=WeightedCost(data.terms, weights, data.names),
        loss=loss,
        gradient=readonly(grad),
        loss_history=readonly(np.array(history)),
        converged=converged,
        n_iterations=int(result.nit),
        message=str(result.message),
        objective=objective,
    )
