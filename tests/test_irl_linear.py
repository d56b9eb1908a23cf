"""Linear MaxEnt IRL: the objective, its gradient, and recovery from demonstrations.

What this file proves:

* ``maxent_loss_and_gradient`` returns the exact gradient of its loss (central finite
  differences, 1e-6 relative) on deterministic and stochastic grids, finite and stationary
  horizons, with discounting;
* for deterministic dynamics the loss is the average NLL (it equals the causal NLL and
  ``-trajectory_log_likelihood``), and for stochastic dynamics it is *not* (the documented
  difference), while ``causal_nll_and_gradient`` is the exact gradient of the causal NLL;
* at the optimum the moment gap is below the optimiser tolerance (Eq. 7.2.1);
* demonstrations sampled from a known cost are matched in visitation, better with more data;
* bad demonstrations raise errors that name the demonstration and the step.
"""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from reference import central_difference

import maxent_grid as mg
from maxent_grid.irl.parametric import LinearCost

MAP = """
#######
#S....#
#.##..#
#..ww.#
#.#w#.#
#....G#
#######
"""


def make_grid(slip: float = 0.0, connectivity: int = 4) -> mg.GridWorld:
    return mg.GridWorld.from_text(MAP, slip=slip, connectivity=connectivity)


def sample_demos(grid, weights, horizon, n, seed, **kw):
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ weights, horizon=horizon, **kw)
    return mg.sample_trajectories(grid.mdp, sol, n, rng=seed)


CASES = [
    # slip, horizon, discount
    (0.0, 10, 1.0),
    (0.2, 10, 1.0),
    (0.2, 10, 0.9),
    (0.0, None, 0.9),
    (0.2, None, 1.0),
]


@pytest.mark.parametrize(("slip", "horizon", "discount"), CASES)
def test_gradient_matches_central_differences(slip, horizon, discount):
    grid = make_grid(slip=slip)
    truth = np.array([0.5, 2.0, 0.5])
    if horizon is None and discount == 1.0:  # first exit: complete paths of its own model
        # (steps must cost more than log 4 per step, or the first-exit model diverges)
        sol = mg.soft_value_iteration(grid.mdp, grid.features @ (2 * truth), horizon=None)
        demos = mg.sample_trajectories(grid.mdp, sol, 30, rng=1, horizon=400)
        demos = [d for d in demos if grid.mdp.terminal[d.states[-1]]]
        assert len(demos) >= 20
    else:
        demos = sample_demos(grid, truth, 10 if horizon is None else horizon, 30, seed=1)
    w = np.array([0.7, 1.3, 0.9])

    def loss(theta):
        return mg.maxent_loss_and_gradient(
            grid.mdp, grid.features, demos, theta, horizon=horizon, discount=discount
        )[0]

    _, grad = mg.maxent_loss_and_gradient(
        grid.mdp, grid.features, demos, w, horizon=horizon, discount=discount
    )
    np.testing.assert_allclose(grad, central_difference(loss, w, eps=1e-5), rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("slip", [0.0, 0.2])
def test_causal_nll_gradient_matches_central_differences(slip):
    grid = make_grid(slip=slip)
    demos = sample_demos(grid, np.array([0.5, 2.0, 0.5]), 8, 20, seed=2)
    w = np.array([0.2, 1.5, 0.8])

    def loss(theta):
        return mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, theta, horizon=8)[0]

    _, grad = mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, w, horizon=8)
    np.testing.assert_allclose(grad, central_difference(loss, w, eps=1e-5), rtol=1e-6, atol=1e-8)


def test_deterministic_loss_is_the_average_negative_log_likelihood():
    grid = make_grid()
    w = np.array([0.3, 2.0, 1.0])
    demos = sample_demos(grid, w, 10, 25, seed=3)
    loss, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, w, horizon=10)
    nll, nll_grad = mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, w, horizon=10)
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ w, horizon=10)
    loglik = mg.trajectory_log_likelihood(grid.mdp, sol, demos)
    assert loss == pytest.approx(-loglik.mean(), rel=1e-12)
    assert loss == pytest.approx(nll, rel=1e-12)
    np.testing.assert_allclose(grad, nll_grad, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("text", ["S..\n...\n..G", "S.#.\n....\n#..G"])
def test_the_loss_at_costs_1e6_and_temperature_1e_6_is_within_the_rounding_of_v0(text):
    """``cost/tau`` and ``log Z`` are each ~4e12 here and cancel to a loss of a few units:
    it matches the exact negative log-likelihood (``log pi`` summed step by step) to the
    rounding of ``V_0`` divided by ``tau``, which the docstring states."""
    grid = mg.GridWorld.from_text(text)
    w = np.zeros(grid.features.shape[-1])
    w[grid.feature_names.index("step_length")] = 1e6
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ w, horizon=6, temperature=1e-6)
    demos = mg.sample_trajectories(grid.mdp, sol.policy, 8, rng=0)
    loss, _ = mg.maxent_loss_and_gradient(
        grid.mdp, grid.features, demos, w, horizon=6, temperature=1e-6
    )
    nll = -mg.trajectory_log_likelihood(grid.mdp, sol, demos).mean()
    assert 1.0 < nll < 20.0  # several shortest paths: a loss of a few nats
    v0 = np.abs(sol.values[0][[xi.states[0] for xi in demos]]).max()
    assert abs(loss - nll) <= 2 * np.spacing(v0) / 1e-6


def test_stochastic_loss_is_the_dual_not_the_causal_likelihood():
    grid = make_grid(slip=0.3)
    w = np.array([0.3, 2.0, 1.0])
    demos = sample_demos(grid, w, 10, 25, seed=4)
    loss, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, w, horizon=10)
    nll, nll_grad = mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, w, horizon=10)
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ w, horizon=10)
    policy_part = mg.trajectory_log_likelihood(grid.mdp, sol, demos, include_dynamics=False)
    assert nll == pytest.approx(-policy_part.mean(), rel=1e-12)
    assert abs(loss - nll) > 1e-3
    assert np.abs(grad - nll_grad).max() > 1e-3


@pytest.mark.parametrize("discount", [1.0, 0.5])
def test_with_a_discount_only_the_causal_nll_is_a_likelihood(discount):
    """Over every path of a deterministic 2x2 grid, exp(-causal NLL) sums to 1; exp(-L)
    does only at discount 1 (the docstrings used to claim L == NLL for any discount)."""
    grid = mg.GridWorld.from_text("S.\n..")
    w, horizon = np.array([0.0, 1.0]), 3
    paths = []
    for actions in itertools.product(range(grid.n_actions), repeat=horizon):
        states = [grid.state_of(0, 0)]
        for a in actions:
            states.append(int(grid.mdp.successors[states[-1], a, 0]))
        paths.append(mg.Trajectory(states, actions))
    args = (grid.mdp, grid.features)
    kw = dict(horizon=horizon, discount=discount)
    loss = [mg.maxent_loss_and_gradient(*args, [xi], w, **kw)[0] for xi in paths]
    nll = [mg.causal_nll_and_gradient(*args, [xi], w, **kw)[0] for xi in paths]
    assert np.exp(-np.array(nll)).sum() == pytest.approx(1.0, rel=1e-12)
    if discount == 1.0:
        np.testing.assert_allclose(loss, nll, rtol=1e-12)
    else:
        assert abs(np.exp(-np.array(loss)).sum() - 1.0) > 0.1


def test_the_two_gradients_agree_on_average_over_the_dynamics():
    # E over demonstrations sampled from the model at theta of both gradients is 0.
    grid = make_grid(slip=0.3)
    w = np.array([0.3, 2.0, 1.0])
    demos = sample_demos(grid, w, 8, 4000, seed=5)
    _, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, w, horizon=8)
    _, nll_grad = mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, w, horizon=8)
    np.testing.assert_allclose(grad, 0.0, atol=0.08)
    np.testing.assert_allclose(nll_grad, 0.0, atol=0.08)


@pytest.mark.parametrize("method", ["lbfgs", "exponentiated"])
def test_fit_matches_moments_at_the_optimum(method):
    grid = make_grid()
    demos = sample_demos(grid, np.array([0.5, 2.5, 1.0]), 12, 100, seed=6)
    fit = mg.fit_maxent_linear(
        grid.mdp, grid.features, demos, horizon=12, method=method, tol=1e-7, max_iter=5000
    )
    assert fit.converged
    _, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, fit.weights, horizon=12)
    if method == "lbfgs":
        assert np.abs(grad).max() <= 1e-6
        assert fit.history.gap_max[-1] <= 1e-6
    else:  # optimum on the positive orthant: KKT conditions
        assert (fit.weights > 0).all()
        assert np.abs(fit.weights * grad).max() <= 1e-6
        assert (grad >= -1e-6).all()
    assert fit.history.loss[-1] <= fit.history.loss[0]
    assert fit.cost.shape == (grid.n_states, grid.n_actions)


@pytest.mark.parametrize("l1", [0.0, 0.05])
def test_lbfgs_solves_once_per_recorded_evaluation(monkeypatch, l1):
    """The optimality check after L-BFGS re-solved the model at the final weights, which
    L-BFGS had just evaluated: one full solve more than the history records."""
    from maxent_grid.irl import linear

    grid = make_grid()
    demos = sample_demos(grid, np.array([0.5, 2.5, 1.0]), 12, 40, seed=6)
    calls = []
    original = linear.expected_visitation

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(linear, "expected_visitation", counting)
    fit = mg.fit_maxent_linear(
        grid.mdp, grid.features, demos, horizon=12, tol=1e-7, max_iter=5000, l1=l1
    )
    assert fit.converged
    assert len(calls) == fit.history.loss.size


def test_recovered_visitation_improves_with_more_demonstrations():
    grid = make_grid(slip=0.1)
    truth = np.array([0.2, 2.0, 1.0])
    horizon = 12
    true_visits = mg.expected_visitation(grid.mdp, grid.features @ truth, horizon=horizon).states
    errors = []
    for n in (20, 2000):
        runs = []
        for seed in range(3):
            demos = sample_demos(grid, truth, horizon, n, seed=100 + seed)
            fit = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=horizon)
            visits = mg.expected_visitation(grid.mdp, fit.cost, horizon=horizon).states
            runs.append(np.abs(visits - true_visits).sum())
        errors.append(np.mean(runs))
    assert errors[1] < 0.35 * errors[0]
    assert errors[1] < 0.2


def test_l2_regularisation_shrinks_weights_and_l1_sparsifies():
    grid = make_grid()
    demos = sample_demos(grid, np.array([0.5, 2.5, 1.0]), 12, 60, seed=7)
    free = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=12)
    ridge = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=12, l2=1.0)
    lasso = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=12, l1=0.5)
    assert np.linalg.norm(ridge.weights) < np.linalg.norm(free.weights)
    # dual view: with l1 the moment gap is bounded by l1 * tau in max norm (slack)
    _, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, lasso.weights, horizon=12)
    assert np.abs(grad).max() <= 0.5 + 1e-5


LEARNERS = {
    "loss": lambda f, c, d: mg.maxent_loss_and_gradient(*f, d, [1.0, 1.0], terminal_cost=c, **H3),
    "causal": lambda f, c, d: mg.causal_nll_and_gradient(*f, d, [1.0, 1.0], terminal_cost=c, **H3),
    "linear": lambda f, c, d: mg.fit_maxent_linear(*f, d, terminal_cost=c, max_iter=2, **H3),
    "learch": lambda f, c, d: mg.fit_maxent_learch(*f, d, terminal_cost=c, n_rounds=2, **H3),
    "margin": lambda f, c, d: mg.fit_max_margin(*f, d, terminal_cost=c, n_rounds=2, **H3),
    "kernel": lambda f, c, d: mg.fit_maxent_kernel(*f, d, terminal_cost=c, n_rounds=2, **H3),
    "parametric": lambda f, c, d: mg.fit_maxent_parametric(*f, d, max_iter=2, **H3),
}
H3 = {"horizon": 3}


@pytest.mark.parametrize("learner", list(LEARNERS))
def test_learners_leave_the_callers_arrays_writeable(learner):
    """They used to clear the writeable flag of the caller's own features and terminal
    cost: the user's next ``features[0, 0, 0] = 2`` raised "read-only"."""
    grid = mg.GridWorld.from_text("S..\n..G")
    demos = [mg.Trajectory([0, 1, 2, 5], [1, 1, 2])]
    features, terminal_cost = grid.features.copy(), np.zeros(grid.n_states)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        LEARNERS[learner]((grid.mdp, features), terminal_cost, demos)
    assert features.flags.writeable and terminal_cost.flags.writeable
    features[0, 0, 0] = 2.0


def terrain_and_direction_problem(n_demos: int = 200):
    """Mud, water, "moves right" and "moves down" features on a 6x6 map (no two collinear),
    and demonstrations sampled from weights (2, 4, -0.5, -0.3) at horizon 12."""
    grid = mg.GridWorld.from_text(
        "S..w..\n.ww...\n..mm.w\n.m..w.\n...m..\nw....G", terrain_names={"m": "mud"}
    )
    right, down = (np.zeros(grid.features.shape[:2]) for _ in range(2))
    right[:, 1] = down[:, 2] = 1.0
    phi = np.stack([grid.features[..., 1], grid.features[..., 2], right, down], axis=-1)
    sol = mg.soft_value_iteration(grid.mdp, phi @ np.array([2.0, 4.0, -0.5, -0.3]), horizon=12)
    return grid.mdp, phi, mg.sample_trajectories(grid.mdp, sol, n_demos, rng=1)


def test_exponentiated_gradient_solves_the_l1_problem_lbfgs_solves():
    """The exponentiated step and its KKT test used the gradient without the l1 term, so it
    ran to max_iter on another problem (objective 16.02 against L-BFGS's 15.67)."""
    mdp, phi, demos = terrain_and_direction_problem()
    problem = dict(horizon=12, l1=0.3, tol=1e-6)
    lbfgs = mg.fit_maxent_linear(mdp, phi, demos, **problem)
    eg = mg.fit_maxent_linear(mdp, phi, demos, method="exponentiated", max_iter=3000, **problem)
    assert eg.converged and lbfgs.converged
    positive = lbfgs.weights > 0
    assert positive.sum() >= 2  # the optimum lies where the exponentiated fit can go
    np.testing.assert_allclose(eg.weights[positive], lbfgs.weights[positive], rtol=1e-3)
    np.testing.assert_allclose(eg.weights[~positive], 0.0, atol=1e-3)
    # the subgradient condition of the l1 problem: grad + l1 == 0 for positive weights
    _, grad = mg.maxent_loss_and_gradient(mdp, phi, demos, eg.weights, horizon=12)
    np.testing.assert_allclose(grad[positive] + 0.3, 0.0, atol=1e-5)


def test_converged_means_the_documented_rule_was_met():
    """scipy's success also covers "the loss stopped decreasing" (ftol): converged=True was
    reported with max|grad| above tol, and no warning."""
    mdp, phi, demos = terrain_and_direction_problem()
    with pytest.warns(mg.ConvergenceWarning, match=r"did not reach tol=1e-14: .*loosen tol"):
        fit = mg.fit_maxent_linear(mdp, phi, demos, horizon=12, tol=1e-14)
    _, grad = mg.maxent_loss_and_gradient(mdp, phi, demos, fit.weights, horizon=12)
    assert not fit.converged and np.abs(grad).max() > 1e-14
    assert np.abs(grad).max() < 1e-6  # the fit itself is fine: tol is beyond float64


def two_problems():
    """A deterministic and a slippery grid with 10 and 30 demonstrations, and weights."""
    a, b = make_grid(), make_grid(slip=0.2)
    w = np.array([0.5, 2.0, 1.0])
    da = sample_demos(a, w, 10, 10, seed=8)
    db = sample_demos(b, w, 10, 30, seed=9)
    return a, b, da, db, np.array([0.1, 1.0, 0.4])


def test_several_problems_at_once_average_over_all_demonstrations():
    a, b, da, db, theta = two_problems()
    la, ga = mg.maxent_loss_and_gradient(a.mdp, a.features, da, theta, horizon=10)
    lb, gb = mg.maxent_loss_and_gradient(b.mdp, b.features, db, theta, horizon=10)
    both, gboth = mg.maxent_loss_and_gradient(
        [(a.mdp, a.features, da), (b.mdp, b.features, db)], weights=theta, horizon=10
    )
    assert both == pytest.approx((10 * la + 30 * lb) / 40, rel=1e-12)
    np.testing.assert_allclose(gboth, (10 * ga + 30 * gb) / 40, rtol=1e-12)
    fit = mg.fit_maxent_linear([(a.mdp, a.features, da), (b.mdp, b.features, db)], horizon=10)
    assert isinstance(fit.cost, tuple) and len(fit.cost) == 2


def test_a_grid_brings_its_own_features():
    a, b, da, db, theta = two_problems()
    explicit = mg.maxent_loss_and_gradient(a.mdp, a.features, da, theta, horizon=10)
    for short in (
        mg.maxent_loss_and_gradient(a, da, weights=theta, horizon=10),
        mg.maxent_loss_and_gradient(a, da, theta, horizon=10),  # positional, features skipped
    ):
        assert short[0] == explicit[0]
        np.testing.assert_array_equal(short[1], explicit[1])
    causal = mg.causal_nll_and_gradient(b.mdp, b.features, db, theta, horizon=10)
    causal_short = mg.causal_nll_and_gradient(b, db, theta, horizon=10)
    assert causal_short[0] == causal[0]
    np.testing.assert_array_equal(causal_short[1], causal[1])
    # features given with a grid override the grid's own
    doubled = mg.maxent_loss_and_gradient(a, 2 * a.features, da, theta / 2, horizon=10)
    assert doubled[0] == pytest.approx(explicit[0], rel=1e-12)
    pairs = mg.maxent_loss_and_gradient([(a, da), (b, db)], weights=theta, horizon=10)
    triples = mg.maxent_loss_and_gradient(
        [(a.mdp, a.features, da), (b.mdp, b.features, db)], weights=theta, horizon=10
    )
    assert pairs[0] == triples[0]
    np.testing.assert_array_equal(pairs[1], triples[1])
    fit_short = mg.fit_maxent_linear(a, da, horizon=10)
    fit_long = mg.fit_maxent_linear(a.mdp, a.features, da, horizon=10)
    np.testing.assert_array_equal(fit_short.weights, fit_long.weights)
    learch = mg.fit_maxent_learch(a, da, horizon=10, n_rounds=3)
    assert learch.cost.shape == (a.n_states, a.n_actions)
    with pytest.raises(ValueError, match="demonstrations is empty"):
        mg.fit_maxent_linear(a, [], horizon=10)
    with pytest.raises(TypeError, match="got a str as the first argument"):
        mg.fit_maxent_linear("campus", a.features, da, horizon=10)


def test_bad_demonstrations_name_the_demonstration_and_step():
    grid = make_grid()
    w = np.zeros(3)
    good = mg.Trajectory([0, 1, 2], [1, 1])
    through_wall = mg.Trajectory([0, 1, 5], [1, 2])  # state 1 is (1,2); below it is a wall
    with pytest.raises(ValueError, match="demonstration 1: step 1"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [good, through_wall], w, horizon=2)
    with pytest.raises(ValueError, match="demonstrations is empty"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [], w, horizon=2)
    with pytest.raises(ValueError, match="features has shape"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features[:5], [good], w, horizon=2)
    with pytest.raises(ValueError, match="weights must be finite"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [good], [np.nan, 0, 0], horizon=2)
    with pytest.raises(ValueError, match=r"initial_weights has shape \(1,\), expected \(3,\)"):
        mg.fit_maxent_linear(grid.mdp, grid.features, [good], horizon=2, initial_weights=[1.0])
    with pytest.raises(ValueError, match="weights too large"):  # was a silent +inf: forbidden
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [good], [1e308] * 3, horizon=2)
    with pytest.raises(ValueError, match="weights too large"):
        mg.causal_nll_and_gradient(grid.mdp, grid.features, [good], [1e308] * 3, horizon=2)
    with pytest.raises(ValueError, match="ends in non-terminal state"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [good], w, horizon=5)
    with pytest.raises(ValueError, match="fit_max_margin"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, [good], w, horizon=2, temperature=0)


def test_a_demonstration_ending_at_an_infinite_terminal_cost_is_an_error():
    """It has probability 0 under the model: the loss was inf, the gradient 0 and every
    learner reported converged=True."""
    grid = mg.GridWorld.from_text("S..\n.#.\n..G")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4)
    demos = mg.sample_trajectories(grid.mdp, sol, 5, rng=0)
    terminal_cost = np.zeros(grid.n_states)
    terminal_cost[int(demos[0].states[-1])] = np.inf
    match = "demonstration 0 ends in state .* whose terminal_cost is \\+inf"
    with pytest.raises(ValueError, match=match):
        mg.maxent_loss_and_gradient(grid, demos, [1.0, 1.0], horizon=4, terminal_cost=terminal_cost)
    for fit in (mg.fit_maxent_linear, mg.fit_maxent_learch):
        with pytest.raises(ValueError, match=match):
            fit(grid, demos, horizon=4, terminal_cost=terminal_cost)


def test_problems_on_grids_with_different_features_are_not_merged_by_column():
    water = mg.GridWorld.from_text("S.w\n..G", terrain_names={"w": "water"})
    rock = mg.GridWorld.from_text("S.r\n..G", terrain_names={"r": "rock"})
    sol = mg.soft_value_iteration(water.mdp, water.cost({"step_length": 1.0}), horizon=4)
    demos = mg.sample_trajectories(water.mdp, sol, 5, rng=0)
    with pytest.raises(ValueError, match=r"problems 0 and 1 have different features, \[.*water"):
        mg.fit_maxent_linear([(water, demos), (rock, demos)], horizon=4)
    assert mg.fit_maxent_linear([(water, demos), (water, demos)], horizon=4).converged


@pytest.mark.parametrize("temperature", [1.0, 1e-3, 1e-6])
def test_causal_nll_stays_finite_at_low_temperature(temperature):
    """-log of the stored policy was inf where a demonstrated move's probability
    underflows; the loss now equals minus the log-space policy likelihood."""
    rng = np.random.default_rng(0)
    P = rng.random((5, 3, 5))
    P /= P.sum(axis=2, keepdims=True)
    mdp = mg.TabularMDP.from_dense(P, np.eye(5)[0])
    phi = rng.random((5, 3, 2))
    theta = np.array([1.0, 2.0])
    teacher = mg.soft_value_iteration(mdp, phi @ theta, horizon=4, temperature=0.8)
    demos = mg.sample_trajectories(mdp, teacher, 10, rng=1)
    loss, grad = mg.causal_nll_and_gradient(
        mdp, phi, demos, theta, horizon=4, temperature=temperature
    )
    sol = mg.soft_value_iteration(mdp, phi @ theta, horizon=4, temperature=temperature)
    want = -np.mean(
        [mg.trajectory_log_likelihood(mdp, sol, xi, include_dynamics=False) for xi in demos]
    )
    assert np.isfinite(loss) and np.isfinite(grad).all()
    assert loss == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("slip", [0.0, 0.2])
def test_first_exit_fits_start_where_the_model_exists(slip):
    """At zero costs the first-exit partition function is infinite: from the old default
    start (zeros) the fit raised "never reach a terminal state" or stopped after 0
    iterations on a garbage gradient.  It starts from ones, and trial steps into diverging
    weights are rejected by the line search."""
    grid = mg.GridWorld.from_text("S..#....\n.w.#.ww.\n.w...w..\n..g#...G", slip=slip)
    cost = grid.cost({"step_length": 2.5, "terrain:water": 2.0, "terrain:grass": 0.5})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=None)
    demos = mg.sample_trajectories(grid.mdp, sol, 40, rng=1, horizon=60)
    demos = [xi for xi in demos if grid.mdp.terminal[xi.states[-1]]]
    fit = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=None)
    assert fit.converged and fit.n_iterations > 0
    with pytest.raises(ValueError, match="the first-exit model .* diverges at these weights"):
        mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, np.zeros(4), horizon=None)
    with pytest.raises(ValueError, match="initial_weights: the first-exit model"):
        mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=None, initial_weights=[0] * 4)


@pytest.fixture(scope="module")
def classroom_first_exit():
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ [0.5, 3.5, 1.5], horizon=None)
    demos = mg.sample_trajectories(grid.mdp, sol, 120, rng=1, horizon=400)
    return grid, [xi for xi in demos if grid.mdp.terminal[xi.states[-1]]]


def test_first_exit_lbfgs_steps_back_from_diverging_trial_steps(classroom_first_exit):
    """Its first trial step diverges; treated as +inf it ended L-BFGS-B at the start
    (weights [1, 1, 1], converged=False, advice about tol)."""
    grid, demos = classroom_first_exit
    fit = mg.fit_maxent_linear(grid, demos, horizon=None)
    assert fit.converged and fit.history.gap_max[-1] < 1e-6
    assert not np.allclose(fit.weights, 1.0)
    assert np.isfinite(fit.history.loss).all()  # the rejected trial steps are not recorded


def test_first_exit_learners_refuse_incomplete_demonstrations(classroom_first_exit):
    """A prefix scored as a complete first-exit path gave a loss of -6.56 (a negative NLL)
    and weights that ran off to 4e24."""
    grid, demos = classroom_first_exit
    prefixes = [mg.Trajectory(xi.states[:4], xi.actions[:3]) for xi in demos if len(xi) > 3]
    message = r"ends in non-terminal state \d+ after 3 steps; the first-exit form"
    with pytest.raises(ValueError, match=message):
        mg.maxent_loss_and_gradient(grid, prefixes, [0.5, 3.5, 1.5], horizon=None)
    for fit in (mg.fit_maxent_linear, mg.fit_maxent_learch, mg.fit_maxent_parametric):
        with pytest.raises(ValueError, match=message):
            fit(grid, prefixes, horizon=None)
    # a discounted model takes them: prefixes of endless paths
    mg.maxent_loss_and_gradient(grid, prefixes, [0.5, 3.5, 1.5], horizon=None, discount=0.9)


def test_first_exit_parametric_fits_start_where_the_model_exists(classroom_first_exit):
    """The default MLP started at about 0.69 per step, below log 4: its first evaluation
    diverged, and any diverging trial step crashed the fit."""
    grid, demos = classroom_first_exit
    model = LinearCost(3)
    fit = mg.fit_maxent_parametric(
        grid, demos, horizon=None, model=model, l2=0.0, initial_params=[0.5, 3.5, 1.5]
    )
    assert fit.converged
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)  # (max_iter; not the point)
        mlp = mg.fit_maxent_parametric(grid, demos, horizon=None, max_iter=30)
    assert np.isfinite(mlp.history.loss).all()


def test_learch_says_what_to_change_when_the_stationary_model_fails(classroom_first_exit):
    grid, demos = classroom_first_exit
    with pytest.raises(ValueError, match=r"after round \d+ .* Lower step_size"):
        mg.fit_maxent_learch(grid, demos, horizon=None, regressor="gradient", base_cost=3.0)
    with pytest.raises(ValueError, match=r"at the starting cost .* Raise base_cost"):
        mg.fit_maxent_learch(grid, demos, horizon=None, base_cost=0.5)


def test_first_exit_default_start_follows_the_temperature(classroom_first_exit):
    """At temperature 2 the default start of ones diverges (2 log 4 > 3 per step): the fit
    blamed initial_weights, which the caller never passed; it now starts from 2 * ones."""
    grid, demos = classroom_first_exit
    fit = mg.fit_maxent_linear(grid, demos, horizon=None, temperature=2.0)
    assert fit.converged
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        linear = mg.fit_maxent_parametric(
            grid, demos, horizon=None, temperature=2.0, model=LinearCost(3), max_iter=50
        )
    assert np.isfinite(linear.history.loss).all()


# ---------------------------------------------- the imitation MCEIRL recipe (docstring)
def _chain(p0):
    """A deterministic 3-state chain (0 left, 1 right, clamped), no terminal state."""
    P = np.zeros((3, 2, 3))
    for s in range(3):
        P[s, 0, max(s - 1, 0)] = P[s, 1, min(s + 1, 2)] = 1.0
    return P, mg.TabularMDP.from_dense(P, p0)


def _brute_force_state_counts(P, state_cost, p0, horizon, tau, phi, last: bool):
    """``E[sum_t phi(s_t)]`` by enumerating every action sequence from every start, with
    ``p(xi | s_0) ∝ exp(-sum_{t<H} c(s_t) / tau)``; ``t`` runs to ``H`` (``last``) or ``H-1``."""
    n_states, n_actions, _ = P.shape
    total = np.zeros(phi.shape[1])
    for s0 in range(n_states):
        if p0[s0] == 0:
            continue
        weights, counts = [], []
        for actions in itertools.product(range(n_actions), repeat=horizon):
            states = [s0]
            for a in actions:
                states.append(int(np.argmax(P[states[-1], a])))
            weights.append(-sum(state_cost[s] for s in states[:-1]) / tau)
            counts.append(phi[states if last else states[:-1]].sum(axis=0))
        w = np.exp(np.array(weights) - max(weights))
        total += p0[s0] * (w / w.sum()) @ np.array(counts)
    return total


def test_imitation_mceirl_recipe_matches_path_enumeration():
    """The docstring's recipe (demo counts over t <= H minus expected_visitation(...,
    initial=env_p0).states @ phi) is the gradient over s_0..s_H from env_p0, by brute
    force; and it differs from maxent_loss_and_gradient exactly by the final states'
    features and the start distribution."""
    p0 = np.array([0.5, 0.5, 0.0])
    P, mdp = _chain(p0)
    phi = np.array([[1.0, 0.0], [0.5, 1.0], [0.0, 2.0]])
    theta, horizon, tau = np.array([0.3, -0.7]), 4, 0.8
    demos = [
        mg.Trajectory([0, 1, 2, 2, 2], [1, 1, 1, 1]),
        mg.Trajectory([1, 2, 2, 1, 2], [1, 1, 0, 1]),
    ]
    demo_all = np.mean([phi[xi.states].sum(axis=0) for xi in demos], axis=0)
    model = mg.expected_visitation(mdp, phi @ theta, horizon=horizon, temperature=tau, initial=p0)
    recipe = demo_all - model.states @ phi
    brute = demo_all - _brute_force_state_counts(P, phi @ theta, p0, horizon, tau, phi, True)
    np.testing.assert_allclose(recipe, brute, rtol=1e-12, atol=1e-12)
    # this function: t < H, the model started from the demonstrations' starts
    starts = np.bincount([xi.states[0] for xi in demos], minlength=3) / len(demos)
    demo_before = np.mean([phi[xi.states[:-1]].sum(axis=0) for xi in demos], axis=0)
    ours = demo_before - _brute_force_state_counts(P, phi @ theta, starts, horizon, tau, phi, False)
    _, grad = mg.maxent_loss_and_gradient(mdp, phi, demos, theta, horizon=horizon, temperature=tau)
    np.testing.assert_allclose(grad * tau, ours, rtol=1e-12, atol=1e-12)
    assert not np.allclose(grad * tau, recipe)  # the two conventions do differ here
