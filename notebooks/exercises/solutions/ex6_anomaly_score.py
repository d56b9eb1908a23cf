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
# ```otter
# # ASSIGNMENT CONFIG
# name: ex6_anomaly_score
# export_cell: false
# check_all_cell: false
# generate: true
# ```

# %% [markdown]
# # Exercise 6: the anomaly score
#
# "We can identify important actions (or trajectories) by computing
# $\log p(\xi) = -\mathrm{cost}(\xi) - \log \sum_\xi \exp(-\mathrm{cost}(\xi))$ [...].
# Demonstrations that have highly negative log-probabilities should be considered as
# outliers" (chapter Sec. 7.4). With a temperature and deterministic dynamics,
#
# $$\log p(\xi) = -\frac{\mathrm{cost}(\xi)}{\tau} - \log Z(s_0), \qquad
#   \log Z(s_0) = -\frac{V_0(s_0)}{\tau},$$
#
# where $V_0$ comes from softmin value iteration over the horizon. The anomaly score of a
# path is $-\log p(\xi)$.

# %%
import numpy as np

import maxent_grid as mg
from maxent_grid import grading

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: log_likelihood
# ```

# %% [markdown]
# ## Question 1: the exact log-probability of a path
#
# Write `log_likelihood(P, cost, trajectory, horizon, temperature, terminal)` returning the
# number $\log p(\xi)$:
#
# * `P` shape `(n_states, n_actions, n_states)`, deterministic; `cost` shape
#   `(n_states, n_actions)` (`+inf` forbids an action: a path through it has
#   $\log p = -\infty$); `trajectory` a `maxent_grid.Trajectory` that takes `horizon` actions
#   or ends early in a terminal state; `terminal` a boolean mask; terminal cost 0.
# * You may compute $V_0$ with `mg.soft_value_iteration` (build the MDP with
#   `mg.TabularMDP.from_dense(P, initial, terminal)`) or with your `soft_backup` from
#   exercise 2.

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```


# %%
def log_likelihood(P, cost, trajectory, horizon, temperature, terminal):
    """log p(xi) = -cost(xi)/tau - log Z(s_0) under the MaxEnt model of `cost`."""
    # BEGIN SOLUTION
    n_states = P.shape[0]
    mdp = mg.TabularMDP.from_dense(P, initial=np.full(n_states, 1.0 / n_states), terminal=terminal)
    sol = mg.soft_value_iteration(mdp, cost, horizon=horizon, temperature=temperature)
    path_cost = cost[trajectory.states[:-1], trajectory.actions].sum()
    log_z = -sol.values[0, trajectory.states[0]] / temperature
    return float(-path_cost / temperature - log_z)
    # END SOLUTION


# %% [markdown]
# ```otter
# # END SOLUTION
# ```

# %% [markdown]
# ```otter
# # BEGIN TESTS
# ```

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(log_likelihood, cases="a shortest path, temperature 1").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(log_likelihood, cases="through the water").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(
    log_likelihood, cases="a dawdling path, temperature 0.25"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(log_likelihood, cases="a shortest path, temperature 5").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(log_likelihood, cases="start in the middle").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_log_likelihood(
    log_likelihood, cases="a forbidden move (+inf cost): log p = -inf"
).assert_passed()

# %% [markdown]
# ```otter
# # END TESTS
# ```
# %% [markdown]
# ```otter
# # END QUESTION
# ```

# %%
# the check runs once, here; the cell below reuses `result` (after you change your
# function, run this cell again)
result = grading.check_log_likelihood(log_likelihood)
print(result.report())

# %% [markdown]
# ## Putting it together: finding the odd one out
#
# Once your score passes, this cell scores 40 paths of the MaxEnt model of the classroom
# that reach the goal, plus one path that wades through the pond, and ranks them. It also
# computes the chapter's "rough and ready" approximation, which replaces $\log Z$ by the
# optimal planner's cost,
# $\log p(\xi) \approx -(\mathrm{cost}(\xi) - \min_\xi \mathrm{cost}(\xi))/\tau$.

# %%
if result.passed:
    grid = mg.load_map("classroom")
    horizon, tau = 12, 1.0
    # steps dear enough that the model heads for the goal instead of dawdling
    cost = grid.cost({"water": 4.0, "step_length": 4.2})
    P, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, temperature=tau)
    sampled = mg.sample_trajectories(grid.mdp, sol, 80, rng=1)
    paths = [xi for xi in sampled if grid.mdp.terminal[xi.states[-1]]][:40]  # reach the goal
    up, right, down, left = range(4)
    cells = [(1, 1), (1, 2), (1, 3), (1, 4), (2, 4), (3, 4), (3, 3), (4, 3), (5, 3), (5, 4), (5, 5)]
    moves = [right, right, right, down, down, left, down, down, right, right]
    wading = mg.Trajectory([grid.state_of(r, c) for r, c in cells], moves)
    paths.append(wading)
    scores = np.array([-log_likelihood(P, cost, xi, horizon, tau, terminal) for xi in paths])
    best = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon, temperature=0.0).values[0]
    rough = np.array(
        [(mg.trajectory_cost(grid.mdp, cost, xi) - best[xi.states[0]]) / tau for xi in paths]
    )
    order = np.argsort(-scores)
    print(f"most anomalous first (path {len(paths) - 1} wades through the pond):")
    for i in order[:5]:
        print(
            f"  path {i:2d}: anomaly score {scores[i]:6.2f}   rough approximation {rough[i]:6.2f}"
        )
else:
    print("Finish log_likelihood first.")

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: interpretation
# manual: true
# points: 2
# ```

# %% [markdown]
# ## Question 2 (written)
#
# The rough approximation ranks the paths in the same order as the exact score on this
# map. Why? When would it mislead, and which term of the exact score does it drop?

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```

# %% [markdown]
# All the paths start in the same state, so $\log Z(s_0)$ and $\min_\xi \mathrm{cost}(\xi)$
# are the same constant for every path: both scores are $\mathrm{cost}(\xi)/\tau$ plus a
# constant, and they rank identically. They differ by $\log Z(s_0) + \min_\xi
# \mathrm{cost}(\xi)/\tau$, which is the entropy term: how many near-optimal paths leave
# $s_0$. When paths start from different states, a start with many good options (large
# $Z$) makes each of its paths less probable, which the planner approximation ignores, so
# its ranking across start states can mislead.

# %% [markdown]
# ```otter
# # END SOLUTION
# ```

# %% [markdown]
# ```otter
# # END QUESTION
# ```
