"""The compiled (numba) backend of ``expected_visitation`` agrees with the numpy one.

Every comparison is against ``backend="numpy"`` (itself tested against brute force
elsewhere) at ``rtol=1e-10``; the MDPs are small so that the whole module, JIT compile
included, runs in seconds (the kernels are cached on disk after the first run).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numba  # noqa: E402  (numba is in the dev extra: required here)
import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS, tiny_problems
from hypothesis import given

import maxent_grid as mg
from maxent_grid import _kernel_math, _kernels  # noqa: E402

RTOL = 1e-10


def assert_close(actual, desired, rtol=RTOL):
    """``rtol`` relative agreement; ``atol`` only at the scale of the array's rounding."""
    desired = np.asarray(desired)
    finite = np.isfinite(desired)
    scale = np.abs(desired[finite]).max(initial=1.0)
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=1e-14 * scale)


def both(mdp, cost, **kwargs):
    """``(numpy, numba)`` results; the blocked compiled pass is checked against numpy here
    too, where the numba result came from the single call of small problems."""
    ref = mg.expected_visitation(mdp, cost, backend="numpy", **kwargs)
    fast = mg.expected_visitation(mdp, cost, backend="numba", **kwargs)
    both.fast_store = _kernels.LAST_RUN["store"]  # which compiled pass gave `fast`
    if both.fast_store == "single call":
        with pytest.MonkeyPatch.context() as patch:
            patch.setattr(_kernels, "SINGLE_CALL_MAX_WORK", -1)
            blocked = mg.expected_visitation(mdp, cost, backend="numba", **kwargs)
        assert _kernels.LAST_RUN["store"] != "single call"
        assert_same(ref, blocked)
    return ref, fast


@pytest.fixture(params=["single call", "blocked"])
def compiled_pass(request, monkeypatch):
    """Run a test on each compiled pass: the single call that small problems take, and
    the blocked pass of large ones (forced by an empty single-call limit)."""
    if request.param == "blocked":
        monkeypatch.setattr(_kernels, "SINGLE_CALL_MAX_WORK", -1)
    return request.param


def assert_same(ref, fast, rtol=RTOL):
    assert_close(fast.state_actions, ref.state_actions, rtol)
    assert_close(fast.states, ref.states, rtol)
    assert_close(fast.values, ref.values, rtol)
    assert fast.horizon == ref.horizon
    assert fast.temperature == ref.temperature and fast.discount == ref.discount


def random_mdp(rng, n_states, n_actions, max_successors, n_terminal=0):
    """Random sparse dynamics (1..max_successors successors per pair) as a TabularMDP."""
    dense = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            k = rng.integers(1, max_successors + 1)
            succ = rng.choice(n_states, size=k, replace=False)
            dense[s, a, succ] = rng.dirichlet(np.ones(k))
    terminal = np.zeros(n_states, dtype=bool)
    terminal[rng.choice(n_states, size=n_terminal, replace=False)] = True
    initial = rng.random(n_states) * (rng.random(n_states) < 0.5)
    initial[0] += 1.0
    return mg.TabularMDP.from_dense(dense, initial / initial.sum(), terminal)


def feasible_inf_cost(rng, n_states, n_actions, fraction=0.3):
    """Costs with some +inf entries, at least one finite action in every state."""
    cost = rng.random((n_states, n_actions)) * 3.0
    forbid = rng.random(cost.shape) < fraction
    forbid[np.arange(n_states), rng.integers(0, n_actions, n_states)] = False
    cost[forbid] = np.inf
    return cost


# ------------------------------------------------------------------ random MDPs
@pytest.mark.parametrize("seed", range(6))
def test_random_mdps(seed):
    rng = np.random.default_rng(seed)
    n_states, n_actions = int(rng.integers(3, 30)), int(rng.integers(1, 6))
    mdp = random_mdp(rng, n_states, n_actions, max_successors=4, n_terminal=seed % 3)
    cost = feasible_inf_cost(rng, n_states, n_actions)
    horizon = int(rng.integers(1, 25))
    for temperature in (1.0, 0.3):
        for discount in (1.0, 0.9):
            ref, fast = both(mdp, cost, horizon=horizon, temperature=temperature, discount=discount)
            assert_same(ref, fast)


@pytest.mark.parametrize("temperature", [0.0, 1e-6, 1.0, 25.0])
def test_temperatures_on_a_random_mdp(temperature):
    rng = np.random.default_rng(11)
    mdp = random_mdp(rng, 25, 4, max_successors=3, n_terminal=2)
    cost = feasible_inf_cost(rng, 25, 4)
    if temperature == 0.0:
        cost = np.round(cost * 2) / 2  # many exact ties
    ref, fast = both(mdp, cost, horizon=17, temperature=temperature)
    assert_same(ref, fast)


def test_state_cost_and_terminal_cost():
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, 20, 3, max_successors=2, n_terminal=3)
    terminal_cost = rng.random(20) * 5
    terminal_cost[rng.random(20) < 0.3] = np.inf
    assert (mdp.terminal & np.isinf(terminal_cost)).any()
    # no start on a forbidden terminal state (a ValueError in both backends)
    initial = np.where(mdp.terminal & np.isinf(terminal_cost), 0.0, mdp.initial)
    ref, fast = both(
        mdp,
        rng.random(20),
        horizon=12,
        terminal_cost=terminal_cost,
        initial=initial / initial.sum(),
    )
    assert_same(ref, fast)


# ------------------------------------------------------------------------ grids
GRID = """
    S...#....
    .##.#.ww.
    ..w...#..
    #..#..#.G
"""


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("slip", [0.0, 0.1])
def test_grids(connectivity, slip):
    grid = mg.GridWorld.from_text(GRID, connectivity=connectivity, slip=slip)
    cost = grid.cost({"water": 4.0, "step_length": 1.0})
    for temperature in (0.0, 1e-6, 0.5):
        ref, fast = both(grid.mdp, cost, horizon=30, temperature=temperature)
        assert_same(ref, fast)


def test_must_reach_goal():
    grid = mg.GridWorld.from_text(GRID, connectivity=8, slip=0.0)
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    cost = grid.cost({"step_length": 1.0})
    start = grid.state_of(2, 7)  # near the goal: reaches it, where farther states cannot
    initial = np.eye(grid.n_states)[start]
    for temperature in (0.0, 1.0):
        ref, fast = both(
            grid.mdp, cost, horizon=6, temperature=temperature, terminal_cost=terminal_cost,
            initial=initial,
        )  # fmt: skip
        assert np.isinf(ref.values).any() and np.isfinite(ref.values[start])
        assert_same(ref, fast)


@pytest.mark.parametrize("tau", [0.0, 0.7])
@pytest.mark.parametrize("slip", [0.0, 0.1])
@pytest.mark.parametrize("block_size", [4, 16])
def test_goal_enforced_blocks_out_of_reach_are_skipped(slip, block_size, tau):
    """With ``+inf`` terminal costs (here: off the right third of the map), blocks that
    cannot reach a finite terminal cost in the remaining steps are filled with ``+inf``
    instead of computed: same results, fewer states computed (the counters show it)."""
    grid = mg.make_random_map((12, 30), rng=5, connectivity=8, slip=slip)
    cols = grid.cell_of(np.arange(grid.n_states))[:, 1]
    terminal_cost = np.where(cols >= 20, 0.0, np.inf)
    cost = grid.cost(np.linspace(0.5, 2.0, len(grid.feature_names)))
    horizon, gamma = 24, 0.95
    values = mg.soft_value_iteration(
        grid.mdp, cost, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
    ).values
    assert np.isinf(values[-3]).any() and np.isfinite(values[0]).any()
    initial = np.isfinite(values[0]) / np.isfinite(values[0]).sum()  # feasible starts
    kwargs = dict(horizon=horizon, terminal_cost=terminal_cost, temperature=tau, discount=gamma)
    ref = mg.expected_visitation(grid.mdp, cost, backend="numpy", initial=initial, **kwargs)
    stats: dict = {}
    fast_sa, fast_s, fast_v = _kernels.expected_visitation(
        grid.mdp, np.asarray(cost), terminal_cost, initial, horizon, tau, gamma,
        block_size=block_size, checkpoint_every=7, stats=stats,
    )  # fmt: skip
    assert_close(fast_sa, ref.state_actions)
    assert_close(fast_s, ref.states)
    assert_close(fast_v, ref.values)
    assert stats["backup"] < horizon * grid.n_states


def test_default_storage_keeps_values_when_they_all_fit():
    """``store=None``: every ``V_t`` when they fit the budget (one segment), the policies of
    each segment otherwise; both give the numpy result."""
    grid = mg.make_random_map((9, 13), rng=4, connectivity=8, slip=0.1)
    cost = np.asarray(grid.cost(np.linspace(0.5, 2.0, len(grid.feature_names))))
    ref = mg.expected_visitation(grid.mdp, cost, horizon=30, backend="numpy")
    tc, start = np.zeros(grid.n_states), grid.mdp.initial
    for budget, store in ((2**30, "values"), (8 * grid.n_states * 12, "policy")):
        stats: dict = {}
        sa, visits, values = _kernels.expected_visitation(
            grid.mdp, cost, tc, start, 30, 1.0, 1.0, budget_bytes=budget, stats=stats
        )
        assert stats["store"] == store
        assert (stats["segment"] == 30) == (store == "values")  # values: one segment
        assert_close(sa, ref.state_actions)
        assert_close(visits, ref.states)
        assert_close(values, ref.values)


def test_steps_to_finite_is_a_breadth_first_distance():
    """Against scipy's unweighted shortest paths on the reversed successor graph."""
    from scipy.sparse import csr_array
    from scipy.sparse.csgraph import dijkstra

    grid = mg.make_random_map((9, 11), rng=2, connectivity=4, slip=0.1)
    mdp = grid.mdp
    lay = _kernels.layout_of(mdp)
    rng = np.random.default_rng(0)
    finite = (rng.random(mdp.n_states) < 0.05) & ~mdp.terminal
    assert mdp.terminal.any()  # absorbing goal(s): they reach nothing
    distance = _kernels.steps_to_finite(lay.neighbours_t, lay.pattern, finite[lay.perm])[lay.inv]
    live = np.flatnonzero(~mdp.terminal)
    src = np.repeat(live, mdp.n_actions * mdp.successors.shape[2])
    dst = mdp.successors[live].ravel()
    keep = mdp.probabilities[live].ravel() > 0
    graph = csr_array((np.ones(keep.sum()), (src[keep], dst[keep])), shape=(mdp.n_states,) * 2)
    sources = np.flatnonzero(finite)
    expected = dijkstra(
        graph.T.tocsr(), directed=True, unweighted=True, indices=sources, min_only=True
    )
    reached = np.isfinite(expected)
    assert reached.any() and not reached.all()
    np.testing.assert_array_equal(distance[reached], expected[reached].astype(np.int64))
    assert np.all(distance[~reached] == _kernels.UNREACHED)


@pytest.mark.parametrize("horizon", [1, 2, 3])
def test_short_horizons(horizon):
    grid = mg.GridWorld.from_text(GRID, connectivity=8, slip=0.1)
    cost = grid.cost({"water": 4.0, "step_length": 1.0})
    ref, fast = both(grid.mdp, cost, horizon=horizon, discount=0.5)
    assert_same(ref, fast)


@pytest.mark.parametrize("checkpoint_every", [None, 1, 2, 7, 40, 1000])
def test_checkpoint_spacings(checkpoint_every):
    grid = mg.make_random_map((9, 13), rng=4, connectivity=8, slip=0.1)
    cost = grid.cost(np.linspace(0.5, 2.0, len(grid.feature_names)))
    ref, fast = both(grid.mdp, cost, horizon=40, discount=0.97, checkpoint_every=checkpoint_every)
    assert_same(ref, fast)


# ------------------------------------------------------ kernel-level options
@pytest.fixture(scope="module")
def medium():
    grid = mg.make_random_map((24, 30), rng=7, connectivity=8, slip=0.1)
    cost = grid.cost(np.linspace(0.5, 2.0, len(grid.feature_names)))
    ref = mg.expected_visitation(grid.mdp, cost, horizon=45, backend="numpy")
    return grid, cost, ref


@pytest.mark.parametrize(
    "options",
    [
        dict(store="values"),
        dict(store="values", checkpoint_every=6),
        dict(store="policy", checkpoint_every=6),
        dict(store="policy", budget_bytes=1),  # least-memory spacing
        dict(block_size=16),  # many blocks and chunks, colored scatter
        dict(block_size=16, scatter="private", checkpoint_every=5),
        dict(block_size=7, n_chunks=5, store="values", checkpoint_every=4),
        dict(block_size=1000, n_chunks=1),
    ],
)
def test_kernel_options(medium, options):
    grid, cost, ref = medium
    total_sa, total_s, values = _kernels.expected_visitation(
        grid.mdp, cost, np.zeros(grid.n_states), grid.mdp.initial, 45, 1.0, 1.0, **options
    )
    assert_close(total_sa, ref.state_actions)
    assert_close(total_s, ref.states)
    assert_close(values, ref.values)


def test_float32_policies_stay_within_1e_6(medium):
    # compiles the float32 kernel variants (about 20 s on a cold numba cache)
    grid, cost, ref = medium
    total_sa, total_s, values = _kernels.expected_visitation(
        grid.mdp, cost, np.zeros(grid.n_states), grid.mdp.initial, 45, 1.0, 1.0,
        policy_dtype=np.float32, checkpoint_every=9,
    )  # fmt: skip
    assert_close(values, ref.values)  # values never pass through float32
    np.testing.assert_allclose(total_sa, ref.state_actions, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(total_s, ref.states, rtol=1e-6, atol=1e-12)


def test_colored_schedule_is_chosen_for_grids_and_checked(medium):
    grid, _, _ = medium
    local = _kernels.local_transitions(grid.mdp)
    layout = _kernels.make_layout(local, block_size=16, n_chunks=8)
    assert layout.colored
    assert np.array_equal(np.sort(layout.perm), np.arange(grid.n_states))
    assert np.array_equal(layout.perm[layout.inv], np.arange(grid.n_states))
    assert layout.group_ptr[-1] == layout.group_pattern.size
    rng = np.random.default_rng(0)
    scrambled = random_mdp(rng, 64, 2, max_successors=3)
    with pytest.raises(ValueError, match="colored"):
        _kernels.make_layout(
            _kernels.local_transitions(scrambled), block_size=4, n_chunks=8, scatter="colored"
        )


@pytest.mark.parametrize("source", ["room 8", "room 4", "random map", "random MDP"])
def test_direct_groups_are_the_long_runs_of_neighbours(source):
    """A direct group is a run of one pattern whose neighbours are runs too, ``direct_min``
    states or more; every such maximal run is one (a state-by-state search finds the same
    states); the groups still partition each block into runs of one pattern."""
    rng = np.random.default_rng(7)
    mdp = {
        "room 8": lambda: open_map(8, 0.1).mdp,
        "room 4": lambda: open_map(4, 0.2).mdp,
        "random map": lambda: mg.make_random_map((30, 40), rng=2, connectivity=8, slip=0.1).mdp,
        "random MDP": lambda: random_mdp(rng, 300, 3, max_successors=3),
    }[source]()
    lay = _kernels.make_layout(_kernels.local_transitions(mdp), block_size=256, direct_min=16)
    nb = lay.neighbours_t.astype(np.int64)
    block = np.arange(lay.n_states) // lay.block_size
    follows = [
        i + 1 < lay.n_states
        and block[i + 1] == block[i]
        and lay.pattern[i + 1] == lay.pattern[i]
        and all(nb[m, i + 1] == nb[m, i] + 1 for m in range(nb.shape[0]))
        for i in range(lay.n_states)
    ]
    expected = np.zeros(lay.n_states, dtype=bool)
    i = 0
    while i < lay.n_states:  # maximal runs, by hand
        j = i
        while follows[j]:
            j += 1
        if j - i + 1 >= 16:
            expected[i : j + 1] = True
        i = j + 1
    got = np.zeros(lay.n_states, dtype=bool)
    g_block = np.repeat(np.arange(lay.n_blocks), np.diff(lay.group_ptr))
    lo = g_block * lay.block_size + lay.group_start
    hi = g_block * lay.block_size + lay.group_stop
    assert np.array_equal(lo[1:], hi[:-1]) and lo[0] == 0 and hi[-1] == lay.n_states
    for g in range(lay.group_pattern.size):
        assert (lay.pattern[lo[g] : hi[g]] == lay.group_pattern[g]).all()
        if lay.group_direct[g]:
            got[lo[g] : hi[g]] = True
            assert hi[g] - lo[g] >= 16
            assert (nb[:, lo[g] : hi[g]] == nb[:, lo[g], None] + np.arange(hi[g] - lo[g])).all()
    assert np.array_equal(got, expected)
    if source.startswith("room"):
        assert got.mean() > 0.5
    if source == "random MDP":
        assert not got.any()
    default = _kernels.make_layout(_kernels.local_transitions(mdp), block_size=256)
    widths = (default.group_stop - default.group_start)[default.group_direct]
    assert (widths >= _kernels.DIRECT_MIN).all()
    for bad in (1, 2.5, "16"):
        with pytest.raises(ValueError, match="direct_min .* must be an integer >= 2"):
            _kernels.make_layout(_kernels.local_transitions(mdp), direct_min=bad)


def test_local_transitions_reproduce_the_dynamics():
    rng = np.random.default_rng(5)
    mdp = random_mdp(rng, 15, 3, max_successors=4, n_terminal=2)
    local = _kernels.local_transitions(mdp)
    dense = np.zeros((15, 3, 15))
    live = np.flatnonzero(~mdp.terminal)
    for s in live:
        for m in range(local.neighbours.shape[1]):
            dense[s, :, local.neighbours[s, m]] += local.dense[local.pattern[s], m]
    np.testing.assert_allclose(dense[live], mdp.to_dense()[live], atol=1e-15)
    assert (local.pattern[mdp.terminal] == 0).all() and (local.pattern[live] > 0).all()


def test_gather_copies_neighbour_values_and_reports_infinite_ones():
    grid = mg.make_random_map((12, 15), rng=3, connectivity=8, slip=0.1)
    layout = _kernels.make_layout(_kernels.local_transitions(grid.mdp), block_size=64)
    nb_t = layout.neighbours_t
    n_nb, n_states = nb_t.shape
    rng = np.random.default_rng(5)
    values = rng.standard_normal(n_states)
    stride = 80
    s0, n = 64, 50
    workspace = np.full(n_nb * stride, -1.0)
    assert not _kernels._gather(nb_t, values, s0, n, workspace, stride)
    rows = workspace.reshape(n_nb, stride)
    np.testing.assert_array_equal(rows[:, :n], values[nb_t[:, s0 : s0 + n]])
    assert np.all(rows[:, n:] == -1.0)  # nothing written past the block
    target = nb_t[n_nb - 1, s0 + n - 1]  # the last value gathered
    values[target] = np.inf
    assert _kernels._gather(nb_t, values, s0, n, workspace, stride)
    values[target] = -np.inf  # only +inf (a forbidden successor) counts
    assert not _kernels._gather(nb_t, values, s0, n, workspace, stride)


@pytest.mark.parametrize("discount", [1.0, 0.95])
def test_compiled_q_is_the_numpy_q_bit_for_bit(discount):
    """The policy magnifies rounding in ``Q`` by ``1 / tau``, so the kernels compute ``Q``
    operation for operation as the numpy path does (no fused multiply-add, the same
    summation order): every finite entry is bit-identical, in wide runs of one pattern
    (vectorised) and in short ones (state by state)."""
    grid = mg.make_random_map((30, 40), rng=4, connectivity=8, slip=0.1)
    mdp = grid.mdp
    rng = np.random.default_rng(2)
    cost = rng.random((mdp.n_states, mdp.n_actions)) * 7.0
    values = rng.standard_normal(mdp.n_states) * 50.0
    values[rng.random(mdp.n_states) < 0.05] = np.inf
    matrix = mg.dp._operators(mdp)[0]
    expected = (matrix @ values).reshape(cost.shape) * discount + cost

    local = _kernels.local_transitions(mdp)
    layout = _kernels.make_layout(local, block_size=512, n_chunks=2)
    widths = layout.group_stop - layout.group_start
    assert widths.min() < _kernels.SMALL_GROUP <= widths.max()  # both code paths run
    cost_t = np.ascontiguousarray(cost[layout.perm].T)
    v_int = values[layout.perm]
    q = np.empty((mdp.n_actions, layout.block_size))
    workspace = np.empty(layout.neighbours_t.shape[0] * layout.block_size)
    vl = workspace.reshape((layout.neighbours_t.shape[0], layout.block_size))
    got = np.empty((mdp.n_actions, mdp.n_states))
    nz = (local.nz_ptr, local.nz_neighbour.view(np.uint32), local.nz_action.view(np.uint32))
    for b in range(layout.n_blocks):
        s0 = b * layout.block_size
        n = min(layout.block_size, mdp.n_states - s0)
        _kernels._gather(layout.neighbours_t, v_int, s0, n, workspace, layout.block_size)
        _kernels._q_block(
            cost_t, layout.group_ptr, layout.group_pattern, layout.group_start,
            layout.group_stop, *nz, local.nz_weight, discount, b, s0, n, vl, q,
        )  # fmt: skip
        got[:, s0 : s0 + n] = q[:, :n]
    live = ~mdp.terminal[layout.perm]
    want = expected[layout.perm].T[:, live]
    got = got[:, live]
    finite = np.isfinite(want)
    assert finite.mean() > 0.5
    assert np.array_equal(np.isfinite(got), finite)
    assert np.array_equal(got[finite].view(np.uint64), want[finite].view(np.uint64))


# ----------------------------------------------------- generated fused kernels
def test_fused_module_is_what_its_generator_writes():
    """``maxent_grid/_fused.py`` is generated: edit ``_fused_source.py`` and rerun it."""
    from pathlib import Path

    from maxent_grid import _fused, _fused_source

    assert Path(_fused.__file__).read_text() == _fused_source.render()
    assert _fused.SHAPES == _fused_source.SHAPES and _fused.STRIDE == _fused_source.STRIDE


def test_fused_kind_rules():
    kind = _kernels.fused_kind
    assert kind(8, 8, 1.0, 4096, 8) == 1 and kind(8, 6, 1e-6, 256, 8) == 1
    assert kind(4, 5, 1.0, 4096, 8) == 2 and kind(4, 3, 1.0, 64, 8) == 2
    assert kind(8, 9, 1.0, 4096, 8) == 0  # more neighbours than the kernel has
    assert kind(5, 5, 1.0, 4096, 8) == 0  # no kernel for 5 actions
    assert kind(8, 8, 0.0, 4096, 8) == 0  # the hard minimum: general path (its tie rule)
    assert kind(8, 8, 1.0, 8192, 8) == 0  # blocks larger than the workspace stride
    assert kind(8, 8, 1.0, 4096, 4) == 0  # float32 policies


#: Non-zero weights of each of the 8 actions in the ring MDP's three tables: a dense
#: kernel's table (5 each), one just past the sparse kernels' 3 (an action with 4), and a
#: sparse one whose actions have 1, 2 or 3 (padded).
RING_NON_ZEROS = ((5,) * 8, (3, 3, 4, 3, 2, 3, 1, 3), (1, 2, 3, 3, 2, 1, 3, 2))


def ring_mdp(n_states=600, seed=0):
    """8 actions over the 8 neighbours ``s - 3 .. s + 4`` of a ring, in three arcs of
    states, one per table of ``RING_NON_ZEROS`` (the arcs' borders fall inside blocks of
    128), with every 50th state terminal."""
    rng = np.random.default_rng(seed)
    offsets = np.arange(-3, 5)
    succ = (np.arange(n_states)[:, None, None] + offsets[None, None, :]) % n_states
    succ = np.broadcast_to(succ, (n_states, 8, 8)).copy()
    tables = np.zeros((3, 8, 8))
    for table, counts in zip(tables, RING_NON_ZEROS, strict=True):
        for a, k in enumerate(counts):
            table[a, rng.choice(8, k, replace=False)] = rng.dirichlet(np.ones(k))
    arc = np.arange(n_states) * 3 // n_states
    terminal = np.arange(n_states) % 50 == 7
    return mg.TabularMDP(succ, tables[arc], np.full(n_states, 1.0 / n_states), terminal)


def open_map(connectivity: int, slip: float) -> mg.GridWorld:
    """A 30 x 70 room with a pillar, a wall stub and a goal: long rows of interior cells,
    which the layout makes direct groups (runs whose neighbours are runs too)."""
    rows = [["."] * 70 for _ in range(30)]
    for r in range(8, 14):
        rows[r][20:26] = ["#"] * 6  # a pillar
    for r in range(18, 30):
        rows[r][45] = "#"  # a wall from the bottom edge
    rows[3][60] = "G"
    text = "\n".join("".join(row) for row in rows)
    return mg.GridWorld.from_text(text, connectivity=connectivity, slip=slip)


MAPS = {
    "8-connected, slip": lambda: mg.make_random_map((40, 50), rng=3, connectivity=8, slip=0.1).mdp,
    "8-connected open, slip": lambda: open_map(8, 0.1).mdp,
    "4-connected open, slip": lambda: open_map(4, 0.2).mdp,
    "8-connected": lambda: mg.make_random_map((40, 50), rng=3, connectivity=8, slip=0.0).mdp,
    "4-connected, slip": lambda: mg.make_random_map((40, 50), rng=3, connectivity=4, slip=0.2).mdp,
    "ring, dense and sparse": ring_mdp,
}


@pytest.mark.parametrize("source", MAPS)
@pytest.mark.parametrize("infinite", [False, True])
@pytest.mark.parametrize("want_policy", [False, True])
def test_fused_block_is_the_general_backup_bit_for_bit(source, infinite, want_policy):
    """One block by the generated kernels and by the general path (``_q_block`` then
    ``_softmin_block``): values and policy bit-identical, terminal states and forbidden
    actions (``+inf`` costs, some rows entirely) included.

    Grids have the sparse kernels' patterns only (at most 3 non-zero weights per action);
    the ring MDP has dense ones too, some blocks both.  With ``infinite`` two neighbour
    values are ``+inf`` (some blocks see one, others none): the sparse kernels compute
    those blocks (they never multiply a value by a zero weight), the dense ones must leave
    them to the general path."""
    mdp = MAPS[source]()
    local = _kernels.local_transitions(mdp)
    layout = _kernels.make_layout(local, block_size=128, n_chunks=2, direct_min=16)
    n_nb = layout.neighbours_t.shape[0]
    kind = _kernels.fused_kind(mdp.n_actions, n_nb, 0.3, layout.block_size, 8)
    assert kind != 0
    tables = _kernels.fused_tables(local, kind)
    sparse, fixed = tables[1][:, 0, 0] >= 0, tables[3]
    rng = np.random.default_rng(5)
    cost = rng.random((mdp.n_states, mdp.n_actions)) * 4.0 - 1.0
    cost[rng.random(cost.shape) < 0.1] = np.inf
    cost[rng.random(mdp.n_states) < 0.02] = np.inf  # no allowed action at all
    cost_t = np.ascontiguousarray(cost[layout.perm].T)
    v_next = rng.standard_normal(mdp.n_states) * 30.0  # in the layout's numbering
    if infinite:  # in the first block and the last (on the ring: dense, then sparse)
        v_next[[5, mdp.n_states - 40]] = np.inf
    terminal_cost = rng.random(mdp.n_states)
    stride = _kernels._workspace_stride(layout.block_size)
    nz = (local.nz_ptr, local.nz_neighbour.view(np.uint32), local.nz_action.view(np.uint32))
    scratch = [np.empty(layout.block_size) for _ in range(4)]
    counts = dict.fromkeys(
        ["terminal", "sparse", "sparse, infinite", "fixed", "direct", "dense", "left"], 0
    )
    widths = (layout.group_stop - layout.group_start).astype(np.int64)
    direct_fixed = layout.group_direct & fixed[layout.group_pattern]
    blocks_seeing = set()
    for b in range(layout.n_blocks):
        s0 = b * layout.block_size
        n = min(layout.block_size, mdp.n_states - s0)
        workspace = _kernels._workspace(n_nb, kind, tables, stride)
        vl = workspace[: n_nb * stride].reshape((n_nb, stride))
        seen = _kernels._gather(layout.neighbours_t, v_next, s0, n, workspace, stride)
        assert seen == np.isinf(v_next[layout.neighbours_t[:, s0 : s0 + n]]).any()
        if seen:
            blocks_seeing.add(b)
        pattern_b = layout.pattern[s0 : s0 + n]
        live = pattern_b != 0
        dense_b = live & ~sparse[pattern_b]
        fits = _kernels._fused_fits(tables, layout.group_ptr, layout.group_pattern, b, seen)
        assert fits == (not seen or not dense_b.any())
        if not fits:
            counts["left"] += n
            continue
        counts["dense"] += dense_b.sum()
        counts["sparse, infinite" if seen else "sparse"] += (live & sparse[pattern_b]).sum()
        counts["fixed"] += (live & fixed[pattern_b]).sum()
        q = np.empty((mdp.n_actions, layout.block_size))
        _kernels._q_block(
            cost_t, layout.group_ptr, layout.group_pattern, layout.group_start,
            layout.group_stop, *nz, local.nz_weight, 0.9, b, s0, n, vl, q,
        )  # fmt: skip
        values = scratch[3]
        _kernels._softmin_block(q, n, 0.3, *scratch[:3], values, want_policy)
        counts["terminal"] += (~live).sum()
        want_v = np.where(live, values[:n], terminal_cost[s0 : s0 + n])
        got_v = np.full(n, np.nan)
        got_pi = np.full((mdp.n_actions, n), np.nan)
        direct = _kernels._fused_block(
            kind, tables, cost_t, *(getattr(layout, f"group_{f}") for f in _kernels.GROUP_FIELDS),
            layout.neighbours_t, v_next, terminal_cost, 0.9, 0.3, b, s0, workspace, got_v, 0,
            got_pi, 0, want_policy,
        )  # fmt: skip
        in_block = slice(layout.group_ptr[b], layout.group_ptr[b + 1])
        assert direct == widths[in_block][direct_fixed[in_block]].sum()
        counts["direct"] += direct
        assert np.array_equal(got_v.view(np.uint64), want_v.view(np.uint64))
        if want_policy:
            want_pi = np.where(live, q[:, :n], 0.0)
            assert np.array_equal(got_pi.view(np.uint64), want_pi.view(np.uint64))
        else:
            assert np.isnan(got_pi).all()  # not touched
    assert counts["terminal"] > 0 and counts["sparse"] > 0
    assert 0 < len(blocks_seeing) < layout.n_blocks if infinite else not blocks_seeing
    if infinite:  # blocks of sparse patterns with infinite neighbour values: computed
        assert counts["sparse, infinite"] > 0
    if source == "ring, dense and sparse":  # dense blocks: by their kernel, or left alone
        assert counts["dense"] > 0
        assert counts["left"] > 0 if infinite else counts["left"] == 0
    else:
        assert sparse[1:].all() and counts["dense"] == counts["left"] == 0
    # the fixed kernels (interior cells of grids with slip) and the sparse ones both ran;
    # on the open maps, most fixed states in the direct kernels (their long interior rows)
    if source.endswith("slip"):
        assert 0 < counts["fixed"] < counts["sparse"] + counts["sparse, infinite"]
    else:
        assert counts["fixed"] == 0
    if "open" in source:
        assert 0.5 * counts["fixed"] < counts["direct"] < counts["fixed"]
    else:
        assert counts["direct"] <= counts["fixed"]


@pytest.mark.parametrize("kind", [1, 2])
@pytest.mark.parametrize("want_policy", [False, True])
def test_the_dispatcher_sends_flagged_patterns_to_the_fixed_kernels(kind, want_policy):
    """``_fused.run`` with ``fixed_p`` computes with the literal ``FIXED_SLOTS`` whatever
    ``slot_p`` says (so a flagged pattern does take the fixed kernel), bit for bit what the
    generic sparse kernel gives on those slots; without the flag it reads ``slot_p``."""
    fused = _kernels._fused
    n_actions, width_m = fused.SHAPES[kind - 1]
    table = np.array(fused.FIXED_SLOTS[(n_actions, width_m)], dtype=np.int64)
    other = np.ascontiguousarray(np.roll(table, 1, axis=0))  # action a gets a - 1's slots
    rng = np.random.default_rng(kind)
    n = 37  # four vectors of 8 and a remainder
    workspace = rng.uniform(-5.0, 5.0, (width_m + 1) * fused.STRIDE)
    workspace[width_m * fused.STRIDE :] = 0.0
    cost_t = rng.uniform(0.0, 2.0, (n_actions, n))
    weight = rng.uniform(0.1, 1.0, (n_actions, 3))
    weight /= weight.sum(axis=1, keepdims=True)
    dense = np.zeros((width_m, n_actions))
    results = {}
    for name, slot, fixed_p in (("flagged", other, True), ("generic", table, False),
                                ("unflagged", other, False)):  # fmt: skip
        values, policy = np.full(n, np.nan), np.full((n_actions, n), np.nan)
        fused.run(
            kind, want_policy, dense, slot, weight, np.bool_(fixed_p), cost_t, workspace,
            0, 0, n, 1.0, -1.0 / 0.7, 0.7, values, 0, policy, 0,
        )  # fmt: skip
        results[name] = (values, policy)
    flagged, generic, unflagged = results["flagged"], results["generic"], results["unflagged"]
    assert np.array_equal(flagged[0].view(np.uint64), generic[0].view(np.uint64))
    assert np.array_equal(flagged[1].view(np.uint64), generic[1].view(np.uint64))
    assert np.isfinite(flagged[0]).all() and not np.array_equal(flagged[0], unflagged[0])
    assert np.isfinite(flagged[1]).all() == want_policy  # untouched without the policy


def test_fixed_kernels_take_the_interior_cells_of_grids_with_slip():
    """``fused_tables(...)[3]`` flags exactly the patterns whose slots are the shape's
    ``FIXED_SLOTS``: on a grid with slip, those of the cells with all their neighbours free
    (and, 4-connected, those blocked only east or west); not corners or cells above a wall,
    and none without slip."""
    text = "\n".join(["." * 14] * 5 + ["......##......"] * 2 + ["." * 14] * 5)
    for connectivity, slip in ((8, 0.1), (4, 0.2), (8, 0.0), (4, 0.0)):
        grid = mg.GridWorld.from_text(text, connectivity=connectivity, slip=slip)
        local = _kernels.local_transitions(grid.mdp)
        kind = 1 if connectivity == 8 else 2
        _, slot, _, fixed = _kernels.fused_tables(local, kind)
        table = np.asarray(_kernels._fused.FIXED_SLOTS[_kernels._fused.SHAPES[kind - 1]])
        assert fixed.dtype == np.bool_ and fixed.shape == (slot.shape[0],)
        assert np.array_equal(fixed, (slot == table).all(axis=(1, 2)))
        pattern = local.pattern[[grid.state_of(r, c) for r, c in ((2, 2), (0, 0), (4, 6))]]
        if slip > 0:  # interior; a corner; above the wall (a wall to the east only would
            # do on a 4-connected grid: staying put is then the neighbour east, by number)
            assert fixed[pattern].tolist() == [True, False, False]
        else:
            assert not fixed.any()
    assert not _kernels.fused_tables(local, 0)[3].any()  # no generated kernel: none


@pytest.mark.parametrize("source", ["ring, dense and sparse", "4-connected, slip"])
def test_sparse_weights_list_each_actions_non_zeros_in_order(source):
    """``sparse_weights``: the non-zeros of each action by increasing neighbour, padded
    with weight 0 at the zero row ``M``; a pattern with a fourth non-zero in some action
    is marked -1 (the ring's second table has exactly one such action)."""
    mdp = MAPS[source]()
    local = _kernels.local_transitions(mdp)
    kind = 1 if mdp.n_actions == 8 else 2
    width = _kernels._fused.SHAPES[kind - 1][1]
    slot, weight = _kernels.sparse_weights(local, kind)
    assert slot.shape == weight.shape == (local.dense.shape[0], mdp.n_actions, 3)
    used = np.unique(local.pattern[~mdp.terminal])
    checked = {"dense": 0, "padded": 0, "full": 0}
    for p in used:
        by_neighbour = local.dense[p].T  # (A, M)
        if ((by_neighbour != 0).sum(axis=1) > 3).any():
            assert (slot[p] == -1).all() and (weight[p] == 0).all()
            checked["dense"] += 1
            continue
        for a in range(mdp.n_actions):
            nonzero = np.flatnonzero(by_neighbour[a])
            k = nonzero.size
            assert slot[p, a, :k].tolist() == nonzero.tolist()
            assert weight[p, a, :k].tolist() == by_neighbour[a, nonzero].tolist()
            assert (slot[p, a, k:] == width).all() and (weight[p, a, k:] == 0).all()
            checked["padded" if k < 3 else "full"] += 1
    assert checked["padded"] > 0 and checked["full"] > 0
    if source == "ring, dense and sparse":
        # the first two tables (5 per action; one action with 4) are dense, the third not
        counts = (local.dense[used] != 0).sum(axis=1).max(axis=1)  # (pattern,) max per action
        assert set(counts.tolist()) == {5, 4, 3}
        assert all((slot[p] == -1).all() == (counts[i] > 3) for i, p in enumerate(used))
    assert (_kernels.sparse_weights(local, 0)[0] == -1).all()  # no generated kernel


def test_workspace_has_the_zero_rows_the_fused_kernels_read():
    """Rows ``n_neighbours .. M`` of a block's workspace are zeros, row ``M`` included
    (the sparse kernels' padding), however dirty the memory it was made from; without a
    generated kernel it has only the gathered rows."""
    for connectivity, slip, kind, width in ((8, 0.1, 1, 8), (4, 0.0, 2, 5)):
        grid = mg.make_random_map((20, 24), rng=1, connectivity=connectivity, slip=slip)
        local = _kernels.local_transitions(grid.mdp)
        n_nb = local.neighbours.shape[1]
        tables = _kernels.fused_tables(local, kind)
        for _ in range(3):  # freed buffers of garbage, which np.empty may hand back
            garbage = np.full((width + 1) * 4096, np.nan)
            del garbage
            workspace = _kernels._workspace(n_nb, kind, tables, 4096)
            assert workspace.size == (width + 1) * 4096
            assert (workspace[n_nb * 4096 :] == 0.0).all()
        none = _kernels._workspace(n_nb, 0, _kernels.fused_tables(local, 0), 4096)
        assert none.size == n_nb * 4096
    assert n_nb < width  # a 4-connected grid without slip: fewer neighbours than the kernel


@pytest.mark.parametrize("room", [False, True])
@pytest.mark.parametrize(("connectivity", "slip"), [(8, 0.1), (4, 0.2)])
def test_fused_forward_step_is_the_general_one_bit_for_bit(connectivity, slip, room):
    """A forward step from a stored policy, with mass on every state: arrivals,
    ``total_sa``, visits and lost mass identical with and without the generated kernel.
    In the open room most states are in direct groups, scattered without an index."""
    if room:
        mdp = open_map(connectivity, slip).mdp
    else:
        mdp = mg.make_random_map((30, 40), rng=6, connectivity=connectivity, slip=slip).mdp
    local = _kernels.local_transitions(mdp)
    lay = _kernels.make_layout(local, block_size=256, direct_min=16)
    n_states, n_actions = mdp.n_states, mdp.n_actions
    rng = np.random.default_rng(3)
    policy = rng.random((n_actions, n_states)) * (rng.random((n_actions, n_states)) < 0.8)
    policy[:, rng.random(n_states) < 0.02] = 0.0  # rows with no allowed action lose mass
    policy = np.ascontiguousarray(policy / np.maximum(policy.sum(axis=0), 1e-300))
    arrive = rng.random(n_states)
    nz = (local.nz_ptr, local.nz_neighbour.view(np.uint32), local.nz_action.view(np.uint32))
    groups = tuple(getattr(lay, f"group_{f}") for f in _kernels.GROUP_FIELDS)
    steps = (lay.chunk_lo, lay.chunk_hi, lay.chunk_buffer, lay.phase_ptr, lay.phase_chunks)
    results = []
    for kind in (0, _kernels.fused_kind(n_actions, lay.neighbours_t.shape[0], 1.0, 256, 8)):
        out = np.zeros((lay.n_buffers, n_states))
        total_sa, visits = np.full((n_actions, n_states), 0.5), np.zeros(n_states)
        lost, done, direct = _kernels.forward_step(
            np.zeros((n_actions, n_states)), lay.neighbours_t, lay.pattern, *groups, *nz,
            local.nz_weight, 1.0, 1.0, np.zeros(1), policy, True, False, arrive, out,
            np.zeros(n_states), total_sa, visits, 0.9, *steps, lay.block_size, kind,
            _kernels.fused_tables(local, kind),
        )  # fmt: skip
        results.append((out, total_sa, visits, lost, done, direct, kind))
    (out0, sa0, v0, lost0, done0, direct0, _), (out1, sa1, v1, lost1, done1, direct1, kind) = (
        results
    )
    assert kind != 0 and lost0 > 0 and done0 == done1 == n_states
    widths = (lay.group_stop - lay.group_start).astype(np.int64)
    assert direct0 == direct1 == widths[lay.group_direct].sum()  # scattered without an index
    assert direct0 > 0.5 * n_states if room else direct0 < 0.5 * n_states
    assert np.array_equal(out0, out1) and np.array_equal(sa0, sa1) and np.array_equal(v0, v1)
    assert lost0 == lost1
    # recomputing the policy from V_{t+1}: with the generated kernels, only the direct groups
    # of the fixed slot table read no index (their gather is skipped too); without, none
    tables = _kernels.fused_tables(local, kind)
    v_next = rng.uniform(0.0, 5.0, n_states)
    cost_t = rng.uniform(0.5, 2.0, (n_actions, n_states))
    recomputed = []
    for k, table in ((0, _kernels.fused_tables(local, 0)), (kind, tables)):
        out = np.zeros((lay.n_buffers, n_states))
        total_sa, visits = np.zeros((n_actions, n_states)), np.zeros(n_states)
        lost, done, direct = _kernels.forward_step(
            cost_t, lay.neighbours_t, lay.pattern, *groups, *nz, local.nz_weight, 1.0, 0.5,
            v_next, np.zeros((1, 1)), False, False, arrive, out, np.zeros(n_states),
            total_sa, visits, 0.9, *steps, lay.block_size, k, table,
        )  # fmt: skip
        recomputed.append((out, total_sa, direct))
    direct_fixed = lay.group_direct & tables[3][lay.group_pattern]
    assert recomputed[0][2] == 0 and recomputed[1][2] == widths[direct_fixed].sum()
    assert (recomputed[1][2] > 0.5 * n_states) == room
    for a, b in zip(recomputed[0][:2], recomputed[1][:2], strict=True):
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))


@pytest.mark.parametrize(("connectivity", "slip"), [(8, 0.1), (4, 0.2)])
@pytest.mark.parametrize("store", ["values", "policy"])
def test_fused_kernels_change_no_bit_of_the_result(connectivity, slip, store):
    """The whole pass with and without the generated kernels: identical arrays, with
    ``+inf`` costs and a band of states forbidden at the horizon (``+inf`` terminal
    costs), so that some blocks see infinite neighbour values (on grids, the sparse
    kernels compute them: :func:`test_fused_block_is_the_general_backup_bit_for_bit`)."""
    grid = mg.make_random_map((30, 36), rng=8, connectivity=connectivity, slip=slip)
    mdp = grid.mdp
    rng = np.random.default_rng(1)
    cost = rng.uniform(0.5, 3.0, (mdp.n_states, mdp.n_actions))
    cost[rng.random(cost.shape) < 0.05] = np.inf
    cols = grid.cell_of(np.arange(grid.n_states))[:, 1]
    terminal_cost = np.where((cols >= 12) & (cols < 16), np.inf, 0.0)
    assert_fused_changes_no_bit(mdp, cost, terminal_cost, 120, store, checkpoint_every=9)


@pytest.mark.parametrize("connectivity", [8, 4])
@pytest.mark.parametrize("store", ["values", "policy"])
def test_direct_groups_change_no_bit_of_the_result(connectivity, store, monkeypatch):
    """The same in the open room, whose interior rows are direct groups (runs of 16 or
    more here): the direct kernels and the scatter by offset give the general path's bits,
    and the pass reports the states that read no neighbour index."""
    monkeypatch.setattr(_kernels, "DIRECT_MIN", 16)
    grid = open_map(connectivity, 0.1 if connectivity == 8 else 0.2)
    mdp = grid.mdp
    rng = np.random.default_rng(4)
    cost = rng.uniform(0.5, 3.0, (mdp.n_states, mdp.n_actions))
    cost[rng.random(cost.shape) < 0.05] = np.inf
    cols = grid.cell_of(np.arange(grid.n_states))[:, 1]
    edge = 60 if connectivity == 8 else 25  # (4 moves with slip spread the +inf values)
    terminal_cost = np.where(cols >= edge, 0.0, np.inf)  # far from it, +inf values mid-way
    counts = assert_fused_changes_no_bit(mdp, cost, terminal_cost, 90, store, 9)
    computed = sum(counts[k] for k in ("backup", "backup_policy", "forward", "forward_stored"))
    assert 0.5 * computed < counts["direct"] < computed


def test_scatter_adds_in_neighbour_then_state_order():
    """``_scatter`` adds a block's flows neighbour row by neighbour row, state by state
    within a row, whether the states are in direct groups (added by offset) or not (by
    index): the order a plain loop over ``(m, j)`` gives, bit for bit.  Flows of very
    different sizes make any other order change the sums' bits."""
    grid = open_map(8, 0.1)
    lay = _kernels.make_layout(_kernels.local_transitions(grid.mdp), block_size=256, direct_min=16)
    nb = lay.neighbours_t
    rng = np.random.default_rng(11)
    groups = (lay.group_ptr, lay.group_start, lay.group_stop, lay.group_direct)
    n_direct = 0
    for b in range(lay.n_blocks):
        s0 = b * lay.block_size
        n = min(lay.block_size, lay.n_states - s0)
        flow = np.exp(rng.uniform(-30.0, 30.0, (nb.shape[0], n)))  # magnitudes 1e-13 .. 1e13
        start = rng.uniform(0.0, 1.0, lay.n_states)
        got = start.copy()
        n_direct += _kernels._scatter(nb, *groups, b, s0, flow, got)
        want = start.copy()
        for m in range(nb.shape[0]):
            for j in range(n):
                want[nb[m, s0 + j]] += flow[m, j]
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64))
    widths = (lay.group_stop - lay.group_start).astype(np.int64)
    assert n_direct == widths[lay.group_direct].sum() > 0.5 * lay.n_states


def test_streamed_bytes_follow_the_documented_model():
    """The byte model of ``streamed_bytes`` term by term (8 actions, 8 neighbours): a
    backup 8 A + 4 M + 28 = 124 bytes per state, 64 more storing a float64 policy; a forward
    step 16 A + 4 M + 20 = 180 plus the policy read (64) or its recomputation (8 A + 8 = 72);
    36 bytes per state and step; 4 M = 32 fewer per state that reads no neighbour index.
    A whole pass reports exactly that for its counters."""
    zero = dict.fromkeys(("backup", "backup_policy", "forward", "forward_stored", "steps"), 0)
    one = {**zero, "direct": 0}
    for key, size in (("backup", 124), ("backup_policy", 188), ("forward_stored", 244),
                      ("forward", 252), ("steps", 36 * 10)):  # fmt: skip
        assert _kernels.streamed_bytes({**one, key: 1}, 10, 8, 8, 8) == size
    assert _kernels.streamed_bytes({**one, "backup": 1, "direct": 1}, 10, 8, 8, 8) == 124 - 32
    assert _kernels.streamed_bytes({**one, "backup_policy": 1}, 10, 8, 8, 4) == 124 + 32
    grid = open_map(8, 0.1)
    cost = np.ones((grid.n_states, 8))
    _kernels.expected_visitation(
        grid.mdp, cost, np.zeros(grid.n_states), grid.mdp.initial, 40, 1.0, 1.0,
        store="policy", checkpoint_every=7, block_size=256,
    )  # fmt: skip
    c = _kernels.LAST_RUN
    assert c["steps"] == 40 and c["backup"] > 0 and c["backup_policy"] > 0
    by_hand = (124 * c["backup"] + 188 * c["backup_policy"] + 244 * c["forward_stored"]
               + 36 * grid.n_states * c["steps"] - 32 * c["direct"])  # fmt: skip
    assert c["bytes"] == by_hand


def assert_fused_changes_no_bit(mdp, cost, terminal_cost, horizon, store, checkpoint_every):
    """The pass with and without the generated kernels (temperature 0.7, discount 0.97),
    from the states whose ``V_0`` is finite, when ``+inf`` values reach the middle of the
    horizon: the same arrays to the bit, and the numpy backend's visitation.  Returns the
    counters of the pass with the generated kernels (``LAST_RUN``)."""
    values = mg.soft_value_iteration(
        mdp, cost, horizon=horizon, temperature=0.7, terminal_cost=terminal_cost
    ).values
    assert np.isinf(values[horizon // 2]).any() and np.isfinite(values[0]).mean() > 0.5
    initial = np.isfinite(values[0]) / np.isfinite(values[0]).sum()
    args = (mdp, cost, terminal_cost, initial, horizon, 0.7, 0.97)
    kwargs = dict(store=store, checkpoint_every=checkpoint_every, block_size=128)
    fused = _kernels.expected_visitation(*args, **kwargs)
    counts = dict(_kernels.LAST_RUN)
    general = _kernels.expected_visitation(*args, fused=False, **kwargs)
    for a, b in zip(fused, general, strict=True):
        assert np.array_equal(a.view(np.uint64), b.view(np.uint64))  # -0.0 is not 0.0
    ref = mg.expected_visitation(
        mdp, cost, horizon=horizon, temperature=0.7, discount=0.97,
        terminal_cost=terminal_cost, initial=initial, backend="numpy",
    )  # fmt: skip
    assert_close(fused[0], ref.state_actions)
    return counts


def room_with_dense_cells() -> mg.TabularMDP:
    """The open room (8-connected, slip 0.1) with a few cells whose every action also slips
    to a fourth neighbour: 4 non-zero weights per action, which only the dense kernel
    computes (it multiplies every neighbour value, so it must not see ``+inf`` ones), in
    blocks that also hold direct groups."""
    grid = open_map(8, 0.1)
    mdp = grid.mdp
    succ = np.concatenate([mdp.successors, mdp.successors[:, :, :1]], axis=2)
    prob = np.concatenate([mdp.probabilities, np.zeros((mdp.n_states, 8, 1))], axis=2)
    for r, c in ((5, 10), (5, 33), (5, 50), (20, 12), (20, 30), (25, 60), (15, 66)):
        s = grid.state_of(r, c)
        succ[s, :, 3] = grid.state_of(r + 1, c + 1)  # every action may slip south-east
        prob[s, :, :3] *= 0.9
        prob[s, :, 3] = 0.1
    return mg.TabularMDP(succ, prob, mdp.initial, mdp.terminal)


@pytest.mark.parametrize("store", ["values", "policy"])
def test_dense_patterns_beside_direct_groups_see_infinite_values(store, monkeypatch):
    """Blocks whose direct groups skip the gather and whose other states need the dense
    kernel: when a gathered neighbour value is ``+inf`` the block must go to the general
    path (``_gather_groups`` reports it), and the pass gives the general path's bits."""
    monkeypatch.setattr(_kernels, "DIRECT_MIN", 16)
    mdp = room_with_dense_cells()
    local = _kernels.local_transitions(mdp)
    kind = _kernels.fused_kind(8, local.neighbours.shape[1], 0.7, 128, 8)
    slot = _kernels.fused_tables(local, kind)[1]
    assert (slot[1:, 0, 0] < 0).sum() >= 1  # dense patterns exist
    rows = np.arange(mdp.n_states) // 70  # (rows 0-7 have no wall: 70 states each)
    terminal_cost = np.where(rows <= 2, 0.0, np.inf)  # +inf values sweep up the room
    rng = np.random.default_rng(6)
    cost = rng.uniform(0.5, 3.0, (mdp.n_states, mdp.n_actions))
    counts = assert_fused_changes_no_bit(mdp, cost, terminal_cost, 60, store, 9)
    assert counts["direct"] > 0


@pytest.mark.parametrize("store", ["values", "policy"])
def test_fused_kernels_change_no_bit_on_dense_and_sparse_patterns(store):
    """The same on the ring MDP, whose blocks mix dense and sparse kernels' patterns, with
    an arc of states forbidden at the horizon: blocks of dense patterns that see ``+inf``
    take the general path, the others the generated kernels."""
    mdp = ring_mdp()
    rng = np.random.default_rng(2)
    cost = rng.uniform(0.5, 3.0, (mdp.n_states, mdp.n_actions))
    cost[rng.random(cost.shape) < 0.05] = np.inf
    terminal_cost = np.where(np.arange(mdp.n_states) % 200 < 30, np.inf, 0.0)
    assert_fused_changes_no_bit(mdp, cost, terminal_cost, 60, store, checkpoint_every=7)


# ---------------------------------------------------------- the single-call pass
def test_single_call_is_taken_by_small_problems_only():
    grid = mg.GridWorld.from_text(GRID, connectivity=8, slip=0.1)
    cost = grid.cost({"step_length": 1.0})
    assert _kernels.single_call_fits(grid.mdp, 20)
    mg.expected_visitation(grid.mdp, cost, horizon=20, backend="numba")
    assert _kernels.LAST_RUN["store"] == "single call"
    assert _kernels.LAST_RUN["segment"] == 20 and _kernels.LAST_RUN["bytes"] > 0
    longest = _kernels.SINGLE_CALL_MAX_WORK // (grid.n_states * grid.n_actions)
    assert _kernels.single_call_fits(grid.mdp, longest)
    assert not _kernels.single_call_fits(grid.mdp, longest + 1)
    wide = mg.GridWorld.from_text("\n".join(["S" + "." * 299] + ["." * 300] * 109), connectivity=8)
    assert wide.n_states * wide.n_actions > _kernels.SINGLE_CALL_MAX_PAIRS
    assert not _kernels.single_call_fits(wide.mdp, 1)  # large grid, short horizon: blocked
    assert "_single_call_operators" not in wide.mdp.__dict__  # and nothing built for it
    # any layout or storage option asks for the blocked pass
    _kernels.expected_visitation(
        grid.mdp, np.asarray(cost), np.zeros(grid.n_states), grid.mdp.initial, 20, 1.0, 1.0,
        block_size=16,
    )  # fmt: skip
    assert _kernels.LAST_RUN["store"] != "single call"


def test_single_call_operators_are_the_transition_tensor():
    """The padded action-major ``P`` and ``P^T`` hold exactly the dense tensor's entries,
    also for an MDP whose rows have very different numbers of successors."""
    rng = np.random.default_rng(3)
    mdp = random_mdp(rng, 12, 3, max_successors=3, n_terminal=2)
    dense = mdp.to_dense()
    dense[5, 1] = rng.dirichlet(np.ones(12))  # one row with every state as successor
    mdp = mg.TabularMDP.from_dense(dense, mdp.initial, mdp.terminal)
    assert _kernels.single_call_fits(mdp, 9)
    q_index, q_weight, d_index, d_weight, terminal = _kernels._single_call_operators(mdp)
    n_states, n_actions = mdp.n_states, mdp.n_actions
    assert q_index.shape[0] == 12 and (q_index == n_states).any()  # padded to the zero slot
    rebuilt = np.zeros((n_actions * n_states, n_states + 1))
    rows = np.broadcast_to(np.arange(n_actions * n_states), q_index.shape)
    np.add.at(rebuilt, (rows, q_index), q_weight)
    np.testing.assert_array_equal(rebuilt[:, n_states], 0.0)
    forward = rebuilt[:, :n_states].reshape(n_actions, n_states, n_states).transpose(1, 0, 2)
    np.testing.assert_allclose(forward, dense, rtol=0, atol=1e-16)
    arrivals = np.zeros((n_states, n_actions * n_states + 1))
    cols = np.broadcast_to(np.arange(n_states), d_index.shape)
    np.add.at(arrivals, (cols, d_index), d_weight)
    np.testing.assert_array_equal(arrivals[:, -1], 0.0)
    by_pair = arrivals[:, :-1].reshape(n_states, n_actions, n_states)  # [s', a, s]
    np.testing.assert_allclose(by_pair.transpose(2, 1, 0), dense, rtol=0, atol=1e-16)
    np.testing.assert_array_equal(terminal, np.flatnonzero(mdp.terminal))
    cost = feasible_inf_cost(rng, n_states, n_actions)
    for temperature in (0.0, 0.4):
        ref, fast = both(mdp, cost, horizon=9, temperature=temperature, discount=0.95)
        assert_same(ref, fast)


def test_single_call_refuses_operators_that_padding_would_blow_up():
    """A "reset" state that every pair can reach pads each row of ``P^T`` to its in-degree:
    such an MDP takes the blocked pass, with the same results."""
    n_states, n_actions = 60, 4
    dense = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        dense[s, :, (s + 1) % n_states] = 0.9
        dense[s, :, 0] += 0.1
    mdp = mg.TabularMDP.from_dense(dense, np.eye(n_states)[3])
    assert not _kernels.single_call_fits(mdp, 10)
    cost = np.linspace(1.0, 2.0, n_states * n_actions).reshape(n_states, n_actions)
    ref, fast = both(mdp, cost, horizon=10)
    assert _kernels.LAST_RUN["store"] != "single call"
    assert_same(ref, fast)
    with pytest.raises(ValueError, match="too large"):
        _kernels.expected_visitation(
            mdp, cost, np.zeros(n_states), mdp.initial, 10, 1.0, 1.0, single_call=True
        )


@PROPERTY_SETTINGS
@given(tiny_problems())
def test_both_compiled_passes_match_numpy_on_random_tiny_problems(problem):
    """Random tiny MDPs with terminal states, ``+inf`` costs and terminal costs, at the
    drawn temperature and at 0, undiscounted and discounted."""
    mdp = mg.TabularMDP.from_dense(problem.P, problem.initial, problem.terminal)
    for temperature in (problem.temperature, 0.0):
        for discount in (1.0, 0.8):
            kwargs = dict(
                horizon=problem.horizon, temperature=temperature, discount=discount,
                terminal_cost=problem.terminal_cost,
            )  # fmt: skip
            ref, fast = both(mdp, problem.cost, **kwargs)
            assert both.fast_store == "single call"  # and both() checked the blocked pass
            assert_same(ref, fast)


@pytest.mark.parametrize("temperature", [1e-6, 1.0])
def test_single_call_values_are_the_blocked_pass_values_bit_for_bit(temperature):
    """Both compiled passes sum ``Q`` as the numpy path does and share the softmin, so
    ``V_0`` agrees to the bit; the visitation agrees to rounding (other summation orders)."""
    grid = mg.make_random_map((12, 15), rng=2, connectivity=8, slip=0.1)
    cost = grid.cost(np.linspace(0.5, 2.0, len(grid.feature_names)))
    args = (grid.mdp, np.asarray(cost), np.zeros(grid.n_states), grid.mdp.initial, 40)
    single = _kernels.expected_visitation(*args, temperature, 0.97, single_call=True)
    blocked = _kernels.expected_visitation(*args, temperature, 0.97, single_call=False)
    np.testing.assert_array_equal(single[2], blocked[2])
    assert_close(single[0], blocked[0], rtol=1e-12)
    assert_close(single[1], blocked[1], rtol=1e-12)


def test_plan_segments():
    assert _kernels.plan_segments(50, 10, 80, budget_bytes=1 << 30) == 50  # everything fits
    k = _kernels.plan_segments(2000, 10**6, 8 * 10**6 * 8, budget_bytes=1 << 30)
    assert 1 <= k < 2000
    assert _kernels.plan_segments(100, 1000, 8000, budget_bytes=1) == 10  # least memory


def test_plan_segments_takes_least_memory_unless_everything_fits():
    """Short of storing everything, a longer segment recomputes as much and only costs
    memory: the segment of least memory, by a brute-force search over the same model."""
    horizon, n_states, per_step = 1322, 230686, 4 * 230686 * 8  # terrain-512's policies

    def need(k):
        return 8 * n_states * (-(-horizon // k) + 3) + k * per_step

    best = min(range(1, horizon + 1), key=need)
    budget = 1536 * 2**20
    assert need(best) < need(best + 100) <= budget  # longer segments would fit too
    assert _kernels.plan_segments(horizon, n_states, per_step, budget_bytes=budget) == best
    everything = need(horizon)
    assert _kernels.plan_segments(horizon, n_states, per_step, budget_bytes=everything) == horizon


# --------------------------------------------------------------- primitives
def test_exp_and_log_primitives_are_accurate():
    @numba.njit(error_model="numpy")
    def exps(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = _kernel_math.exp_nonpositive(x[i])
        return out

    @numba.njit(error_model="numpy")
    def logs(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = _kernel_math.log_normal(x[i])
        return out

    # dense enough to see a one-ulp error in a table entry (the worst case, 1.91 ulp at
    # x = -544.2071801371444, comes from the entry 2**(3/4)), and the points near the flush
    x = np.concatenate(
        [-np.geomspace(1e-300, 745.0, 20001), np.linspace(-745.0, -700.0, 4501)]
        + [-np.random.default_rng(0).uniform(0.0, 708.3, 1_000_000), [-544.2071801371444]]
        + [[0.0, -0.0, -np.inf, -800.0]]
    )
    got = exps(x)
    # The reference: exp in extended precision where numpy has it (x86: 64-bit mantissa),
    # so that its own rounding (numpy's float64 exp is off by up to 0.7 ulp) does not count.
    wide = np.finfo(np.longdouble).precision > np.finfo(np.float64).precision
    ref = np.exp(x.astype(np.longdouble)) if wide else np.exp(x)
    ulp = np.spacing(ref.astype(np.float64)).astype(ref.dtype)
    error = np.abs(got.astype(ref.dtype) - ref) / np.where(ulp > 0, ulp, 1)
    allowed = 2.0 if wide else 3.0
    computed = x >= -708.30  # exp(x) > 2**-1021.875 (x > -708.3098): to 2 ulp
    flushed = x < -708.32  # below: 0, never a (slow) subnormal number
    assert computed.sum() > 1_000_000 and flushed.sum() > 3000
    assert error[computed].max() <= allowed
    assert np.all(got[flushed] == 0.0)
    edge = ~computed & ~flushed
    assert np.all((got[edge] == 0.0) | (error[edge] <= allowed))
    assert np.all((got == 0.0) | (got >= np.finfo(np.float64).tiny))
    assert got[-2] == 0.0 and got[-1] == 0.0 and got[-4] == 1.0
    y = np.concatenate([np.geomspace(1e-300, 1e300, 20001), np.linspace(1, 8, 10001)])
    np.testing.assert_allclose(logs(y), np.log(y), rtol=5e-16, atol=5e-16)


# ------------------------------------------------------------------- errors
@pytest.mark.parametrize("block_size", [2, 64, None])
def test_goal_out_of_reach_raises_like_numpy(block_size):
    """A start too far from an enforced goal: the skipped (filled) blocks give the same
    error as the numpy path, naming the start (``block_size=None``: the single call)."""
    grid = mg.GridWorld.from_text("S......G", connectivity=4)
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    cost = grid.cost({"step_length": 1.0})
    start = grid.state_of(0, 0)
    # one exception type from both backends (numpy raised a plain ValueError)
    with pytest.raises(mg.StuckMassError, match="no allowed action") as reference:
        mg.expected_visitation(
            grid.mdp, cost, horizon=5, terminal_cost=terminal_cost, backend="numpy"
        )
    for tau in (0.0, 1.0):
        with pytest.raises(mg.StuckMassError, match="no allowed action") as info:
            _kernels.expected_visitation(
                grid.mdp, np.asarray(cost), terminal_cost, grid.mdp.initial, 5, tau, 1.0,
                block_size=block_size,
            )  # fmt: skip
        assert f"[{start}]" in str(info.value) and f"[{start}]" in str(reference.value)


def test_stuck_mass_raises_like_numpy(compiled_pass):
    grid = mg.GridWorld.from_text("S.#\n..G", connectivity=4)
    cost = grid.cost({"step_length": 1.0})
    cost[grid.state_of(0, 0)] = np.inf  # no allowed action at the start
    messages = []
    for backend in ("numpy", "numba"):
        with pytest.raises(ValueError, match="no allowed action") as info:
            mg.expected_visitation(grid.mdp, cost, horizon=4, backend=backend)
        messages.append(str(info.value))
    assert messages[0] == messages[1]


def test_lost_mass_tolerance_is_the_same_in_both_backends(compiled_pass):
    """Mass between 1e-9 and 1e-8 at a dead end used to raise in one backend only."""
    P = np.zeros((2, 1, 2))
    P[0, 0, 0] = P[1, 0, 1] = 1.0
    cost = np.array([[0.0], [np.inf]])  # state 1 has no allowed action
    for lost, raises in ((5e-9, True), (5e-10, False)):
        mdp = mg.TabularMDP.from_dense(P, [1.0 - lost, lost])
        for backend in ("numpy", "numba"):
            if raises:
                with pytest.raises(ValueError, match="no allowed action"):
                    mg.expected_visitation(mdp, cost, horizon=3, backend=backend)
            else:
                ev = mg.expected_visitation(mdp, cost, horizon=3, backend=backend)
                assert_close(ev.states, [4.0 * (1.0 - lost), lost])


@pytest.mark.parametrize(
    "dead, other", [(1.00000002e-9, 0.0), (9.999999270344555e-10, 0.176), (1.0e-9, 0.3)]
)
def test_backends_agree_on_dead_end_mass_at_the_tolerance(dead, other, compiled_pass):
    """Mass within rounding of the 1e-9 tolerance on a dead end: numpy computed the lost
    mass by cancellation (1e-9 came out as 9.9999997e-10) and disagreed with the compiled
    backend on whether to raise.  Every backend now sums the mass on dead rows directly."""
    P = np.zeros((3, 1, 3))
    P[:, :, 2] = 1.0  # everything moves to the terminal state 2; state 1 is a dead end
    cost = np.array([[1.0], [np.inf], [1.0]])
    mdp = mg.TabularMDP.from_dense(P, [1.0 - dead - other, dead, other], [False, False, True])
    raises = dead > mg.dp.LOST_MASS_TOLERANCE
    for backend in ("numpy", "numba"):
        if raises:
            with pytest.raises(mg.StuckMassError, match="no allowed action"):
                mg.expected_visitation(mdp, cost, horizon=1, backend=backend)
            assert backend == "numpy" or not _kernels.LAST_RUN  # no stale description
        else:
            mg.expected_visitation(mdp, cost, horizon=1, backend=backend)


def test_backends_sum_dead_end_mass_in_one_order():
    """Twelve dead ends sharing 1e-9 of mass: the blocked pass summed it per chunk in its
    own state order and, for about one mass vector in six, decided differently from numpy
    and the single call on whether to raise.  All three now add it in state order."""
    grid = mg.make_random_map((30, 30), 0, connectivity=4, wall_density=0.1)
    mdp = grid.mdp
    cost = np.array(grid.cost(np.ones(len(grid.feature_names))))
    rng = np.random.default_rng(0)
    live = np.flatnonzero(~mdp.terminal)
    dead = np.sort(rng.choice(live, 12, replace=False))
    cost[dead] = np.inf
    start = np.setdiff1d(live, dead)[0]

    def raises(function, *args, **kwargs):
        try:
            function(*args, **kwargs)
        except mg.StuckMassError:
            return True
        return False

    zero = np.zeros(mdp.n_states)
    outcomes = set()
    for _ in range(120):
        weights = rng.random(dead.size) * (rng.random(dead.size) < 0.7)
        if weights.sum() == 0:
            continue
        initial = np.zeros(mdp.n_states)
        initial[dead] = weights / weights.sum() * 1e-9
        initial[start] = 1.0 - initial[dead].sum()
        numpy_raises = raises(
            mg.expected_visitation, mdp, cost, horizon=1, initial=initial, backend="numpy"
        )
        for single_call in (True, False):
            compiled = raises(
                _kernels.expected_visitation, mdp, cost, zero, initial, 1, 1.0, 1.0,
                single_call=single_call, n_chunks=None if single_call else 4,
            )  # fmt: skip
            assert compiled == numpy_raises
        outcomes.add(numpy_raises)
    assert outcomes == {True, False}  # the boundary was really exercised


def test_single_call_compiles_one_signature():
    """Read-only or writeable inputs, and an unpickled MDP (whose cached operators are no
    longer read-only), all call the signature already compiled."""
    import pickle

    grid = mg.GridWorld.from_text(GRID, connectivity=8, slip=0.1)
    cost = np.asarray(grid.cost({"step_length": 1.0}))
    mg.expected_visitation(grid.mdp, cost, horizon=6, backend="numba")
    known = len(_kernels.single_call_pass.signatures)
    frozen = cost.copy()
    frozen.flags.writeable = False
    mg.expected_visitation(grid.mdp, frozen, horizon=6, backend="numba")
    thawed = pickle.loads(pickle.dumps(grid.mdp))
    mg.expected_visitation(thawed, cost[:, 0], horizon=6, backend="numba", initial=thawed.initial)
    assert _kernels.LAST_RUN["store"] == "single call"
    assert len(_kernels.single_call_pass.signatures) == known


def _lottery_mdp(n_actions):
    """Action 0 reaches a terminal state of cost ``tie``; action 1 is a lottery over two
    terminal states whose expected cost, summed as the numpy path sums it, is ``tie`` to the
    bit (a fused multiply-add gives one ulp less); the other actions reach a terminal state
    of cost 1e9."""
    p, v1, v2 = 0.8574042765875693, 33585.57530546436, 729655.446429944
    tie = (0.0 + p * v1) + (1.0 - p) * v2
    P = np.zeros((5, n_actions, 5))
    P[:, :, 0] = 1.0
    P[0, :, :] = 0.0
    P[0, 0, 3] = 1.0
    P[0, 1, 1], P[0, 1, 2] = p, 1.0 - p
    P[0, 2:, 4] = 1.0
    mdp = mg.TabularMDP.from_dense(P, [1, 0, 0, 0, 0], [False, True, True, True, True])
    return mdp, np.array([0.0, v1, v2, tie, 1e9])


@pytest.mark.parametrize("n_actions", [2, 4, 8])
def test_compiled_q_rounds_like_numpy_in_a_whole_pass(n_actions, compiled_pass):
    """At temperature 1e-6 one ulp of ``Q`` (3e-11 here) moves the policy by 7e-6.  The
    compiled pass must sum ``Q`` as the numpy path does, through the public entry point
    (read-only arrays, parallel drivers), not only when a kernel is called on its own:
    numba compiled the callees of drivers flagged ``contract`` with that flag, and fused
    these multiply-adds.  2 actions run the general path, 4 and 8 the generated kernels."""
    mdp, terminal_cost = _lottery_mdp(n_actions)
    if n_actions > 2:
        assert _kernels.fused_kind(n_actions, 4, 1e-6, 256, 8) != 0
    cost = np.zeros((5, n_actions))
    want = np.zeros(n_actions)
    want[:2] = 0.5
    for backend in ("numpy", "numba"):
        ev = mg.expected_visitation(
            mdp, cost, horizon=1, temperature=1e-6, terminal_cost=terminal_cost, backend=backend
        )
        np.testing.assert_array_equal(ev.state_actions[0], want)


def test_compiled_pass_matches_numpy_at_tiny_temperature_on_random_mdps(compiled_pass):
    """Thirds and fifths as probabilities, costs of order 1e5, temperature 1e-6: the
    policy magnifies any rounding difference in ``Q`` by 1e6 (a fused ``Q`` gave gaps up to
    3e-5 in ``state_actions``)."""
    rng = np.random.default_rng(0)
    worst = 0.0
    for _ in range(60):
        n_states, n_actions = int(rng.integers(3, 9)), int(rng.choice([2, 4, 8]))
        P = np.zeros((n_states, n_actions, n_states))
        for s in range(n_states):
            for a in range(n_actions):
                targets, weights = rng.integers(0, n_states, 3), rng.choice([1, 2], 3)
                np.add.at(P[s, a], targets, weights)
        P /= P.sum(axis=2, keepdims=True)
        mdp = mg.TabularMDP.from_dense(P, np.eye(n_states)[0])
        cost = rng.integers(1, 4, size=(n_states, n_actions)) * 1e5
        kwargs = dict(horizon=int(rng.integers(2, 6)), temperature=1e-6)
        ref = mg.expected_visitation(mdp, cost, backend="numpy", **kwargs)
        fast = mg.expected_visitation(mdp, cost, backend="numba", **kwargs)
        worst = max(worst, np.abs(fast.state_actions - ref.state_actions).max())
    assert worst < 1e-12


def test_auto_picks_numba_for_big_problems(monkeypatch):
    from maxent_grid import dp

    grid = mg.GridWorld.from_text(GRID, connectivity=8, slip=0.1)
    cost = grid.cost({"step_length": 1.0})
    _kernels.LAST_RUN.clear()
    mg.expected_visitation(grid.mdp, cost, horizon=5)  # small: numpy
    assert not _kernels.LAST_RUN
    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", grid.n_states * grid.n_actions * 5)
    ref = mg.expected_visitation(grid.mdp, cost, horizon=5, backend="numpy")
    fast = mg.expected_visitation(grid.mdp, cost, horizon=5)  # big enough now
    assert _kernels.LAST_RUN["steps"] == 5
    assert_same(ref, fast)


def test_bad_backend():
    grid = mg.GridWorld.from_text("S.G")
    with pytest.raises(ValueError, match="backend == 'fortran'"):
        mg.expected_visitation(grid.mdp, np.ones(3), horizon=2, backend="fortran")


def run_python(code: str) -> str:
    result = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, check=True
    )
    return result.stdout.strip()


def test_numba_stays_optional():
    out = run_python(
        """
        import sys
        import maxent_grid as mg
        grid = mg.GridWorld.from_text("S..G")
        mg.expected_visitation(grid.mdp, grid.cost({"step_length": 1.0}), horizon=5)
        print("numba" in sys.modules, "maxent_grid._kernels" in sys.modules)
        """
    )
    assert out == "False False"
    out = run_python(
        """
        import sys
        sys.modules["numba"] = None  # as if numba were not installed
        import maxent_grid as mg
        grid = mg.GridWorld.from_text("S..G")
        cost = grid.cost({"step_length": 1.0})
        print(mg.expected_visitation(grid.mdp, cost, horizon=3, backend="auto").states.sum())
        try:
            mg.expected_visitation(grid.mdp, cost, horizon=3, backend="numba")
        except ImportError as error:
            print("ImportError", "pip install numba" in str(error))
        """
    )
    assert out.splitlines() == ["4.0", "ImportError True"]


# ------------------------------------------------------------ thread-count independence
def test_layout_depends_on_the_problem_size_only(monkeypatch):
    """Blocks and chunks follow ``LAYOUT_THREADS``, never numba's thread count: they fix the
    order of the forward pass's sums, so a layout sized by the thread count gave other last
    bits on a machine with more cores."""
    grid = mg.make_random_map((120, 120), rng=0, slip=0.1, connectivity=8)
    local = _kernels.local_transitions(grid.mdp)
    layouts = []
    for n_threads in (1, 7, 64):
        monkeypatch.setattr(_kernels.numba, "get_num_threads", lambda n=n_threads: n)
        layouts.append(_kernels.make_layout(local))
    for other in layouts[1:]:
        assert other.block_size == layouts[0].block_size
        np.testing.assert_array_equal(other.chunk_lo, layouts[0].chunk_lo)
        np.testing.assert_array_equal(other.perm, layouts[0].perm)
        assert other.colored == layouts[0].colored
    # the threads share them: a large problem gets more chunks than 2 threads need
    assert _kernels.auto_chunks(196) == _kernels.MAX_CHUNKS
    assert _kernels.auto_chunks(40) == 20  # two blocks each
    assert _kernels.auto_chunks(20) == _kernels.CHUNKS_PER_THREAD * _kernels.LAYOUT_THREADS


def test_results_are_the_same_bits_on_any_number_of_threads():
    """The blocked pass, its sampling and its scores give the same bits on 1, 2 and 3
    threads (separate processes: numba fixes its thread pool at start-up)."""
    script = textwrap.dedent(
        """
        import hashlib
        import numpy as np
        import maxent_grid as mg
        from maxent_grid import _kernels
        _kernels.SINGLE_CALL_MAX_WORK = -1  # the blocked, multi-threaded pass
        grid = mg.make_random_map((90, 90), rng=3, slip=0.1, connectivity=8)
        cost = grid.cost({name: 1.0 for name in grid.feature_names})
        terminal_cost = np.where(grid.mdp.terminal, 0.0, 50.0)
        digest = hashlib.md5()
        for tau in (1.0, 1e-6, 0.0):
            ev = mg.expected_visitation(grid.mdp, cost, horizon=120, temperature=tau,
                                        terminal_cost=terminal_cost, backend="numba")
            for array in (ev.state_actions, ev.states, ev.values):
                digest.update(array.tobytes())
        paths = mg.sample_from_cost(grid.mdp, cost, 4, 0, horizon=120, backend="numba")
        scores = mg.anomaly_scores(grid.mdp, cost, paths, horizon=120, backend="numba")
        digest.update(scores.tobytes())
        print(_kernels.numba.get_num_threads(), digest.hexdigest())
        """
    )
    digests = set()
    for n_threads in (1, 2, 3):
        env = {**os.environ, "NUMBA_NUM_THREADS": str(n_threads)}
        result = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300
        )
        assert result.returncode == 0, result.stderr
        threads, digest = result.stdout.split()
        assert int(threads) == n_threads
        digests.add(digest)
    assert len(digests) == 1, digests


def test_wide_grids_keep_the_colored_scatter():
    """Long rows give each chunk more scatter targets: the automatic layout then takes fewer
    chunks (halving down to ``CHUNKS_PER_THREAD * LAYOUT_THREADS``) rather than the private
    buffers that ``auto_chunks``'s count alone would need (one arrivals vector per chunk)."""
    rows, cols = 40, 6000
    text = "\n".join(
        ["S" + "." * (cols - 1)] + ["." * cols] * (rows - 2) + ["." * (cols - 1) + "G"]
    )
    grid = mg.GridWorld.from_text(text, connectivity=8)
    local = _kernels.local_transitions(grid.mdp)
    automatic = _kernels.make_layout(local)
    most = _kernels.auto_chunks(automatic.n_blocks)
    crowded = _kernels.make_layout(local, n_chunks=most)
    assert not crowded.colored and crowded.n_buffers == most
    assert automatic.colored and automatic.n_buffers == 1
    assert _kernels.CHUNKS_PER_THREAD * _kernels.LAYOUT_THREADS <= automatic.chunk_lo.size < most
    # the chunks still cover every state once, in order
    np.testing.assert_array_equal(automatic.chunk_lo[1:], automatic.chunk_hi[:-1])
    assert automatic.chunk_lo[0] == 0 and automatic.chunk_hi[-1] == local.n_states


def test_private_scatter_takes_the_chunks_auto_falls_back_to():
    """Where no chunk count gives a colored scatter (a 20 x 3000 grid: chunks of 2048-4096
    states span about one row), "auto" and "private" give the same 16 chunks."""
    text = "\n".join(["S" + "." * 2999] + ["." * 3000] * 18 + ["." * 2999 + "G"])
    local = _kernels.local_transitions(mg.GridWorld.from_text(text, connectivity=8).mdp)
    automatic = _kernels.make_layout(local)
    private = _kernels.make_layout(local, scatter="private")
    assert not automatic.colored and not private.colored
    floor = _kernels.CHUNKS_PER_THREAD * _kernels.LAYOUT_THREADS
    assert automatic.chunk_lo.size == private.chunk_lo.size == floor == automatic.n_buffers
    np.testing.assert_array_equal(automatic.chunk_lo, private.chunk_lo)
