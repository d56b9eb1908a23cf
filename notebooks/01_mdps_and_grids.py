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
# # 1. Tabular MDPs and grid maps
#
# Inverse optimal control starts from a *planning problem*: states, actions, dynamics and a
# cost. The chapter (Sec. 7.2, "Markov structure") writes the cost of a path as a sum over
# time, $f(\xi) = \sum_t \mathrm{cost}(x_t, u_t)$, and the dynamics as
# $x_{t+1} = h(x_t, u_t)$. This notebook builds both with `maxent_grid`:
#
# 1. a three-state MDP written by hand,
# 2. grid maps from text, their states, actions and features,
# 3. slippery (stochastic) dynamics,
# 4. paths, their costs and their feature counts: the numbers every later notebook matches.
#
# Everything here is a call into the library; the notebook only looks at the results.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.plot import (
    plot_cost,
    plot_map,
    plot_small_multiples,
    plot_trajectories,
)

# %% [markdown]
# ## A tiny MDP by hand
#
# A `TabularMDP` holds $P(s' \mid s, a)$, an initial distribution $p_0$ and a mask of
# *terminal* states. Three states in a row: action 0 stays, action 1 moves right, and the
# right-most state is a goal. A terminal state takes no action: whatever mass reaches it
# stays there, and it accrues no further cost.

# %%
P = np.zeros((3, 2, 3))  # P[s, a, s'] = P(s' | s, a)
P[0, 0, 0] = P[1, 0, 1] = 1.0  # action 0: stay
P[0, 1, 1] = P[1, 1, 2] = 1.0  # action 1: move right
P[2, :, 2] = 1.0  # the goal's row (ignored: it is terminal)
tiny = mg.TabularMDP.from_dense(P, initial=[1.0, 0.0, 0.0], terminal=[False, False, True])
tiny

# %% [markdown]
# Internally the transitions are *successor lists*: for each `(s, a)` a short list of
# possible next states and their probabilities, shape `(n_states, n_actions, n_successors)`.
# A grid move has one successor, or three with slip (the intended cell and the two it can
# veer to), so a 512 x 512 map never needs the dense `(S, A, S)` tensor.

# %%
tiny.successors[:, :, 0], tiny.probabilities[:, :, 0]

# %% [markdown]
# ## Grid maps from text
#
# Maps are text: `#` wall, `.` floor, `S` start, `G` goal (terminal), and letters for
# terrain. The built-in `classroom` map has a pond (`w`) between the start and the goal.

# %%
grid = mg.load_map("classroom")
print(grid.text)
grid

# %%
ax = plot_map(grid)
ax.set_title("classroom: start (green), goal (red star), water (blue)")
ax.figure

# %% [markdown]
# States are the non-wall cells numbered in row-major order, actions are moves clockwise
# from "up", and `state_of` / `cell_of` convert between cells and states. A move into a
# wall leaves the agent where it is.

# %%
start = grid.state_of(1, 1)
print("state of cell (1, 1):", start, "| cell of state 7:", grid.cell_of(7))
print("actions:", grid.action_names)
for a, name in enumerate(grid.action_names):
    nxt = int(grid.mdp.successors[start, a, 0])
    print(f"  {name:>5} from (1, 1) -> cell {grid.cell_of(nxt)}")

# %% [markdown]
# ## Features and linear costs
#
# Each state-action has a feature vector $\phi(s, a)$: a one-hot code of the terrain of the
# cell and the length of the step. A linear cost is $\mathrm{cost}(s, a) = \lambda^\top
# \phi(s, a)$, the form the chapter uses from Eq. 7.2.7 on. Below, water costs 5 per step on
# top of the step length.

# %%
print(grid.feature_names)
weights = {"water": 5.0, "step_length": 1.0}
cost = grid.cost(weights)  # features @ lambda, shape (n_states, n_actions)
print("features:", grid.features.shape, " cost:", cost.shape)
ax = plot_cost(grid, cost)
ax.set_title(r"cost $\lambda^\top\phi(s,a)$ of a step from each cell")
ax.figure

# %% [markdown]
# ## Slippery dynamics
#
# With `slip = p` a move goes where intended with probability $1 - p$ and veers to either
# neighbouring direction with probability $p/2$. Here is $P(\cdot \mid s, a)$ for each
# action from the cell below the start: the distribution over next cells.

# %%
slippery = grid.with_options(slip=0.3)
dense = slippery.mdp.to_dense()
s = slippery.state_of(2, 1)
fig = plot_small_multiples(
    slippery,
    dense[s],
    titles=[f"P(. | (2, 1), {name})" for name in slippery.action_names],
    ncols=4,
    label="probability",
)
fig

# %%
print("every row sums to 1:", np.allclose(dense[~slippery.mdp.terminal].sum(axis=-1), 1.0))

# %% [markdown]
# ## Paths, costs and feature counts
#
# A trajectory $\xi = (s_0, a_0, s_1, \dots, s_T)$ takes $T$ actions. Because the cost is
# linear in the features, the cost of a whole path is the weight vector times the path's
# *feature counts* $\phi(\xi) = \sum_t \phi(s_t, a_t)$:
#
# $$\mathrm{cost}(\xi) = \sum_t \lambda^\top \phi(s_t, a_t) = \lambda^\top \phi(\xi).$$
#
# That is why matching feature counts (moments, Eq. 7.2.1) is the right target for learning
# a linear cost: two behaviours with the same feature counts pay the same cost under every
# $\lambda$. We check the identity on a path around the pond.

# %%
up, right, down, left = range(4)
cells = [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (2, 5), (3, 5), (4, 5), (5, 5)]
actions = [right, right, right, right, down, down, down, down]
around = mg.Trajectory([grid.state_of(r, c) for r, c in cells], actions)
mg.check_trajectory(grid.mdp, around)  # raises if it walks through a wall
lam = np.array([0.0, 5.0, 1.0])  # the same weights as a vector
print("cost(xi)          =", mg.trajectory_cost(grid.mdp, cost, around))
print("lambda . phi(xi)  =", lam @ mg.feature_counts(grid.features, around))

# %% [markdown]
# A random walk (uniform policy) makes paths to compare against the purposeful one; a
# policy is a table $\pi(a \mid s)$, and sampling is ancestral: an action from the policy,
# then a next state from the dynamics.

# %%
uniform = np.full((grid.n_states, grid.n_actions), 1.0 / grid.n_actions)
walks = mg.sample_trajectories(grid.mdp, uniform, 30, rng=0, horizon=12)
walk_costs = mg.trajectory_cost(grid.mdp, cost, walks)
around_cost = mg.trajectory_cost(grid.mdp, cost, around)
print(f"random walks: mean cost {walk_costs.mean():.1f}; the path around the pond: {around_cost}")

fig = Figure(figsize=(9, 4), layout="compressed")
left_ax, right_ax = fig.subplots(1, 2)
plot_trajectories(grid, walks, ax=plot_map(grid, ax=left_ax, legend=False))
left_ax.set_title("30 random walks (12 steps)")
plot_trajectories(grid, around, ax=plot_map(grid, ax=right_ax, legend=False), linewidth=3)
right_ax.set_title("a purposeful path around the pond")
fig

# %% [markdown]
# **Next:** notebook 2 turns a cost into a distribution over paths,
# $p(\xi) \propto \exp(-\mathrm{cost}(\xi))$, with softmin dynamic programming.
