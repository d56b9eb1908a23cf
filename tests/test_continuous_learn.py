"""Learning continuous costs by the Laplace likelihood, and k-sigma anomaly tests (Sec. 7.4).

* The Laplace loss of a linear-quadratic problem is the exact negative log-likelihood
  (checked against the batch Gaussian density), and its gradient (the moment gap under the
  Gaussian approximation) matches central finite differences of the loss.
* Recovery: weights fitted to demonstrations sampled from a known cost come back within a
  stated tolerance: 10% on a linear-quadratic double integrator (1000 demonstrations,
  exact model, standard errors 2-4%), 20% on the nonlinear lane car (1000 demonstrations,
  approximate model, errors 0-8% over seeds).
* The 3-sigma test on the acceleration axis flags injected hard braking at the step it
  happens, and flags clean Laplace samples at about the Gaussian rate Phi(-3) = 0.135%.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from test_continuous_lqr import batch_reference

from maxent_grid.continuous import (
    LinearDynamics,
    QuadraticCost,
    TrackingCost,
    WeightedCost,
    fit_laplace,
    ilqr,
    laplace_loss_and_gradient,
    sample_laplace,
    soft_lqr,
)
from maxent_grid.continuous.anomaly import (
    control_deviations,
    detect_control_anomalies,
    state_deviations,
)
from maxent_grid.continuous.lane import make_lane_problem
from maxent_grid.continuous.learn import expected_features

DT = 0.1
DYN = LinearDynamics([[1.0, DT], [0.0, 1.0]], [[0.0], [DT]])
FEATURES = WeightedCost(
    [
        TrackingCost(
            [1.0, 0.0], [1.0, 0.0], n_control=1, terminal_weight=[1.0, 0.0], name="position"
        ),
        TrackingCost([0.0, 1.0], n_control=1, name="velocity"),
        TrackingCost([0.0, 0.0], control_weight=[1.0], name="effort"),
    ]
)
TRUTH = np.array([4.0, 1.0, 0.5])
HORIZON = 20


def demonstrations(n, seed=0, weights=TRUTH, x0=(0.0, 0.0)):
    sol = ilqr(DYN, FEATURES.with_weights(weights), list(x0), np.zeros((HORIZON, 1)))
    return sample_laplace(DYN, sol, rng=seed, n_samples=n)


def test_lq_loss_is_the_exact_negative_log_likelihood():
    demos = demonstrations(5)
    w = np.array([2.0, 0.5, 1.0])
    obj = laplace_loss_and_gradient(DYN, FEATURES, demos.x, demos.u, w)
    # Reference: -log N(U; mode, tau H^-1) of each demonstration's stacked controls.
    Q = w[0] * np.diag([1.0, 0.0]) + w[1] * np.diag([0.0, 1.0])
    q = -w[0] * np.array([1.0, 0.0])
    log_z, mode, cov = batch_reference(
        DYN.A,
        DYN.B,
        Q,
        [[w[2]]],
        [0.0, 0.0],
        HORIZON,
        1.0,
        Qf=w[0] * np.diag([1.0, 0.0]),
        q=q,
        qf=-w[0] * np.array([1.0, 0.0]),
    )
    nll = -stats.multivariate_normal(mode.ravel(), cov).logpdf(demos.u.reshape(5, -1))
    assert obj.loss == pytest.approx(nll.mean(), rel=1e-9)
    # The tracking terms hold a constant w0 (x - 1)^2 / 2 -> w0 / 2 per time, 21 times.
    constant = 0.5 * w[0] * (HORIZON + 1)
    assert obj.solutions[0].log_partition == pytest.approx(log_z - constant, rel=1e-9)


def test_gradient_matches_finite_differences():
    demos = demonstrations(30)
    w = np.array([2.0, 2.0, 1.0])
    obj = laplace_loss_and_gradient(DYN, FEATURES, demos.x, demos.u, w)
    h = 1e-5
    fd = [
        (
            laplace_loss_and_gradient(DYN, FEATURES, demos.x, demos.u, w + h * e).loss
            - laplace_loss_and_gradient(DYN, FEATURES, demos.x, demos.u, w - h * e).loss
        )
        / (2 * h)
        for e in np.eye(3)
    ]
    np.testing.assert_allclose(obj.gradient, fd, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(
        obj.gradient, obj.empirical_features - obj.expected_features, rtol=1e-12
    )


def test_expected_features_match_monte_carlo():
    sol = ilqr(DYN, FEATURES.with_weights(TRUTH), [0.0, 0.0], np.zeros((HORIZON, 1)))
    draws = sample_laplace(DYN, sol, rng=11, n_samples=4000)
    totals = FEATURES.feature_totals(draws.x, draws.u)
    expected = expected_features(sol, FEATURES)
    se = totals.std(axis=0) / np.sqrt(4000)
    assert np.all(np.abs(totals.mean(axis=0) - expected) < 4.5 * se)


def test_fit_recovers_lq_weights_within_10_percent():
    # 1000 demonstrations: the standard errors of the weights are about 2-4%.
    demos = demonstrations(1000)
    fit = fit_laplace(DYN, FEATURES, demos.x, demos.u)
    assert fit.converged, fit.message
    np.testing.assert_allclose(fit.weights, TRUTH, rtol=0.10)
    at_truth = laplace_loss_and_gradient(DYN, FEATURES, demos.x, demos.u, TRUTH).loss
    assert fit.loss <= at_truth + 1e-9  # the fit is the (Laplace) maximum likelihood
    assert np.abs(fit.gradient).max() < 1e-4
    assert fit.cost.names == ("position", "velocity", "effort")


def test_fit_with_several_start_states():
    a = demonstrations(500, seed=1, x0=(0.0, 0.0))
    b = demonstrations(500, seed=2, x0=(2.0, -1.0))
    x = np.concatenate([a.x, b.x])
    u = np.concatenate([a.u, b.u])
    fit = fit_laplace(DYN, FEATURES, x, u)
    assert len(fit.objective.solutions) == 2
    np.testing.assert_allclose(fit.weights, TRUTH, rtol=0.12)


def test_fit_recovers_nonlinear_lane_weights_within_20_percent():
    problem = make_lane_problem(horizon=20, start_lateral=1.0)
    features = WeightedCost(problem.cost.terms[:5], names=problem.cost.names[:5])
    truth = problem.cost.weights[:5]  # speed, heading, accel, steer, lane (boundary inactive)
    sol = ilqr(problem.dynamics, features.with_weights(truth), problem.x0, problem.u_init)
    # Demonstrations from the Laplace sampler on the nonlinear car: the Laplace likelihood
    # is an approximation here (errors of 0-8% over seeds with 1000 demonstrations).
    demos = sample_laplace(problem.dynamics, sol, rng=0, n_samples=1000)
    fit = fit_laplace(problem.dynamics, features, demos.x, demos.u)
    assert fit.converged, fit.message
    np.testing.assert_allclose(fit.weights, truth, rtol=0.20)


# ----------------------------------------------------------------------------- anomalies
def lane_samples(n=200, seed=0):
    problem = make_lane_problem(horizon=20, start_lateral=1.75)
    sol = ilqr(problem.dynamics, problem.cost, problem.x0, problem.u_init)
    return problem, sol, sample_laplace(problem.dynamics, sol, rng=seed, n_samples=n)


def test_three_sigma_hard_braking_is_flagged():
    problem, sol, draws = lane_samples()
    clean = detect_control_anomalies(sol, draws.x, draws.u, axis=0, k=3.0, side="lower")
    # Conditional z-scores of Laplace samples are exactly standard normal.
    n_steps = clean.zscores.size
    upper = stats.binom.ppf(1 - 1e-6, n_steps, stats.norm.cdf(-3.0))
    assert clean.n_flagged <= upper
    z = control_deviations(sol, draws.x, draws.u).zscores
    assert abs(z.mean()) < 0.05 and abs(z.std() - 1.0) < 0.05
    # Inject hard braking (6 sigma below the mean) at step 7 of ten trajectories.
    u = np.array(draws.u)
    std = np.sqrt(sol.covariance[7, 0, 0])
    braking = np.arange(10)
    dev = control_deviations(sol, draws.x, draws.u)
    u[braking, 7, 0] = dev.mean[braking, 7, 0] - 6.0 * std
    x = problem.dynamics.rollout(draws.x[:, 0], u)
    found = detect_control_anomalies(sol, x, u, axis=0, k=3.0, side="lower")
    assert found.anomalous[braking].all()
    np.testing.assert_array_equal(found.first_step[braking], 7)
    np.testing.assert_allclose(found.zscores[braking, 7], -6.0, atol=1e-9)
    # The same braking is not an anomaly of the upper tail or of the steering axis.
    assert not detect_control_anomalies(sol, x, u, axis=0, side="upper").flags[braking, 7].any()
    assert not detect_control_anomalies(sol, x, u, axis=1, side="both").flags[braking, 7].any()


def test_marginal_and_state_deviations_are_standardised():
    problem, sol, draws = lane_samples(n=500, seed=3)
    marginal = control_deviations(sol, draws.x, draws.u, conditional=False)
    assert abs(marginal.zscores.std() - 1.0) < 0.1
    z = state_deviations(sol, draws.x)
    assert np.all(z[:, 0] == 0)
    assert abs(z[:, 3:].std() - 1.0) < 0.1


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(temperature=0.0), ValueError, "temperature == 0 has no likelihood"),
        (dict(weights=[1.0, 2.0]), ValueError, r"weights has shape \(2,\), expected \(3,\)"),
        (dict(features="cost"), TypeError, "features must be a WeightedCost"),
        (dict(controls=np.zeros((5, 3, 1))), ValueError, r"states has shape \(5, 21, 2\) but"),
    ],
)
def test_laplace_loss_rejects_bad_input(kwargs, error, match):
    demos = demonstrations(5)
    args = dict(dynamics=DYN, features=FEATURES, states=demos.x, controls=demos.u, weights=TRUTH)
    args.update(kwargs)
    with pytest.raises(error, match=match):
        laplace_loss_and_gradient(
            args.pop("dynamics"),
            args.pop("features"),
            args.pop("states"),
            args.pop("controls"),
            args.pop("weights"),
            **args,
        )


def test_demonstrations_must_follow_the_dynamics():
    demos = demonstrations(4)
    x = np.array(demos.x)
    x[2, 5, 0] += 0.1
    with pytest.raises(ValueError, match="demonstration 2 does not follow the dynamics at step 4"):
        fit_laplace(DYN, FEATURES, x, demos.u)


def test_anomaly_bad_input():
    problem, sol, draws = lane_samples(n=3)
    with pytest.raises(ValueError, match="axis == 2, must be < n_control == 2"):
        detect_control_anomalies(sol, draws.x, draws.u, axis=2)
    with pytest.raises(ValueError, match="side == 'left'"):
        detect_control_anomalies(sol, draws.x, draws.u, side="left")
    with pytest.raises(ValueError, match=r"k == -1.0, must be > 0"):
        detect_control_anomalies(sol, draws.x, draws.u, k=-1.0)
    with pytest.raises(ValueError, match=r"states has shape \(3, 20, 4\)"):
        control_deviations(sol, draws.x[:, :-1], draws.u)


# ------------------------------------------------------ review probe (session 7)
def _double_integrator_ilqr(temperature):
    A, B = [[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]]
    cost = QuadraticCost(np.eye(2), [[0.1]], Qf=5 * np.eye(2))
    dyn = LinearDynamics(A, B)
    return dyn, ilqr(dyn, cost, [1.0, 0.0], np.zeros((8, 1)), temperature=temperature)


def test_marginal_control_zscores_honour_the_temperature_override():
    """The iLQR marginal branch used the solution's own temperature, ignoring the
    override: z-scores at temperature 2 must be those at 0.5 divided by sqrt(4)."""
    dyn, sol = _double_integrator_ilqr(0.5)
    draws = sample_laplace(dyn, sol, rng=0, n_samples=3)
    own = control_deviations(sol, draws.x, draws.u, conditional=False)
    hot = control_deviations(sol, draws.x, draws.u, conditional=False, temperature=2.0)
    np.testing.assert_allclose(own.zscores, 2.0 * hot.zscores, rtol=1e-12)
    marginals = sol.marginals()
    np.testing.assert_allclose(own.std, marginals.control_std, rtol=1e-12)


def test_state_zscores_at_temperature_zero_are_an_error():
    """Zero spread: states 100 units off used to get z = 0 ("not anomalous")."""
    hard = soft_lqr(
        [[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]], np.eye(2), [[0.1]], horizon=8,
        temperature=0.0, Qf=5 * np.eye(2),
    )  # fmt: skip
    x = hard.marginals([1.0, 0.0]).state_mean[None].copy()
    x[:, 1:] += 100.0
    with pytest.raises(ValueError, match="temperature == 0 has zero covariance"):
        state_deviations(hard, x)


def test_lane_problem_and_half_planes_check_their_arguments():
    from maxent_grid.continuous import HalfPlaneCost
    from maxent_grid.continuous.lane import make_lane_problem

    for bad in (-1.0, np.nan):
        with pytest.raises(ValueError, match="temperature == "):
            make_lane_problem(temperature=bad)
    with pytest.raises(ValueError, match=r"offset has shape \(2,\), expected \(\) or \(1,\)"):
        HalfPlaneCost([[0.0, 1.0]], [1.0, 2.0])


# ------------------------------------------------------------------ probe 4 (bad input)
def _free_fit_problem():
    """A double integrator whose demonstrations have a small control weight (0.01): from
    the unit start, L-BFGS-B's first steps try negative control weights."""
    feats = [
        TrackingCost([1.0, 0.0], n_control=1, name="pos"),
        TrackingCost([0.0, 0.0], control_weight=[1.0], name="u"),
    ]
    sol = ilqr(DYN, WeightedCost(feats, [5.0, 0.01]), [1.0, 0.0], np.zeros((10, 1)))
    return feats, sample_laplace(DYN, sol, rng=0, n_samples=30)


def test_fit_without_lower_bound_backtracks_into_the_laplace_domain():
    """lower_bound=None used to abort with iLQR's "Quu ... not positive definite" as soon as
    L-BFGS-B tried a negative control weight; and a literal +inf makes scipy stop early.
    The free fit must reach the interior minimum the bounded fit finds."""
    feats, demos = _free_fit_problem()
    bounded = fit_laplace(DYN, feats, demos.x, demos.u)
    free = fit_laplace(DYN, feats, demos.x, demos.u, lower_bound=None)
    assert free.converged and bounded.converged
    assert np.isinf(free.loss_history).any()  # it did leave the domain, and came back
    assert np.isfinite(free.loss) and free.loss == pytest.approx(bounded.loss, rel=1e-10)
    np.testing.assert_allclose(free.weights, bounded.weights, rtol=1e-5)
    assert np.abs(free.gradient).max() < 1e-4  # a stationary point: moments matched
    assert free.weights.min() > 0


def test_weights_outside_the_laplace_domain_are_named():
    feats, demos = _free_fit_problem()
    with pytest.raises(ValueError, match=r"does not exist at weights == \[ 1\., -1\.\]"):
        laplace_loss_and_gradient(DYN, feats, demos.x, demos.u, [1.0, -1.0])
    with pytest.raises(ValueError, match=r"does not exist at initial_weights == \[ 1\., -1\.\]"):
        fit_laplace(DYN, feats, demos.x, demos.u, initial_weights=[1.0, -1.0], lower_bound=None)
    with pytest.raises(TypeError, match=r"lower_bound must be a real number, got str \('a'\)"):
        fit_laplace(DYN, feats, demos.x, demos.u, lower_bound="a")
    with pytest.raises(ValueError, match=r"lower_bound == inf, must be finite"):
        fit_laplace(DYN, feats, demos.x, demos.u, lower_bound=np.inf)


def test_fit_that_ends_outside_the_domain_lists_the_weights_tried(monkeypatch):
    """Should the optimiser ever return weights outside the domain, the error says so."""
    from scipy import optimize

    from maxent_grid.continuous import learn

    feats, demos = _free_fit_problem()

    def stray(fun, x0, **kwargs):
        fun(np.asarray(x0, dtype=float))
        fun(np.array([1.0, -2.0]))
        return optimize.OptimizeResult(x=np.array([1.0, -2.0]), success=False, nit=1, message="")

    monkeypatch.setattr(learn.optimize, "minimize", stray)
    match = (
        r"lower_bound=None ended at weights == \[ 1\., -2\.\], where the Laplace approximation "
        r"does not exist .* tried 1 weights outside that domain \(the last: \[ 1\., -2\.\]\)"
    )
    with pytest.raises(ValueError, match=match):
        fit_laplace(DYN, feats, demos.x, demos.u, lower_bound=None)


def test_learning_checks_dynamics_times_and_feature_sizes():
    A = np.stack([np.asarray(DYN.A)] * 3)
    B = np.stack([np.asarray(DYN.B)] * 3)
    short = LinearDynamics(A, B)  # defined for times 0..2 only
    feats, demos = _free_fit_problem()  # horizon 10
    match = r"dynamics are defined for times 0\.\.2, but learning from these .* needs time 9"
    with pytest.raises(ValueError, match=match):
        laplace_loss_and_gradient(short, feats, demos.x, demos.u, [1.0, 1.0])
    with pytest.raises(ValueError, match=match):
        fit_laplace(short, feats, demos.x, demos.u)
    wide = TrackingCost([1.0, 1.0, 1.0], n_control=1, name="wide")  # built for 3 states
    match = r"features\[1\] has n_state=3, n_control=1 \(TrackingCost 'wide'\), but states have 2"
    with pytest.raises(ValueError, match=match):
        laplace_loss_and_gradient(DYN, [feats[1], wide], demos.x, demos.u, [1.0, 1.0])


def test_expected_features_checks_the_features_against_the_solution():
    """A feature built for 2 states on a 1-state solution used to broadcast silently and
    return a number."""
    dyn = LinearDynamics([[1.0]], [[1.0]])
    sol = ilqr(dyn, QuadraticCost([[1.0]], [[1.0]]), [1.0], np.zeros((3, 1)))
    bad = TrackingCost([1.0, 1.0], n_control=1, name="x2d")
    match = r"features\[0\] has n_state=2, n_control=1 \(TrackingCost 'x2d'\), but the solution"
    with pytest.raises(ValueError, match=match):
        expected_features(sol, [bad])
    short = TrackingCost([1.0], np.zeros((3, 1)), n_control=1)  # stage times 0..1
    with pytest.raises(ValueError, match=r"times 0\.\.1, but the solution needs time 2"):
        expected_features(sol, [short])
    good = TrackingCost([1.0], n_control=1)
    # Independent value: E[sum_t x_t^2 / 2] over t < 3 from the exact Gaussian marginals.
    marg = sol.marginals()
    second = marg.state_mean[:3, 0] ** 2 + marg.state_cov[:3, 0, 0]
    np.testing.assert_allclose(expected_features(sol, [good]), [0.5 * second.sum()], rtol=1e-12)


def test_state_deviations_names_the_states():
    """A wrongly shaped states argument used to be reported as a "controls" problem."""
    dyn = LinearDynamics([[1.0]], [[1.0]])
    sol = ilqr(dyn, QuadraticCost([[1.0]], [[1.0]]), [1.0], np.zeros((3, 1)))
    with pytest.raises(
        ValueError, match=r"states has shape \(2, 3, 2\), expected \(n_demos, 4, 1\)"
    ):
        state_deviations(sol, np.zeros((2, 3, 2)))


def test_conditional_is_a_bool_or_exactly_0_and_1():
    sol = soft_lqr(DYN.A, DYN.B, np.eye(2), np.eye(1), horizon=5, temperature=1.0)
    x = np.zeros((6, 2))
    u = np.zeros((5, 1))
    assert control_deviations(sol, x, u, conditional=0).conditional is False
    with pytest.raises(TypeError, match="conditional must be True or False, got 'no'"):
        control_deviations(sol, x, u, conditional="no")
    with pytest.raises(TypeError, match="conditional must be True or False, got 2"):
        detect_control_anomalies(sol, x, u, conditional=2)
