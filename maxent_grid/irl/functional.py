"""Functional gradient learners: MaxEnt-LEARCH, kernel gradient descent, max-margin planning.

The chapter's MaxEnt-LEARCH (Sec. 7.3) repeats four steps: (a) compute the MaxEnt policy of
the current cost and sample it (or, here optionally, integrate it exactly); (b) collect the
features of the model's state-actions with target ``+1`` and of the demonstrations' with
target ``-1``; (c) fit a regressor to that data set; (d) add the regressor to the cost with a
step size ``alpha_t``.  The regression targets are the functional gradient of the MaxEnt loss,
``dL/dc(s, a) = (demo counts - model counts)(s, a) / tau`` (Eq. 7.2.8), projected onto the
regressor class; a step against it *raises* the cost where the model goes and the teacher does
not.

* Boosting: any regressor (a built-in tree, linear least squares, scikit-learn estimators).
* Kernel gradient descent is the same loop with the kernel expansion of the gradient as the
  "weak learner" (:class:`KernelStep`); the chapter notes the two are nearly the same.
* Maximum margin planning is the ``temperature -> 0`` limit (Sec. 7.3, "MaxEnt Relation to
  Maximum Margin Planning"): the sampler becomes the optimal planner on a loss-augmented cost
  ``c(s, a) - margin * [s not visited by the demonstration]`` and the update is the
  structured-hinge subgradient.  With sub-optimal demonstrations its costs collapse.

Data are aggregated over identical feature vectors before fitting (exact for any weighted
squared-error learner), so a grid with a handful of terrain classes yields a handful of rows
whatever its size.
"""

from __future__ import annotations

import inspect
import warnings
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._validation import (
    MAX_ABS_COST,
    FrozenArrays,
    as_float_array,
    check_discount,
    check_horizon,
    check_memory,
    check_rng,
    check_scalar,
    check_temperature,
    readonly,
)
from ..dp import (
    _backup,
    _check_method,
    _compiled_backend,
    _operators,
    expected_visitation,
    soft_value_iteration,
)
from ..exceptions import ConvergenceWarning
from ..sampling import (
    SAMPLE_SOLUTION_BUDGET,
    paths_bytes,
    sample_from_cost,
    sample_trajectories,
    solution_bytes,
)
from ._checks import CostOverflowError, check_feature_values, stable_norm, unique_rows
from .linear import (
    FitHistory,
    Problem,
    _as_problems,
    _check_feasible,
    _demo_terminal_costs,
    _require_complete,
)
from .regressors import (
    _check_predict_input,
    _check_prediction,
    _check_xyw,
    _Snapshot,
    make_regressor,
)

__all__ = [
    "BoostedCost",
    "FunctionalFit",
    "KernelStep",
    "LinearGradientStep",
    "fit_maxent_learch",
    "fit_maxent_kernel",
    "fit_max_margin",
]


# ---------------------------------------------------------------- weak learners
@dataclass
class LinearGradientStep(_Snapshot):
    """The raw functional gradient projected on linear costs: ``h(x) = g . x``.

    ``fit`` sets ``coef_ = sum_j w_j y_j x_j``; with the LEARCH data set this is
    ``E_model[phi] - E_demo[phi]``, i.e. ``-tau * grad L`` (Eq. 7.2.8), so boosting with this
    learner is plain gradient descent on linear weights (and, at temperature 0, the
    max-margin subgradient method).  ``X`` has shape ``(n_samples, n_features)``, ``y`` and
    ``sample_weight`` (default ones, ``>= 0``) shape ``(n_samples,)``, all finite.
    """

    coef_: np.ndarray | None = None

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> LinearGradientStep:
        X, y, w = _check_xyw(X, y, sample_weight)
        with np.errstate(over="ignore", invalid="ignore"):
            coef = (w * y) @ X
        if not np.isfinite(coef).all():
            raise ValueError(
                "the gradient sum_j sample_weight_j y_j X_j overflows float64 (largest "
                f"|sample_weight| {float(np.abs(w).max()):g}, |y| {float(np.abs(y).max()):g}, "
                f"|X| {float(np.abs(X).max()):g}); rescale them."
            )
        self.coef_ = coef
        return self

    def predict(self, X: Any) -> np.ndarray:
        """``X @ coef_`` for ``X`` of shape ``(n, n_features)`` (finite, the fitted width)."""
        if self.coef_ is None:
            raise ValueError("this LinearGradientStep is not fitted; call fit first.")
        coef = np.asarray(self.coef_)
        X = _check_predict_input(X, coef.shape[0], "LinearGradientStep")
        with np.errstate(over="ignore", invalid="ignore"):
            out = X @ coef
        return _check_prediction(out, X, coef)


def _rbf_exponent(sq: np.ndarray, differences: Any, bandwidth: float) -> np.ndarray:
    """``sq / (2 bandwidth**2)`` (``sq`` the squared distances), without overflow.

    Where ``2 bandwidth**2`` is a normal float and every squared distance finite, this is
    the plain formula.  Else (a bandwidth beyond ``1e154`` or below ``1e-154``, or
    distances beyond ``1e154``) the exponent is ``0.5 sum_k (d_k / bandwidth)**2`` from the
    differences ``d`` themselves (``differences()`` gives them), which is exact up to
    rounding, 0 for equal points, and ``+inf`` (a kernel of 0) only where the true
    exponent is beyond float64.
    """
    try:
        denominator = 2.0 * bandwidth**2
    except OverflowError:  # (a Python float's power raises)
        denominator = np.inf
    if np.isfinite(denominator) and denominator >= np.finfo(np.float64).tiny:
        if np.isfinite(sq).all():
            return sq / denominator
    with np.errstate(over="ignore"):
        scaled = differences() / bandwidth
        return 0.5 * (scaled * scaled).sum(axis=-1)


@dataclass
class KernelStep(_Snapshot):
    """Kernel functional gradient: ``h(x) = sum_j w_j y_j k(x_j, x)``, RBF kernel.

    Parameters
    ----------
    bandwidth : float, default 1.0
        ``k(x, x') = exp(-||x - x'||^2 / (2 bandwidth^2))``; finite and ``> 0``.  Extreme
        bandwidths are computed without overflow: a huge one gives ``k = 1`` everywhere, a
        tiny one ``k = 1`` for equal points and 0 otherwise.
    """

    bandwidth: float = 1.0
    support_: np.ndarray | None = None
    dual_: np.ndarray | None = None

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> KernelStep:
        """Keep ``X`` (shape ``(n_samples, n_features)``) and ``sample_weight * y`` (default
        weights ones, each ``>= 0``); all finite."""
        check_scalar(self.bandwidth, "bandwidth", min_value=0.0, include_min=False)
        X, y, w = _check_xyw(X, y, sample_weight)
        with np.errstate(over="ignore"):
            dual = w * y
        if not np.isfinite(dual).all():
            raise ValueError(
                "sample_weight * y overflows float64 (largest |sample_weight| "
                f"{float(np.abs(w).max()):g}, |y| {float(np.abs(y).max()):g}); rescale them."
            )
        self.support_, self.dual_ = X.copy(), dual
        return self

    def predict(self, X: Any) -> np.ndarray:
        """``sum_j dual_j k(support_j, x)`` for each row of ``X``, shape ``(n,
        n_features)`` (finite, the fitted width)."""
        if self.support_ is None:
            raise ValueError("this KernelStep is not fitted; call fit first.")
        check_scalar(self.bandwidth, "bandwidth", min_value=0.0, include_min=False)
        X = _check_predict_input(X, self.support_.shape[1], "KernelStep")
        support = self.support_

        def differences() -> np.ndarray:
            return X[:, None, :] - support[None, :, :]

        with np.errstate(over="ignore"):
            sq = (differences() ** 2).sum(axis=-1)
        exponent = _rbf_exponent(sq, differences, float(self.bandwidth))
        with np.errstate(over="ignore", invalid="ignore"):
            out = np.exp(-exponent) @ self.dual_
        if not np.isfinite(out).all():
            raise CostOverflowError(
                f"the kernel expansion overflows float64 (largest |dual_| "
                f"{float(np.abs(self.dual_).max()):g} over {self.dual_.size} support points)."
            )
        return out


@dataclass(frozen=True, eq=False)
class BoostedCost(FrozenArrays):
    """A cost function of features built by boosting.

    ``additive``: ``cost(x) = base + sum_t alpha_t h_t(x)``;
    ``exponentiated``: ``cost(x) = base * exp(sum_t alpha_t h_t(x))`` (always positive).
    ``shrink`` (from L2 shrinkage) multiplies earlier terms: term ``t`` carries
    ``prod_{u>t} shrink_u``.

    Call it on feature vectors ``(n, n_features)`` to get ``(n,)`` costs, or on a map's
    state-action features ``(n_states, n_actions, n_features)`` to get its ``(n_states,
    n_actions)`` cost (a learned cost applied to a new map).

    Attributes
    ----------
    base : float
        Finite; ``> 0`` with ``update="exponentiated"``, within ``+-1e300``.
    predictors, step_sizes, shrink : tuple
        The fitted weak learners ``h_t`` (each with ``predict(X)``), their steps
        ``alpha_t`` and shrink factors (finite real numbers), one of each per term.  The
        built-in regressors (:class:`~maxent_grid.irl.RegressionTree`,
        :class:`~maxent_grid.irl.LinearLeastSquares`, :class:`LinearGradientStep`,
        :class:`KernelStep`) are kept as read-only copies: their arrays are read-only,
        their lists tuples, and setting an attribute (or refitting) raises
        ``dataclasses.FrozenInstanceError``; pickles and deep copies stay read-only.  Any
        other regressor (a scikit-learn estimator, say) is kept as given.
    update : {"additive", "exponentiated"}
    n_features : int or None, default None
        The width of the feature vectors the predictors were fitted on (set by the
        learners); ``None`` leaves the width unchecked.

    Raises
    ------
    ValueError, TypeError
        At construction, for an unknown ``update``, a non-finite ``base``, step or shrink
        factor, terms of unequal counts or a predictor without ``predict``; when called,
        for predictions that are not finite or a cost that overflows.
    """

    base: float
    predictors: tuple = ()
    step_sizes: tuple = ()
    update: str = "additive"
    shrink: tuple = ()
    n_features: int | None = None

    def __post_init__(self) -> None:
        if self.update not in ("additive", "exponentiated"):
            raise ValueError(f"update == {self.update!r}, must be 'additive' or 'exponentiated'.")
        exponentiated = self.update == "exponentiated"
        check_scalar(
            self.base,
            "base",
            min_value=0.0 if exponentiated else -MAX_ABS_COST,
            include_min=not exponentiated,
            max_value=MAX_ABS_COST,
        )
        if self.n_features is not None:
            check_scalar(self.n_features, "n_features", kind=int, min_value=1)
        parts = {}
        for name in ("predictors", "step_sizes", "shrink"):
            value = getattr(self, name)
            if not isinstance(value, tuple | list):
                raise TypeError(f"{name} must be a tuple, got {type(value).__name__}.")
            parts[name] = tuple(value)
        lengths = {name: len(value) for name, value in parts.items()}
        if len(set(lengths.values())) > 1:
            raise ValueError(
                "predictors, step_sizes and shrink must have one entry per term; got lengths "
                + ", ".join(f"{name} {n}" for name, n in lengths.items())
                + "."
            )
        for t, (h, alpha, keep) in enumerate(zip(*parts.values(), strict=True)):
            _check_term(h, alpha, keep, f"predictors[{t}]", f"step_sizes[{t}]", f"shrink[{t}]")
        # the fitted weak learners, frozen: read-only copies of the built-in regressors
        frozen = tuple(_read_only_predictor(h) for h in parts["predictors"])
        object.__setattr__(self, "predictors", frozen)
        object.__setattr__(self, "step_sizes", parts["step_sizes"])
        object.__setattr__(self, "shrink", parts["shrink"])

    def _score(self, X: np.ndarray) -> np.ndarray:
        total = np.zeros(X.shape[0])
        for t, (h, alpha, keep) in enumerate(
            zip(self.predictors, self.step_sizes, self.shrink, strict=True)
        ):
            prediction = np.asarray(h.predict(X), dtype=np.float64)
            if prediction.size != X.shape[0]:
                raise ValueError(
                    f"predictors[{t}].predict returned shape {prediction.shape} for "
                    f"{X.shape[0]} feature vectors; expected ({X.shape[0]},)."
                )
            if not np.isfinite(prediction).all():
                row = int(np.flatnonzero(~np.isfinite(prediction.ravel()))[0])
                raise ValueError(
                    f"predictors[{t}].predict returned {float(prediction.ravel()[row])!r} for "
                    f"row {row} of X: predictions must be finite."
                )
            with np.errstate(over="ignore", invalid="ignore"):
                total = keep * total + alpha * prediction.reshape(X.shape[0])
        return total

    def _check(self, features: Any) -> np.ndarray:
        array = as_float_array(features, "X")
        width = "n_features" if self.n_features is None else str(self.n_features)
        if array.ndim not in (2, 3):
            hint = " (for one feature vector x, pass x[None, :])" if array.ndim == 1 else ""
            raise ValueError(
                f"X has shape {array.shape}, expected (n, {width}) or (n_states, "
                f"n_actions, {width}){hint}."
            )
        if self.n_features is not None and array.shape[-1] != self.n_features:
            raise ValueError(
                f"X has {array.shape[-1]} columns (shape {array.shape}), but this cost "
                f"was learned on n_features == {self.n_features}; give features built on the "
                "same list of feature names."
            )
        if not np.isfinite(array).all():
            bad = tuple(int(i) for i in np.argwhere(~np.isfinite(array))[0])
            raise ValueError(
                f"X[{', '.join(map(str, bad))}] == {float(array[bad])!r}: features "
                "must be finite (no NaN or inf)."
            )
        check_feature_values(array, "X")
        return array

    def __call__(self, X: Any) -> np.ndarray:
        """The learned cost of each feature vector.

        Parameters
        ----------
        X : array_like, shape (n, n_features) or (n_states, n_actions, n_features)
            Feature vectors (e.g. a map's ``GridWorld.features``); finite, within
            ``+-1e300``.

        Returns
        -------
        ndarray, shape ``X.shape[:-1]``
            ``(n,)``, or ``(n_states, n_actions)``.

        Raises
        ------
        ValueError
            If ``X`` is not 2- or 3-dimensional, has a width other than ``n_features``, or
            holds NaN, inf or magnitudes beyond ``1e300``.
        """
        array = self._check(X)
        X = array.reshape(-1, array.shape[-1])
        score = self._score(X)
        with np.errstate(over="ignore", invalid="ignore"):
            if self.update == "additive":
                cost = self.base + score
            else:
                cost = self.base * np.exp(np.clip(score, -700, 700))
        bad = ~np.isfinite(cost) | (np.abs(cost) > MAX_ABS_COST)
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise CostOverflowError(
                f"the learned cost of row {row} of X is {float(cost[row])!r}: the weighted sum "
                f"of the predictors overflows (a finite cost lies within +-{MAX_ABS_COST:g}); "
                "the steps or the predictions are too large."
            )
        return cost.reshape(array.shape[:-1])

    def extended(self, h: Any, alpha: float, keep: float = 1.0) -> BoostedCost:
        """This cost with one more term ``alpha * h``, earlier terms scaled by ``keep``.

        ``h`` has a ``predict(X)`` method (a built-in regressor is kept as a read-only
        copy); ``alpha`` and ``keep`` are finite real numbers.
        """
        _check_term(h, alpha, keep, "h", "alpha", "keep")
        return BoostedCost(
            self.base,
            self.predictors + (h,),
            self.step_sizes + (alpha,),
            self.update,
            self.shrink + (keep,),
            self.n_features,
        )


def _check_term(h: Any, alpha: Any, keep: Any, h_name: str, alpha_name: str, keep_name: str):
    """One boosting term: a predictor with ``predict``, a finite step and shrink factor."""
    if isinstance(h, type) or not callable(getattr(h, "predict", None)):
        what = f"the class {h.__name__}" if isinstance(h, type) else type(h).__name__
        raise TypeError(
            f"{h_name} must be a fitted regressor instance with a predict(X) method, got {what}."
        )
    check_scalar(alpha, alpha_name)
    check_scalar(keep, keep_name)


def _read_only_predictor(h: Any) -> Any:
    """A read-only copy of a built-in regressor (``h`` itself if it is one already); any
    other regressor (scikit-learn's, say) as it is: its state is its own class's."""
    return h.read_only_copy() if isinstance(h, _Snapshot) else h


@dataclass(frozen=True, eq=False)
class FunctionalFit(FrozenArrays):
    """The result of a functional-gradient learner.

    Attributes
    ----------
    cost : ndarray or tuple of ndarray
        The learned cost on the problem's states (``(S,)`` for state features) or
        state-actions (``(S, A)``); a tuple for several problems.
    cost_function : BoostedCost
        The learned cost as a function of feature vectors (apply it to new maps):
        ``cost_function(features)`` of shape ``(n, n_features)`` or
        ``(n_states, n_actions, n_features)``, validated against the learned width.
    weights : ndarray or None
        For linear learners (``regressor="linear"`` or ``"gradient"``) with
        ``update="additive"``: the accumulated weight vector, so
        ``cost == features @ weights + base``; else None (in particular with
        ``update="exponentiated"``, whose cost ``base * exp(...)`` is not linear in the
        features).
    history : FitHistory
        Objective (MaxEnt loss ``L`` at ``temperature > 0``; the margin objective
        ``mean(cost(demo) - min augmented cost)`` at 0), moment gap and step sizes, one entry
        per round, measured *before* that round's update.
    converged : bool
        Whether the max-norm moment gap fell below ``tol``.
    n_rounds : int
    """

    cost: Any
    cost_function: BoostedCost
    weights: np.ndarray | None
    history: FitHistory
    converged: bool
    n_rounds: int


# --------------------------------------------------------------- per-problem data
@dataclass(frozen=True, eq=False)
class _Prepared:
    problem: Problem
    rows: np.ndarray  # unique feature vectors (U, d)
    inverse: np.ndarray  # flat (s or s*A+a) -> unique row
    demo_counts: np.ndarray  # flat discounted demo counts, averaged over demos
    starts: np.ndarray  # start distribution
    cost_shape: tuple
    visited: tuple  # per demo: boolean mask of visited states


def _prepare(problem: Problem, gamma: float) -> _Prepared:
    mdp, phi = problem.mdp, problem.features
    flat = phi.reshape(-1, phi.shape[-1])
    rows, inverse = unique_rows(flat)
    n_flat = flat.shape[0]
    counts = np.zeros(n_flat)
    visited = []
    for xi in problem.demonstrations:
        s, a = xi.states[:-1], xi.actions
        index = s if phi.ndim == 2 else s * mdp.n_actions + a
        np.add.at(counts, index, gamma ** np.arange(len(xi)))
        mask = np.zeros(mdp.n_states, dtype=bool)
        mask[xi.states] = True
        visited.append(mask)
    n_demos = len(problem.demonstrations)
    starts = np.bincount([xi.states[0] for xi in problem.demonstrations], minlength=mdp.n_states)
    shape = (mdp.n_states,) if phi.ndim == 2 else (mdp.n_states, mdp.n_actions)
    return _Prepared(
        problem, rows, inverse.ravel(), counts / n_demos, starts / n_demos, shape, tuple(visited)
    )


def _schedule(step_size: Any) -> Callable[[int], float]:
    if callable(step_size):
        return step_size
    if (
        isinstance(step_size, tuple)
        and len(step_size) == 2
        and step_size[0] in ("sqrt", "harmonic")
    ):
        kind, base = step_size
        base = float(check_scalar(base, "step_size", min_value=0.0, include_min=False))
        if kind == "sqrt":
            return lambda t: base / np.sqrt(t + 1.0)
        return lambda t: base / (t + 1.0)
    value = float(check_scalar(step_size, "step_size", min_value=0.0, include_min=False))
    return lambda t: value


def _step(schedule: Callable[[int], float], t: int, l2: float) -> float:
    """The step ``alpha_t``, checked: finite and > 0, and ``alpha_t * l2 < 1`` (the shrink
    factor ``1 - alpha_t l2`` of the earlier predictors must stay positive)."""
    try:
        alpha = float(schedule(t))
    except (TypeError, ValueError):
        raise TypeError(f"step_size({t}) must return a real number.") from None
    if not (np.isfinite(alpha) and alpha > 0.0):
        raise ValueError(f"step_size({t}) == {alpha!r}: every step must be finite and > 0.")
    if alpha * l2 >= 1.0:
        raise ValueError(
            f"l2 == {l2!r} with step {alpha!r} at round {t}: step * l2 must be < 1 (the factor "
            "1 - step * l2 that shrinks the earlier predictors would not be positive)."
        )
    return alpha


def _model_counts(
    prep,
    cost,
    tau,
    gamma,
    horizon,
    margin,
    samples,
    rng,
    round_index=0,
    stationary_method: str = "value_iteration",
):
    """:func:`_model_counts_unchecked`, with a stationary (``horizon=None``) solve that does
    not converge turned into a ``ValueError``: its occupancy is not a gradient to step on.
    The message names what to change: the start (``base_cost``) in round 0, the steps
    (``step_size``) that drove the cost down later; a discounted model needs a smaller
    discount (its value iteration ran out of iterations)."""
    if horizon is not None:
        return _model_counts_unchecked(prep, cost, tau, gamma, horizon, margin, samples, rng)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        try:
            return _model_counts_unchecked(
                prep, cost, tau, gamma, horizon, margin, samples, rng, stationary_method
            )
        except (ConvergenceWarning, ValueError) as problem:
            if isinstance(problem, ValueError) and "never do" not in str(problem):
                if "cannot be computed to float64 accuracy" not in str(problem):
                    raise
            # the solver's advice names its own argument; here it is stationary_method
            problem = str(problem).replace("method='policy_iteration'", LEARNER_METHOD_ADVICE)
            low = float(np.min(cost)) - margin
            where = "at the starting cost" if round_index == 0 else f"after round {round_index}"
            state = (
                f"{where} (smallest cost {low:.3g} per step"
                f"{' after the margin' if margin else ''}, temperature {tau:g})"
            )
            if gamma < 1.0:
                other = "" if stationary_method == "policy_iteration" else LEARNER_METHOD_ADVICE
                raise ValueError(
                    f"the discounted (horizon=None, discount={gamma:g}) model did not converge "
                    f"{state}: {problem} Use a smaller discount, a finite horizon"
                    f"{', or ' + other if other else ''}."
                ) from None
            if round_index == 0:
                fix = "Raise base_cost" + (" or lower margin" if margin else "")
            else:
                fix = "Lower step_size (the steps drove the cost down), raise base_cost"
            raise ValueError(
                f"the first-exit (horizon=None) model did not converge {state}: {problem} "
                f"{fix}, or use a discount < 1 or a finite horizon."
            ) from None


#: How a learner's message advises policy iteration (its argument is ``stationary_method``).
LEARNER_METHOD_ADVICE = "stationary_method='policy_iteration'"


def _model_counts_unchecked(
    prep, cost, tau, gamma, horizon, margin, samples, rng, stationary_method="value_iteration"
):
    """Model state(-action) counts (flat, averaged per demo) and the objective terms; the
    stationary forms (``horizon=None``) are solved by ``stationary_method``."""
    problem = prep.problem
    mdp = problem.mdp
    full_cost = (
        cost if cost.ndim == 2 else np.broadcast_to(cost[:, None], (mdp.n_states, mdp.n_actions))
    )
    kwargs = dict(
        horizon=horizon,
        temperature=tau,
        discount=gamma,
        terminal_cost=problem.terminal_cost,
        method=stationary_method,
    )
    if margin > 0:
        low = float(np.min(full_cost)) - margin
        if low < -MAX_ABS_COST:
            raise ValueError(
                f"margin == {margin!r} is too large: the loss-augmented cost c - margin "
                f"reaches {low!r} (smallest cost {float(np.min(full_cost)):.3g}), beyond the "
                f"-{MAX_ABS_COST:g} a finite cost may take; use a smaller margin."
            )
        # loss-augmented planning, one problem per distinct (start, visited set)
        total = np.zeros((mdp.n_states, mdp.n_actions))
        value_sum = 0.0
        n = len(problem.demonstrations)
        groups: dict[tuple[int, bytes], int] = {}
        for xi, mask in zip(problem.demonstrations, prep.visited, strict=True):
            key = (int(xi.states[0]), np.packbits(mask).tobytes())
            groups[key] = groups.get(key, 0) + 1
        for (s0, packed), count in groups.items():
            mask = np.unpackbits(np.frombuffer(packed, dtype=np.uint8))[: mdp.n_states].astype(bool)
            augmented = full_cost - margin * (~mask)[:, None]
            start = np.zeros(mdp.n_states)
            start[s0] = 1.0
            ev = expected_visitation(mdp, augmented, initial=start, **kwargs)
            total += ev.state_actions * (count / n)
            value_sum += ev.values[s0] * (count / n)
        state_actions = total
    elif samples is None:
        ev = expected_visitation(mdp, full_cost, initial=prep.starts, **kwargs)
        state_actions = np.asarray(ev.state_actions)
        value_sum = float(prep.starts @ np.where(prep.starts > 0, ev.values, 0.0))
    else:
        n = int(samples) * len(problem.demonstrations)
        if horizon is not None and solution_bytes(mdp, horizon) > SAMPLE_SOLUTION_BUDGET:
            # the same paths for the same rng, from checkpointed policies (sample_from_cost;
            # with the compiled backend on large problems, the same to rounding), and V_0
            # from a backward pass that keeps one step: no (H, S, A) arrays
            c_term = problem.terminal_cost
            paths = sample_from_cost(
                mdp, full_cost, n, rng, horizon=horizon, temperature=tau, discount=gamma,
                terminal_cost=c_term, initial=prep.starts,
            )  # fmt: skip
            v0 = _initial_values(mdp, full_cost, horizon, tau, gamma, c_term)
        else:
            sol = soft_value_iteration(mdp, full_cost, **kwargs)
            policy = sol if horizon is not None else sol.policy
            paths = sample_trajectories(
                mdp,
                policy,
                n,
                rng,
                initial=prep.starts,
                horizon=_sample_length(mdp, horizon, gamma),
            )
            v0 = sol.values[0] if horizon is not None else sol.values
        state_actions = np.zeros((mdp.n_states, mdp.n_actions))
        for xi in paths:
            np.add.at(state_actions, (xi.states[:-1], xi.actions), gamma ** np.arange(len(xi)))
        state_actions /= n
        value_sum = float(prep.starts @ np.where(prep.starts > 0, v0, 0.0))
    flat = state_actions.sum(axis=1) if cost.ndim == 1 else state_actions.ravel()
    return flat, value_sum


#: Stationary models are sampled until the discount has shrunk what is left below this.
SAMPLE_DISCOUNT_TAIL = 1e-6


def _check_samples_memory(samples: int, n_demos: int, mdp, horizon, gamma) -> None:
    """Refuse ``samples`` whose sampled paths per round (``samples`` per demonstration)
    would not fit in memory, naming ``samples`` (the sampler's own check names its ``n``).
    The bytes are the sampler's: ``8 n (2 width + 6)`` for ``n`` paths of its first
    ``width = min(steps, 64)`` columns."""
    n = samples * n_demos
    n_bytes, width = paths_bytes(n, _sample_length(mdp, horizon, gamma))
    check_memory(
        n_bytes,
        "samples",
        samples,
        f"sampling {n} paths per round ({samples} per demonstration, {width} steps each at first)",
        "; use fewer samples, or samples=None for the exact expected visitation",
    )


def _initial_values(mdp, cost, horizon, tau, gamma, terminal_cost) -> np.ndarray:
    """``V_0`` of the finite-horizon soft solution, by the backups of
    :func:`~maxent_grid.soft_value_iteration`, keeping one step at a time (on the compiled
    kernels where ``backend="auto"`` would take them: equal to rounding)."""
    c_term = np.zeros(mdp.n_states) if terminal_cost is None else terminal_cost
    if _compiled_backend(mdp, horizon, "auto", "fit_maxent_learch"):
        from .. import _kernels

        last = deque(_kernels.backward_values(mdp, cost, c_term, horizon, tau, gamma), maxlen=1)
        return last[0][1]  # V_0 (horizon >= 1)
    matrix, _, terminal_index = _operators(mdp)
    values = np.array(c_term, dtype=np.float64)
    for _ in range(horizon):
        values, _, _ = _backup(matrix, cost, values, tau, gamma, terminal_index, c_term)
    return values


def _sample_length(mdp, horizon, gamma) -> int:
    """Steps to sample: the horizon; for a discounted model until ``gamma**L`` is below
    :data:`SAMPLE_DISCOUNT_TAIL`; for first exit ``100 * n_states`` (paths that have not
    reached a terminal state by then are cut, a small bias where exits take that long)."""
    if horizon is not None:
        return horizon
    if gamma < 1.0:
        return int(np.ceil(np.log(SAMPLE_DISCOUNT_TAIL) / np.log(gamma)))
    return 100 * mdp.n_states


def _functional_fit(
    problems,
    *,
    horizon,
    temperature,
    discount,
    regressor,
    n_rounds,
    step_size,
    update,
    base_cost,
    samples,
    rng,
    tol,
    margin,
    l2,
    linear,
    callback=None,
    stationary_method="value_iteration",
) -> FunctionalFit:
    tau = check_temperature(temperature)
    gamma = check_discount(discount)
    n_rounds = int(check_scalar(n_rounds, "n_rounds", kind=int, min_value=1))
    tol = float(check_scalar(tol, "tol", min_value=0.0))
    # (a larger margin makes the loss-augmented cost c - margin leave +-1e300 at once)
    margin = float(check_scalar(margin, "margin", min_value=0.0, max_value=MAX_ABS_COST))
    l2 = float(check_scalar(l2, "l2", min_value=0.0))
    # checked even where unused (a finite horizon): a misspelt option must not pass
    _check_method(stationary_method, "stationary_method")
    if update not in ("additive", "exponentiated"):
        raise ValueError(f"update == {update!r}, must be 'additive' or 'exponentiated'.")
    base = float(
        check_scalar(base_cost, "base_cost", min_value=0.0, include_min=update == "additive")
    )
    if samples is not None:
        samples = int(check_scalar(samples, "samples", kind=int, min_value=1))
    # an rng that is given is checked even when nothing is sampled (a habitual rng=0 is
    # fine, a bad one is an error wherever it is passed)
    generator = None if rng is None else check_rng(rng)
    schedule = _schedule(step_size)
    if callback is not None and not callable(callback):
        raise TypeError(
            f"callback must be callable as callback(round, objective), got "
            f"{type(callback).__name__} ({callback!r})."
        )
    # weights exist only where cost == features @ weights + base: not for exponentiated
    linear = linear and update == "additive"
    for k, problem in enumerate(problems):
        try:
            _require_complete(problem, horizon, gamma)
        except ValueError as error:
            raise ValueError(f"problem {k}: {error}" if len(problems) > 1 else str(error)) from None
    _check_feasible(problems, horizon, gamma)
    if samples is not None:
        for problem in problems:
            _check_samples_memory(samples, len(problem.demonstrations), problem.mdp, horizon, gamma)
    prepared = [_prepare(p, gamma) for p in problems]
    n_total = sum(len(p.demonstrations) for p in problems)
    shares = [len(p.demonstrations) / n_total for p in problems]
    d = problems[0].n_features

    cost_function = BoostedCost(base=base, update=update, n_features=d)
    weights = np.zeros(d) if linear else None
    record = {"loss": [], "gap_norm": [], "gap_max": [], "step": []}
    converged = False
    rounds = 0
    for t in range(n_rounds):
        X_parts, y_parts, w_parts = [], [], []
        gap = np.zeros(d)
        objective = 0.0
        for prep, share in zip(prepared, shares, strict=True):
            cost = _learned_cost(cost_function, prep, t)
            model, value_sum = _model_counts(
                prep,
                cost,
                tau,
                gamma,
                horizon,
                margin,
                samples,
                generator,
                round_index=t,
                stationary_method=stationary_method,
            )
            flat_features = prep.problem.features.reshape(-1, d)
            demo_cost = float(prep.demo_counts @ cost.ravel()) + _terminal_part(
                prep, horizon, gamma
            )
            if tau > 0:
                objective += share * (demo_cost - value_sum) / tau
            else:
                objective += share * (demo_cost - value_sum)
            gap += share * ((prep.demo_counts - model) @ flat_features)
            n_rows = prep.rows.shape[0]
            w_model = np.bincount(prep.inverse, weights=model, minlength=n_rows) * share
            w_demo = np.bincount(prep.inverse, weights=prep.demo_counts, minlength=n_rows) * share
            if update == "exponentiated":
                # gradient w.r.t. log-cost: dL/dc * c
                scale = np.abs(cost_function(prep.rows))
                w_model, w_demo = w_model * scale, w_demo * scale
            X_parts += [prep.rows, prep.rows]
            y_parts += [np.ones(n_rows), -np.ones(n_rows)]
            w_parts += [w_model, w_demo]
        X = np.concatenate(X_parts)
        y = np.concatenate(y_parts)
        w = np.concatenate(w_parts)
        keep = w > 0
        alpha = _step(schedule, t, l2)
        record["loss"].append(objective)
        record["gap_norm"].append(stable_norm(gap))
        record["gap_max"].append(float(np.abs(gap).max(initial=0.0)))
        record["step"].append(alpha)
        rounds = t + 1
        if callback is not None:
            callback(rounds, objective)
        if np.abs(gap).max(initial=0.0) <= tol:
            converged = True
            break
        learner = make_regressor(regressor).fit(X[keep], y[keep], w[keep])
        shrink = 1.0 - alpha * l2
        cost_function = cost_function.extended(learner, alpha, shrink)
        if linear:
            weights = shrink * weights + alpha * np.asarray(learner.coef_, dtype=np.float64)

    costs = tuple(readonly(_learned_cost(cost_function, p, rounds)) for p in prepared)
    history = FitHistory(
        *(readonly(np.array(record[k])) for k in ("loss", "gap_norm", "gap_max", "step"))
    )
    return FunctionalFit(
        cost=costs[0] if len(costs) == 1 else costs,
        cost_function=cost_function,
        weights=None if weights is None else readonly(weights),
        history=history,
        converged=converged,
        n_rounds=rounds,
    )


def _learned_cost(cost_function: BoostedCost, prep: _Prepared, rounds: int) -> np.ndarray:
    """The cost of ``cost_function`` on the problem's features, shaped as its cost.  Where
    the boosted sum overflows (huge features, whose linear steps square their scale), the
    message says after which round and what to change."""
    try:
        return cost_function(prep.rows)[prep.inverse].reshape(prep.cost_shape)
    except CostOverflowError as error:  # (a predictor's own error passes as it is)
        if rounds == 0:
            raise
        largest = float(np.abs(prep.rows).max(initial=0.0))
        raise ValueError(
            f"after round {rounds} the learned cost overflows: {error} The features (up to "
            f"{largest:g} in magnitude) are too large for these steps; rescale the features "
            "or lower step_size."
        ) from None


def _terminal_part(prep: _Prepared, horizon: int | None, gamma: float) -> float:
    """The demonstrations' mean terminal cost, where the model counts it (with a finite
    horizon at every end state, in the stationary forms at terminal states only)."""
    return float(np.mean(_demo_terminal_costs(prep.problem, horizon, gamma)))


_LEARNERS = {"gradient": LinearGradientStep}


def _resolve(regressor: Any) -> tuple[Any, bool]:
    if isinstance(regressor, str) and regressor in _LEARNERS:
        return _LEARNERS[regressor](), True
    make_regressor(regressor)  # validate now, not after the first round
    linear = regressor == "linear" or isinstance(regressor, LinearGradientStep)
    return regressor, linear


def fit_maxent_learch(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    *,
    horizon: int | None,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    regressor: Any = "tree",
    n_rounds: int = 50,
    step_size: Any = ("sqrt", 1.0),
    update: str = "additive",
    base_cost: float = 1.0,
    samples: int | None = None,
    rng: Any = None,
    tol: float = 1e-3,
    l2: float = 0.0,
    callback: Any = None,
    stationary_method: str = "value_iteration",
) -> FunctionalFit:
    """MaxEnt-LEARCH: boosted regressors as a functional gradient on the MaxEnt loss.

    Parameters
    ----------
    mdp, features, demonstrations
        One problem, or a list of ``(mdp, features, demonstrations)`` triples as ``mdp``.
        A :class:`~maxent_grid.GridWorld` as ``mdp`` brings its own features:
        ``fit_maxent_learch(grid, demonstrations, horizon=...)``.
        ``features`` of shape ``(S, d)`` learn a state cost, ``(S, A, d)`` a state-action
        cost.
    horizon, temperature, discount, terminal_cost
        The planning problem (``horizon=None``: stationary).  ``terminal_cost`` enters the
        objective as in :func:`~maxent_grid.maxent_loss_and_gradient`: with a finite
        horizon at every demonstration's end state, in the stationary forms only at
        terminal states (as the model uses it).
    regressor : {"tree", "linear", "gradient"} or object, default "tree"
        The weak learner: the built-in :class:`~maxent_grid.irl.regressors.RegressionTree`,
        :class:`~maxent_grid.irl.regressors.LinearLeastSquares`, the raw linear gradient
        (:class:`LinearGradientStep`), or any object with ``fit(X, y, sample_weight)`` and
        ``predict(X)`` (deep-copied each round).  An instance: a class (``RegressionTree``
        for ``RegressionTree()``) is a ``TypeError``.  The fitted cost keeps read-only
        copies of the built-in regressors (see :class:`BoostedCost`).
    n_rounds : int, default 50
    step_size : float, ("sqrt", a), ("harmonic", a) or callable ``t -> alpha_t``
        Default ``alpha_t = 1/sqrt(t+1)``.  The game between cost and policy needs small,
        shrinking steps (Sec. 7.2, "Solving the game").  The step multiplies the moment gap
        ``E_model - E_demo`` itself (Eq. 7.2.1), which is ``tau`` times the gradient of the
        MaxEnt loss ``L``: at a temperature other than 1, one round is gradient descent on
        ``L`` with step ``alpha_t * tau``.
    update : {"additive", "exponentiated"}
        ``c <- c + alpha h`` or ``c <- c exp(alpha h)`` (log-space; costs stay positive).
    base_cost : float, default 1.0
        The initial constant cost ``s_0``.
    samples : int, optional
        Model trajectories sampled per demonstration each round (the chapter's sampler);
        ``None`` (default) uses the exact expected visitation instead.  A stationary model
        is sampled until ``discount**t`` falls below 1e-6 (first exit: for at most
        ``100 * n_states`` steps).  A ``samples`` whose paths per round would not fit in
        memory is a ``ValueError`` naming ``samples``.
    rng : int or Generator, optional
        Required with ``samples``.  Without ``samples`` nothing is random: an ``rng`` is
        still checked (an int seed ``>= 0`` or a ``numpy.random.Generator``), then unused.
    tol : float, default 1e-3
        Stop when the max-norm moment gap is below ``tol`` (the flag ``converged``).  With
        ``samples`` the gap is the sampled one, whose noise can fall below ``tol`` before
        the exact gap does (with 3 samples per demonstration, 8e-4 sampled against 5e-3
        exact); check the exact gap of the result (:func:`~maxent_grid.moment_gap`) before
        trusting ``converged``.
    l2 : float, default 0
        Shrinks earlier predictors by ``1 - alpha_t l2`` each round (regularisation toward
        the prior ``base_cost``); ``alpha_t l2 < 1`` is checked every round.
    callback : callable, optional
        ``callback(round, objective)`` after every round (progress bars).
    stationary_method : {'value_iteration', 'policy_iteration'}, default 'value_iteration'
        The solver of the stationary forms (``horizon=None``); see
        :func:`~maxent_grid.soft_value_iteration`.  ``'policy_iteration'`` takes far fewer
        iterations at discounts near 1 (a 32x32 fit at discount 0.999: 1.9 s against 17.5 s).

    Returns
    -------
    FunctionalFit

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.w.G", terrain_names={"w": "water"})
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 3, "step_length": 1}),
    ...                               horizon=4)
    >>> demos = mg.sample_trajectories(grid.mdp, sol, 50, rng=0)
    >>> fit = mg.fit_maxent_learch(grid.mdp, grid.features, demos, horizon=4, n_rounds=20)
    >>> bool(fit.history.gap_max[-1] < fit.history.gap_max[0])
    True
    """
    horizon = check_horizon(horizon, allow_none=True)
    if samples is not None and rng is None:
        raise TypeError("rng is required when samples is given (an int seed or a Generator).")
    problems = _as_problems(mdp, features, demonstrations, horizon, terminal_cost)
    learner, linear = _resolve(regressor)
    return _functional_fit(
        problems,
        horizon=horizon,
        temperature=temperature,
        discount=discount,
        regressor=learner,
        n_rounds=n_rounds,
        step_size=step_size,
        update=update,
        base_cost=base_cost,
        samples=samples,
        rng=rng,
        tol=tol,
        margin=0.0,
        l2=l2,
        linear=linear,
        callback=callback,
        stationary_method=stationary_method,
    )


#: The keywords that :func:`fit_maxent_kernel` passes on to :func:`fit_maxent_learch`.
_LEARCH_OPTIONS = frozenset(inspect.signature(fit_maxent_learch).parameters) - {
    "mdp", "features", "demonstrations", "horizon", "regressor", "stationary_method",
}  # fmt: skip


def fit_maxent_kernel(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    *,
    horizon: int | None,
    bandwidth: float = 1.0,
    stationary_method: str = "value_iteration",
    **options: Any,
) -> FunctionalFit:
    """Kernel functional gradient descent on the MaxEnt loss with an RBF kernel on features.

    Each round adds ``alpha_t sum_j (model - demo)(x_j) k(x_j, .)``, the RKHS gradient of the
    loss (Sec. 7.2: ``f(xi_p) k(xi_p, .) - f(xi_q) k(xi_q, .)``).  Other options as in
    :func:`fit_maxent_learch`.

    Parameters
    ----------
    mdp, features, demonstrations, horizon
        As in :func:`fit_maxent_learch`.
    bandwidth : float, default 1.0
        The RBF kernel's length scale on the features.
    stationary_method : {'value_iteration', 'policy_iteration'}, default 'value_iteration'
        The solver of the stationary forms (``horizon=None``); see
        :func:`~maxent_grid.soft_value_iteration`.  ``'policy_iteration'`` takes far fewer
        iterations at discounts near 1 (a 32x32 fit at discount 0.999: 1.9 s against 17.5 s).
    **options
        Any other keyword of :func:`fit_maxent_learch`.

    Returns
    -------
    FunctionalFit
    """
    if "regressor" in options:
        raise TypeError(
            "fit_maxent_kernel() takes no regressor: its step is the RBF kernel's (choose "
            "its bandwidth=); use fit_maxent_learch(regressor=...) for another."
        )
    unknown = sorted(set(options) - _LEARCH_OPTIONS)
    if unknown:
        raise TypeError(f"fit_maxent_kernel() got an unexpected keyword argument {unknown[0]!r}")
    bandwidth = float(check_scalar(bandwidth, "bandwidth", min_value=0.0, include_min=False))
    return fit_maxent_learch(
        mdp,
        features,
        demonstrations,
        horizon=horizon,
        regressor=KernelStep(bandwidth),
        stationary_method=stationary_method,
        **options,
    )


#: Default ``tol`` of :func:`fit_max_margin`: a zero subgradient, up to rounding.
MAX_MARGIN_TOL = 1e-9


def fit_max_margin(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    *,
    horizon: int | None,
    margin: float = 1.0,
    regressor: Any = "gradient",
    n_rounds: int = 100,
    step_size: Any = ("sqrt", 0.5),
    l2: float = 0.0,
    stationary_method: str = "value_iteration",
    **options: Any,
) -> FunctionalFit:
    """Maximum margin planning: the ``temperature -> 0`` limit of MaxEnt learning.

    The same loop as :func:`fit_maxent_learch` at ``temperature=0``: the model's "samples"
    are the optimal plans (ties split evenly) of the loss-augmented cost
    ``c(s, a) - margin * [s not visited by demonstration i]``, one plan per demonstration,
    and each round steps along the structured-hinge subgradient.  The objective recorded in
    ``history.loss`` is ``mean_i [cost(xi_i) - min_xi (cost(xi) - margin * loss_i(xi))]``.
    With the default ``regressor="gradient"`` (or ``"linear"``) and ``update="additive"``
    the result has linear ``weights`` (``cost == features @ weights + base``); with
    ``update="exponentiated"`` the cost ``base * exp(...)`` is not linear in the features
    and ``weights`` is None, as in :func:`fit_maxent_learch`.

    As the chapter warns, with sub-optimal demonstrations the optimal plans are cheaper in
    every feature than the demonstrations, so the subgradient keeps shrinking the cost: the
    cost collapses, where MaxEnt at a positive temperature stays well fitted.

    Cost: the loss augmentation differs from one demonstration to the next (its visited
    states), so each round plans once per demonstration (demonstrations with the same start
    and the same visited states share one plan), where the MaxEnt learners solve once per
    start distribution.  On a 512 x 512 grid with 10 demonstrations a round took 89 s (two
    shared cores); fit a subset of the demonstrations, or a smaller map, before a full run.

    Other keyword options: ``tol`` (default :data:`MAX_MARGIN_TOL`: the loop stops, with
    ``converged=True``, when the subgradient's largest entry is at most ``tol``; at an
    optimum it is zero up to rounding), ``discount``, ``update``, ``base_cost`` and
    ``callback``, as in :func:`fit_maxent_learch`; an ``rng`` is checked as there and
    unused (nothing is sampled).

    Parameters
    ----------
    mdp, features, demonstrations, horizon, regressor, n_rounds, step_size, l2
        As in :func:`fit_maxent_learch`.
    margin : float, default 1.0
        The loss augmentation per state the demonstration did not visit; in ``[0, 1e300]``,
        and a loss-augmented cost ``c - margin`` beyond ``-1e300`` (a finite cost's limit)
        is a ``ValueError`` naming ``margin``.
    stationary_method : {'value_iteration', 'policy_iteration'}, default 'value_iteration'
        The solver of the stationary forms (``horizon=None``); see
        :func:`~maxent_grid.soft_value_iteration`.  ``'policy_iteration'`` takes far fewer
        iterations at discounts near 1 (a 32x32 fit at discount 0.999: 1.9 s against 17.5 s).
    """
    if options.pop("temperature", 0.0) != 0.0:
        raise ValueError("fit_max_margin runs at temperature 0; use fit_maxent_learch otherwise.")
    horizon = check_horizon(horizon, allow_none=True)
    terminal_cost = options.pop("terminal_cost", None)
    problems = _as_problems(mdp, features, demonstrations, horizon, terminal_cost)
    learner, linear = _resolve(regressor)
    return _functional_fit(
        problems,
        horizon=horizon,
        temperature=0.0,
        discount=options.pop("discount", 1.0),
        regressor=learner,
        n_rounds=n_rounds,
        step_size=step_size,
        update=options.pop("update", "additive"),
        base_cost=options.pop("base_cost", 1.0),
        samples=None,
        rng=options.pop("rng", None),  # checked, unused: the planner is deterministic
        tol=options.pop("tol", MAX_MARGIN_TOL),
        margin=margin,
        l2=l2,
        linear=linear,
        callback=options.pop("callback", None),
        stationary_method=stationary_method,
        **_no_more(options),
    )


def _no_more(options: dict) -> dict:
    if options:
        raise TypeError(f"unexpected keyword argument(s): {sorted(options)}")
    return {}
