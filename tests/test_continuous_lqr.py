"""Soft (MaxEnt) LQR against closed forms: log-partition, Gaussian policy and marginals.

Three independent references:

* direct numerical integration (``scipy.integrate.quad`` / ``nquad``) of
  ``exp(-cost(xi) / temperature)`` over the controls of a 1-D problem;
* the "batch" Gaussian: with ``x_0`` fixed the cost is a quadratic
  ``U'HU/2 + g'U + c`` of the stacked controls ``U``, so ``log Z``, the mode ``-H^-1 g`` and
  the covariance ``temperature H^-1`` are closed-form (:func:`batch_reference`);
* Monte Carlo: the sample means and covariances of states and controls drawn by
  :func:`sample_laplace` match the analytic marginals within a stated number of standard
  errors.
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS
from hypothesis import given
from hypothesis import strategies as st
from scipy import integrate

from maxent_grid.continuous import LinearDynamics, sample_laplace, soft_lqr
from maxent_grid.dp import MSG_LOG_PARTITION_AT_ZERO


# ----------------------------------------------------------------------------- reference
def batch_reference(
    A, B, Q, R, x0, horizon, temperature, *, Qf=None, q=None, r=None, N=None, qf=None
):
    """``(log Z, mode U*, covariance of U)`` of the LQ problem by stacking the controls."""
    A = np.broadcast_to(np.asarray(A, float), (horizon,) + np.shape(A)[-2:])
    B = np.broadcast_to(np.asarray(B, float), (horizon,) + np.shape(B)[-2:])
    n, m = B.shape[1], B.shape[2]
    Q = np.broadcast_to(np.asarray(Q, float), (horizon, n, n))
    R = np.broadcast_to(np.asarray(R, float), (horizon, m, m))
    q = np.zeros((horizon, n)) if q is None else np.broadcast_to(np.asarray(q, float), (horizon, n))
    r = np.zeros((horizon, m)) if r is None else np.broadcast_to(np.asarray(r, float), (horizon, m))
    N = (
        np.zeros((horizon, m, n))
        if N is None
        else np.broadcast_to(np.asarray(N, float), (horizon, m, n))
    )
    Qf = np.zeros((n, n)) if Qf is None else np.asarray(Qf, float)
    qf = np.zeros(n) if qf is None else np.asarray(qf, float)
    dim = horizon * m
    a = np.asarray(x0, float)
    G = np.zeros((n, dim))
    H = np.zeros((dim, dim))
    g = np.zeros(dim)
    c = 0.0
    for t in range(horizon):
        E = np.zeros((m, dim))
        E[:, t * m : (t + 1) * m] = np.eye(m)
        H += G.T @ Q[t] @ G + E.T @ R[t] @ E + E.T @ N[t] @ G + G.T @ N[t].T @ E
        g += G.T @ Q[t] @ a + E.T @ N[t] @ a + G.T @ q[t] + E.T @ r[t]
        c += 0.5 * a @ Q[t] @ a + q[t] @ a
        a, G = A[t] @ a, A[t] @ G + B[t] @ E
    H += G.T @ Qf @ G
    g += G.T @ Qf @ a + G.T @ qf
    c += 0.5 * a @ Qf @ a + qf @ a
    _, logdet = np.linalg.slogdet(H)
    Hinv = np.linalg.inv(H)
    log_z = (
        0.5 * dim * np.log(2 * np.pi * temperature)
        - 0.5 * logdet
        + (0.5 * g @ Hinv @ g - c) / temperature
    )
    return log_z, -(Hinv @ g).reshape(horizon, m), temperature * Hinv


# ------------------------------------------------------------------ direct integration
@pytest.mark.parametrize("temperature", [0.3, 1.0, 2.5])
def test_log_partition_matches_quadrature_one_step(temperature):
    # x1 = 0.9 x0 + 0.5 u, cost = q x0^2/2 + r u^2/2 + n u x0 + lin terms + qf x1^2/2 + qf1 x1
    a, b, qq, rr, nn, lq, lr, qf, lf = 0.9, 0.5, 1.3, 0.7, 0.2, 0.4, -0.3, 2.0, 0.5
    x0 = 1.2

    def cost(u):
        x1 = a * x0 + b * u
        return (
            0.5 * qq * x0**2
            + 0.5 * rr * u**2
            + nn * u * x0
            + lq * x0
            + lr * u
            + 0.5 * qf * x1**2
            + lf * x1
        )

    value, err = integrate.quad(
        lambda u: np.exp(-cost(u) / temperature), -np.inf, np.inf, epsabs=0, epsrel=1e-12
    )
    sol = soft_lqr(
        [[a]],
        [[b]],
        [[qq]],
        [[rr]],
        horizon=1,
        temperature=temperature,
        Qf=[[qf]],
        q=[lq],
        r=[lr],
        N=[[nn]],
        qf=[lf],
    )
    assert sol.log_partition([x0]) == pytest.approx(np.log(value), rel=1e-10, abs=1e-10)


def test_log_partition_matches_quadrature_two_steps():
    a, b, qq, rr, qf, temperature = 1.1, 0.8, 0.5, 1.5, 3.0, 0.7
    x0 = -0.6

    def integrand(u1, u0):
        x1 = a * x0 + b * u0
        x2 = a * x1 + b * u1
        total = 0.5 * qq * (x0**2 + x1**2) + 0.5 * rr * (u0**2 + u1**2) + 0.5 * qf * x2**2
        return np.exp(-total / temperature)

    value, _ = integrate.nquad(integrand, [[-12, 12], [-12, 12]], opts={"epsrel": 1e-11})
    sol = soft_lqr([[a]], [[b]], [[qq]], [[rr]], horizon=2, temperature=temperature, Qf=[[qf]])
    assert sol.log_partition([x0]) == pytest.approx(np.log(value), rel=1e-8)


# ----------------------------------------------------------------- batch Gaussian reference
@st.composite
def lq_problems(draw):
    n = draw(st.integers(1, 3))
    m = draw(st.integers(1, 2))
    horizon = draw(st.integers(1, 5))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    time_varying = draw(st.booleans())
    lead = (horizon,) if time_varying else ()
    A = rng.normal(0, 0.6, lead + (n, n)) + np.eye(n)
    B = rng.normal(0, 1.0, lead + (n, m))
    L = rng.normal(0, 1.0, lead + (n, n))
    Q = L @ np.swapaxes(L, -1, -2) / n
    Lr = rng.normal(0, 1.0, lead + (m, m))
    R = Lr @ np.swapaxes(Lr, -1, -2) / m + 0.5 * np.eye(m)
    Lf = rng.normal(0, 1.0, (n, n))
    extras = {}
    if draw(st.booleans()):
        extras = dict(
            q=rng.normal(0, 1, lead + (n,)),
            r=rng.normal(0, 1, lead + (m,)),
            N=rng.normal(0, 0.2, lead + (m, n)),
            qf=rng.normal(0, 1, n),
        )
    temperature = draw(st.sampled_from([0.1, 1.0, 3.0]))
    x0 = rng.normal(0, 1, n)
    return A, B, Q, R, Lf @ Lf.T, extras, horizon, temperature, x0


@PROPERTY_SETTINGS
@given(lq_problems())
def test_soft_lqr_matches_batch_gaussian(problem):
    A, B, Q, R, Qf, extras, horizon, temperature, x0 = problem
    sol = soft_lqr(A, B, Q, R, horizon=horizon, temperature=temperature, Qf=Qf, **extras)
    log_z, mode, cov = batch_reference(A, B, Q, R, x0, horizon, temperature, Qf=Qf, **extras)
    assert sol.log_partition(x0) == pytest.approx(log_z, rel=1e-8, abs=1e-8)
    marg = sol.marginals(x0)
    np.testing.assert_allclose(marg.control_mean, mode, rtol=1e-7, atol=1e-8)
    m = marg.control_mean.shape[1]
    for t in range(horizon):
        block = cov[t * m : (t + 1) * m, t * m : (t + 1) * m]
        np.testing.assert_allclose(marg.control_cov[t], block, rtol=1e-7, atol=1e-9)


def test_soft_value_is_hard_value_plus_log_det_terms():
    A, B = [[1.0, 0.1], [0.0, 1.0]], [[0.0], [0.1]]
    Q, R, Qf = np.diag([1.0, 0.1]), [[0.05]], 10 * np.eye(2)
    hard = soft_lqr(A, B, Q, R, horizon=15, temperature=0.0, Qf=Qf)
    for tau in (1e-3, 0.5, 4.0):
        soft = soft_lqr(A, B, Q, R, horizon=15, temperature=tau, Qf=Qf)
        np.testing.assert_allclose(soft.K, hard.K, rtol=1e-12)
        np.testing.assert_allclose(soft.Quu, hard.Quu, rtol=1e-12)
        np.testing.assert_allclose(soft.value_hessian, hard.value_hessian, rtol=1e-12)
        log_det = sum(np.linalg.slogdet(soft.Quu[t] / (2 * np.pi * tau))[1] for t in range(15))
        x0 = np.array([1.0, -0.5])
        assert soft.value(x0) == pytest.approx(hard.value(x0) + 0.5 * tau * log_det, rel=1e-12)
        np.testing.assert_allclose(soft.covariance, tau * np.linalg.inv(soft.Quu), rtol=1e-12)
    assert np.all(hard.covariance == 0)


# ------------------------------------------------------------------------- Monte Carlo
N_SAMPLES = 4000
#: Sample means must be within this many standard errors of the analytic means, and
#: sample variances within this many standard errors (sqrt(2/(N-1)) relative) of theirs.
N_SIGMA = 4.5


def test_sampled_marginals_match_analytic_gaussians():
    dt = 0.1
    A = [[1.0, dt], [0.0, 1.0]]
    B = [[0.5 * dt**2], [dt]]
    sol = soft_lqr(
        A,
        B,
        np.diag([1.0, 0.2]),
        [[0.02]],
        horizon=25,
        temperature=0.5,
        Qf=np.diag([20.0, 2.0]),
        q=[-1.0, 0.0],
    )
    x0 = np.array([2.0, -1.0])
    marg = sol.marginals(x0)
    draws = sample_laplace(sol.dynamics, sol, rng=123, n_samples=N_SAMPLES, x0=x0)
    for samples, mean, cov in (
        (draws.x[:, 1:], marg.state_mean[1:], marg.state_cov[1:]),
        (draws.u, marg.control_mean, marg.control_cov),
    ):
        std = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
        z_mean = (samples.mean(axis=0) - mean) / (std / np.sqrt(N_SAMPLES))
        assert np.abs(z_mean).max() < N_SIGMA
        sample_cov = np.einsum(
            "sti,stj->tij", samples - samples.mean(0), samples - samples.mean(0)
        ) / (N_SAMPLES - 1)
        # Correlation-normalised covariance errors: each entry's standard error is at most
        # sqrt(2 / (N - 1)) of sigma_i sigma_j for a Gaussian.
        scale = std[..., :, None] * std[..., None, :]
        z_cov = (sample_cov - cov) / (scale * np.sqrt(2.0 / (N_SAMPLES - 1)))
        assert np.abs(z_cov).max() < N_SIGMA
    assert np.all(draws.x[:, 0] == x0)


def test_marginals_with_initial_covariance_match_samples():
    sol = soft_lqr([[1.0]], [[1.0]], [[1.0]], [[1.0]], horizon=6, temperature=1.0)
    cov0 = [[0.25]]
    marg = sol.marginals([1.0], cov0=cov0)
    rng = np.random.default_rng(5)
    starts = 1.0 + 0.5 * rng.standard_normal(N_SAMPLES)
    xs = np.stack(
        [sample_laplace(sol.dynamics, sol, rng=rng, x0=[s]).x[0, :, 0] for s in starts[:400]]
    )
    assert marg.state_cov[0, 0, 0] == pytest.approx(0.25)
    z = (xs.var(axis=0, ddof=1) - marg.state_cov[:, 0, 0]) / (
        marg.state_cov[:, 0, 0] * np.sqrt(2.0 / 399)
    )
    assert np.abs(z).max() < N_SIGMA


def test_time_varying_dynamics_and_costs():
    rng = np.random.default_rng(1)
    horizon = 4
    A = np.eye(2) + 0.1 * rng.standard_normal((horizon, 2, 2))
    B = rng.standard_normal((horizon, 2, 1))
    Q = np.stack([np.eye(2) * (t + 1) for t in range(horizon)])
    sol = soft_lqr(A, B, Q, [[1.0]], horizon=horizon, Qf=np.eye(2))
    log_z, mode, _ = batch_reference(A, B, Q, [[1.0]], [1.0, 2.0], horizon, 1.0, Qf=np.eye(2))
    assert sol.log_partition([1.0, 2.0]) == pytest.approx(log_z)
    np.testing.assert_allclose(sol.marginals([1.0, 2.0]).control_mean, mode, atol=1e-10)
    x = LinearDynamics(A, B).rollout([1.0, 2.0], mode)
    np.testing.assert_allclose(sol.marginals([1.0, 2.0]).state_mean, x, atol=1e-10)


# --------------------------------------------------------------------------- bad input
A1, B1 = [[1.0]], [[1.0]]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(A=[[1.0, 0.0]], B=B1), r"A has shape \(1, 2\)"),
        (dict(B=[[1.0], [1.0]]), r"B has shape \(2, 1\)"),
        (dict(Q=[[1.0, 0.0], [0.0, 1.0]]), r"Q has shape \(2, 2\)"),
        (dict(R=[[1.0, 0.0], [0.0, 1.0]]), r"R has shape \(2, 2\)"),
        (dict(R=[[-1.0]]), r"R is not positive definite"),
        (dict(R=[[0.0]]), r"R is not positive definite"),
        (dict(Q=np.ones((4, 1, 1))), r"Q has shape \(4, 1, 1\): per-step arrays need .* 3"),
        (dict(Qf=[[-50.0]]), r"Quu is not positive definite .* at step 2"),
        (dict(q=[1.0, 2.0]), r"q has shape \(2,\)"),
        (dict(Q=[[np.nan]]), r"Q contains NaN"),
        (dict(temperature=-1.0), r"temperature == -1.0, must be >= 0"),
        (dict(horizon=0), r"horizon == 0, must be >= 1"),
    ],
)
def test_soft_lqr_rejects_bad_input(kwargs, match):
    args = dict(A=A1, B=B1, Q=[[1.0]], R=[[1.0]], horizon=3)
    args.update(kwargs)
    A, B, Q, R = args.pop("A"), args.pop("B"), args.pop("Q"), args.pop("R")
    with pytest.raises(ValueError, match=match):
        soft_lqr(A, B, Q, R, **args)


BOOL_MATRIX = r"has dtype bool; it must be a real \(float\) array, not booleans"


@pytest.mark.parametrize("name", ["A", "B", "Q", "R", "Qf", "N", "q", "r", "qf"])
def test_soft_lqr_rejects_boolean_matrices(name):
    # numpy reads np.eye(2, dtype=bool) as the identity: a mask passed by mistake would
    # silently solve another problem, as a bool is refused where a number is needed
    args = dict(A=np.eye(2), B=np.ones((2, 2)), Q=np.eye(2), R=np.eye(2))
    shapes = dict(N=(2, 2), q=(2,), r=(2,), qf=(2,))
    args[name] = np.eye(2, dtype=bool) if name not in shapes else np.ones(shapes[name], bool)
    A, B, Q, R = args.pop("A"), args.pop("B"), args.pop("Q"), args.pop("R")
    with pytest.raises(TypeError, match=rf"^{name} {BOOL_MATRIX}"):
        soft_lqr(A, B, Q, R, horizon=3, **args)


@pytest.mark.parametrize(
    "value, what",
    [
        ([[True, False], [False, True]], "holds booleans"),
        ([[1.0, 0.0], [0.0, True]], "holds booleans"),  # one bool among floats
        (np.ones((3, 2, 2), dtype=bool), "has dtype bool"),  # per-step
        ([np.eye(2), np.eye(2), np.eye(2, dtype=bool)], "holds booleans"),
    ],
)
def test_soft_lqr_rejects_booleans_in_lists_and_per_step_matrices(value, what):
    with pytest.raises(TypeError, match=rf"^A {what}; it must be a real \(float\) array"):
        soft_lqr(value, np.ones((2, 1)), np.eye(2), [[1.0]], horizon=3)


def test_linear_models_and_results_reject_boolean_arrays():
    from maxent_grid.continuous import QuadraticCost, ilqr

    with pytest.raises(TypeError, match=rf"^A {BOOL_MATRIX}"):
        LinearDynamics(np.eye(2, dtype=bool), np.ones((2, 1)))
    with pytest.raises(TypeError, match=rf"^B {BOOL_MATRIX}"):
        LinearDynamics(np.eye(2), np.ones((2, 1), dtype=bool))
    with pytest.raises(TypeError, match=rf"^Q {BOOL_MATRIX}"):
        QuadraticCost(np.eye(2, dtype=bool), np.eye(1))
    with pytest.raises(TypeError, match=r"^R holds booleans"):
        QuadraticCost(np.eye(2), [[True]])
    with pytest.raises(TypeError, match=rf"^Qf {BOOL_MATRIX}"):
        QuadraticCost(np.eye(2), np.eye(1), Qf=np.eye(2, dtype=bool))
    sol = soft_lqr(np.eye(2), np.ones((2, 1)), np.eye(2), [[1.0]], horizon=3)
    with pytest.raises(TypeError, match=rf"^x0 {BOOL_MATRIX}"):
        sol.marginals(np.array([True, False]))
    with pytest.raises(TypeError, match=rf"^x {BOOL_MATRIX}"):
        sol.value(np.array([True, False]))
    with pytest.raises(TypeError, match=rf"^cov0 {BOOL_MATRIX}"):
        sol.marginals([0.0, 0.0], cov0=np.eye(2, dtype=bool))
    dyn, cost = LinearDynamics(np.eye(2), np.ones((2, 1))), QuadraticCost(np.eye(2), np.eye(1))
    with pytest.raises(TypeError, match=rf"^x0 {BOOL_MATRIX}"):
        ilqr(dyn, cost, np.ones(2, dtype=bool), np.zeros((3, 1)))
    with pytest.raises(TypeError, match=rf"^u_init {BOOL_MATRIX}"):
        ilqr(dyn, cost, np.zeros(2), np.zeros((3, 1), dtype=bool))
    with pytest.raises(TypeError, match=r"^x0 is a bool \(True\)"):
        sample_laplace(sol.dynamics, sol, rng=0, x0=True)


def test_non_symmetric_cost_is_rejected():
    with pytest.raises(ValueError, match="Q is not symmetric"):
        soft_lqr(np.eye(2), np.ones((2, 1)), [[1.0, 2.0], [0.0, 1.0]], [[1.0]], horizon=2)


def test_log_partition_at_temperature_zero_raises():
    sol = soft_lqr(A1, B1, [[1.0]], [[1.0]], horizon=2, temperature=0.0)
    with pytest.raises(ValueError, match="log_partition is undefined at temperature 0"):
        sol.log_partition([0.0])
    assert MSG_LOG_PARTITION_AT_ZERO.startswith("log_partition")
    with pytest.raises(ValueError, match=r"x has shape \(2,\)"):
        sol.value([0.0, 1.0])


def test_sample_laplace_needs_x0_for_lqr_and_an_rng():
    sol = soft_lqr(A1, B1, [[1.0]], [[1.0]], horizon=2)
    with pytest.raises(ValueError, match="x0 is required"):
        sample_laplace(sol.dynamics, sol, rng=0)
    with pytest.raises(TypeError, match="rng must be an int seed or a numpy.random.Generator"):
        sample_laplace(sol.dynamics, sol, rng=None, x0=[0.0])
    with pytest.raises(TypeError, match="solution must be a SoftLQRResult"):
        sample_laplace(sol.dynamics, object(), rng=0, x0=[0.0])


def test_result_methods_validate_states_and_steps():
    sol = soft_lqr(np.eye(2), [[0.0], [1.0]], np.eye(2), np.eye(1), horizon=3)
    with pytest.raises(ValueError, match=r"x0 contains NaN"):
        sol.log_partition([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"x contains inf"):
        sol.value([np.inf, 0.0])
    with pytest.raises(ValueError, match=r"t == 3, must be in 0\.\.2"):
        sol.mean_control([0.0, 0.0], t=3)  # controls exist for t < horizon
    with pytest.raises(ValueError, match=r"t == -1, must be >= 0"):
        sol.mean_control([0.0, 0.0], t=-1)
    with pytest.raises(TypeError, match=r"t must be an integer, got float"):
        sol.mean_control([0.0, 0.0], t=1.0)
    with pytest.raises(ValueError, match=r"x has shape \(3,\), expected \(\.\.\., 2\)"):
        sol.mean_control([0.0, 0.0, 0.0], t=0)
    with pytest.raises(ValueError, match=r"t == 4, must be in 0\.\.3"):
        sol.value([0.0, 0.0], t=4)
    x = np.array([[1.0, -2.0], [0.5, 0.0]])
    np.testing.assert_array_equal(sol.mean_control(x, 2), sol.k[2] + x @ sol.K[2].T)


# ------------------------------------------------------------------ probe 4 (overflow)
def test_marginals_that_overflow_are_an_error_not_nan():
    """x_{t+1} = 3 x_t + u_t with no state cost: K = 0, Var x_t = (9^t - 1) / 8 exceeds
    float64 at t = 324, and the marginals came back inf and NaN (inf - inf) silently."""
    import sys
    import warnings

    sol = soft_lqr([[3.0]], [[1.0]], [[0.0]], [[1.0]], horizon=800)
    first = next(t for t in range(1, 800) if (9**t - 1) // 8 > sys.float_info.max)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning may leak either
        with pytest.raises(ValueError, match=rf"marginals overflow float64 at step {first - 1}:"):
            sol.marginals([1.0])
        ok = soft_lqr([[3.0]], [[1.0]], [[0.0]], [[1.0]], horizon=first - 1).marginals([0.0])
    np.testing.assert_allclose(ok.state_cov[:, 0, 0], (9.0 ** np.arange(first) - 1) / 8, rtol=1e-12)


def test_value_overflow_is_an_error_not_minus_inf():
    """Q = 1e300 from x0 = 1e10: V_0 = x0^2 P_0 / 2 ~ 5e319 is finite but beyond float64;
    log Z = -inf would claim "no trajectory is possible", which is false."""
    import warnings

    sol = soft_lqr([[1.0]], [[1.0]], [[1e300]], [[1.0]], horizon=5)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"log_partition\(x0\) overflows float64 at x0"):
            sol.log_partition([1e10])
        with pytest.raises(ValueError, match=r"V_0\(x\) overflows float64 at x =="):
            sol.value([[0.0], [1e10]])
        # Representable values still come out, and agree with the closed form.
        P0 = sol.value_hessian[0, 0, 0]
        v = sol.value([1e-10])
        assert v == pytest.approx(0.5 * 1e-20 * P0 + sol.value_offset[0], rel=1e-12)


def test_riccati_overflow_is_an_error_not_nan():
    """A = 1e100 overflows P_t = Q + A'P A - ...: value_hessian was NaN, log Z NaN."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"the Riccati recursion overflows float64 at step"):
            soft_lqr([[1e100]], [[1.0]], [[1.0]], [[1.0]], horizon=3)
        with pytest.raises(ValueError, match=r"the Riccati recursion overflows"):
            soft_lqr([[1e200]], [[1.0]], [[1.0]], [[1.0]], horizon=3)  # was "Quu not PD"
