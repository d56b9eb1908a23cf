"""Time-varying costs ``c_t(s, a)`` in the finite-horizon recursion (the chapter's footnote:
nothing essentially changes when a cost is a function of ``t``).

* ``soft_value_iteration`` with a cost of shape ``(H, S, A)`` against brute-force path
  enumeration (deterministic dynamics: ``log Z``, the likelihood ``-cost/tau - log Z`` of
  every path, the hard minimum at ``tau = 0``), and against a plain-loop recursion with
  stochastic dynamics; all written here from CONVENTIONS.md with ``cost[t]`` in place of
  ``cost``.
* ``trajectory_cost`` pays ``cost[t, s_t, a_t]``.
* A cost constant in time gives the stationary cost's solution bit for bit.
* Bad shapes and the stationary form are refused with messages naming ``cost``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import INF, enumerate_paths, logsumexp, random_problem, softmin

import maxent_grid as mg


def time_varying(problem, seed: int, forbidden: bool) -> np.ndarray:
    """``(H, S, A)`` costs around the problem's own, some ``+inf`` at single steps."""
    rng = np.random.default_rng(10_000 + seed)
    shape = (problem.horizon, problem.n_states, problem.n_actions)
    cost = problem.cost[None] + rng.uniform(-1.0, 1.0, size=shape)
    if forbidden:
        cost[rng.random(shape) < 0.15] = INF
    return cost


def path_cost(cost: np.ndarray, terminal_cost: np.ndarray, path) -> float:
    steps = zip(path.states[:-1], path.actions, strict=True)
    terms = [float(cost[t, s, a]) for t, (s, a) in enumerate(steps)]
    terms.append(float(terminal_cost[path.states[-1]]))
    return INF if INF in terms else math.fsum(terms)


CASES = [
    (seed, terminal, forbidden)
    for seed in range(24)
    for terminal in (False, True)
    for forbidden in (False, True)
]


@pytest.mark.parametrize(("seed", "terminal", "forbidden"), CASES)
def test_log_partition_and_path_likelihoods_match_enumeration(seed, terminal, forbidden):
    problem = random_problem(seed, terminal=terminal, inf_terminal_cost=forbidden)
    cost = time_varying(problem, seed, forbidden)
    mdp = problem.mdp()
    tau = problem.temperature
    sol = mg.soft_value_iteration(
        mdp, cost, horizon=problem.horizon, temperature=tau, terminal_cost=problem.terminal_cost
    )
    hard = mg.soft_value_iteration(
        mdp, cost, horizon=problem.horizon, temperature=0.0, terminal_cost=problem.terminal_cost
    )
    for start in range(problem.n_states):
        paths = enumerate_paths(problem, start)
        costs = [path_cost(cost, problem.terminal_cost, xi) for xi in paths]
        log_z = logsumexp([-c / tau for c in costs])
        assert sol.log_partition[start] == pytest.approx(log_z, abs=1e-10, rel=1e-10)
        assert hard.values[0, start] == pytest.approx(min(costs), abs=1e-10, rel=1e-10)
        if log_z == -INF:
            continue
        for xi, c in zip(paths, costs, strict=True):
            if c == INF or not xi.actions:
                continue
            trajectory = mg.Trajectory(list(xi.states), list(xi.actions))
            assert mg.trajectory_log_likelihood(mdp, sol, trajectory) == pytest.approx(
                -c / tau - log_z, abs=1e-10
            )
            assert mg.trajectory_cost(
                mdp, cost, trajectory, terminal_cost=problem.terminal_cost
            ) == pytest.approx(c, abs=1e-12)


def plain_loop_values(problem, cost: np.ndarray, discount: float) -> np.ndarray:
    """``V_t`` from ``Q_t = c_t + discount sum P V_{t+1}`` in plain loops, shape (H+1, S)."""
    H, S, A = cost.shape
    values = np.empty((H + 1, S))
    values[H] = problem.terminal_cost
    for t in range(H - 1, -1, -1):
        for s in range(S):
            if problem.terminal[s]:
                values[t, s] = problem.terminal_cost[s]
                continue
            q = []
            for a in range(A):
                nxt = math.fsum(p * values[t + 1, n] for n, p in problem.successors(s, a))
                q.append(INF if cost[t, s, a] == INF else cost[t, s, a] + discount * nxt)
            values[t, s] = softmin(q, problem.temperature)
    return values


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("discount", [1.0, 0.8])
def test_stochastic_values_match_a_plain_loop_recursion(seed, discount):
    problem = random_problem(seed, stochastic=True, terminal=seed % 2 == 0, max_successors=3)
    cost = time_varying(problem, seed, forbidden=False)
    sol = mg.soft_value_iteration(
        problem.mdp(),
        cost,
        horizon=problem.horizon,
        temperature=problem.temperature,
        discount=discount,
        terminal_cost=problem.terminal_cost,
    )
    np.testing.assert_allclose(
        sol.values, plain_loop_values(problem, cost, discount), rtol=1e-12, atol=1e-12
    )
    live = ~problem.terminal
    np.testing.assert_allclose(sol.policy[:, live].sum(axis=-1), 1.0, atol=1e-12)


def test_a_cost_constant_in_time_is_the_stationary_cost_bit_for_bit():
    grid = mg.GridWorld.from_text("S..#\n.#..\n...G", connectivity=8, slip=0.1)
    cost = grid.cost({"step_length": 1.0}) + np.arange(grid.n_states)[:, None] * 0.01
    steady = mg.soft_value_iteration(grid.mdp, cost, horizon=6, temperature=0.5)
    stacked = mg.soft_value_iteration(
        grid.mdp, np.broadcast_to(cost, (6, *cost.shape)), horizon=6, temperature=0.5
    )
    for name in ("values", "q_values", "policy"):
        assert getattr(stacked, name).tobytes() == getattr(steady, name).tobytes()


def test_a_later_cost_changes_only_the_earlier_policy_through_the_values():
    """Raising the cost of one action at step 2 leaves steps 3.. unchanged and moves the
    policy away from that action at step 2."""
    grid = mg.GridWorld.from_text("S...G")
    base = np.broadcast_to(grid.cost({"step_length": 1.0}), (5, grid.n_states, 4)).copy()
    sol = mg.soft_value_iteration(grid.mdp, base, horizon=5)
    raised = base.copy()
    right = next(a for a, move in enumerate(grid.actions) if tuple(move) == (0, 1))
    raised[2, 2, right] += 3.0
    new = mg.soft_value_iteration(grid.mdp, raised, horizon=5)
    np.testing.assert_array_equal(new.policy[3:], sol.policy[3:])
    assert new.policy[2, 2, right] < sol.policy[2, 2, right]


def test_trajectory_cost_pays_each_steps_cost():
    grid = mg.GridWorld.from_text("S..G")
    cost = np.zeros((3, grid.n_states, 4))
    right = next(a for a, move in enumerate(grid.actions) if tuple(move) == (0, 1))
    cost[0, 0, right], cost[1, 1, right], cost[2, 2, right] = 1.0, 10.0, 100.0
    path = mg.Trajectory([0, 1, 2, 3], [right] * 3)
    assert mg.trajectory_cost(grid.mdp, cost, path) == 111.0
    assert mg.trajectory_cost(grid.mdp, cost, path, discount=0.5) == 1.0 + 5.0 + 25.0


def test_bad_time_varying_costs_are_refused():
    grid = mg.GridWorld.from_text("S..G")
    cost = np.ones((3, grid.n_states, 4))
    with pytest.raises(ValueError, match=r"cost has shape \(3, 4, 4\), expected \(4, 4, 4\)"):
        mg.soft_value_iteration(grid.mdp, cost, horizon=4)
    with pytest.raises(ValueError, match=r"time-varying cost .* needs a finite horizon"):
        mg.soft_value_iteration(grid.mdp, cost, horizon=None, discount=0.9)
    bad = cost.copy()
    bad[1, 2, 3] = np.nan
    with pytest.raises(ValueError, match=r"cost contains NaN \(first at index \(1, 2, 3\)\)"):
        mg.soft_value_iteration(grid.mdp, bad, horizon=3)
    bad[1, 2, 3] = -np.inf
    with pytest.raises(ValueError, match=r"cost contains -inf \(first at index \(1, 2, 3\)\)"):
        mg.soft_value_iteration(grid.mdp, bad, horizon=3)
    with pytest.raises(ValueError, match=r"or \(horizon, n_states, n_actions\)"):
        mg.soft_value_iteration(grid.mdp, np.ones((2, 2)), horizon=3)
    right = next(a for a, move in enumerate(grid.actions) if tuple(move) == (0, 1))
    path = mg.Trajectory([0, 1, 2, 3], [right] * 3)
    with pytest.raises(ValueError, match=r"takes 3 actions, but the time-varying cost covers 2"):
        mg.trajectory_cost(grid.mdp, cost[:2], path)
    with pytest.raises(ValueError, match=r"expected_visitation takes a cost that is constant"):
        mg.expected_visitation(grid.mdp, cost, horizon=3)
