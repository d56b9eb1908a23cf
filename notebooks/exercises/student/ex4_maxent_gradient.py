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
# # Exercise 4: the MaxEnt gradient
#
# "A quick computation of the derivatives with respect to $\lambda$ after eliminating $p$
# gives us $\sum_t E_p[\phi(x_t, u_t)] - E_q[\phi(x_t, u_t)]$" (chapter Sec. 7.2). For the
# loss we *minimise*, the average negative log-likelihood of the demonstrations
#
# $$L(\theta) = \frac1N \sum_i \big[\mathrm{cost}_\theta(\xi_i) + \log Z_\theta(s_0^i)\big],
#   \qquad \mathrm{cost}_\theta(s, a) = \theta^\top \phi(s, a),$$
#
# the gradient is the moment gap, empirical minus expected:
#
# $$\nabla L(\theta) = \frac1N\sum_i \sum_t \phi(s^i_t, a^i_t)
#   - E_\theta\Big[\sum_t \phi(s_t, a_t)\Big].$$

# %%
import numpy as np

import maxent_grid as mg
from maxent_grid import grading

# %% [markdown]
# ## Question 1: the gradient
#
# Write `maxent_gradient(P, features, demonstrations, weights, horizon, terminal)`
# returning $\nabla L(\theta)$, shape `(n_features,)`, at temperature 1:
#
# * `P` shape `(n_states, n_actions, n_states)`; `features` shape
#   `(n_states, n_actions, n_features)`; `weights` ($\theta$) shape `(n_features,)`;
#   `horizon` the number of actions; `terminal` a boolean mask; terminal cost 0 (no
#   `must_reach_goal` here: a model path need not reach the goal within the horizon).
# * `demonstrations` is a list of `maxent_grid.Trajectory`: `xi.states` has one more entry
#   than `xi.actions`, and a path that reaches a terminal state ends there early.
# * The model's expectation starts from the demonstrations' own start states (their
#   empirical distribution) and counts the features of the actions the model takes
#   ($\sum_t \sum_{s,a} \rho_t(s, a) \phi(s, a)$).
#
# You may use `mg.soft_value_iteration` and `mg.forward_visitation` for the two passes
# (they take a `TabularMDP`: `mg.TabularMDP.from_dense(P, initial, terminal)`), or your own
# functions from exercises 2 and 3.


# %%
def maxent_gradient(P, features, demonstrations, weights, horizon, terminal):
    """Empirical minus expected feature counts: the gradient of the MaxEnt loss."""
    # YOUR CODE HERE
    raise NotImplementedError()


# %%
# the check runs once, here; the cell below reuses `result` (after you change your
# function, run this cell again)
result = grading.check_maxent_gradient(maxent_gradient)
print(result.report())

# %% [markdown]
# ## Putting it together: learning by gradient descent
#
# With the gradient, learning is a loop. Once yours passes, this cell fits the classroom
# demonstrations by plain gradient descent and compares the result with
# `fit_maxent_linear`: the moment gap shrinks toward 0 and the weights agree up to the
# directions the data cannot see (the features are collinear).

# %%
if result.passed:
    grid, example = mg.load_example_demonstrations("classroom-water")
    horizon, demos = example.metadata["horizon"], list(example)[:50]
    P, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
    theta = np.zeros(len(grid.feature_names))
    for _ in range(300):
        gradient = maxent_gradient(P, grid.features, demos, theta, horizon, terminal)
        theta -= 0.1 * gradient
    print(f"max |moment gap| after 300 steps: {np.abs(gradient).max():.4f}")
    fit = mg.fit_maxent_linear(grid.mdp, grid.features, demos, horizon=horizon)
    for label, w in (("yours", theta), ("fit_maxent_linear", fit.weights)):
        print(f"{label:>17}: floor step {w[0] + w[2]:.3f}, water step {w[1] + w[2]:.3f}")
else:
    print("Finish maxent_gradient first.")
