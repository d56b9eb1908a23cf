"""Parametric (MLP) costs, moment-matching diagnostics and the temperature sweep.

What this file proves:

* the MLP's hand-written backpropagation and the parametric MaxEnt gradient match central
  finite differences; a linear "parametric" model reproduces ``maxent_loss_and_gradient``;
* an MLP cost learns the nonlinear disc cost to a held-out NLL near the true model's;
* ``moment_gap`` is ``tau * grad L``; moment matching is closed under linear combination
  (Eq. 7.2.2): a model matching each feature matches every combination;
* the unbiased MMD estimate is centred on 0 for equal distributions and positive otherwise;
* the sample gradient's standard error shrinks as O(1/sqrt(N)) (measured exponent);
* the temperature sweep shows the max-margin collapse at temperature 0.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from reference import central_difference

import maxent_grid as mg
from maxent_grid.irl import LinearCost, MLPCost, parametric_loss_and_gradient

OPEN = "\n".join(["S........."] + [".........."] * 8 + [".........G"])


def disc_world():
    grid = mg.GridWorld.from_text(OPEN)
    rc = grid.state_cells / 9.0
    features = np.column_stack([rc, np.ones(grid.n_states)])
    inside = ((rc - 0.5) ** 2).sum(axis=1) < 0.09
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    return grid, features, 0.5 + 4.0 * inside, goal


@pytest.mark.parametrize("positive", [True, False])
def test_mlp_backprop_matches_finite_differences(positive):
    model = MLPCost(3, hidden=(5, 4), positive=positive)
    params = model.init_params(rng=1)
    X = np.random.default_rng(2).normal(size=(7, 3))
    g = np.random.default_rng(3).normal(size=7)
    np.testing.assert_allclose(
        model.vjp(params, X, g),
        central_difference(lambda p: g @ model.value(p, X), params),
        rtol=1e-6,
        atol=1e-9,
    )


def test_parametric_gradient_matches_finite_differences():
    grid, features, true_cost, goal = disc_world()
    sol = mg.soft_value_iteration(grid.mdp, true_cost, horizon=18, terminal_cost=goal)
    demos = mg.sample_trajectories(grid.mdp, sol, 50, rng=1)
    model = MLPCost(3, hidden=(6,))
    params = model.init_params(rng=4)

    def loss(p):
        return parametric_loss_and_gradient(
            grid.mdp, features, demos, model=model, params=p, horizon=18, terminal_cost=goal
        )[0]

    _, grad = parametric_loss_and_gradient(
        grid.mdp, features, demos, model=model, params=params, horizon=18, terminal_cost=goal
    )
    np.testing.assert_allclose(grad, central_difference(loss, params), rtol=1e-6, atol=1e-8)


def test_linear_parametric_model_is_the_linear_objective():
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 3, "step_length": 1}), horizon=9)
    demos = mg.sample_trajectories(grid.mdp, sol, 30, rng=5)
    theta = np.array([0.2, 1.0, 0.7])
    a = parametric_loss_and_gradient(
        grid.mdp, grid.features, demos, model=LinearCost(3), params=theta, horizon=9
    )
    b = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, theta, horizon=9)
    assert a[0] == pytest.approx(b[0], rel=1e-12)
    np.testing.assert_allclose(a[1], b[1], rtol=1e-10, atol=1e-13)


def test_mlp_learns_the_nonlinear_cost():
    grid, features, true_cost, goal = disc_world()
    sol = mg.soft_value_iteration(grid.mdp, true_cost, horizon=18, terminal_cost=goal)
    train = mg.sample_trajectories(grid.mdp, sol, 300, rng=1)
    test = mg.sample_trajectories(grid.mdp, sol, 300, rng=2)
    with warnings.catch_warnings():  # a fixed budget of iterations; convergence not needed
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        fit = mg.fit_maxent_parametric(
            grid.mdp,
            features,
            train,
            horizon=18,
            terminal_cost=goal,
            model=MLPCost(3, hidden=(16,)),
            max_iter=300,
            tol=1e-4,
        )
    linear = mg.fit_maxent_linear(grid.mdp, features, train, horizon=18, terminal_cost=goal)

    def nll(cost):
        s = mg.soft_value_iteration(grid.mdp, cost, horizon=18, terminal_cost=goal)
        return -float(np.mean(mg.trajectory_log_likelihood(grid.mdp, s, test)))

    print(
        f"held-out NLL: true {nll(true_cost):.3f}, linear {nll(linear.cost):.3f}, "
        f"MLP {nll(fit.cost):.3f}"
    )
    assert nll(fit.cost) < nll(linear.cost) - 2.0
    assert nll(fit.cost) < nll(true_cost) + 0.5


def test_moment_gap_is_temperature_times_gradient_and_closed_under_combination():
    grid = mg.load_map("classroom")
    demos = mg.sample_trajectories(
        grid.mdp,
        mg.soft_value_iteration(grid.mdp, grid.cost({"water": 2, "step_length": 1}), horizon=10),
        80,
        rng=6,
    )
    starts = np.bincount([d.states[0] for d in demos], minlength=grid.n_states) / len(demos)
    for tau in (0.5, 2.0):
        theta = np.array([0.3, 1.0, 0.4])
        ev = mg.expected_visitation(
            grid.mdp, grid.features @ theta, horizon=10, temperature=tau, initial=starts
        )
        gap = mg.moment_gap(grid.features, demos, ev)
        _, grad = mg.maxent_loss_and_gradient(
            grid.mdp, grid.features, demos, theta, horizon=10, temperature=tau
        )
        np.testing.assert_allclose(gap.gap, tau * grad, rtol=1e-10, atol=1e-12)
    fit = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=10, tol=1e-9)
    ev = mg.expected_visitation(grid.mdp, fit.cost, horizon=10, initial=starts)
    lam = np.array([2.0, -3.0, 0.5])  # any linear combination of the features (Eq. 7.2.2)
    combo = grid.features @ lam
    combined = mg.moment_gap(combo[..., None], demos, ev).gap[0]
    assert abs(combined) < 1e-7
    assert mg.moment_gap(grid.features, demos, ev).max_abs < 1e-8


def test_mmd_is_unbiased_and_detects_a_difference():
    rng = np.random.default_rng(7)
    same = [
        mg.mmd_rbf(rng.normal(size=(50, 2)), rng.normal(size=(50, 2)), bandwidth=1.0)
        for _ in range(200)
    ]
    assert abs(np.mean(same)) < 3 * np.std(same) / np.sqrt(len(same))
    assert min(same) < 0  # an unbiased estimate is not clipped at 0
    shifted = mg.mmd_rbf(rng.normal(size=(50, 2)), rng.normal(size=(50, 2)) + 1.0, bandwidth=1.0)
    assert shifted > 10 * np.std(same)
    with pytest.raises(ValueError, match="at least 2 rows"):
        mg.mmd_rbf([[0.0]], [[1.0], [2.0]])


def test_mmd_by_explicit_loops_with_the_median_of_distinct_pairs():
    """Reference: the U-statistic and the median heuristic written out pair by pair.

    Feature counts of discrete paths are large and often equal; the old squared-distance
    expansion left rounding residues of ~1e-6 on equal points, which entered the median as
    "positive" distances and moved the default bandwidth by about 1%.
    """
    rng = np.random.default_rng(3)
    X = 123.456 + 0.1 * rng.integers(0, 4, size=(12, 3))  # many exact duplicates
    Y = 123.506 + 0.1 * rng.integers(0, 4, size=(9, 3))
    pooled = np.vstack([X, Y])
    pair = [
        float(np.sqrt(((pooled[i] - pooled[j]) ** 2).sum()))
        for i in range(len(pooled))
        for j in range(i + 1, len(pooled))
    ]
    h = float(np.median([d for d in pair if d > 0]))

    def k(a, b):
        return np.exp(-((a - b) ** 2).sum() / (2 * h * h))

    xx = np.mean([k(a, b) for i, a in enumerate(X) for j, b in enumerate(X) if i != j])
    yy = np.mean([k(a, b) for i, a in enumerate(Y) for j, b in enumerate(Y) if i != j])
    xy = np.mean([k(a, b) for a in X for b in Y])
    expected = xx + yy - 2 * xy
    assert mg.mmd_rbf(X, Y) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert mg.mmd_rbf(X, Y, bandwidth=h) == pytest.approx(expected, rel=1e-12, abs=1e-15)
    assert mg.mmd_rbf(np.ones((3, 2)), np.ones((4, 2))) == 0.0  # all equal: h = 1, MMD 0


def test_sample_gradient_standard_error_shrinks_as_inverse_sqrt_n():
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 0.5, "step_length": 1}), horizon=14)
    sizes = np.array([50, 200, 800, 3200])
    errors = []
    for n in sizes:
        demos = mg.sample_trajectories(grid.mdp, sol, int(n), rng=int(n))
        model = mg.sample_trajectories(grid.mdp, sol, int(n), rng=int(n) + 1)
        estimate = mg.gradient_estimate(grid.features, demos, model)
        assert np.all(np.abs(estimate.mean) < 5 * estimate.standard_error + 1e-12)
        errors.append(estimate.standard_error[1])  # the water feature
    slope = np.polyfit(np.log(sizes), np.log(errors), 1)[0]
    print(f"standard error ~ N^{slope:.3f}")
    assert -0.6 < slope < -0.4


def test_temperature_sweep_shows_the_collapse():
    grid = mg.load_map("classroom")
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    teacher = mg.soft_value_iteration(
        grid.mdp,
        grid.cost({"water": 2, "step_length": 1}),
        horizon=14,
        temperature=2.0,
        terminal_cost=goal,
    )
    train = mg.sample_trajectories(grid.mdp, teacher, 60, rng=8)
    test = mg.sample_trajectories(grid.mdp, teacher, 1000, rng=9)
    sweep = mg.temperature_sweep(
        grid.mdp,
        grid.features,
        train,
        [2.0, 1.0, 0.25, 0.0],
        horizon=14,
        held_out=test,
        terminal_cost=goal,
    )
    print(
        "visitation error by temperature:",
        dict(zip(sweep.temperatures, sweep.visitation_error, strict=True)),
    )
    assert np.isinf(sweep.held_out_nll[-1]) and np.isfinite(sweep.held_out_nll[:-1]).all()
    assert sweep.visitation_error[-1] > sweep.visitation_error[:-1].max() + 1.0
    assert sweep.visitation_error[0] < 1.0


# ------------------------------------------------------ review probe (session 7)
def _tiny_problem():
    grid = mg.GridWorld.from_text("S..\n.#.\n..G")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4)
    return grid, mg.sample_trajectories(grid.mdp, sol, 5, rng=0)


def test_parametric_model_and_parameters_are_checked_against_the_features():
    """These used to fail inside numpy (a matmul core-dimension error, "cannot reshape
    array of size 3") or as "cost contains NaN", naming none of the arguments."""
    from maxent_grid.irl.parametric import LinearCost, MLPCost, parametric_loss_and_gradient

    grid, demos = _tiny_problem()
    with pytest.raises(ValueError, match="model has n_features == 5, but the features have 2"):
        mg.fit_maxent_parametric(grid, demos, horizon=4, model=MLPCost(5))
    with pytest.raises(ValueError, match=r"initial_params has shape \(3,\), expected \(65,\)"):
        mg.fit_maxent_parametric(grid, demos, horizon=4, initial_params=np.zeros(3))
    model = LinearCost(2)
    with pytest.raises(ValueError, match=r"params has shape \(3,\), expected \(2,\)"):
        parametric_loss_and_gradient(grid, demos, horizon=4, model=model, params=np.zeros(3))
    with pytest.raises(ValueError, match="params contains NaN or inf"):
        parametric_loss_and_gradient(grid, demos, horizon=4, model=model, params=[np.nan, 0.0])
    with pytest.raises(ValueError, match="learning_rate == nan, must be finite"):
        mg.fit_maxent_parametric(grid, demos, horizon=4, learning_rate=np.nan)  # L-BFGS too
    loss, _ = parametric_loss_and_gradient(grid, demos, horizon=4, model=model, params=[1, 0.5])
    assert loss == pytest.approx(mg.maxent_loss_and_gradient(grid, demos, [1, 0.5], horizon=4)[0])


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        (dict(n_features=0), ValueError, "n_features == 0, must be >= 1"),
        (dict(n_features=2, hidden=(0,)), ValueError, r"hidden == \(0,\): every layer width"),
        (dict(n_features=2, hidden=4), TypeError, "hidden must be a tuple of layer widths"),
        (dict(n_features=2, init_scale=np.nan), ValueError, "init_scale == nan, must be finite"),
        (dict(n_features=2, positive="yes"), TypeError, "positive must be True or False"),
    ],
)
def test_mlp_cost_arguments_are_checked(options, error, match):
    from maxent_grid.irl.parametric import MLPCost

    with pytest.raises(error, match=match):
        MLPCost(**options)


def test_linear_fit_checks_step_size_with_either_method():
    grid, demos = _tiny_problem()
    with pytest.raises(ValueError, match="step_size == nan, must be finite"):
        mg.fit_maxent_linear(grid, demos, horizon=4, step_size=np.nan)


def test_mmd_rejects_non_finite_samples():
    with pytest.raises(ValueError, match="X contains NaN or inf"):
        mg.mmd_rbf(np.full((5, 2), np.nan), np.zeros((5, 2)))


def test_moment_gap_takes_the_visitations_discount():
    """With the default discount=1 the demonstrations' side ignored a discounted model
    (off by 0.27 from tau * grad); now it follows the visitation, and a contradicting
    discount is an error."""
    grid = mg.GridWorld.from_text("S..\n.#.\n..G", slip=0.1)
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=0.7, discount=0.9)
    demos = mg.sample_trajectories(grid.mdp, sol, 20, rng=0)
    starts = np.bincount([int(xi.states[0]) for xi in demos], minlength=grid.n_states)
    ev = mg.expected_visitation(
        grid.mdp, cost, horizon=4, temperature=0.7, discount=0.9, initial=starts / len(demos)
    )
    _, grad = mg.maxent_loss_and_gradient(
        grid, demos, [0.0, 1.0], horizon=4, temperature=0.7, discount=0.9
    )
    np.testing.assert_allclose(mg.moment_gap(grid.features, demos, ev).gap, 0.7 * grad, atol=1e-12)
    with pytest.raises(ValueError, match="visitation was computed with discount 0.9"):
        mg.moment_gap(grid.features, demos, ev, discount=1.0)


def test_temperature_sweep_compares_from_the_held_out_starts_and_checks_its_input():
    """The visitation error ran the model from mdp.initial rather than from where the
    held-out paths start: a correct fit scored 1.62 instead of about 0.08 when the two
    differ.  A held-out path with state 99 raised an IndexError; a scalar temperature a
    bare 'float is not iterable'."""
    grid = mg.GridWorld.from_text("S..\n...\n..G")
    everywhere = np.where(grid.mdp.terminal, 0.0, 1.0)
    mdp = mg.TabularMDP(
        grid.mdp.successors, grid.mdp.probabilities, everywhere / everywhere.sum(),
        grid.mdp.terminal,
    )  # fmt: skip
    goal = np.where(mdp.terminal, 0.0, np.inf)
    cost = grid.cost({"step_length": 1.0})
    teacher = mg.soft_value_iteration(mdp, cost, horizon=6, terminal_cost=goal)
    from_start = np.eye(grid.n_states)[0]
    train = mg.sample_trajectories(mdp, teacher, 200, rng=1, initial=from_start)
    test = mg.sample_trajectories(mdp, teacher, 2000, rng=2, initial=from_start)
    sweep = mg.temperature_sweep(
        mdp, grid.features, train, [1.0], horizon=6, held_out=test, terminal_cost=goal
    )
    assert sweep.visitation_error[0] < 0.2
    with pytest.raises(ValueError, match="held_out 0"):
        mg.temperature_sweep(
            mdp, grid.features, train, [1.0], horizon=6,
            held_out=[mg.Trajectory([0, 99], [1])], terminal_cost=goal,
        )  # fmt: skip
    with pytest.raises(TypeError, match="temperatures must be a sequence"):
        mg.temperature_sweep(
            mdp, grid.features, train, 1.0, horizon=6, held_out=test, terminal_cost=goal
        )
    with pytest.raises(TypeError, match="horizon must be an integer >= 1, got None"):
        mg.temperature_sweep(  # a finite-horizon comparison (None was half accepted)
            mdp, grid.features, train, [1.0], horizon=None, held_out=test, terminal_cost=goal
        )


def test_gradient_estimate_pairs_must_share_their_start_and_mmd_bandwidth_its_square():
    grid, demos = _tiny_problem()
    elsewhere = [mg.Trajectory([1, 2], [2])] * len(demos)
    with pytest.raises(ValueError, match="sample 0 starts in state 1, demonstration 0 in 0"):
        mg.gradient_estimate(grid.features, demos, elsewhere)
    with pytest.raises(ValueError, match="bandwidth == 1e-300 is too small"):
        mg.mmd_rbf(np.zeros((3, 2)), np.ones((3, 2)), bandwidth=1e-300)
