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
# name: ex2_softmin_backup
# export_cell: false
# check_all_cell: false
# generate: true
# ```

# %% [markdown]
# # Exercise 2: the softmin backup
#
# The backward pass of MaxEnt inverse optimal control is "classical value iteration with the
# min replaced by $\log\sum\exp$, aka *softmin*" (chapter Sec. 7.2, "Markov structure").
# You will write its two pieces with numpy: the soft minimum over actions, then one full
# Bellman backup with terminal states. Each check runs your function on a battery of small
# cases, compares it with `maxent_grid`, and tells you which case failed and why.

# %%
import numpy as np

from maxent_grid import grading

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: softmin_backup
# ```

# %% [markdown]
# ## Question 1: the soft minimum and its policy
#
# Write `softmin_backup(q_values, temperature)` returning `(values, policy)` for an array
# `q_values` of shape `(n_states, n_actions)`:
#
# $$V(s) = -\tau \log \sum_a e^{-Q(s,a)/\tau}, \qquad \pi(a \mid s) = e^{(V(s) - Q(s,a))/\tau}.$$
#
# * `values` has shape `(n_states,)`, `policy` shape `(n_states, n_actions)`.
# * `+inf` in `q_values` means a forbidden action: it gets probability 0. A row where every
#   action is forbidden has value `+inf` and an all-zero policy row (not NaN).
# * `temperature == 0` is the hard-min limit: $V = \min_a Q$, and the policy splits evenly
#   among the minimising actions.
# * Costs of $10^6$ at $\tau = 10^{-3}$ must work: subtract the row minimum before
#   exponentiating.

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```


# %%
def softmin_backup(q_values, temperature):
    """Soft minimum over the last axis and the Boltzmann policy it induces."""
    # BEGIN SOLUTION
    q = np.asarray(q_values, dtype=float)
    row_min = q.min(axis=1)
    allowed = np.isfinite(row_min)  # rows with at least one allowed action
    if temperature == 0:
        best = (q == row_min[:, None]) & allowed[:, None]
        counts = np.maximum(best.sum(axis=1, keepdims=True), 1)
        return row_min, best / counts
    shift = np.where(allowed, row_min, 0.0)
    weights = np.exp(-(q - shift[:, None]) / temperature)
    total = weights.sum(axis=1)
    with np.errstate(divide="ignore"):
        values = shift - temperature * np.log(total)  # log(0) = -inf -> value +inf
    policy = weights / np.where(total > 0, total, 1.0)[:, None]
    return values, policy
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
grading.check_softmin_backup(softmin_backup, cases="two actions, temperature 1").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_softmin_backup(softmin_backup, cases="three actions, temperature 0.5").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_softmin_backup(softmin_backup, cases="ties at temperature 0").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_softmin_backup(softmin_backup, cases="forbidden actions (+inf)").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_softmin_backup(softmin_backup, cases="low temperature, large costs").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_softmin_backup(softmin_backup, cases="high temperature").assert_passed()

# %% [markdown]
# ```otter
# # END TESTS
# ```

# %% [markdown]
# ```otter
# # END QUESTION
# ```

# %% [markdown]
# Check your work: the report lists every case, what was expected and what came back, and
# the most likely mistake.

# %%
print(grading.check_softmin_backup(softmin_backup).report())

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: soft_backup
# ```

# %% [markdown]
# ## Question 2: one soft Bellman backup
#
# Write `soft_backup(P, cost, next_values, temperature, terminal)` returning
# `(values, q_values, policy)`, one step of the backward recursion:
#
# $$Q_t(s,a) = c(s,a) + \sum_{s'} P(s' \mid s,a)\, V_{t+1}(s'), \qquad
#   V_t = \mathrm{softmin}_\tau\, Q_t, \qquad \pi_t = e^{(V_t - Q_t)/\tau}.$$
#
# * `P` has shape `(n_states, n_actions, n_states)` with `P[s, a, s2]` $= P(s_2 \mid s, a)$;
#   `cost` shape `(n_states, n_actions)`; `next_values` ($V_{t+1}$) and the boolean mask
#   `terminal` shape `(n_states,)`.
# * A `next_values` entry may be `+inf` (a forbidden state). A successor with probability 0
#   must not contribute: in numpy `0 * inf` is NaN.
# * A terminal state takes no action: its value stays `next_values[g]`, its policy row is
#   all zeros (its `q_values` row is not checked; the library puts `+inf` there).
#
# Use your `softmin_backup` from Question 1.

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```


# %%
def soft_backup(P, cost, next_values, temperature, terminal):
    """One soft Bellman backup V_{t+1} -> (V_t, Q_t, pi_t)."""
    # BEGIN SOLUTION
    with np.errstate(invalid="ignore"):  # 0 * inf, discarded by the where
        expected_next = np.where(P > 0, P * next_values[None, None, :], 0.0).sum(axis=-1)
    q_values = cost + expected_next
    values, policy = softmin_backup(q_values, temperature)
    values[terminal] = next_values[terminal]
    policy[terminal] = 0.0
    q_values[terminal] = np.inf
    return values, q_values, policy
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
grading.check_soft_backup(soft_backup, cases="deterministic chain, temperature 1").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_soft_backup(soft_backup, cases="stochastic dynamics, temperature 0.7").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_soft_backup(soft_backup, cases="terminal state (goal)").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_soft_backup(soft_backup, cases="forbidden end state (+inf value)").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_soft_backup(
    soft_backup, cases="temperature 0 (hard min), grid with a goal"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_soft_backup(soft_backup, cases="low temperature, grid with a goal").assert_passed()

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
result = grading.check_soft_backup(soft_backup)
print(result.report())

# %% [markdown]
# ## Putting it together
#
# Repeating your backup `horizon` times from $V_H = 0$ is softmin value iteration. Once your
# backup passes, this cell runs it on the classroom map and compares the soft values with
# `maxent_grid.soft_value_iteration`.

# %%
import maxent_grid as mg

if result.passed:
    grid = mg.load_map("classroom")
    P, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
    cost = grid.cost({"water": 3.0, "step_length": 1.0})
    values = np.zeros(grid.n_states)
    for _ in range(10):
        values, _, policy = soft_backup(P, cost, values, 1.0, terminal)
    library = mg.soft_value_iteration(grid.mdp, cost, horizon=10).values[0]
    print("your V_0 equals the library's:", np.allclose(values, library))
else:
    print("Finish soft_backup first.")
