# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3 (ipykernel)
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 9. The Laplace approximation for continuous control
#
# For linear dynamics and quadratic costs the MaxEnt distribution over controls is exactly
# Gaussian: soft LQR gives the policy $u_t \sim \mathcal N(k_t + K_t x_t,\ \tau\,
# Q_{uu,t}^{-1})$ and the exact log-partition. For nonlinear problems iLQR/DDP finds the
# most probable trajectory and the curvature $Q_{uu}$ around it: a Laplace approximation
# (Sec. 7.2, "Scaling to continuous trajectory generation"). This notebook reproduces
# Figure 7.2.1: the naive Gaussian sampler spreads like $\sqrt t$ and ignores the road's
# boundaries, while the re-linearised (MPC) sampler finds the two lanes.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure
from scipy import integrate

from maxent_grid import continuous as mc
from maxent_grid.continuous.lane import make_lane_problem, plot_lane_samples, spread_exponent

# %% [markdown]
# ## Soft LQR is exact: check the log-partition by integration
#
# A one-dimensional system $x_{t+1} = x_t + u_t$ with cost $\tfrac12(x^2 + u^2)$ per step,
# two steps: $\log Z(x_0)$ is a two-dimensional Gaussian integral over $(u_0, u_1)$.

# %%
A, B, Q, R = np.eye(1), np.eye(1), np.eye(1), np.eye(1)
lqr = mc.soft_lqr(A, B, Q, R, horizon=2, temperature=1.0, Qf=np.eye(1))
x0 = np.array([1.5])


def path_cost(u1, u0):
    x1 = x0[0] + u0
    x2 = x1 + u1
    return 0.5 * (x0[0] ** 2 + u0**2 + x1**2 + u1**2 + x2**2)


numeric, _ = integrate.dblquad(lambda u1, u0: np.exp(-path_cost(u1, u0)), -12, 12, -12, 12)
print(f"soft LQR log Z = {lqr.log_partition(x0):.10f}")
print(f"quadrature     = {np.log(numeric):.10f}")

# %% [markdown]
# ## The lane example: the mode drives on the divider
#
# A kinematic car at 10 m/s on a two-lane road; leaving the road ($|y| > 3.5$ m) is
# expensive through $\max^2(0, |y| - 3.5)$ hinges, and each lane centre is a basin of a
# lateral cost. Started exactly on the divider, the symmetric mode stays there.

# %%
problem = make_lane_problem()
mode = mc.ilqr(
    problem.dynamics, problem.cost, problem.x0, problem.u_init, temperature=problem.temperature
)
print(
    f"iLQR: converged={mode.converged} in {mode.n_iterations} iterations, "
    f"max |y| of the mode = {np.abs(mode.x[:, 1]).max():.2e} m"
)

# %% [markdown]
# ## Figure 7.2.1: naive Laplace sampler versus re-linearised sampler
#
# The naive sampler draws $u_t \sim \mathcal N(k_t + K_t \delta x_t, \tau Q_{uu,t}^{-1})$
# around the mode. The re-linearised sampler re-solves from the *current* state over the
# *remaining* horizon after every step (the chapter's pseudo-code writes `x[0]`, the full
# horizon and `Quu^(t-1)`; the intent is `x[-1]`, `T - t` and $\tau Q_{uu}^{-1}$).

# %%
naive = mc.sample_laplace(problem.dynamics, mode, rng=0, n_samples=150)
mpc = mc.sample_relinearized(
    problem.dynamics,
    problem.cost,
    problem.x0,
    problem.u_init,
    rng=0,
    n_samples=32,
    temperature=problem.temperature,
)
beta = spread_exponent(naive.x, axis=1, first=5)
end = mpc.x[:, -1, 1]
print(
    f"naive sampler: lateral spread ~ t^{beta:.2f}; "
    f"{np.mean(np.abs(naive.x[:, -1, 1]) > problem.road_half_width):.0%} end off the road"
)
print(
    f"re-linearised: {np.mean(end > 0):.0%} in the upper lane, mean ends "
    f"{end[end > 0].mean():+.2f} / {end[end < 0].mean():+.2f} m "
    f"(lane centres {problem.lane_centres})"
)

fig = Figure(figsize=(11, 3.4), layout="constrained")
plot_lane_samples(problem, naive.x, ax=fig.add_subplot(1, 2, 1), title="naive Gaussian sampler")
plot_lane_samples(
    problem, mpc.x, ax=fig.add_subplot(1, 2, 2), color="C2", title="re-linearised (MPC) sampler"
)
fig

# %% [markdown]
# ## Test-time costs (Sec. 7.5) and a k-sigma anomaly test (Sec. 7.4)
#
# A model-based cost can be changed at test time: adding a hinge that keeps $y \ge 1$
# moves the mode into the upper lane. And because the Laplace approximation gives a
# Gaussian over each control, a demonstration's hard braking can be flagged "k sigma".

# %%
keep_up = 1000.0 * mc.HalfPlaneCost([0.0, -1.0, 0.0, 0.0], -1.0, name="keep_y_above_1")
start_high = make_lane_problem(horizon=20, start_lateral=0.3)
shaped = mc.ilqr(
    start_high.dynamics,
    start_high.cost + keep_up,
    start_high.x0,
    start_high.u_init,
    temperature=0.0,
)  # temperature 0: the most probable path
print(f"with the test-time hinge the mode holds y >= {shaped.x[8:, 1].min():.2f} m")

sample = mc.sample_laplace(problem.dynamics, mode, rng=1, n_samples=1)
u = np.array(sample.u[0])
x = np.array(sample.x[0])
u[15, 0] -= 6.0 * np.sqrt(mode.covariance[15][0, 0])  # brake hard at step 15
report = mc.detect_control_anomalies(mode, x, u, axis=0, k=3.0, side="lower")
print("flagged steps:", np.flatnonzero(report.flags[0]))
