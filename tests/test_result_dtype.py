"""Results in float32 when the caller asks (CONVENTIONS.md: "float64 unless the caller asks
for float32").

``soft_value_iteration``, ``forward_visitation`` and ``expected_visitation`` take
``dtype=np.float32``: every step is computed in float64 and only the stored arrays are
rounded, so a float32 result is the float64 one cast to float32, bit for bit.  Checked on
random small MDPs (finite horizon, time-varying costs, first exit, discounted, temperature
0), against brute-force path enumeration at float32's resolution, on both backends, and
for the bad-input rules (a dtype other than float64/float32; a finite value that float32
would turn into ``inf``).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
from reference import (
    brute_force_log_partition,
    discounted_problem,
    first_exit_problem,
    random_problem,
)

import maxent_grid as mg

F32 = np.float32


def assert_rounded(result32: np.ndarray, result64: np.ndarray) -> None:
    """``result32`` is ``result64`` rounded to float32, bit for bit (inf and 0 included)."""
    assert result64.dtype == np.float64
    assert result32.dtype == np.float32
    np.testing.assert_array_equal(result32, result64.astype(F32))


def solve(problem, **options):
    return mg.soft_value_iteration(
        problem.mdp(),
        problem.cost,
        horizon=problem.horizon,
        temperature=problem.temperature,
        discount=problem.discount,
        terminal_cost=problem.terminal_cost,
        **options,
    )


def problems():
    for seed in range(12):
        yield random_problem(seed, stochastic=seed % 2 == 1, terminal=seed % 3 == 0, forbidden=True)
    for seed in range(4):
        yield random_problem(100 + seed, stochastic=True, temperature=0.0)
    for seed in range(4):
        yield first_exit_problem(seed, stochastic=seed % 2 == 1)
        yield discounted_problem(seed, stochastic=True, forbidden=True, terminal=seed % 2 == 0)


PROBLEMS = list(problems())


@pytest.mark.parametrize("problem", PROBLEMS, ids=[f"p{i}" for i in range(len(PROBLEMS))])
def test_float32_solution_is_the_float64_one_rounded(problem):
    sol64 = solve(problem)
    sol32 = solve(problem, dtype=np.float32)
    for name in ("values", "q_values", "policy"):
        assert_rounded(getattr(sol32, name), getattr(sol64, name))
    assert sol32.converged == sol64.converged and sol32.n_iterations == sol64.n_iterations
    if problem.temperature > 0:
        assert sol32.log_partition.dtype == np.float32


@pytest.mark.parametrize("seed", range(8))
def test_float32_log_partition_against_path_enumeration(seed):
    """Independent reference: ``log Z(s_0)`` summed over every path, to float32's resolution."""
    problem = random_problem(seed, terminal=seed % 2 == 0, forbidden=seed % 3 == 0)
    log_z = solve(problem, dtype="float32").log_partition
    for start in np.flatnonzero(problem.initial > 0):
        expected = brute_force_log_partition(problem, int(start))
        assert log_z[start] == pytest.approx(expected, rel=4e-7, abs=4e-7)


def test_time_varying_cost_in_float32():
    problem = random_problem(3, stochastic=True, horizon=4)
    rng = np.random.default_rng(0)
    cost = problem.cost[None] + rng.uniform(-1, 1, size=(4, *problem.cost.shape))
    mdp = problem.mdp()
    sol64 = mg.soft_value_iteration(mdp, cost, horizon=4, temperature=0.7)
    sol32 = mg.soft_value_iteration(mdp, cost, horizon=4, temperature=0.7, dtype=F32)
    for name in ("values", "q_values", "policy"):
        assert_rounded(getattr(sol32, name), getattr(sol64, name))


@pytest.mark.parametrize("dtype", [None, np.float64, "float64", "f8", float, np.dtype("<f8")])
def test_float64_spellings_give_the_default(dtype):
    problem = random_problem(5, stochastic=True)
    default = solve(problem)
    asked = solve(problem, dtype=dtype)
    assert default.values.dtype == asked.values.dtype == np.float64
    np.testing.assert_array_equal(asked.policy, default.policy)


@pytest.mark.parametrize("seed", range(6))
def test_float32_visitation_is_the_float64_one_rounded(seed):
    problem = random_problem(seed, stochastic=True, terminal=seed % 2 == 0)
    mdp, sol = problem.mdp(), solve(problem)
    v64 = mg.forward_visitation(mdp, sol)
    v32 = mg.forward_visitation(mdp, sol, dtype=F32)
    assert_rounded(v32.states, v64.states)
    assert_rounded(v32.state_actions, v64.state_actions)
    # a stationary policy unrolled, and the occupancy of a first-exit solution
    stationary = np.full((problem.n_states, problem.n_actions), 1.0 / problem.n_actions)
    u64 = mg.forward_visitation(mdp, stationary, horizon=3)
    u32 = mg.forward_visitation(mdp, stationary, horizon=3, dtype="float32")
    assert_rounded(u32.states, u64.states)
    exit_problem = first_exit_problem(seed, stochastic=True)
    exit_mdp, exit_sol = exit_problem.mdp(), solve(exit_problem)
    o64 = mg.forward_visitation(exit_mdp, exit_sol)
    o32 = mg.forward_visitation(exit_mdp, exit_sol, dtype=F32)
    assert o32.horizon is None
    assert_rounded(o32.states, o64.states)
    assert_rounded(o32.state_actions, o64.state_actions)


def test_a_float32_solution_feeds_the_forward_pass_and_likelihoods():
    """The float32 policy is read in float64 and renormalised: the visitation and the
    likelihoods agree with the float64 solution's to float32's rounding."""
    grid = mg.make_random_map((8, 8), rng=1, slip=0.1)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    sol64 = mg.soft_value_iteration(grid.mdp, cost, horizon=12)
    sol32 = mg.soft_value_iteration(grid.mdp, cost, horizon=12, dtype=F32)
    v64 = mg.forward_visitation(grid.mdp, sol64)
    v32 = mg.forward_visitation(grid.mdp, sol32)
    assert v32.states.dtype == np.float64  # the caller asked float64 of the forward pass
    np.testing.assert_allclose(v32.states, v64.states, rtol=0, atol=1e-6)
    np.testing.assert_allclose(v32.states.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    paths = mg.sample_trajectories(grid.mdp, sol64, 5, rng=0)
    np.testing.assert_allclose(
        mg.trajectory_log_likelihood(grid.mdp, sol32, paths),
        mg.trajectory_log_likelihood(grid.mdp, sol64, paths),
        rtol=1e-6,
    )


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("horizon", [9, None])
def test_float32_expected_visitation_is_the_float64_one_rounded(backend, horizon):
    grid = mg.make_random_map((7, 7), rng=2, slip=0.1)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    options = dict(horizon=horizon, backend=backend)
    if horizon is None:
        options["backend"] = "numpy" if backend == "numpy" else "auto"
    ev64 = mg.expected_visitation(grid.mdp, cost, **options)
    ev32 = mg.expected_visitation(grid.mdp, cost, dtype=np.float32, **options)
    for name in ("state_actions", "states", "values"):
        assert_rounded(getattr(ev32, name), getattr(ev64, name))
    assert np.asarray(ev32).dtype == np.float32


def peak_bytes(function):
    """The result of ``function()`` and the peak of memory allocated while it ran
    (tracemalloc, which sees numpy's arrays)."""
    tracemalloc.start()
    try:
        result = function()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_float32_halves_the_peak_memory():
    """Of the solve, and of the forward pass that reads the float32 solution: no float64
    copy of the whole (H, S, A) policy is made."""
    grid = mg.make_random_map((24, 24), rng=0, slip=0.1)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    mdp = grid.mdp
    mg.forward_visitation(mdp, mg.soft_value_iteration(mdp, cost, horizon=2))  # warm caches

    def solve(dtype):
        return mg.soft_value_iteration(mdp, cost, horizon=300, dtype=dtype)

    sol64, solve64 = peak_bytes(lambda: solve(np.float64))
    sol32, solve32 = peak_bytes(lambda: solve(F32))
    results = 8 * (2 * sol64.q_values.size + sol64.values.size)
    assert solve64 >= results and solve32 < 0.6 * solve64
    _, forward64 = peak_bytes(lambda: mg.forward_visitation(mdp, sol64))
    _, forward32 = peak_bytes(lambda: mg.forward_visitation(mdp, sol32, dtype=F32))
    assert forward32 < 0.6 * forward64


def test_a_float32_policy_is_read_step_by_step_with_the_same_bits():
    """The float32 policy, renormalised one step at a time, gives the visitation and the
    samples of the same policy renormalised whole in float64."""
    grid = mg.make_random_map((10, 10), rng=4, slip=0.2)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    policy = mg.soft_value_iteration(grid.mdp, cost, horizon=15, dtype=F32).policy
    sums = policy.sum(axis=-1, dtype=np.float64)[..., None]
    whole = np.divide(policy.astype(np.float64), sums, out=np.zeros(policy.shape), where=sums > 0)
    stepwise = mg.forward_visitation(grid.mdp, policy)
    reference = mg.forward_visitation(grid.mdp, whole)
    np.testing.assert_array_equal(stepwise.states, reference.states)
    np.testing.assert_array_equal(stepwise.state_actions, reference.state_actions)
    paths = mg.sample_trajectories(grid.mdp, policy, 6, rng=1)
    again = mg.sample_trajectories(grid.mdp, whole, 6, rng=1)
    for a, b in zip(paths, again, strict=True):
        np.testing.assert_array_equal(a.states, b.states)


def test_a_horizon_that_fits_only_in_float32_is_accepted(monkeypatch):
    """The memory check counts 4 bytes per entry for float32: with room for 0.75 of the
    float64 solution, float64 is refused (naming horizon) and float32 runs."""
    from maxent_grid import _validation

    grid = mg.make_random_map((8, 8), rng=0)
    cost = grid.cost({name: 1.0 for name in grid.feature_names})
    horizon = 2000
    n_bytes = 8 * ((horizon + 1) * grid.n_states + 2 * horizon * grid.n_states * grid.n_actions)
    monkeypatch.setattr(_validation, "memory_limit", lambda: int(0.75 * n_bytes))
    with pytest.raises(ValueError, match=f"horizon == {horizon} is too large"):
        mg.soft_value_iteration(grid.mdp, cost, horizon=horizon)
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, dtype=F32)
    assert sol.policy.dtype == np.float32 and sol.policy.shape[0] == horizon


def test_log_partition_beyond_float32_is_an_error_and_likelihoods_stay_finite():
    """-V_0 / tau is divided in float64: at cost 1e33 and tau 1e-6 float32 would give -inf
    (infeasible); a likelihood is computed from Q in float64 too."""
    grid = mg.GridWorld.from_text("S..\n..G")
    cost = grid.cost({"step_length": 1e33})
    sol32 = mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=1e-6, dtype=F32)
    sol64 = mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=1e-6)
    with pytest.raises(ValueError, match="log-partition values .* beyond the range of float32"):
        _ = sol32.log_partition
    ev32 = mg.expected_visitation(
        grid.mdp, cost, horizon=4, temperature=1e-6, backend="numpy", dtype=F32
    )
    with pytest.raises(ValueError, match="log-partition values"):
        _ = ev32.log_partition
    detour = mg.Trajectory([0, 1, 0, 1], [1, 3, 1])  # right, left, right
    exact = mg.trajectory_log_likelihood(grid.mdp, sol64, detour)
    rounded = mg.trajectory_log_likelihood(grid.mdp, sol32, detour)
    assert np.isfinite(rounded) and rounded == pytest.approx(exact, rel=1e-6)
    # where float32 holds it, log Z is float64's rounded
    small = mg.soft_value_iteration(
        grid.mdp, grid.cost({"step_length": 1.0}), horizon=4, temperature=0.5, dtype=F32
    )
    exact_small = (
        -mg.soft_value_iteration(
            grid.mdp, grid.cost({"step_length": 1.0}), horizon=4, temperature=0.5
        ).values[0]
        / 0.5
    )
    assert_rounded(small.log_partition, exact_small)


def test_float32_keeps_inf_as_forbidden():
    problem = random_problem(7, forbidden=True, inf_terminal_cost=True, terminal=True)
    sol32 = solve(problem, dtype=F32)
    sol64 = solve(problem)
    np.testing.assert_array_equal(np.isposinf(sol32.q_values), np.isposinf(sol64.q_values))
    np.testing.assert_array_equal(np.isposinf(sol32.values), np.isposinf(sol64.values))


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "function", ["soft_value_iteration", "forward_visitation", "expected_visitation"]
)
@pytest.mark.parametrize(
    ("dtype", "error", "match"),
    [
        (
            np.float16,
            ValueError,
            r"dtype == float16: results come in float64 \(the default\) or float32",
        ),
        (np.int64, ValueError, "dtype == int64: results come in float64"),
        (np.complex128, ValueError, "dtype == complex128"),
        (">f4", ValueError, "dtype == '>f4', a non-native byte order"),
        ("banana", TypeError, "dtype == 'banana' is not a numpy dtype"),
        (True, TypeError, "dtype must be np.float64 or np.float32, got True"),
    ],
)
def test_bad_dtype_is_named(function, dtype, error, match):
    grid = mg.GridWorld.from_text("S.G")
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=3)
    calls = {
        "soft_value_iteration": lambda: mg.soft_value_iteration(
            grid.mdp, cost, horizon=3, dtype=dtype
        ),
        "forward_visitation": lambda: mg.forward_visitation(grid.mdp, sol, dtype=dtype),
        "expected_visitation": lambda: mg.expected_visitation(
            grid.mdp, cost, horizon=3, dtype=dtype
        ),
    }
    with pytest.raises(error, match=match):
        calls[function]()


def test_values_beyond_float32_are_an_error_not_inf():
    """Costs of 2e38 per step make V_0 6e38 (three steps to the goal): float32 would store inf."""
    grid = mg.GridWorld.from_text("S..G")
    cost = grid.cost({"step_length": 2e38})
    sol64 = mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=0.0)
    assert np.isfinite(sol64.values[0, 0]) and sol64.values[0, 0] > np.finfo(F32).max
    with pytest.raises(ValueError, match=r"the values V_\d reach .*beyond the range of float32"):
        mg.soft_value_iteration(grid.mdp, cost, horizon=4, temperature=0.0, dtype=F32)
    with pytest.raises(ValueError, match="the values V_0 reach .*ask for dtype=np.float64"):
        mg.expected_visitation(grid.mdp, cost, horizon=4, temperature=0.0, dtype=F32)
    with pytest.raises(ValueError, match="the terminal costs c_T reach"):
        mg.soft_value_iteration(
            grid.mdp,
            grid.cost({"step_length": 1.0}),
            horizon=2,
            terminal_cost=np.full(grid.mdp.n_states, 1e39),
            dtype=F32,
        )


def test_a_masked_float32_policy_is_refused_as_a_float64_one_is():
    grid = mg.GridWorld.from_text("S..\n..G")
    policy = mg.soft_value_iteration(
        grid.mdp, grid.cost({"step_length": 1.0}), horizon=3, temperature=0.0, dtype=F32
    ).policy
    masked = np.ma.masked_array(policy.copy(), mask=np.zeros(policy.shape, dtype=bool))
    masked.mask[0, 0, 0] = True
    for dtype in (F32, np.float64):
        with pytest.raises(TypeError, match="policy is a masked array; its mask would be dropped"):
            mg.forward_visitation(grid.mdp, masked.astype(dtype))


def test_a_log_partition_beyond_float64_is_an_error_not_minus_inf():
    grid = mg.GridWorld.from_text("S..G")
    cost = grid.cost({"step_length": 1e30})
    for dtype in (np.float64, F32):
        sol = mg.soft_value_iteration(grid.mdp, cost, horizon=3, temperature=1e-300, dtype=dtype)
        with pytest.raises(
            ValueError, match=r"log_partition overflows float64: V_0\[0\] == 3e\+30"
        ):
            _ = sol.log_partition
