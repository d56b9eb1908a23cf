"""iLQR / DDP: exact on linear-quadratic problems, monotone and stationary on nonlinear ones.

* On a linear-quadratic problem (with linear, cross and time-varying terms) iLQR converges
  in one iteration to the soft-LQR solution: the same mode, gains, curvatures and
  log-partition.
* On nonlinear problems (a kinematic car driven to a target, a pendulum given as a plain
  Python function with finite-difference derivatives) the cost decreases monotonically and
  the gradient at the solution is near zero, checked both by the solver's adjoint gradient
  and by central finite differences of the total cost (an independent reference).
* DDP (second-order dynamics terms) reaches the same stationary point.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from maxent_grid.continuous import (
    FunctionCost,
    FunctionDynamics,
    LinearDynamics,
    QuadraticCost,
    TrackingCost,
    ilqr,
    sample_laplace,
    soft_lqr,
)
from maxent_grid.continuous.lane import KinematicCar
from maxent_grid.exceptions import ConvergenceWarning


def lq_problem(horizon=12, seed=0):
    rng = np.random.default_rng(seed)
    A = np.eye(3) + 0.1 * rng.standard_normal((horizon, 3, 3))
    B = rng.standard_normal((3, 2))
    L = rng.standard_normal((horizon, 3, 3))
    Q = L @ np.swapaxes(L, -1, -2) / 3
    R = np.diag([0.5, 2.0])
    extras = dict(
        q=rng.standard_normal((horizon, 3)),
        r=rng.standard_normal(2),
        N=0.1 * rng.standard_normal((2, 3)),
        Qf=5 * np.eye(3),
        qf=[1.0, 0.0, -1.0],
    )
    return A, B, Q, R, extras


@pytest.mark.parametrize("method", ["ilqr", "ddp"])
def test_lq_problem_converges_in_one_iteration_to_soft_lqr(method):
    A, B, Q, R, extras = lq_problem()
    horizon, x0, tau = 12, np.array([1.0, -2.0, 0.5]), 0.7
    lqr = soft_lqr(A, B, Q, R, horizon=horizon, temperature=tau, **extras)
    cost = QuadraticCost(Q, np.broadcast_to(R, (horizon, 2, 2)), **extras)
    u_init = np.random.default_rng(3).standard_normal((horizon, 2))
    sol = ilqr(LinearDynamics(A, B), cost, x0, u_init, temperature=tau, method=method)
    assert sol.converged and sol.n_iterations == 1
    marg = lqr.marginals(x0)
    np.testing.assert_allclose(sol.u, marg.control_mean, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(sol.x, marg.state_mean, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(sol.K, lqr.K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sol.Quu, lqr.Quu, rtol=1e-12)
    np.testing.assert_allclose(sol.k, 0.0, atol=1e-9)  # nothing left to improve
    assert sol.log_partition == pytest.approx(float(lqr.log_partition(x0)), rel=1e-10)
    assert sol.gradient_norm < 1e-8
    assert sol.cost_history[1] == pytest.approx(sol.cost, rel=1e-14)


def car_problem(horizon=25):
    target = np.array([12.0, 3.0, 0.0, 6.0])
    cost = TrackingCost(
        [0.0, 0.0, 1.0, 0.1],
        target,
        control_weight=[0.5, 20.0],
        terminal_weight=[10.0, 10.0, 10.0, 1.0],
    )
    return KinematicCar(dt=0.2), cost, np.array([0.0, 0.0, 0.0, 5.0]), np.zeros((horizon, 2))


def finite_difference_gradient(dyn, cost, x0, u, h=1e-6):
    grad = np.zeros_like(u)
    for index in np.ndindex(u.shape):
        up, um = u.copy(), u.copy()
        up[index] += h
        um[index] -= h
        jp = cost.total(dyn.rollout(x0, up), up)
        jm = cost.total(dyn.rollout(x0, um), um)
        grad[index] = (jp - jm) / (2 * h)
    return grad


@pytest.mark.parametrize("method", ["ilqr", "ddp"])
def test_nonlinear_car_monotone_and_stationary(method):
    dyn, cost, x0, u_init = car_problem()
    sol = ilqr(dyn, cost, x0, u_init, method=method, tol=1e-12)
    assert sol.converged, sol.message
    assert sol.n_iterations >= 2
    assert np.all(np.diff(sol.cost_history) <= 0)
    initial_grad = finite_difference_gradient(dyn, cost, x0, u_init)
    fd = finite_difference_gradient(dyn, cost, x0, np.asarray(sol.u))
    assert np.linalg.norm(fd) < 1e-5 * np.linalg.norm(initial_grad)
    assert sol.gradient_norm < 1e-5 * np.linalg.norm(initial_grad)
    np.testing.assert_allclose(sol.gradient, fd, atol=1e-5)
    np.testing.assert_allclose(sol.x, dyn.rollout(x0, sol.u), atol=1e-12)
    assert sol.cost == pytest.approx(float(cost.total(sol.x, sol.u)))
    assert np.abs(sol.x[-1, :2] - [12.0, 3.0]).max() < 0.5


def test_ilqr_solution_is_stationary_for_ddp():
    # Both find stationary points (possibly different local minima from the same start);
    # DDP started at the iLQR solution does not move.
    dyn, cost, x0, u_init = car_problem()
    a = ilqr(dyn, cost, x0, u_init, method="ilqr", tol=1e-13)
    b = ilqr(dyn, cost, x0, a.u, method="ddp", tol=1e-10)
    assert b.converged and b.n_iterations == 0
    np.testing.assert_array_equal(a.u, b.u)
    assert not np.allclose(a.Quu, b.Quu)  # DDP's curvature has the second-order terms


def pendulum(x, u):
    """Damped pendulum, angle 0 hanging down; plain Python, 1-D arrays."""
    theta, omega = x
    dt = 0.05
    omega_next = omega + dt * (-9.81 * np.sin(theta) - 0.1 * omega + u[0])
    return np.array([theta + dt * omega_next, omega_next])


def test_plain_callables_with_finite_differences():
    target = np.array([np.pi, 0.0])
    cost = FunctionCost(
        lambda x, u, t: 0.05 * u[0] ** 2 + 0.1 * (x[0] - np.pi) ** 2,
        lambda x: 50.0 * np.sum((x - target) ** 2),
    )
    x0 = np.array([0.0, 0.0])
    u_init = np.full((60, 1), 0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = ilqr(pendulum, cost, x0, u_init, tol=1e-10, max_iter=300)
    assert sol.converged, sol.message
    assert np.all(np.diff(sol.cost_history) <= 0)
    assert sol.cost < 0.2 * sol.cost_history[0]
    assert abs(sol.x[-1, 0] - np.pi) < 0.1  # swung up
    dyn = FunctionDynamics(pendulum, 2, 1)
    fd = finite_difference_gradient(dyn, cost, x0, np.asarray(sol.u), h=1e-5)
    scale = np.linalg.norm(finite_difference_gradient(dyn, cost, x0, u_init, h=1e-5))
    assert np.linalg.norm(fd) < 1e-4 * scale


def test_finite_difference_jacobians_match_analytic():
    car = KinematicCar()
    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (5, 4)) + [0, 0, 0, 8]
    u = rng.normal(0, 0.1, (5, 2))
    fx, fu = car.jacobians(x, u, 0)
    generic = FunctionDynamics(car.step, 4, 2, vectorized=True, time_varying=True)
    gx, gu = generic.jacobians(x, u, 0)
    np.testing.assert_allclose(gx, fx, atol=1e-7)
    np.testing.assert_allclose(gu, fu, atol=1e-7)


def test_time_varying_cost_with_start_time_is_the_tail_of_the_full_solve():
    # Bellman: re-solving from (x_t, t) gives the tail of the full solution.
    horizon = 10
    target = np.stack([np.sin(0.3 * np.arange(horizon + 1)), np.zeros(horizon + 1)], axis=1)
    cost = TrackingCost([5.0, 0.1], target, control_weight=[0.2], terminal_weight=[5.0, 0.1])
    dyn = LinearDynamics([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]])
    full = ilqr(dyn, cost, [0.0, 0.0], np.zeros((horizon, 1)))
    t = 4
    tail = ilqr(dyn, cost, full.x[t], np.zeros((horizon - t, 1)), start_time=t)
    np.testing.assert_allclose(tail.u, full.u[t:], atol=1e-9)
    np.testing.assert_allclose(tail.K, full.K[t:], atol=1e-9)
    wrong = ilqr(dyn, cost, full.x[t], np.zeros((horizon - t, 1)), start_time=0)
    assert np.abs(wrong.u - full.u[t:]).max() > 0.1  # times must be absolute


def test_max_iter_warns_with_the_knob():
    dyn, cost, x0, u_init = car_problem()
    with pytest.warns(ConvergenceWarning, match="raise max_iter"):
        sol = ilqr(dyn, cost, x0, u_init, max_iter=1)
    assert not sol.converged and sol.n_iterations == 1


def test_laplace_quantities_at_the_mode():
    dyn, cost, x0, u_init = car_problem()
    sol = ilqr(dyn, cost, x0, u_init, temperature=0.5)
    np.testing.assert_allclose(sol.covariance, 0.5 * np.linalg.inv(sol.Quu), rtol=1e-12)
    log_det = sum(np.linalg.slogdet(q / (2 * np.pi * 0.5))[1] for q in sol.Quu)
    # V_0 of the local quadratic model also holds the (vanishing) Newton step k'Q_u + ...
    assert sol.soft_value == pytest.approx(sol.cost + 0.25 * log_det, abs=1e-6)
    assert sol.log_partition == pytest.approx(-sol.soft_value / 0.5)
    marg = sol.marginals()
    np.testing.assert_allclose(marg.state_mean, sol.x, atol=1e-4)  # + the tiny step k
    assert np.all(marg.state_std[0] == 0) and np.all(marg.state_std[2:, 1] > 0)
    hard = ilqr(dyn, cost, x0, u_init, temperature=0.0)
    assert hard.soft_value == pytest.approx(hard.cost)
    with pytest.raises(ValueError, match="log_partition is undefined at temperature 0"):
        _ = hard.log_partition


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(u_init=np.zeros(5)), ValueError, r"u_init has shape \(5,\)"),
        (dict(u_init=np.zeros((0, 2))), ValueError, r"u_init has shape \(0, 2\)"),
        (dict(x0=[0.0, 0.0]), ValueError, r"dynamics has n_state=4, .* x0 has 2 entries"),
        (dict(temperature=-0.5), ValueError, r"temperature == -0.5, must be >= 0"),
        (dict(method="newton"), ValueError, r"method == 'newton'"),
        (dict(max_iter=0), ValueError, r"max_iter == 0, must be >= 1"),
        (dict(tol=0.0), ValueError, r"tol == 0.0, must be > 0"),
        (dict(start_time=-1), ValueError, r"start_time == -1"),
        (dict(x0=[0.0, np.nan, 0.0, 1.0]), ValueError, r"x0 contains NaN"),
        (dict(dynamics="car"), TypeError, r"dynamics must be a maxent_grid.continuous.Dynamics"),
        (dict(cost=3.0), TypeError, r"cost must be a maxent_grid.continuous.Cost"),
        (dict(line_search=[2.0]), ValueError, r"line_search step sizes must be in \(0, 1\]"),
    ],
)
def test_ilqr_rejects_bad_input(kwargs, error, match):
    dyn, cost, x0, u_init = car_problem(horizon=5)
    args = dict(dynamics=dyn, cost=cost, x0=x0, u_init=u_init)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        ilqr(args.pop("dynamics"), args.pop("cost"), args.pop("x0"), args.pop("u_init"), **args)


def test_time_varying_cost_too_short_for_the_solve():
    target = np.zeros((6, 2))  # 5 stage times
    cost = TrackingCost([1.0, 1.0], target, n_control=1)
    dyn = LinearDynamics(np.eye(2), [[1.0], [0.0]])
    with pytest.raises(ValueError, match=r"cost has per-step terms for times 0..4, but .* time 6"):
        ilqr(dyn, cost, [0.0, 0.0], np.zeros((5, 1)), start_time=2)


def test_non_finite_initial_rollout_is_rejected():
    dyn = FunctionDynamics(lambda x, u: x * np.exp(50 * u), 1, 1)
    cost = QuadraticCost([[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="non-finite cost or state"):
        ilqr(dyn, cost, [1.0], np.full((20, 1), 20.0))


def test_ilqr_names_mismatched_or_malformed_inputs():
    dyn = LinearDynamics(np.eye(2), [[0.0], [1.0]])
    cost = QuadraticCost(np.eye(2), np.eye(1))
    x0, u0 = [1.0, 0.0], np.zeros((3, 1))
    with pytest.raises(ValueError, match=r"cost has n_state=3, n_control=1 .*x0 has 2 entries"):
        ilqr(dyn, QuadraticCost(np.eye(3), np.eye(1)), x0, u0)
    with pytest.raises(ValueError, match=r"cost has n_state=2, n_control=2"):
        ilqr(dyn, QuadraticCost(np.eye(2), np.eye(2)), x0, u0)
    with pytest.raises(ValueError, match=r"dynamics function returned shape \(3,\)"):
        ilqr(lambda x, u: np.zeros(3), cost, x0, u0)
    with pytest.raises(TypeError, match=r"regularization must be a real number, got str"):
        ilqr(dyn, cost, x0, u0, regularization="a")
    with pytest.raises(ValueError, match=r"regularization == -1\.0, must be >= 0"):
        ilqr(dyn, cost, x0, u0, regularization=-1.0)
    sol = soft_lqr(np.eye(2), [[0.0], [1.0]], np.eye(2), np.eye(1), horizon=3)
    wrong = LinearDynamics(np.eye(3), np.ones((3, 1)))
    with pytest.raises(ValueError, match=r"the solution's states have 2 entries"):
        sample_laplace(wrong, sol, rng=0, n_samples=2, x0=[0.0, 0.0])


# ------------------------------------------------------ review probe (session 7)
def test_no_laplace_approximation_without_positive_curvature():
    """A free control (zero control weight) has log Z = +inf; the regularised final pass
    used to report log Z = 9.16 (16.07 at weight 1e-12) and a covariance of 1e6 instead.
    A cost unbounded below in the controls likewise ended at cost -1.2e171."""
    from maxent_grid.continuous import FunctionCost, TrackingCost

    dyn = LinearDynamics([[1.0]], [[1.0]])
    match = "Quu at the ilqr solution is not positive definite: the Laplace approximation"
    with pytest.raises(ValueError, match=match):
        ilqr(dyn, TrackingCost([1.0], [0.0], control_weight=[0.0]), [1.0], np.zeros((3, 1)))
    concave = FunctionCost(lambda x, u, t: float(x @ x - 2.0 * u @ u))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        with pytest.raises(ValueError, match=match):
            ilqr(dyn, concave, [1.0], np.zeros((3, 1)))
    sol = ilqr(dyn, TrackingCost([1.0], [0.0], control_weight=[1e-3]), [1.0], np.zeros((3, 1)))
    assert sol.regularization == 0.0 and np.isfinite(sol.log_partition)


def test_a_negative_state_cost_is_named_when_quu_is_not_positive_definite():
    """With R = 1 and Q = Qf = -10 I the control cost is positive definite, and Quu fails
    through the state cost in the value: the message named only the control cost."""
    dyn = LinearDynamics(np.eye(2), [[0.0], [1.0]])
    cost = QuadraticCost(-10.0 * np.eye(2), [[1.0]], Qf=-10.0 * np.eye(2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        with pytest.raises(ValueError, match=r"make the state costs \(Q, Qf\) positive semi"):
            ilqr(dyn, cost, [1.0, 0.0], np.zeros((5, 1)))


def test_regularization_above_its_maximum_is_rejected():
    dyn = LinearDynamics([[1.0]], [[1.0]])
    cost = QuadraticCost(np.eye(1), np.eye(1))
    with pytest.raises(ValueError, match="regularization == 1.0 exceeds max_regularization"):
        ilqr(dyn, cost, [1.0], np.zeros((3, 1)), regularization=1.0, max_regularization=1e-3)


def test_step_and_rollout_name_bad_shapes_and_values():
    dyn = LinearDynamics([[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]])
    with pytest.raises(ValueError, match=r"x has shape \(3,\) and u \(1,\); expected"):
        dyn.step([1.0, 2.0, 3.0], [0.0], 0)
    with pytest.raises(ValueError, match="x0 contains NaN or inf"):
        dyn.rollout([np.nan, 2.0], np.zeros((3, 1)))
    with pytest.raises(ValueError, match="controls contains NaN or inf"):
        dyn.rollout([1.0, 2.0], np.full((3, 1), np.inf))


# ------------------------------------------------------------------ probe 4 (bad input)
@pytest.mark.parametrize("temperature", [0.0, 0.5, 1.0])
def test_soft_value_is_the_documented_formula_before_convergence(temperature):
    """An unconverged solve's soft_value also held the last pass's predicted reduction
    sum_t (k'Qu + k'Quu k / 2): at temperature 0 it was 3.89 for a cost of 8.54."""
    from maxent_grid.continuous.lane import make_lane_problem

    problem = make_lane_problem(horizon=10, start_lateral=0.8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        sol = ilqr(
            problem.dynamics, problem.cost, problem.x0, problem.u_init,
            temperature=temperature, max_iter=1,
        )  # fmt: skip
    assert not sol.converged
    # Independent pieces: the trajectory's cost by Cost.total, the log-dets by slogdet.
    x = problem.dynamics.rollout(problem.x0, sol.u)
    np.testing.assert_allclose(sol.x, x, rtol=1e-12)
    cost = float(problem.cost.total(x, sol.u))
    assert sol.cost == pytest.approx(cost, rel=1e-12)
    if temperature == 0:
        assert sol.soft_value == sol.cost
        return
    signs, logdets = np.linalg.slogdet(np.asarray(sol.Quu) / (2 * np.pi * temperature))
    assert np.all(signs > 0)
    expected = cost + 0.5 * temperature * logdets.sum()
    assert sol.soft_value == pytest.approx(expected, rel=1e-12)
    assert sol.log_partition == pytest.approx(-expected / temperature, rel=1e-12)


def test_linear_dynamics_copy_the_callers_arrays():
    """Per-step arrays were frozen in the caller's hands; time-invariant ones aliased."""
    A, B = np.stack([np.eye(2)] * 3), np.ones((3, 2, 1))
    dyn = LinearDynamics(A, B)
    assert A.flags.writeable and B.flags.writeable
    A[0, 0, 0] = 2.0  # the caller may still write its own array ...
    np.testing.assert_array_equal(dyn.step([1.0, 1.0], [0.0], 0), [1.0, 1.0])  # ... unseen
    A2, B2 = np.eye(2), np.ones((2, 1))
    dyn2 = LinearDynamics(A2, B2)
    A2[0, 0] = 100.0
    np.testing.assert_array_equal(dyn2.step([1.0, 1.0], [0.0], 0), [1.0, 1.0])
    assert not dyn2.A.flags.writeable and not dyn.B.flags.writeable


def test_short_time_varying_dynamics_are_named_everywhere():
    """rollout, sample_laplace and the learner raised a raw IndexError."""
    dyn = LinearDynamics(np.stack([np.eye(2)] * 3), np.ones((3, 2, 1)))  # times 0..2
    with pytest.raises(ValueError, match=r"dynamics are defined for times 0\.\.2, but this solve"):
        ilqr(dyn, QuadraticCost(np.eye(2), [[1.0]]), [1.0, 0.0], np.zeros((5, 1)))
    match = r"dynamics are defined for times 0\.\.2, but this rollout needs time 4 \(start_time"
    with pytest.raises(ValueError, match=match):
        dyn.rollout([1.0, 0.0], np.zeros((5, 1)))
    with pytest.raises(ValueError, match=r"but this rollout needs time 3"):
        dyn.rollout([1.0, 0.0], np.zeros((2, 1)), start_time=2)
    np.testing.assert_array_equal(dyn.rollout([1.0, 0.0], np.ones((3, 1)))[-1], [4.0, 3.0])
    sol = soft_lqr(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], horizon=6)
    with pytest.raises(ValueError, match=r"but sampling this solution needs time 5"):
        sample_laplace(dyn, sol, rng=0, x0=[1.0, 0.0])
    with pytest.raises(ValueError, match=r"t == 3 is outside the times 0\.\.2 that LinearDyn"):
        dyn.step([1.0, 0.0], [0.0], 3)
    with pytest.raises(ValueError, match=r"t == -1 is outside"):  # used to wrap to step 2
        dyn.step([1.0, 0.0], [0.0], -1)


def test_ilqr_checks_every_cost_term_against_the_problem():
    from maxent_grid.continuous import HalfPlaneCost, ResidualCost, WeightedCost

    dyn = LinearDynamics([[1.0]], [[1.0]])
    effort = TrackingCost([0.0], control_weight=[1.0], name="u")
    wall = HalfPlaneCost([0.0, 1.0], 1.0, name="wall")  # for 2 states
    match = r"cost term 0 \('wall'\) has n_state=2 \(HalfPlaneCost 'wall'\), but x0 has 1 entries"
    with pytest.raises(ValueError, match=match):
        ilqr(dyn, WeightedCost([wall, ResidualCost(lambda x: x)]), [1.0], np.zeros((3, 1)))
    lateral = ResidualCost(lambda x: x[..., 1], name="lateral")
    with pytest.raises(ValueError, match=r"residual function of ResidualCost 'lateral' failed"):
        ilqr(dyn, lateral + effort, [1.0], np.zeros((3, 1)))
    vector = FunctionCost(lambda x, u, t: x * u, name="xu")
    with pytest.raises(ValueError, match=r"stage function of FunctionCost 'xu' returned shape"):
        ilqr(dyn, vector, [1.0], np.zeros((3, 1)))
