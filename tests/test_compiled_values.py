"""The compiled values of the passes that read a few rows per step (``backend="numba"``).

``_kernels.backward_values`` and ``_kernels.forward_values`` give the soft values ``V_t`` of
the compiled backups; ``dp._backup_rows`` computes the rows of ``Q_t`` and ``pi_t`` that a
pass reads from them.  Sampling (``sample_from_cost``) and the anomaly scores
(``anomaly_scores``, ``score_demonstrations``, ``step_surprise``, ``axis_deviations``) run on
them with ``backend="numba"``, and ``"auto"`` takes them on large problems.  The values are
checked against the plain-loop recursion of ``tests/reference.py``, the rows against the
numpy backup (``Q`` bit for bit), and every public result against ``backend="numpy"``.
"""

from __future__ import annotations

import sys

import numba  # noqa: F401  (numba is in the dev extra: required here)
import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS, tiny_problems
from hypothesis import given
from reference import random_problem, soft_backward

import maxent_grid as mg
from maxent_grid import _kernels, dp
from maxent_grid.anomaly import axis_deviations, score_demonstrations, step_surprise


def assert_values_close(actual, desired, rtol=1e-12):
    """Equal infinities, and finite values to ``rtol`` (relative to the array's scale)."""
    actual, desired = np.asarray(actual), np.asarray(desired)
    np.testing.assert_array_equal(np.isinf(actual), np.isinf(desired))
    finite = np.isfinite(desired)
    scale = np.abs(desired[finite]).max(initial=1.0)
    np.testing.assert_allclose(actual[finite], desired[finite], rtol=rtol, atol=rtol * scale)


def grid_problem(n=12, slip=0.1, goal=True):
    """A random 8-connected map with slip, its terrain cost and (optionally) its goal."""
    grid = mg.make_random_map((n, n), rng=4, connectivity=8, slip=slip)
    if not goal:  # the goal cell as plain floor: no terminal state
        cells = np.where(grid.cells == "G", ".", grid.cells)
        grid = mg.GridWorld.from_cells(cells, connectivity=8, slip=slip)
    weights = {name: 1.0 + 0.5 * i for i, name in enumerate(grid.feature_names)}
    return grid, grid.cost(weights)


# ------------------------------------------------------------------- the values
@PROPERTY_SETTINGS
@given(tiny_problems(min_temperature=0.0))
def test_backward_values_are_the_soft_recursion(problem):
    mdp = problem.mdp()
    values, _, _ = soft_backward(problem)
    got = list(
        _kernels.backward_values(
            mdp, problem.cost, problem.terminal_cost, problem.horizon, problem.temperature, 1.0
        )
    )
    assert [t for t, _ in got] == list(range(problem.horizon - 1, -1, -1))
    for t, v_t in got:
        assert_values_close(v_t, values[t])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("discount", [1.0, 0.8])
def test_backward_values_with_terminal_states_and_forbidden_moves(seed, discount):
    problem = random_problem(
        seed, stochastic=True, terminal=True, inf_terminal_cost=True, forbidden=True,
        discount=discount, horizon=6,
    )  # fmt: skip
    values, _, _ = soft_backward(problem)
    for t, v_t in _kernels.backward_values(
        problem.mdp(), problem.cost, problem.terminal_cost, 6, problem.temperature, discount
    ):
        assert_values_close(v_t, values[t])


@pytest.mark.parametrize("horizon", [1, 2, 7, 20])
@pytest.mark.parametrize("checkpoint_every", [None, 1, 2, 3, 7, 50])
def test_forward_values_come_in_time_order_at_any_spacing(horizon, checkpoint_every):
    grid, cost = grid_problem()
    mdp = grid.mdp
    backward = dict(_kernels.backward_values(mdp, cost, np.zeros(mdp.n_states), horizon, 0.7, 1.0))
    backward[horizon] = np.zeros(mdp.n_states)
    got = list(
        _kernels.forward_values(
            mdp, cost, np.zeros(mdp.n_states), horizon, 0.7, 1.0, checkpoint_every
        )
    )
    assert [t for t, _ in got] == list(range(horizon))
    for t, v_next in got:  # the recomputed segments repeat the backward pass's arithmetic
        np.testing.assert_array_equal(v_next, backward[t + 1])


def test_forward_values_refuse_a_plan_beyond_memory():
    grid, cost = grid_problem(n=6)
    with pytest.raises(ValueError, match="horizon"):
        _kernels.forward_values(grid.mdp, cost, np.zeros(grid.n_states), 2**40, 1.0, 1.0, 1)


# --------------------------------------------------------------------- the rows
def assert_rows_match(full, rows, states):
    """``Q`` bit for bit; ``V`` and ``pi`` to rounding (a BLAS row sum may add a row's
    terms in another order in a batch of another size)."""
    np.testing.assert_array_equal(rows[1], full[1][states])
    for whole, part in ((full[0], rows[0]), (full[2], rows[2])):
        assert_values_close(part, whole[states], rtol=1e-14)


@PROPERTY_SETTINGS
@given(tiny_problems(min_temperature=0.0))
def test_backup_rows_are_the_backups_rows(problem):
    mdp = problem.mdp()
    matrix, _, terminal_index = dp._operators(mdp)
    rng = np.random.default_rng(problem.n_states * 7 + problem.horizon)
    next_values = np.where(
        rng.random(problem.n_states) < 0.2, np.inf, rng.normal(size=problem.n_states)
    )
    for discount in (1.0, 0.9):
        full = dp._backup(
            matrix, problem.cost, next_values, problem.temperature, discount, terminal_index,
            problem.terminal_cost,
        )  # fmt: skip
        states = rng.integers(0, problem.n_states, size=5)  # repeats included
        rows = dp._backup_rows(
            matrix, problem.cost, next_values, problem.temperature, discount, mdp.terminal,
            problem.terminal_cost, states,
        )  # fmt: skip
        assert_rows_match(full, rows, states)


@pytest.mark.parametrize("n_rows", [1, 2, 3, 6, 7, 10, 11, 64])
def test_backup_rows_of_eight_actions_in_batches_of_any_size(n_rows):
    grid = mg.make_random_map((30, 30), rng=3, connectivity=8, slip=0.1)
    matrix, _, terminal_index = dp._operators(grid.mdp)
    rng = np.random.default_rng(n_rows)
    cost = rng.random((grid.n_states, 8))
    next_values = 10.0 * rng.normal(size=grid.n_states)
    c_term = np.zeros(grid.n_states)
    full = dp._backup(matrix, cost, next_values, 1.0, 1.0, terminal_index, c_term)
    for _ in range(20):
        states = rng.integers(0, grid.n_states, size=n_rows)
        rows = dp._backup_rows(
            matrix, cost, next_values, 1.0, 1.0, grid.mdp.terminal, c_term, states
        )
        assert_rows_match(full, rows, states)


# --------------------------------------------------------------------- sampling
@pytest.mark.parametrize("temperature", [1.0, 0.25, 1e-6, 0.0])
@pytest.mark.parametrize("checkpoint_every", [None, 3])
def test_compiled_sampling_draws_the_numpy_paths(temperature, checkpoint_every):
    grid, cost = grid_problem()
    kwargs = dict(horizon=30, temperature=temperature, checkpoint_every=checkpoint_every)
    fast = mg.sample_from_cost(grid.mdp, cost, 40, 11, backend="numba", **kwargs)
    slow = mg.sample_from_cost(grid.mdp, cost, 40, 11, backend="numpy", **kwargs)
    assert fast == slow
    assert any(len(xi) < 30 for xi in fast)  # some reach the goal and stop there
    solution = mg.soft_value_iteration(grid.mdp, cost, horizon=30, temperature=temperature)
    assert fast == mg.sample_trajectories(grid.mdp, solution, 40, 11)


def test_compiled_sampling_with_a_discount_a_start_and_an_enforced_goal():
    # no slip: with slip every start risks missing an enforced goal (V = +inf)
    goal = int(grid_problem()[0].goal_states[0])
    grid, cost = grid_problem(slip=0.0, goal=False)
    assert not grid.mdp.terminal.any()
    c_term = np.full(grid.n_states, np.inf)
    c_term[goal] = 0.0
    start = np.zeros(grid.n_states)
    start[grid.start_states] = 1.0 / grid.start_states.size
    kwargs = dict(horizon=40, discount=0.95, terminal_cost=c_term, initial=start)
    fast = mg.sample_from_cost(grid.mdp, cost, 25, 3, backend="numba", **kwargs)
    assert fast == mg.sample_from_cost(grid.mdp, cost, 25, 3, backend="numpy", **kwargs)
    assert all(xi.states[-1] == goal and len(xi) == 40 for xi in fast)


# ---------------------------------------------------------------------- anomaly
@pytest.fixture(scope="module")
def scored():
    grid, cost = grid_problem()
    demos = mg.sample_from_cost(grid.mdp, cost, 12, 5, horizon=30, backend="numpy")
    demos += [mg.Trajectory(xi.states[:4], xi.actions[:3]) for xi in demos[:3]]  # prefixes
    return grid, cost, demos


@pytest.mark.parametrize("temperature", [1.0, 0.3, 1e-6])
def test_compiled_anomaly_scores_agree_with_numpy(scored, temperature):
    grid, cost, demos = scored
    kwargs = dict(horizon=30, temperature=temperature)
    fast = score_demonstrations(grid.mdp, cost, demos, backend="numba", **kwargs)
    slow = score_demonstrations(grid.mdp, cost, demos, backend="numpy", **kwargs)
    np.testing.assert_allclose(fast.log_likelihood, slow.log_likelihood, rtol=1e-13)
    np.testing.assert_allclose(fast.log_partition, slow.log_partition, rtol=1e-13)
    # the hard minimum has no exponentials: the same bits
    np.testing.assert_array_equal(fast.min_cost_score, slow.min_cost_score)
    np.testing.assert_array_equal(fast.min_costs, slow.min_costs)
    for method in ("exact", "min-cost"):
        np.testing.assert_allclose(
            mg.anomaly_scores(grid.mdp, cost, demos, method=method, backend="numba", **kwargs),
            mg.anomaly_scores(grid.mdp, cost, demos, method=method, backend="numpy", **kwargs),
            rtol=1e-13,
        )
    np.testing.assert_allclose(
        step_surprise(grid.mdp, cost, demos[0], backend="numba", **kwargs),
        step_surprise(grid.mdp, cost, demos[0], backend="numpy", **kwargs),
        rtol=1e-9,  # a surprise is a difference of values, (Q - V) / tau
        atol=1e-9,
    )
    fast_z = axis_deviations(grid, cost, demos, backend="numba", **kwargs).z
    slow_z = axis_deviations(grid, cost, demos, backend="numpy", **kwargs).z
    np.testing.assert_allclose(fast_z, slow_z, rtol=1e-9, atol=1e-9)


def test_compiled_scores_of_the_exact_likelihood():
    """Independent of the numpy path: deterministic dynamics, -cost/tau - log Z(s_0)."""
    grid = mg.make_random_map((9, 9), rng=2, connectivity=4)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    demos = mg.sample_from_cost(grid.mdp, cost, 6, 1, horizon=5, temperature=0.5)
    problem = random_problem(0).with_(
        P=grid.mdp.to_dense(), cost=np.asarray(cost, dtype=float),
        terminal_cost=np.zeros(grid.n_states), terminal=grid.mdp.terminal,
        initial=grid.mdp.initial, horizon=5, temperature=0.5,
    )  # fmt: skip
    values, _, _ = soft_backward(problem)
    scores = mg.anomaly_scores(grid.mdp, cost, demos, horizon=5, temperature=0.5, backend="numba")
    for xi, score in zip(demos, scores, strict=True):
        path_cost = float(cost[xi.states[:-1], xi.actions].sum())
        expected = -path_cost / 0.5 + values[0][xi.states[0]] / 0.5
        assert score == pytest.approx(expected, rel=1e-12)


# ---------------------------------------------------------------- the choice
def _diagnostics(g, c, be):
    demos = mg.sample_from_cost(g.mdp, c, 3, 1, horizon=6, backend="numpy")
    return mg.gradient_diagnostics(g.mdp, c, g.features, demos, horizon=6, backend=be)


CALLS = {
    "gradient_diagnostics": _diagnostics,
    "sample_from_cost": lambda g, c, be: mg.sample_from_cost(g.mdp, c, 2, 0, horizon=6, backend=be),
    "anomaly_scores": lambda g, c, be: mg.anomaly_scores(
        g.mdp, c, [mg.Trajectory([0], [])], horizon=6, backend=be
    ),
    "score_demonstrations": lambda g, c, be: score_demonstrations(
        g.mdp, c, [mg.Trajectory([0], [])], horizon=6, backend=be
    ),
    "step_surprise": lambda g, c, be: step_surprise(
        g.mdp, c, mg.Trajectory([0], []), horizon=6, backend=be
    ),
    "axis_deviations": lambda g, c, be: axis_deviations(
        g, c, [mg.Trajectory([0], [])], horizon=6, backend=be
    ),
}


@pytest.fixture
def record_values(monkeypatch):
    """Lower the work threshold and record which compiled value passes ran."""
    calls = []
    for name in ("backward_values", "forward_values", "count_moments"):
        real = getattr(_kernels, name)

        def spy(*args, _real=real, _name=name, **kwargs):
            calls.append(_name)
            return _real(*args, **kwargs)

        monkeypatch.setattr(_kernels, name, spy)
    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", 1)
    return calls


@pytest.mark.parametrize("name", sorted(CALLS))
def test_auto_takes_the_compiled_values_on_large_problems_only(name, record_values, monkeypatch):
    grid, cost = grid_problem(n=6)
    CALLS[name](grid, cost, "auto")
    assert record_values  # above the (lowered) threshold
    record_values.clear()
    CALLS[name](grid, cost, "numpy")
    assert record_values == []
    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", 2**62)
    CALLS[name](grid, cost, "auto")
    assert record_values == []


@pytest.mark.parametrize("name", sorted(CALLS))
@pytest.mark.parametrize("backend", ["cuda", "NUMBA", None, 1])
def test_a_bad_backend_is_named(name, backend):
    grid, cost = grid_problem(n=4)
    with pytest.raises(ValueError, match=r"backend == .*must be 'auto', 'numpy' or 'numba'"):
        CALLS[name](grid, cost, backend)


@pytest.mark.parametrize("name", sorted(CALLS))
def test_numba_missing_is_an_import_error_naming_the_function(name, monkeypatch):
    grid, cost = grid_problem(n=4)
    monkeypatch.delattr(mg, "_kernels")
    monkeypatch.setitem(sys.modules, "maxent_grid._kernels", None)
    with pytest.raises(ImportError, match=rf"{name}\(backend='numba'\) needs numba"):
        CALLS[name](grid, cost, "numba")


@pytest.mark.parametrize("name", sorted(CALLS))
def test_auto_runs_numpy_where_the_kernels_cannot_be_imported(name, monkeypatch):
    """numba installed but broken: "auto" falls back to numpy, with the same numbers."""
    grid, cost = grid_problem(n=4)
    expected = CALLS[name](grid, cost, "numpy")
    monkeypatch.setattr(dp, "NUMBA_MIN_WORK", 1)
    monkeypatch.delattr(mg, "_kernels")
    monkeypatch.setitem(sys.modules, "maxent_grid._kernels", None)
    got = CALLS[name](grid, cost, "auto")
    if isinstance(expected, list):  # paths
        assert got == expected
    else:  # arrays, or results holding them
        field = {
            "score_demonstrations": "log_likelihood",
            "axis_deviations": "z",
            "gradient_diagnostics": "model_standard_error",
        }.get(name)
        pick = (lambda r: getattr(r, field)) if field else np.asarray
        np.testing.assert_array_equal(pick(got), pick(expected))


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("function", ["expected_visitation", "sample_from_cost"])
def test_a_horizon_beyond_the_work_limit_is_refused_not_run(function, backend):
    """2**40 steps fit the checkpoints' memory but not days of computing: refused up front,
    as every other finite-horizon pass refuses it (2**44 state-action entries)."""
    grid = mg.GridWorld.from_text("S..\n..G")
    cost = grid.cost({"step_length": 1.0})
    args = (grid.mdp, cost) if function == "expected_visitation" else (grid.mdp, cost, 1, 0)
    with pytest.raises(ValueError, match=r"^horizon == 1099511627776 is too large: the backward"):
        getattr(mg, function)(*args, horizon=2**40, backend=backend)


# ------------------------------------------------------------------ diagnostics
@pytest.mark.parametrize("seed", range(6))
def test_compiled_count_moments_are_the_numpy_moments(seed):
    problem = random_problem(
        seed, stochastic=True, terminal=seed % 2 == 0, inf_terminal_cost=seed % 3 == 0,
        forbidden=seed % 3 == 1, horizon=5,
    )  # fmt: skip
    mdp = problem.mdp()
    phi = np.random.default_rng(seed).uniform(-2.0, 3.0, (mdp.n_states, mdp.n_actions, 3))
    from maxent_grid import anomaly

    args = (mdp, problem.cost, 5, problem.temperature, problem.terminal_cost)
    policies = anomaly._backward_policies(*args)
    slow = anomaly._count_moments_from(mdp, policies, phi)
    fast = anomaly._count_moments_compiled(*args, phi)
    np.testing.assert_array_equal(fast[2], slow[2])  # the features' scale
    np.testing.assert_allclose(fast[0], slow[0], rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(fast[1], slow[1], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n_samples", [None, 3])
def test_compiled_gradient_diagnostics_agree_with_numpy(n_samples, monkeypatch):
    """The exact form, and the sampled one beyond the solution budget (sampling from
    the compiled values too)."""
    from maxent_grid import anomaly

    monkeypatch.setattr(anomaly, "SAMPLE_SOLUTION_BUDGET", 0)
    grid, cost = grid_problem(n=10)
    demos = mg.sample_from_cost(grid.mdp, cost, 8, 2, horizon=25, backend="numpy")
    kwargs = dict(horizon=25, temperature=0.5, n_samples=n_samples)
    if n_samples:
        kwargs["rng"] = 4
    fast = mg.gradient_diagnostics(grid.mdp, cost, grid.features, demos, backend="numba", **kwargs)
    slow = mg.gradient_diagnostics(grid.mdp, cost, grid.features, demos, backend="numpy", **kwargs)
    np.testing.assert_allclose(fast.mean, slow.mean, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(fast.model_standard_error, slow.model_standard_error, rtol=1e-9)
    np.testing.assert_allclose(fast.z, slow.z, rtol=1e-8, atol=1e-8)
    assert fast.flagged_features == slow.flagged_features
