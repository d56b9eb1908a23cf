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
# # 2. Softmin dynamic programming and forward visitation
#
# The maximum entropy distribution over paths has the exponential-family form of
# Eq. 7.2.7, $p(\xi) \propto \exp(-\mathrm{cost}(\xi)/\tau)$. Summing it over the
# exponentially many paths is done by dynamic programming: "classical value iteration with
# the min replaced by $\log\sum\exp$, aka *softmin*" (Sec. 7.2, "Markov structure"):
#
# $$Q_t(s,a) = c(s,a) + \sum_{s'} P(s' \mid s,a)\, V_{t+1}(s'), \qquad
#   V_t(s) = -\tau \log \sum_a e^{-Q_t(s,a)/\tau}, \qquad
#   \pi_t(a \mid s) = e^{(V_t(s) - Q_t(s,a))/\tau}.$$
#
# The backward pass turns the undirected model into a directed one (a policy); the forward
# pass pushes the start distribution through it and gives the expected visits the gradient
# of notebook 4 needs. As $\tau \to 0$ everything becomes ordinary optimal planning.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.irl import empirical_visits
from maxent_grid.plot import (
    new_axes,
    plot_cost,
    plot_policy,
    plot_small_multiples,
    plot_trajectories,
    plot_visitation,
)

# %% [markdown]
# ## The softmin and its hard-min limit
#
# For a handful of costs, $\mathrm{softmin}_\tau$ lies between $\min - \tau \log A$ and
# $\min$ ($A$ options), so it tends to the minimum as $\tau \to 0$; at large $\tau$ every
# option counts.

# %%
q = np.array([0.0, 0.5, 2.0])
temperatures = np.geomspace(1e-3, 10.0, 80)
soft = np.array([mg.softmin(q, temperature=t) for t in temperatures])
ax = new_axes(figsize=(6.0, 3.6))
ax.semilogx(temperatures, soft, label=r"softmin$_\tau$(0, 0.5, 2)", linewidth=2)
ax.semilogx(temperatures, np.full_like(temperatures, q.min()), "--", label="min")
ax.semilogx(
    temperatures, q.min() - temperatures * np.log(q.size), ":", label=r"min $-\ \tau\log A$"
)
ax.set_xlabel(r"temperature $\tau$")
ax.set_ylabel("value of the row (0, 0.5, 2)")
ax.set_title("softmin falls from the min by at most tau log A")
ax.set_ylim(-3, 0.5)
ax.legend(frameon=False)
ax.figure

# %% [markdown]
# ## The backward pass on the classroom map
#
# Every step costs 2, a step from a water cell 4 more, the horizon is 12 actions and the
# path must end at the goal: a terminal cost of $+\infty$ everywhere else ("this state is
# not allowed at time $T$"). `soft_value_iteration` returns $V_t$, $Q_t$, $\pi_t$ and
# $\log Z(s) = -V_0(s)/\tau$.
#
# (Try a step cost of 1: with four moves per cell there are so many long, dawdling paths
# that their number outweighs their cost at $\tau = 1$, and the soft value of the cells
# near the goal turns negative, below any single path's cost. The temperature trades cost
# against entropy.)

# %%
grid = mg.load_map("classroom")
cost = grid.cost({"water": 4.0, "step_length": 2.0})
horizon = 12
must_reach_goal = np.where(grid.mdp.terminal, 0.0, np.inf)
sol = mg.soft_value_iteration(
    grid.mdp, cost, horizon=horizon, temperature=1.0, terminal_cost=must_reach_goal
)
s0 = grid.state_of(1, 1)
print("V_0(start) =", sol.values[0, s0], "  log Z(start) =", sol.log_partition[s0])

ax = plot_cost(grid, sol.values[0], label=r"soft value $V_0(s)$")
plot_policy(grid, sol, ax=ax, t=0)
ax.set_title("soft cost-to-go and the most likely action at t = 0")
ax.figure

# %% [markdown]
# ### Check it by brute force
#
# With deterministic dynamics, $e^{-V_0(s_0)/\tau}$ *is* the partition function
# $Z = \sum_\xi e^{-\mathrm{cost}(\xi)/\tau}$ over all feasible paths. On a 2 x 3 map we
# can list every path (a path that reaches the goal ends there) and add them up.

# %%
small = mg.GridWorld.from_text("S.w\n..G", terrain_names={"w": "water"})
small_cost = small.cost({"water": 3.0, "step_length": 1.0})
small_sol = mg.soft_value_iteration(small.mdp, small_cost, horizon=3)


def all_paths(state, steps_left):
    """Every path from `state` with at most `steps_left` actions (ending early at the goal)."""
    if steps_left == 0 or small.mdp.terminal[state]:
        yield [state], []
        return
    for a in range(small.n_actions):
        nxt = int(small.mdp.successors[state, a, 0])
        for states, actions in all_paths(nxt, steps_left - 1):
            yield [state] + states, [a] + actions


paths = [mg.Trajectory(s, a) for s, a in all_paths(0, 3)]
costs = mg.trajectory_cost(small.mdp, small_cost, paths)
print(f"{len(paths)} paths;  log sum exp(-cost) = {np.log(np.exp(-costs).sum()):.12f}")
print(f"             log Z from the DP  = {small_sol.log_partition[0]:.12f}")
log_p = mg.trajectory_log_likelihood(small.mdp, small_sol, paths)
print("log p(xi) = -cost(xi) - log Z:", np.allclose(log_p, -costs - small_sol.log_partition[0]))
print("probabilities sum to", np.exp(log_p).sum())

# %% [markdown]
# ## The forward pass: visitation
#
# $D_0 = p_0$, $\rho_t(s,a) = D_t(s)\,\pi_t(a \mid s)$ and
# $D_{t+1}(s') = \sum_{s,a} \rho_t(s,a) P(s' \mid s,a) + [s'\ \text{terminal}]\,D_t(s')$:
# the probability mass flows from the start and collects in the goal, which keeps it.

# %%
vis = mg.forward_visitation(grid.mdp, sol.policy)
print("every D_t sums to 1:", np.allclose(vis.states.sum(axis=1), 1.0))
print("mass at the goal over time:", np.round(vis.states[:, grid.goal_states[0]], 3))
fig = plot_small_multiples(
    grid,
    vis.states[::2],
    titles=[f"$D_{{{t}}}$" for t in range(0, horizon + 1, 2)],
    ncols=7,
    label="probability",
    suptitle="where the MaxEnt walker is at time t",
)
fig

# %% [markdown]
# Summed over time, the visitation is the expected number of visits of each cell; sampling
# paths ancestrally from the policy and counting visits estimates the same map.

# %%
expected = mg.expected_visitation(
    grid.mdp, cost, horizon=horizon, terminal_cost=must_reach_goal
).states
samples = mg.sample_trajectories(grid.mdp, sol, 400, rng=0)
empirical = empirical_visits(grid.n_states, samples)
print(f"L1 distance between exact and 400-sample visits: {np.abs(expected - empirical).sum():.3f}")

fig = Figure(figsize=(11.0, 4.0), layout="compressed")
axes = fig.subplots(1, 3)
plot_visitation(grid, expected, ax=axes[0], vmax=expected.max())
axes[0].set_title("exact expected visits")
plot_visitation(grid, empirical, ax=axes[1], vmax=expected.max())
axes[1].set_title("400 sampled paths")
plot_trajectories(
    grid, samples[:40], ax=plot_visitation(grid, expected, ax=axes[2], colorbar=False)
)
axes[2].set_title("40 of the paths")
fig

# %% [markdown]
# ## The hard-min limit
#
# Lowering the temperature concentrates the distribution on the cheapest paths: at
# $\tau = 0$ the same code runs exact value iteration (ties split evenly), the planner of
# maximum margin planning (notebook 6). The soft value approaches the optimal cost-to-go
# from below: $V_0^\tau = -\tau \log \sum_\xi e^{-\mathrm{cost}(\xi)/\tau}$, and as
# $\tau \to 0$ only the optimal paths count, so the gap tends to $\tau \log(\#\text{optimal
# paths})$. The classroom has three shortest routes from the start to the goal.

# %%
temperatures = [4.0, 1.0, 0.3, 0.1, 0.0]
visits = [
    mg.expected_visitation(
        grid.mdp, cost, horizon=horizon, temperature=t, terminal_cost=must_reach_goal
    ).states
    for t in temperatures
]
fig = plot_small_multiples(
    grid,
    visits,
    titles=[rf"$\tau$ = {t:g}" for t in temperatures],
    ncols=5,
    label="expected visits",
    suptitle="from a spread of paths to the optimal one",
)
fig

# %%
hard = mg.soft_value_iteration(
    grid.mdp, cost, horizon=horizon, temperature=0.0, terminal_cost=must_reach_goal
)
taus = np.geomspace(1e-3, 3.0, 25)
v_start = [
    mg.soft_value_iteration(
        grid.mdp, cost, horizon=horizon, temperature=t, terminal_cost=must_reach_goal
    ).values[0, s0]
    for t in taus
]
ax = new_axes(figsize=(6.0, 3.6))
ax.loglog(taus, hard.values[0, s0] - np.array(v_start), "o-", label=r"$V^{hard}_0 - V^\tau_0$")
ax.loglog(taus, taus * np.log(3), "--", label=r"$\tau \log 3$")
ax.set_xlabel(r"temperature $\tau$")
ax.set_ylabel("gap at the start")
ax.legend(frameon=False)
print("optimal cost-to-go from the start:", hard.values[0, s0])
ax.figure

# %% [markdown]
# Everything runs in log space, so extreme numbers are safe: costs of $10^6$ at
# $\tau = 10^{-6}$ neither overflow nor underflow, and the policy rows still sum to 1.

# %%
extreme = mg.soft_value_iteration(
    grid.mdp, 1e6 * cost, horizon=horizon, temperature=1e-6, terminal_cost=must_reach_goal
)
live = ~grid.mdp.terminal
print("finite start value:", np.isfinite(extreme.values[0, s0]))
print("policy rows sum to 1:", np.allclose(extreme.policy[0][live].sum(axis=1), 1.0))

# %% [markdown]
# **Next:** notebook 3 asks when a model's paths look like the teacher's: moment matching
# and the metrics built on it.
