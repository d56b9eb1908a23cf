"""The stationary solvers: soft value iteration and soft policy iteration (Newton's method).

``soft_value_iteration(horizon=None, method="policy_iteration")`` evaluates each backup's
policy exactly by a sparse solve.  It is checked here against references that share no
code with it: closed forms (one state with self-loops: ``V = softmin(c) / (1 - discount)``),
the soft Bellman equation through the plain-Python backup of ``reference.py``, a dense
``numpy.linalg.solve`` of the final policy's own equation, and plain value iteration run to
convergence where that is affordable.  The failure modes of a first-exit problem (values
that fall to ``-inf``, a policy that never exits) must still be reported, not hidden by the
faster steps.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS, tiny_problems
from hypothesis import given
from reference import Problem, discounted_problem, soft_bellman_backup, stationary_soft_values

import maxent_grid as mg

PI = "policy_iteration"


def no_warnings_solve(mdp, cost, **kwargs) -> mg.SoftSolution:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return mg.soft_value_iteration(mdp, cost, horizon=None, **kwargs)


def self_loop_mdp() -> mg.TabularMDP:
    """One state, two actions that both stay."""
    return mg.TabularMDP.from_dense(np.ones((1, 2, 1)), [1.0])


def softmin_of(costs: np.ndarray, tau: float) -> float:
    if tau == 0.0:
        return float(costs.min())
    low = float(costs.min())
    return low - tau * math.log(float(np.exp(-(costs - low) / tau).sum()))


@pytest.mark.parametrize("discount", [0.9, 0.999, 0.9999, 0.999999])
@pytest.mark.parametrize("temperature", [0.0, 1e-6, 1.0, 10.0])
def test_policy_iteration_reaches_the_closed_form_at_discounts_near_one(discount, temperature):
    """``V = softmin(c) + discount V``, so ``V = softmin(c) / (1 - discount)``: 7985.87 at
    discount 0.9999 and temperature 1, which value iteration needs ~250,000 sweeps for."""
    costs = np.array([1.0, 2.5])
    sol = no_warnings_solve(
        self_loop_mdp(), costs[None], temperature=temperature, discount=discount, method=PI
    )
    expected = softmin_of(costs, temperature) / (1.0 - discount)
    assert sol.converged
    assert sol.n_iterations <= 5
    assert sol.values[0] == pytest.approx(expected, rel=1e-13)
    if temperature > 0:
        weights = np.exp(-(costs - costs.min()) / temperature)
        np.testing.assert_allclose(sol.policy[0], weights / weights.sum(), rtol=1e-12)


def test_value_iteration_that_runs_out_names_policy_iteration():
    with pytest.warns(mg.ConvergenceWarning, match=r"max_iter \(now 1000\).*'policy_iteration'"):
        sol = mg.soft_value_iteration(
            self_loop_mdp(), [[1.0, 2.5]], horizon=None, discount=0.9999, max_iter=1000
        )
    assert not sol.converged and sol.n_iterations == 1000


def dense_policy_values(problem: Problem, policy: np.ndarray) -> np.ndarray:
    """``V^pi`` from ``numpy.linalg.solve`` of ``(I - discount P_pi) V = c_pi`` (all states
    finite, no terminal states): the fixed point policy iteration must land on."""
    tau, gamma = problem.temperature, problem.discount
    with np.errstate(divide="ignore", invalid="ignore"):
        entropy = np.where(policy > 0, tau * np.log(policy), 0.0)
        step = np.where(policy > 0, problem.cost + entropy, 0.0)
    c_pi = (policy * step).sum(axis=1)
    p_pi = np.einsum("sa,sat->st", policy, problem.P)
    return np.linalg.solve(np.eye(problem.n_states) - gamma * p_pi, c_pi)


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("discount", [0.99, 0.9999])
@pytest.mark.parametrize("temperature", [0.0, 0.01, 1.0])
def test_policy_iteration_solves_random_mdps_in_a_few_steps(seed, discount, temperature):
    """Newton's convergence: a handful of iterations at any discount, even at a tolerance
    near float64's resolution, landing on the soft Bellman fixed point (the reference
    backup moves it by rounding only) whose value is its own policy's value (dense
    solve)."""
    rng = np.random.default_rng(seed)
    S, A = 12, 3
    P = rng.dirichlet(np.full(S, 0.3), size=(S, A))
    cost = rng.uniform(0.0, 2.0, size=(S, A))
    problem = Problem(
        P, cost, np.zeros(S), np.zeros(S, bool), np.full(S, 1 / S), None, temperature, discount
    )
    sol = no_warnings_solve(
        problem.mdp(), cost, temperature=temperature, discount=discount, method=PI, tol=1e-15
    )
    assert sol.converged and sol.n_iterations <= 12
    backed_up, _, reference_policy = soft_bellman_backup(problem, list(sol.values))
    scale = np.abs(sol.values).max()
    np.testing.assert_allclose(backed_up, sol.values, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(sol.policy, reference_policy, atol=1e-12)
    own = dense_policy_values(problem, sol.policy)
    # two solves of a system whose condition number is about 2 / (1 - discount)
    resolution = 10 * np.finfo(float).eps * scale / (1.0 - discount)
    np.testing.assert_allclose(own, sol.values, rtol=0, atol=resolution)


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("kind", ["plain", "forbidden", "terminal"])
@pytest.mark.parametrize("stochastic", [False, True])
def test_policy_iteration_agrees_with_value_iteration_to_convergence(seed, kind, stochastic):
    problem = discounted_problem(
        seed, stochastic=stochastic, forbidden=kind == "forbidden", terminal=kind == "terminal"
    )
    V, Q, pi = stationary_soft_values(problem)
    sol = no_warnings_solve(
        problem.mdp(),
        problem.cost,
        temperature=problem.temperature,
        discount=problem.discount,
        terminal_cost=problem.terminal_cost,
        method=PI,
        tol=1e-13,
    )
    np.testing.assert_allclose(sol.values, V, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sol.policy, pi, atol=1e-12)
    finite = np.isfinite(Q)
    np.testing.assert_array_equal(np.isfinite(sol.q_values), finite)
    np.testing.assert_allclose(sol.q_values[finite], Q[finite], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("temperature", [0.0, 0.3, 0.6])
def test_first_exit_grid_by_policy_iteration_equals_value_iteration(temperature):
    grid = mg.GridWorld.from_text(
        "S..ww...\n.#.ww.#.\n.#....#.\n...##..G", terrain_names={"w": "water"}
    )
    cost = grid.cost({"water": 4.0, "step_length": 1.0})
    plain = no_warnings_solve(grid.mdp, cost, temperature=temperature, tol=1e-14)
    newton = no_warnings_solve(grid.mdp, cost, temperature=temperature, tol=1e-14, method=PI)
    assert newton.n_iterations < plain.n_iterations
    np.testing.assert_allclose(newton.values, plain.values, rtol=1e-12)
    np.testing.assert_allclose(newton.policy, plain.policy, atol=1e-12)


def test_policy_iteration_at_large_costs_and_small_temperatures():
    """The golden-ratio problem of test_dp_reference (stay at cost k then discount 1/2, or
    exit at cost 2k): pi_stay = 1 / phi at any scale, here k = 1e6 and tau = 1e-6."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = P[0, 1, 1] = P[1, :, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0], terminal=[False, True])
    sol = no_warnings_solve(mdp, [[1e6, 2e6], [0, 0]], temperature=1e-6, discount=0.5, method=PI)
    inverse_phi = (math.sqrt(5.0) - 1.0) / 2.0
    assert sol.converged
    np.testing.assert_allclose(sol.policy[0], [inverse_phi, inverse_phi**2], atol=5e-4)
    assert np.isfinite(sol.values).all() and not np.isnan(sol.policy).any()


def test_policy_iteration_keeps_infinite_values_and_forbidden_actions():
    """State 1's only action is forbidden (V = +inf); state 0 may not move there."""
    P = np.zeros((3, 2, 3))
    P[0, 0, 0] = P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    P[2, 0, 0] = P[2, 1, 2] = 1.0
    cost = np.array([[1.0, 0.0], [np.inf, np.inf], [0.5, np.inf]])
    mdp = mg.TabularMDP.from_dense(P, [1 / 3] * 3)
    sol = no_warnings_solve(mdp, cost, discount=0.999, method=PI)
    assert sol.converged
    assert sol.values[1] == np.inf
    np.testing.assert_array_equal(sol.policy[0], [1.0, 0.0])
    np.testing.assert_array_equal(sol.policy[1], [0.0, 0.0])
    assert sol.values[0] == pytest.approx(1.0 / (1 - 0.999), rel=1e-13)
    assert sol.values[2] == pytest.approx(0.5 + 0.999 * sol.values[0], rel=1e-13)


def test_policy_iteration_reports_first_exit_values_that_fall_to_minus_infinity(
    zero_cost_cycle_problem,
):
    """Staying is free: the soft values fall to -inf, ever more slowly (the backup changes
    V by exp(V)), and Newton's steps ran down that slope to V = -23.6, where the change is
    below tol: it came back as converged."""
    problem = zero_cost_cycle_problem
    with pytest.warns(mg.ConvergenceWarning, match="is diverging"):
        sol = mg.soft_value_iteration(problem.mdp(), problem.cost, horizon=None, method=PI)
    assert not sol.converged
    assert sol.values[0] < -20.0
    with pytest.warns(mg.ConvergenceWarning, match=r"still changes by .* > tol \* temperature"):
        sol = mg.soft_value_iteration(
            problem.mdp(), problem.cost, horizon=None, method=PI, max_iter=30
        )
    assert not sol.converged


def test_policy_iteration_refuses_to_evaluate_a_policy_that_hardly_exits():
    """A random first-exit MDP (found by a fuzz run): from V = 0 the myopic policy of state
    3 stays put with probability 1 - 1e-31 (a self-loop of cost 0.29 against exits costing
    1.0 and more at temperature 0.01), so its evaluation is singular to float64.  The LU
    solve returned V = -2.3e30 although every cost is positive, and the solver then stopped
    at 'a fixed point that never exits'.  Such a policy is no longer evaluated (its
    expected exit time, the system's condition, is beyond 1e9 steps); plain backups take
    over and reach value iteration's answer."""
    inf = np.inf
    P = np.zeros((4, 4, 4))
    P[0, 0, 3] = P[0, 3, 1] = P[3, 0, 3] = 1.0
    P[0, 1, [1, 2]] = [0.7821790209810802, 0.2178209790189198]
    P[0, 2, [1, 3]] = [0.8824798196165838, 0.11752018038341604]
    P[3, 1, [2, 3]] = [0.6726348457803529, 0.32736515421964696]
    P[3, 2, [2, 3]] = [0.9152303583156212, 0.08476964168437887]
    P[3, 3, [0, 2]] = [0.4956915899938756, 0.5043084100061244]
    P[1, :, 1] = P[2, :, 2] = 1.0  # terminal
    cost = np.array(
        [
            [inf, inf, 0.21440332278512775, 0.7034713776762663],
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0],
            [0.2922081228396308, inf, 0.323356723242922, 0.5838014423131838],
        ]
    )
    terminal_cost = [0.19358031812374654, 0.5718811696606189, 0.8182623615763115, 0.2466]
    mdp = mg.TabularMDP.from_dense(P, np.full(4, 0.25), terminal=[False, True, True, False])
    kwargs = dict(temperature=0.01, terminal_cost=terminal_cost, tol=1e-12)
    plain = no_warnings_solve(mdp, cost, **kwargs)
    newton = no_warnings_solve(mdp, cost, method=PI, **kwargs)
    assert plain.converged and newton.converged
    np.testing.assert_allclose(newton.values, plain.values, rtol=1e-11)
    np.testing.assert_allclose(plain.values[[0, 3]], [0.85675988, 1.17156874], rtol=1e-8)


def test_expected_visitation_passes_the_method_on():
    grid = mg.GridWorld.from_text("S....\n.##..\n....G")
    cost = grid.cost({"step_length": 1.0})
    kwargs = dict(horizon=None, discount=0.999, temperature=0.5, tol=1e-13)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plain = mg.expected_visitation(grid.mdp, cost, **kwargs)
        newton = mg.expected_visitation(grid.mdp, cost, method=PI, **kwargs)
    np.testing.assert_allclose(newton.values, plain.values, rtol=1e-11)
    np.testing.assert_allclose(newton.state_actions, plain.state_actions, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize(
    ("method", "error", "match"),
    [
        ("newton", ValueError, r"method == 'newton', must be 'value_iteration' or"),
        ("", ValueError, r"method == '', must be"),
        (3, TypeError, r"method must be a str.*got int"),
        (None, TypeError, r"method must be a str.*got NoneType"),
    ],
)
@pytest.mark.parametrize("horizon", [None, 3])
def test_bad_method_is_refused_with_its_name(method, error, match, horizon):
    grid = mg.GridWorld.from_text("S.G")
    cost = grid.cost({"step_length": 1.0})
    with pytest.raises(error, match=match):
        mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, discount=0.9, method=method)
    with pytest.raises(error, match=match):
        mg.expected_visitation(grid.mdp, cost, horizon=horizon, discount=0.9, method=method)


@PROPERTY_SETTINGS
@given(problem=tiny_problems(allow_terminal=True))
def test_property_both_methods_reach_the_same_discounted_fixed_point(problem):
    """Random tiny MDPs with inf costs, terminal states and terminal costs, at discount 0.95:
    both solvers satisfy their stopping rule, and policy iteration's answer is a fixed
    point of the reference backup."""
    kwargs = dict(
        horizon=None,
        temperature=problem.temperature,
        discount=0.95,
        terminal_cost=problem.terminal_cost,
        tol=1e-13,
    )
    mdp = problem.mdp()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plain = mg.soft_value_iteration(mdp, problem.cost, **kwargs)
        newton = mg.soft_value_iteration(mdp, problem.cost, method=PI, **kwargs)
    assert plain.converged and newton.converged
    finite = np.isfinite(plain.values)
    np.testing.assert_array_equal(np.isfinite(newton.values), finite)
    scale = max(1.0, float(np.abs(plain.values[finite]).max(initial=0.0)))
    # value iteration stops on its last change: within discount / (1 - discount) of it
    np.testing.assert_allclose(newton.values[finite], plain.values[finite], atol=1e-10 * scale)
    backed_up, _, _ = soft_bellman_backup(problem.with_(discount=0.95), list(newton.values))
    backed_up = np.array(backed_up)
    np.testing.assert_array_equal(np.isfinite(backed_up), finite)
    np.testing.assert_allclose(backed_up[finite], newton.values[finite], atol=1e-12 * scale)


def test_value_iteration_settles_where_large_costs_cancel_against_the_next_values():
    """Costs of +-7e5 at discount 0.9 (a fuzz case): ``c`` and ``0.9 P V`` cancel to values
    whose rounding cycle spans several ulp of ``V`` itself, above the old floor (4 ulp of
    V), so the iteration never settled, and after 2000 sweeps its stall check called a
    discounted problem, which cannot diverge, "diverging"."""
    inf = np.inf
    successors = {
        (0, 0): {4: 0.5761582177083732, 5: 0.4238417822916269},
        (0, 1): {2: 0.39533831088440763, 3: 0.6046616891155925},
        (1, 0): {2: 0.015655961991339885, 3: 0.9843440380086601},
        (1, 1): {3: 0.7914385265613055, 4: 0.2085614734386945},
        (2, 0): {3: 1.0},
        (2, 1): {0: 1.0},
        (3, 0): {2: 0.005676039175433877, 4: 0.9943239608245661},
        (3, 1): {2: 1.0},
        (4, 0): {4: 1.0},
        (4, 1): {4: 1.0},
        (5, 0): {4: 1.0},
        (5, 1): {0: 0.17369744111959276, 5: 0.8263025588804073},
    }
    P = np.zeros((6, 2, 6))
    for (s, a), row in successors.items():
        for nxt, p in row.items():
            P[s, a, nxt] = p
    cost = np.array(
        [
            [-442545.72027180216, 861736.0129489093],
            [401648.73018516746, 410260.25848548755],
            [605955.6689795682, inf],
            [-470488.3867388603, -658832.7572330527],
            [0.0, 0.0],
            [-679344.0576396139, -32902.03417586901],
        ]
    )
    terminal = [False, False, False, False, True, False]
    mdp = mg.TabularMDP.from_dense(P, np.full(6, 1 / 6), terminal=terminal)
    kwargs = dict(discount=0.9, terminal_cost=np.full(6, 0.8943009043256719), tol=1e-12)
    plain = no_warnings_solve(mdp, cost, **kwargs)
    newton = no_warnings_solve(mdp, cost, method=PI, **kwargs)
    assert plain.converged and plain.n_iterations < 1000
    np.testing.assert_allclose(plain.values, newton.values, rtol=1e-11)
    np.testing.assert_allclose(plain.policy, newton.policy, atol=1e-9)


def review_fuzz_case(target: int):
    """Case ``target`` of a review's fuzz of random sparse MDPs (seed 1)."""
    rng = np.random.default_rng(1)
    for _ in range(target + 1):
        S, A, K = int(rng.integers(3, 25)), int(rng.integers(2, 4)), int(rng.integers(1, 4))
        successors = rng.integers(0, S, size=(S, A, K))
        weights = rng.random((S, A, K)) ** 3
        terminal = rng.random(S) < 0.15
        terminal[0] = False
        gamma = float(rng.choice([1.0, 1.0, 0.999, 0.99, 0.9]))
        if gamma == 1.0 and not terminal.any():
            terminal[-1] = True
        tau = float(rng.choice([1.0, 0.3, 0.05, 0.0]))
        cost = rng.random((S, A)) * float(rng.choice([0.5, 2.0, 10.0, 1e3]))
        if rng.random() < 0.2:
            cost[rng.random((S, A)) < 0.2] = np.inf
    initial = np.eye(S)[0]
    mdp = mg.TabularMDP(successors, weights / weights.sum(-1, keepdims=True), initial, terminal)
    return mdp, cost, gamma, tau


@pytest.mark.parametrize("case", [358, 664])
def test_a_first_exit_stop_that_the_certificate_refuses_is_iterated_on(case):
    """The exit-time certificate (last change times the expected steps to exit within tol)
    used to end the run with converged=False when Newton's last step landed between tol / T
    and tol; value iteration converged on the same problems.  Now the iteration goes on
    until the product meets tol."""
    mdp, cost, gamma, tau = review_fuzz_case(case)
    assert gamma == 1.0
    plain = no_warnings_solve(mdp, cost, temperature=tau)  # the default tol, 1e-10
    newton = no_warnings_solve(mdp, cost, temperature=tau, method=PI)
    assert plain.converged and newton.converged
    finite = np.isfinite(plain.values)
    np.testing.assert_array_equal(np.isfinite(newton.values), finite)
    np.testing.assert_allclose(newton.values[finite], plain.values[finite], rtol=1e-8, atol=1e-8)


def test_policy_iteration_stopped_by_max_iter_returns_one_backup():
    """Stopped by max_iter, the values came from the last policy evaluation but Q and the
    policy from the backup before it (|V - softmin Q| = 310 on four-rooms)."""
    grid = mg.load_map("four-rooms", slip=0.2)
    cost = grid.cost(np.ones(len(grid.feature_names)))
    with pytest.warns(mg.ConvergenceWarning, match="did not converge") as caught:
        sol = mg.soft_value_iteration(
            grid.mdp, cost, horizon=None, discount=0.999, method=PI, max_iter=2
        )
    assert "use method='policy_iteration'" not in str(caught[0].message)  # not itself
    live = ~grid.mdp.terminal
    expected_policy = np.exp(sol.values[live, None] - sol.q_values[live])
    np.testing.assert_allclose(sol.policy[live], expected_policy, rtol=1e-12, atol=1e-300)


def test_policy_iteration_works_at_a_discount_a_hair_below_one():
    """Without terminal states the expected discounted steps are 1 / (1 - discount) = 1e10
    here; the limit on first-exit exit times (1e9) refused every evaluation, so policy
    iteration ran as value iteration and stopped at max_iter."""
    discount = 1.0 - 1e-10
    sol = no_warnings_solve(
        self_loop_mdp(), [[1.0, 2.5]], discount=discount, method=PI, max_iter=50
    )
    expected = softmin_of(np.array([1.0, 2.5]), 1.0) / (1.0 - discount)
    assert sol.converged and sol.n_iterations <= 5
    assert sol.values[0] == pytest.approx(expected, rel=1e-6)


def slow_exit_mdp():
    """A random first-exit MDP of a probe (10 states, 4 terminal): at temperature 100 and
    costs near 1e-4 the soft policy takes ~1.6e4 steps to exit, and V(3) = -10580.07."""
    successors = {
        (0, 0): {3: 1.0}, (0, 1): {2: 0.893048053521217, 8: 0.10695194647878299},
        (0, 2): {1: 1.0}, (3, 0): {1: 1.0}, (3, 1): {7: 1.0}, (3, 2): {1: 1.0},
        (4, 0): {0: 1.0}, (4, 1): {1: 0.11445944887311216, 7: 0.8855405511268878},
        (4, 2): {5: 0.6145237593114717, 6: 0.14819835702469578, 9: 0.23727788366383248},
        (5, 0): {3: 1.0}, (5, 1): {9: 1.0}, (5, 2): {9: 1.0},
        (7, 0): {4: 1.0}, (7, 1): {6: 1.0}, (7, 2): {8: 1.0},
        (8, 0): {2: 1.0}, (8, 1): {8: 1.0},
        (8, 2): {3: 0.03441867853143682, 4: 0.9655813214685632},
        (9, 0): {7: 0.056151207079207205, 8: 0.13517802744510943, 9: 0.8086707654756833},
        (9, 1): {0: 0.7258444424489163, 6: 0.008599008304664564, 7: 0.2655565492464192},
        (9, 2): {3: 0.32881616410972886, 6: 0.02183601266361611, 8: 0.6493478232266551},
    }  # fmt: skip
    terminal = np.zeros(10, bool)
    terminal[[0, 1, 2, 6]] = True
    P = np.zeros((10, 3, 10))
    for s in np.flatnonzero(terminal):
        P[s, :, s] = 1.0
    for (s, a), row in successors.items():
        for nxt, p in row.items():
            P[s, a, nxt] = p
    P /= P.sum(axis=2, keepdims=True)
    cost = np.array(
        [
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            [4.5730479328408234e-05, 0.00013654588424942305, 0.0009141668311080007],
            [0.00022108249296092042, 0.00037628181858640733, 0.0003193086025959049],
            [0.0006210918595038308, 0.0004617186811888543, 8.505352828832691e-06],
            [0, 0, 0],
            [np.inf, 0.0007656660563083954, 0.0005318191934478527],
            [0.0006802394591386178, 0.000879705344594415, 0.000422641707841528],
            [0.0004792499811012141, 0.0008148684600767125, np.inf],
        ]
    )
    terminal_cost = [
        0.0009453784850100138, 3.2174572373664944e-05, 0.00018826345800643997, 0.0,
        0.0, 0.0, 0.0005110924767437999, 0.0, 0.0, 0.0,
    ]  # fmt: skip
    mdp = mg.TabularMDP.from_dense(P, np.full(10, 0.1), terminal=terminal)
    return mdp, cost, terminal_cost


@pytest.mark.parametrize("tol", [1e-2, 1e-6, 1e-12])
def test_a_loose_tol_does_not_turn_newton_off_where_it_is_needed(tol):
    """At tol = 1e-2 the stops the exit-time certificate refused used to switch Newton's
    steps off; plain backups then crawled for 100,000 sweeps (4 s) and warned, where
    tol = 1e-6 converged in 17 iterations."""
    mdp, cost, terminal_cost = slow_exit_mdp()
    sol = no_warnings_solve(
        mdp, cost, temperature=100.0, terminal_cost=terminal_cost, tol=tol, method=PI
    )
    assert sol.converged and sol.n_iterations < 30
    assert sol.values[3] == pytest.approx(-10580.068718, rel=max(tol, 1e-10))
    backed_up = mg.soft_value_iteration(
        mdp, cost, horizon=1, temperature=100.0, terminal_cost=sol.values
    ).values[0]
    assert np.abs(backed_up - sol.values).max() <= tol * np.abs(sol.values).max()


@pytest.mark.parametrize("tol", [1e-13, 1e-15])
def test_hard_min_policy_iteration_does_not_cycle_between_near_ties(tol):
    """At temperature 0 near-ties (within TIE_RTOL) flip the evaluated policy: Newton's
    steps alternated between two policies, every other one a stall, so the stall count kept
    resetting; after 2000 iterations a 'stalled ... float64 rounding' warning came back
    where value iteration converges in 44-50."""
    grid = mg.load_map("campus", slip=0.2)
    cost = grid.cost({"step_length": 1.0})
    kwargs = dict(temperature=0.0, discount=0.5, tol=tol)
    plain = no_warnings_solve(grid.mdp, cost, **kwargs)
    newton = no_warnings_solve(grid.mdp, cost, method=PI, **kwargs)
    assert plain.converged and newton.converged and newton.n_iterations < 100
    np.testing.assert_allclose(newton.values, plain.values, rtol=0, atol=1e-12)


# ------------------------------------------------ an expensive goal: a proper start
def ring_with_expensive_goal(goal_cost: float):
    """Five states on a ring, action ``a`` moves ``a`` steps on; state 4 is the goal.

    Every path ends at the goal and pays its terminal cost once, so the first-exit policy
    does not depend on ``goal_cost`` and ``V = V(goal_cost = 0) + goal_cost``.  From
    ``V = 0`` the moves into a goal of cost 1e3 get probability ``exp(-1e3)``, which
    underflows to 0: that first policy never exits, and its evaluation is refused.
    """
    P = np.zeros((5, 3, 5))
    for s in range(5):
        for a in range(3):
            P[s, a, (s + a) % 5] = 1.0
    terminal = np.arange(5) == 4
    mdp = mg.TabularMDP.from_dense(P, np.eye(5)[0], terminal)
    cost = np.random.default_rng(0).uniform(0.5, 1.5, (5, 3))
    return mdp, cost, np.where(terminal, goal_cost, 0.0)


@pytest.mark.parametrize("goal_cost", [1e3, 1e5, 1e8])
def test_policy_iteration_starts_from_a_proper_policy_where_the_goal_is_expensive(goal_cost):
    """Policy iteration fell back to plain backups (21,938 of them at 1e3; max_iter at
    1e5): it now starts Newton from the uniform policy over the allowed actions."""
    mdp, cost, terminal_cost = ring_with_expensive_goal(goal_cost)
    free = no_warnings_solve(mdp, cost, method=PI)
    sol = no_warnings_solve(mdp, cost, terminal_cost=terminal_cost, method=PI)
    assert sol.converged and sol.n_iterations <= 20
    # the closed form: the same policy, every value shifted by the goal's cost
    np.testing.assert_allclose(sol.values, free.values + goal_cost, rtol=1e-13, atol=0)
    np.testing.assert_allclose(sol.policy, free.policy, atol=1e-7 * max(1.0, goal_cost / 1e5))
    # the independent side: the plain-Python soft Bellman backup leaves V where it is
    problem = Problem(
        P=mdp.to_dense(),
        cost=cost,
        terminal_cost=terminal_cost,
        terminal=np.array(mdp.terminal),
        initial=np.array(mdp.initial),
        horizon=1,
        temperature=1.0,
    )
    backed, _, policy = soft_bellman_backup(problem, sol.values.tolist())
    np.testing.assert_allclose(backed, sol.values, rtol=1e-13)
    np.testing.assert_allclose(policy, sol.policy, atol=1e-9)


@pytest.mark.parametrize("goal_cost", [1e3, 1e5])
@pytest.mark.parametrize(
    "temperature, forbidden",
    [(0.0, False), (0.0, True), (1.0, True)],
    ids=["hard-min", "hard-min-with-inf-costs", "soft-with-inf-costs"],
)
def test_policy_iterations_uniform_start_at_temperature_0_and_with_forbidden_actions(
    goal_cost, temperature, forbidden, monkeypatch
):
    """The uniform start (dp._evaluate_uniform_policy) was tested at temperature 1 with
    finite costs only.  At temperature 0 the backup's policy from V = 0 avoids the goal as
    well; with +inf costs the uniform policy must spread over the allowed actions only."""
    from maxent_grid import dp

    mdp, cost, terminal_cost = ring_with_expensive_goal(goal_cost)
    if forbidden:  # every state still reaches the goal: 0 -> 1 -> 3 -> 4, 2 -> 4
        cost = cost.copy()
        cost[0, 2] = cost[1, 1] = cost[3, 2] = np.inf
    starts = []
    uniform = dp._evaluate_uniform_policy

    def spy(*args):
        starts.append(args[4])  # the temperature
        return uniform(*args)

    monkeypatch.setattr(dp, "_evaluate_uniform_policy", spy)
    kwargs = dict(temperature=temperature, method=PI)
    sol = no_warnings_solve(mdp, cost, terminal_cost=terminal_cost, **kwargs)
    assert starts == [temperature]  # the uniform start was taken, once
    assert sol.converged and sol.n_iterations <= 20
    assert np.isfinite(sol.values).all()
    if forbidden:  # forbidden actions get no probability
        assert (sol.policy[np.isinf(cost)] == 0.0).all()
    # the closed form: every path pays the goal's cost once
    free = no_warnings_solve(mdp, cost, **kwargs)
    np.testing.assert_allclose(sol.values, free.values + goal_cost, rtol=1e-13, atol=0)
    np.testing.assert_allclose(sol.policy, free.policy, atol=1e-7 * max(1.0, goal_cost / 1e5))
    if goal_cost == 1e3:  # plain value iteration, run to convergence (about 2,000 backups)
        plain = no_warnings_solve(
            mdp, cost, terminal_cost=terminal_cost, temperature=temperature,
            max_iter=10**6, tol=1e-13,
        )  # fmt: skip
        assert plain.converged and plain.n_iterations > 100 * sol.n_iterations
        np.testing.assert_allclose(sol.values, plain.values, rtol=1e-13, atol=0)
        np.testing.assert_allclose(sol.policy, plain.policy, atol=1e-10)


def test_value_iteration_climbing_to_an_expensive_goal_says_so():
    mdp, cost, terminal_cost = ring_with_expensive_goal(1e5)
    with pytest.warns(mg.ConvergenceWarning) as caught:
        sol = mg.soft_value_iteration(
            mdp, cost, horizon=None, terminal_cost=terminal_cost, max_iter=2000
        )
    assert not sol.converged
    (message,) = [str(w.message) for w in caught]
    assert "still climbing" in message and "method='policy_iteration'" in message
    assert "zero-cost cycles" not in message  # the misleading old guess


def test_expected_visitation_of_an_unconverged_solve_says_it_did_not_converge():
    """The occupancy of value iteration's unconverged policy (which avoids the costly goal)
    was reported as "states ... never reach a terminal state", with no word of the solve."""
    mdp, cost, terminal_cost = ring_with_expensive_goal(1e5)
    with pytest.warns(mg.ConvergenceWarning):
        with pytest.raises(ValueError, match=r"did not converge after 2000 iterations.*never"):
            mg.expected_visitation(
                mdp, cost, horizon=None, terminal_cost=terminal_cost, max_iter=2000
            )
    ev = mg.expected_visitation(mdp, cost, horizon=None, terminal_cost=terminal_cost, method=PI)
    assert ev.states[4] == pytest.approx(1.0)  # every path arrives at the goal once
