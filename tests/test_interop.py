"""Interop: Gymnasium toy-text models in, GridWorld environments out, imitation/seals shapes.

What this file proves:

* ``import maxent_grid`` (and ``maxent_grid.interop``) never imports Gymnasium (checked in a
  fresh interpreter);
* ``from_gymnasium`` of FrozenLake 4x4 (slippery), CliffWalking (plain and slippery) and Taxi
  (dry and rainy) gives hard (``temperature=0``) values equal to an independent plain value
  iteration over the environment's own table ``P`` (finite horizon from the spec, discounted
  and first exit), negated; CliffWalking's optimum from the start costs exactly 13 steps;
  Taxi has the 404 reachable states and the 4 "delivered" terminal states its documentation
  describes; FrozenLake's terminal states are its holes and goal, and its model equals the
  GridWorld of the same map with slip 2/3 once the action orders are matched;
* duplicate successors are summed, arrival rewards are averaged into costs, terminal states
  are absorbing with cost 0; a state entered both with and without termination from
  reachable states raises (naming both ways in), and is resolved when only unreachable
  states enter it without termination; Taxi's ``fickle_passenger`` raises, and a rollout
  shows that its table is indeed not what ``step`` does; malformed tables raise naming the
  entry;
* the horizon is the spec's ``max_episode_steps`` (``-1`` and raw environments give
  ``None``), a bare ``TimeLimit``'s, or a GridWorldEnv's own limit;
* GridWorld -> ``to_gymnasium`` -> ``from_gymnasium`` gives back the same MDP, initial
  distribution, costs and horizon, on several grids (walls, 4/8-connectivity, slip);
* the environment passes ``gymnasium.utils.env_checker.check_env`` with no warning at all
  (every warning is recorded and the list must be empty), built directly in each render
  mode and through ``gymnasium.make``; seeded rollouts repeat exactly and differ between
  seeds; observed transitions follow the MDP (empirical frequencies within 5 binomial
  standard errors); rewards, termination, truncation, options and errors are as documented;
  ``ansi`` shows the map with the agent and ``rgb_array`` is a fresh ``uint8`` image;
* the registered id ``maxent_grid/GridWorld-v0`` makes the environment (also via the
  ``"module:id"`` form), and registering twice is silent;
* ``to_tabular_model`` / ``from_tabular_model`` round-trip; with ``temperature=tau``,
  imitation's MCE recurrence (re-implemented here from its documentation: log-sum-exp of
  ``R + T V`` at temperature 1, occupancy pushed through every state) reproduces
  ``soft_value_iteration`` and ``forward_visitation`` at ``tau`` on a grid with a goal; a
  duck-typed seals-like object (3-D reward, no initial distribution, a ``terminal`` method)
  is read as seals means it.
"""

from __future__ import annotations

import subprocess
import sys
import warnings
from types import SimpleNamespace

# gymnasium is in the dev extra: these tests require it (no silent skips)
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.toy_text import CliffWalkingEnv, FrozenLakeEnv, TaxiEnv
from gymnasium.utils.env_checker import check_env
from scipy.special import logsumexp

import maxent_grid as mg
from maxent_grid import interop

#: Binomial tolerance of the empirical-frequency checks.
Z_SCORE = 5.0


# --------------------------------------------------------------------------- helpers
def table_entries(env) -> tuple[np.ndarray, ...]:
    """The table ``env.unwrapped.P`` as flat arrays, read with plain loops (no maxent_grid)."""
    table = env.unwrapped.P
    rows = [
        (s, a, p, nxt, r, done)
        for s in range(len(table))
        for a in range(len(table[s]))
        for p, nxt, r, done in table[s][a]
    ]
    s, a, p, nxt, r, done = (np.array(column) for column in zip(*rows, strict=True))
    return s.astype(int), a.astype(int), p.astype(float), nxt.astype(int), r.astype(float), done


def reference_values(env, *, horizon=None, discount=1.0, tol=1e-12) -> np.ndarray:
    """Plain value iteration over Gymnasium's table: optimal expected return ``V_0``.

    ``Q(s, a) = sum_k p_k (r_k + discount * (0 if terminated_k else V(next_k)))``,
    ``V = max_a Q``; ``horizon`` sweeps from ``V = 0``, or sweeps until the relative change
    is below ``tol`` if None.
    """
    s, a, p, nxt, r, done = table_entries(env)
    n_states = len(env.unwrapped.P)
    n_actions = len(env.unwrapped.P[0])
    values = np.zeros(n_states)
    sweeps = horizon if horizon is not None else 100_000
    for _ in range(sweeps):
        q = np.zeros((n_states, n_actions))
        np.add.at(q, (s, a), p * (r + discount * np.where(done, 0.0, values[nxt])))
        new = q.max(axis=1)
        if horizon is None and np.max(np.abs(new - values)) <= tol * max(1.0, np.abs(new).max()):
            return new
        values = new
    return values


def live_states(imported: interop.ImportedMDP) -> np.ndarray:
    """States the environment can act in: reachable and not terminal."""
    return imported.reachable & ~imported.mdp.terminal


def assert_same_model(grid: mg.GridWorld, cost: np.ndarray, imported: interop.ImportedMDP):
    """Same dynamics (every row: a goal is a self-loop on both sides), terminal mask,
    initial distribution and costs."""
    live = ~grid.mdp.terminal
    np.testing.assert_array_equal(imported.mdp.terminal, grid.mdp.terminal)
    np.testing.assert_array_equal(imported.mdp.initial, grid.mdp.initial)
    np.testing.assert_allclose(imported.mdp.to_dense(), grid.mdp.to_dense(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(imported.cost[live], cost[live], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(imported.cost[~live], 0.0)


def no_warnings(function, *args, **kwargs):
    """Call ``function`` recording every warning; fail if there was any."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = function(*args, **kwargs)
    assert [str(w.message) for w in caught] == []
    return result


class FakeEnv:
    """A duck-typed toy-text environment: just ``P`` and ``initial_state_distrib``."""

    def __init__(self, table, initial):
        self.P = table
        self.initial_state_distrib = np.asarray(initial, dtype=float)


def taxi(**kwargs):
    """A TaxiEnv (``is_rainy`` and ``fickle_passenger`` need gymnasium >= 1.0)."""
    return TaxiEnv(**kwargs)


# ------------------------------------------------------------------ optional import
def test_import_maxent_grid_does_not_import_gymnasium():
    code = (
        "import sys, maxent_grid, maxent_grid.interop\n"
        "assert 'gymnasium' not in sys.modules, sorted(m for m in sys.modules if 'gym' in m)\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_without_gymnasium_only_the_environment_needs_it():
    code = """if True:
        import sys
        sys.modules["gymnasium"] = None  # as if it were not installed
        import maxent_grid as mg
        from maxent_grid import interop
        grid = mg.GridWorld.from_text("S.G")
        try:
            interop.to_gymnasium(grid)
        except ImportError as error:
            assert 'pip install "maxent_grid[gym]"' in str(error), error
        else:
            raise SystemExit("to_gymnasium did not raise ImportError")
        model = interop.to_tabular_model(grid, grid.cost({"step_length": 1.0}), horizon=3)
        assert interop.from_tabular_model(model).horizon == 3
        env = type("Env", (), {"P": {0: {0: [(1.0, 0, 0.0, False)]}}})()
        assert interop.from_gymnasium(env, initial=[1.0]).mdp.n_states == 1
    """
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


# ------------------------------------------------------------------------ Gymnasium in
def test_frozen_lake_values_match_gymnasium_dynamics():
    env = gym.make("FrozenLake-v1", is_slippery=True)  # 4x4, horizon 100 from the spec
    lake = interop.from_gymnasium(env)
    assert lake.horizon == 100
    desc = env.unwrapped.desc.ravel()
    np.testing.assert_array_equal(lake.mdp.terminal, np.isin(desc, [b"H", b"G"]))
    np.testing.assert_array_equal(lake.mdp.initial, desc == b"S")
    live = live_states(lake)

    finite = mg.soft_value_iteration(lake.mdp, lake.cost, horizon=lake.horizon, temperature=0.0)
    reference = reference_values(env, horizon=lake.horizon)
    np.testing.assert_allclose(-finite.values[0][live], reference[live], rtol=0, atol=1e-12)
    assert -finite.values[0, 0] == pytest.approx(0.7442, abs=1e-4)  # the known optimum 0.74

    discounted = mg.soft_value_iteration(
        lake.mdp, lake.cost, horizon=None, temperature=0.0, discount=0.95, tol=1e-13
    )
    reference = reference_values(env, discount=0.95)
    np.testing.assert_allclose(-discounted.values[live], reference[live], rtol=0, atol=1e-10)


def test_frozen_lake_equals_the_slippery_grid_world():
    env = FrozenLakeEnv(map_name="8x8", is_slippery=True)
    lake = interop.from_gymnasium(env)
    assert lake.horizon is None  # built directly: no spec
    text = "\n".join("".join(c.decode() for c in row) for row in env.desc)
    grid = mg.GridWorld.from_text(text.replace("H", "G").replace("F", "."), slip=2.0 / 3.0)
    # FrozenLake's actions are left, down, right, up; the grid's up, right, down, left.
    permuted = grid.mdp.to_dense()[:, [3, 2, 1, 0], :]
    live = ~grid.mdp.terminal
    np.testing.assert_array_equal(lake.mdp.terminal, grid.mdp.terminal)
    np.testing.assert_allclose(lake.mdp.to_dense()[live], permuted[live], rtol=0, atol=1e-15)
    # Reward 1 on entering the goal: cost = -P(goal | s, a).
    goal = int(np.flatnonzero(env.desc.ravel() == b"G")[0])
    np.testing.assert_allclose(lake.cost[live], -lake.mdp.to_dense()[live][:, :, goal])


@pytest.mark.parametrize("slippery", [False, True])
def test_cliff_walking_values_match_gymnasium_dynamics(slippery):
    env = CliffWalkingEnv(is_slippery=slippery)
    cliff = interop.from_gymnasium(env)
    start = 36  # (3, 0)
    assert np.flatnonzero(cliff.mdp.terminal).tolist() == [47]  # the goal (3, 11)
    assert not cliff.reachable[37:47].any()  # the cliff cells: entering one goes to start
    assert cliff.reachable.sum() == 38
    solution = mg.soft_value_iteration(
        cliff.mdp, cliff.cost, horizon=None, temperature=0.0, tol=1e-13
    )
    assert solution.converged
    live = live_states(cliff)
    reference = reference_values(env)
    np.testing.assert_allclose(-solution.values[live], reference[live], rtol=1e-9, atol=0)
    if not slippery:
        assert solution.values[start] == 13.0  # up, 11 x right, down


@pytest.mark.parametrize("rainy", [False, True])
def test_taxi_values_match_gymnasium_dynamics(rainy):
    if rainy:
        env = taxi(is_rainy=True)
    else:  # Taxi-v3 before gymnasium 1.3, Taxi-v4 since
        versions = [int(k.split("-v")[1]) for k in gym.envs.registry if k.startswith("Taxi-v")]
        env = gym.make(f"Taxi-v{max(versions)}")
    cab = interop.from_gymnasium(env)
    assert cab.horizon == (None if rainy else 200)
    assert cab.mdp.n_states == 500 and cab.mdp.n_actions == 6
    assert cab.reachable.sum() == 404  # "a total of 404 reachable discrete states"

    def delivered(state):  # the passenger is at the destination, and so is the taxi
        row, col, passenger, destination = env.unwrapped.decode(state)
        return passenger == destination and (row, col) == env.unwrapped.locs[destination]

    assert np.flatnonzero(cab.mdp.terminal).tolist() == [s for s in range(500) if delivered(s)]
    horizon = 200
    solution = mg.soft_value_iteration(cab.mdp, cab.cost, horizon=horizon, temperature=0.0)
    live = live_states(cab)
    reference = reference_values(env, horizon=horizon)
    np.testing.assert_allclose(-solution.values[0][live], reference[live], rtol=0, atol=1e-9)


def test_fickle_taxi_raises_and_its_table_is_not_what_step_does():
    with pytest.raises(ValueError, match="not the true model of TaxiEnv.*fickle_passenger"):
        interop.from_gymnasium(taxi(fickle_passenger=True))
    env = taxi(fickle_passenger=True, fickle_probability=1.0)
    env.reset(seed=0)
    state = env.encode(2, 2, 4, 0)  # passenger aboard, destination R
    env.s = state
    next_state, *_ = env.step(0)  # south
    listed = {nxt for _, nxt, _, _ in env.P[state][0]}
    assert next_state not in listed  # the destination changed outside the table
    env = taxi(fickle_passenger=True, fickle_probability=0.0)
    assert interop.from_gymnasium(env).mdp.n_states == 500  # never fickle: a true model


def test_duplicates_summed_and_arrival_rewards_averaged():
    table = {
        0: {
            0: [(0.25, 1, 0.0, False), (0.25, 1, 0.0, False), (0.5, 2, 4.0, True)],
            1: [(1.0, 0, -1.0, False)],
        },
        1: {0: [(1.0, 2, 2.0, True)], 1: [(1.0, 0, 0.0, False)]},
        2: {0: [(1.0, 2, 0.0, True)], 1: [(1.0, 2, 0.0, True)]},
    }
    imported = interop.from_gymnasium(FakeEnv(table, [1.0, 0.0, 0.0]))
    mdp = imported.mdp
    assert mdp.transition_probability(0, 0, 1) == 0.5
    assert mdp.transition_probability(0, 0, 2) == 0.5
    np.testing.assert_array_equal(mdp.terminal, [False, False, True])
    np.testing.assert_array_equal(imported.cost, [[-2.0, 1.0], [-2.0, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(mdp.to_dense()[2], np.eye(3)[[2, 2]])  # absorbing
    assert imported.horizon is None
    np.testing.assert_array_equal(imported.reachable, [True, True, True])


def test_state_entered_both_ways_raises():
    # State 1 is entered by terminating from 0 (action 0) and without from 0 (action 1).
    table = {
        0: {0: [(1.0, 1, 1.0, True)], 1: [(1.0, 1, 0.0, False)]},
        1: {0: [(1.0, 0, 0.0, False)], 1: [(1.0, 1, 0.0, False)]},
    }
    with pytest.raises(ValueError, match=r"state 1 is entered both.*P\[0\]\[0\].*P\[0\]\[1\]"):
        interop.from_gymnasium(FakeEnv(table, [1.0, 0.0]))
    # An episode that may start in a state some transition ends in.
    table = {
        0: {0: [(1.0, 1, 1.0, False)], 1: [(1.0, 0, 0.0, True)]},
        1: {0: [(1.0, 1, 0.0, False)], 1: [(1.0, 0, 0.0, False)]},
    }
    with pytest.raises(ValueError, match="state 0 is entered both.*may start in it"):
        interop.from_gymnasium(FakeEnv(table, [1.0, 0.0]))


def test_state_entered_without_termination_only_from_unreachable_states_is_terminal():
    # Taxi's pattern: 1 is entered by terminating from live 0, and without termination
    # only from 2, which nothing reaches.  1 becomes terminal; the model is exact on {0, 1}.
    table = {
        0: {0: [(1.0, 1, 5.0, True)], 1: [(1.0, 0, -1.0, False)]},
        1: {0: [(1.0, 2, 0.0, False)], 1: [(1.0, 1, 0.0, False)]},
        2: {0: [(1.0, 1, 0.0, False)], 1: [(1.0, 2, 0.0, False)]},
    }
    imported = interop.from_gymnasium(FakeEnv(table, [1.0, 0.0, 0.0]))
    np.testing.assert_array_equal(imported.mdp.terminal, [False, True, False])
    np.testing.assert_array_equal(imported.reachable, [True, True, False])
    np.testing.assert_array_equal(imported.cost[0], [-5.0, 1.0])


@pytest.mark.parametrize(
    ("table", "initial", "error", "match"),
    [
        ({0: {0: [(0.5, 0, 0.0, False)]}}, [1.0], ValueError, r"P\[0\]\[0\].*summing to 0.5"),
        ({0: {0: []}}, [1.0], ValueError, r"P\[0\]\[0\].*summing to 0.0"),
        ({0: {0: [(1.0, 3, 0.0, False)]}}, [1.0], ValueError, r"next_state 3 is out of range"),
        ({0: {0: [(1.0, 0, np.nan, False)]}}, [1.0], ValueError, r"reward nan"),
        ({0: {0: [(1.0, 0, 0.0)]}}, [1.0], ValueError, r"expected \(prob, next_state"),
        ({0: {0: [(-0.5, 0, 0.0, False)]}}, [1.0], ValueError, r"prob -0.5"),
        ({0: {0: [(1.0, 0.5, 0.0, False)]}}, [1.0], TypeError, r"next_state 0.5"),
        ({0: {0: [(1.0, 0, 0.0, "no")]}}, [1.0], TypeError, r"terminated 'no'"),
        ({0: {0: [(1.0, 0, 0.0, False)]}, 1: {}}, [1.0, 0.0], ValueError, r"P\[1\] has 0"),
        ({0: {0: [(1.0, 0, 0.0, False)]}}, [0.5], ValueError, r"initial_state_distrib sums"),
    ],
)
def test_malformed_tables_raise(table, initial, error, match):
    with pytest.raises(error, match=match):
        interop.from_gymnasium(FakeEnv(table, initial))


def test_missing_table_or_initial_distribution_raises():
    with pytest.raises(TypeError, match="must expose a toy-text transition table"):
        interop.from_gymnasium(object())
    env = SimpleNamespace(P={0: {0: [(1.0, 0, 0.0, False)]}})
    with pytest.raises(ValueError, match="no initial_state_distrib attribute; pass initial="):
        interop.from_gymnasium(env)
    imported = interop.from_gymnasium(env, initial=[1.0])
    assert imported.mdp.n_states == 1


def test_non_discrete_spaces_raise():
    env = FakeEnv({0: {0: [(1.0, 0, 0.0, False)]}}, [1.0])
    env.observation_space = gym.spaces.Box(0.0, 1.0, shape=(2,))
    with pytest.raises(TypeError, match="needs a Discrete observation_space"):
        interop.from_gymnasium(env)
    env.observation_space = gym.spaces.Discrete(1, start=1)
    with pytest.raises(ValueError, match="starts at 1"):
        interop.from_gymnasium(env)


def test_horizon_comes_from_the_episode_limit():
    assert interop.from_gymnasium(gym.make("FrozenLake-v1", max_episode_steps=7)).horizon == 7
    assert interop.from_gymnasium(gym.make("FrozenLake-v1", max_episode_steps=-1)).horizon is None
    made = gym.make("FrozenLake8x8-v1")
    assert interop.from_gymnasium(made).horizon == 200
    assert interop.from_gymnasium(made.unwrapped).horizon is None  # its spec has no limit
    wrapped = gym.wrappers.TimeLimit(FrozenLakeEnv(), max_episode_steps=9)
    assert interop.from_gymnasium(wrapped).horizon == 9
    grid = mg.GridWorld.from_text("S.G")
    assert interop.from_gymnasium(interop.to_gymnasium(grid, max_episode_steps=12)).horizon == 12
    made = gym.make(interop.register_gymnasium(), grid=grid, max_episode_steps=5)
    assert interop.from_gymnasium(made).horizon == 5


# ----------------------------------------------------------------------- Gymnasium out
ROUND_TRIP_GRIDS = [
    ("classroom", {}),
    ("classroom", {"slip": 0.2}),
    ("four-rooms", {"connectivity": 8, "slip": 0.1}),
    ("cliff", {"connectivity": 8, "cut_corners": True}),
]


@pytest.mark.parametrize(("name", "options"), ROUND_TRIP_GRIDS)
def test_grid_to_gymnasium_and_back_is_the_same_mdp(name, options):
    grid = mg.load_map(name, **options)
    cost = grid.cost(
        {"step_length": 1.0, **({"water": 3.0} if "water" in grid.terrain_names else {})}
    )
    env = interop.to_gymnasium(grid, cost, max_episode_steps=40)
    back = interop.from_gymnasium(env)
    assert_same_model(grid, cost, back)
    assert back.horizon == 40
    # The default cost is the step length: -1 per orthogonal step.
    default = interop.from_gymnasium(interop.to_gymnasium(grid))
    assert_same_model(grid, grid.cost({"step_length": 1.0}), default)
    assert default.horizon is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_grids_round_trip(seed):
    grid = mg.make_random_map((6, 9), rng=seed, connectivity=4 + 4 * (seed % 2), slip=0.1 * seed)
    cost = np.random.default_rng(seed).uniform(0.5, 2.0, size=(grid.n_states, grid.n_actions))
    back = interop.from_gymnasium(interop.to_gymnasium(grid, cost))
    assert_same_model(grid, cost, back)
    # and every computation on it agrees
    sol, sol_back = (mg.soft_value_iteration(m, c, horizon=12) for m, c in pairs(grid, cost, back))
    ev, ev_back = (mg.expected_visitation(m, c, horizon=12) for m, c in pairs(grid, cost, back))
    np.testing.assert_allclose(sol_back.values, sol.values, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sol_back.policy, sol.policy, rtol=0, atol=1e-14)
    np.testing.assert_allclose(ev_back.state_actions, ev.state_actions, rtol=0, atol=1e-14)


def pairs(grid, cost, back):
    return ((grid.mdp, cost), (back.mdp, back.cost))


@pytest.mark.parametrize("render_mode", [None, "ansi", "rgb_array"])
def test_check_env_passes_without_warnings(render_mode):
    grid = mg.load_map("classroom", slip=0.2)
    env = interop.to_gymnasium(grid, max_episode_steps=30, render_mode=render_mode)
    no_warnings(check_env, env)
    made = gym.make(interop.register_gymnasium(), grid=grid, render_mode=render_mode)
    no_warnings(check_env, made.unwrapped)


def test_seeded_rollouts_repeat_exactly():
    grid = mg.load_map("classroom", slip=0.3)

    def rollout(seed, n_steps=200):
        env = interop.to_gymnasium(grid, max_episode_steps=25)
        env.action_space.seed(seed)
        steps = [env.reset(seed=seed)]
        for _ in range(n_steps):
            step = env.step(env.action_space.sample())
            steps.append(step)
            if step[2] or step[3]:
                steps.append(env.reset())
        return steps

    assert rollout(7) == rollout(7)
    assert rollout(7) != rollout(8)
    env = interop.to_gymnasium(grid)
    first = [env.reset(seed=3)] + [env.step(1) for _ in range(20)]
    again = [env.reset(seed=3)] + [env.step(1) for _ in range(20)]
    assert first == again


def test_observed_transitions_follow_the_mdp():
    grid = mg.GridWorld.from_text("S..\n.#.\n..G", slip=0.4)
    env = interop.to_gymnasium(grid)
    mdp = grid.mdp
    n_samples = 4000
    for state, action in [(0, 1), (1, 2), (3, 0)]:
        counts = np.zeros(mdp.n_states)
        env.reset(seed=state)
        for _ in range(n_samples):
            env.reset(options={"state": state})
            next_state, reward, terminated, truncated, info = env.step(action)
            assert info["prob"] == mdp.transition_probability(state, action, next_state) > 0
            assert reward == -1.0 and terminated == bool(mdp.terminal[next_state])
            assert truncated is False
            counts[next_state] += 1
        exact = mdp.to_dense()[state, action]
        tolerance = Z_SCORE * np.sqrt(exact * (1 - exact) / n_samples) + 1e-12
        np.testing.assert_array_less(np.abs(counts / n_samples - exact), tolerance)


def test_episode_rules_and_errors():
    grid = mg.GridWorld.from_text("S.wG", terrain_names={"w": "water"})
    cost = grid.cost({"step_length": 1.0, "water": 4.0})
    env = interop.to_gymnasium(grid, cost, max_episode_steps=3)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(0)
    assert env.reset(seed=0) == (0, {"prob": 1.0})
    assert env.step(0) == (0, -1.0, False, False, {"prob": 1.0})  # up: off the grid, stay
    assert env.step(1) == (1, -1.0, False, False, {"prob": 1.0})
    assert env.step(np.int64(1)) == (2, -1.0, False, True, {"prob": 1.0})  # truncated at 3
    env.reset(options={"state": 2})
    assert env.step(1) == (3, -5.0, True, False, {"prob": 1.0})  # water costs 1 + 4
    assert env.step(3) == (3, 0.0, True, False, {"prob": 1.0})  # the goal is absorbing
    assert env.P[3][0] == [(1.0, 3, 0.0, True)]
    assert env.P[2][1] == [(1.0, 3, -5.0, True)]
    with pytest.raises(ValueError, match="action 4 is not in Discrete"):
        env.step(4)
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"seed": 1})
    with pytest.raises(ValueError, match="terminal"):
        env.reset(options={"state": 3})
    with pytest.raises(ValueError, match="cost contains inf"):
        interop.to_gymnasium(grid, np.full(grid.n_states, np.inf))
    with pytest.raises(ValueError, match="render_mode == 'human'"):
        interop.to_gymnasium(grid, render_mode="human")
    with pytest.raises(ValueError, match="max_episode_steps == 0, must be >= 1"):
        interop.to_gymnasium(grid, max_episode_steps=0)
    with pytest.raises(TypeError, match="max_episode_steps must be an integer"):
        interop.to_gymnasium(grid, max_episode_steps=2.5)
    with pytest.raises(TypeError, match="grid must be a GridWorld"):
        interop.to_gymnasium(42)


def test_render_modes():
    grid = mg.GridWorld.from_text("S.#\n.wG", terrain_names={"w": "water"})
    env = interop.to_gymnasium(grid, render_mode="ansi")
    env.reset(seed=0)
    assert env.render() == "\n@.#\n.wG\n"
    env.step(2)
    assert env.render() == "  (down)\nS.#\n@wG\n"

    env = interop.to_gymnasium(grid, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    k = env.cell_pixels
    assert frame.dtype == np.uint8 and frame.shape == (2 * k, 3 * k, 3)
    centre = frame[k // 2, k // 2]
    assert tuple(centre) == (255, 140, 0)  # the agent
    assert tuple(frame[k + k // 2, 2 * k + k // 2]) == (220, 0, 0)  # the goal's palette colour
    assert tuple(frame[k // 2, 2 * k + k // 2]) == (0, 0, 0)  # a wall
    assert env.render() is not frame
    big = interop.to_gymnasium(mg.make_random_map((60, 200), rng=0), render_mode="rgb_array")
    big.reset(seed=0)
    assert big.render().shape == (60 * 2, 200 * 2, 3)  # 512 // 200 = 2 pixels per cell

    quiet = interop.to_gymnasium(grid)
    quiet.reset(seed=0)
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert quiet.render() is None


def test_stable_public_names():
    assert mg.from_gymnasium is interop.from_gymnasium
    grid = mg.load_map("classroom")
    env = grid.to_gymnasium(grid.cost({"water": 2.0}), max_episode_steps=9, render_mode="ansi")
    assert env.grid is grid and env.max_episode_steps == 9 and env.render_mode == "ansi"
    np.testing.assert_array_equal(env.cost, grid.cost({"water": 2.0}))


def test_registration():
    env_id = interop.register_gymnasium()
    assert env_id == "maxent_grid/GridWorld-v0" == interop.GYMNASIUM_ENV_ID
    no_warnings(interop.register_gymnasium)  # a second registration is a no-op
    env = gym.make(env_id, grid="classroom")
    assert env.unwrapped.grid.name == "classroom"
    env = gym.make("maxent_grid.gym_env:maxent_grid/GridWorld-v0")
    assert env.unwrapped.grid.name == mg.DEFAULT_MAP
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


# --------------------------------------------------------------- imitation / seals
def imitation_mce(model, horizon):
    """imitation's ``mce_partition_fh`` and ``mce_occupancy_measures``, re-implemented.

    ``Q[H-1] = R``, ``V_t = logsumexp_a Q_t``, ``Q_t = R + T V_{t+1}``, ``pi = exp(Q - V)``;
    ``D_0 = p_0``, ``D_{t+1} = sum_a (D_t pi_t[:, a]) @ T[:, a, :]``, over every state.
    Like imitation 1.0.1, it broadcasts the reward as ``reward[:, None]`` into ``(S, A)``,
    which only a state reward of shape ``(S,)`` survives.
    """
    T, R = model.transition_matrix, model.reward_matrix
    n_states, n_actions = model.state_dim, model.action_dim
    V = np.zeros((horizon + 1, n_states))
    Q = np.zeros((horizon, n_states, n_actions))
    for t in reversed(range(horizon)):
        Q[t, :, :] = R[:, None] + T @ V[t + 1]  # raises for R of shape (S, A), as imitation
        V[t] = logsumexp(Q[t], axis=1)
    pi = np.exp(Q - V[:horizon, :, None])
    D = np.zeros((horizon + 1, n_states))
    D[0] = model.initial_state_dist
    for t in range(horizon):
        for a in range(n_actions):
            D[t + 1] += (D[t] * pi[t, :, a]) @ T[:, a, :]
    return V[:horizon], pi, D


def test_tabular_model_reproduces_soft_value_iteration():
    grid = mg.load_map("classroom", slip=0.2)
    cost = grid.cost({"step_length": 1.0, "water": 2.0})
    horizon, tau = 12, 0.7
    model = interop.to_tabular_model(grid, cost, horizon=horizon, temperature=tau)
    assert model.transition_matrix.shape == (21, 4, 21) and model.reward_matrix.shape == (21,)
    assert (model.state_dim, model.action_dim, model.n_states, model.n_actions) == (21, 4, 21, 4)
    V, pi, D = imitation_mce(model, horizon)
    solution = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, temperature=tau)
    np.testing.assert_allclose(V, -solution.values[:horizon] / tau, rtol=1e-12, atol=1e-12)
    live = ~grid.mdp.terminal
    np.testing.assert_allclose(pi[:, live], solution.policy[:, live], rtol=1e-10, atol=1e-12)
    visitation = mg.forward_visitation(grid.mdp, solution.policy)
    np.testing.assert_allclose(D, visitation.states, rtol=1e-10, atol=1e-12)
    # Without a temperature the goal's reward is 0, so imitation's soft backup adds log A
    # of entropy per step spent at the goal: not the same model.
    plain = interop.to_tabular_model(grid, cost / tau, horizon=horizon)
    V_plain, _, _ = imitation_mce(plain, horizon)
    goal = int(grid.goal_states[0])
    assert V_plain[0, goal] == pytest.approx(horizon * np.log(4))


def test_tabular_model_writes_state_rewards_and_action_rewards_only_when_needed():
    grid = mg.load_map("classroom", connectivity=8)
    state_cost = grid.cost({"water": 2.0})  # the same for every action of a state
    assert interop.to_tabular_model(grid, state_cost, horizon=5).reward_matrix.shape == (21,)
    step_cost = grid.cost({"step_length": 1.0})  # diagonals cost sqrt(2): depends on a
    model = interop.to_tabular_model(grid, step_cost, horizon=5)
    assert model.reward_matrix.shape == (21, 8)
    live = ~grid.mdp.terminal  # (a terminal state's cost is 0 after the import)
    np.testing.assert_array_equal(interop.from_tabular_model(model).cost[live], step_cost[live])


def test_float32_models_are_read_to_float32_precision():
    """seals' Random-v0 stores float32 rows that sum to 1 - 3e-8: rejected at 1e-9 before."""
    rng = np.random.default_rng(0)
    T = rng.dirichlet(np.ones(5), size=(5, 2)).astype(np.float32)
    assert np.abs(T.astype(np.float64).sum(axis=2) - 1).max() > 1e-9
    model = SimpleNamespace(
        transition_matrix=T, reward_matrix=np.zeros(5, np.float32), initial_state_dist=None
    )
    back = interop.from_tabular_model(model)
    np.testing.assert_allclose(back.mdp.to_dense().sum(axis=2), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_allclose(back.mdp.to_dense(), T, rtol=0, atol=1e-7)
    interop.TabularModel(T, np.zeros(5), np.full(5, 0.2))  # accepted as well
    T[0, 0, 0] += 1e-5
    with pytest.raises(ValueError, match=r"transition_matrix\[0, 0\] sums to"):
        interop.from_tabular_model(model)


def test_a_seals_environment_keeps_its_episode_limit():
    """seals' tabular environments declare the limit in their spec (or a TimeLimit), not
    in the model's horizon, which from_gymnasium used to read alone."""
    model = interop.to_tabular_model(mg.GridWorld.from_text("S.G"), np.ones(3))
    env = SimpleNamespace(
        **{
            k: getattr(model, k)
            for k in ("transition_matrix", "reward_matrix", "initial_state_dist")
        },
        horizon=None,
        spec=SimpleNamespace(max_episode_steps=3),
    )
    assert interop.from_gymnasium(env).horizon == 3
    env.horizon = 2
    assert interop.from_gymnasium(env).horizon == 2


def test_tabular_model_round_trip_and_hard_values():
    grid = mg.load_map("four-rooms", connectivity=8, slip=0.1)
    cost = grid.cost({"step_length": 1.0})
    model = interop.to_tabular_model(grid.mdp, cost, horizon=30)
    back = interop.from_tabular_model(model)
    assert back.horizon == 30
    assert_same_model(grid, cost, back)
    assert back.reachable.all()
    hard = mg.soft_value_iteration(grid.mdp, cost, horizon=30, temperature=0.0)
    values = np.zeros(grid.n_states)
    for _ in range(30):  # max-plus backup of the written model
        values = (model.reward_matrix + model.transition_matrix @ values).max(axis=1)
    np.testing.assert_allclose(values, -hard.values[0], rtol=0, atol=1e-9)
    for bad, match in [
        ({"temperature": 0.0}, "temperature == 0.0, must be > 0"),
        ({"horizon": 0}, "horizon == 0"),
    ]:
        with pytest.raises(ValueError, match=match):
            interop.to_tabular_model(grid, cost, **bad)
    with pytest.raises(TypeError, match="mdp must be a TabularMDP or a GridWorld"):
        interop.to_tabular_model("grid", cost)


def test_reads_a_seals_like_model():
    n_states, n_actions = 3, 2
    T = np.zeros((n_states, n_actions, n_states))
    T[:, 0, :] = [[0.5, 0.5, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]
    T[:, 1, :] = np.eye(n_states)
    R = np.zeros((n_states, n_actions, n_states))
    R[0, 0] = [2.0, 4.0, -np.inf]  # -inf on a probability-0 successor is harmless
    R[1, 0, 2] = -np.inf  # a certain -inf reward: a forbidden action

    class SealsLike:
        transition_matrix = T
        reward_matrix = R
        initial_state_dist = None  # seals: start in state 0
        horizon = 5

        def terminal(self, state, n_actions_taken):  # seals' method, not a mask
            return n_actions_taken >= self.horizon

    imported = interop.from_gymnasium(SealsLike())  # no P: read as a tabular model
    with pytest.raises(TypeError, match="initial= is for toy-text tables"):
        interop.from_gymnasium(SealsLike(), initial=[1.0, 0.0, 0.0])
    np.testing.assert_array_equal(imported.mdp.initial, [1.0, 0.0, 0.0])
    assert imported.horizon == 5 and not imported.mdp.terminal.any()
    np.testing.assert_array_equal(imported.cost, [[-3.0, 0.0], [np.inf, 0.0], [0.0, 0.0]])
    np.testing.assert_array_equal(imported.mdp.to_dense(), T)
    state_reward = SimpleNamespace(transition_matrix=T, reward_matrix=np.array([1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(
        interop.from_tabular_model(state_reward).cost, -np.array([[1.0] * 2, [2.0] * 2, [3.0] * 2])
    )
    with pytest.raises(ValueError, match=r"reward_matrix has shape \(2,\)"):
        interop.from_tabular_model(SimpleNamespace(transition_matrix=T, reward_matrix=np.ones(2)))
    with pytest.raises(ValueError, match=r"transition_matrix\[0, 1\] sums to 0.0"):
        interop.from_tabular_model(
            SimpleNamespace(
                transition_matrix=T * (np.arange(2) == 0)[None, :, None], reward_matrix=R
            )
        )
    with pytest.raises(TypeError, match="transition_matrix and reward_matrix attributes"):
        interop.from_tabular_model(SimpleNamespace(transition_matrix=T))


# ----------------------------------------------------------------- probe 3 regressions


def test_imported_mdps_and_tabular_models_stay_read_only_when_pickled_or_copied():
    """An unpickled or deep-copied ImportedMDP.cost or TabularModel.transition_matrix was
    writeable; the originals are read-only."""
    import copy
    import pickle

    imported = mg.from_gymnasium(gym.make("FrozenLake-v1"))
    grid = mg.GridWorld.from_text("S.w\n..G")
    model = interop.to_tabular_model(grid, grid.cost({"step_length": 1.0}), horizon=5)
    for original, names in (
        (imported, ("cost", "reachable")),
        (model, ("transition_matrix", "reward_matrix", "initial_state_dist", "terminal")),
    ):
        for twin in (pickle.loads(pickle.dumps(original)), copy.deepcopy(original)):
            for name in names:
                array = getattr(twin, name)
                np.testing.assert_array_equal(array, getattr(original, name))
                assert not array.flags.writeable, name
                with pytest.raises(ValueError, match="read-only"):
                    array.flat[0] = 7
    twin = pickle.loads(pickle.dumps(imported))
    assert not twin.mdp.probabilities.flags.writeable and twin.horizon == imported.horizon
    twin = copy.deepcopy(model)
    assert (twin.state_dim, twin.action_dim, twin.horizon) == (6, 4, 5)


def _thirds_env(probability):
    """From state 0, one action reaches states 0, 1 and 2 (terminal) with ``probability``
    each, the last with reward 1."""
    table = {
        0: {0: [(probability, 0, 0.0, False), (probability, 1, 0.0, False),
                (probability, 2, 1.0, True)]},
        1: {0: [(1.0, 1, 0.0, False)]},
        2: {0: [(1.0, 2, 0.0, True)]},
    }  # fmt: skip
    return FakeEnv(table, [1.0, 0.0, 0.0])


def test_from_gymnasium_reads_float32_probabilities_to_float32_precision():
    """Three float32(1/3) sum to 1.00000003 in float64: from_gymnasium rejected the table
    at a fixed 1e-9, while TabularMDP.from_dense accepts the same probabilities."""
    third = np.float32(1 / 3)
    assert abs(3 * float(third) - 1.0) > 1e-9
    imported = mg.from_gymnasium(_thirds_env(third))
    dense = np.zeros((3, 1, 3), np.float32)
    dense[0, 0] = third
    dense[1, 0, 1] = dense[2, 0, 2] = 1.0
    reference = mg.TabularMDP.from_dense(dense, [1.0, 0.0, 0.0], [False, False, True])
    np.testing.assert_allclose(imported.mdp.to_dense(), reference.to_dense(), rtol=0, atol=1e-15)
    np.testing.assert_allclose(imported.mdp.to_dense()[0, 0], 1 / 3, rtol=0, atol=1e-15)
    assert imported.cost[0, 0] == pytest.approx(-1 / 3, abs=1e-15)  # renormalised too
    assert imported.mdp.terminal.tolist() == [False, False, True]


def test_from_gymnasium_still_checks_float64_and_float32_rows():
    off = 1 / 3 + 1e-8  # Python floats: 1e-9, as before
    with pytest.raises(ValueError, match=r"P\[0\]\[0\] has probabilities summing to 1\.00000"):
        mg.from_gymnasium(_thirds_env(off))
    with pytest.raises(ValueError, match=r"P\[0\]\[0\] has probabilities summing to 1\.0000"):
        mg.from_gymnasium(_thirds_env(np.float32(1 / 3 + 1e-5)))  # beyond 8 float32 eps


def test_tabular_model_refuses_a_boolean_reward_matrix():
    T = np.zeros((2, 1, 2))
    T[:, 0, 0] = 1.0
    with pytest.raises(TypeError, match="reward_matrix holds booleans; a reward is a number"):
        interop.TabularModel(T, np.array([True, False]), [1.0, 0.0])
    with pytest.raises(TypeError, match="reward_matrix holds booleans"):
        interop.TabularModel(T, [True, False], [1.0, 0.0])


# ------------------------------------------- wrappers the table cannot show (probe 5)
def test_from_gymnasium_refuses_reward_observation_and_action_wrappers():
    """TransformReward(lambda r: 10 r - 1) was read as if absent: cost 0 where the wrapped
    environment pays 1."""
    from gymnasium.spaces import Discrete
    from gymnasium.wrappers import NormalizeReward, TransformObservation, TransformReward

    base = gym.make("FrozenLake-v1", is_slippery=False)
    wrapped = [
        (TransformReward(base, lambda r: 10 * r - 1), "TransformReward", "rewards"),
        (NormalizeReward(base), "NormalizeReward", "rewards"),
        (TransformObservation(base, lambda o: 15 - o, Discrete(16)), "TransformObservation",
         "observations"),
    ]  # fmt: skip
    for env, name, what in wrapped:
        with pytest.raises(
            ValueError, match=rf"^env is wrapped in {name}, which changes the {what}"
        ):
            mg.from_gymnasium(env)
    # the made environment's own wrappers (TimeLimit, OrderEnforcing, ...) pass silently
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        imported = mg.from_gymnasium(base)
    assert imported.horizon == 100


def test_from_gymnasium_warns_about_an_unknown_wrapper():
    class Noisy(gym.Wrapper):
        pass

    with pytest.warns(UserWarning, match="does not apply the wrapper Noisy"):
        imported = mg.from_gymnasium(Noisy(gym.make("FrozenLake-v1")))
    assert imported.mdp.n_states == 16


def test_wrapper_messages_name_what_is_read_and_chains_that_loop():
    """On a seals-style model the messages said "env.unwrapped.P", which it has not; a
    logging wrapper named ActionLogger was refused as changing the actions; a cyclic
    wrapper chain warned 100 times."""
    model = interop.to_tabular_model(mg.GridWorld.from_text("S.G"), np.ones(3))
    base = SimpleNamespace(
        **{
            k: getattr(model, k)
            for k in ("transition_matrix", "reward_matrix", "initial_state_dist")
        },
        horizon=None,
    )

    class RewardWrapper:  # stands in for gymnasium.RewardWrapper (matched by class name)
        def __init__(self, env):
            self.env, self.unwrapped = env, env

    class Scale(RewardWrapper):
        pass

    class ActionLogger:  # a plain wrapper with a telling name: warned, not refused
        def __init__(self, env):
            self.env, self.unwrapped = env, env

    with pytest.raises(ValueError, match=r"from env\.unwrapped's transition_matrix and rew"):
        interop.from_gymnasium(Scale(base))
    with pytest.warns(UserWarning, match=r"transition_matrix and reward_matrix and does not"):
        interop.from_gymnasium(ActionLogger(base))
    loop = ActionLogger(base)
    loop.env = ActionLogger(loop)
    loop.env.unwrapped = base
    loop.unwrapped = base
    with pytest.raises(ValueError, match=r"wrapper chain .* loops back on itself"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            interop.from_gymnasium(loop)
