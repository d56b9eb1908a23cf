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
# # 5. MaxEnt-LEARCH: boosting a cost function, step by step
#
# A linear cost can only weigh the features it is given. LEARCH takes the same gradient in
# a space of *functions*: the gradient of the MaxEnt loss with respect to the cost of each
# state is the visitation gap, so every round fits a regressor to it and adds the regressor
# to the cost (chapter Sec. 7.3, "LEARCH generalized"). Each iteration:
#
# * **(a)** compute the MaxEnt policy of the current cost and sample it;
# * **(b)** find where the plan and the teacher disagree, and make a data set: features of
#   the states the model visits with target $+1$, of the teacher's states with target $-1$;
# * **(c)** fit a regressor $h_t$ (here a depth-2 regression tree) to that data set;
# * **(d)** update the cost, $s_{t+1} = s_t + \alpha_t h_t$.
#
# This notebook runs the chapter's cartoon: a teacher's path from a start to a goal across
# terrain, and a cost learned from it round by round.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.irl import BoostedCost, RegressionTree, empirical_visits
from maxent_grid.plot import (
    plot_cost,
    plot_learning_curve,
    plot_map,
    plot_trajectories,
    plot_visitation_difference,
)

# %% [markdown]
# ## The cartoon
#
# Floor, grass, a road and ponds. The teacher prefers the road, avoids grass and keeps out
# of the water; we only see five of its paths.

# %%
grid = mg.GridWorld.from_text(
    """
    ##############
    #S...gggg....#
    #.ww.gggg.ww.#
    #.ww.rrrrrww.#
    #....r...r...#
    #gggrr.wwr...#
    #ggg...wwrrrG#
    ##############
    """,
    terrain_names={"w": "water", "g": "grass", "r": "road"},
)
features = grid.features[:, 0, :-1]  # one-hot terrain of each state: a *state* cost
terrain = grid.terrain_names
true_price = {"free": 1.0, "grass": 2.0, "road": 0.3, "water": 8.0}
true_cost = features @ np.array([true_price[name] for name in terrain])
horizon = 24
must_reach_goal = np.where(grid.mdp.terminal, 0.0, np.inf)
teacher = mg.soft_value_iteration(
    grid.mdp, true_cost, horizon=horizon, temperature=0.3, terminal_cost=must_reach_goal
)
demos = mg.sample_trajectories(grid.mdp, teacher, 5, rng=3)
print("terrain classes:", terrain, "| demonstration lengths:", [len(xi) for xi in demos])

ax = plot_trajectories(grid, demos, ax=plot_map(grid), linewidth=2.5)
ax.set_title("the teacher's paths")
ax.figure

# %% [markdown]
# ## Learning
#
# `fit_maxent_learch` runs the loop with the exact expected visitation in step (a) (pass
# `samples=` for the chapter's sampler), a constant initial cost $s_0 = 1$, and step sizes
# $\alpha_t = 1/\sqrt{t+1}$: small, shrinking steps, because cost and policy play a game
# (Sec. 7.2, "Solving the game"). The result keeps every round's tree, so we can replay
# the rounds.

# %%
fit = mg.fit_maxent_learch(
    grid.mdp,
    features,
    demos,
    horizon=horizon,
    terminal_cost=must_reach_goal,
    regressor=RegressionTree(max_depth=2),
    n_rounds=40,
    base_cost=1.0,
)
booster = fit.cost_function


def cost_after(rounds):
    """The boosted cost s_t after `rounds` rounds, on every state."""
    partial = BoostedCost(
        booster.base,
        booster.predictors[:rounds],
        booster.step_sizes[:rounds],
        booster.update,
        booster.shrink[:rounds],
    )
    return partial(features)


demo_visits = empirical_visits(grid.n_states, demos)
print(
    "rounds:", fit.n_rounds, "| max moment gap, first and last round:", fit.history.gap_max[[0, -1]]
)

# %% [markdown]
# ## Three rounds, step by step
#
# Each row is one round. (a) 20 paths sampled from the MaxEnt policy of the current cost;
# (b) teacher minus model visits: red where the teacher goes and the model does not, blue
# the reverse; (c) the tree's prediction $h_t$ from that data (red, positive: raise the
# cost where the model goes and the teacher does not; blue: lower it);
# (d) the new cost $s_{t+1} = s_t + \alpha_t h_t$.

# %%
shown = 3
fig = Figure(figsize=(18.0, 3.4 * shown), layout="compressed")
axes = fig.subplots(shown, 4)
for t in range(shown):
    cost_t = cost_after(t)
    policy = mg.soft_value_iteration(
        grid.mdp, cost_t, horizon=horizon, terminal_cost=must_reach_goal
    )
    samples = mg.sample_trajectories(grid.mdp, policy, 20, rng=t)
    plot_trajectories(grid, samples, ax=plot_map(grid, ax=axes[t, 0], legend=False))
    axes[t, 0].set_title(f"round {t}: (a) samples of the current model")
    model_visits = mg.expected_visitation(
        grid.mdp, cost_t, horizon=horizon, terminal_cost=must_reach_goal
    ).states
    plot_visitation_difference(grid, demo_visits, model_visits, ax=axes[t, 1], limit=1.5)
    axes[t, 1].set_title("(b) teacher - model visits")
    h_t = booster.predictors[t].predict(features)
    # a signed map on a diverging scale centred at 0 (red: raise the cost, blue: lower it)
    plot_visitation_difference(grid, h_t, np.zeros_like(h_t), ax=axes[t, 2], label=r"$h_t$")
    axes[t, 2].set_title(r"(c) regression tree $h_t$")
    plot_cost(grid, cost_after(t + 1), ax=axes[t, 3], label=r"$s_{t+1}$")
    axes[t, 3].set_title(rf"(d) new cost, $\alpha_{t}$ = {booster.step_sizes[t]:.2f}")
fig

# %% [markdown]
# ## After 40 rounds
#
# The visitation gap, the moment gap of Eq. 7.2.1 on state indicators, keeps shrinking,
# and so does the loss: after 40 rounds it still falls by about 0.01 a round (printed
# below the curve), so this fit has not converged; with a decaying step LEARCH gets there
# slowly, and more rounds would lower both.
# The learned price of each terrain is on the learner's scale: the teacher ran at
# $\tau = 0.3$ and the learner at $\tau = 1$, so a learner that could pin every price
# down would find about true cost / 0.3. These demonstrations cannot: they never step on
# grass or water (their visits there are 0), so the data say only that both are dear
# enough to avoid, and any higher price explains them as well. The boosted trees stop at
# one such price for both. What the data do fix is the ranking road < floor < grass, water.

# %%
ax = plot_learning_curve(
    {"MaxEnt loss": fit.history.loss, "max |gap|": fit.history.gap_max},
    xlabel="round",
    ylabel="loss and moment gap (log scale)",
    log=True,
)
ax.set_title("MaxEnt-LEARCH, 40 rounds")
drop = fit.history.loss[-2] - fit.history.loss[-1]
print(f"loss after 40 rounds {fit.history.loss[-1]:.3f}, still falling by {drop:.4f} a round")
ax.figure

# %%
learned = booster(np.eye(len(terrain)))
for name, value in zip(terrain, learned, strict=True):
    print(f"{name:>6}: learned {value:6.2f}   true / 0.3 = {true_price[name] / 0.3:6.2f}")

fig = Figure(figsize=(12.0, 3.6), layout="compressed")
axes = fig.subplots(1, 3)
plot_cost(grid, true_cost, ax=axes[0])
axes[0].set_title("true cost")
plot_cost(grid, fit.cost, ax=axes[1])
axes[1].set_title("learned cost (40 rounds)")
final = mg.soft_value_iteration(grid.mdp, fit.cost, horizon=horizon, terminal_cost=must_reach_goal)
plot_trajectories(
    grid,
    mg.sample_trajectories(grid.mdp, final, 30, rng=9),
    ax=plot_map(grid, ax=axes[2], legend=False),
)
axes[2].set_title("30 paths of the learned model")
fig

# %% [markdown]
# ## With the chapter's sampler
#
# Step (a) of the pseudo-code *samples* the policy rather than integrating it. With
# `samples=5` (five model paths per demonstration each round) the gradient is an unbiased
# but noisy estimate (Eq. 7.2.8), and the learning curve is noisier; the small steps
# average the noise out.

# %%
sampled = mg.fit_maxent_learch(
    grid.mdp,
    features,
    demos,
    horizon=horizon,
    terminal_cost=must_reach_goal,
    regressor=RegressionTree(max_depth=2),
    n_rounds=40,
    base_cost=1.0,
    samples=5,
    rng=0,
)
ax = plot_learning_curve(
    {
        "exact visitation": fit.history.gap_max,
        "5 samples per demonstration": sampled.history.gap_max,
    },
    xlabel="round",
    ylabel="max |moment gap|",
    log=True,
)
ax.figure

# %% [markdown]
# **Next:** notebook 6 lowers the temperature to 0, where the sampler becomes an optimal
# planner and LEARCH becomes maximum margin planning, and watches the cost collapse.
