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
# name: ex5_learch_round
# export_cell: false
# check_all_cell: false
# generate: true
# ```

# %% [markdown]
# # Exercise 5: one round of MaxEnt-LEARCH
#
# LEARCH takes the MaxEnt gradient in a space of functions (chapter Sec. 7.3). One round of
# the pseudo-code:
#
# * (a) compute the MaxEnt policy of the current cost and its visits (lines 13-17; here the
#   exact expected visits instead of samples);
# * (b) make a data set: features of the states the *model* visits with target $+1$, of
#   the states the *teacher* visits with target $-1$ (lines 20-24), weighted by how often
#   they are visited;
# * (c) fit a regressor $h_t$ to it (line 25);
# * (d) update the cost, $s_{t+1} = s_t + \alpha_t h_t$ (line 27).

# %%
import numpy as np

import maxent_grid as mg
from maxent_grid import grading

# %% [markdown]
# ```otter
# # BEGIN QUESTION
# name: learch_round
# ```

# %% [markdown]
# ## Question 1: one round
#
# Write `learch_round(P, features, demonstrations, cost, horizon, terminal, step_size,
# regressor)` returning the new state cost, shape `(n_states,)`:
#
# * `features` are *state* features, shape `(n_states, n_features)`, and `cost` a state cost
#   of shape `(n_states,)`, paid by every action taken in a state (pass it as it is to
#   `mg.soft_value_iteration` / `mg.expected_visitation`, which accept a state cost).
# * (a) the model's expected visits per trajectory,
#   $\text{model}(s) = \sum_t \sum_a \rho_t(s, a)$, at temperature 1 with terminal cost 0
#   (no `must_reach_goal`: a model path need not reach the goal within the horizon),
#   started from the demonstrations' start distribution. `mg.expected_visitation(mdp, cost,
#   horizon=..., initial=...)` returns its `state_actions` summed over time.
# * (b) the teacher's visits per trajectory,
#   $\text{demo}(s) = \frac1N \sum_i \#\{t < L_i : s^i_t = s\}$ (states where an action is
#   taken, so not the last state of a path); the data set is every state's features twice,
#   once with target $+1$ and weight model(s), once with target $-1$ and weight demo(s).
# * (c) `regressor.fit(X, y, sample_weight=w)`, once, then (d)
#   `cost + step_size * regressor.predict(features)`.

# %% [markdown]
# ```otter
# # BEGIN SOLUTION
# ```


# %%
def learch_round(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    """One MaxEnt-LEARCH round on a state cost: returns the updated cost."""
    # BEGIN SOLUTION
    n_states = P.shape[0]
    start = np.zeros(n_states)
    for xi in demonstrations:
        start[xi.states[0]] += 1.0 / len(demonstrations)
    mdp = mg.TabularMDP.from_dense(P, initial=start, terminal=terminal)
    model = mg.expected_visitation(mdp, cost, horizon=horizon).state_actions.sum(axis=1)
    demo = np.zeros(n_states)
    for xi in demonstrations:
        np.add.at(demo, xi.states[:-1], 1.0 / len(demonstrations))
    X = np.vstack([features, features])
    y = np.concatenate([np.ones(n_states), -np.ones(n_states)])
    w = np.concatenate([model, demo])
    regressor.fit(X, y, sample_weight=w)
    return cost + step_size * regressor.predict(features)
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
grading.check_learch_round(learch_round, cases="chain, linear least squares").assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_learch_round(
    learch_round, cases="grid with terrain, regression tree, constant cost"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_learch_round(
    learch_round, cases="grid with terrain, uneven cost, step size 1"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_learch_round(
    learch_round, cases="grid, linear least squares, step size 0.25"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_learch_round(
    learch_round, cases="grid with cell coordinates, regression tree of depth 1"
).assert_passed()

# %%
""" # BEGIN TEST CONFIG
points: 1
"""  # END TEST CONFIG
grading.check_learch_round(
    learch_round, cases="one possible path: teacher and model agree"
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
result = grading.check_learch_round(learch_round)
print(result.report())

# %% [markdown]
# ## Putting it together: your LEARCH against the library's
#
# Once your round passes, ten rounds of it from a constant cost, with the same regression
# tree and step sizes $\alpha_t = 1/\sqrt{t+1}$, give the cost `fit_maxent_learch` learns.

# %%
if result.passed:
    from maxent_grid.irl import RegressionTree

    grid = mg.GridWorld.from_text(
        """
        S...ggg..
        .ww.rrrr.
        .ww.r..r.
        ....r..rG
        """,
        terrain_names={"w": "water", "g": "grass", "r": "road"},
    )
    features = grid.features[:, 0, :-1]  # one-hot terrain of each state
    horizon, goal = 14, np.where(grid.mdp.terminal, 0.0, np.inf)
    true_cost = features @ np.array([1.0, 2.0, 0.3, 6.0])  # free, grass, road, water
    teacher = mg.soft_value_iteration(
        grid.mdp, true_cost, horizon=horizon, temperature=0.5, terminal_cost=goal
    )
    demos = mg.sample_trajectories(grid.mdp, teacher, 6, rng=0)
    P, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
    cost = np.ones(grid.n_states)
    for t in range(10):
        cost = learch_round(
            P,
            features,
            demos,
            cost,
            horizon,
            terminal,
            1 / np.sqrt(t + 1),
            RegressionTree(max_depth=2),
        )
    fit = mg.fit_maxent_learch(
        grid.mdp,
        features,
        demos,
        horizon=horizon,
        regressor=RegressionTree(max_depth=2),
        n_rounds=10,
        tol=0.0,
    )
    print("same cost as fit_maxent_learch:", np.allclose(cost, fit.cost))
    for name, row in zip(grid.terrain_names, np.eye(len(grid.terrain_names)), strict=True):
        print(f"learned cost of {name:>5}: {fit.cost_function(row[None])[0]:.2f}")
else:
    print("Finish learch_round first.")
