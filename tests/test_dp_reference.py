"""The core dynamic programming agrees with brute force and with plain-loop references.

What this file proves (all comparisons against ``tests/reference.py``, which shares no code
with :mod:`maxent_grid` other than building the MDP):

* Deterministic dynamics (with and without terminal states, ``+inf`` terminal costs and
  ``+inf`` forbidden actions): ``soft_value_iteration(...).log_partition`` equals
  ``logsumexp(-cost(xi)/tau)`` over every enumerated path, ``trajectory_log_likelihood`` of
  every enumerated path equals ``-cost(xi)/tau - log Z(s_0)``, and ``forward_visitation``
  equals ``D_t`` / ``rho_t`` summed from the Gibbs path probabilities (to 1e-10).
* Stochastic dynamics: the package's ``V``, ``Q``, ``pi`` equal a plain-loop soft Bellman
  recursion; ``trajectory_log_likelihood`` is ``log prod_t pi_t(a_t|s_t) P(s_{t+1}|s_t,a_t)``;
  enumerated path probabilities sum to 1 and reproduce ``D_t`` / ``rho_t``; the returned
  policy minimises the free energy ``F(pi)``, with ``min F = p_0 . V_0`` and
  ``F(pi') - F(pi*) = tau E[sum_t KL(pi'_t || pi*_t)] > 0`` for perturbed policies.
* A discount < 1 in the finite horizon matches the plain-loop discounted recursion.
* ``expected_visitation`` equals ``sum_t discount**t rho_t`` for every ``checkpoint_every``
  and is the central finite-difference gradient of ``p_0 . V_0`` with respect to the cost.
* Stationary forms (discount < 1, and first exit): ``V`` matches plain-loop soft value
  iteration run to convergence and satisfies the soft Bellman fixed point to 1e-9; the
  occupancy equals a long unrolled sum; a zero-cost cycle at ``tau = 1`` (first exit) emits
  :class:`maxent_grid.ConvergenceWarning`.
* Also: terminal states take no action even when a user policy gives their rows mass; a
  first-exit stationary solution scores complete paths by the Gibbs / causal likelihood; a
  trajectory prefix is scored by its marginal probability; seeded samples have the
  enumerated path frequencies (5 sigma); ``expected_visitation(initial=...)`` overrides
  ``mdp.initial``; a state cost of shape ``(S,)`` is paid by every action.

The Gibbs identities are checked at discount 1 only: with a discount < 1 the soft recursion
of CONVENTIONS.md is *not* ``p(xi) ∝ exp(-cost_discounted(xi)/tau)``, because
``discount * softmin_tau(x) = softmin_{discount * tau}(discount * x)``: each later step is
effectively taken at a lower temperature.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from reference import (
    INF,
    Problem,
    brute_force_log_partition,
    discounted_problem,
    enumerate_paths,
    expected_policy_kl,
    first_exit_problem,
    free_energy,
    gibbs_path_probabilities,
    path_cost,
    policy_path_probabilities,
    random_problem,
    soft_backward,
    soft_bellman_backup,
    stationary_soft_values,
    sure_exit_states,
    visitation_from_paths,
)

import maxent_grid as mg

SEEDS = range(10)

VARIANTS = {
    "plain": {},
    "terminal": {"terminal": True},
    "terminal-inf-terminal-cost": {"terminal": True, "inf_terminal_cost": True},
    "forbidden-actions": {"forbidden": True},
    "everything": {"terminal": True, "inf_terminal_cost": True, "forbidden": True},
}
#: Variants in which every cost is finite, so every action of a live state has mass.
ALL_FINITE = ("plain", "terminal")


# ------------------------------------------------------------------------- helpers
def solve(problem: Problem, **overrides) -> mg.SoftSolution:
    """The package's soft value iteration on ``problem``."""
    kwargs = dict(
        horizon=problem.horizon,
        temperature=problem.temperature,
        discount=problem.discount,
        terminal_cost=problem.terminal_cost,
    )
    kwargs.update(overrides)
    return mg.soft_value_iteration(problem.mdp(), problem.cost, **kwargs)


def assert_close(actual, expected, *, atol: float, rtol: float = 0.0, what: str = "") -> None:
    """``allclose`` on finite entries, and identical positions of ``+inf`` / ``-inf``."""
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, (what, actual.shape, expected.shape)
    assert not np.isnan(actual).any(), f"{what}: NaN in {actual}"
    np.testing.assert_array_equal(np.isposinf(actual), np.isposinf(expected), err_msg=what)
    np.testing.assert_array_equal(np.isneginf(actual), np.isneginf(expected), err_msg=what)
    finite = np.isfinite(expected)
    np.testing.assert_allclose(actual[finite], expected[finite], atol=atol, rtol=rtol, err_msg=what)


def feasible_starts(problem: Problem, log_partition: np.ndarray) -> list[int]:
    return [s for s in range(problem.n_states) if np.isfinite(log_partition[s])]


def as_trajectories(paths) -> list[mg.Trajectory]:
    return [mg.Trajectory(list(xi.states), list(xi.actions)) for xi in paths]


def mixed_start_paths(problem: Problem, per_start) -> list:
    """``[(xi, p_0(s_0) p(xi | s_0)), ...]`` over the start states of ``problem.initial``."""
    out = []
    for s0 in range(problem.n_states):
        if problem.initial[s0] > 0:
            out.extend((xi, problem.initial[s0] * p) for xi, p in per_start(s0))
    return out


def random_perturbation(policy: np.ndarray, rng: np.random.Generator, scale: float) -> np.ndarray:
    """``pi * exp(scale * z)``, renormalised per row (zeros stay zero, zero rows stay zero)."""
    noisy = policy * np.exp(scale * rng.standard_normal(policy.shape))
    sums = noisy.sum(axis=-1, keepdims=True)
    return np.divide(noisy, sums, out=np.zeros_like(noisy), where=sums > 0)


# ============================================================ deterministic dynamics
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_log_partition_equals_logsumexp_over_enumerated_deterministic_paths(variant, seed):
    problem = random_problem(seed, **VARIANTS[variant])
    sol = solve(problem)
    expected = [brute_force_log_partition(problem, s) for s in range(problem.n_states)]
    assert np.isfinite(expected).any()
    assert_close(sol.log_partition, expected, atol=1e-10, rtol=1e-12, what="log Z")
    assert_close(sol.values[0], -problem.temperature * np.array(expected), atol=1e-10)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_trajectory_log_likelihood_of_every_enumerated_path_is_gibbs(variant, seed):
    problem = random_problem(seed, **VARIANTS[variant])
    mdp = problem.mdp()
    sol = solve(problem)
    tau = problem.temperature
    for s0 in feasible_starts(problem, sol.log_partition):
        log_z = brute_force_log_partition(problem, s0)
        paths = enumerate_paths(problem, s0)
        expected = [
            -INF if path_cost(problem, xi) == INF else -path_cost(problem, xi) / tau - log_z
            for xi in paths
        ]
        actual = mg.trajectory_log_likelihood(mdp, sol, as_trajectories(paths))
        assert_close(actual, expected, atol=1e-10, what=f"log p(xi | s0={s0})")
        # The same identity through the package's own trajectory_cost.
        costs = mg.trajectory_cost(
            mdp, problem.cost, as_trajectories(paths), terminal_cost=problem.terminal_cost
        )
        assert_close(costs, [path_cost(problem, xi) for xi in paths], atol=1e-12)
        assert_close(actual, -costs / tau - sol.log_partition[s0], atol=1e-10)
        assert math.fsum(np.exp(actual)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_forward_visitation_equals_gibbs_path_mass_deterministic(variant, seed):
    problem = random_problem(seed, **VARIANTS[variant])
    mdp = problem.mdp()
    sol = solve(problem)
    weighted = mixed_start_paths(problem, lambda s0: gibbs_path_probabilities(problem, s0))
    D_ref, rho_ref = visitation_from_paths(problem, weighted)
    vis = mg.forward_visitation(mdp, sol.policy)
    assert_close(vis.states, D_ref, atol=1e-10, what="D_t")
    assert_close(vis.state_actions, rho_ref, atol=1e-10, what="rho_t")


def test_forward_visitation_keeps_terminal_mass_in_place():
    # 0 -a0-> 1 (terminal), 0 -a1-> 0.  Costs equal, tau = 1: half the mass exits each step.
    P = np.zeros((2, 2, 2))
    P[0, 0, 1] = 1.0
    P[0, 1, 0] = 1.0
    problem = Problem(
        P, np.ones((2, 2)), np.zeros(2), np.array([False, True]), np.array([1.0, 0.0]), 3, 1.0
    )
    sol = solve(problem)
    vis = mg.forward_visitation(problem.mdp(), sol.policy)
    np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, atol=1e-14)
    assert np.all(np.diff(vis.states[:, 1]) >= 0), "mass left the terminal state"
    assert vis.state_actions[:, 1].max() == 0.0, "a terminal state took an action"


@pytest.mark.parametrize("stationary", [False, True], ids=["time-varying", "stationary"])
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(6))
def test_forward_visitation_ignores_policy_rows_of_terminal_states(seed, stochastic, stationary):
    # A user policy with mass on terminal rows: terminal states still take no action.
    problem = random_problem(seed, stochastic=stochastic, terminal=True)
    rng = np.random.default_rng(seed)
    S, A, H = problem.n_states, problem.n_actions, problem.horizon
    rows = rng.dirichlet(np.ones(A), size=(S,) if stationary else (H, S))
    time_varying = np.broadcast_to(rows, (H, S, A))
    weighted = mixed_start_paths(
        problem, lambda s0: policy_path_probabilities(problem, time_varying, s0)
    )
    D_ref, rho_ref = visitation_from_paths(problem, weighted)
    vis = mg.forward_visitation(problem.mdp(), rows, horizon=H)
    assert_close(vis.states, D_ref, atol=1e-12, what="D_t")
    assert_close(vis.state_actions, rho_ref, atol=1e-12, what="rho_t")
    assert vis.state_actions[:, problem.terminal].max() == 0.0


# =============================================================== stochastic dynamics
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_stochastic_values_and_policy_match_plain_loop_recursion(variant, seed):
    problem = random_problem(seed, stochastic=True, **VARIANTS[variant])
    sol = solve(problem)
    V, Q, pi = soft_backward(problem)
    assert_close(sol.values, V, atol=1e-10, rtol=1e-12, what="V_t")
    assert_close(sol.q_values, Q, atol=1e-10, rtol=1e-12, what="Q_t")
    assert_close(sol.policy, pi, atol=1e-12, what="pi_t")


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_stochastic_log_likelihood_is_log_of_policy_times_dynamics(variant, seed):
    problem = random_problem(seed, stochastic=True, **VARIANTS[variant])
    mdp = problem.mdp()
    sol = solve(problem)
    _, _, pi_ref = soft_backward(problem)
    for s0 in feasible_starts(problem, sol.log_partition):
        pairs = policy_path_probabilities(problem, pi_ref, s0)
        trajectories = as_trajectories(xi for xi, _ in pairs)
        with np.errstate(divide="ignore"):
            expected = np.log([p for _, p in pairs])
            expected_policy_part = np.log([p / xi.dynamics_probability for xi, p in pairs])
        actual = mg.trajectory_log_likelihood(mdp, sol, trajectories)
        assert_close(actual, expected, atol=1e-10, what=f"log p(xi | s0={s0})")
        policy_part = mg.trajectory_log_likelihood(mdp, sol, trajectories, include_dynamics=False)
        assert_close(policy_part, expected_policy_part, atol=1e-10, what="sum log pi")


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_stochastic_path_probabilities_sum_to_one_and_reproduce_visitation(variant, seed):
    problem = random_problem(seed, stochastic=True, **VARIANTS[variant])
    sol = solve(problem)
    _, _, pi_ref = soft_backward(problem)
    for s0 in feasible_starts(problem, sol.log_partition):
        total = math.fsum(p for _, p in policy_path_probabilities(problem, pi_ref, s0))
        assert total == pytest.approx(1.0, abs=1e-12)
    weighted = mixed_start_paths(problem, lambda s0: policy_path_probabilities(problem, pi_ref, s0))
    D_ref, rho_ref = visitation_from_paths(problem, weighted)
    vis = mg.forward_visitation(problem.mdp(), sol.policy)
    assert_close(vis.states, D_ref, atol=1e-10, what="D_t")
    assert_close(vis.state_actions, rho_ref, atol=1e-10, what="rho_t")


@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_soft_policy_minimises_free_energy(variant, seed, stochastic):
    problem = random_problem(seed, stochastic=stochastic, **VARIANTS[variant])
    sol = solve(problem)
    start = problem.initial > 0
    min_value = math.fsum(problem.initial[start] * sol.values[0][start])
    f_opt = free_energy(problem, np.asarray(sol.policy))
    assert f_opt == pytest.approx(min_value, abs=1e-10, rel=1e-12)
    rng = np.random.default_rng(1000 + seed)
    for scale in (0.05, 0.5, 2.0):
        perturbed = random_perturbation(np.asarray(sol.policy), rng, scale)
        f_pert = free_energy(problem, perturbed)
        excess = expected_policy_kl(problem, perturbed, np.asarray(sol.policy))
        # The free-energy gap is exactly tau times the expected KL divergence ...
        assert f_pert - f_opt == pytest.approx(excess, abs=1e-10, rel=1e-8)
        # ... so any perturbation that changes the policy where it matters costs more.
        if variant in ALL_FINITE:
            assert excess > 1e-8
            assert f_pert > f_opt
        else:
            assert f_pert >= f_opt - 1e-12


@pytest.mark.parametrize("seed", [0, 2, 4, 5])
def test_free_energy_of_a_policy_using_a_forbidden_action_is_infinite(seed):
    problem = random_problem(seed, forbidden=True, n_states=3, n_actions=3, horizon=2)
    sol = solve(problem)
    policy = np.array(sol.policy)
    s0 = int(np.flatnonzero(problem.initial > 0)[0])
    forbidden = [a for a in range(3) if sol.q_values[0, s0, a] == INF]
    allowed = [a for a in range(3) if sol.q_values[0, s0, a] < INF]
    assert forbidden and allowed, "the seed must draw a forbidden and an allowed action"
    assert np.all(sol.policy[0, s0, forbidden] == 0.0)
    policy[0, s0] = 0.0
    policy[0, s0, forbidden[0]] = 0.5
    policy[0, s0, allowed[0]] = 0.5
    assert free_energy(problem, policy) == INF


# ======================================================== discount in the finite horizon
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("discount", [0.5, 0.9])
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_discounted_finite_horizon_matches_plain_loop_recursion(
    variant, seed, discount, stochastic
):
    problem = random_problem(seed, stochastic=stochastic, discount=discount, **VARIANTS[variant])
    sol = solve(problem)
    V, Q, pi = soft_backward(problem)
    assert_close(sol.values, V, atol=1e-10, rtol=1e-12, what="V_t")
    assert_close(sol.policy, pi, atol=1e-12, what="pi_t")


# ============================================================== expected visitation
def discounted_rho_sum(vis: mg.Visitation, discount: float) -> np.ndarray:
    weights = discount ** np.arange(vis.state_actions.shape[0])
    return np.tensordot(weights, vis.state_actions, axes=1)


def discounted_state_visits(problem: Problem, vis: mg.Visitation, discount: float) -> np.ndarray:
    """``sum_t discount**t`` visits; a terminal state counts once, on arrival."""
    D = np.asarray(vis.states)
    arrivals = D.copy()
    arrivals[1:, problem.terminal] = D[1:, problem.terminal] - D[:-1, problem.terminal]
    return (discount ** np.arange(D.shape[0])) @ arrivals


@pytest.mark.parametrize("checkpoint_every", [1, 2, 3, 10, None])
@pytest.mark.parametrize("horizon", [1, 4, 7])
@pytest.mark.parametrize("discount", [1.0, 0.8])
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(4))
def test_expected_visitation_is_discounted_sum_of_rho(
    seed, stochastic, discount, horizon, checkpoint_every
):
    variant = ("terminal-inf-terminal-cost", "everything", "terminal", "forbidden-actions")[seed]
    problem = random_problem(
        seed, stochastic=stochastic, discount=discount, horizon=horizon, **VARIANTS[variant]
    )
    mdp = problem.mdp()
    sol = solve(problem)
    vis = mg.forward_visitation(mdp, sol.policy)
    ev = mg.expected_visitation(
        mdp,
        problem.cost,
        horizon=horizon,
        temperature=problem.temperature,
        discount=discount,
        terminal_cost=problem.terminal_cost,
        checkpoint_every=checkpoint_every,
    )
    assert_close(ev.state_actions, discounted_rho_sum(vis, discount), atol=1e-12)
    assert_close(ev.states, discounted_state_visits(problem, vis, discount), atol=1e-12)
    assert_close(ev.values, sol.values[0], atol=0.0)


def test_expected_visitation_is_the_summed_visitation_array():
    """Issue 2: ``expected_visitation`` "returns the summed state-action visitation
    sum_t rho_t, shape (S, A)"; the result is that array in numpy's eyes as well."""
    problem = random_problem(3, stochastic=True, discount=1.0, horizon=5)
    mdp = problem.mdp()
    rho_sum = discounted_rho_sum(mg.forward_visitation(mdp, solve(problem).policy), 1.0)
    ev = mg.expected_visitation(
        mdp,
        problem.cost,
        horizon=5,
        temperature=problem.temperature,
        terminal_cost=problem.terminal_cost,
    )
    assert ev.shape == rho_sum.shape == (mdp.n_states, mdp.n_actions) and len(ev) == mdp.n_states
    assert np.asarray(ev) is ev.state_actions and ev.dtype == np.float64 and ev.ndim == 2
    assert_close(ev, rho_sum, atol=1e-12)  # np.testing reads it as the array
    assert_close(ev * 2.0 - rho_sum, rho_sum, atol=1e-12)
    assert ev.sum() == pytest.approx(rho_sum.sum(), rel=1e-12)
    assert ev[1, 0] == ev.state_actions[1, 0] and ev[1].shape == (mdp.n_actions,)
    features = np.arange(mdp.n_states * mdp.n_actions * 2.0).reshape(mdp.n_states, -1, 2)
    assert_close(np.tensordot(ev, features, 2), np.tensordot(rho_sum, features, 2), atol=1e-10)
    with pytest.raises(TypeError, match="does not support item assignment"):
        ev[0, 0] = 1.0  # frozen, as every result
    with pytest.raises(AttributeError, match="no attribute 'nonsense'"):
        _ = ev.nonsense
    # and still a result object: identity equality, a hash, containment as an array's
    assert ev == ev and ev in ["another result", ev]
    assert {ev: 1}[ev] == 1 and (rho_sum[0, 0] in ev)
    with pytest.raises(TypeError, match="frozen and is not written into"):
        ev += 1.0


@pytest.mark.parametrize(
    "budgets",
    [(0, 2**40), (0, 0)],
    ids=["values-kept-policies-recomputed", "sqrt-checkpoints"],
)
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
def test_expected_visitation_automatic_storage_modes_agree(monkeypatch, stochastic, budgets):
    """The automatic storage choice (keep every policy, keep every value, or checkpoint every
    ~sqrt(H) steps) changes only memory and time, never the result."""
    import maxent_grid.dp as dp

    problem = random_problem(
        7, stochastic=stochastic, discount=0.9, horizon=9, **VARIANTS["everything"]
    )
    kwargs = dict(
        horizon=problem.horizon,
        temperature=problem.temperature,
        discount=problem.discount,
        terminal_cost=problem.terminal_cost,
        backend="numpy",
    )
    reference = mg.expected_visitation(problem.mdp(), problem.cost, **kwargs)
    monkeypatch.setattr(dp, "STORE_ALL_POLICIES_BYTES", budgets[0])
    monkeypatch.setattr(dp, "STORE_ALL_VALUES_BYTES", budgets[1])
    other = mg.expected_visitation(problem.mdp(), problem.cost, **kwargs)
    assert_close(other.state_actions, reference.state_actions, atol=0.0)
    assert_close(other.states, reference.states, atol=0.0)
    assert_close(other.values, reference.values, atol=0.0)


@pytest.mark.parametrize("discount", [1.0, 0.8])
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(6))
def test_expected_visitation_is_finite_difference_gradient_of_initial_value(
    seed, stochastic, discount
):
    variant = ("plain", "terminal", "everything")[seed % 3]
    problem = random_problem(
        seed, stochastic=stochastic, discount=discount, horizon=3 + seed % 2, **VARIANTS[variant]
    )
    ev = mg.expected_visitation(
        problem.mdp(),
        problem.cost,
        horizon=problem.horizon,
        temperature=problem.temperature,
        discount=discount,
        terminal_cost=problem.terminal_cost,
    )
    start = problem.initial > 0

    def objective(cost: np.ndarray) -> float:
        V0 = soft_backward(problem, cost=cost)[0][0]
        return math.fsum(problem.initial[start] * V0[start])

    gradient = np.zeros_like(problem.cost)
    for s in range(problem.n_states):
        for a in range(problem.n_actions):
            if not np.isfinite(problem.cost[s, a]):
                continue
            h = 1e-5 * max(1.0, abs(problem.cost[s, a]))
            up, down = problem.cost.copy(), problem.cost.copy()
            up[s, a] += h
            down[s, a] -= h
            gradient[s, a] = (objective(up) - objective(down)) / (2 * h)
    np.testing.assert_allclose(ev.state_actions, gradient, rtol=1e-6, atol=1e-9)
    assert ev.state_actions[problem.terminal].max(initial=0.0) == 0.0
    assert ev.state_actions[~np.isfinite(problem.cost)].max(initial=0.0) == 0.0


# ================================================================== stationary forms
STATIONARY_CASES = [
    pytest.param(kind, seed, stochastic, id=f"{kind}-{'stoch' if stochastic else 'det'}-{seed}")
    for kind in ("discounted", "discounted-forbidden", "discounted-terminal", "first-exit")
    for stochastic in (False, True)
    for seed in range(5)
]


def stationary_problem(kind: str, seed: int, stochastic: bool) -> Problem:
    if kind == "first-exit":
        return first_exit_problem(seed, stochastic=stochastic)
    return discounted_problem(
        seed,
        stochastic=stochastic,
        forbidden=kind == "discounted-forbidden",
        terminal=kind == "discounted-terminal",
    )


STATIONARY_METHODS = pytest.mark.parametrize("method", ["value_iteration", "policy_iteration"])


@STATIONARY_METHODS
@pytest.mark.parametrize(("kind", "seed", "stochastic"), STATIONARY_CASES)
def test_stationary_values_match_plain_loop_value_iteration(kind, seed, stochastic, method):
    problem = stationary_problem(kind, seed, stochastic)
    sol = solve(problem, tol=1e-13, method=method)
    assert sol.converged and sol.stationary
    V, Q, pi = stationary_soft_values(problem)
    assert_close(sol.values, V, atol=1e-10, rtol=1e-10, what="V")
    assert_close(sol.q_values, Q, atol=1e-10, rtol=1e-10, what="Q")
    assert_close(sol.policy, pi, atol=1e-10, what="pi")


@STATIONARY_METHODS
@pytest.mark.parametrize(("kind", "seed", "stochastic"), STATIONARY_CASES)
def test_stationary_values_satisfy_soft_bellman_fixed_point(kind, seed, stochastic, method):
    problem = stationary_problem(kind, seed, stochastic)
    sol = solve(problem, method=method)  # default tol
    assert sol.converged
    backed_up, _, policy = soft_bellman_backup(problem, list(sol.values))
    scale = np.maximum(1.0, np.abs(sol.values))
    assert np.all(np.abs(np.array(backed_up) - sol.values) <= 1e-9 * scale)
    np.testing.assert_allclose(sol.policy, policy, atol=1e-8)
    live = ~problem.terminal
    np.testing.assert_allclose(sol.policy[live].sum(axis=1), 1.0, atol=1e-12)
    assert np.all(sol.policy[problem.terminal] == 0.0)
    np.testing.assert_array_equal(
        sol.values[problem.terminal], problem.terminal_cost[problem.terminal]
    )


@pytest.mark.parametrize(("kind", "seed", "stochastic"), STATIONARY_CASES)
def test_stationary_occupancy_equals_long_unrolled_sum(kind, seed, stochastic):
    problem = stationary_problem(kind, seed, stochastic)
    mdp = problem.mdp()
    sol = solve(problem)
    gamma = problem.discount
    occ = mg.forward_visitation(mdp, sol.policy, horizon=None, discount=gamma)
    assert occ.horizon is None
    length = 3000 if gamma == 1.0 else int(math.log(1e-18) / math.log(gamma)) + 1
    unrolled = mg.forward_visitation(mdp, sol.policy, horizon=length)
    if gamma == 1.0:
        assert unrolled.states[-1][~problem.terminal].sum() < 1e-14, "paths have not exited"
    assert_close(occ.state_actions, discounted_rho_sum(unrolled, gamma), atol=1e-9, rtol=1e-9)
    assert_close(
        occ.states, discounted_state_visits(problem, unrolled, gamma), atol=1e-9, rtol=1e-9
    )
    ev = mg.expected_visitation(
        mdp,
        problem.cost,
        horizon=None,
        temperature=problem.temperature,
        discount=gamma,
        terminal_cost=problem.terminal_cost,
    )
    assert_close(ev.state_actions, occ.state_actions, atol=1e-12, rtol=1e-12)
    assert_close(ev.values, sol.values, atol=0.0)


@pytest.mark.parametrize("temperature", [0.0, 0.5])
@pytest.mark.parametrize("seed", range(40))
def test_first_exit_values_are_infinite_exactly_where_no_exit_is_sure(seed, temperature):
    """Random first-exit problems with traps (states or cycles that cannot exit, forbidden
    actions, a terminal state of infinite cost): ``V = +inf`` exactly on the states from
    which no policy exits for sure (an independent enumeration of policies), the soft
    Bellman equation holds everywhere, and the solver converges without a warning."""
    rng = np.random.default_rng(1000 + seed)
    S, A = 5, int(rng.integers(2, 4))
    P = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            targets = rng.choice(S, size=int(rng.integers(1, 3)), replace=False)
            P[s, a, targets] = rng.dirichlet(np.ones(targets.size)) * 0.8 + 0.2 / targets.size
    terminal = np.zeros(S, dtype=bool)
    terminal[0] = True
    terminal_cost = np.zeros(S)
    if rng.random() < 0.5:
        terminal[1] = True
        terminal_cost[1] = np.inf  # an exit that is forbidden
    P[terminal] = 0.0
    cost = rng.uniform(1.0, 2.0, size=(S, A))
    cost[rng.random((S, A)) < 0.15] = np.inf
    problem = Problem(P, cost, terminal_cost, terminal, np.full(S, 1 / S), None, temperature)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = solve(problem, tol=1e-13)
    assert sol.converged
    expected_finite = sure_exit_states(problem)
    np.testing.assert_array_equal(np.isfinite(sol.values), expected_finite)
    backed_up, _, _ = soft_bellman_backup(problem, list(sol.values))
    assert_close(backed_up, sol.values, atol=1e-9, rtol=1e-9)
    live = ~terminal
    rows = sol.policy.sum(axis=1)
    np.testing.assert_allclose(rows[live & expected_finite], 1.0, atol=1e-12)
    assert np.all(rows[~(live & expected_finite)] == 0.0)


def test_first_exit_value_of_a_state_that_cannot_exit_is_infinite():
    """A state whose only move loops on itself never exits: ``V = +inf`` (no exiting
    path), at once and without a warning; starting there is an error in the forward pass."""
    P = np.zeros((2, 1, 2))
    P[0, 0, 0] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1.0, 0.0], terminal=[False, True])
    for temperature in (0.0, 1.0):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            sol = mg.soft_value_iteration(
                mdp, np.ones((2, 1)), horizon=None, temperature=temperature
            )
        assert sol.converged and sol.n_iterations <= 2
        np.testing.assert_array_equal(sol.values, [np.inf, 0.0])
        np.testing.assert_array_equal(sol.policy, [[0.0], [0.0]])
    with pytest.raises(ValueError, match="no allowed action"):
        mg.expected_visitation(mdp, np.ones((2, 1)), horizon=None)
    with pytest.raises(ValueError, match="no allowed action"):
        mg.forward_visitation(mdp, sol.policy, horizon=None)


@pytest.mark.parametrize("dead_mass, raises", [(1.4e-9, True), (0.6e-9, False)])
def test_forward_visitation_finds_lost_mass_under_rows_that_sum_above_one(dead_mass, raises):
    """Rows may sum to 1 + 1e-9 (the accepted tolerance).  Their excess used to cancel the
    mass lost on a dead row in the check's subtraction: 1.4e-9 of stuck mass passed."""
    grid = mg.GridWorld.from_text("S...\n....\n...G")
    mdp = grid.mdp
    policy = np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions) * (1.0 + 0.99e-9)
    policy[5] = 0.0  # state 5: no allowed action
    initial = np.zeros(mdp.n_states)
    initial[0], initial[5] = 1.0 - dead_mass, dead_mass
    for pol in (policy, policy[None]):  # stationary with a horizon, and time-varying
        if raises:
            with pytest.raises(mg.StuckMassError, match=r"\[5\] at time 0"):
                mg.forward_visitation(mdp, pol, horizon=1, initial=initial)
        else:
            vis = mg.forward_visitation(mdp, pol, horizon=1, initial=initial)
            assert vis.state_actions[0, 5].sum() == 0.0


def test_first_exit_zero_cost_cycle_warns_convergence(zero_cost_cycle_problem):
    problem = zero_cost_cycle_problem
    with pytest.warns(mg.ConvergenceWarning, match="max_iter"):
        sol = solve(problem, horizon=None, max_iter=50)
    assert not sol.converged
    assert sol.n_iterations == 50
    # The soft value keeps falling (log Z grows with the number of loop lengths).
    assert sol.values[0] < -1.0


def test_first_exit_occupancy_of_a_never_exiting_policy_is_an_error(zero_cost_cycle_problem):
    """Its expected visits are infinite; the iteration used to run max_iter sweeps and
    return a meaningless occupancy with only a warning."""
    mdp = zero_cost_cycle_problem.mdp()
    stay = np.array([[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match=r"states \[0\] \(reached from the start\) never do"):
        mg.forward_visitation(mdp, stay, horizon=None, discount=1.0)
    occupancy = mg.forward_visitation(mdp, stay, horizon=None, discount=0.9).states
    assert occupancy[0] == pytest.approx(10.0, rel=1e-14)  # 1 / (1 - 0.9) visits


@pytest.mark.parametrize("discount", [1.0, 0.999])
def test_occupancy_of_a_slowly_mixing_chain_matches_a_dense_solve(discount):
    """A walk on 25 states drifting away from its one exit (about 1e5 expected visits).
    The old fixed-point iteration stopped on the change per sweep: relative errors of 5e-7
    at tol=1e-10, or none reported at all."""
    n = 25
    P = np.zeros((n, 2, n))
    for s in range(n - 1):
        left, right = max(s - 1, 0), s + 1
        P[s, 0, left] += 0.7  # action 0 drifts left, away from the exit at n - 1
        P[s, 0, right] += 0.3
        P[s, 1, right] += 0.7
        P[s, 1, left] += 0.3
    P[n - 1, :, n - 1] = 1.0
    terminal = np.zeros(n, bool)
    terminal[-1] = True
    p0 = np.zeros(n)
    p0[0] = 1.0
    mdp = mg.TabularMDP.from_dense(P, p0, terminal)
    policy = np.tile([0.8, 0.2], (n, 1))
    policy[-1] = 0.0
    transitions = np.einsum("sa,sat->st", policy, P)
    exact = np.linalg.solve(np.eye(n) - discount * transitions.T, p0)
    vis = mg.forward_visitation(mdp, policy, horizon=None, discount=discount)
    assert exact.max() > (1e4 if discount == 1.0 else 1e2)
    np.testing.assert_allclose(vis.states, exact, rtol=1e-10, atol=0)
    np.testing.assert_allclose(vis.state_actions, exact[:, None] * policy, rtol=1e-10, atol=0)


def test_occupancy_without_terminal_states_at_discount_one_is_an_error():
    """soft_value_iteration refuses this setting; forward_visitation ran 100000 sweeps and
    returned states summing to 100001, with a warning."""
    mdp = mg.TabularMDP.from_dense(np.full((2, 2, 2), 0.5), np.array([1.0, 0.0]))
    with pytest.raises(ValueError, match="discount == 1 the occupancy needs every path"):
        mg.forward_visitation(mdp, np.full((2, 2), 0.5))


@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(5))
def test_first_exit_log_likelihood_of_complete_paths(seed, stochastic):
    # Deterministic first exit: p(xi) = exp(-cost(xi)/tau) / Z(s_0) over the (infinitely
    # many) paths that end in a terminal state; stochastic: log prod pi(a|s) P(s'|s,a).
    problem = first_exit_problem(seed, stochastic=stochastic)
    mdp = problem.mdp()
    sol = solve(problem, tol=1e-13)
    _, _, pi_ref = stationary_soft_values(problem)
    tau = problem.temperature
    for s0 in range(problem.n_states):
        complete = [
            xi for xi in enumerate_paths(problem, s0, horizon=5) if problem.terminal[xi.states[-1]]
        ]
        actual = mg.trajectory_log_likelihood(mdp, sol, as_trajectories(complete))
        if stochastic:
            expected = [
                math.log(xi.dynamics_probability)
                + math.fsum(
                    math.log(pi_ref[s, a]) for s, a in zip(xi.states[:-1], xi.actions, strict=True)
                )
                for xi in complete
            ]
        else:
            expected = [-path_cost(problem, xi) / tau - sol.log_partition[s0] for xi in complete]
            expected_z = [-path_cost(problem, xi) / tau + sol.values[s0] / tau for xi in complete]
            assert math.fsum(np.exp(expected_z)) <= 1.0 + 1e-12
        assert_close(actual, expected, atol=1e-9, what=f"log p(xi | s0={s0})")


@pytest.mark.parametrize("seed", range(5))
def test_state_cost_vector_is_paid_by_every_action(seed):
    problem = random_problem(seed, stochastic=True, terminal=True)
    state_cost = np.random.default_rng(seed).uniform(0.0, 2.0, size=problem.n_states)
    mdp = problem.mdp()
    kwargs = dict(
        horizon=problem.horizon,
        temperature=problem.temperature,
        terminal_cost=problem.terminal_cost,
    )
    by_state = mg.soft_value_iteration(mdp, state_cost, **kwargs)
    dense_cost = np.repeat(state_cost[:, None], problem.n_actions, axis=1)
    V_ref = soft_backward(problem, cost=dense_cost)[0]
    assert_close(by_state.values, V_ref, atol=1e-12, what="V_t")
    ev = mg.expected_visitation(mdp, state_cost, **kwargs)
    assert_close(ev.values, V_ref[0], atol=1e-12)


@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(4))
def test_first_exit_occupancy_of_a_user_policy_ignores_terminal_rows(seed, stochastic):
    problem = first_exit_problem(seed, stochastic=stochastic)
    mdp = problem.mdp()
    rows = np.random.default_rng(seed).dirichlet(np.ones(problem.n_actions), problem.n_states)
    occ = mg.forward_visitation(mdp, rows, horizon=None, discount=1.0)
    unrolled = mg.forward_visitation(mdp, rows, horizon=3000)
    assert unrolled.states[-1][~problem.terminal].sum() < 1e-14
    assert_close(occ.state_actions, discounted_rho_sum(unrolled, 1.0), atol=1e-9, rtol=1e-9)
    assert_close(occ.states, discounted_state_visits(problem, unrolled, 1.0), atol=1e-9, rtol=1e-9)
    assert occ.state_actions[problem.terminal].max() == 0.0
    # Each path ends in exactly one terminal state.
    assert occ.states[problem.terminal].sum() == pytest.approx(1.0, abs=1e-9)


# ======================================================== prefixes, samples, start states
@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(6))
def test_log_likelihood_of_a_prefix_is_its_marginal_probability(seed, stochastic):
    problem = random_problem(seed, stochastic=stochastic, terminal=seed % 2 == 0, horizon=4)
    mdp = problem.mdp()
    sol = solve(problem)
    _, _, pi_ref = soft_backward(problem)
    s0 = int(np.flatnonzero(problem.initial > 0)[0])
    full = policy_path_probabilities(problem, pi_ref, s0)
    marginals: dict[tuple, float] = {}
    for xi, p in full:
        for k in range(len(xi.actions) + 1):
            key = (xi.states[: k + 1], xi.actions[:k])
            marginals[key] = marginals.get(key, 0.0) + p
    prefixes = [mg.Trajectory(list(s), list(a)) for s, a in marginals]
    actual = mg.trajectory_log_likelihood(mdp, sol, prefixes)
    np.testing.assert_allclose(np.exp(actual), list(marginals.values()), atol=1e-12)


@pytest.mark.parametrize("stochastic", [False, True], ids=["deterministic", "stochastic"])
@pytest.mark.parametrize("seed", range(3))
def test_sampled_path_frequencies_match_enumerated_probabilities(seed, stochastic):
    problem = random_problem(seed, stochastic=stochastic, terminal=True, horizon=3)
    sol = solve(problem)
    _, _, pi_ref = soft_backward(problem)
    exact = {
        (xi.states, xi.actions): p
        for xi, p in mixed_start_paths(
            problem, lambda s0: policy_path_probabilities(problem, pi_ref, s0)
        )
    }
    n = 20_000
    samples = mg.sample_trajectories(problem.mdp(), sol, n, rng=seed)
    counts: dict[tuple, int] = {}
    for xi in samples:
        key = (tuple(xi.states.tolist()), tuple(xi.actions.tolist()))
        assert key in exact, f"sampled a path the enumeration does not contain: {key}"
        counts[key] = counts.get(key, 0) + 1
    for key, p in exact.items():
        freq = counts.get(key, 0) / n
        sigma = math.sqrt(max(p * (1 - p), 1e-12) / n)
        assert abs(freq - p) <= 5 * sigma + 1e-12, (key, freq, p)


@pytest.mark.parametrize("horizon", [3, None])
@pytest.mark.parametrize("seed", range(4))
def test_expected_visitation_initial_argument_overrides_mdp_initial(seed, horizon):
    if horizon is None:
        problem = first_exit_problem(seed, stochastic=True)
    else:
        problem = random_problem(seed, stochastic=True, terminal=True, horizon=horizon)
    mdp = problem.mdp()
    sol = solve(problem, horizon=horizon)
    start = np.zeros(problem.n_states)
    start[np.flatnonzero(np.isfinite(sol.initial_values) & ~problem.terminal)[-1]] = 1.0
    ev = mg.expected_visitation(
        mdp,
        problem.cost,
        horizon=horizon,
        temperature=problem.temperature,
        terminal_cost=problem.terminal_cost,
        initial=start,
    )
    vis = mg.forward_visitation(mdp, sol.policy, initial=start)
    expected = vis.state_actions if horizon is None else discounted_rho_sum(vis, 1.0)
    assert_close(ev.state_actions, expected, atol=1e-12)
    default = mg.expected_visitation(
        mdp,
        problem.cost,
        horizon=horizon,
        temperature=problem.temperature,
        terminal_cost=problem.terminal_cost,
    )
    assert not np.allclose(default.state_actions, ev.state_actions)


# ------------------------------------------------------ review probe (session 7)
@pytest.mark.parametrize("scale", [1e2, 1e4, 1e6])
def test_stationary_policy_converges_at_large_costs_and_small_temperatures(scale):
    """Stay (cost k, then discount 1/2) or exit (cost 2k): log pi_stay = log(pi_exit) / 2
    for every k and temperature, so pi_stay = 1/phi, the golden ratio's inverse.  A stop
    on the relative change of V alone left the policy at [1, 0] for k = 1e6, tau = 1e-6
    (an error of 1e-4 in V is 100 tau)."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, :, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0], terminal=[False, True])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = mg.soft_value_iteration(
            mdp, [[scale, 2 * scale], [0, 0]], horizon=None, temperature=1e-6, discount=0.5
        )
    inverse_phi = (math.sqrt(5.0) - 1.0) / 2.0
    assert sol.converged
    # the floor: 4 ulp of V ~ 2k, over tau, is 4e-4 in log pi at k = 1e6
    np.testing.assert_allclose(sol.policy[0], [inverse_phi, inverse_phi**2], atol=5e-4)


@STATIONARY_METHODS
@pytest.mark.parametrize("temperature", [0.0, 1e-6])
def test_first_exit_fixed_point_whose_policy_never_exits_is_flagged(temperature, method):
    """Staying is free, so V = 0 with a policy that stays forever is a fixed point; it
    used to come back as converged.  With a positive cost on staying the cheapest exiting
    path is found: V = [2.2, 1.1, 0].  (For policy iteration the myopic first policy, stay,
    is singular to evaluate: it backs up instead and still finds the cheapest exit.)"""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = P[1, 0, 1] = P[1, 1, 2] = 1.0
    P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0, 0], terminal=[False, False, True])
    free_stay = np.array([[0.0, 1.0], [0.0, 1.0], [0.0, 0.0]])
    with pytest.warns(mg.ConvergenceWarning, match=r"never exits from state\(s\) \[0, 1\]"):
        sol = mg.soft_value_iteration(
            mdp, free_stay, horizon=None, temperature=temperature, method=method
        )
    assert not sol.converged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = mg.soft_value_iteration(
            mdp, free_stay + 0.1, horizon=None, temperature=0.0, method=method
        )
        np.testing.assert_allclose(sol.values, [2.2, 1.1, 0.0], rtol=1e-12)
        assert sol.converged and sol.policy[0, 1] == 1.0
        sol = mg.soft_value_iteration(
            mdp, free_stay + 0.1, horizon=None, temperature=temperature, method=method
        )
    np.testing.assert_allclose(sol.values, [2.2, 1.1, 0.0], rtol=1e-9)


@pytest.mark.parametrize("elsewhere", [0.0, 1e8, 1e12])
def test_one_expensive_state_elsewhere_does_not_loosen_the_stop(elsewhere):
    """The rounding floor of the stop is per state: an unreachable terminal state of cost
    1e12 used to raise it for every state and bring back pi = [1, 0]."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = P[1, :, 1] = P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0, 0], terminal=[False, True, True])
    sol = mg.soft_value_iteration(
        mdp, [[1e6, 2e6], [0, 0], [0, 0]], horizon=None, temperature=1e-6, discount=0.5,
        terminal_cost=[0.0, 0.0, elsewhere],
    )  # fmt: skip
    inverse_phi = (math.sqrt(5.0) - 1.0) / 2.0
    assert sol.converged
    np.testing.assert_allclose(sol.policy[0], [inverse_phi, inverse_phi**2], atol=5e-4)


@pytest.mark.parametrize("temperature", [0.0, 0.1])
def test_first_exit_values_that_climb_at_a_constant_rate_are_not_diverging(temperature):
    """From V = 0, cheap cycles in front of an expensive exit (water of cost 1e4 across
    the map) make the values climb by a constant step for thousands of sweeps; the stall
    check took that for the soft values' fall to -inf and stopped at V = 2000."""
    grid = mg.GridWorld.from_text("S.w.G\n..w..", terrain_names={"w": "water"})
    cost = grid.cost({"water": 1e4, "step_length": 1.0})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = mg.soft_value_iteration(grid.mdp, cost, horizon=None, temperature=temperature)
    finite = mg.soft_value_iteration(
        grid.mdp, cost, horizon=20000, temperature=temperature,
        terminal_cost=np.where(grid.mdp.terminal, 0.0, np.inf),
    )  # fmt: skip
    start = grid.state_of(0, 0)
    assert sol.converged
    np.testing.assert_allclose(sol.values[start], finite.values[0, start], rtol=1e-9)
    assert sol.values[start] > 1e4


def corridor(n_cells):
    """States 0 .. n-1 in a row, the last terminal; action 0 steps left, 1 right."""
    P = np.zeros((n_cells, 2, n_cells))
    for s in range(n_cells - 1):
        P[s, 0, max(s - 1, 0)] = 1.0
        P[s, 1, s + 1] = 1.0
    P[-1, :, -1] = 1.0
    terminal = np.zeros(n_cells, bool)
    terminal[-1] = True
    policy = np.tile([0.9, 0.1], (n_cells, 1))
    policy[-1] = 0.0
    return mg.TabularMDP.from_dense(P, np.eye(n_cells)[0], terminal), policy


@pytest.mark.parametrize("n_cells", [20, 40])
def test_an_occupancy_beyond_float64_is_an_error_not_garbage(n_cells):
    """A corridor walked 0.9 left, 0.1 right: ~9^n visits.  The LU solve returned negative
    occupancies (-4e16) and 0.02 arrivals at the goal, silently; at 40 cells it was NaN
    with a dozen MatrixRankWarnings."""
    mdp, policy = corridor(n_cells)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no MatrixRankWarning on the way
        with pytest.raises(ValueError, match="cannot be computed to float64 accuracy"):
            mg.forward_visitation(mdp, policy, horizon=None)
    short, policy = corridor(6)
    occupancy = mg.forward_visitation(short, policy, horizon=None).states
    assert occupancy[-1] == pytest.approx(1.0, rel=1e-9)  # every path arrives once
