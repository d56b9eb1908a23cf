"""``backend="auto"`` takes the compiled pass only where its encoding is compact."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import maxent_grid as mg
from maxent_grid import _auto, _kernels, dp  # (numba is in the dev extra: required here)


def _irregular(n_states=3000, n_actions=4, most=12, seed=0):
    """Random sparse dynamics: 1..most successors per (s, a), random probabilities."""
    rng = np.random.default_rng(seed)
    counts = rng.integers(1, most + 1, size=(n_states, n_actions))
    succ = np.arange(n_states)[:, None, None] + rng.integers(-30, 31, (n_states, n_actions, most))
    prob = np.where(np.arange(most) < counts[:, :, None], rng.random(succ.shape) + 0.01, 0.0)
    return mg.TabularMDP(succ % n_states, prob / prob.sum(2, keepdims=True), np.eye(n_states)[0])


def _with_hub(grid, n_hub=50):
    """``grid``'s MDP, except that its start state moves to one of ``n_hub`` random states."""
    mdp = grid.mdp
    n_states, n_actions, k = mdp.successors.shape
    succ = np.repeat(np.arange(n_states)[:, None, None], n_hub, axis=2).repeat(n_actions, 1)
    prob = np.zeros((n_states, n_actions, n_hub))
    succ[:, :, :k], prob[:, :, :k] = mdp.successors, mdp.probabilities
    hub = int(grid.start_states[0])
    succ[hub] = np.random.default_rng(0).choice(n_states, size=(n_actions, n_hub))
    prob[hub] = 1.0 / n_hub
    return mg.TabularMDP(succ, prob, mdp.initial, mdp.terminal)


@pytest.mark.parametrize("name", [info.name for info in mg.list_maps()])
def test_built_in_maps_suit_the_compiled_pass(name):
    assert _auto.compiled_pass_suits(mg.load_map(name).mdp)


@pytest.mark.parametrize(("connectivity", "slip"), [(4, 0.0), (4, 0.3), (8, 0.0), (8, 0.1)])
def test_random_grids_suit_the_compiled_pass(connectivity, slip):
    grid = mg.make_random_map((150, 150), rng=1, connectivity=connectivity, slip=slip)
    assert _auto.compiled_pass_suits(grid.mdp)


def test_padding_counts_distinct_successors_not_slots():
    """Cells that slip to any neighbour (8 slots per action, the same 8 successors) pad
    nothing: they were counted as 64 moves against a mean of 13.7, and the grid sent to
    numpy, which took 1.65 s against 0.82 s compiled (horizon 300, 150 x 150)."""
    grid = mg.make_random_map((60, 60), rng=0, connectivity=8, wall_density=0.0)
    mdp = grid.mdp
    n_states, n_actions, _ = mdp.successors.shape
    intended = mdp.successors[:, :, 0]
    succ = np.repeat(intended[:, :, None], n_actions, axis=2)
    prob = np.zeros((n_states, n_actions, n_actions))
    prob[:, :, 0] = 1.0
    ice = (np.random.default_rng(0).random(n_states) < 0.1) & ~mdp.terminal
    mix = np.full((n_actions, n_actions), 0.7 / (n_actions - 1))
    np.fill_diagonal(mix, 0.3)
    succ[ice] = intended[ice][:, None, :]
    prob[ice] = mix
    icy = mg.TabularMDP(succ, prob, mdp.initial, mdp.terminal)
    live = np.flatnonzero(~icy.terminal)
    counts = _auto.successor_counts(icy, live, chunk=100)  # several chunks
    expected = [np.unique(succ[s][prob[s] > 0]).size for s in live]
    np.testing.assert_array_equal(counts, expected)
    assert counts.max() <= 9 and ice.any()
    assert _auto.compiled_pass_suits(icy)


def test_irregular_dynamics_and_hubs_do_not():
    assert not _auto.compiled_pass_suits(_irregular())
    grid = mg.make_random_map((60, 60), rng=0, connectivity=8, slip=0.1)
    assert not _auto.compiled_pass_suits(_with_hub(grid))


@settings(max_examples=40, deadline=None)
@given(
    n_states=st.integers(1, 30),
    n_actions=st.integers(1, 4),
    k=st.integers(1, 4),
    seed=st.integers(0, 2**32 - 1),
)
def test_the_sample_never_counts_fewer_patterns_than_the_kernels(n_states, n_actions, k, seed):
    """The cheap count is an upper bound of the encoding's (so "compact" is never wrong)."""
    rng = np.random.default_rng(seed)
    succ = rng.integers(0, n_states, (n_states, n_actions, k))
    prob = rng.integers(0, 3, (n_states, n_actions, k)).astype(float)  # ties, zeros
    prob[:, :, 0] += 1.0
    terminal = rng.random(n_states) < 0.2
    mdp = mg.TabularMDP(succ, prob / prob.sum(2, keepdims=True), np.eye(n_states)[0], terminal)
    live = np.flatnonzero(~terminal)
    patterns = np.unique(_kernels.local_transitions(mdp).pattern[live]).size
    assert _auto.distinct_moves(mdp, live) >= patterns


@pytest.fixture
def record_compiled(monkeypatch):
    """Lower the work threshold and record whether the compiled pass ran."""
    calls = []
    real = _kernels.expected_visitation

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", 1)
    monkeypatch.setattr(_kernels, "expected_visitation", spy)
    return calls


def test_auto_runs_numpy_on_a_hub_and_agrees_with_numba(record_compiled):
    grid = mg.make_random_map((30, 30), rng=0, connectivity=8, slip=0.1)
    mdp = _with_hub(grid)
    cost = grid.cost({"step_length": 1.0})
    auto = mg.expected_visitation(mdp, cost, horizon=40)
    assert record_compiled == []
    compiled = mg.expected_visitation(mdp, cost, horizon=40, backend="numba")
    assert record_compiled == [1]
    np.testing.assert_allclose(auto.state_actions, compiled.state_actions, rtol=1e-12, atol=1e-15)


def test_auto_still_compiles_grids(record_compiled):
    grid = mg.make_random_map((30, 30), rng=0, connectivity=8, slip=0.1)
    mg.expected_visitation(grid.mdp, grid.cost({"step_length": 1.0}), horizon=40)
    assert record_compiled == [1]
