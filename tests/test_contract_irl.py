"""The "Bad input" contract of the learners (``maxent_grid.irl``) and ``gradient_diagnostics``.

What this file proves (each finding of a fuzzing probe, fixed):

* a regressor *class* (``RegressionTree`` for ``RegressionTree()``) is a ``TypeError`` saying
  to pass an instance;
* ``fit_maxent_kernel`` / :class:`KernelStep` compute extreme bandwidths without overflow
  (a huge one gives ``k = 1``, a tiny one ``k = [x == x']``), no ``OverflowError``, no NaN;
* the messages name the argument given: ``samples`` / ``n_samples`` (not the sampler's
  ``n``), ``margin`` (not the loss-augmented cost), ``l2`` (not NaN weights);
* ``empirical_visits`` validates ``n_states`` and ``trajectories``;
* :class:`MLPCost` / :class:`LinearCost` validate ``hidden``, ``params``, ``X`` and ``g``
  (shapes, text, NaN, memory);
* the public regressors validate ``X`` at ``predict`` (shape, fitted width, finite), the
  fit data (``sample_weight`` named, NaN refused) and their own options, and stay correct
  for huge finite weights and targets;
* :class:`BoostedCost` refuses a NaN base, an unknown update and a bad term;
* the fitted cost of a learner holds read-only regressors (also after pickling and deep
  copies), whose predictions are those of the fit;
* features near ``1e155`` (within the documented ``+-1e300``) give finite standard errors
  and norms: exactly the unscaled ones times the scale for a power of 2, up to rounding
  for ``1e155``, with the same ``z``.

The project runs its tests with ``filterwarnings = error``: a ``RuntimeWarning`` leaking
from any call here fails the test.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
import warnings

import numpy as np
import pytest

import maxent_grid as mg
from maxent_grid import irl

HORIZON = 6


def grid3():
    return mg.GridWorld.from_text("S..\n...\n..G")


def demos3():
    return [
        mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2]),
        mg.Trajectory([0, 3, 6, 7, 8], [2, 2, 1, 1]),
        mg.Trajectory([0, 1, 4, 7, 8], [1, 2, 2, 1]),
    ]


def demos4():
    return demos3() + [mg.Trajectory([0, 1, 0, 3, 4, 5, 8], [1, 3, 2, 1, 1, 2])]


def varied_features(grid):
    """State-action features that differ between paths (so spreads are not 0)."""
    rng = np.random.default_rng(0)
    return rng.uniform(0.5, 2.0, size=(grid.n_states, grid.n_actions, 2))


def quiet(call, *args, **kwargs):
    """``call(*args, **kwargs)`` with ConvergenceWarning silenced (short fits)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        return call(*args, **kwargs)


# ------------------------------------------------------- 1: a regressor class
def test_a_regressor_class_is_refused_with_advice_to_instantiate():
    grid = grid3()
    for cls in (irl.RegressionTree, irl.LinearLeastSquares, irl.KernelStep):
        with pytest.raises(TypeError, match=rf"regressor must be an instance.*{cls.__name__}\(\)"):
            mg.fit_maxent_learch(grid.mdp, grid.features, demos3(), horizon=HORIZON, regressor=cls)
    with pytest.raises(TypeError, match=r"regressor must be an instance.*RegressionTree\(\)"):
        mg.fit_max_margin(
            grid.mdp, grid.features, demos3(), horizon=HORIZON, regressor=irl.RegressionTree
        )


# ---------------------------------------------------- 2: extreme bandwidths
@pytest.mark.parametrize("bandwidth", [1e308, 1e200, 1e-200, 1e-300])
def test_fit_maxent_kernel_takes_extreme_bandwidths_without_overflow(bandwidth):
    grid = grid3()
    phi = varied_features(grid)
    fit = quiet(
        mg.fit_maxent_kernel, grid.mdp, phi, demos3(), horizon=HORIZON, bandwidth=bandwidth,
        n_rounds=3,
    )  # fmt: skip
    assert np.isfinite(fit.cost).all()
    np.testing.assert_allclose(fit.cost_function(phi), fit.cost, rtol=1e-12)


def test_kernel_step_limits_of_huge_and_tiny_bandwidths():
    X = np.array([[0.0], [1.0]])
    y = np.array([1.0, 2.0])
    huge = irl.KernelStep(1e308).fit(X, y)
    np.testing.assert_allclose(huge.predict([[0.0], [-1e300], [1e300]]), 3.0, rtol=1e-15)
    tiny = irl.KernelStep(1e-300).fit(X, y)
    np.testing.assert_array_equal(tiny.predict([[0.0], [1.0], [0.5]]), [1.0, 2.0, 0.0])
    # an ordinary bandwidth is the plain formula, bit for bit
    step = irl.KernelStep(0.7).fit(X, y, [0.5, 2.0])
    Z = np.array([[0.25], [3.0]])
    sq = ((Z[:, None, :] - X[None]) ** 2).sum(axis=-1)
    np.testing.assert_array_equal(step.predict(Z), np.exp(-sq / (2.0 * 0.7**2)) @ (y * [0.5, 2.0]))


def test_kernel_bandwidth_is_still_checked():
    grid = grid3()
    with pytest.raises(ValueError, match=r"bandwidth == 0.0, must be > 0.0"):
        mg.fit_maxent_kernel(grid.mdp, grid.features, demos3(), horizon=HORIZON, bandwidth=0.0)
    with pytest.raises(ValueError, match=r"bandwidth == nan, must be finite"):
        irl.KernelStep(np.nan).fit([[0.0]], [1.0])


def test_fit_maxent_kernel_names_itself_for_an_unknown_keyword():
    """It forwarded every keyword to fit_maxent_learch, whose name the TypeError gave."""
    grid = grid3()
    call = (grid.mdp, grid.features, demos3())
    with pytest.raises(
        TypeError, match=r"^fit_maxent_kernel\(\) got an unexpected keyword .*'foo'"
    ):
        mg.fit_maxent_kernel(*call, horizon=HORIZON, foo=1)
    with pytest.raises(TypeError, match=r"^fit_maxent_kernel\(\) takes no regressor"):
        mg.fit_maxent_kernel(*call, horizon=HORIZON, regressor="tree")
    fit = mg.fit_maxent_kernel(*call, horizon=HORIZON, n_rounds=2, rng=0, l2=0.1, tol=1e-9)
    assert fit.n_rounds == 2 and fit.history.loss.size == 2  # the options still pass on


# ------------------------------------------------------- 3: the argument named
def test_huge_samples_name_samples():
    grid = grid3()
    with pytest.raises(ValueError, match=r"^samples == 4611686018427387904 is too large"):
        mg.fit_maxent_learch(
            grid.mdp, grid.features, demos3(), horizon=HORIZON, samples=2**62, rng=0
        )


def test_huge_n_samples_name_n_samples():
    grid = grid3()
    cost = grid.cost({"step_length": 1.0})
    with pytest.raises(ValueError, match=r"^n_samples == 4611686018427387904 is too large"):
        mg.gradient_diagnostics(
            grid.mdp, cost, grid.features, demos3(), horizon=HORIZON, n_samples=2**62, rng=0
        )


def test_a_huge_margin_names_margin():
    grid = grid3()
    with pytest.raises(ValueError, match=r"^margin == 1e\+308, must be <= 1e\+300"):
        mg.fit_max_margin(grid.mdp, grid.features, demos3(), horizon=HORIZON, margin=1e308)
    # within the cap, an augmented cost beyond -1e300 is refused naming margin too
    # (state features of 1e145: the linear steps drive costs to -2e289 within rounds)
    with pytest.raises(ValueError, match=r"^margin == 1e\+300 is too large: the loss-augmented"):
        mg.fit_max_margin(
            grid.mdp, np.eye(9) * 1e145, demos3(), horizon=HORIZON, margin=1e300, base_cost=0.0,
            n_rounds=5,
        )  # fmt: skip


@pytest.mark.parametrize("method", ["lbfgs", "exponentiated"])
def test_an_overflowing_l2_names_l2(method):
    grid = grid3()
    kw = dict(horizon=HORIZON, method=method, initial_weights=[0.5, 0.5])
    if method == "lbfgs":
        with pytest.raises(ValueError, match=r"^l2 == 1e\+308 is too large for these weights"):
            mg.fit_maxent_linear(grid.mdp, grid.features, demos3(), l2=1e308, **kw)
    kw["initial_weights"] = [1e100, 1e100]
    with pytest.raises(ValueError, match=r"^l2 == 1e\+300 is too large for these weights"):
        mg.fit_maxent_linear(grid.mdp, grid.features, demos3(), l2=1e300, **kw)


def test_a_huge_l2_from_the_default_start_gives_finite_weights():
    grid = grid3()
    for method in ("lbfgs", "exponentiated"):
        fit = quiet(
            mg.fit_maxent_linear, grid.mdp, grid.features, demos3(), horizon=HORIZON,
            l2=1e308, method=method,
        )  # fmt: skip
        assert np.isfinite(fit.weights).all() and np.isfinite(fit.history.loss).all()


def test_an_overflowing_l2_of_the_parametric_fit_names_l2():
    grid = grid3()
    for method in ("lbfgs", "adam"):
        with pytest.raises(ValueError, match=r"^l2 == 1e\+308 is too large for these params"):
            mg.fit_maxent_parametric(
                grid.mdp, grid.features, demos3(), horizon=HORIZON, l2=1e308, method=method,
                max_iter=3,
            )  # fmt: skip
    with pytest.raises(ValueError, match=r"^the initial params are too large.*init_scale"):
        mg.fit_maxent_parametric(
            grid.mdp, grid.features, demos3(), horizon=HORIZON, max_iter=3,
            model=irl.MLPCost(2, init_scale=1e308),
        )  # fmt: skip


# ------------------------------------------------------- 4: empirical_visits
def test_empirical_visits_validates_its_arguments():
    xi = demos3()[0]
    with pytest.raises(ValueError, match=r"^n_states == 0, must be >= 1"):
        irl.empirical_visits(0, [xi])
    with pytest.raises(
        ValueError, match=r"^trajectories\[0\] visits state 8, beyond n_states == 2"
    ):
        irl.empirical_visits(2, [xi])
    with pytest.raises(TypeError, match=r"^n_states must be an integer, got float"):
        irl.empirical_visits(9.0, [xi])
    with pytest.raises(ValueError, match=r"^n_states == 4611686018427387904 is too large"):
        irl.empirical_visits(2**62, [xi])
    with pytest.raises(ValueError, match=r"^trajectories is empty"):
        irl.empirical_visits(9, [])
    with pytest.raises(TypeError, match=r"^trajectories\[1\] must be a Trajectory, got int"):
        irl.empirical_visits(9, [xi, 3])
    # a single Trajectory is a list of one, as in the other entry points
    np.testing.assert_array_equal(irl.empirical_visits(9, xi), irl.empirical_visits(9, [xi]))
    np.testing.assert_array_equal(
        irl.empirical_visits(9, [xi]), [1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0]
    )


# ---------------------------------------------------- 5: MLPCost and LinearCost
def test_mlp_cost_validates_hidden():
    with pytest.raises(TypeError, match=r"^hidden must be a tuple of layer widths.*got None"):
        irl.MLPCost(2, hidden=None)
    with pytest.raises(TypeError, match=r"^hidden must be a tuple of layer widths.*got 3"):
        irl.MLPCost(2, hidden=3)
    with pytest.raises(ValueError, match=r"^hidden == \(1000000000000,\) is too large"):
        irl.MLPCost(2, hidden=(10**12,))
    assert irl.MLPCost(2, hidden=[3]).hidden == (3,)  # a list of widths is fine
    with pytest.raises(ValueError, match=r"^n_features == 1000000000000 is too large"):
        irl.LinearCost(10**12)


def test_mlp_cost_validates_params_x_and_g():
    model = irl.MLPCost(2, hidden=(3,))
    params = model.init_params(0)
    X = np.zeros((3, 2))
    with pytest.raises(ValueError, match=r"^params\[0\] == nan: parameters must be finite"):
        model.value(np.full(13, np.nan), X)
    with pytest.raises(ValueError, match=r"^X\[1, 0\] == inf: features must be finite"):
        model.value(params, [[0.0, 0.0], [np.inf, 0.0], [0.0, 0.0]])
    with pytest.raises(TypeError, match=r"^params must be a numeric array, got text"):
        model.value(np.array(["a"] * 13), X)
    with pytest.raises(ValueError, match=r"^g\[2\] == nan: g must be finite"):
        model.vjp(params, X, [0.0, 1.0, np.nan])


def test_linear_cost_validates_params_x_and_g():
    model = irl.LinearCost(2)
    X = np.ones((3, 2))
    np.testing.assert_array_equal(model.value([1.0, 2.0], X), [3.0, 3.0, 3.0])
    np.testing.assert_array_equal(model.vjp([1.0, 2.0], X, [1.0, 0.0, 1.0]), [2.0, 2.0])
    with pytest.raises(TypeError, match=r"^params must be a numeric array, got text"):
        model.value(np.array(["a", "b"]), X)
    with pytest.raises(ValueError, match=r"^params has shape \(3,\), expected \(2,\)"):
        model.value(np.zeros(3), X)
    with pytest.raises(ValueError, match=r"^X has shape \(3, 3\), expected \(n, 2\)"):
        model.value(np.zeros(2), np.ones((3, 3)))
    with pytest.raises(ValueError, match=r"^g has shape \(2,\), expected \(3,\)"):
        model.vjp(np.zeros(2), X, np.zeros(2))
    with pytest.raises(ValueError, match=r"^params\[1\] == nan"):
        model.value([0.0, np.nan], X)
    with pytest.raises(TypeError, match=r"^params holds booleans"):
        model.value([True, False], X)
    with pytest.raises(ValueError, match=r"^the cost X @ params overflows float64"):
        model.value([1e300, 1e300], X * 1e300)


# ----------------------------------------------------------- 6: the regressors
def fitted_regressors():
    X = np.array([[0.0], [1.0], [2.0], [3.0]])
    y = np.array([0.0, 0.0, 1.0, 1.0])
    return [
        irl.RegressionTree(max_depth=1).fit(X, y),
        irl.LinearLeastSquares().fit(X, y),
        irl.LinearGradientStep().fit(X, y),
        irl.KernelStep().fit(X, y),
    ]


@pytest.mark.parametrize("index", range(4))
def test_predict_says_what_shape_it_expects(index):
    model = fitted_regressors()[index]
    name = type(model).__name__
    with pytest.raises(
        ValueError, match=rf"^X has shape \(2,\), expected \(n, 1\).*{name}.*x\[None"
    ):
        model.predict([0.5, 1.5])
    with pytest.raises(ValueError, match=r"^X has shape \(\), expected \(n, 1\)"):
        model.predict(np.array(0.5))
    with pytest.raises(ValueError, match=rf"^X has shape \(2, 3\), expected \(n, 1\).*{name}"):
        model.predict(np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"^X\[1, 0\] == nan: the samples must be finite"):
        model.predict([[0.0], [np.nan]])
    assert model.predict([[0.5], [2.5]]).shape == (2,)


@pytest.mark.parametrize(
    "cls", [irl.RegressionTree, irl.LinearLeastSquares, irl.LinearGradientStep, irl.KernelStep]
)
def test_fit_refuses_nan_and_names_sample_weight(cls):
    X = [[0.0], [1.0]]
    with pytest.raises(ValueError, match=r"^X\[0, 0\] == nan: the samples must be finite"):
        cls().fit([[np.nan], [1.0]], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"^y\[1\] == inf: the targets must be finite"):
        cls().fit(X, [1.0, np.inf])
    with pytest.raises(ValueError, match=r"^sample_weight must be finite and >= 0; sample_weight"):
        cls().fit(X, [1.0, 1.0], sample_weight=[np.inf, 1.0])
    with pytest.raises(ValueError, match=r"^sample_weight has shape \(3,\), expected \(2,\)"):
        cls().fit(X, [1.0, 1.0], sample_weight=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r"^y has shape \(3,\), expected \(2,\)"):
        cls().fit(X, [1.0, 1.0, 1.0])


def test_unfitted_regressors_say_so():
    for model in (irl.LinearGradientStep(), irl.KernelStep(), irl.RegressionTree()):
        with pytest.raises(ValueError, match="is not fitted; call fit first"):
            model.predict([[0.0]])


def test_regressor_options_are_checked():
    X, y = [[0.0], [1.0]], [0.0, 1.0]
    with pytest.raises(ValueError, match=r"^min_weight_leaf == nan, must be finite"):
        irl.RegressionTree(min_weight_leaf=np.nan).fit(X, y)
    with pytest.raises(ValueError, match=r"^min_gain == -1.0, must be >= 0.0"):
        irl.RegressionTree(min_gain=-1.0).fit(X, y)
    with pytest.raises(ValueError, match=r"^the weighted normal equations are singular.*ridge > 0"):
        irl.LinearLeastSquares(ridge=0.0).fit([[0.0], [0.0]], y)


def test_regressors_stay_correct_for_huge_finite_weights_and_targets():
    X = np.array([[0.0], [1.0], [2.0], [3.0]])
    y = np.array([0.0, 0.0, 1.0, 1.0])
    tree = irl.RegressionTree(max_depth=1)
    np.testing.assert_array_equal(tree.fit(X, y, [1e308] * 4).predict(X), y)
    np.testing.assert_array_equal(tree.fit(X, y * 1e200).predict(X), y * 1e200)
    plain = irl.LinearLeastSquares().fit(X, y).coef_
    np.testing.assert_allclose(irl.LinearLeastSquares().fit(X, y, [1e308] * 4).coef_, plain)
    np.testing.assert_allclose(irl.LinearLeastSquares().fit(X * 1e200, y).coef_ * 1e200, plain)
    with pytest.raises(ValueError, match=r"^the gradient sum_j sample_weight_j y_j X_j overflows"):
        irl.LinearGradientStep().fit(X * 1e300, y, [1e10] * 4)


# ---------------------------------------------------------------- 7: BoostedCost
def test_boosted_cost_validates_its_fields():
    tree = fitted_regressors()[0]
    with pytest.raises(ValueError, match=r"^base == nan, must be finite"):
        irl.BoostedCost(np.nan)
    with pytest.raises(ValueError, match=r"^update == 'bogus', must be 'additive' or"):
        irl.BoostedCost(1.0, update="bogus")
    with pytest.raises(ValueError, match=r"^base == 0.0, must be > 0.0"):
        irl.BoostedCost(0.0, update="exponentiated")
    with pytest.raises(ValueError, match=r"^predictors, step_sizes and shrink must have one entry"):
        irl.BoostedCost(1.0, (tree,), (), "additive", ())
    with pytest.raises(ValueError, match=r"^shrink\[0\] == inf, must be finite"):
        irl.BoostedCost(1.0, (tree,), (1.0,), "additive", (np.inf,))
    with pytest.raises(TypeError, match=r"^predictors\[0\] must be a fitted regressor instance"):
        irl.BoostedCost(1.0, (None,), (1.0,), "additive", (1.0,))
    with pytest.raises(ValueError, match=r"^n_features == 0, must be >= 1"):
        irl.BoostedCost(1.0, n_features=0)
    cost = irl.BoostedCost(1.0)
    with pytest.raises(TypeError, match=r"^h must be a fitted regressor instance.*NoneType"):
        cost.extended(None, 1.0)
    with pytest.raises(ValueError, match=r"^alpha == nan, must be finite"):
        cost.extended(tree, np.nan)
    with pytest.raises(ValueError, match=r"^keep == inf, must be finite"):
        cost.extended(tree, 1.0, np.inf)
    np.testing.assert_array_equal(cost.extended(tree, 2.0)([[0.0], [3.0]]), [1.0, 3.0])


def test_boosted_cost_refuses_non_finite_predictions_and_overflow():
    class Bad:
        def __init__(self, value):
            self.value = value

        def predict(self, X):
            return np.full(len(X), self.value)

    with pytest.raises(ValueError, match=r"^predictors\[0\]\.predict returned nan for row 0"):
        irl.BoostedCost(1.0).extended(Bad(np.nan), 1.0)([[0.0]])
    with pytest.raises(ValueError, match=r"^the learned cost of row 0 of X is inf"):
        irl.BoostedCost(1.0).extended(Bad(1e300), 1e300)([[0.0]])


# ------------------------------------------------------ 8: frozen fitted costs
def learned(regressor):
    grid = grid3()
    phi = varied_features(grid)
    return phi, quiet(
        mg.fit_maxent_learch, grid.mdp, phi, demos3(), horizon=HORIZON, n_rounds=3,
        regressor=regressor,
    )  # fmt: skip


@pytest.mark.parametrize("regressor", ["tree", "linear", "gradient", irl.KernelStep(0.5)])
def test_fitted_predictors_are_read_only(regressor):
    phi, fit = learned(regressor)
    before = fit.cost_function(phi)
    np.testing.assert_array_equal(before, fit.cost)
    for h in fit.cost_function.predictors:
        assert h.read_only
        with pytest.raises(dataclasses.FrozenInstanceError, match="is part of a fitted cost"):
            h.fit([[0.0, 0.0]], [1.0])
        for name, value in vars(h).items():
            if isinstance(value, np.ndarray):
                with pytest.raises(ValueError, match="read-only"):
                    value.reshape(-1)[0] = 99.0
            assert not isinstance(value, list), name
    for round_trip in (copy.deepcopy, lambda o: pickle.loads(pickle.dumps(o))):
        again = round_trip(fit)
        np.testing.assert_array_equal(again.cost_function(phi), before)
        for h in again.cost_function.predictors:
            assert h.read_only
            with pytest.raises(dataclasses.FrozenInstanceError):
                h.coef_ = None
            for value in vars(h).values():
                if isinstance(value, np.ndarray):
                    assert not value.flags.writeable
    np.testing.assert_array_equal(fit.cost_function(phi), before)


def test_the_probe_clear_of_the_tree_nodes_is_refused():
    phi, fit = learned("tree")
    tree = fit.cost_function.predictors[0]
    with pytest.raises(AttributeError):
        tree.nodes_.clear()
    with pytest.raises(dataclasses.FrozenInstanceError):
        tree.nodes_ = []
    np.testing.assert_array_equal(fit.cost_function(phi), fit.cost)


def test_a_frozen_predictor_is_still_a_usable_prototype():
    grid = grid3()
    _, fit = learned("tree")
    prototype = fit.cost_function.predictors[0]
    again = quiet(
        mg.fit_maxent_learch, grid.mdp, varied_features(grid), demos3(), horizon=HORIZON,
        n_rounds=3, regressor=prototype,
    )  # fmt: skip
    np.testing.assert_array_equal(again.cost, fit.cost)
    assert prototype.read_only  # the prototype itself is untouched


# ------------------------------------------------- 9: features near 1e155
@pytest.mark.parametrize("scale", [2.0**520, 1e155])
def test_gradient_diagnostics_of_scaled_features_scale_the_standard_errors(scale):
    grid = grid3()
    cost = grid.cost({"step_length": 1.0})
    phi = varied_features(grid)
    plain = mg.gradient_diagnostics(grid.mdp, cost, phi, demos3(), horizon=HORIZON)
    big = mg.gradient_diagnostics(grid.mdp, cost, phi * scale, demos3(), horizon=HORIZON)
    exact = scale == 2.0**520
    for name in ("standard_error", "empirical_standard_error", "model_standard_error", "mean"):
        got, want = getattr(big, name), getattr(plain, name) * scale
        assert np.isfinite(got).all(), name
        if exact:
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            np.testing.assert_allclose(got, want, rtol=1e-12, err_msg=name)
    np.testing.assert_allclose(big.z, plain.z, rtol=1e-12)
    np.testing.assert_allclose(big.p_value, plain.p_value, rtol=1e-9)
    np.testing.assert_array_equal(big.significant, plain.significant)


def test_gradient_diagnostics_sampled_with_huge_features_is_finite():
    grid = grid3()
    cost = grid.cost({"step_length": 1.0})
    phi = varied_features(grid)
    kw = dict(horizon=HORIZON, n_samples=4, rng=0)
    plain = mg.gradient_diagnostics(grid.mdp, cost, phi, demos3(), **kw)
    big = mg.gradient_diagnostics(grid.mdp, cost, phi * 2.0**520, demos3(), **kw)
    np.testing.assert_array_equal(big.standard_error, plain.standard_error * 2.0**520)
    np.testing.assert_array_equal(big.z, plain.z)


def test_moment_gap_norm_of_huge_features_is_finite():
    grid = grid3()
    cost = grid.cost({"step_length": 1.0})
    vis = mg.expected_visitation(grid.mdp, cost, horizon=HORIZON)
    phi = grid.features
    plain = mg.moment_gap(phi, demos3(), vis)
    big = mg.moment_gap(phi * 1e155, demos3(), vis)
    assert np.isfinite(big.l2)
    assert big.l2 == pytest.approx(plain.l2 * 1e155, rel=1e-12)
    assert plain.l2 == float(np.linalg.norm(plain.gap))  # the plain norm, bit for bit


def test_gradient_estimate_of_huge_features_is_finite():
    grid = grid3()
    phi = varied_features(grid)
    demos = demos4()
    plain = irl.gradient_estimate(phi, demos[:2], demos[2:])
    for scale, exact in ((2.0**520, True), (1e155, False)):
        big = irl.gradient_estimate(phi * scale, demos[:2], demos[2:])
        assert np.isfinite(big.standard_error).all()
        if exact:
            np.testing.assert_array_equal(big.standard_error, plain.standard_error * scale)
        else:
            np.testing.assert_allclose(big.standard_error, plain.standard_error * scale, rtol=1e-12)
        np.testing.assert_allclose(big.z_scores, plain.z_scores, rtol=1e-12)


def test_learner_histories_of_huge_features_are_finite():
    grid = grid3()
    phi = varied_features(grid) * 1e155
    fit = quiet(mg.fit_maxent_learch, grid.mdp, phi, demos3(), horizon=HORIZON, n_rounds=2)
    assert np.isfinite(fit.history.gap_norm).all()


def test_an_overflowing_boosted_sum_names_the_round_and_the_fix():
    grid = grid3()
    with pytest.raises(ValueError, match=r"^after round 1 the learned cost overflows.*step_size"):
        quiet(mg.fit_max_margin, grid.mdp, np.eye(9) * 1e290, demos3(), horizon=HORIZON)


def test_what_worked_before_the_checks_still_works():
    """hidden as an array or a range, and trajectories from a generator, were accepted
    before the new checks; the memory message names the argument that is too large."""
    from maxent_grid.irl import empirical_visits
    from maxent_grid.irl.parametric import MLPCost

    assert MLPCost(3, hidden=np.array([8])).hidden == (8,)
    assert MLPCost(3, hidden=range(4, 6)).hidden == (4, 5)
    demos = [mg.Trajectory([0, 1, 2], [1, 1]), mg.Trajectory([0, 3], [2])]
    np.testing.assert_array_equal(
        empirical_visits(9, (d for d in demos)), empirical_visits(9, demos)
    )
    with pytest.raises(ValueError, match=r"^n_features == 1000000000000 is too large"):
        MLPCost(10**12, hidden=())


def test_a_predictors_own_error_is_not_called_an_overflow():
    """Every ValueError from the learned cost was relabelled "the learned cost overflows ...
    rescale the features"; a duck-typed regressor's own complaint now reaches the user."""

    class Picky:
        fitted = False

        def fit(self, X, y, sample_weight=None):
            self.fitted = True
            return self

        def predict(self, X):
            raise ValueError("Picky: input contains values I do not like")

    grid = grid3()
    with pytest.raises(ValueError, match=r"^Picky: input contains values I do not like$"):
        quiet(
            mg.fit_maxent_learch, grid.mdp, grid.features, demos3(), horizon=HORIZON,
            regressor=Picky(), n_rounds=2,
        )  # fmt: skip
