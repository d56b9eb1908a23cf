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
# name: ex3_forward_visitation
# export_cell: false
# check_all_cell: false
# generate: true
# ```

# %% [markdown]
# # Exercise 3: forward visitation
#
# The backward pass gives a policy; the forward pass pushes the start distribution through
# it and the dynamics ("This can then be pushed through forward dynamics", chapter
# Sec. 7.2). Its output, the expected visits, is the model side of the moment gap that the
# MaxEnt gradient closes.

# %%
import numpy as np

import maxent_grid as mg
from maxent_grid import grading

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: forward_step
# ```

# %% [markdown]
# ## Question 1: one step of the forward pass
#
# Write `forward_step(P, distribution, policy, terminal)` returning $D_{t+1}$, shape
# `(n_states,)`:
#
# $$\rho_t(s, a) = D_t(s)\, \pi_t(a \mid s), \qquad
#   D_{t+1}(s') = \sum_{s, a} \rho_t(s, a)\, P(s' \mid s, a) + [s'\ \text{terminal}]\, D_t(s').$$
#
# * `P[s, a, s2]` $= P(s_2 \mid s, a)$, shape `(n_states, n_actions, n_states)`;
#   `distribution` ($D_t$) shape `(n_states,)`; `policy` ($\pi_t$) shape
#   `(n_states, n_actions)`; `terminal` a boolean mask.
# * A terminal state takes no action (its policy row is all zeros) and keeps the mass that
#   reaches it: the total mass is conserved.

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```


# %%
def forward_step(P, distribution, policy, terminal):
    """D_t -> D_{t+1} under the policy and the dynamics."""
    # BEGIN SOLUTION
    rho = distribution[:, None] * policy  # rho[s, a] = D(s) pi(a | s)
    rho[terminal] = 0.0  # terminal states take no action
    moved = np.einsum("sa,sat->t", rho, P)  # sum over s and a of rho P(. | s, a)
    return moved + np.where(terminal, distribution, 0.0)  # terminal mass stays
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
grading.check_forward_step(forward_step, cases="deterministic chain").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_forward_step(forward_step, cases="stochastic dynamics and policy").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_forward_step(forward_step, cases="mass arrives at the goal").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_forward_step(forward_step, cases="mass at the goal stays").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_forward_step(forward_step, cases="slippery grid with a goal").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_forward_step(forward_step, cases="symmetric random walk (one action)").assert_passed()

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
result = grading.check_forward_step(forward_step)
print(result.report())

# %% [markdown]
# ## Putting it together
#
# With your step, the whole forward pass is a loop over time. Once it passes, this cell
# runs it on the slippery classroom with the library's MaxEnt policy and shows where the
# probability mass is at a few times; every $D_t$ sums to 1.

# %%
if result.passed:
    from maxent_grid.plot import plot_small_multiples

    grid = mg.load_map("classroom", slip=0.2)
    horizon = 12
    cost = grid.cost({"water": 3.0, "step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon)
    P, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
    distributions = [np.array(grid.mdp.initial)]
    for t in range(horizon):
        distributions.append(forward_step(P, distributions[-1], sol.policy[t], terminal))
    library = mg.forward_visitation(grid.mdp, sol.policy).states
    print("each D_t sums to 1:", np.allclose(np.sum(distributions, axis=1), 1.0))
    print("equal to the library's forward_visitation:", np.allclose(distributions, library))
    figure = plot_small_multiples(
        grid, distributions[::3], [f"t = {t}" for t in range(0, horizon + 1, 3)], ncols=5
    )
else:
    print("Finish forward_step first.")
    figure = None
figure
