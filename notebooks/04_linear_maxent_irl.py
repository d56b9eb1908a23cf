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
# # 4. Linear MaxEnt IRL: recovering a cost from demonstrations
#
# The maximum entropy distribution that matches the demonstrations' moments
# (Eqs. 7.2.4-7.2.6) has the form $p(\xi) \propto \exp(-\lambda^\top\phi(\xi)/\tau)$
# (Eq. 7.2.7); what is left is to find $\lambda$. Eliminating $p$ gives a convex dual, the
# average negative log-likelihood of the demonstrations,
#
# $$L(\lambda) = \frac1N \sum_i \Big[\frac{\lambda^\top\phi(\xi_i)}{\tau}
#   + \log Z_\lambda(s_0^i)\Big],
# \qquad
# \nabla L = \frac1\tau\Big(\frac1N\sum_i \phi(\xi_i)
#   - E_\lambda\big[\textstyle\sum_t \phi(s_t,a_t)\big]\Big),$$
#
# whose gradient is exactly the moment gap (Sec. 7.2, "Markov structure"; Eq. 7.2.8
# averaged). At the optimum the moments match. Here we recover the cost behind a set of
# demonstrations whose true cost we know.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.irl import empirical_visits
from maxent_grid.plot import (
    new_axes,
    plot_cost,
    plot_learning_curve,
    plot_map,
    plot_trajectories,
    plot_visitation_difference,
)

# %% [markdown]
# ## The demonstrations
#
# `classroom-water` holds 200 paths sampled from the MaxEnt model of a known cost (water
# costs 3 per step, every step 1, $\tau = 1$, 12 steps, and the path must end at the goal).
# We learn from 150 and keep 50 to test on.

# %%
grid, demos = mg.load_example_demonstrations("classroom-water")
meta = demos.metadata
horizon, tau = meta["horizon"], meta["temperature"]
terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)  # goal_enforced
true_weights = np.array([meta["true_weights"].get(name, 0.0) for name in grid.feature_names])
train, test = list(demos)[:150], list(demos)[150:]
print("features:", grid.feature_names, " true weights:", true_weights)

ax = plot_trajectories(grid, train[:60], ax=plot_map(grid, legend=False))
ax.set_title("60 of the training demonstrations")
ax.figure

# %% [markdown]
# ## The objective and its gradient ("Check it!")
#
# `maxent_loss_and_gradient` returns $L$ and $\nabla L$. Footnote 13 of the chapter invites
# us to check that the gradient of the likelihood is the moment gap; central finite
# differences agree with it to many digits.


# %%
def loss(weights):
    return mg.maxent_loss_and_gradient(
        grid.mdp, grid.features, train, weights, horizon=horizon, terminal_cost=terminal_cost
    )


theta = np.array([0.5, 1.0, 0.7])
value, gradient = loss(theta)
eps = 1e-5
numeric = np.array(
    [(loss(theta + eps * e)[0] - loss(theta - eps * e)[0]) / (2 * eps) for e in np.eye(3)]
)
print("analytic gradient:", gradient)
print("finite difference:", numeric)

# %% [markdown]
# ## Fitting
#
# `fit_maxent_linear` minimises $L$ with L-BFGS; the history records the loss and the
# largest moment gap $\max_k |E_{\text{demo}}[\phi_k] - E_\lambda[\phi_k]|$, the IPM of
# Eq. 7.2.3 over the features, which goes to 0.

# %%
fit = mg.fit_maxent_linear(
    grid.mdp, grid.features, train, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
)
print(
    "converged:",
    fit.converged,
    "in",
    fit.n_iterations,
    "iterations;  weights",
    np.round(fit.weights, 3),
)
history = fit.history
ax = plot_learning_curve(
    {
        "loss - final loss": history.loss - history.loss[-1] + 1e-12,
        "max |moment gap|": history.gap_max,
    },
    xlabel="objective evaluation",
    ylabel="loss gap and moment gap (log scale)",
    log=True,
)
ax.set_title("L-BFGS on the MaxEnt loss")
ax.figure

# %% [markdown]
# ## Which cost did we learn?
#
# Weights are not identifiable: every step is either on floor or in water, and every step
# has length 1, so adding $c$ to both terrain weights and subtracting it from the step
# weight changes no path's cost. What *is* determined is the price of a step of each kind,
# and the price of water relative to floor:


# %%
def step_prices(weights):
    free, water, step = weights
    return {"floor step": free + step, "water step": water + step, "water - floor": water - free}


for label, weights in (("true", true_weights), ("learned", fit.weights)):
    prices = step_prices(weights)
    print(f"{label:>8}: " + ", ".join(f"{k} {v:5.2f}" for k, v in prices.items()))

fig = Figure(figsize=(9.0, 4.0), layout="compressed")
axes = fig.subplots(1, 2)
plot_cost(grid, grid.cost(true_weights), ax=axes[0])
axes[0].set_title("true cost")
plot_cost(grid, fit.cost, ax=axes[1])
axes[1].set_title("learned cost")
fig

# %% [markdown]
# ## Does the model behave like the teacher?
#
# The real test is on held-out paths: their visit map against the model's, and their
# average negative log-likelihood (lower is better). A zero cost (a random walk that must
# reach the goal) is the baseline; the true cost is the best achievable.

# %%
test_visits = empirical_visits(grid.n_states, test)
print("held-out NLL is the average of -log p(xi) over the 50 test paths")
candidates = {"zero cost": np.zeros(3), "learned": fit.weights, "true": true_weights}


def held_out_nll(weights, paths):
    sol = mg.soft_value_iteration(
        grid.mdp,
        grid.features @ weights,
        horizon=horizon,
        temperature=tau,
        terminal_cost=terminal_cost,
    )
    return -np.mean(mg.trajectory_log_likelihood(grid.mdp, sol, paths))


fig = Figure(figsize=(13.0, 4.0), layout="compressed")
axes = fig.subplots(1, 3)
for ax, (label, weights) in zip(axes, candidates.items(), strict=True):
    model_visits = mg.expected_visitation(
        grid.mdp, grid.features @ weights, horizon=horizon, terminal_cost=terminal_cost
    ).states
    plot_visitation_difference(grid, test_visits, model_visits, ax=ax, limit=0.8)
    ax.set_title(f"held-out - {label}: NLL {held_out_nll(weights, test):.3f}")
fig

# %% [markdown]
# ## How much data?
#
# The larger `campus` map (grass, roads, ponds; 60 steps) shows the rate. We fit on random
# subsets of $N$ of its 100 example demonstrations and score each fit by its *expected*
# held-out NLL under the true model, the average of $-\log p_\theta(\xi)$ over infinitely
# many fresh paths. It is exact and cheap, with no sampling noise: for deterministic
# dynamics $E_{\text{true}}[-\log p_\theta(\xi)] = \theta \cdot E_{\text{true}}[\sum_t
# \phi] + E_{s_0}[\log Z_\theta(s_0)]$, one forward pass under the true cost and one
# softmin pass per fit. The *excess* held-out NLL over the true cost (the KL divergence
# from the true path distribution to the learned one) falls roughly like
# $1/N$, the classical rate of maximum likelihood (each of the $d$ weights contributes
# about $1/(2N)$). Weights that the data barely constrain (water, rarely entered) stay
# uncertain, but they also matter little for predicting behaviour.

# %%
campus, campus_demos = mg.load_example_demonstrations("campus-commute")
campus_meta = campus_demos.metadata
campus_horizon = campus_meta["horizon"]
campus_goal = np.where(campus.mdp.terminal, 0.0, np.inf)
campus_true = np.array([campus_meta["true_weights"].get(n, 0.0) for n in campus.feature_names])


def campus_solution(weights):
    return mg.soft_value_iteration(
        campus.mdp, campus.features @ weights, horizon=campus_horizon, terminal_cost=campus_goal
    )


# E_true[sum_t phi(s_t, a_t)]: the feature counts of the true model, exactly
true_visits = mg.expected_visitation(
    campus.mdp, campus.features @ campus_true, horizon=campus_horizon, terminal_cost=campus_goal
)
true_counts = mg.expected_feature_counts(campus.features, true_visits)


def campus_nll(weights):
    """Expected NLL of a fresh path of the true model under ``weights`` (temperature 1)."""
    log_z = campus_solution(weights).log_partition
    return float(true_counts @ weights + campus.mdp.initial @ log_z)


best = campus_nll(campus_true)
rng = np.random.default_rng(0)
sizes = [2, 5, 10, 25, 100]
excess = []
for n in sizes:
    subsets = [rng.choice(len(campus_demos), n, replace=False) for _ in range(3 if n < 100 else 1)]
    scores = []
    for subset in subsets:
        subset_fit = mg.fit_maxent_linear(
            campus.mdp,
            campus.features,
            [campus_demos[int(i)] for i in subset],
            horizon=campus_horizon,
            terminal_cost=campus_goal,
            l2=0.05,
        )
        scores.append(campus_nll(subset_fit.weights) - best)
    excess.append(np.mean(scores))
    print(f"N = {n:3d}: excess held-out NLL {excess[-1]:.3f}")

ax = new_axes(figsize=(6.0, 3.6))
ax.loglog(sizes, excess, "o-", label="learned from N demonstrations")
ax.loglog(sizes, excess[0] * sizes[0] / np.array(sizes), "--", label=r"$\propto 1/N$")
ax.set_xlabel("N")
ax.set_ylabel("held-out NLL - NLL of the true cost")
ax.legend(frameon=False)
ax.figure

# %% [markdown]
# **Next:** notebook 5 replaces the linear cost by boosted regression trees: the same
# gradient, taken in a space of functions (MaxEnt-LEARCH).
