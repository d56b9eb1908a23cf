"""Costs: analytic derivatives against finite differences, the 1/2 convention, algebra.

Every analytic ``stage_derivatives`` / ``terminal_derivatives`` is compared with the base
class's central finite differences (``Cost.stage_derivatives``), an independent reference.
Residual costs report the Gauss-Newton curvature, equal to the true Hessian for affine
residuals (half-planes) and checked against ``2 J'J`` for the lane's double well.
"""

from __future__ import annotations

import numpy as np
import pytest

from maxent_grid.continuous import (
    ControlHalfPlaneCost,
    Cost,
    FunctionCost,
    HalfPlaneCost,
    QuadraticCost,
    ResidualCost,
    TrackingCost,
    WeightedCost,
)
from maxent_grid.continuous.lane import lane_features

RNG = np.random.default_rng(0)
X = RNG.normal(0, 1, (3, 5, 4)) + [0.0, 0.0, 0.0, 9.0]
U = RNG.normal(0, 0.3, (3, 5, 2))
TIMES = np.arange(5)


def quadratic():
    L = RNG.normal(0, 1, (6, 4, 4))
    return QuadraticCost(
        L @ np.swapaxes(L, 1, 2),
        np.diag([1.0, 3.0]),
        q=RNG.normal(0, 1, 4),
        r=[0.5, -0.5],
        N=RNG.normal(0, 0.3, (2, 4)),
        Qf=np.eye(4),
        qf=np.ones(4),
    )


def tracking():
    return TrackingCost(
        [1.0, 2.0, 0.5, 1.0],
        RNG.normal(0, 1, (6, 4)),
        control_weight=[1.0, 0.2],
        control_target=RNG.normal(0, 1, (5, 2)),
        terminal_weight=[1, 1, 1, 1.0],
    )


def hinge():
    return HalfPlaneCost([[0.0, 1.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0]], [0.3, 0.3])


def control_hinge():
    return ControlHalfPlaneCost([[-1.0, 0.0]], [0.2], name="braking")


@pytest.mark.parametrize("make", [quadratic, tracking, hinge, control_hinge])
def test_analytic_derivatives_match_finite_differences(make):
    cost = make()
    exact = cost.stage_derivatives(X, U, TIMES)
    numeric = Cost.stage_derivatives(cost, X, U, TIMES)
    for got, want in zip(exact, numeric, strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=2e-5)
    exact_t = cost.terminal_derivatives(X[:, -1])
    if cost.has_terminal:
        numeric_t = Cost.terminal_derivatives(cost, X[:, -1])
        for got, want in zip(exact_t, numeric_t, strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-5, atol=2e-5)
    else:
        assert np.all(exact_t.l == 0) and np.all(exact_t.lxx == 0)


def test_lane_double_well_is_gauss_newton():
    lane = lane_features().terms[4]
    x = X[..., :]
    d = lane.stage_derivatives(x, U, TIMES)
    numeric = Cost.stage_derivatives(lane, x, U, TIMES)
    np.testing.assert_allclose(d.lx, numeric.lx, rtol=1e-6, atol=1e-6)
    c = 1.75
    y = x[..., 1]
    np.testing.assert_allclose(d.lxx[..., 1, 1], 2 * (2 * y / c**2) ** 2, rtol=1e-12)
    # Zero curvature on the divider: why the naive sampler ignores the lanes.
    at_zero = lane.stage_derivatives(np.array([0.0, 0.0, 0.0, 10.0]), np.zeros(2), 0)
    assert at_zero.lx[1] == 0 and at_zero.lxx[1, 1] == 0 and at_zero.l == 1.0


def test_half_convention_and_hinge_values():
    quad = QuadraticCost([[2.0]], [[4.0]], q=[1.0], r=[1.0], N=[[0.5]])
    # x'Qx/2 + u'Ru/2 + u'Nx + q'x + r'u = 1 + 2 + 0.5 + 1 + 1
    assert float(quad.stage([1.0], [1.0], 0)) == pytest.approx(5.5)
    assert float(quad.terminal([3.0])) == 0.0 and not quad.has_terminal
    track = TrackingCost([2.0], [1.0], control_weight=[1.0])
    assert float(track.stage([3.0], [2.0], 0)) == pytest.approx(0.5 * 2 * 4 + 0.5 * 4)
    wall = HalfPlaneCost([1.0], 1.0)
    np.testing.assert_allclose(
        wall.stage(np.array([[0.0], [1.0], [3.0]]), np.zeros((3, 1)), 0), [0.0, 0.0, 4.0]
    )  # max^2(0, x - 1), no 1/2
    inactive = wall.stage_derivatives(np.array([0.5]), np.zeros(1), 0)
    assert inactive.lxx[0, 0] == 0 and inactive.lx[0] == 0


def test_weighted_sums_and_feature_totals():
    a = TrackingCost([1.0], n_control=1, name="a")
    b = ResidualCost(lambda x: x - 2.0, hinge=True, name="b")
    cost = 3.0 * a + b * 2.0
    assert isinstance(cost, WeightedCost) and cost.names == ("a", "b")
    np.testing.assert_array_equal(cost.weights, [3.0, 2.0])
    total = sum([a, b])
    assert isinstance(total, WeightedCost) and total.names == ("a", "b")
    x = np.array([[[1.0], [3.0], [4.0]]])
    u = np.zeros((1, 2, 1))
    feats = cost.feature_totals(x, u)  # a: (1 + 9) / 2; b: (3-2)^2 + (4-2)^2 at the end
    np.testing.assert_allclose(feats, [[5.0, 5.0]])
    assert float(cost.total(x, u)[0]) == pytest.approx(3 * 5 + 2 * 5)
    nested = cost + 10.0 * cost
    np.testing.assert_array_equal(nested.weights, [3.0, 2.0, 30.0, 20.0])
    assert cost.with_weights([1.0, 0.0]).total(x, u)[0] == pytest.approx(5.0)


def test_function_cost_matches_quadratic():
    quad = QuadraticCost(np.diag([1.0, 2.0, 0.0, 0.5]), np.eye(2))
    func = FunctionCost(lambda x, u, t: float(quad.stage(x, u, t)))
    np.testing.assert_allclose(func.stage(X, U, TIMES), quad.stage(X, U, TIMES))
    d_f = func.stage_derivatives(X[0, 0], U[0, 0], 0)
    d_q = quad.stage_derivatives(X[0, 0], U[0, 0], 0)
    for got, want in zip(d_f, d_q, strict=True):
        np.testing.assert_allclose(got, want, atol=1e-5)


@pytest.mark.parametrize(
    "build, error, match",
    [
        (
            lambda: QuadraticCost([[1.0, 2.0], [0.0, 1.0]], [[1.0]]),
            ValueError,
            "Q is not symmetric",
        ),
        (lambda: QuadraticCost([[1.0]], [[1.0]], q=[1.0, 2.0]), ValueError, r"q has shape \(2,\)"),
        (
            lambda: QuadraticCost(np.ones((3, 1, 1)), np.ones((4, 1, 1))),
            ValueError,
            "R has 4 steps but another per-step term has 3",
        ),
        (lambda: TrackingCost([-1.0], n_control=1), ValueError, "state_weight must be >= 0"),
        (lambda: TrackingCost([1.0]), ValueError, "give control_weight or n_control"),
        (lambda: TrackingCost([1.0], [[0.0]], n_control=1), ValueError, "n_steps \\+ 1 >= 2 rows"),
        (lambda: HalfPlaneCost([1.0, np.inf], 0.0), ValueError, "normal contains inf"),
        (lambda: ResidualCost(3.0), TypeError, "residual must be callable"),
        (lambda: WeightedCost([]), ValueError, "terms is empty"),
        (
            lambda: WeightedCost([TrackingCost([1.0], n_control=1)], [1.0, 2.0]),
            ValueError,
            r"weights has shape \(2,\)",
        ),
        (lambda: WeightedCost([3.0]), TypeError, r"terms\[0\] must be a Cost"),
        (lambda: TrackingCost([1.0], n_control=1) * np.inf, ValueError, "weight must be finite"),
    ],
)
def test_costs_reject_bad_input(build, error, match):
    with pytest.raises(error, match=match):
        build()


def test_quadratic_cost_needs_a_positive_definite_control_cost():
    """``exp(-u'Ru/2)`` must be integrable for the Laplace approximation's Gaussian."""
    with pytest.raises(ValueError, match=r"R is not positive definite \(smallest eigenvalue -1"):
        QuadraticCost(np.eye(2), -np.eye(1))
    with pytest.raises(ValueError, match=r"R is not positive definite .* at step 1"):
        QuadraticCost(np.eye(2), np.stack([np.eye(1), np.zeros((1, 1))]))
    QuadraticCost(np.zeros((2, 2)), 1e-9 * np.eye(1))  # any state cost, a tiny control cost


# ------------------------------------------------------------------ probe 4 (bad input)
def test_costs_check_the_sizes_of_states_and_controls():
    """A cost built for 2 states used to broadcast silently over 1-state input."""
    bad = TrackingCost([1.0, 1.0], n_control=1, name="x2d")
    with pytest.raises(ValueError, match=r"x has shape \(1,\), expected \(\.\.\., 2\): Tracking"):
        bad.stage([1.0], [0.0], 0)
    with pytest.raises(ValueError, match=r"u has shape \(2,\), expected \(\.\.\., 1\)"):
        bad.stage([1.0, 1.0], [0.0, 0.0], 0)
    with pytest.raises(ValueError, match=r"x has shape \(3, 1\), expected \(\.\.\., 2\)"):
        bad.total(np.zeros((3, 1)), np.zeros((2, 1)))
    quad = QuadraticCost(np.eye(2), np.eye(1))
    with pytest.raises(ValueError, match=r"x has shape \(3,\), expected \(\.\.\., 2\)"):
        quad.terminal_derivatives(np.zeros(3))
    wall = HalfPlaneCost([0.0, 1.0], 1.0, name="wall")
    assert (wall.n_state, wall.n_control) == (2, None)
    with pytest.raises(ValueError, match=r"x has shape \(2, 3\), expected \(\.\.\., 2\)"):
        wall.stage(np.zeros((2, 3)), np.zeros((2, 1)), 0)
    brake = ControlHalfPlaneCost([-1.0, 0.0], 3.0)
    assert (brake.n_state, brake.n_control) == (None, 2)
    with pytest.raises(ValueError, match=r"u has shape \(1,\), expected \(\.\.\., 2\)"):
        brake.stage_derivatives(np.zeros(4), np.zeros(1), 0)
    match = r"cost has n_state=2, n_control=1 \(TrackingCost 'x2d'\), but the problem has n_state=1"
    with pytest.raises(ValueError, match=match):
        bad.check_sizes(1, 1)
    bad.check_sizes(2, 1)
    ResidualCost(lambda x: x).check_sizes(7, 3)  # fixes no size


def test_weighted_cost_terms_must_agree_on_sizes():
    two = TrackingCost([1.0, 1.0], n_control=1, name="x2d")
    one = TrackingCost([0.0], control_weight=[1.0], name="u")
    match = r"terms\[1\] \('u', TrackingCost 'u'\) has n_state=1, but terms\[0\] \('x2d'\) has"
    with pytest.raises(ValueError, match=match):
        WeightedCost([two, one])
    with pytest.raises(ValueError, match=match):
        two + one
    cost = two + HalfPlaneCost([0.0, 1.0], 1.0, name="wall") + ResidualCost(lambda x: x)
    assert (cost.n_state, cost.n_control) == (2, 1)
    match = r"cost term 1 \('wall'\) has n_state=2 \(HalfPlaneCost 'wall'\), but the problem"
    with pytest.raises(ValueError, match=match):
        WeightedCost([ResidualCost(lambda x: x), cost.terms[1]]).check_sizes(3, 1)


def test_residual_and_function_costs_name_themselves_when_their_functions_misbehave():
    lateral = ResidualCost(lambda x: x[..., 1], name="lateral")
    match = (
        r"the residual function of ResidualCost 'lateral' failed on states of shape \(2, 1\) "
        r"\(IndexError: "
    )
    with pytest.raises(ValueError, match=match):
        lateral.stage(np.zeros((2, 1)), np.zeros((2, 1)), 0)
    sized = ResidualCost(lambda x: x[..., 1], name="lateral", n_state=4)
    with pytest.raises(ValueError, match=r"x has shape \(2,\), expected \(\.\.\., 4\)"):
        sized.stage(np.zeros(2), np.zeros(1), 0)
    reducing = ResidualCost(lambda x: np.sum(x), name="sum")
    match = r"'sum' returned shape \(\) for states of shape \(3, 2\), expected \(3, k\)"
    with pytest.raises(ValueError, match=match):
        reducing.terminal(np.ones((3, 2)))
    vector = FunctionCost(lambda x, u, t: x * u, name="xu")
    match = r"the stage function of FunctionCost 'xu' returned shape \(1,\) for one \(x, u, t\)"
    with pytest.raises(ValueError, match=match):
        vector.stage(np.ones((3, 1)), np.ones((3, 1)), 0)
    stacked = FunctionCost(lambda x, u, t: x * u, vectorized=True)
    match = r"returned shape \(3, 1\) \(vectorized=True\), expected \(3,\)"
    with pytest.raises(ValueError, match=match):
        stacked.stage(np.ones((3, 1)), np.ones((3, 1)), 0)
    terminal = FunctionCost(lambda x, u, t: 0.0, lambda x: x)
    with pytest.raises(ValueError, match=r"the terminal function .* returned shape \(1,\) for one"):
        terminal.terminal(np.ones((2, 1)))
    # A well-behaved function cost still agrees with the analytic one.
    quad = QuadraticCost([[2.0]], [[1.0]])
    scalar = FunctionCost(lambda x, u, t: float(x @ x + u @ u / 2))
    np.testing.assert_allclose(
        scalar.stage(np.ones((3, 1)), 2 * np.ones((3, 1)), 0),
        quad.stage(np.ones((3, 1)), 2 * np.ones((3, 1)), 0),
    )


def test_costs_copy_the_callers_arrays():
    """Mutating R after construction bypassed the positive-definite check."""
    Q, R, q = np.eye(2), np.array([[1.0]]), np.zeros(2)
    cost = QuadraticCost(Q, R, q=q)
    R[0, 0], Q[0, 0], q[0] = -5.0, 100.0, 7.0
    assert float(cost.stage([1.0, 0.0], [1.0], 0)) == 1.0  # 1/2 + 1/2, as built
    assert R.flags.writeable and Q.flags.writeable
    assert not cost.R.flags.writeable and not cost.Q.flags.writeable
    weight, target = np.array([1.0]), np.zeros((3, 1))
    track = TrackingCost(weight, target, n_control=1)
    weight[0], target[1, 0] = 50.0, 3.0
    assert float(track.stage([1.0], [0.0], 1)) == 0.5
    assert weight.flags.writeable and target.flags.writeable
    normal, offset = np.array([0.0, 1.0]), np.array([1.0])
    wall = HalfPlaneCost(normal, offset)
    normal[1], offset[0] = -1.0, 10.0
    assert float(wall.stage([0.0, 3.0], [0.0], 0)) == 4.0
    unormal = np.array([1.0])
    brake = ControlHalfPlaneCost(unormal, 1.0)
    unormal[0] = 0.0
    assert float(brake.stage([0.0], [3.0], 0)) == 4.0


def test_per_step_costs_reject_times_outside_their_steps():
    """A negative time used to wrap around to the last step; a late one was an IndexError."""
    track = TrackingCost([1.0], [[0.0], [1.0], [2.0]], n_control=1)  # stage times 0..1
    with pytest.raises(ValueError, match=r"t == -1 is outside the times 0\.\.1 that Tracking"):
        track.stage([0.0], [0.0], -1)
    with pytest.raises(ValueError, match=r"t == 2 is outside the times 0\.\.1"):
        track.stage_derivatives(np.zeros((2, 1)), np.zeros((2, 1)), np.array([1, 2]))
    quad = QuadraticCost(np.stack([np.eye(1)] * 2), np.eye(1))
    with pytest.raises(ValueError, match=r"t == 5 is outside the times 0\.\.1 that QuadraticCost"):
        quad.stage([0.0], [0.0], 5)
    with pytest.raises(TypeError, match=r"t must be an integer time"):
        quad.stage([0.0], [0.0], 1.0)


def test_flags_are_bools_or_exactly_0_and_1():
    from maxent_grid.continuous import FunctionCost, FunctionDynamics, HalfPlaneCost, ResidualCost

    assert ResidualCost(lambda x: x, hinge=1, terminal=0).hinge is True
    with pytest.raises(TypeError, match="hinge must be True or False, got 'yes'"):
        ResidualCost(lambda x: x, hinge="yes")
    with pytest.raises(TypeError, match="terminal must be True or False, got None"):
        HalfPlaneCost([1.0], [1.0], terminal=None)
    with pytest.raises(TypeError, match="vectorized must be True or False, got 2"):
        FunctionCost(lambda x, u, t: 0.0, vectorized=2)
    with pytest.raises(TypeError, match="vectorized must be True or False, got 2"):
        FunctionDynamics(lambda x, u, t: x, 1, 1, vectorized=2)
    with pytest.raises(TypeError, match=r"time_varying must be True or False, got \[1\]"):
        FunctionDynamics(lambda x, u, t: x, 1, 1, time_varying=[1])
