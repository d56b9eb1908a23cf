"""Weak learners for functional gradient (LEARCH) updates, in numpy.

Any object with ``fit(X, y, sample_weight)`` and ``predict(X)`` can serve, so
scikit-learn regressors plug in unchanged; these two are built in:

* :class:`RegressionTree`: a depth-limited, weighted, squared-error CART tree;
* :class:`LinearLeastSquares`: weighted (ridge) least squares, optionally with an intercept.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import as_float_array, check_flag, check_scalar

__all__ = ["RegressionTree", "LinearLeastSquares", "check_regressor", "make_regressor"]


def _check_xyw(X: Any, y: Any, sample_weight: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    X = as_float_array(X, "X")
    if X.ndim != 2:
        raise ValueError(f"X has shape {X.shape}, expected (n_samples, n_features).")
    y = as_float_array(y, "y")
    if y.shape != (X.shape[0],):
        raise ValueError(f"y has shape {y.shape}, expected ({X.shape[0]},).")
    w = (
        np.ones(X.shape[0])
        if sample_weight is None
        else as_float_array(sample_weight, "sample_weight")
    )
    if w.shape != (X.shape[0],):
        raise ValueError(f"sample_weight has shape {w.shape}, expected ({X.shape[0]},).")
    if (w < 0).any() or not np.isfinite(w).all():
        raise ValueError("sample_weight must be finite and >= 0.")
    if not (np.isfinite(X).all() and np.isfinite(y).all()):
        raise ValueError("X and y must be finite.")
    return X, y, w


@dataclass
class RegressionTree:
    """A weighted least-squares regression tree (CART), depth-limited.

    Parameters
    ----------
    max_depth : int, default 3
    min_weight_leaf : float, default 0.0
        Minimum total sample weight in a leaf.
    min_gain : float, default 1e-12
        Minimum decrease of the weighted squared error for a split.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.irl.regressors import RegressionTree
    >>> X = np.array([[0.0], [1.0], [2.0], [3.0]])
    >>> tree = RegressionTree(max_depth=1).fit(X, [0.0, 0.0, 1.0, 1.0])
    >>> tree.predict([[0.5], [2.5]])
    array([0., 1.])
    """

    max_depth: int = 3
    min_weight_leaf: float = 0.0
    min_gain: float = 1e-12
    nodes_: list = field(default_factory=list, init=False, repr=False)

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> RegressionTree:
        """Grow the tree on ``(X, y)`` with ``sample_weight``; returns ``self``."""
        check_scalar(self.max_depth, "max_depth", kind=int, min_value=0)
        X, y, w = _check_xyw(X, y, sample_weight)
        self.nodes_ = []
        self._grow(X, y, w, depth=0)
        return self

    def _leaf(self, y: np.ndarray, w: np.ndarray) -> int:
        total = w.sum()
        value = float(w @ y / total) if total > 0 else 0.0
        self.nodes_.append(("leaf", value))
        return len(self.nodes_) - 1

    def _grow(self, X: np.ndarray, y: np.ndarray, w: np.ndarray, depth: int) -> int:
        if depth >= self.max_depth or X.shape[0] < 2:
            return self._leaf(y, w)
        best = None  # (gain, feature, threshold)
        total_w, total_wy = w.sum(), w @ y
        base = total_wy**2 / total_w if total_w > 0 else 0.0
        for j in range(X.shape[1]):
            order = np.argsort(X[:, j], kind="stable")
            xs, ws, wys = X[order, j], w[order], (w * y)[order]
            cw, cwy = np.cumsum(ws)[:-1], np.cumsum(wys)[:-1]
            distinct = xs[1:] > xs[:-1]
            rw, rwy = total_w - cw, total_wy - cwy
            ok = distinct & (cw > self.min_weight_leaf) & (rw > self.min_weight_leaf)
            ok &= (cw > 0) & (rw > 0)
            if not ok.any():
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                score = np.where(ok, cwy**2 / cw + rwy**2 / rw, -np.inf)
            k = int(np.argmax(score))
            gain = score[k] - base
            if gain > self.min_gain and (best is None or gain > best[0]):
                best = (gain, j, 0.5 * (xs[k] + xs[k + 1]))
        if best is None:
            return self._leaf(y, w)
        _, j, threshold = best
        index = len(self.nodes_)
        self.nodes_.append(None)  # placeholder
        left = X[:, j] <= threshold
        li = self._grow(X[left], y[left], w[left], depth + 1)
        ri = self._grow(X[~left], y[~left], w[~left], depth + 1)
        self.nodes_[index] = ("split", j, float(threshold), li, ri)
        return index

    def predict(self, X: Any) -> np.ndarray:
        """Predictions for the rows of ``X``."""
        if not self.nodes_:
            raise ValueError("this RegressionTree is not fitted; call fit first.")
        X = as_float_array(X, "X")
        out = np.empty(X.shape[0])
        stack = [(0, np.arange(X.shape[0]))]
        while stack:
            node, rows = stack.pop()
            entry = self.nodes_[node]
            if entry[0] == "leaf":
                out[rows] = entry[1]
                continue
            _, j, threshold, li, ri = entry
            go_left = X[rows, j] <= threshold
            stack.append((li, rows[go_left]))
            stack.append((ri, rows[~go_left]))
        return out


@dataclass
class LinearLeastSquares:
    """Weighted ridge least squares ``y ~ X w (+ b)``.

    Parameters
    ----------
    ridge : float, default 1e-8
        Tikhonov damping (keeps collinear features, e.g. one-hot terrain and a constant
        step length, solvable).
    fit_intercept : bool, default False
        Without an intercept the fitted ``coef_`` lives in feature space, so boosted linear
        predictors add up to a weight vector.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.irl.regressors import LinearLeastSquares
    >>> model = LinearLeastSquares().fit([[1.0, 0.0], [0.0, 1.0]], [2.0, -1.0])
    >>> model.coef_.round(6)
    array([ 2., -1.])
    """

    ridge: float = 1e-8
    fit_intercept: bool = False
    coef_: np.ndarray | None = field(default=None, init=False, repr=False)
    intercept_: float = field(default=0.0, init=False, repr=False)

    def fit(self, X: Any, y: Any, sample_weight: Any = None) -> LinearLeastSquares:
        X, y, w = _check_xyw(X, y, sample_weight)
        check_scalar(self.ridge, "ridge", min_value=0.0)
        self.fit_intercept = check_flag(self.fit_intercept, "fit_intercept")
        design = np.column_stack([X, np.ones(len(X))]) if self.fit_intercept else X
        gram = design.T @ (w[:, None] * design) + self.ridge * np.eye(design.shape[1])
        solution = np.linalg.solve(gram, design.T @ (w * y))
        if self.fit_intercept:
            self.coef_, self.intercept_ = solution[:-1], float(solution[-1])
        else:
            self.coef_, self.intercept_ = solution, 0.0
        return self

    def predict(self, X: Any) -> np.ndarray:
        if self.coef_ is None:
            raise ValueError("this LinearLeastSquares is not fitted; call fit first.")
        return as_float_array(X, "X") @ self.coef_ + self.intercept_


def check_regressor(regressor: Any) -> Any:
    """Raise ``TypeError`` unless ``regressor`` has ``fit(X, y, sample_weight)`` and ``predict``."""
    if not (
        callable(getattr(regressor, "fit", None)) and callable(getattr(regressor, "predict", None))
    ):
        raise TypeError(
            "regressor must have fit(X, y, sample_weight) and predict(X) methods (e.g. "
            f"RegressionTree(), LinearLeastSquares(), or a scikit-learn regressor); got "
            f"{type(regressor).__name__}."
        )
    return regressor


def make_regressor(spec: Any) -> Any:
    """A fresh regressor from ``"tree"``, ``"linear"`` or a prototype object (deep-copied)."""
    import copy

    if spec == "tree":
        return RegressionTree()
    if spec == "linear":
        return LinearLeastSquares()
    if isinstance(spec, str):
        raise ValueError(f"regressor == {spec!r}, must be 'tree', 'linear' or a regressor object.")
    return copy.deepcopy(check_regressor(spec))
