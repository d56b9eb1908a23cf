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
# # 8. Stochastic dynamics and causal entropy
#
# With stochastic dynamics the agent cannot choose its path, only its actions: the same
# softmin recursion now defines the maximum *causal* entropy policy (Ziebart et al. 2010;
# the chapter's margin note: "the resulting algorithms are largely identical"). Two things
# change, and this notebook shows both:
#
# 1. the policy minimises a free energy $E[\sum_t c + \tau \log \pi_t] + E[c_T]$ whose
#    minimum is $p_0 \cdot V_0$;
# 2. the MaxEnt objective $L$ is the causal-entropy *dual*, not the causal
#    log-likelihood; the two gradients agree only on average over the dynamics.
#
# Finally we replace the analytic slip model by dynamics estimated from a pymunk puck.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.physics import load_physics_map
from maxent_grid.plot import plot_visitation

# %% [markdown]
# ## Slip: the same map, three amounts of noise
#
# With slip $p$ a move veers to either neighbouring direction with probability $p/2$
# (moves into walls stay put). The agent must get from the start (green) to the goal (red
# star) in the far room: a terminal cost of 50 on every cell but the goal makes arriving
# worth it. (Not $+\infty$: with slip no policy is *sure* to arrive, so $+\infty$ would
# make every policy infinitely expensive.) Without that goal cost nothing draws the agent
# out of the start room, and slip changes little. With it, the noisier the dynamics, the
# more the agent is pushed off the short path and the wider the expected visitation: its
# entropy and the number of cells it visits grow with the slip, printed below.

# %%
maps = [mg.load_map("four-rooms", slip=p) for p in (0.0, 0.2, 0.4)]
horizon, tau, goal_cost = 60, 0.5, 50.0


def visit_entropy(visits):
    """Entropy (nats) of the visits spread over the cells, the goal left out."""
    p = visits / visits.sum()
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


visits, spread = [], []
for grid in maps:
    cost = grid.cost({"step_length": 1.0})
    terminal_cost = np.where(grid.mdp.terminal, 0.0, goal_cost)
    ev = mg.expected_visitation(
        grid.mdp, cost, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
    )
    visits.append(ev.states)
    away = np.where(grid.mdp.terminal, 0.0, ev.states)
    spread.append(visit_entropy(away))
    arrived = float(ev.states[grid.mdp.terminal].sum())
    print(
        f"slip {grid.slip:.1f}: visit entropy {spread[-1]:.3f} nats, "
        f"{int((away >= 0.1).sum()):3d} cells with >= 0.1 expected visits, "
        f"P(reach the goal) = {arrived:.3f}"
    )
assert spread[0] < spread[1] < spread[2], "the claim: noisier dynamics, wider visitation"

positive = np.concatenate([v[v > 0] for v in visits])
fig = Figure(figsize=(11, 4), layout="constrained")
for k, (grid, v) in enumerate(zip(maps, visits, strict=True)):
    ax = plot_visitation(
        grid,
        v,
        fig.add_subplot(1, 3, k + 1),
        log=True,
        vmin=float(positive.min()),
        vmax=float(positive.max()),
        colorbar=k == 2,
    )
    ax.set_title(f"slip {grid.slip:g}: entropy {spread[k]:.2f}")
fig

# %% [markdown]
# ## The soft policy minimises the free energy
#
# We evaluate the free energy of the MaxEnt policy and of random perturbations of it by an
# exact forward pass: the MaxEnt policy is best, and its free energy is $p_0 \cdot V_0$.

# %%
grid = maps[1]
cost = grid.cost({"step_length": 1.0})
tau, horizon = 0.5, 30
sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, temperature=tau)


def free_energy(policy):
    vis = mg.forward_visitation(grid.mdp, policy)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_pi = np.where(policy > 0, np.log(policy), 0.0)
    return float((vis.state_actions * (cost[None] + tau * log_pi)).sum())


rng = np.random.default_rng(0)
best = free_energy(sol.policy)
worse = []
for _ in range(5):
    noisy = sol.policy * np.exp(0.3 * rng.normal(size=sol.policy.shape))
    noisy /= np.where(noisy.sum(-1, keepdims=True) > 0, noisy.sum(-1, keepdims=True), 1.0)
    noisy[:, grid.mdp.terminal] = 0.0
    worse.append(free_energy(noisy))
print(f"free energy of the MaxEnt policy {best:.6f}")
print(f"p0 . V0                          {grid.mdp.initial @ sol.values[0]:.6f}")
print("perturbed policies:", np.round(worse, 4))

# %% [markdown]
# ## Two objectives: the dual $L$ and the causal likelihood
#
# For deterministic dynamics $L(\theta)$ is the average negative log-likelihood. With slip
# it is the causal-entropy dual; the causal NLL $-\frac1N\sum_i\sum_t \log\pi_t(a_t|s_t)$
# has a gradient with an extra term along the *observed* transitions. For demonstrations
# drawn from the model itself, both gradients are zero on average, but for any one
# demonstration set they differ.

# %%
grid = mg.load_map("classroom", slip=0.3)
weights = np.array([0.3, 2.0, 1.0])
sol = mg.soft_value_iteration(grid.mdp, grid.features @ weights, horizon=10)
for n in (50, 500, 5000):
    demos = mg.sample_trajectories(grid.mdp, sol, n, rng=n)
    _, dual = mg.maxent_loss_and_gradient(grid.mdp, grid.features, demos, weights, horizon=10)
    _, causal = mg.causal_nll_and_gradient(grid.mdp, grid.features, demos, weights, horizon=10)
    print(
        f"N = {n:5d}: |grad L| = {np.abs(dual).max():.4f}, "
        f"|grad causal NLL| = {np.abs(causal).max():.4f}, "
        f"|difference| = {np.abs(dual - causal).max():.4f}"
    )

# %% [markdown]
# Both shrink as $N$ grows: at the true weights each is a mean of $N$ terms that are zero in
# expectation, so its typical size falls like $1/\sqrt N$. A single demonstration set per
# $N$, as here, scatters around that rate (a 100 times larger set need not give exactly a
# 10 times smaller gradient). Their difference shrinks too, but for a finite set they are
# different vectors.
#
# ## Dynamics from physics
#
# `GridWorld.from_physics` estimates each row $P(\cdot \mid s, a)$ by pushing a pymunk
# puck with noisy impulses from the cell's centre; the classroom model is cached so this
# notebook needs no pymunk.

# %%
physics = load_physics_map("classroom")
analytic = mg.load_map("classroom", slip=physics.slip)
start = physics.state_of(1, 1)
print(
    "physics  P(. | (1,1), right):",
    {
        physics.cell_of(int(s)): round(float(p), 3)
        for s, p in enumerate(physics.mdp.to_dense()[start, 1])
        if p > 0
    },
)
print(
    "analytic P(. | (1,1), right):",
    {
        analytic.cell_of(int(s)): round(float(p), 3)
        for s, p in enumerate(analytic.mdp.to_dense()[start, 1])
        if p > 0
    },
)
cost = physics.cost({"water": 3.0, "step_length": 1.0})
fig = Figure(figsize=(9, 4), layout="constrained")
for k, (name, world) in enumerate((("physics", physics), ("analytic slip", analytic))):
    ev = mg.expected_visitation(world.mdp, cost, horizon=20, temperature=0.5)
    ax = plot_visitation(world, ev.states, fig.add_subplot(1, 2, k + 1), log=True)
    ax.set_title(name)
fig
