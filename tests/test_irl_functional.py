"""Functional-gradient learners: MaxEnt-LEARCH, kernel descent and max-margin planning.

What this file proves:

* the built-in regression tree finds the best weighted split (checked by brute force) and
  any object with ``fit``/``predict`` plugs in;
* LEARCH with the raw linear gradient as weak learner *is* gradient descent on the MaxEnt
  loss (weights equal a hand-rolled descent using ``maxent_loss_and_gradient``);
* LEARCH with trees learns a nonlinear cost that no linear cost of the features can
  represent, reaching a clearly lower held-out NLL than the best linear fit;
* the exponentiated update keeps costs positive; sampling is reproducible for a seed;
* the temperature -> 0 limit (max-margin planning) collapses on noisy demonstrations while
  MaxEnt stays well fitted, by a stated margin in visitation error.
"""

from __future__ import annotations

import numpy as np
import pytest

import maxent_grid as mg
from maxent_grid.irl import LinearLeastSquares, RegressionTree


# ------------------------------------------------------------------ regressors
def brute_force_best_split(X, y, w):
    best = (np.inf, None, None)
    for j in range(X.shape[1]):
        for threshold in np.unique(X[:, j])[:-1]:
            left = X[:, j] <= threshold
            sse = 0.0
            for part in (left, ~left):
                mean = np.average(y[part], weights=w[part])
                sse += float(w[part] @ (y[part] - mean) ** 2)
            if sse < best[0] - 1e-12:
                best = (sse, j, threshold)
    return best


@pytest.mark.parametrize("seed", range(5))
def test_tree_stump_finds_the_best_weighted_split(seed):
    rng = np.random.default_rng(seed)
    X = rng.integers(0, 5, size=(40, 3)).astype(float)
    y = rng.normal(size=40)
    w = rng.uniform(0.1, 2.0, size=40)
    tree = RegressionTree(max_depth=1).fit(X, y, w)
    sse, j, threshold = brute_force_best_split(X, y, w)
    prediction = tree.predict(X)
    assert float(w @ (y - prediction) ** 2) == pytest.approx(sse, rel=1e-10)
    kind, feature, cut, _, _ = tree.nodes_[0]
    assert kind == "split" and feature == j and threshold < cut <= threshold + 1


def test_least_squares_is_weighted():
    X = np.array([[1.0], [1.0]])
    model = LinearLeastSquares(ridge=0.0).fit(X, [0.0, 3.0], [2.0, 1.0])
    assert model.coef_[0] == pytest.approx(1.0)


def test_regressor_errors():
    with pytest.raises(ValueError, match="not fitted"):
        RegressionTree().predict([[0.0]])
    with pytest.raises(ValueError, match="sample_weight must be finite and >= 0"):
        RegressionTree().fit([[0.0], [1.0]], [0.0, 1.0], [-1.0, 1.0])


# ------------------------------------------------------------------ problems
OPEN = "\n".join(["S........."] + [".........."] * 8 + [".........G"])


def disc_world():
    """A 10x10 open grid whose features are the cell coordinates (and a constant)."""
    grid = mg.GridWorld.from_text(OPEN)
    rc = grid.state_cells / 9.0
    features = np.column_stack([rc, np.ones(grid.n_states)])
    inside = ((rc - 0.5) ** 2).sum(axis=1) < 0.09
    true_cost = 0.5 + 4.0 * inside  # expensive disc in the middle: not linear in (row, col)
    return grid, features, true_cost


def reach_goal(grid):
    return np.where(grid.mdp.terminal, 0.0, np.inf)


def test_gradient_learner_is_gradient_descent_on_the_linear_loss():
    grid = mg.load_map("classroom")
    horizon = 10
    sol = mg.soft_value_iteration(
        grid.mdp, grid.cost({"water": 3, "step_length": 1}), horizon=horizon
    )
    demos = mg.sample_trajectories(grid.mdp, sol, 40, rng=0)
    fit = mg.fit_maxent_learch(
        grid.mdp,
        grid.features,
        demos,
        horizon=horizon,
        regressor="gradient",
        n_rounds=5,
        step_size=0.3,
        base_cost=0.0,
        tol=0.0,
    )
    theta = np.zeros(3)
    for _ in range(5):
        _, grad = mg.maxent_loss_and_gradient(
            grid.mdp, grid.features, demos, theta, horizon=horizon
        )
        theta = theta - 0.3 * grad  # temperature 1: -tau * grad is the moment gap
    np.testing.assert_allclose(fit.weights, theta, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(fit.cost, grid.features @ theta, atol=1e-12)


def held_out_nll(grid, cost, demos, horizon):
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, terminal_cost=reach_goal(grid))
    return -float(np.mean(mg.trajectory_log_likelihood(grid.mdp, sol, demos)))


def test_learch_trees_beat_the_best_linear_fit_on_a_nonlinear_cost():
    grid, features, true_cost = disc_world()
    horizon = 18
    goal = reach_goal(grid)
    sol = mg.soft_value_iteration(grid.mdp, true_cost, horizon=horizon, terminal_cost=goal)
    train = mg.sample_trajectories(grid.mdp, sol, 300, rng=1)
    test = mg.sample_trajectories(grid.mdp, sol, 300, rng=2)
    linear = mg.fit_maxent_linear(grid.mdp, features, train, horizon=horizon, terminal_cost=goal)
    learch = mg.fit_maxent_learch(
        grid.mdp,
        features,
        train,
        horizon=horizon,
        terminal_cost=goal,
        regressor=RegressionTree(max_depth=4),
        n_rounds=60,
        step_size=("sqrt", 2.0),
    )
    nll_true = held_out_nll(grid, true_cost, test, horizon)
    nll_linear = held_out_nll(grid, linear.cost, test, horizon)
    nll_learch = held_out_nll(grid, learch.cost, test, horizon)
    print(f"held-out NLL: true {nll_true:.3f}, linear {nll_linear:.3f}, LEARCH {nll_learch:.3f}")
    assert nll_learch < nll_linear - 2.0  # measured: true 6.49, linear 10.81, LEARCH 7.03
    assert nll_learch < nll_true + 1.0
    assert learch.history.loss[-1] < learch.history.loss[0]


def test_exponentiated_update_keeps_costs_positive():
    grid, features, true_cost = disc_world()
    goal = reach_goal(grid)
    sol = mg.soft_value_iteration(grid.mdp, true_cost, horizon=18, terminal_cost=goal)
    demos = mg.sample_trajectories(grid.mdp, sol, 100, rng=3)
    fit = mg.fit_maxent_learch(
        grid.mdp,
        features,
        demos,
        horizon=18,
        terminal_cost=goal,
        update="exponentiated",
        n_rounds=30,
        step_size=("sqrt", 1.0),
    )
    assert (fit.cost > 0).all()
    assert fit.history.loss[-1] < fit.history.loss[0]


def test_sampled_rounds_are_reproducible_and_need_an_rng():
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1}), horizon=8)
    demos = mg.sample_trajectories(grid.mdp, sol, 20, rng=0)
    kw = dict(horizon=8, n_rounds=5, samples=3)
    a = mg.fit_maxent_learch(grid.mdp, grid.features, demos, rng=7, **kw)
    b = mg.fit_maxent_learch(grid.mdp, grid.features, demos, rng=7, **kw)
    np.testing.assert_array_equal(a.cost, b.cost)
    with pytest.raises(TypeError, match="rng is required"):
        mg.fit_maxent_learch(grid.mdp, grid.features, demos, **kw)


def test_kernel_descent_reduces_the_moment_gap():
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 3, "step_length": 1}), horizon=10)
    demos = mg.sample_trajectories(grid.mdp, sol, 100, rng=4)
    fit = mg.fit_maxent_kernel(
        grid.mdp, grid.features, demos, horizon=10, bandwidth=0.7, n_rounds=40
    )
    assert fit.history.gap_max[-1] < 0.25 * fit.history.gap_max[0]
    assert fit.history.loss[-1] < fit.history.loss[0]


def test_bad_learner_options():
    grid = mg.load_map("classroom")
    demo = mg.Trajectory([0, 1], [1])
    with pytest.raises(TypeError, match="fit\\(X, y, sample_weight\\) and predict"):
        mg.fit_maxent_learch(grid.mdp, grid.features, [demo], horizon=1, regressor=object())
    with pytest.raises(ValueError, match="update =="):
        mg.fit_maxent_learch(grid.mdp, grid.features, [demo], horizon=1, update="sideways")
    with pytest.raises(ValueError, match="temperature 0"):
        mg.fit_max_margin(grid.mdp, grid.features, [demo], horizon=1, temperature=1.0)


# ------------------------------------------------------------- the collapse experiment
def test_max_margin_collapses_on_noisy_demonstrations_while_maxent_fits():
    grid = mg.load_map("classroom")
    horizon = 14
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)  # demos must reach the goal
    true_cost = grid.cost({"water": 2.0, "step_length": 1.0})
    noisy = mg.soft_value_iteration(
        grid.mdp, true_cost, horizon=horizon, temperature=2.0, terminal_cost=terminal_cost
    )  # sub-optimal teachers
    train = mg.sample_trajectories(grid.mdp, noisy, 60, rng=5)
    test = mg.sample_trajectories(grid.mdp, noisy, 2000, rng=6)
    empirical = np.zeros(grid.n_states)
    for xi in test:
        np.add.at(empirical, xi.states, 1.0 / len(test))

    maxent = mg.fit_maxent_linear(
        grid.mdp, grid.features, train, horizon=horizon, terminal_cost=terminal_cost
    )
    margin = mg.fit_max_margin(
        grid.mdp,
        grid.features,
        train,
        horizon=horizon,
        terminal_cost=terminal_cost,
        n_rounds=60,
    )
    visits_maxent = mg.expected_visitation(
        grid.mdp, maxent.cost, horizon=horizon, terminal_cost=terminal_cost
    ).states
    visits_margin = mg.expected_visitation(
        grid.mdp, margin.cost, horizon=horizon, temperature=0.0, terminal_cost=terminal_cost
    ).states
    error_maxent = np.abs(visits_maxent - empirical).sum()
    error_margin = np.abs(visits_margin - empirical).sum()
    print(f"visitation L1 error: MaxEnt {error_maxent:.3f}, max-margin {error_margin:.3f}")
    print(f"weights: MaxEnt {maxent.weights}, max-margin {margin.weights}")
    assert error_margin > error_maxent + 1.0
    # the collapse: max-margin's learned cost stays nearly flat (water is not learned to
    # be expensive), where MaxEnt's separates water from floor
    live = ~grid.mdp.terminal
    spread_margin = np.ptp(margin.cost[live])
    spread_maxent = np.ptp(maxent.cost[live])
    assert spread_margin < 0.2 * spread_maxent


# ------------------------------------------------------ review probe (session 7)
PROBE_MAP = "S..ww...\n.#..w.#.\n.#....#.\n..rr...G"
PROBE_NAMES = {"w": "water", "r": "rock"}


@pytest.fixture(scope="module")
def first_exit_demos():
    grid = mg.GridWorld.from_text(PROBE_MAP, terrain_names=PROBE_NAMES)
    cost = grid.cost({"water": 1.0, "rock": 0.5, "step_length": 3.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=None)
    return grid, mg.sample_trajectories(grid.mdp, sol, 60, rng=0, horizon=200)


def test_a_first_exit_model_that_does_not_converge_is_an_error(first_exit_demos):
    """A constant cost of 1 < log 4 per step makes the first-exit soft values diverge; the
    kernel fit used to step on that occupancy (loss 773 -> 157065) with only a warning."""
    grid, demos = first_exit_demos
    with pytest.raises(ValueError, match=r"first-exit .* did not converge .* Raise base_cost"):
        mg.fit_maxent_kernel(grid, demos, horizon=None, n_rounds=3)
    fit = mg.fit_maxent_kernel(grid, demos, horizon=None, n_rounds=4, base_cost=3.0)
    assert np.all(np.diff(fit.history.loss) < 0)


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        (dict(step_size=lambda t: -1.0), ValueError, r"step_size\(0\) == -1\.0: every step"),
        (dict(step_size=lambda t: np.nan), ValueError, r"step_size\(0\) == nan: every step"),
        (dict(step_size=lambda t: "big"), TypeError, r"step_size\(0\) must return a real"),
        (dict(l2=10.0), ValueError, r"l2 == 10\.0 with step 1\.0 at round 0: step \* l2"),
    ],
)
def test_learch_checks_every_step(first_exit_demos, options, error, match):
    """A callable step of -1 and an l2 of 10 (shrink factor -9) were accepted and made the
    loss climb."""
    grid, demos = first_exit_demos
    with pytest.raises(error, match=match):
        mg.fit_maxent_learch(grid, demos, horizon=None, n_rounds=3, base_cost=3.0, **options)


@pytest.mark.parametrize("bandwidth", [-1.0, 0.0, np.nan])
def test_kernel_bandwidth_is_checked_even_when_round_0_converges(bandwidth):
    grid = mg.GridWorld.from_text("S..\n.#.\n..G")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4)
    demos = mg.sample_trajectories(grid.mdp, sol, 5, rng=0)
    with pytest.raises(ValueError, match="bandwidth == "):
        mg.fit_maxent_kernel(grid, demos, horizon=4, bandwidth=bandwidth, tol=1e9)


def test_max_margin_stops_at_a_zero_subgradient():
    """The default tolerance was 0, so rounding (a gap of 1.8e-15) kept the loop running
    for every round and reported converged=False at the optimum."""
    grid = mg.GridWorld.from_text(PROBE_MAP, terrain_names=PROBE_NAMES)
    cost = grid.cost({"water": 4.0, "rock": 2.0, "step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=14)
    demos = mg.sample_trajectories(grid.mdp, sol, 30, rng=1)
    fit = mg.fit_max_margin(grid, demos, horizon=14, n_rounds=60)
    assert fit.converged and fit.n_rounds < 60
    assert fit.history.gap_max[-1] <= mg.irl.functional.MAX_MARGIN_TOL


def test_sampled_stationary_models_keep_their_discounted_mass():
    """LEARCH's samples= cut stationary paths at 4 * n_states steps: at discount 0.99 on a
    21-state map that dropped 43% of the discounted visits (mass 57 against 100)."""
    from maxent_grid.irl import functional
    from maxent_grid.irl.linear import _as_problems

    grid = mg.GridWorld.from_text(mg.load_map("classroom").text.replace("G", "."))
    phi, gamma = grid.features[:, 0, :], 0.99
    cost = phi @ np.array([0.5, 3.5, 1.5])
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=None, discount=gamma)
    demos = mg.sample_trajectories(grid.mdp, sol, 20, rng=0, horizon=50)
    prep = functional._prepare(_as_problems(grid.mdp, phi, demos, None, None)[0], gamma)
    args = (prep, cost, 1.0, gamma, None, 0.0)
    exact, _ = functional._model_counts_unchecked(*args, None, None)
    sampled, _ = functional._model_counts_unchecked(*args, 20, np.random.default_rng(0))
    assert exact.sum() == pytest.approx(1 / (1 - gamma), rel=1e-6)
    assert sampled.sum() == pytest.approx(exact.sum(), rel=1e-5)


@pytest.mark.parametrize("seed", range(20))
def test_unique_rows_is_numpys_unique_over_rows(seed):
    """_prepare and parametric._rows group the feature rows with a lexsort (9 s to 0.6 s
    on the 6.4 million rows of a 1000 x 1000 8-connected grid); the rows, their order
    and the inverse are np.unique's, duplicates and extreme magnitudes included."""
    from maxent_grid.irl._checks import unique_rows

    rng = np.random.default_rng(seed)
    n, d = int(rng.integers(1, 400)), int(rng.integers(1, 6))
    scale = [1.0, 0.5, 1e-300, 1e300][seed % 4]
    flat = rng.integers(-3, 3, (n, d)).astype(float) * scale
    rows, inverse = unique_rows(flat)
    expected_rows, expected_inverse = np.unique(flat, axis=0, return_inverse=True)
    np.testing.assert_array_equal(rows, expected_rows)
    np.testing.assert_array_equal(inverse, expected_inverse.ravel())
    np.testing.assert_array_equal(rows[inverse], flat)


def test_sampled_learch_beyond_the_solution_budget_draws_the_same_paths(monkeypatch):
    """A sampled round kept the (H, S, A) solution to sample from (27 GiB at 512 x 512,
    H = 1024: refused); beyond SAMPLE_SOLUTION_BUDGET it samples from checkpointed policies
    (sample_from_cost) and takes V_0 from a one-step-at-a-time pass: the same fit, bit for
    bit."""
    from maxent_grid.irl import functional

    grid = mg.GridWorld.from_text("S...\n.ww.\n...G", slip=0.1, terrain_names={"w": "water"})
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 3.0, "step_length": 1.0}),
                                  horizon=8)  # fmt: skip
    demos = mg.sample_trajectories(grid.mdp, sol, 12, rng=2)
    kwargs = dict(horizon=8, n_rounds=3, samples=5, rng=7, base_cost=1.0)
    kept = mg.fit_maxent_learch(grid, demos, **kwargs)
    monkeypatch.setattr(functional, "SAMPLE_SOLUTION_BUDGET", 0)
    calls = []
    original = functional.sample_from_cost
    monkeypatch.setattr(
        functional, "sample_from_cost", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    checkpointed = mg.fit_maxent_learch(grid, demos, **kwargs)
    assert len(calls) == 3
    np.testing.assert_array_equal(checkpointed.cost, kept.cost)
    np.testing.assert_array_equal(checkpointed.history.loss, kept.history.loss)
    # and on the compiled backups ("auto" above a lowered work threshold): the same paths,
    # and a loss equal to rounding
    from maxent_grid import _kernels, dp

    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", 1)
    ran = []
    real = _kernels.backward_values
    monkeypatch.setattr(_kernels, "backward_values", lambda *a: ran.append(1) or real(*a))
    compiled = mg.fit_maxent_learch(grid, demos, **kwargs)
    assert len(ran) == 3  # V_0 of each round
    np.testing.assert_allclose(compiled.cost, kept.cost, rtol=1e-12)
    np.testing.assert_allclose(compiled.history.loss, kept.history.loss, rtol=1e-12)
