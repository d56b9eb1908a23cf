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
# # 7. Anomalies, gradient diagnostics and forecasting
#
# A fitted MaxEnt model is a probability distribution over paths, so it can say which
# demonstrations it explains poorly (Sec. 7.4):
#
# $$\log p(\xi) = -\mathrm{cost}(\xi)/\tau - \log \sum_{\xi'} e^{-\mathrm{cost}(\xi')/\tau}
# \quad\approx\quad -\big(\mathrm{cost}(\xi) - \min_{\xi'} \mathrm{cost}(\xi')\big)/\tau ,$$
#
# the exact score and the chapter's "rough and ready" approximation that needs only an
# optimal planner. We also read the gradient $\phi(\xi_{demo}) - \phi(\xi_{sample})$ feature
# by feature to see what a model fails to explain, and we forecast where a partial path is
# heading.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.plot import plot_map
from maxent_grid.plot_anomaly import (
    plot_anomaly_scores,
    plot_forecast,
    plot_gradient_diagnostics,
    plot_step_surprise,
)

# %% [markdown]
# ## Normal behaviour and three kinds of odd path
#
# Normal demonstrations come from the MaxEnt model of a known cost on the campus map
# (grass costs a little, water a lot) at temperature 1. We add three kinds of odd path,
# five of each, all of which reach the goal within the horizon like the normal ones: a
# detour (ten random steps, then the cheapest way to the goal), a wade (planned by
# someone who *likes* water), and a path that doubles back on itself four times.

# %%
grid, demos = mg.load_example_demonstrations("campus-commute")
meta = demos.metadata
horizon, tau = meta["horizon"], meta["temperature"]
terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
weights = {k: v for k, v in meta["true_weights"].items()}
cost = grid.cost(weights)
normal = list(demos)[:60]
start = int(np.flatnonzero(grid.mdp.initial)[0])
rng = np.random.default_rng(0)


def cheapest(cost_of, origin, steps):
    """One cheapest path from ``origin`` to the goal in at most ``steps`` moves."""
    plan = mg.soft_value_iteration(
        grid.mdp, cost_of, horizon=steps, temperature=0.0, terminal_cost=terminal_cost
    )
    return mg.sample_trajectories(
        grid.mdp, plan, 1, rng=rng, initial=np.eye(grid.n_states)[origin]
    )[0]


def detour(n_random=10):
    """Random steps, then the cheapest way to the goal in the time that is left."""
    uniform = np.full((grid.n_states, grid.n_actions), 1.0 / grid.n_actions)
    walk = mg.sample_trajectories(grid.mdp, uniform, 1, rng=rng, horizon=n_random)[0]
    rest = cheapest(cost, int(walk.states[-1]), horizon - len(walk))
    return mg.Trajectory(np.r_[walk.states, rest.states[1:]], np.r_[walk.actions, rest.actions])


def doubled_back(xi, repeats=4):
    """Insert back-and-forth steps at the middle of a path."""
    mid = len(xi) // 2
    s, a = xi.states[mid], xi.actions[mid]
    nxt = xi.states[mid + 1]
    back = [b for b in range(grid.n_actions) if grid.mdp.successors[nxt, b, 0] == s][0]
    states = list(xi.states[: mid + 1]) + [nxt, s] * repeats + list(xi.states[mid + 1 :])
    actions = list(xi.actions[:mid]) + [a, back] * repeats + list(xi.actions[mid:])
    return mg.Trajectory(states, actions)


# paths of the model with 8 steps to spare, so that doubling back still ends in time
model_short = mg.soft_value_iteration(
    grid.mdp, cost, horizon=horizon - 8, temperature=tau, terminal_cost=terminal_cost
)
kinds = {
    "detour": [detour() for _ in range(5)],
    "wade": [
        cheapest(grid.cost({**weights, "terrain:water": -1.0}), start, horizon) for _ in range(5)
    ],
    "doubled back": [
        doubled_back(xi) for xi in mg.sample_trajectories(grid.mdp, model_short, 5, rng=rng)
    ],
}
anomalies = [xi for paths in kinds.values() for xi in paths]
everything = normal + anomalies
is_anomaly = np.r_[np.zeros(len(normal), bool), np.ones(len(anomalies), bool)]

# %% [markdown]
# ## Exact and approximate scores
#
# Higher is more normal (scikit-learn's convention). The per-step versions divide by the
# path length so that short and long paths compare fairly. We ask, kind by kind, how well
# each score separates the odd paths from the normal ones (ROC AUC: 1 separates them
# perfectly, 0.5 is a coin toss).

# %%
scores = mg.score_demonstrations(
    grid.mdp, cost, everything, horizon=horizon, temperature=tau, terminal_cost=terminal_cost
)
kind_of = np.r_[np.full(len(normal), "normal"), np.repeat(list(kinds), 5)]
for kind in kinds:
    pick = (kind_of == "normal") | (kind_of == kind)
    aucs = [
        mg.anomaly_roc_auc(values[pick], is_anomaly[pick])
        for values in (scores.log_likelihood_per_step, scores.min_cost_score_per_step)
    ]
    print(f"{kind:13s} ROC AUC: exact {aucs[0]:.2f}, min-cost {aucs[1]:.2f}")
gap = scores.approximation_error
print(f"the approximation errs towards 'normal' by {gap.min():.2f} .. {gap.max():.2f} nats")

fig = Figure(figsize=(10, 3.5), layout="constrained")
ax = fig.add_subplot(1, 1, 1)
plot_anomaly_scores(
    scores.log_likelihood_per_step, ax, is_anomaly=is_anomaly, label="log-likelihood per step"
)
ax.set_title(
    f"{len(everything)} paths ranked by score, most anomalous first "
    f"({len(anomalies)} anomalies: detours, wades, double-backs)"
)
fig

# %% [markdown]
# Only the wades stand out. At temperature 1 the model itself meanders, so a few steps
# back and forth cost about what its own wandering costs (an AUC near 0.5), and ten random
# steps followed by the cheapest way to the goal score even *better* per step than a
# typical normal path (an AUC near 0): under this model they are normal behaviour, and no
# score can call them anomalous. A wade pays for water at every step, which the model
# almost never does. An anomaly detector built on a MaxEnt model flags what is
# *expensive* under the learned cost, not what looks odd to us; at a lower temperature
# the model wanders less, and its idea of normal is stricter.
#
# The approximation error is the same 40 nats for every path: all of them start in the
# same cell, and for complete paths it is $\log Z(s_0) + \min \mathrm{cost}/\tau$.
#
# The min-cost score is an *upper bound* of the exact one for deterministic dynamics: it
# ignores that many near-optimal paths share the probability mass, by exactly
# $\log Z(s_0) + \min \mathrm{cost}/\tau \ge 0$. From a single start state the two *total*
# scores rank complete paths the same way, since they differ by that one constant. Their
# per-step versions need not: the constant is divided by each path's own length, which is
# why the exact and min-cost AUCs above differ for the paths that double back.
#
# ## Where a path surprises the model
#
# The per-step surprise $-\log \pi_t(a_t \mid s_t)$ localises the anomaly along the path.

# %%
worst = int(np.argmin(scores.log_likelihood_per_step))
surprise = mg.step_surprise(
    grid.mdp, cost, everything[worst], horizon=horizon, temperature=tau, terminal_cost=terminal_cost
)
fig = Figure(figsize=(9, 5.5), layout="constrained")
ax = plot_map(grid, fig.add_subplot(1, 1, 1), legend=False)  # the terrain under the path
ax = plot_step_surprise(grid, everything[worst], surprise, ax)
ax.set_title(f"per-step surprise of the least likely path ({kind_of[worst]})")
fig

# %% [markdown]
# ## Gradient diagnostics: what does a model fail to explain?
#
# For a well fitted model $\phi(\xi_{demo}) - \phi(\xi_{sample})$ averages to zero feature
# by feature (Sec. 7.4, "Gradients estimates"). On the classroom map the teacher avoids the
# pond; we fit a model that cannot see water and ask which feature's gap is significant.
# The features here are the terrain indicators alone: with a constant step length on a
# 4-connected grid, `free + water == step_length`, and a model "without water" could
# still express it.

# %%
room, room_demos = mg.load_example_demonstrations("classroom-water")
room_meta = room_demos.metadata
room_goal = np.where(room.mdp.terminal, 0.0, np.inf)
terrain = room.features[..., :2]  # terrain:free, terrain:water
fit = mg.fit_maxent_linear(
    room.mdp,
    terrain[..., :1],
    list(room_demos),
    horizon=room_meta["horizon"],
    terminal_cost=room_goal,
)
diagnostics = mg.gradient_diagnostics(
    room.mdp,
    fit.cost,
    terrain,
    list(room_demos),
    horizon=room_meta["horizon"],
    terminal_cost=room_goal,
    feature_names=room.feature_names[:2],
)
print(diagnostics.table())
fig = Figure(figsize=(7, 3.0), layout="constrained")
ax = plot_gradient_diagnostics(diagnostics, fig.add_subplot(1, 1, 1))
ax.set_title("moment gap by feature, model blind to water")
fig

# %% [markdown]
# The water gap is large and negative: the blind model wades through the pond far more
# often than the teacher did, so the missing feature is the one flagged.

# %% [markdown]
# ## Forecasting a destination
#
# Given the first steps of a path, Bayes' rule over candidate goals (in the manner of
# Ziebart et al.) gives a posterior; the mixture of each goal's model predicts where the
# agent will be next.

# %%
goals = [grid.state_of(17, 30), grid.state_of(1, 30), grid.state_of(17, 1)]
open_grid = mg.GridWorld.from_cells(
    np.where(grid.cells == "G", ".", grid.cells),
    terrain_names=dict(zip(grid.terrain_chars, grid.terrain_names, strict=True)),
)
open_cost = open_grid.cost(weights)
journey = normal[0]
fig = Figure(figsize=(12, 3.6), layout="constrained")
for k, fraction in enumerate((0.15, 0.4, 0.7)):
    steps = max(1, int(fraction * len(journey)))
    prefix = mg.Trajectory(journey.states[: steps + 1], journey.actions[:steps])
    forecast = mg.forecast_visitation(
        open_grid.mdp, open_cost, prefix, goals, horizon=horizon, temperature=tau
    )
    ax = fig.add_subplot(1, 3, k + 1)
    plot_forecast(open_grid, forecast, ax, prefix=prefix, log=True)
    ax.set_title(
        f"{steps} steps seen: P(true goal) = {forecast.posterior[0]:.2f}", fontsize="small"
    )
fig

# %% [markdown]
# As the prefix grows, the posterior concentrates on the goal the agent is really heading
# for, and the predicted future visits narrow to the corridor towards it.
