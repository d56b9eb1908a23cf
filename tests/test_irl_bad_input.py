"""The learners' boundary: what they refuse, and consistency where input is degenerate.

What this file proves:

* a demonstration the model gives probability 0 (a step whose soft Q-value is ``+inf``) is a
  ``ValueError`` naming the demonstration, the step, the state and the action, the same from
  ``maxent_loss_and_gradient``, ``causal_nll_and_gradient`` and the fits; which steps those
  are agrees with an independent plain-loop soft value iteration (``tests/reference.py``) on
  random stochastic MDPs with ``+inf`` terminal costs, in all three forms;
* in the stationary forms the terminal cost counts only at terminal states, as in the model:
  the loss equals ``cost(xi)/tau + log Z`` computed from the reference values, and its
  gradient matches central finite differences;
* max-margin with ``update="exponentiated"`` has no linear ``weights``;
* a learned ``cost_function`` validates the features it is applied to and returns
  ``features.shape[:-1]``;
* boolean weights, a non-callable callback, zero-width or huge features, a mis-shaped MLP
  input, a str as ``mdp`` of ``temperature_sweep`` and an incomplete held-out path are
  refused with messages naming the argument; ``temperature_sweep`` takes a GridWorld;
  ``moment_gap`` takes a single Trajectory; ``mmd_rbf`` of huge finite samples is the
  (scale-invariant) value of the rescaled samples;
* ``history`` has one entry per objective evaluation (``n_iterations + 1`` for the methods
  that evaluate once per iteration).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from reference import Problem as ReferenceProblem
from reference import central_difference, soft_backward, stationary_soft_values, sure_exit_states

import maxent_grid as mg
from maxent_grid.irl import LinearCost, MLPCost, parametric_loss_and_gradient


# ------------------------------------------------------------------ helpers
def risky_world():
    """State 1: action 0 lands in the forbidden state 0 (``c_T = +inf``) or the goal 2 with
    probability 1/2 each, action 1 reaches the goal for sure."""
    P = np.zeros((3, 2, 3))
    P[1, 0, 0] = P[1, 0, 2] = 0.5
    P[1, 1, 2] = 1.0
    P[0, :, 0] = P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[0.0, 1.0, 0.0])
    return mdp, np.eye(3)[:, :2].copy(), np.array([np.inf, 0.0, 0.0])


def doomed_start_world():
    """Every action from state 0 risks the forbidden state 2."""
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = P[0, :, 2] = 0.5
    P[1, :, 1] = P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, [1.0, 0.0, 0.0])
    return mdp, np.ones((3, 2, 1)), np.array([0.0, 0.0, np.inf])


def small_grid():
    grid = mg.GridWorld.from_text("S..\n.w.\n..G", terrain_names={"w": "water"})
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"water": 2, "step_length": 1}), horizon=4)
    return grid, mg.sample_trajectories(grid.mdp, sol, 10, rng=0)


# ----------------------------------------------- bug 1: demonstrations of probability 0
RISKY = r"demonstration 0 takes action 0 in state 1 at step 0, which the model gives probability 0"
DOOMED = (
    r"demonstration 0 takes action 0 in state 0 at step 0, which the model gives probability "
    r"0: no path from state 0 at step 0 is feasible"
)


@pytest.mark.parametrize(
    ("world", "weights", "pattern"),
    [(risky_world, [0.3, 0.7], RISKY), (doomed_start_world, [1.0], DOOMED)],
)
def test_a_demonstration_of_probability_zero_is_the_same_error_everywhere(world, weights, pattern):
    """causal_nll returned (inf, a finite gradient); maxent_loss returned a finite dual for
    the lucky risky action and blamed "the initial distribution" for the doomed start."""
    mdp, phi, c_term = world()
    first = 1 if world is risky_world else 0
    demo = [mg.Trajectory([first, 2 if first else 1], [0])]
    kw = dict(horizon=1, terminal_cost=c_term)
    calls = [
        lambda: mg.maxent_loss_and_gradient(mdp, phi, demo, weights, **kw),
        lambda: mg.causal_nll_and_gradient(mdp, phi, demo, weights, **kw),
        lambda: mg.fit_maxent_linear(mdp, phi, demo, **kw),
        lambda: parametric_loss_and_gradient(
            mdp, phi, demo, model=LinearCost(len(weights)), params=weights, **kw
        ),
        lambda: mg.fit_maxent_learch(mdp, phi, demo, n_rounds=2, **kw),
        lambda: mg.fit_max_margin(mdp, phi, demo, n_rounds=2, **kw),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=pattern):
            call()


def test_the_message_names_the_demonstration_and_the_step():
    """Demonstration 2 takes the risky action 0 in state 5 at step 3 (one of two successors
    is the forbidden state 7); demonstrations 0 and 1 are safe."""
    from maxent_grid.irl._checks import MSG_DEMO_PROBABILITY_ZERO

    n = 8
    P = np.zeros((n, 2, n))
    for s in range(7):
        P[s, 1, min(s + 1, 6)] = 1.0  # action 1: one step right, safely
        P[s, 0, min(s + 1, 6)] = 0.5 if s == 5 else 1.0
    P[5, 0, 7] = 0.5  # the risk
    P[6, :, 6] = P[7, :, 7] = 1.0
    terminal = np.zeros(n, dtype=bool)
    terminal[[6, 7]] = True
    mdp = mg.TabularMDP.from_dense(P, np.eye(n)[2], terminal)
    c_term = np.where(np.arange(n) == 7, np.inf, 0.0)
    phi = np.ones((n, 2, 1))
    safe = mg.Trajectory([2, 3, 4, 5, 6], [1, 1, 1, 1])
    lucky = mg.Trajectory([2, 3, 4, 5, 6], [0, 0, 1, 0])
    demos = [safe, safe, lucky]
    pattern = MSG_DEMO_PROBABILITY_ZERO.split("{reason}")[0].format(
        name="demonstration 2", action=0, state=5, step=3
    )
    for fun in (mg.maxent_loss_and_gradient, mg.causal_nll_and_gradient):
        with pytest.raises(ValueError, match=pattern.replace("(", r"\(")):
            fun(mdp, phi, demos, [1.0], horizon=4, terminal_cost=c_term)
    loss, grad = mg.causal_nll_and_gradient(mdp, phi, demos[:2], [1.0], horizon=4)
    assert np.isfinite(loss) and np.isfinite(grad).all()


def _random_case(seed, form):
    """A random stochastic MDP (6 states, 3 actions) with +inf terminal costs, a linear cost
    (positive, so the first-exit form converges) and three dynamics-valid demonstrations
    (redrawn until three are found within 200 tries)."""
    rng = np.random.default_rng(seed)
    S, A = 6, 3
    horizon = 4 if form == "finite" else None
    discount = 0.8 if form == "discounted" else 1.0
    weights = np.array([1.5, 1.0])
    while True:
        P = np.zeros((S, A, S))
        for s in range(S):
            for a in range(A):
                nxt = rng.choice(S, size=int(rng.integers(1, 3)), replace=False)
                P[s, a, nxt] = rng.dirichlet(np.ones(nxt.size))
        terminal = rng.random(S) < 0.3
        terminal[0] = False
        terminal[-1] = True
        c_term = np.where(rng.random(S) < 0.5, np.inf, rng.random(S))
        c_term[-1] = 0.0
        phi = rng.uniform(0.5, 1.5, size=(S, A, 2))
        demos = []
        for _ in range(200):
            s = int(rng.integers(S - 1))
            states, actions = [s], []
            while not terminal[s] and len(actions) < (horizon or 8):
                a = int(rng.integers(A))
                s = int(rng.choice(S, p=P[s, a]))
                states.append(s)
                actions.append(a)
            ended = terminal[s] or (horizon is not None and len(actions) == horizon)
            counted = horizon is not None or terminal[s]
            if (ended or form == "discounted") and not (counted and c_term[s] == np.inf):
                demos.append(mg.Trajectory(states, actions))
            if len(demos) == 3:
                break
        if len(demos) == 3:
            break
    mdp = mg.TabularMDP.from_dense(P, np.eye(S)[0], terminal)
    reference = ReferenceProblem(
        P, phi @ weights, c_term, terminal, np.eye(S)[0], horizon, 1.0, discount
    )
    return mdp, phi, weights, c_term, demos, horizon, discount, reference


@pytest.mark.parametrize("form", ["finite", "discounted", "first_exit"])
@pytest.mark.parametrize("seed", range(30))
def test_probability_zero_steps_agree_with_a_reference_soft_value_iteration(seed, form):
    mdp, phi, weights, c_term, demos, horizon, discount, reference = _random_case(seed, form)
    if form == "finite":
        q_values = soft_backward(reference)[1]
    elif form == "discounted":
        q_values = stationary_soft_values(reference)[1]
    else:  # first exit: +inf through a successor outside the sure-exit states (enumerated)
        sure = sure_exit_states(reference)
        risky = (reference.P > 0) & ~sure[None, None, :]
        q_values = np.where(risky.any(axis=2) | reference.terminal[:, None], np.inf, 0.0)
    first = None
    for i, xi in enumerate(demos):
        for t in range(len(xi)):
            q = q_values[t] if horizon is not None else q_values
            if not np.isfinite(q[xi.states[t], xi.actions[t]]):
                first = (i, t, int(xi.states[t]), int(xi.actions[t]))
                break
        if first:
            break
    kw = dict(horizon=horizon, discount=discount, terminal_cost=c_term)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        if first is None:
            loss, grad = mg.maxent_loss_and_gradient(mdp, phi, demos, weights, **kw)
            assert np.isfinite(loss) and np.isfinite(grad).all()
            return
        i, t, s, a = first
        pattern = f"demonstration {i} takes action {a} in state {s} at step {t}, which"
        with pytest.raises(ValueError, match=pattern):
            mg.maxent_loss_and_gradient(mdp, phi, demos, weights, **kw)
        if horizon is not None:
            with pytest.raises(ValueError, match=pattern):
                mg.causal_nll_and_gradient(mdp, phi, demos, weights, **kw)


# ------------------------------- bug 9: the stationary forms' terminal cost, as the model's
def chain_world():
    """0 -> 1 -> 2 (terminal); action 0 returns to 0."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 0] = P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    return mg.TabularMDP.from_dense(P, [1.0, 0.0, 0.0], terminal=[False, False, True])


def test_stationary_terminal_cost_counts_only_at_terminal_states():
    """The discounted model ignores c_T of the non-terminal state 1, but L added
    discount * c_T(1) for a demonstration stopping there, and c_T(1) = +inf rejected it."""
    mdp = chain_world()
    phi = np.stack([np.ones((3, 2)), np.eye(3)[:, :2]], axis=-1)  # (3, 2, 2)
    gamma, tau, w = 0.9, 0.7, np.array([1.0, 0.5])
    stop_at_1 = mg.Trajectory([0, 1], [1])
    to_goal = mg.Trajectory([0, 1, 2], [1, 1])
    for c1 in (0.0, 5.0, np.inf):
        c_term = np.array([0.0, c1, 2.0])
        reference = ReferenceProblem(
            mdp.to_dense(), phi @ w, c_term, mdp.terminal, np.eye(3)[0], None, tau, gamma
        )
        v0 = stationary_soft_values(reference)[0][0]
        cost = phi @ w
        expected = (
            (cost[0, 1] / tau - v0 / tau)  # stops at 1: no terminal cost
            + ((cost[0, 1] + gamma * cost[1, 1] + gamma**2 * 2.0) / tau - v0 / tau)
        ) / 2
        kw = dict(horizon=None, discount=gamma, temperature=tau, terminal_cost=c_term)
        demos = [stop_at_1, to_goal]
        loss, grad = mg.maxent_loss_and_gradient(mdp, phi, demos, w, **kw)
        assert loss == pytest.approx(expected, rel=1e-9)
        numeric = central_difference(
            lambda v, demos=demos, kw=kw: mg.maxent_loss_and_gradient(mdp, phi, demos, v, **kw)[0],
            w,
        )
        np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-8)
        learch = mg.fit_maxent_learch(
            mdp, phi[..., :1], demos, n_rounds=1, base_cost=1.0, regressor="gradient", **kw
        )
        ones = mg.maxent_loss_and_gradient(mdp, phi[..., :1], demos, [1.0], **kw)[0]
        assert learch.history.loss[0] == pytest.approx(ones, rel=1e-9)
        model = LinearCost(2)
        assert parametric_loss_and_gradient(mdp, phi, demos, model=model, params=w, **kw)[
            0
        ] == pytest.approx(expected, rel=1e-9)


def test_a_finite_horizon_still_charges_the_terminal_cost_of_every_end_state():
    mdp = chain_world()
    phi = np.ones((3, 2, 1))
    with pytest.raises(ValueError, match=r"ends in state 1, whose terminal_cost is \+inf"):
        mg.maxent_loss_and_gradient(
            mdp, phi, [mg.Trajectory([0, 1], [1])], [1.0], horizon=1, terminal_cost=[0, np.inf, 0]
        )
    a = mg.maxent_loss_and_gradient(mdp, phi, [mg.Trajectory([0, 1], [1])], [1.0], horizon=1)[0]
    b = mg.maxent_loss_and_gradient(
        mdp, phi, [mg.Trajectory([0, 1], [1])], [1.0], horizon=1, terminal_cost=[0, 3.0, 0]
    )[0]
    sol = mg.soft_value_iteration(mdp, phi @ [1.0], horizon=1, terminal_cost=[0, 3.0, 0])
    assert b == pytest.approx(1.0 + 3.0 - sol.values[0, 0], rel=1e-12) and b > a


# --------------------------------------------- bug 2: exponentiated max-margin weights
def test_exponentiated_max_margin_has_no_linear_weights():
    grid, demos = small_grid()
    kw = dict(horizon=4, n_rounds=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        exp_fit = mg.fit_max_margin(grid.mdp, grid.features, demos, update="exponentiated", **kw)
        add_fit = mg.fit_max_margin(grid.mdp, grid.features, demos, **kw)
    assert exp_fit.weights is None
    booster = exp_fit.cost_function
    log_weights = sum(
        a * h.coef_ for a, h in zip(booster.step_sizes, booster.predictors, strict=True)
    )
    np.testing.assert_allclose(exp_fit.cost, booster.base * np.exp(grid.features @ log_weights))
    np.testing.assert_allclose(
        add_fit.cost, grid.features @ add_fit.weights + add_fit.cost_function.base, atol=1e-12
    )


# --------------------------------------------- bug 3: a learned cost applied to features
def test_learned_cost_function_validates_and_keeps_the_map_shape():
    grid, demos = small_grid()
    phi = grid.features  # (9, 4, 3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        kernel = mg.fit_maxent_kernel(grid.mdp, phi, demos, horizon=4, n_rounds=3)
        tree = mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=4, n_rounds=3)
        state = mg.fit_maxent_learch(grid.mdp, phi[:, 0], demos, horizon=4, n_rounds=3)
    for fit in (kernel, tree):
        assert fit.cost_function(phi).shape == (9, 4)  # the kernel gave (9, 9)
        np.testing.assert_allclose(fit.cost_function(phi), fit.cost, rtol=1e-12)
        flat = fit.cost_function(phi.reshape(-1, 3))
        np.testing.assert_allclose(flat, fit.cost.ravel(), rtol=1e-12)
    np.testing.assert_allclose(state.cost_function(phi[:, 0]), state.cost, rtol=1e-12)
    with pytest.raises(ValueError, match=r"X has 2 columns .* n_features == 3"):
        tree.cost_function(phi.reshape(-1, 3)[:, :2])
    with pytest.raises(ValueError, match=r"X has shape \(3,\), expected \(n, 3\).*x\[None"):
        tree.cost_function(phi[0, 0])
    np.testing.assert_allclose(tree.cost_function(X=phi), tree.cost, rtol=1e-12)  # its name
    with pytest.raises(ValueError, match=r"X\[0, 0\] == nan: features must be finite"):
        tree.cost_function(np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match=r"X\[0, 1\] == 1e\+308"):
        tree.cost_function([[0.0, 1e308, 0.0]])


# --------------------------------------------------------------- bug 4: boolean weights
def test_boolean_weights_are_refused():
    grid = mg.GridWorld.from_text("S.G")
    demo = [mg.Trajectory([0, 1, 2], [1, 1])]
    args = (grid.mdp, grid.features, demo)
    with pytest.raises(TypeError, match="weights holds booleans; a weight is a number"):
        mg.maxent_loss_and_gradient(*args, [True, True], horizon=2)
    with pytest.raises(TypeError, match="weights holds booleans"):
        mg.causal_nll_and_gradient(*args, np.array([True, False]), horizon=2)
    with pytest.raises(TypeError, match="initial_weights holds booleans"):
        mg.fit_maxent_linear(*args, horizon=2, initial_weights=[True, True])
    with pytest.raises(TypeError, match="params holds booleans"):
        parametric_loss_and_gradient(*args, model=LinearCost(2), params=[True, True], horizon=2)


# ------------------------------------------------------ bug 5: temperature_sweep's input
def test_temperature_sweep_takes_a_grid_and_checks_its_input():
    grid, demos = small_grid()
    kw = dict(horizon=4, held_out=demos, n_rounds=5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        from_grid = mg.temperature_sweep(grid, demos, [1.0, 0.0], **kw)
        from_mdp = mg.temperature_sweep(grid.mdp, grid.features, demos, [1.0, 0.0], **kw)
    np.testing.assert_allclose(from_grid.visitation_error, from_mdp.visitation_error)
    np.testing.assert_allclose(from_grid.held_out_nll, from_mdp.held_out_nll)
    with pytest.raises(TypeError, match="mdp must be a TabularMDP, got str"):
        mg.temperature_sweep("not an mdp", grid.features, demos, [1.0], **kw)
    a = next(a for a in range(4) if grid.mdp.transition_probability(0, a, 1) > 0)
    short = [mg.Trajectory([0, 1], [a])]
    message = r"held_out 0 has 1 steps and ends in non-terminal state 1; with horizon == 4"
    with pytest.raises(ValueError, match=message):
        mg.temperature_sweep(grid.mdp, grid.features, demos, [1.0], horizon=4, held_out=short)
    with pytest.raises(ValueError, match=r"^demonstration 0 has 1 steps"):
        mg.temperature_sweep(grid.mdp, grid.features, short, [1.0], horizon=4, held_out=demos)


# ------------------------------------------------------------- bug 7: huge features
def test_features_beyond_1e300_are_refused_not_nan():
    grid = mg.GridWorld.from_text("S..\n...\n..G")
    phi = np.full((9, 4, 1), 1e308)
    sol = mg.soft_value_iteration(grid.mdp, np.ones((9, 4)), horizon=4)
    demos = mg.sample_trajectories(grid.mdp, sol, 3, rng=0)
    ev = mg.expected_visitation(grid.mdp, np.ones((9, 4)), horizon=4)
    pattern = r"features\[0, 0, 0\] == 1e\+308: features must lie within \+-1e\+300"
    calls = [
        lambda: mg.maxent_loss_and_gradient(grid.mdp, phi, demos, [1e-10], horizon=4),
        lambda: mg.causal_nll_and_gradient(grid.mdp, phi, demos, [1e-10], horizon=4),
        lambda: mg.moment_gap(phi, demos, ev),
        lambda: mg.gradient_estimate(phi, demos, demos),
        lambda: mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=4, n_rounds=1),
        lambda: mg.fit_maxent_parametric(grid.mdp, phi, demos, horizon=4, max_iter=1),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=pattern):
            call()
    # within the cap, a tiny temperature can still push the gradient beyond float64
    varied = np.broadcast_to(1e300 * np.linspace(0.0, 1.0, 9)[:, None, None], (9, 4, 1))
    for fun in (mg.maxent_loss_and_gradient, mg.causal_nll_and_gradient):
        with pytest.raises(ValueError, match="the gradient overflows float64"):
            fun(grid.mdp, varied, demos, [1e-300], horizon=4, temperature=1e-10)
    loss, grad = mg.maxent_loss_and_gradient(grid.mdp, varied, demos, [1e-300], horizon=4)
    assert np.isfinite(loss) and np.isfinite(grad).all()


# ------------------------------------------------------------------- bug 8: assorted
def test_a_non_callable_callback_fails_up_front():
    grid, demos = small_grid()
    for fit in (mg.fit_maxent_learch, mg.fit_max_margin, mg.fit_maxent_kernel):
        with pytest.raises(TypeError, match=r"callback must be callable as callback\(round"):
            fit(grid.mdp, grid.features, demos, horizon=4, callback=3, n_rounds=2)


def test_zero_width_features_are_refused():
    grid, demos = small_grid()
    empty = grid.features[..., :0]
    ev = mg.expected_visitation(grid.mdp, np.ones((9, 4)), horizon=4)
    pattern = r"features has shape \(9, 4, 0\): zero features"
    calls = [
        lambda: mg.fit_maxent_learch(grid.mdp, empty, demos, horizon=4, n_rounds=2),
        lambda: mg.fit_maxent_linear(grid.mdp, empty, demos, horizon=4),
        lambda: mg.maxent_loss_and_gradient(grid.mdp, empty, demos, [], horizon=4),
        lambda: mg.moment_gap(empty, demos, ev),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=pattern):
            call()


def test_moments_take_a_single_trajectory():
    grid, demos = small_grid()
    ev = mg.expected_visitation(grid.mdp, np.ones((9, 4)), horizon=4, initial=np.eye(9)[0])
    one = mg.moment_gap(grid.features, demos[0], ev)
    np.testing.assert_array_equal(one.gap, mg.moment_gap(grid.features, [demos[0]], ev).gap)
    with pytest.raises(ValueError, match="at least 2"):
        mg.gradient_estimate(grid.features, demos[0], demos[1])  # a ValueError, not a TypeError
    with pytest.raises(TypeError, match="samples must be a Trajectory or a sequence"):
        mg.gradient_estimate(grid.features, demos, 3)


def test_mlp_value_names_the_mis_shaped_argument():
    model = MLPCost(2, hidden=(4,))
    params = model.init_params(0)
    assert model.n_params == params.size == 2 * 4 + 4 + 4 + 1
    with pytest.raises(ValueError, match=r"X has shape \(3, 5\), expected \(n, 2\)"):
        model.value(params, np.zeros((3, 5)))
    with pytest.raises(ValueError, match=r"params has shape \(3,\), expected \(17,\)"):
        model.value(np.zeros(3), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"g has shape \(2,\), expected \(3,\)"):
        model.vjp(params, np.zeros((3, 2)), np.zeros(2))


def test_mmd_of_huge_finite_samples_is_the_rescaled_value():
    """The default bandwidth overflowed to inf and blamed a bandwidth nobody gave."""
    X = np.arange(6.0).reshape(3, 2)
    Y = np.array([[0.5, 1.0], [4.0, 2.0], [3.0, 3.5], [1.0, 0.0]])
    for scale in (1e160, 1e300, 1e-200):
        assert mg.mmd_rbf(X * scale, Y * scale) == pytest.approx(mg.mmd_rbf(X, Y), rel=1e-12)
        value = mg.mmd_rbf(X * scale, Y * scale, bandwidth=2.0 * scale)
        assert value == pytest.approx(mg.mmd_rbf(X, Y, bandwidth=2.0), rel=1e-12)


# --------------------------------------------------------------- the history's length
def test_history_has_one_entry_per_objective_evaluation():
    grid, demos = small_grid()
    args = (grid.mdp, grid.features, demos)
    calls = []
    lbfgs = mg.fit_maxent_linear(*args, horizon=4, callback=lambda i, loss: calls.append(i))
    assert len(lbfgs.history.loss) == len(calls) >= lbfgs.n_iterations + 1
    exp = mg.fit_maxent_linear(*args, horizon=4, method="exponentiated", tol=1e-4)
    assert len(exp.history.loss) == exp.n_iterations + 1
    with pytest.warns(mg.ConvergenceWarning):
        adam = mg.fit_maxent_parametric(
            *args, horizon=4, model=LinearCost(3), method="adam", max_iter=5
        )
    assert adam.n_iterations == 5 and len(adam.history.loss) == 6  # the end point too


def test_temperature_sweep_takes_a_grid_with_temperatures_by_name():
    """sweep(grid, demos, temperatures=[...]) read the demonstrations as features."""
    grid, demos = small_grid()
    kwargs = dict(horizon=4, held_out=demos)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        by_name = mg.temperature_sweep(grid, demos, temperatures=[1.0], **kwargs)
        in_place = mg.temperature_sweep(grid, demos, [1.0], **kwargs)
    np.testing.assert_array_equal(by_name.visitation_error, in_place.visitation_error)
    with pytest.raises(TypeError, match="got temperatures twice"):
        mg.temperature_sweep(grid, demos, [1.0], temperatures=[1.0], **kwargs)


# ------------------------------------- sweep options, rng, discount, flags, huge horizons
@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(margin="x"), TypeError, "margin must be a real number, got str"),
        (dict(margin=-1.0), ValueError, r"margin == -1.0, must be >= 0"),
        (dict(n_rounds="y"), TypeError, "n_rounds must be an integer, got str"),
        (dict(n_rounds=0), ValueError, "n_rounds == 0, must be >= 1"),
    ],
)
def test_temperature_sweep_checks_max_margin_options_without_a_zero_temperature(
    kwargs, error, match
):
    grid, demos = small_grid()
    with pytest.raises(error, match=match):
        mg.temperature_sweep(grid, demos, [1.0], horizon=4, held_out=demos, **kwargs)


def test_temperature_sweep_on_an_all_terminal_mdp_has_zero_spread():
    P = np.zeros((2, 2, 2))
    P[0, :, 0] = P[1, :, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, [1.0, 0.0], terminal=[True, True])
    demos = [mg.Trajectory([0], []), mg.Trajectory([1], [])]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        sweep = mg.temperature_sweep(mdp, np.eye(2), demos, [1.0, 0.0], horizon=3, held_out=demos)
    assert sweep.cost_spread.tolist() == [0.0, 0.0]
    assert sweep.visitation_error.tolist() == [0.0, 0.0]
    assert sweep.held_out_nll[0] == 0.0 and not np.signbit(sweep.held_out_nll[0])


@pytest.mark.parametrize(
    "rng, error, match",
    [
        ("garbage", TypeError, "rng must be an int seed or a numpy.random.Generator, got str"),
        (-5, ValueError, "rng == -5, an int seed must be >= 0"),
        (np.random.RandomState(0), TypeError, "got RandomState"),
        (True, TypeError, "got bool"),
    ],
)
def test_a_given_rng_is_checked_even_when_unused(rng, error, match):
    grid, demos = small_grid()
    phi = grid.features
    calls = [
        lambda: mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=4, n_rounds=1, rng=rng),
        lambda: mg.fit_maxent_kernel(grid.mdp, phi, demos, horizon=4, n_rounds=1, rng=rng),
        lambda: mg.fit_max_margin(grid.mdp, phi, demos, horizon=4, n_rounds=1, rng=rng),
        lambda: mg.fit_maxent_parametric(
            grid.mdp, phi, demos, horizon=4, model=LinearCost(phi.shape[-1]), rng=rng, max_iter=1
        ),
        lambda: LinearCost(2).init_params(rng),
    ]
    for call in calls:
        with pytest.raises(error, match=match):
            call()


def test_a_valid_unused_rng_changes_nothing():
    grid, demos = small_grid()
    phi = grid.features
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        plain = mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=4, n_rounds=2)
        seeded = mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=4, n_rounds=2, rng=0)
        margin = mg.fit_max_margin(grid.mdp, phi, demos, horizon=4, n_rounds=2)
        margin_seeded = mg.fit_max_margin(
            grid.mdp, phi, demos, horizon=4, n_rounds=2, rng=np.random.default_rng(3)
        )
        linear = mg.fit_maxent_parametric(
            grid.mdp, phi, demos, horizon=4, model=LinearCost(phi.shape[-1]), max_iter=2, rng=7
        )
        linear0 = mg.fit_maxent_parametric(
            grid.mdp, phi, demos, horizon=4, model=LinearCost(phi.shape[-1]), max_iter=2
        )
    np.testing.assert_array_equal(plain.cost, seeded.cost)
    np.testing.assert_array_equal(margin.cost, margin_seeded.cost)
    np.testing.assert_array_equal(linear.params, linear0.params)


@pytest.mark.parametrize(
    "discount, error, match",
    [
        ("x", TypeError, "discount must be a real number, got str"),
        ([1], TypeError, "discount must be a real number, got list"),
        (object(), TypeError, "discount must be a real number, got object"),
        (0.0, ValueError, "discount == 0.0, must be > 0"),
        (np.nan, ValueError, "discount == nan, must be finite"),
    ],
)
def test_moment_gap_checks_discount(discount, error, match):
    grid, demos = small_grid()
    ev = mg.expected_visitation(grid.mdp, np.ones((9, 4)), horizon=4)
    with pytest.raises(error, match=match):
        mg.moment_gap(grid.features, demos, ev.state_actions, discount=discount)


def test_learner_flags_are_bools_or_exactly_0_and_1():
    assert MLPCost(2, positive=0).positive is False
    assert MLPCost(2, positive=np.True_).positive is True
    with pytest.raises(TypeError, match="positive must be True or False, got 2"):
        MLPCost(2, positive=2)
    tree = mg.irl.LinearLeastSquares(fit_intercept=1).fit([[1.0], [2.0]], [1.0, 3.0])
    assert tree.fit_intercept is True
    with pytest.raises(TypeError, match="fit_intercept must be True or False, got 'yes'"):
        mg.irl.LinearLeastSquares(fit_intercept="yes").fit([[1.0]], [1.0])


def test_huge_horizons_are_refused_by_the_learners_with_the_work_they_need():
    grid, demos = small_grid()
    phi = grid.features
    message = rf"horizon == {2**50} is too large: the backward pass makes {2**50} backups"
    calls = [
        lambda: mg.maxent_loss_and_gradient(grid.mdp, phi, demos, [0.0] * 3, horizon=2**50),
        lambda: mg.causal_nll_and_gradient(grid.mdp, phi, demos, [0.0] * 3, horizon=2**50),
        lambda: mg.fit_maxent_linear(grid.mdp, phi, demos, horizon=2**50),
        lambda: mg.fit_maxent_learch(grid.mdp, phi, demos, horizon=2**50),
        lambda: mg.fit_max_margin(grid.mdp, phi, demos, horizon=2**50),
        lambda: mg.fit_maxent_parametric(grid.mdp, phi, demos, horizon=2**50),
        lambda: mg.temperature_sweep(grid, demos, [1.0], horizon=2**50, held_out=demos),
    ]
    for call in calls:
        with pytest.raises(ValueError, match=message):
            call()


@pytest.mark.parametrize(
    "horizon, error, match",
    [
        ("10", TypeError, r"^horizon must be an integer >= 1, got str \('10'\)"),
        (4.0, TypeError, r"^horizon must be an integer >= 1, got float"),
        (0, ValueError, r"^horizon == 0"),
    ],
)
def test_the_learners_check_the_horizon_before_its_size(horizon, error, match):
    """make_problem (which every learner and temperature_sweep build their problems with)
    compared the horizon's size first: horizon="10" gave "'>' not supported between
    instances of 'str' and 'int'", naming no argument.  The public learners check the
    horizon first themselves, and keep doing so."""
    from maxent_grid.irl.linear import make_problem

    grid, demos = small_grid()
    phi = grid.features
    calls = [
        lambda: make_problem(grid.mdp, phi, demos, horizon=horizon),
        lambda: mg.maxent_loss_and_gradient(grid.mdp, phi, demos, [0.0] * 3, horizon=horizon),
        lambda: mg.causal_nll_and_gradient(grid.mdp, phi, demos, [0.0] * 3, horizon=horizon),
        lambda: mg.fit_maxent_linear(grid.mdp, phi, demos, horizon=horizon),
        lambda: mg.fit_max_margin(grid.mdp, phi, demos, horizon=horizon),
    ]
    for call in calls:
        with pytest.raises(error, match=match):
            call()
