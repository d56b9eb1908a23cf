"""Costs of continuous trajectories: quadratic, tracking, structured hinges, weighted sums.

A trajectory ``xi = (x_0, u_0, ..., u_{H-1}, x_H)`` of horizon ``H`` costs

.. math::

    \\mathrm{cost}(\\xi) = \\sum_{t < H} c(x_t, u_t, t) + c_H(x_H),

and the MaxEnt model is ``p(xi) ∝ exp(-cost(xi) / temperature)`` over the controls (the
states follow from the deterministic dynamics).  ``t`` is the *absolute* time: a solver
started at ``start_time`` evaluates ``c(x, u, start_time + i)``.

The 1/2 convention
------------------
Quadratic terms carry a factor 1/2 (:class:`QuadraticCost`, :class:`TrackingCost`), as in
the LQR literature and :func:`~maxent_grid.continuous.soft_lqr`:
``c = x'Qx/2 + u'Ru/2 + u'Nx + q'x + r'u``.  The structured costs of the chapter
(Sec. 7.2, "Classes of moments" and "Structured Cost Families") are written *without* it:
:class:`ResidualCost` is ``sum_k g_k(x)^2``, or ``sum_k max(0, g_k(x))^2`` for a hinge, so
that a feature value is exactly the chapter's ``max^2(0, g(x))``.

Interface
---------
Every cost is vectorised: ``stage(x, u, t)`` takes ``x (..., n_state)``, ``u (..., n_control)``
and an int or integer array ``t`` broadcastable against the leading dimensions, and returns
``(...)``; ``terminal(x)`` returns ``(...)``.  ``stage_derivatives`` returns a
:class:`StageDerivatives` (value, gradients and curvatures), ``terminal_derivatives`` a
:class:`TerminalDerivatives`.  The base class differentiates by finite differences; the
classes here are analytic.  Residual costs report the Gauss-Newton curvature
``2 sum_k [active] grad g_k grad g_k'`` (positive semi-definite; it drops the term
``g_k hess g_k``), the curvature iLQR and the Laplace approximation use.

Costs add and scale: ``learned + 100.0 * HalfPlaneCost(...)`` is a :class:`WeightedCost`, the
way to add test-time costs and constraints to a learned cost (chapter Sec. 7.5).

Sizes and copies
----------------
A cost that fixes the state or control size (``n_state``, ``n_control``: the shapes of its
arrays) rejects inputs of another size with a ``ValueError`` instead of broadcasting, and
every solver checks its cost (or features) against the problem with
:meth:`Cost.check_sizes`.  A :class:`ResidualCost` or :class:`FunctionCost` whose function
fails on, or returns the wrong shape for, the states it is given raises a ``ValueError``
naming the cost; one that returns ``None``, text or complex values raises a ``TypeError``,
and one that returns NaN for finite states a ``ValueError`` (except at a solver's trial
points, where a NaN cost rejects that step: :func:`trial_points`).  ``x`` and ``u`` given
to a cost's methods are checked alike (``None``, text and complex values are refused).
Costs keep read-only *copies* of the arrays they are given.
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Callable, Iterator, Sequence
from typing import Any, NamedTuple

import numpy as np

from .._validation import check_flag, check_name
from ._checks import (
    ReadOnlyArraysOnLoad,
    as_real_array,
    callback_array,
    check_finite,
    check_int,
    check_positive_definite,
    check_sequence,
    check_start_time,
    check_symmetric,
    check_time_index,
    check_vector,
    frozen,
)

__all__ = [
    "StageDerivatives",
    "TerminalDerivatives",
    "Cost",
    "QuadraticCost",
    "TrackingCost",
    "ResidualCost",
    "HalfPlaneCost",
    "ControlHalfPlaneCost",
    "FunctionCost",
    "WeightedCost",
    "as_cost",
]

#: Relative step of the finite-difference Hessians (about eps ** (1/4)).
FD_HESSIAN_STEP = 1e-4
#: Relative step of the finite-difference gradients (about eps ** (1/3)).
FD_GRADIENT_STEP = 6e-6

MSG_COST_SIZES = "{name} has {sizes} ({label}), but {problem}."
MSG_INPUT_SIZE = "{arg} has shape {shape}, expected (..., {size}): {label} is built for {what}."
MSG_RESIDUAL_FAILED = (
    "the {which} function of {label} failed on states of shape {shape} ({error}); it must "
    "accept stacked states (..., n_state) of the problem's size."
)
MSG_RESIDUAL_SHAPE = (
    "the {which} function of {label} returned shape {got} for states of shape {shape}, "
    "expected {want}."
)
MSG_CALLBACK_NAN = (
    "the {which} function of {label} returned NaN for finite inputs ({where}); a cost must "
    "be a number (+inf for a forbidden state)."
)
MSG_FUNCTION_COST_SHAPE = (
    "the {which} function of {label} returned shape {got}{where}, expected {want}: it must "
    "return one cost per {per}."
)


#: Whether costs are being evaluated at a solver's trial points (line-search rollouts),
#: where a NaN from a user's function marks a rejected step instead of an error.
_TRIAL_POINTS: contextvars.ContextVar[bool] = contextvars.ContextVar(
    "maxent_grid_continuous_trial_points", default=False
)
#: ``u`` not given to :meth:`Cost._inputs` (``None`` is a bad ``u``, not a missing one).
_NO_CONTROL = object()


@contextlib.contextmanager
def trial_points() -> Iterator[None]:
    """Within this block, NaN values of user cost functions pass through (the solvers map a
    non-finite trial cost to ``+inf``: a diverged or undefined trial step is rejected);
    elsewhere they are a ``ValueError`` naming the function."""
    token = _TRIAL_POINTS.set(True)
    try:
        yield
    finally:
        _TRIAL_POINTS.reset(token)


def _refuse_nan(
    values: np.ndarray,
    lead: tuple[int, ...],
    which: str,
    label: str,
    inputs: dict[str, np.ndarray],
) -> None:
    """Raise :data:`MSG_CALLBACK_NAN` if a user function returned NaN where its inputs are
    finite (outside the solvers' trial points).  ``values`` has shape ``lead`` (or ``lead``
    followed by more axes: a residual's ``k``), the leading shape the ``inputs`` (name ->
    array ``(..., size)``) broadcast to."""
    if _TRIAL_POINTS.get() or not np.isnan(values).any():
        return
    nan = np.isnan(values)
    if nan.ndim > len(lead):
        nan = nan.reshape(nan.shape[: len(lead)] + (-1,)).any(axis=-1)
    nan = np.broadcast_to(nan, lead)
    finite = np.ones(lead, dtype=bool)
    for array in inputs.values():
        finite &= np.broadcast_to(np.isfinite(array).all(axis=-1), lead)
    bad = nan & finite
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = ", ".join(
            f"{name} == {np.broadcast_to(array, lead + array.shape[-1:])[index].tolist()}"
            for name, array in inputs.items()
        )
        raise ValueError(MSG_CALLBACK_NAN.format(which=which, label=label, where=where))


class StageDerivatives(NamedTuple):
    """Value and derivatives of a stage cost at ``(x, u, t)``.

    Shapes: ``l (...)``, ``lx (..., n)``, ``lu (..., m)``, ``lxx (..., n, n)``,
    ``luu (..., m, m)``, ``lux (..., m, n)`` (Tassa et al. 2012 notation).
    """

    l: np.ndarray
    lx: np.ndarray
    lu: np.ndarray
    lxx: np.ndarray
    luu: np.ndarray
    lux: np.ndarray

    def __add__(self, other: StageDerivatives) -> StageDerivatives:  # type: ignore[override]
        return StageDerivatives(*(a + b for a, b in zip(self, other, strict=True)))

    def scale(self, weight: float) -> StageDerivatives:
        return StageDerivatives(*(weight * a for a in self))


class TerminalDerivatives(NamedTuple):
    """Value and derivatives of a terminal cost.

    Shapes: ``l (...)``, ``lx (..., n)``, ``lxx (..., n, n)``.
    """

    l: np.ndarray
    lx: np.ndarray
    lxx: np.ndarray

    def __add__(self, other: TerminalDerivatives) -> TerminalDerivatives:  # type: ignore[override]
        return TerminalDerivatives(*(a + b for a, b in zip(self, other, strict=True)))

    def scale(self, weight: float) -> TerminalDerivatives:
        return TerminalDerivatives(*(weight * a for a in self))


def _shape_text(shape: tuple) -> str:
    """``(3, k)``: a shape with symbolic entries, for messages."""
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def _as_time(t: Any) -> Any:
    return t if np.ndim(t) == 0 else np.asarray(t)


def _lead(x: np.ndarray, u: np.ndarray | None, t: Any) -> tuple[int, ...]:
    shapes = [x.shape[:-1], np.shape(t)]
    if u is not None:
        shapes.append(u.shape[:-1])
    return np.broadcast_shapes(*shapes)


def _fd_derivatives(fn: Callable[[np.ndarray], np.ndarray], z: np.ndarray):
    """Value, gradient and Hessian of ``fn`` at ``z (..., d)`` by central differences."""
    d = z.shape[-1]
    value = fn(z)
    h = FD_GRADIENT_STEP * np.maximum(1.0, np.abs(z))
    eye = np.eye(d)
    steps = eye * h[..., None, :]
    grad = (fn(z[..., None, :] + steps) - fn(z[..., None, :] - steps)) / (2.0 * h)
    hh = FD_HESSIAN_STEP * np.maximum(1.0, np.abs(z))
    si = (eye * hh[..., None, :])[..., :, None, :]  # (..., d, 1, d)
    sj = (eye * hh[..., None, :])[..., None, :, :]  # (..., 1, d, d)
    zz = z[..., None, None, :]
    fpp = fn(zz + si + sj)
    fpm = fn(zz + si - sj)
    fmp = fn(zz - si + sj)
    fmm = fn(zz - si - sj)
    hess = (fpp - fpm - fmp + fmm) / (4.0 * hh[..., :, None] * hh[..., None, :])
    hess = 0.5 * (hess + np.swapaxes(hess, -1, -2))
    return value, grad, hess


class Cost(ReadOnlyArraysOnLoad):
    """Base class of trajectory costs (see the module docstring for the interface).

    Subclasses implement :meth:`stage` and, when there is one, :meth:`terminal`; they may
    override the derivative methods with analytic ones.

    Attributes
    ----------
    n_steps : int or None
        For time-varying costs, the number of stage times they are defined for; ``None``
        when time-invariant.
    n_state, n_control : int or None
        The state and control sizes the cost is built for (``None``: it does not fix
        them, e.g. a :class:`ResidualCost` or a :class:`FunctionCost`).  Solvers check
        them against the problem with :meth:`check_sizes`.
    name : str or None
        A label, used as a feature name by :class:`WeightedCost`.
    """

    n_steps: int | None = None
    n_state: int | None = None
    n_control: int | None = None
    name: str | None = None

    # ------------------------------------------------------------------ checks
    def _label(self) -> str:
        """``"TrackingCost 'lane'"``: the class and name, for messages."""
        kind = type(self).__name__
        return f"{kind} {self.name!r}" if self.name else kind

    def check_sizes(
        self,
        n_state: int,
        n_control: int,
        *,
        name: str = "cost",
        problem: str = "the problem has n_state={n_state}, n_control={n_control}",
    ) -> None:
        """Raise ``ValueError`` unless the cost fits states of ``n_state`` entries and
        controls of ``n_control``.

        Only the sizes the cost fixes (``n_state``, ``n_control`` not ``None``) are
        compared; ``name`` names the argument that holds the cost and ``problem`` says, in
        the caller's terms, where the problem's sizes come from (formatted with
        ``n_state`` and ``n_control``).

        Examples
        --------
        >>> from maxent_grid.continuous import TrackingCost
        >>> TrackingCost([1.0, 1.0], n_control=1).check_sizes(1, 1)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: cost has n_state=2, n_control=1 (TrackingCost), but the problem has ...
        """
        known = [
            (label, mine, theirs)
            for label, mine, theirs in (
                ("n_state", self.n_state, n_state),
                ("n_control", self.n_control, n_control),
            )
            if mine is not None
        ]
        if any(mine != theirs for _, mine, theirs in known):
            raise ValueError(
                MSG_COST_SIZES.format(
                    name=name,
                    sizes=", ".join(f"{label}={mine}" for label, mine, _ in known),
                    label=self._label(),
                    problem=problem.format(n_state=n_state, n_control=n_control),
                )
            )

    def _inputs(self, x: Any, u: Any = _NO_CONTROL) -> tuple[np.ndarray, np.ndarray | None]:
        """``x`` (and ``u``) as float arrays, their last axes checked against the sizes the
        cost fixes (a ``ValueError`` naming them otherwise: without it a cost built for
        two states silently broadcasts over one).  ``None``, text and complex values are a
        ``TypeError`` naming ``x`` or ``u``; a scalar has no state axis (``ValueError``).
        Finiteness is not checked: the solvers evaluate diverged trial states on purpose."""
        x = as_real_array(x, "x")
        u = None if u is _NO_CONTROL else as_real_array(u, "u")
        for arg, array, size, what in (
            ("x", x, self.n_state, "n_state"),
            ("u", u, self.n_control, "n_control"),
        ):
            if array is not None and array.ndim == 0:
                want = what if size is None else size
                raise ValueError(
                    f"{arg} has shape (), expected (..., {want}) for {self._label()}: one "
                    f"{arg} is a vector, stacked ones an array."
                )
            if array is not None and size is not None and array.shape[-1:] != (size,):
                raise ValueError(
                    MSG_INPUT_SIZE.format(
                        arg=arg,
                        shape=array.shape,
                        size=size,
                        label=self._label(),
                        what=f"{what}={size}",
                    )
                )
        return x, u

    # ------------------------------------------------------------------ values
    def stage(self, x: np.ndarray, u: np.ndarray, t: Any) -> np.ndarray:
        """Stage cost ``c(x, u, t)``, shape ``(...)``."""
        raise NotImplementedError(  # abstract: every concrete cost defines its stage cost
            f"{type(self).__name__} must implement stage(x, u, t), the abstract method of Cost."
        )

    def terminal(self, x: np.ndarray) -> np.ndarray:
        """Terminal cost ``c_H(x)``, shape ``(...)``; zero unless overridden."""
        return np.zeros(np.shape(x)[:-1])

    @property
    def has_terminal(self) -> bool:
        """Whether :meth:`terminal` is overridden (a non-zero terminal cost)."""
        return type(self).terminal is not Cost.terminal

    def total(self, x: Any, u: Any, *, start_time: int = 0) -> np.ndarray:
        """``cost(xi)`` of trajectories ``x (..., H + 1, n)``, ``u (..., H, m)``, shape ``(...)``.

        Examples
        --------
        >>> import numpy as np
        >>> from maxent_grid.continuous import QuadraticCost
        >>> cost = QuadraticCost([[2.0]], [[1.0]])  # x^2 + u^2 / 2 per step
        >>> float(cost.total(np.array([[1.0], [1.0]]), np.array([[2.0]])))
        3.0
        """
        x, u = self._inputs(x, u)
        if x.ndim < 2 or u.ndim < 2:
            raise ValueError(
                f"x has shape {x.shape} and u {u.shape}; expected trajectories (..., horizon "
                "+ 1, n_state) and (..., horizon, n_control)."
            )
        horizon = u.shape[-2]
        if x.shape[-2] != horizon + 1:
            raise ValueError(
                f"x has {x.shape[-2]} states but u has {horizon} controls; a trajectory of "
                f"horizon {horizon} has {horizon + 1} states."
            )
        start_time = check_start_time(start_time, horizon)
        times = start_time + np.arange(horizon)
        running = self.stage(x[..., :horizon, :], u, times).sum(axis=-1)
        return running + self.terminal(x[..., horizon, :])

    # ------------------------------------------------------------- derivatives
    def stage_derivatives(self, x: np.ndarray, u: np.ndarray, t: Any) -> StageDerivatives:
        """Value, gradients and curvatures at ``(x, u, t)`` (finite differences here)."""
        x, u = self._inputs(x, u)
        n, m = x.shape[-1], u.shape[-1]
        lead = _lead(x, u, t)
        z = np.concatenate(
            [np.broadcast_to(x, lead + (n,)), np.broadcast_to(u, lead + (m,))], axis=-1
        )
        tt = np.broadcast_to(np.asarray(t), lead)

        def fn(zs: np.ndarray) -> np.ndarray:
            extra = zs.ndim - 1 - len(lead)
            ts = tt.reshape(lead + (1,) * extra)
            return self.stage(zs[..., :n], zs[..., n:], ts)

        value, grad, hess = _fd_derivatives(fn, z)
        return StageDerivatives(
            value,
            grad[..., :n],
            grad[..., n:],
            hess[..., :n, :n],
            hess[..., n:, n:],
            hess[..., n:, :n],
        )

    def terminal_derivatives(self, x: np.ndarray) -> TerminalDerivatives:
        """Value, gradient and curvature of the terminal cost (finite differences here)."""
        x, _ = self._inputs(x)
        n = x.shape[-1]
        if not self.has_terminal:
            lead = x.shape[:-1]
            return TerminalDerivatives(
                np.zeros(lead), np.zeros(lead + (n,)), np.zeros(lead + (n, n))
            )
        return TerminalDerivatives(*_fd_derivatives(self.terminal, x))

    # --------------------------------------------------------------- algebra
    def __add__(self, other: Any) -> WeightedCost:
        if not isinstance(other, Cost):
            return NotImplemented
        return WeightedCost._join([(1.0, self), (1.0, other)])

    def __radd__(self, other: Any) -> Cost:
        if isinstance(other, int | float) and other == 0:  # sum([...]) starts at 0
            return self
        return NotImplemented

    def __mul__(self, weight: Any) -> WeightedCost:
        if isinstance(weight, bool) or not isinstance(
            weight, int | float | np.integer | np.floating
        ):
            return NotImplemented
        if not np.isfinite(weight):
            raise ValueError(f"a cost weight must be finite, got {weight!r}.")
        return WeightedCost._join([(float(weight), self)])

    __rmul__ = __mul__

    def check_times(self, last_time: int, *, what: str = "the solver") -> None:
        """Raise unless stage times ``0 .. last_time`` are defined for this cost."""
        if self.n_steps is not None and last_time >= self.n_steps:
            raise ValueError(
                f"cost has per-step terms for times 0..{self.n_steps - 1}, but {what} needs "
                f"time {last_time} (start_time + horizon - 1)."
            )


# ---------------------------------------------------------------------------- quadratic
class QuadraticCost(Cost):
    """``c = x'Qx/2 + u'Ru/2 + u'Nx + q'x + r'u``, ``c_H = x'Qf x/2 + qf'x``.

    Parameters
    ----------
    Q : array_like, shape (n, n) or per-step (n_steps, n, n)
        Symmetric.
    R : array_like, shape (m, m) or per-step (n_steps, m, m)
        Symmetric.
    q, r, N : array_like, optional
        Linear terms ``(n,)``, ``(m,)`` and the cross term ``(m, n)``, or per-step.
    Qf, qf : array_like, optional
        Terminal terms ``(n, n)`` (symmetric) and ``(n,)``; zero by default.
    name : str, optional

    Every array is copied (read-only copies): changing the caller's array afterwards
    changes neither the cost nor the checks it passed (``R`` positive definite).

    Notes
    -----
    This is exactly the cost of :func:`~maxent_grid.continuous.soft_lqr`, so an iLQR on
    linear dynamics with this cost converges in one iteration to the soft-LQR mode.

    Examples
    --------
    >>> from maxent_grid.continuous import QuadraticCost
    >>> cost = QuadraticCost([[1.0]], [[2.0]], q=[1.0])
    >>> float(cost.stage([2.0], [1.0], 0))  # 4/2 + 2/2 + 2
    5.0
    """

    def __init__(
        self,
        Q: Any,
        R: Any,
        *,
        q: Any = None,
        r: Any = None,
        N: Any = None,
        Qf: Any = None,
        qf: Any = None,
        name: str | None = None,
    ) -> None:
        q_arr = as_real_array(Q, "Q")
        r_arr = as_real_array(R, "R")
        if q_arr.ndim not in (2, 3) or q_arr.shape[-1] != q_arr.shape[-2]:
            raise ValueError(f"Q has shape {q_arr.shape}, expected (n, n) or (n_steps, n, n).")
        if r_arr.ndim not in (2, 3) or r_arr.shape[-1] != r_arr.shape[-2]:
            raise ValueError(f"R has shape {r_arr.shape}, expected (m, m) or (n_steps, m, m).")
        n, m = q_arr.shape[-1], r_arr.shape[-1]
        steps = None
        for label, arr, nd in (("Q", Q, 2), ("R", R, 2), ("q", q, 1), ("r", r, 1), ("N", N, 2)):
            if arr is not None and np.ndim(arr) == nd + 1:
                length = int(np.shape(arr)[0])
                if steps is not None and length != steps:
                    raise ValueError(
                        f"{label} has {length} steps but another per-step term has {steps}."
                    )
                steps = length
        self.n_steps = steps
        h = steps

        def seq(value, label, tail, what):
            out = check_sequence(value, label, h, tail, what)
            return out if h is not None else out[0]

        self.Q = frozen(seq(q_arr, "Q", (n, n), "n, n"))
        self.R = frozen(seq(r_arr, "R", (m, m), "m, m"))
        check_symmetric(self.Q, "Q")
        check_symmetric(self.R, "R")
        check_positive_definite(
            self.R,
            "R",
            "the control cost u'Ru/2 must be positive definite (else the controls' Gaussian "
            "of the Laplace approximation does not exist).",
        )
        self.q = frozen(seq(np.zeros(n) if q is None else q, "q", (n,), "n,"))
        self.r = frozen(seq(np.zeros(m) if r is None else r, "r", (m,), "m,"))
        self.N = frozen(seq(np.zeros((m, n)) if N is None else N, "N", (m, n), "m, n"))
        self.Qf = frozen(
            check_sequence(np.zeros((n, n)) if Qf is None else Qf, "Qf", 1, (n, n), "n, n")[0]
        )
        check_symmetric(self.Qf, "Qf")
        self.qf = frozen(check_vector(np.zeros(n) if qf is None else qf, "qf", n))
        self._terminal = Qf is not None or qf is not None
        self.n_state, self.n_control = n, m
        self.name = check_name(name)

    def _at(self, t: Any):
        if self.n_steps is None:
            return self.Q, self.R, self.q, self.r, self.N
        i = check_time_index(t, self.n_steps, self._label())
        return self.Q[i], self.R[i], self.q[i], self.r[i], self.N[i]

    def stage(self, x, u, t):
        x, u = self._inputs(x, u)
        Q, R, q, r, N = self._at(t)
        qx = (Q @ x[..., None])[..., 0]
        ru = (R @ u[..., None])[..., 0]
        nx = (N @ x[..., None])[..., 0]
        return (
            0.5 * np.sum(x * qx, -1)
            + 0.5 * np.sum(u * ru, -1)
            + np.sum(u * nx, -1)
            + np.sum(q * x, -1)
            + np.sum(r * u, -1)
        )

    def terminal(self, x):
        x, _ = self._inputs(x)
        return 0.5 * np.sum(x * (self.Qf @ x[..., None])[..., 0], -1) + x @ self.qf

    @property
    def has_terminal(self) -> bool:
        return self._terminal

    def stage_derivatives(self, x, u, t):
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        n, m = self.n_state, self.n_control
        Q, R, q, r, N = self._at(t)
        lx = (Q @ x[..., None])[..., 0] + (np.swapaxes(N, -1, -2) @ u[..., None])[..., 0] + q
        lu = (R @ u[..., None])[..., 0] + (N @ x[..., None])[..., 0] + r
        return StageDerivatives(
            np.broadcast_to(self.stage(x, u, t), lead),
            np.broadcast_to(lx, lead + (n,)),
            np.broadcast_to(lu, lead + (m,)),
            np.broadcast_to(Q, lead + (n, n)),
            np.broadcast_to(R, lead + (m, m)),
            np.broadcast_to(N, lead + (m, n)),
        )

    def terminal_derivatives(self, x):
        x, _ = self._inputs(x)
        lead = x.shape[:-1]
        n = self.n_state
        return TerminalDerivatives(
            self.terminal(x),
            (self.Qf @ x[..., None])[..., 0] + self.qf,
            np.broadcast_to(self.Qf, lead + (n, n)),
        )

    def __repr__(self) -> str:
        return (
            f"QuadraticCost(n_state={self.n_state}, n_control={self.n_control}, "
            f"n_steps={self.n_steps})"
        )


class TrackingCost(Cost):
    """Quadratic tracking ``sum_i w_i (x_i - x*_i(t))^2 / 2 + sum_j v_j (u_j - u*_j(t))^2 / 2``.

    Parameters
    ----------
    state_weight : array_like, shape (n,)
        Non-negative diagonal weights ``w``.
    state_target : array_like, shape (n,) or (n_steps + 1, n), optional
        ``x*``; a time-varying target is indexed by absolute time and its last row is the
        terminal target.  Zero by default.
    control_weight : array_like, shape (m,), optional
        Non-negative ``v``; zero (no control term) by default.
    control_target : array_like, shape (m,) or (n_steps, m), optional
    terminal_weight : array_like, shape (n,), optional
        Weights of the terminal term ``sum_i wf_i (x_i - x*_i(end))^2 / 2``; none by default.
    n_control : int, optional
        Needed only when ``control_weight`` is omitted.
    name : str, optional

    Examples
    --------
    >>> from maxent_grid.continuous import TrackingCost
    >>> cost = TrackingCost([1.0, 0.0], [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], n_control=1)
    >>> float(cost.stage([0.0, 5.0], [0.0], 1)), cost.n_steps  # target at t=1 is x_0 = 1
    (0.5, 2)
    """

    def __init__(
        self,
        state_weight: Any,
        state_target: Any = None,
        *,
        control_weight: Any = None,
        control_target: Any = None,
        terminal_weight: Any = None,
        n_control: int | None = None,
        name: str | None = None,
    ) -> None:
        w = check_vector(state_weight, "state_weight")
        n = w.shape[0]
        if (w < 0).any():
            raise ValueError("state_weight must be >= 0.")
        if n_control is not None:
            n_control = check_int(n_control, "n_control", min_value=1)
        if control_weight is None:
            if n_control is None:
                raise ValueError("give control_weight or n_control (the control dimension).")
            v = np.zeros(n_control)
        else:
            v = check_vector(control_weight, "control_weight")
            if (v < 0).any():
                raise ValueError("control_weight must be >= 0.")
            if n_control is not None and v.shape[0] != n_control:
                raise ValueError(
                    f"control_weight has {v.shape[0]} entries but n_control == {n_control}; "
                    "give one of them, or agreeing ones."
                )
        m = v.shape[0]
        target = (
            np.zeros(n) if state_target is None else as_real_array(state_target, "state_target")
        )
        steps = None
        if target.ndim == 2:
            steps = target.shape[0] - 1
            if steps < 1:
                raise ValueError(
                    f"state_target has shape {target.shape}; a time-varying target needs "
                    "n_steps + 1 >= 2 rows (the last is the terminal target)."
                )
        utarget = (
            np.zeros(m)
            if control_target is None
            else as_real_array(control_target, "control_target")
        )
        if utarget.ndim == 2:
            if steps is not None and utarget.shape[0] != steps:
                raise ValueError(
                    f"control_target has {utarget.shape[0]} rows, expected n_steps == {steps} "
                    "(state_target has n_steps + 1 rows)."
                )
            steps = utarget.shape[0]
        if target.ndim == 2:
            state_target = check_sequence(target, "state_target", steps + 1, (n,), "n,")
        else:
            state_target = check_vector(target, "state_target", n)
        if utarget.ndim == 2:
            control_target = check_sequence(utarget, "control_target", steps, (m,), "m,")
        else:
            control_target = check_vector(utarget, "control_target", m)
        self.state_target, self.control_target = frozen(state_target), frozen(control_target)
        if terminal_weight is None:
            self.terminal_weight = None
        else:
            self.terminal_weight = frozen(check_vector(terminal_weight, "terminal_weight", n))
            if (self.terminal_weight < 0).any():
                raise ValueError("terminal_weight must be >= 0.")
        self.state_weight, self.control_weight = frozen(w), frozen(v)
        self.n_state, self.n_control, self.n_steps = n, m, steps
        self.name = check_name(name)

    def _targets(self, t: Any):
        if self.n_steps is None:
            return self.state_target, self.control_target
        i = check_time_index(t, self.n_steps, self._label())
        xt = self.state_target[i] if self.state_target.ndim == 2 else self.state_target
        ut = self.control_target[i] if self.control_target.ndim == 2 else self.control_target
        return xt, ut

    def stage(self, x, u, t):
        x, u = self._inputs(x, u)
        xt, ut = self._targets(t)
        dx = x - xt
        du = u - ut
        return 0.5 * np.sum(self.state_weight * dx**2, -1) + 0.5 * np.sum(
            self.control_weight * du**2, -1
        )

    @property
    def has_terminal(self) -> bool:
        return self.terminal_weight is not None

    def _final_target(self) -> np.ndarray:
        return self.state_target[-1] if self.state_target.ndim == 2 else self.state_target

    def terminal(self, x):
        x, _ = self._inputs(x)
        if self.terminal_weight is None:
            return np.zeros(x.shape[:-1])
        return 0.5 * np.sum(self.terminal_weight * (x - self._final_target()) ** 2, -1)

    def stage_derivatives(self, x, u, t):
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        n, m = self.n_state, self.n_control
        xt, ut = self._targets(t)
        lx = self.state_weight * (x - xt)
        lu = self.control_weight * (u - ut)
        return StageDerivatives(
            np.broadcast_to(self.stage(x, u, t), lead),
            np.broadcast_to(lx, lead + (n,)),
            np.broadcast_to(lu, lead + (m,)),
            np.broadcast_to(np.diag(self.state_weight), lead + (n, n)),
            np.broadcast_to(np.diag(self.control_weight), lead + (m, m)),
            np.zeros(lead + (m, n)),
        )

    def terminal_derivatives(self, x):
        x, _ = self._inputs(x)
        lead, n = x.shape[:-1], self.n_state
        if self.terminal_weight is None:
            return TerminalDerivatives(
                np.zeros(lead), np.zeros(lead + (n,)), np.zeros(lead + (n, n))
            )
        return TerminalDerivatives(
            self.terminal(x),
            self.terminal_weight * (x - self._final_target()),
            np.broadcast_to(np.diag(self.terminal_weight), lead + (n, n)),
        )

    def __repr__(self) -> str:
        return (
            f"TrackingCost(n_state={self.n_state}, n_control={self.n_control}, "
            f"n_steps={self.n_steps})"
        )


# ---------------------------------------------------------------------------- residuals
class ResidualCost(Cost):
    """A structured state cost ``sum_k g_k(x)^2``, or the hinge ``sum_k max(0, g_k(x))^2``.

    The chapter's structured cost family (Sec. 7.2, "Structured Cost Families"): a
    quadratic hinge ``max^2(0, g(x))`` is zero where the constraint ``g(x) <= 0`` holds and
    grows quadratically past it (lane boundaries, obstacles, speed limits).

    Parameters
    ----------
    residual : callable
        ``g(x) -> (..., k)`` on states ``(..., n)``, vectorised.
    jacobian : callable, optional
        ``x -> (..., k, n)``; central finite differences of ``residual`` when omitted.
    hinge : bool, default False
        Use ``max(0, g)`` (a one-sided penalty) instead of ``g``.
    terminal : bool, default True
        Also charge the final state ``x_H``.
    name : str, optional
    n_state : int, optional
        The state size the residual is written for; when given, states of another size
        are rejected (:meth:`Cost.check_sizes`).  Whether given or not, a residual that
        fails on the states it is handed raises a ``ValueError`` naming the cost.

    Notes
    -----
    The curvature reported is the Gauss-Newton one, ``2 sum_k [g_k > 0] grad g_k grad g_k'``
    for a hinge: zero where every hinge is inactive.  That is why the naive Laplace sampler
    of Figure 7.2.1 "ignores" the boundaries: at a mode that stays inside them, their
    curvature, hence their influence on the Gaussian, is exactly zero.

    Examples
    --------
    A lane boundary ``y <= 1`` on the state ``(x, y)``:

    >>> import numpy as np
    >>> from maxent_grid.continuous import ResidualCost
    >>> wall = ResidualCost(lambda s: s[..., 1:2] - 1.0, hinge=True, name="boundary")
    >>> wall.stage(np.array([[0.0, 0.5], [0.0, 3.0]]), np.zeros((2, 1)), 0)
    array([0., 4.])
    """

    def __init__(
        self,
        residual: Callable[[np.ndarray], np.ndarray],
        jacobian: Callable[[np.ndarray], np.ndarray] | None = None,
        *,
        hinge: bool = False,
        terminal: bool = True,
        name: str | None = None,
        n_state: int | None = None,
    ) -> None:
        if not callable(residual):
            raise TypeError(f"residual must be callable, got {type(residual).__name__}.")
        if jacobian is not None and not callable(jacobian):
            raise TypeError(f"jacobian must be callable, got {type(jacobian).__name__}.")
        if n_state is not None:
            self.n_state = check_int(n_state, "n_state", min_value=1)
        self._residual = residual
        self._jacobian = jacobian
        self.hinge = check_flag(hinge, "hinge")
        self.charge_terminal = check_flag(terminal, "terminal")
        self.name = check_name(name)

    def _call(self, which: str, fn: Callable[[np.ndarray], Any], x: np.ndarray) -> np.ndarray:
        """``fn(x)`` as a float array; a function that fails on (or ignores) the shape of
        the states raises a ``ValueError`` naming the cost, one that returns ``None``, text
        or complex values a ``TypeError``, and one that returns NaN for finite states a
        ``ValueError`` (except at the solvers' trial points, :func:`trial_points`)."""
        try:
            value = fn(x)
        except Exception as error:
            raise ValueError(
                MSG_RESIDUAL_FAILED.format(
                    which=which,
                    label=self._label(),
                    shape=x.shape,
                    error=f"{type(error).__name__}: {error}",
                )
            ) from error
        out = callback_array(
            value, f"the {which} function of {self._label()}", f"an array for states {x.shape}"
        )
        if out.ndim >= x.ndim - 1 and out.shape[: x.ndim - 1] == x.shape[:-1]:
            _refuse_nan(out, x.shape[:-1], which, self._label(), {"x": x})
        return out

    def residual(self, x: np.ndarray) -> np.ndarray:
        """``g(x)``, shape ``(..., k)``."""
        x, _ = self._inputs(x)
        g = self._call("residual", self._residual, x)
        if g.ndim == x.ndim - 1:
            g = g[..., None]
        if g.shape[:-1] != x.shape[:-1] or g.ndim != x.ndim:
            raise ValueError(
                MSG_RESIDUAL_SHAPE.format(
                    which="residual",
                    label=self._label(),
                    got=g.shape,
                    shape=x.shape,
                    want=_shape_text(x.shape[:-1] + ("k",)),
                )
            )
        return g

    def residual_jacobian(self, x: np.ndarray) -> np.ndarray:
        """``dg/dx``, shape ``(..., k, n)``."""
        x, _ = self._inputs(x)
        if self._jacobian is not None:
            jac = self._call("jacobian", self._jacobian, x)
            if jac.ndim == x.ndim:
                jac = jac[..., None, :]
            if jac.shape[:-2] != x.shape[:-1] or jac.shape[-1:] != x.shape[-1:]:
                raise ValueError(
                    MSG_RESIDUAL_SHAPE.format(
                        which="jacobian",
                        label=self._label(),
                        got=jac.shape,
                        shape=x.shape,
                        want=_shape_text(x.shape[:-1] + ("k",) + x.shape[-1:]),
                    )
                )
            return jac
        n = x.shape[-1]
        h = FD_GRADIENT_STEP * np.maximum(1.0, np.abs(x))
        steps = np.eye(n) * h[..., None, :]
        gp = self.residual(x[..., None, :] + steps)  # (..., n, k)
        gm = self.residual(x[..., None, :] - steps)
        return np.swapaxes((gp - gm) / (2.0 * h[..., :, None]), -1, -2)

    def _value(self, x: np.ndarray) -> np.ndarray:
        g = self.residual(x)
        if self.hinge:
            g = np.maximum(g, 0.0)
        return np.sum(g * g, -1)

    def _derivatives(self, x: np.ndarray):
        g = self.residual(x)
        jac = self.residual_jacobian(x)
        if self.hinge:
            active = g > 0
            g = np.where(active, g, 0.0)
            jac = jac * active[..., None]
        value = np.sum(g * g, -1)
        grad = 2.0 * np.einsum("...k,...kn->...n", g, jac)
        hess = 2.0 * np.einsum("...kn,...kp->...np", jac, jac)
        return value, grad, hess

    def stage(self, x, u, t):
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        return np.broadcast_to(self._value(x), lead)

    def terminal(self, x):
        x, _ = self._inputs(x)
        if not self.charge_terminal:
            return np.zeros(x.shape[:-1])
        return self._value(x)

    @property
    def has_terminal(self) -> bool:
        return self.charge_terminal

    def stage_derivatives(self, x, u, t):
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        n, m = x.shape[-1], u.shape[-1]
        value, grad, hess = self._derivatives(x)
        return StageDerivatives(
            np.broadcast_to(value, lead),
            np.broadcast_to(grad, lead + (n,)),
            np.zeros(lead + (m,)),
            np.broadcast_to(hess, lead + (n, n)),
            np.zeros(lead + (m, m)),
            np.zeros(lead + (m, n)),
        )

    def terminal_derivatives(self, x):
        x, _ = self._inputs(x)
        if not self.charge_terminal:
            lead, n = x.shape[:-1], x.shape[-1]
            return TerminalDerivatives(
                np.zeros(lead), np.zeros(lead + (n,)), np.zeros(lead + (n, n))
            )
        return TerminalDerivatives(*self._derivatives(x))

    def __repr__(self) -> str:
        return (
            f"ResidualCost(name={self.name!r}, hinge={self.hinge}, terminal={self.charge_terminal})"
        )


def _offsets(offset: Any, n_rows: int) -> np.ndarray:
    """The offsets ``b`` of ``n_rows`` half-planes: a scalar, or one per row of ``normal``."""
    b = as_real_array(offset, "offset")
    if b.ndim > 1 or (b.ndim == 1 and b.shape[0] not in (1, n_rows)):
        raise ValueError(
            f"offset has shape {b.shape}, expected () or ({n_rows},) (one per row of normal)."
        )
    b = np.broadcast_to(b, (n_rows,)).copy()
    check_finite(b, "offset")
    return b


class HalfPlaneCost(ResidualCost):
    """Hinges on half-planes of the state: ``sum_k max(0, a_k . x - b_k)^2``.

    Parameters
    ----------
    normal : array_like, shape (n,) or (k, n)
        The constraint is ``normal @ x <= offset``.
    offset : float or array_like of shape (k,)
    terminal : bool, default True
    name : str, optional

    Examples
    --------
    The two boundaries of a road ``-2 <= y <= 2`` on states ``(x, y)``:

    >>> import numpy as np
    >>> from maxent_grid.continuous import HalfPlaneCost
    >>> road = HalfPlaneCost([[0.0, 1.0], [0.0, -1.0]], [2.0, 2.0], name="boundary")
    >>> road.stage(np.array([[0.0, 0.0], [0.0, 3.0], [0.0, -4.0]]), np.zeros((3, 1)), 0)
    array([0., 1., 4.])
    """

    def __init__(self, normal: Any, offset: Any, *, terminal: bool = True, name: str | None = None):
        a = as_real_array(normal, "normal")
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2:
            raise ValueError(f"normal has shape {a.shape}, expected (n,) or (k, n).")
        check_finite(a, "normal")
        a, b = frozen(a), frozen(_offsets(offset, a.shape[0]))
        self.normal, self.offset = a, b
        super().__init__(
            self._half_plane_residual,  # bound methods, not closures: picklable
            self._half_plane_jacobian,
            hinge=True,
            terminal=terminal,
            name=name,
        )
        self.n_state = int(a.shape[1])

    def _half_plane_residual(self, x: np.ndarray) -> np.ndarray:
        return x @ self.normal.T - self.offset

    def _half_plane_jacobian(self, x: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.normal, np.shape(x)[:-1] + self.normal.shape)


class ControlHalfPlaneCost(Cost):
    """Hinges on half-planes of the control: ``sum_k max(0, a_k . u - b_k)^2`` (stage only).

    Control limits as soft constraints, e.g. ``a >= -a_max`` for a braking limit, or a
    test-time constraint added to a learned cost (chapter Sec. 7.5).

    Parameters
    ----------
    normal : array_like, shape (m,) or (k, m)
    offset : float or array_like of shape (k,)
    name : str, optional
    """

    def __init__(self, normal: Any, offset: Any, *, name: str | None = None) -> None:
        a = as_real_array(normal, "normal")
        if a.ndim == 1:
            a = a[None, :]
        if a.ndim != 2:
            raise ValueError(f"normal has shape {a.shape}, expected (m,) or (k, m).")
        check_finite(a, "normal")
        self.normal, self.offset = frozen(a), frozen(_offsets(offset, a.shape[0]))
        self.n_control, self.name = int(a.shape[1]), check_name(name)

    def stage(self, x, u, t):
        x, u = self._inputs(x, u)
        g = np.maximum(u @ self.normal.T - self.offset, 0.0)
        return np.broadcast_to(np.sum(g * g, -1), _lead(np.asarray(x), u, t))

    def stage_derivatives(self, x, u, t):
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        n, m = x.shape[-1], u.shape[-1]
        g = u @ self.normal.T - self.offset
        active = g > 0
        g = np.where(active, g, 0.0)
        jac = self.normal * active[..., None]  # (..., k, m)
        return StageDerivatives(
            np.broadcast_to(np.sum(g * g, -1), lead),
            np.zeros(lead + (n,)),
            np.broadcast_to(2.0 * np.einsum("...k,...km->...m", g, jac), lead + (m,)),
            np.zeros(lead + (n, n)),
            np.broadcast_to(2.0 * np.einsum("...km,...kp->...mp", jac, jac), lead + (m, m)),
            np.zeros(lead + (m, n)),
        )


class FunctionCost(Cost):
    """A cost from Python functions, differentiated by finite differences.

    Parameters
    ----------
    stage : callable
        ``c(x, u, t) -> float`` on 1-D arrays (or vectorised, see ``vectorized``).
    terminal : callable, optional
        ``c_H(x) -> float``.
    vectorized : bool, default False
        True when the functions accept stacked inputs ``(..., n)`` and return ``(...)``.
    name : str, optional
    """

    def __init__(
        self,
        stage: Callable[..., Any],
        terminal: Callable[..., Any] | None = None,
        *,
        vectorized: bool = False,
        name: str | None = None,
    ) -> None:
        if not callable(stage):
            raise TypeError(f"stage must be callable, got {type(stage).__name__}.")
        if terminal is not None and not callable(terminal):
            raise TypeError(f"terminal must be callable, got {type(terminal).__name__}.")
        self._stage, self._terminal = stage, terminal
        self.vectorized = check_flag(vectorized, "vectorized")
        self.name = check_name(name)

    @property
    def has_terminal(self) -> bool:
        return self._terminal is not None

    def _scalar(self, which: str, value: Any, where: str) -> float:
        """One stage or terminal cost as a float (a ``TypeError`` naming the cost if the
        function returned no number, a ``ValueError`` if it returned an array)."""
        per = "(x, u, t)" if which == "stage" else "state"
        array = callback_array(
            value, f"the {which} function of {self._label()}", f"one cost per {per}"
        )
        if array.shape != ():
            raise ValueError(
                MSG_FUNCTION_COST_SHAPE.format(
                    which=which,
                    label=self._label(),
                    got=array.shape,
                    where=where,
                    want="() (a number)",
                    per=per,
                )
            )
        return float(array)

    def _stacked(self, which: str, value: Any, lead: tuple[int, ...]) -> np.ndarray:
        """A vectorised function's output, checked to broadcast to the leading shape."""
        per = "(x, u, t)" if which == "stage" else "state"
        array = callback_array(
            value, f"the {which} function of {self._label()}", f"one cost per {per}"
        )
        try:
            return np.broadcast_to(array, lead)
        except ValueError:
            raise ValueError(
                MSG_FUNCTION_COST_SHAPE.format(
                    which=which,
                    label=self._label(),
                    got=array.shape,
                    where=" (vectorized=True)",
                    want=lead,
                    per=per,
                )
            ) from None

    def stage(self, x, u, t):
        """Stage costs ``(...)``; the function's values are checked: ``None``, text or
        complex values are a ``TypeError``, a NaN for finite ``(x, u)`` a ``ValueError``
        (except at a solver's trial points, where a NaN rejects the step)."""
        x, u = self._inputs(x, u)
        lead = _lead(x, u, t)
        if self.vectorized:
            values = self._stacked("stage", self._stage(x, u, t), lead)
        else:
            xs = np.broadcast_to(x, lead + x.shape[-1:]).reshape(-1, x.shape[-1])
            us = np.broadcast_to(u, lead + u.shape[-1:]).reshape(-1, u.shape[-1])
            ts = np.broadcast_to(np.asarray(t), lead).reshape(-1)
            where = " for one (x, u, t)"
            values = [
                self._scalar("stage", self._stage(a, b, int(c)), where)
                for a, b, c in zip(xs, us, ts, strict=True)
            ]
            values = np.array(values, dtype=np.float64).reshape(lead)
        _refuse_nan(values, lead, "stage", self._label(), {"x": x, "u": u})
        return values

    def terminal(self, x):
        """Terminal costs ``(...)``, checked as :meth:`stage`'s."""
        x, _ = self._inputs(x)
        if self._terminal is None:
            return np.zeros(x.shape[:-1])
        if self.vectorized:
            values = self._stacked("terminal", self._terminal(x), x.shape[:-1])
        else:
            xs = x.reshape(-1, x.shape[-1])
            values = [self._scalar("terminal", self._terminal(a), " for one state") for a in xs]
            values = np.array(values, dtype=np.float64).reshape(x.shape[:-1])
        _refuse_nan(values, x.shape[:-1], "terminal", self._label(), {"x": x})
        return values


# ---------------------------------------------------------------------------- weighted sums
class WeightedCost(Cost):
    """A weighted sum ``sum_j weights[j] * terms[j]``: the linear cost ``lambda . phi``.

    The terms are the features of Sec. 7.2 (each a :class:`Cost`); the weights are what
    :func:`~maxent_grid.continuous.fit_laplace` learns.  ``a + b`` and ``w * a`` build one.

    Parameters
    ----------
    terms : sequence of Cost
        Terms that fix ``n_state`` or ``n_control`` must agree on them (``ValueError``
        naming the terms otherwise); the sum fixes the sizes its terms fix.
    weights : array_like, shape (n_terms,), optional
        Finite; ones by default.
    names : sequence of str, optional
        Feature names; default each term's ``name`` or ``"term<j>"``.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.continuous import TrackingCost, HalfPlaneCost
    >>> effort = TrackingCost([0.0, 0.0], control_weight=[1.0], name="effort")
    >>> wall = HalfPlaneCost([0.0, 1.0], 1.0, name="wall")
    >>> cost = 2.0 * effort + 10.0 * wall
    >>> cost.names, cost.weights
    (('effort', 'wall'), array([ 2., 10.]))
    >>> x, u = np.array([[0.0, 0.0], [0.0, 2.0]]), np.array([[1.0]])
    >>> cost.feature_totals(x, u)  # per term: effort 1/2, wall (2 - 1)^2 at x_H
    array([0.5, 1. ])
    >>> float(cost.total(x, u))
    11.0
    """

    def __init__(
        self,
        terms: Sequence[Cost],
        weights: Any = None,
        names: Sequence[str] | None = None,
    ) -> None:
        terms = tuple(terms)
        if not terms:
            raise ValueError("terms is empty; a WeightedCost needs at least one term.")
        for j, term in enumerate(terms):
            if not isinstance(term, Cost):
                raise TypeError(f"terms[{j}] must be a Cost, got {type(term).__name__}.")
        w = np.ones(len(terms)) if weights is None else check_vector(weights, "weights", len(terms))
        if names is None:
            names = [term.name or f"term{j}" for j, term in enumerate(terms)]
        else:
            try:
                if isinstance(names, str | bytes):
                    raise TypeError
                names = tuple(names)
            except TypeError:
                raise TypeError(
                    f"names must be a sequence of str (one per term), got "
                    f"{type(names).__name__} ({names!r})."
                ) from None
        for j, label in enumerate(names):
            if not isinstance(label, str):
                raise TypeError(
                    f"names[{j}] must be a str, got {type(label).__name__} ({label!r})."
                )
        names = tuple(str(s) for s in names)
        if len(names) != len(terms):
            raise ValueError(
                f"names has {len(names)} entries, expected {len(terms)} (one per term)."
            )
        self.terms, self.names = terms, names
        self.weights = frozen(w)
        steps = [term.n_steps for term in terms if term.n_steps is not None]
        self.n_steps = min(steps) if steps else None
        self.n_state = self._shared_size("n_state")
        self.n_control = self._shared_size("n_control")
        self.name = None

    def _shared_size(self, attribute: str) -> int | None:
        """The size the terms that fix one agree on (``ValueError`` if they disagree)."""
        first = None
        for j, term in enumerate(self.terms):
            size = getattr(term, attribute)
            if size is None:
                continue
            if first is None:
                first = (j, size)
            elif size != first[1]:
                i = first[0]
                raise ValueError(
                    f"terms[{j}] ({self.names[j]!r}, {term._label()}) has {attribute}={size}, "
                    f"but terms[{i}] ({self.names[i]!r}) has {attribute}={first[1]}; the "
                    "terms of a WeightedCost must fit the same states and controls."
                )
        return None if first is None else first[1]

    def check_sizes(
        self,
        n_state: int,
        n_control: int,
        *,
        name: str = "cost",
        problem: str = "the problem has n_state={n_state}, n_control={n_control}",
    ) -> None:
        """:meth:`Cost.check_sizes` of every term; the message names the term."""
        for j, term in enumerate(self.terms):
            term.check_sizes(
                n_state, n_control, name=f"{name} term {j} ({self.names[j]!r})", problem=problem
            )

    @classmethod
    def _join(cls, parts: Sequence[tuple[float, Cost]]) -> WeightedCost:
        terms, weights, names = [], [], []
        for scale, cost in parts:
            if isinstance(cost, WeightedCost):
                terms.extend(cost.terms)
                weights.extend(scale * cost.weights)
                names.extend(cost.names)
            else:
                terms.append(cost)
                weights.append(scale)
                names.append(cost.name or f"term{len(names)}")
        return cls(terms, weights, names)

    @property
    def n_terms(self) -> int:
        return len(self.terms)

    def with_weights(self, weights: Any) -> WeightedCost:
        """The same terms with new weights."""
        return WeightedCost(self.terms, weights, self.names)

    def stage(self, x, u, t):
        return sum(
            w * term.stage(x, u, t) for w, term in zip(self.weights, self.terms, strict=True)
        )

    def terminal(self, x):
        x, _ = self._inputs(x)
        out = np.zeros(x.shape[:-1])
        for w, term in zip(self.weights, self.terms, strict=True):
            if term.has_terminal:
                out = out + w * term.terminal(x)
        return out

    @property
    def has_terminal(self) -> bool:
        return any(term.has_terminal for term in self.terms)

    def stage_derivatives(self, x, u, t):
        total = None
        for w, term in zip(self.weights, self.terms, strict=True):
            part = term.stage_derivatives(x, u, t).scale(w)
            total = part if total is None else total + part
        return total

    def terminal_derivatives(self, x):
        total = None
        for w, term in zip(self.weights, self.terms, strict=True):
            part = term.terminal_derivatives(x).scale(w)
            total = part if total is None else total + part
        return total

    def feature_totals(self, x: Any, u: Any, *, start_time: int = 0) -> np.ndarray:
        """Per-term trajectory totals ``phi_j(xi)``, shape ``(..., n_terms)`` (unweighted)."""
        return np.stack([term.total(x, u, start_time=start_time) for term in self.terms], -1)

    def __repr__(self) -> str:
        parts = ", ".join(f"{w:g}*{n}" for w, n in zip(self.weights, self.names, strict=True))
        return f"WeightedCost({parts})"


def as_cost(cost: Any) -> Cost:
    """A :class:`Cost` from a cost object or a plain ``c(x, u, t)`` callable."""
    if isinstance(cost, Cost):
        return cost
    if callable(cost):
        return FunctionCost(cost)
    raise TypeError(
        f"cost must be a maxent_grid.continuous.Cost or a callable c(x, u, t), got "
        f"{type(cost).__name__}."
    )
