"""Structural properties of the soft dynamic programs, and their numerical extremes.

What this file proves
---------------------
Hypothesis properties over random tiny MDPs (``conftest.tiny_problems``: 2-4 states, 2-3
actions, horizon 1-4, deterministic or stochastic, with terminal states and ``+inf``
costs):

* policy rows sum to 1 at live feasible states and are zero at terminal states (and at
  states with no allowed action);
* every row of ``forward_visitation(...).states`` sums to 1;
* ``0 <= V_hard - V_soft <= tau * H * log(A)`` with ``V_hard`` from ``temperature=0``;
* softmin values, and the DP values ``V_0``, decrease monotonically as the temperature rises;
* trajectories drawn by ``sample_trajectories`` (seeded) always pass ``check_trajectory`` and
  have a finite log-likelihood.

Deterministic extremes: costs of ``1e6``, temperatures down to ``1e-6`` (and below), rows
whose every cost is ``inf``, horizon 1, and the stationary forms at those scales give no
NaN and no warning; policy rows sum to 1 to 1e-12 even where the rounding of ``Q`` is large
against the temperature; ``temperature=1e-6`` approaches ``temperature=0``; and at
``temperature=0`` ties split evenly among the minimising actions.

Validation agrees with the kernels: ``forward_visitation`` must not accept a policy in its
argument check and then fail with a misleading message (a pinned bug, failing at the time of
writing: rows summing to ``1 - 4e-7``).
"""

from __future__ import annotations

import math
import warnings
from contextlib import contextmanager

import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS, tiny_problems
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from reference import INF, Problem, random_problem, soft_backward

import maxent_grid as mg


# ------------------------------------------------------------------------- helpers
@contextmanager
def no_warnings():
    """Turn every warning (and numpy overflow / invalid / divide) into an error.

    Underflow is left alone: exp(-large) == 0 is how log-space code drops negligible terms.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with np.errstate(divide="raise", over="raise", invalid="raise", under="ignore"):
            yield


def solve(problem: Problem, temperature: float | None = None, **kw) -> mg.SoftSolution:
    return mg.soft_value_iteration(
        problem.mdp(),
        problem.cost,
        horizon=kw.pop("horizon", problem.horizon),
        temperature=problem.temperature if temperature is None else temperature,
        discount=kw.pop("discount", problem.discount),
        terminal_cost=problem.terminal_cost,
        **kw,
    )


def assert_policy_rows(sol: mg.SoftSolution, terminal: np.ndarray, atol: float) -> None:
    """Rows sum to 1 at live states with a finite value, and are zero elsewhere."""
    policy = np.asarray(sol.policy)
    values = np.asarray(sol.values)
    if sol.stationary:
        policy, values = policy[None], values[None]
    for t in range(policy.shape[0]):
        sums = policy[t].sum(axis=1)
        live = ~terminal & np.isfinite(values[t])
        np.testing.assert_allclose(sums[live], 1.0, rtol=0, atol=atol)
        assert np.all(policy[t][~live] == 0.0)
        assert np.all((policy[t] >= 0.0) & (policy[t] <= 1.0))
        # Forbidden actions (Q = inf) never get mass.
        assert np.all(
            policy[t][np.isinf(sol.q_values[t] if not sol.stationary else sol.q_values)] == 0.0
        )


def assert_no_nan(*arrays) -> None:
    for array in arrays:
        assert not np.isnan(np.asarray(array, dtype=float)).any()


def cost_scale_problem(seed: int, scale: float, **kw) -> Problem:
    problem = random_problem(seed, **kw)
    return problem.with_(cost=problem.cost * scale, terminal_cost=problem.terminal_cost * scale)


# ============================================================== Hypothesis properties
@PROPERTY_SETTINGS
@given(problem=tiny_problems())
def test_policy_rows_sum_to_one_off_terminal_states_and_are_zero_on_them(problem):
    sol = solve(problem)
    assert_policy_rows(sol, problem.terminal, atol=1e-12)
    hard = solve(problem, temperature=0.0)
    assert_policy_rows(hard, problem.terminal, atol=1e-12)


@PROPERTY_SETTINGS
@given(problem=tiny_problems())
def test_every_forward_visitation_row_sums_to_one(problem):
    sol = solve(problem)
    vis = mg.forward_visitation(problem.mdp(), sol.policy)
    assert vis.states.shape == (problem.horizon + 1, problem.n_states)
    np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert np.all(vis.states >= 0.0)
    # rho_t sums to the live (non-terminal) part of D_t.
    live_mass = vis.states[:-1, ~problem.terminal].sum(axis=1)
    np.testing.assert_allclose(vis.state_actions.sum(axis=(1, 2)), live_mass, atol=1e-12)


@PROPERTY_SETTINGS
@given(problem=tiny_problems())
def test_soft_values_lie_between_hard_values_minus_entropy_bound_and_hard_values(problem):
    soft = solve(problem).values
    hard = solve(problem, temperature=0.0).values
    np.testing.assert_array_equal(np.isinf(soft), np.isinf(hard))
    finite = np.isfinite(hard[0])
    gap = hard[0][finite] - soft[0][finite]
    slack = 1e-12 * np.maximum(1.0, np.abs(hard[0][finite]))
    bound = problem.temperature * problem.horizon * math.log(problem.n_actions)
    assert np.all(gap >= -slack)
    assert np.all(gap <= bound + slack)


@PROPERTY_SETTINGS
@given(
    q=hnp.arrays(
        np.float64,
        hnp.array_shapes(min_dims=1, max_dims=2, min_side=1, max_side=5),
        elements=st.one_of(st.floats(-1e3, 1e3), st.just(INF)),
    ),
    temperatures=st.lists(st.floats(1e-6, 100.0), min_size=2, max_size=4, unique=True),
)
def test_softmin_decreases_monotonically_as_temperature_increases(q, temperatures):
    taus = [0.0, *sorted(temperatures)]
    values = np.array([mg.softmin(q, temperature=tau) for tau in taus])
    assert_no_nan(values)
    np.testing.assert_array_equal(values[0], np.min(q, axis=-1))
    finite = np.isfinite(values[0])
    np.testing.assert_array_equal(np.isfinite(values), np.broadcast_to(finite, values.shape))
    steps = np.diff(values[:, finite], axis=0)
    slack = 1e-12 * np.maximum(1.0, np.abs(values[:, finite]).max(axis=0))
    assert np.all(steps <= slack)
    # Strictly lower at the top temperature where a second action is close enough to matter:
    # softmin_tau <= min - tau log(1 + exp(-gap / tau)), gap = second-best - best.
    ordered = np.sort(np.atleast_2d(q), axis=-1)
    with np.errstate(invalid="ignore"):
        gap = (
            ordered[:, 1] - ordered[:, 0]
            if ordered.shape[-1] > 1
            else np.full(ordered.shape[0], INF)
        )
    tau = taus[-1]
    drop = tau * np.log1p(np.exp(-np.where(np.isfinite(gap), gap, INF) / tau))
    lowest = np.atleast_1d(values[0])
    visible = np.isfinite(lowest) & (drop > 1e-9 * np.maximum(1.0, np.abs(lowest)))
    assert np.all(np.atleast_1d(values[-1])[visible] <= lowest[visible] - 0.5 * drop[visible])


@PROPERTY_SETTINGS
@given(problem=tiny_problems(), factor=st.floats(1.1, 10.0))
def test_dp_values_decrease_monotonically_as_temperature_increases(problem, factor):
    taus = [0.0, problem.temperature, problem.temperature * factor]
    values = [solve(problem, temperature=tau).values[0] for tau in taus]
    for colder, warmer in zip(values, values[1:], strict=False):
        np.testing.assert_array_equal(np.isinf(colder), np.isinf(warmer))
        finite = np.isfinite(colder)
        slack = 1e-12 * np.maximum(1.0, np.abs(colder[finite]))
        assert np.all(warmer[finite] <= colder[finite] + slack)


@PROPERTY_SETTINGS
@given(problem=tiny_problems(), seed=st.integers(0, 2**32 - 1), hard=st.booleans())
def test_sampled_trajectories_are_always_feasible(problem, seed, hard):
    mdp = problem.mdp()
    sol = solve(problem, temperature=0.0 if hard else None)
    samples = mg.sample_trajectories(mdp, sol, 25, rng=seed)
    assert samples == mg.sample_trajectories(mdp, sol, 25, rng=seed), "not reproducible"
    for xi in samples:
        mg.check_trajectory(mdp, xi, horizon=problem.horizon)
        assert problem.initial[xi.states[0]] > 0
        if len(xi) < problem.horizon:
            assert problem.terminal[xi.states[-1]], "a path stopped before a terminal state"
        assert np.all(problem.cost[xi.states[:-1], xi.actions] < INF), "forbidden action"
    log_likelihood = mg.trajectory_log_likelihood(mdp, sol, samples)
    assert np.all(np.isfinite(log_likelihood)), "sampled a move of probability 0"


# ====================================================================== extremes
EXTREME_CASES = [
    pytest.param(scale, tau, id=f"cost{scale:g}-tau{tau:g}")
    for scale in (1.0, 1e6)
    for tau in (1.0, 1e-6)
]


@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("scale", "tau"), EXTREME_CASES)
def test_extreme_costs_and_temperatures_give_no_nan_and_no_warning(scale, tau, seed, stochastic):
    variant = [{}, {"terminal": True, "inf_terminal_cost": True}, {"forbidden": True}][seed % 3]
    problem = cost_scale_problem(seed, scale, stochastic=stochastic, temperature=tau, **variant)
    mdp = problem.mdp()
    with no_warnings():
        sol = solve(problem)
        vis = mg.forward_visitation(mdp, sol.policy)
        ev = mg.expected_visitation(
            mdp,
            problem.cost,
            horizon=problem.horizon,
            temperature=tau,
            terminal_cost=problem.terminal_cost,
            checkpoint_every=2,
        )
        samples = mg.sample_trajectories(mdp, sol, 10, rng=seed)
        log_likelihood = mg.trajectory_log_likelihood(mdp, sol, samples)
        log_z = sol.log_partition
    assert_no_nan(
        sol.values,
        sol.q_values,
        sol.policy,
        vis.states,
        vis.state_actions,
        ev.values,
        ev.state_actions,
        log_likelihood,
        log_z,
    )
    assert_policy_rows(sol, problem.terminal, atol=1e-12)
    np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ev.state_actions, vis.state_actions.sum(axis=0), atol=1e-12)
    assert np.all(np.isfinite(log_likelihood))
    # The plain-loop reference agrees, to the rounding of the cost scale.
    V_ref = soft_backward(problem)[0]
    finite = np.isfinite(V_ref)
    np.testing.assert_array_equal(np.isfinite(sol.values), finite)
    np.testing.assert_allclose(sol.values[finite], V_ref[finite], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("tau", [1e-6, 1e-9, 1e-12])
@pytest.mark.parametrize("seed", range(4))
def test_policy_rows_sum_to_one_when_q_rounding_dwarfs_the_temperature(tau, seed):
    # Costs near 1e6 with differences of a few ulps: the rounding of Q (~1e-9) is at least
    # the temperature, so exp((V - Q) / tau) alone would not be normalised.
    rng = np.random.default_rng(seed)
    problem = random_problem(seed, stochastic=seed % 2 == 1, terminal=True, horizon=4)
    ulps = rng.integers(0, 4, size=problem.cost.shape) * np.spacing(1e6)
    problem = problem.with_(
        cost=1e6 + ulps + 1e-7 * rng.random(problem.cost.shape), temperature=tau
    )
    with no_warnings():
        sol = solve(problem)
        vis = mg.forward_visitation(problem.mdp(), sol.policy)
    assert_policy_rows(sol, problem.terminal, atol=1e-12)
    np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert_no_nan(sol.values, sol.policy, vis.states)


@pytest.mark.parametrize("scale", [1.0, 1e6])
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(6))
def test_temperature_1e_minus_6_approaches_temperature_0(seed, stochastic, scale):
    problem = cost_scale_problem(seed, scale, stochastic=stochastic, terminal=seed % 2 == 0)
    with no_warnings():
        cold = solve(problem, temperature=1e-6)
        hard = solve(problem, temperature=0.0)
    bound = 1e-6 * problem.horizon * math.log(problem.n_actions)
    np.testing.assert_allclose(cold.values, hard.values, rtol=1e-13, atol=bound)
    # Where the best action wins by a margin >> tau, the soft policy is the greedy one.
    q = np.asarray(hard.q_values)
    ordered = np.sort(q, axis=-1)
    with np.errstate(invalid="ignore"):  # inf - inf where a row is all forbidden
        margin = ordered[..., 1] - ordered[..., 0]
    clear = ~problem.terminal[None, :] & np.isfinite(ordered[..., 0]) & (margin > 1e-3)
    np.testing.assert_allclose(cold.policy[clear], hard.policy[clear], atol=1e-12)
    vis_cold = mg.forward_visitation(problem.mdp(), cold.policy)
    vis_hard = mg.forward_visitation(problem.mdp(), hard.policy)
    # Where every decision is clear, the whole state distribution agrees too.
    if np.all(clear | problem.terminal[None, :] | ~np.isfinite(ordered[..., 0])):
        np.testing.assert_allclose(vis_cold.states, vis_hard.states, atol=1e-12)


def test_rows_with_only_infinite_costs_give_inf_values_zero_policy_and_no_nan():
    # 0 -> 1 -> 2 chain, state 1 has every action forbidden; state 3 is an exit.
    P = np.zeros((4, 2, 4))
    P[0, 0, 1] = 1.0  # into the dead end
    P[0, 1, 3] = 1.0  # to the goal
    P[1, :, 2] = 1.0
    P[2, :, 2] = 1.0
    cost = np.array([[1.0, 2.0], [INF, INF], [0.5, 0.5], [0.0, 0.0]])
    problem = Problem(
        P,
        cost,
        np.zeros(4),
        np.array([False, False, False, True]),
        np.array([1.0, 0.0, 0.0, 0.0]),
        3,
        1e-6,
    )
    mdp = problem.mdp()
    for tau in (1.0, 1e-6, 0.0):
        with no_warnings():
            sol = solve(problem, temperature=tau)
            vis = mg.forward_visitation(mdp, sol.policy)
            ev = mg.expected_visitation(mdp, cost, horizon=3, temperature=tau)
        assert np.all(np.isposinf(sol.values[:-1, 1]))
        assert np.all(sol.policy[:, 1] == 0.0)
        assert np.isposinf(sol.q_values[0, 0, 0]) and sol.policy[0, 0, 0] == 0.0
        assert sol.policy[0, 0, 1] == 1.0
        assert_no_nan(sol.values, sol.q_values, sol.policy, vis.states, ev.state_actions)
        np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, atol=1e-15)
        assert vis.states[:, 1].max() == 0.0
    with no_warnings():
        assert mg.softmin([[INF, INF], [1.0, INF]], temperature=1.0).tolist() == [INF, 1.0]
        _, pol = mg.softmin_policy([[INF, INF], [1.0, INF]], temperature=1e-6)
    assert pol.tolist() == [[0.0, 0.0], [1.0, 0.0]]


@pytest.mark.parametrize("tau", [0.0, 1e-6, 1.0])
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(5))
def test_horizon_one_is_a_single_softmin_of_cost_plus_next_terminal_cost(seed, stochastic, tau):
    problem = random_problem(
        seed, stochastic=stochastic, horizon=1, terminal=True, forbidden=seed % 2 == 0
    )
    with no_warnings():
        sol = solve(problem, temperature=tau)
    expected_q = problem.cost + np.einsum(
        "sat,t->sa",
        problem.P,
        np.where(np.isinf(problem.terminal_cost), 1e300, problem.terminal_cost),
    )
    expected_q[expected_q >= 1e299] = INF
    expected_q[problem.terminal] = INF
    live = ~problem.terminal
    assert sol.values.shape == (2, problem.n_states)
    np.testing.assert_array_equal(sol.values[1], problem.terminal_cost)
    np.testing.assert_allclose(sol.q_values[0][live], expected_q[live], rtol=1e-14, atol=1e-14)
    expected_v = mg.softmin(expected_q[live], temperature=tau)
    np.testing.assert_allclose(sol.values[0][live], expected_v, rtol=1e-14, atol=1e-14)
    np.testing.assert_array_equal(sol.values[0][~live], problem.terminal_cost[~live])
    assert_policy_rows(sol, problem.terminal, atol=1e-12)


@pytest.mark.parametrize("tau", [1.0, 1e-6])
@pytest.mark.parametrize("kind", ["discounted", "first-exit"])
def test_stationary_forms_at_extreme_scales_converge_without_warnings(kind, tau):
    # A 5-state chain toward an exit (state 4), with a "stay" action; costs ~1e6.
    P = np.zeros((5, 2, 5))
    for s in range(5):
        P[s, 0, min(s + 1, 4)] = 1.0
        P[s, 1, s] = 1.0
    terminal = np.array([False] * 4 + [kind == "first-exit"])
    cost = 1e6 * np.array([[1.0, 1.5]] * 5)
    problem = Problem(
        P,
        cost,
        np.zeros(5),
        terminal,
        np.full(5, 0.2),
        None,
        tau,
        0.9 if kind == "discounted" else 1.0,
    )
    with no_warnings():
        sol = solve(problem)
        occ = mg.forward_visitation(problem.mdp(), sol.policy, discount=problem.discount)
        hard = solve(problem, temperature=0.0)
    assert sol.converged
    assert_no_nan(sol.values, sol.policy, occ.states)
    assert_policy_rows(sol, terminal, atol=1e-12)
    bound = tau * math.log(2) / (1 - problem.discount) if kind == "discounted" else tau * 4
    # Each solve stops within tol = 1e-10 (relative) of its fixed point, up to a factor
    # 1 / (1 - discount) for the distance left: compare within that, not to the last bit.
    slack = 1e-10 / (1 - problem.discount) if kind == "discounted" else 1e-10 * 5
    assert np.all(hard.values - sol.values >= -slack * np.abs(hard.values))
    assert np.all(hard.values - sol.values <= bound + slack * np.abs(hard.values))


# ------------------------------------------------------------------ temperature 0
def test_temperature_zero_splits_exact_ties_evenly():
    P = np.zeros((2, 3, 2))
    P[0, :, 1] = 1.0
    problem = Problem(
        P,
        np.array([[1.0, 1.0, 2.0], [0.0, 0.0, 0.0]]),
        np.zeros(2),
        np.array([False, True]),
        np.array([1.0, 0.0]),
        1,
        0.0,
    )
    sol = solve(problem)
    np.testing.assert_array_equal(sol.policy[0, 0], [0.5, 0.5, 0.0])
    np.testing.assert_array_equal(sol.policy[0, 1], [0.0, 0.0, 0.0])
    assert sol.values[0, 0] == 1.0
    vis = mg.forward_visitation(problem.mdp(), sol.policy)
    np.testing.assert_array_equal(vis.state_actions[0, 0], [0.5, 0.5, 0.0])


def test_temperature_zero_splits_ties_that_differ_only_by_rounding():
    # Two routes to the goal: 0.1 + 0.2 (= 0.30000000000000004) and 0.3 + 0.0.
    P = np.zeros((4, 2, 4))
    P[0, 0, 1] = 1.0
    P[0, 1, 2] = 1.0
    P[1, :, 3] = 1.0
    P[2, :, 3] = 1.0
    cost = np.array([[0.1, 0.3], [0.2, 0.2], [0.0, 0.0], [0.0, 0.0]])
    assert 0.1 + 0.2 != 0.3 + 0.0
    problem = Problem(
        P,
        cost,
        np.zeros(4),
        np.array([False, False, False, True]),
        np.array([1.0, 0.0, 0.0, 0.0]),
        2,
        0.0,
    )
    sol = solve(problem)
    np.testing.assert_array_equal(sol.policy[0, 0], [0.5, 0.5])
    np.testing.assert_array_equal(sol.policy[1, 1], [0.5, 0.5])


@pytest.mark.parametrize("scale", [1.0, 1e6])
def test_the_tie_tolerance_is_the_documented_one(scale):
    """At temperature 0, ``Q`` within ``TIE_RTOL * max(1, |min Q|)`` of the minimum ties
    (the docstring of ``soft_value_iteration`` and the README say so); twice that does not."""
    from maxent_grid.softmin import TIE_RTOL

    assert TIE_RTOL == 1e-10 and "TIE_RTOL = 1e-10" in mg.soft_value_iteration.__doc__
    width = TIE_RTOL * scale
    _, tied = mg.softmin_policy(np.array([scale, scale + 0.5 * width]), temperature=0.0)
    _, apart = mg.softmin_policy(np.array([scale, scale + 2.0 * width]), temperature=0.0)
    np.testing.assert_array_equal(tied, [0.5, 0.5])
    np.testing.assert_array_equal(apart, [1.0, 0.0])


@pytest.mark.parametrize("n_tied", [1, 2, 3, 4])
def test_softmin_policy_at_temperature_zero_shares_mass_among_all_minimisers(n_tied):
    q = np.array([3.0] * n_tied + [3.5] * (5 - n_tied))
    values, policy = mg.softmin_policy(q[::-1].copy(), temperature=0.0)
    assert values == 3.0
    np.testing.assert_array_equal(policy, (q[::-1] == 3.0) / n_tied)


# ---------------------------------------------------- validation agrees with the kernels
def test_forward_visitation_accepts_every_policy_its_validation_accepts():
    """A policy whose rows sum to 1 - 4e-7 passes the policy check (tolerance 1e-6).

    Pinned bug: ``forward_visitation`` then raises a ValueError about mass reaching
    "non-terminal state(s) []" with no allowed action -- an empty list of states, and a
    diagnosis (infeasible initial mass) that is wrong.  Either the policy should be rejected
    by name ("policy row ... sums to"), or accepted with ``D_t`` rows summing to 1 up to the
    tolerance it was accepted with.
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, [1.0, 0.0])
    policy = np.full((2, 2), 0.5 * (1.0 - 4e-7))  # e.g. probabilities read back rounded
    try:
        vis = mg.forward_visitation(mdp, policy, horizon=3)
    except ValueError as error:
        assert "policy" in str(error) and "sums to" in str(error), str(error)
    else:
        np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, atol=1e-5)


def test_temperature_zero_splits_ties_per_action_not_per_path():
    """The documented discontinuity at tau = 0: the soft policy's limit weights a tied
    first move by its number of shortest paths (binomial counts on an open grid), while
    tau = 0 splits evenly among the minimising actions."""
    from math import comb

    grid = mg.GridWorld.from_text("S...\n....\n...G")
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    cost = grid.cost({"step_length": 1.0})
    right, down = grid.action_names.index("right"), grid.action_names.index("down")

    def first_move(tau):
        return mg.soft_value_iteration(
            grid.mdp, cost, horizon=5, temperature=tau, terminal_cost=goal
        ).policy[0, grid.state_of(0, 0)]

    hard, soft = first_move(0.0), first_move(1e-8)
    assert hard[right] == hard[down] == 0.5
    n_paths = comb(5, 2)  # 3 moves right and 2 down, in any order
    np.testing.assert_allclose(soft[right], comb(4, 2) / n_paths, atol=1e-6)
    np.testing.assert_allclose(soft[down], comb(4, 3) / n_paths, atol=1e-6)


@pytest.mark.parametrize(
    ("q_values", "temperature", "policy"),
    [
        ([[0.0, 1e6]], 2.3e-308, [1.0, 0.0]),  # a gap of 1e6 at a tiny temperature
        ([[1.7e308, -1.7e308]], 1.0, [0.0, 1.0]),  # a gap beyond float64
    ],
)
def test_softmin_policy_gaps_beyond_float64_give_no_warning(q_values, temperature, policy):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        values, pi = mg.softmin_policy(q_values, temperature=temperature)
    np.testing.assert_array_equal(pi[0], policy)
    assert values[0] == min(q_values[0])
