"""Sampling: ``sample_trajectories`` draws from the model that the DP passes describe.

What this file proves:

* randomness comes only from ``rng``: the same seed (int or Generator) gives identical
  trajectories, different seeds give different ones;
* the empirical state and state-action visitation of 20000 samples on a slippery grid match
  ``forward_visitation``'s ``D_t`` and ``rho_t`` to within 5 binomial standard errors, for a
  time-varying policy, a stationary one, and a custom start distribution; states the model
  never visits are never sampled;
* a trajectory ends early exactly when it reaches a goal (terminal) state;
* a stationary policy needs a horizon;
* ``trajectory_log_likelihood`` of samples is finite, equals ``-cost/tau - log Z(s_0)`` on a
  deterministic grid, and ``exp`` of it sums to 1 over all paths (brute-force enumeration),
  and matches the empirical frequency of whole paths on a slippery grid.
"""

from __future__ import annotations

import itertools
from collections import Counter

import numpy as np
import pytest

import maxent_grid as mg

N_SAMPLES = 20_000
#: Binomial tolerance: |empirical - exact| <= Z_SCORE * sqrt(p (1 - p) / n).
Z_SCORE = 5.0

SLIPPERY_MAP = """
    S..w
    .#..
    w.wG
"""
HORIZON = 8


@pytest.fixture(scope="module")
def slippery() -> mg.GridWorld:
    return mg.GridWorld.from_text(SLIPPERY_MAP, slip=0.3, terrain_names={"w": "water"})


@pytest.fixture(scope="module")
def slippery_solution(slippery) -> mg.SoftSolution:
    cost = slippery.cost({"water": 2.0, "step_length": 1.0})
    # Ending anywhere but the goal costs 10, so a good share of paths end early at the goal.
    terminal_cost = np.where(slippery.mdp.terminal, 0.0, 10.0)
    return mg.soft_value_iteration(
        slippery.mdp, cost, horizon=HORIZON, temperature=0.5, terminal_cost=terminal_cost
    )


@pytest.fixture(scope="module")
def deterministic() -> mg.GridWorld:
    return mg.GridWorld.from_text(
        """
        S.w.
        .#..
        ..wG
        """,
        connectivity=8,
    )


def states_by_time(trajectories: list[mg.Trajectory], horizon: int) -> np.ndarray:
    """``(n, horizon + 1)`` states, a path that ended at a goal staying there (as in ``D_t``)."""
    out = np.empty((len(trajectories), horizon + 1), dtype=np.int64)
    for i, xi in enumerate(trajectories):
        out[i, : len(xi) + 1] = xi.states
        out[i, len(xi) + 1 :] = xi.states[-1]
    return out


def assert_binomially_close(empirical: np.ndarray, exact: np.ndarray, n: int) -> None:
    """Each empirical frequency within ``Z_SCORE`` standard errors; exact zeros stay zero."""
    exact = np.asarray(exact)
    never = exact <= 1e-15
    assert (empirical[never] == 0).all(), "sampled a state-action the model never visits"
    tolerance = Z_SCORE * np.sqrt(exact * (1 - exact) / n) + 1e-12
    excess = np.abs(empirical - exact) - tolerance
    worst = np.unravel_index(np.argmax(excess), excess.shape)
    assert excess.max() <= 0, (
        f"at {worst}: empirical {empirical[worst]:.5f} vs exact {exact[worst]:.5f} "
        f"(tolerance {tolerance[worst]:.5f})"
    )


def empirical_visitation(trajectories, horizon, n_states, n_actions):
    n = len(trajectories)
    by_time = states_by_time(trajectories, horizon)
    states = np.zeros((horizon + 1, n_states))
    for t in range(horizon + 1):
        states[t] = np.bincount(by_time[:, t], minlength=n_states) / n
    state_actions = np.zeros((horizon, n_states, n_actions))
    for xi in trajectories:
        t = np.arange(len(xi))
        np.add.at(state_actions, (t, xi.states[:-1], xi.actions), 1.0)
    return states, state_actions / n


# --------------------------------------------------------------------- reproducibility


def test_same_seed_gives_identical_trajectories(slippery, slippery_solution):
    first = mg.sample_trajectories(slippery.mdp, slippery_solution, 200, rng=42)
    second = mg.sample_trajectories(slippery.mdp, slippery_solution, 200, rng=42)
    third = mg.sample_trajectories(
        slippery.mdp, slippery_solution, 200, rng=np.random.default_rng(42)
    )
    assert first == second == third


def test_different_seeds_give_different_trajectories(slippery, slippery_solution):
    samples = [
        mg.sample_trajectories(slippery.mdp, slippery_solution, 50, rng=seed) for seed in range(5)
    ]
    for a, b in itertools.combinations(samples, 2):
        assert a != b


def test_a_generator_advances_between_calls(slippery, slippery_solution):
    generator = np.random.default_rng(0)
    first = mg.sample_trajectories(slippery.mdp, slippery_solution, 50, rng=generator)
    second = mg.sample_trajectories(slippery.mdp, slippery_solution, 50, rng=generator)
    assert first != second


def test_samples_are_trajectories_of_the_mdp(slippery, slippery_solution):
    samples = mg.sample_trajectories(slippery.mdp, slippery_solution, 500, rng=1)
    assert len(samples) == 500
    for xi in samples:
        assert isinstance(xi, mg.Trajectory)
        assert xi.states.dtype == np.int64 and xi.actions.dtype == np.int64
        assert 0 <= len(xi) <= HORIZON
        mg.check_trajectory(slippery.mdp, xi, horizon=HORIZON)


# ------------------------------------------------------------- visitation frequencies


def test_empirical_visitation_matches_forward_visitation(slippery, slippery_solution):
    mdp = slippery.mdp
    samples = mg.sample_trajectories(mdp, slippery_solution, N_SAMPLES, rng=2024)
    states, state_actions = empirical_visitation(samples, HORIZON, mdp.n_states, mdp.n_actions)
    exact = mg.forward_visitation(mdp, slippery_solution)
    assert_binomially_close(states, exact.states, N_SAMPLES)
    assert_binomially_close(state_actions, exact.state_actions, N_SAMPLES)
    # The goal really is reached by a good fraction of paths, so early ending is exercised.
    assert states[-1, slippery.goal_states[0]] > 0.2


def test_empirical_visitation_of_a_stationary_policy(slippery):
    mdp = slippery.mdp
    cost = slippery.cost({"water": 1.0, "step_length": 0.5})
    solution = mg.soft_value_iteration(mdp, cost, horizon=None, discount=0.9)
    horizon = 6
    samples = mg.sample_trajectories(mdp, solution.policy, N_SAMPLES, rng=7, horizon=horizon)
    states, state_actions = empirical_visitation(samples, horizon, mdp.n_states, mdp.n_actions)
    exact = mg.forward_visitation(mdp, solution.policy, horizon=horizon)
    assert_binomially_close(states, exact.states, N_SAMPLES)
    assert_binomially_close(state_actions, exact.state_actions, N_SAMPLES)


def test_empirical_visitation_from_a_custom_start_distribution(slippery, slippery_solution):
    mdp = slippery.mdp
    initial = np.zeros(mdp.n_states)
    initial[[slippery.state_of(2, 0), slippery.state_of(0, 3)]] = [0.25, 0.75]
    samples = mg.sample_trajectories(
        mdp, slippery_solution, N_SAMPLES, rng=11, initial=initial, horizon=HORIZON
    )
    states, _ = empirical_visitation(samples, HORIZON, mdp.n_states, mdp.n_actions)
    exact = mg.forward_visitation(mdp, slippery_solution, initial=initial)
    np.testing.assert_array_equal(exact.states[0], initial)
    assert_binomially_close(states, exact.states, N_SAMPLES)


# ----------------------------------------------------------------------- early ending


def test_trajectories_end_early_exactly_at_goals(slippery, slippery_solution):
    terminal = slippery.mdp.terminal
    samples = mg.sample_trajectories(slippery.mdp, slippery_solution, 2000, rng=5)
    lengths = np.array([len(xi) for xi in samples])
    assert (lengths < HORIZON).any() and (lengths == HORIZON).any()
    for xi in samples:
        assert not terminal[xi.states[:-1]].any(), "a path continued after a goal"
        if len(xi) < HORIZON:
            assert terminal[xi.states[-1]], "a path ended early away from a goal"


def test_optimal_path_on_a_corridor_stops_at_the_goal():
    grid = mg.GridWorld.from_text("S..G")
    solution = mg.soft_value_iteration(
        grid.mdp, grid.cost({"step_length": 1.0}), horizon=6, temperature=0.0
    )
    (xi,) = mg.sample_trajectories(grid.mdp, solution, 1, rng=0)
    assert xi == mg.Trajectory([0, 1, 2, 3], [1, 1, 1])


def test_a_path_that_starts_at_a_goal_has_no_steps(slippery, slippery_solution):
    initial = np.zeros(slippery.n_states)
    initial[slippery.goal_states[0]] = 1.0
    samples = mg.sample_trajectories(slippery.mdp, slippery_solution, 3, rng=0, initial=initial)
    assert all(len(xi) == 0 and xi.states.tolist() == [slippery.goal_states[0]] for xi in samples)


# ------------------------------------------------------------------ argument handling


def test_a_stationary_policy_needs_a_horizon(slippery, slippery_solution):
    with pytest.raises(TypeError, match="horizon is required"):
        mg.sample_trajectories(slippery.mdp, slippery_solution.policy[0], 5, rng=0)
    samples = mg.sample_trajectories(slippery.mdp, slippery_solution.policy[0], 5, 0, horizon=3)
    assert all(len(xi) <= 3 for xi in samples)


def test_the_horizon_of_a_time_varying_policy_may_be_repeated(slippery, slippery_solution):
    with_horizon = mg.sample_trajectories(
        slippery.mdp, slippery_solution, 20, rng=9, horizon=HORIZON
    )
    assert with_horizon == mg.sample_trajectories(slippery.mdp, slippery_solution, 20, rng=9)


def test_sampling_into_a_state_with_no_allowed_action_raises():
    grid = mg.GridWorld.from_text("S..G")
    policy = np.full((grid.n_states, grid.n_actions), 0.25)
    policy[1] = 0.0  # state 1 has no allowed action
    policy[0] = [0.0, 1.0, 0.0, 0.0]  # go right into it
    with pytest.raises(ValueError, match="reached state 1 at time 1.*all zeros"):
        mg.sample_trajectories(grid.mdp, policy, 4, rng=0, horizon=3)


# ------------------------------------------------------------------------ likelihoods


@pytest.mark.parametrize("temperature", [0.3, 1.0, 4.0])
def test_log_likelihood_is_minus_cost_over_tau_minus_log_partition(deterministic, temperature):
    grid = deterministic
    assert grid.mdp.is_deterministic
    cost = grid.cost({"terrain:free": 0.2, "step_length": 1.0, "terrain:water": 3.0})
    terminal_cost = np.where(grid.mdp.terminal, -1.5, 2.0)
    solution = mg.soft_value_iteration(
        grid.mdp, cost, horizon=6, temperature=temperature, terminal_cost=terminal_cost
    )
    samples = mg.sample_trajectories(grid.mdp, solution, 300, rng=13)
    log_likelihood = mg.trajectory_log_likelihood(grid.mdp, solution, samples)
    assert log_likelihood.shape == (300,)
    assert np.isfinite(log_likelihood).all()
    assert (log_likelihood <= 0).all()
    path_cost = mg.trajectory_cost(grid.mdp, cost, samples, terminal_cost=terminal_cost)
    starts = np.array([xi.states[0] for xi in samples])
    expected = -path_cost / temperature - solution.log_partition[starts]
    np.testing.assert_allclose(log_likelihood, expected, rtol=1e-10, atol=1e-10)
    # Deterministic dynamics: the policy part alone is the whole likelihood.
    policy_only = mg.trajectory_log_likelihood(grid.mdp, solution, samples, include_dynamics=False)
    np.testing.assert_allclose(policy_only, log_likelihood, rtol=0, atol=1e-12)
    one = mg.trajectory_log_likelihood(grid.mdp, solution, samples[0])
    assert isinstance(one, float) and one == pytest.approx(log_likelihood[0])


def all_paths(mdp: mg.TabularMDP, start: int, horizon: int) -> list[mg.Trajectory]:
    """Every feasible full-length path from ``start`` (ending early only at terminal states)."""
    dense = mdp.to_dense()
    paths: list[mg.Trajectory] = []

    def extend(states, actions):
        if len(actions) == horizon or mdp.terminal[states[-1]]:
            paths.append(mg.Trajectory(states, actions))
            return
        for a in range(mdp.n_actions):
            for nxt in np.flatnonzero(dense[states[-1], a] > 0):
                extend([*states, int(nxt)], [*actions, a])

    extend([start], [])
    return paths


@pytest.mark.parametrize("slip", [0.0, 0.25])
def test_path_probabilities_sum_to_one_over_all_paths(slip):
    grid = mg.GridWorld.from_text("S.w\n.#G", slip=slip)
    cost = grid.cost({"water": 1.0, "step_length": 1.0})
    solution = mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=0.8)
    paths = all_paths(grid.mdp, start=0, horizon=4)
    log_likelihood = mg.trajectory_log_likelihood(grid.mdp, solution, paths)
    assert np.isfinite(log_likelihood).all()
    assert np.exp(log_likelihood).sum() == pytest.approx(1.0, abs=1e-12)


def test_whole_path_frequencies_match_exp_log_likelihood_with_slip():
    grid = mg.GridWorld.from_text("S.w\n.#G", slip=0.25)
    cost = grid.cost({"water": 1.0, "step_length": 1.0})
    solution = mg.soft_value_iteration(grid.mdp, cost, horizon=3, temperature=0.8)
    samples = mg.sample_trajectories(grid.mdp, solution, N_SAMPLES, rng=99)
    counts = Counter((tuple(xi.states), tuple(xi.actions)) for xi in samples)
    paths = all_paths(grid.mdp, start=0, horizon=3)
    probabilities = np.exp(mg.trajectory_log_likelihood(grid.mdp, solution, paths))
    empirical = np.array(
        [counts[(tuple(xi.states), tuple(xi.actions))] for xi in paths], dtype=float
    )
    assert empirical.sum() == N_SAMPLES  # every sample is one of the enumerated paths
    assert_binomially_close(empirical / N_SAMPLES, probabilities, N_SAMPLES)


def test_log_likelihood_of_a_move_the_hard_policy_never_takes_is_minus_inf():
    grid = mg.GridWorld.from_text("S..G")
    solution = mg.soft_value_iteration(
        grid.mdp, grid.cost({"step_length": 1.0}), horizon=4, temperature=0.0
    )
    backwards = mg.Trajectory([1, 0], [3])
    assert mg.trajectory_log_likelihood(grid.mdp, solution, backwards) == -np.inf
    best = mg.Trajectory([0, 1, 2, 3], [1, 1, 1])
    assert mg.trajectory_log_likelihood(grid.mdp, solution, best) == 0.0


def test_log_likelihood_stays_finite_where_the_policy_underflows():
    # Low temperature: the detour's policy probability underflows to 0.0 in linear space,
    # but its log-probability (V - Q) / tau is finite and exact.
    grid = mg.GridWorld.from_text("S...G")
    cost = grid.cost({"step_length": 1.0})
    terminal_cost = np.where(grid.mdp.terminal, 0.0, 10.0)
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=4, temperature=1e-3, terminal_cost=terminal_cost
    )
    detour = mg.Trajectory([0, 1, 0, 1, 2], [1, 3, 1, 1])
    assert sol.policy[1, 1, 3] == 0.0  # underflow in linear space
    value = mg.trajectory_log_likelihood(grid.mdp, sol, detour)
    # cost 4 + terminal 10 = 14 against the optimum of 4 steps reaching the goal (cost 4)
    assert value == pytest.approx(-(14.0 - 4.0) / 1e-3, rel=1e-9)


@pytest.mark.parametrize("checkpoint_every", [None, 1, 3, 50])
@pytest.mark.parametrize(
    ("temperature", "discount", "slip"), [(1.0, 1.0, 0.0), (0.3, 0.9, 0.2), (0.0, 1.0, 0.2)]
)
def test_sample_from_cost_draws_the_paths_of_the_full_solution(
    checkpoint_every, temperature, discount, slip
):
    """Same rng, same paths as sampling the stored (H, S, A) policy: the recomputed
    policies are the backward pass's to the bit."""
    grid = mg.GridWorld.from_text("S..#\n.w..\n..wG", terrain_names={"w": "water"}, slip=slip)
    cost = grid.cost({"water": 2.0, "step_length": 1.0})
    goal = np.where(grid.mdp.terminal, 0.0, np.inf) if slip == 0.0 else None
    kw = dict(horizon=9, temperature=temperature, discount=discount, terminal_cost=goal)
    sol = mg.soft_value_iteration(grid.mdp, cost, **kw)
    full = mg.sample_trajectories(grid.mdp, sol, 40, rng=5)
    light = mg.sample_from_cost(grid.mdp, cost, 40, 5, checkpoint_every=checkpoint_every, **kw)
    assert light == full


def test_sample_from_cost_fails_as_sample_trajectories_at_a_start_with_no_path():
    grid = mg.GridWorld.from_text("S.#G")
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    cost = np.ones(grid.n_states)
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=4, terminal_cost=goal)
    message = r"sampling reached state 0 at time 0, where the policy row is all zeros"
    with pytest.raises(ValueError, match=message):
        mg.sample_trajectories(grid.mdp, sol, 3, rng=0)
    with pytest.raises(ValueError, match=message):
        mg.sample_from_cost(grid.mdp, cost, 3, 0, horizon=4, terminal_cost=goal)


def test_sample_from_cost_fails_only_where_sample_trajectories_does():
    """A start of infinite value that the rng never draws is no error for either."""
    grid = mg.GridWorld.from_text("S.#G\n....")
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    initial = np.zeros(grid.n_states)
    initial[[0, grid.state_of(0, 3)]] = [1.0 - 1e-12, 1e-12]  # the goal: V_0 = 0 there
    cost = np.ones(grid.n_states)
    kw = dict(horizon=5, terminal_cost=goal, initial=initial)
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=5, terminal_cost=goal)
    full = mg.sample_trajectories(grid.mdp, sol, 5, rng=0, initial=initial)
    assert mg.sample_from_cost(grid.mdp, cost, 5, 0, **kw) == full


def test_memory_follows_the_paths_drawn_not_the_horizon_cap():
    """(n, horizon) arrays were allocated up front: a first-exit cap of 1e8 steps needed
    80 GB although every path ends within a few steps."""
    grid = mg.GridWorld.from_text("S.G")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 3.0}), horizon=None)
    paths = mg.sample_trajectories(grid.mdp, sol.policy, 50, rng=0, horizon=10**8)
    assert all(grid.mdp.terminal[xi.states[-1]] for xi in paths)
    no_goal = mg.GridWorld.from_text("S..").mdp  # (the arrays grow past their first width)
    long = mg.sample_trajectories(no_goal, np.full((3, 4), 0.25), 3, rng=0, horizon=300)
    assert [len(xi) for xi in long] == [300] * 3


# ------------------------------------------------------ review probe 2
@pytest.mark.parametrize("value", ["False", "True", 2, -1, None, np.nan], ids=repr)
def test_include_dynamics_must_be_true_or_false(value):
    """``include_dynamics="False"`` was truthy: the dynamics were silently included."""
    grid = mg.GridWorld.from_text("S..\n.w.\n..G", terrain_names={"w": "water"}, slip=0.1)
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4)
    xi = mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2])
    with pytest.raises(TypeError, match=r"^include_dynamics must be True or False, got "):
        mg.trajectory_log_likelihood(grid.mdp, sol, xi, include_dynamics=value)
    policy_only = mg.trajectory_log_likelihood(grid.mdp, sol, xi, include_dynamics=False)
    both = mg.trajectory_log_likelihood(grid.mdp, sol, xi, include_dynamics=np.bool_(True))
    assert both < policy_only  # slip: the dynamics' own log-probabilities are negative
    # 0 and 1 worked before the flag was checked, and still mean False and True
    assert mg.trajectory_log_likelihood(grid.mdp, sol, xi, include_dynamics=0) == policy_only
    assert mg.trajectory_log_likelihood(grid.mdp, sol, xi, include_dynamics=1) == both


@pytest.mark.parametrize(
    ("states", "shown"),
    [
        ([0, 1e20], r"1e\+20"),
        ([0.0, -1e19], r"-1e\+19"),
        ([0, 2**63], "9.223372036854776e\\+18"),  # numpy makes this list float64
        (np.array([0, 2**63], dtype=np.uint64), "9223372036854775808"),
        (np.array([0, 2**64 - 1], dtype=np.uint64), "18446744073709551615"),
        ([0, 10**20], "100000000000000000000"),  # numpy keeps it a Python int (object)
        ([0, -(10**20)], "-100000000000000000000"),
    ],
    ids=repr,
)
def test_indices_beyond_int64_are_named_without_a_warning(states, shown):
    """They wrapped to negative numbers in the cast to int64, with a RuntimeWarning and the
    message "states and actions must be non-negative indices"."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=rf"^states holds {shown}, beyond the int64 range"):
            mg.Trajectory(states, [1])
        with pytest.raises(ValueError, match=rf"^actions holds {shown}, beyond the int64 range"):
            mg.Trajectory([0, 1, 2], states)


def test_negative_indices_name_the_array_and_position():
    with pytest.raises(
        ValueError, match=r"^states must be non-negative indices, got -1 at position 1"
    ):
        mg.Trajectory([0, -1], [1])
    with pytest.raises(
        ValueError, match=r"^actions must be non-negative indices, got -3 at position 0"
    ):
        mg.Trajectory([0, 1], [-3])
    assert mg.Trajectory(np.array([0, 2**63 - 1], dtype=np.uint64), [1]).states[1] == 2**63 - 1
