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
# # 10. Test-time costs and constraints
#
# "An important power of the approach of model-based IOC, as opposed to naive policy
# learning techniques, is the freedom to add new constraints and cost functions not
# present in the training data or that are critical to enforce at test time" (Sec. 7.5).
# A learned cost is a cost like any other: we can add to it, forbid parts of the map, demand
# that the goal is reached, and lower the temperature, and the same dynamic programme
# plans with all of it. A policy learned by imitation has no such handle.
#
# This notebook learns a cost from the campus commuters and then changes the world they
# live in.

# %%
# %matplotlib inline
import numpy as np

import maxent_grid as mg
from maxent_grid.plot import plot_map, plot_small_multiples, plot_trajectories

# %% [markdown]
# ## A cost learned from demonstrations
#
# The commuters cross the campus from the top-left corner to the bottom-right one within
# 60 steps; they avoid grass a little and water a lot. A linear MaxEnt fit recovers a cost from
# their paths; `must_reach_goal` is the terminal cost the set was sampled with ($+\infty$
# everywhere but the goal, so every modelled path arrives).

# %%
grid, demos = mg.load_example_demonstrations("campus-commute")
horizon = demos.metadata["horizon"]
must_reach_goal = np.where(grid.mdp.terminal, 0.0, np.inf)
fit = mg.fit_maxent_linear(grid, demos, horizon=horizon, terminal_cost=must_reach_goal)
print("converged:", fit.converged, " largest moment gap:", f"{fit.history.gap_max[-1]:.1e}")
learned = fit.cost
# The weights are identifiable only up to the step-length offset (every step has one
# terrain and length 1), so compare what a step costs on each terrain:
true = demos.metadata["true_weights"]
for terrain in ("free", "grass", "road", "water"):
    state = np.flatnonzero(grid.features[:, 0, grid.feature_names.index(f"terrain:{terrain}")])[0]
    truth = true.get(f"terrain:{terrain}", 0.0) + true["step_length"]
    print(f"  a step on {terrain:5s}: learned {learned[state, 0]:6.3f}, true {truth:4.2f}")

# %% [markdown]
# The learned step costs match the true ones except on water, which comes out four times
# too expensive: the commuters never stepped into it, and "never" only bounds a cost from
# below (an `l2` penalty would stop it growing). For planning that makes no difference.


# %%
def plan(cost, *, temperature=1.0, terminal_cost=must_reach_goal):
    """The MaxEnt model of a cost: its solution and expected visits per state."""
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=horizon, temperature=temperature, terminal_cost=terminal_cost
    )
    visits = mg.forward_visitation(grid.mdp, sol.policy).states.sum(axis=0)
    return sol, visits


base_sol, base_visits = plan(learned)

# %% [markdown]
# ## A constraint: the road is closed
#
# Construction closes the horizontal road between columns 8 and 20. In a tabular model a
# hard constraint is simply an infinite cost: `cost = +inf` on those cells means
# "forbidden", every action taken there is excluded, and the softmin gives the forbidden
# cells probability 0 without ever producing a NaN.

# %%
closed = grid.state_of(7, np.arange(8, 21))  # the states of those cells
closed_cost = learned.copy()
closed_cost[closed] = np.inf
closed_sol, closed_visits = plan(closed_cost)
print("expected visits to the closed cells:", closed_visits[closed].sum())

# %% [markdown]
# ## A new cost term: the grass is wet
#
# After rain nobody wants to walk on grass. That is a *cost* term rather than a
# constraint: add 3 per grass step to the learned weights. Nothing is re-learned. In the
# maps below the commuters leave the closed road for the row under it, and the shortcuts
# they took across the grass patches (top left, bottom right) are gone: the expected
# number of grass steps falls from about 2.3 to 0.03 (white cells: never visited).

# %%
wet = fit.weights.copy()
wet[grid.feature_names.index("terrain:grass")] += 3.0
wet_cost = grid.features @ wet
wet_sol, wet_visits = plan(wet_cost)
grass = grid.features[:, 0, grid.feature_names.index("terrain:grass")] == 1
print(f"expected steps on grass: {base_visits[grass].sum():.3f} -> {wet_visits[grass].sum():.3f}")

fig = plot_small_multiples(
    grid,
    [base_visits, closed_visits, wet_visits],
    titles=["learned cost", "road closed (+inf)", "wet grass (+3)"],
    ncols=3,
    label="expected visits",
)
fig

# %% [markdown]
# ## Conditioning is renormalising
#
# With deterministic dynamics the MaxEnt model is $p(\xi) \propto \exp(-\mathrm{cost}(\xi)
# /\tau)$ over paths, so forbidding cells *conditions* it: every path that avoids them keeps
# its relative probability, and only the normaliser changes. For every such path,
# $\log p_{\text{closed}}(\xi) - \log p(\xi) = \log Z - \log Z_{\text{closed}}$, the same
# number; the paths through the closed cells have probability 0. Checked on 200 sampled
# paths of the original model:

# %%
samples = mg.sample_trajectories(grid.mdp, base_sol, 200, rng=1)
avoids = np.array([not np.isin(xi.states, closed).any() for xi in samples])
start = samples[0].states[0]
log_ratio = np.array(
    [
        mg.trajectory_log_likelihood(grid.mdp, closed_sol, xi)
        - mg.trajectory_log_likelihood(grid.mdp, base_sol, xi)
        for xi in np.array(samples, dtype=object)[avoids]
    ]
)
expected_ratio = base_sol.log_partition[start] - closed_sol.log_partition[start]
print(f"{avoids.sum()} of 200 paths avoid the closed road")
print(f"log-ratio over them: {log_ratio.min():.12f} .. {log_ratio.max():.12f}")
print(f"log Z - log Z_closed:  {expected_ratio:.12f}")
blocked = [xi for xi, ok in zip(samples, avoids, strict=True) if not ok][:1]
if blocked:
    print(
        "a path over the road under the closure:",
        mg.trajectory_log_likelihood(grid.mdp, closed_sol, blocked[0]),
    )

# %% [markdown]
# ## A terminal constraint: arrive in time
#
# The terminal cost is where "you must have reached the goal at time $T$" lives (a
# constraint on the last state only), and this model cannot do without it. A step costs
# about 1, less than the entropy a step can earn ($\tau \log 4 \approx 1.39$ with four
# moves), so without the constraint the MaxEnt model of the learned cost prefers to
# wander: the commuters arrived because they were sampled, and the cost was fitted, under
# the constraint. With it the model is the distribution of paths *conditioned* on arriving.

# %%
for label, terminal in [("no terminal constraint", None), ("must reach the goal", must_reach_goal)]:
    sol = mg.soft_value_iteration(grid.mdp, closed_cost, horizon=horizon, terminal_cost=terminal)
    arrived = mg.forward_visitation(grid.mdp, sol.policy).states[-1][grid.mdp.terminal].sum()
    print(f"{label:24s} P(at the goal at T) = {arrived:.4f}")

# %% [markdown]
# ## Lowering the temperature
#
# "It is often important that test time inference actually be the most probable
# trajectory, or at least the temperature lowered dramatically in sampling" (Sec. 7.5): a
# likelihood-trained model spreads its mass to *cover* the data. The same cost at lower
# temperatures concentrates on the cheap paths, and at $\tau = 0$ the planner returns the
# most probable paths themselves (ties split evenly). The entropy of the path distribution,
# $H = \mathbb{E}[\mathrm{cost}]/\tau + \log Z$, measures the spread; it does not fall to
# 0, because on a 4-connected grid many staircases tie for the cheapest path.


# %%
def path_entropy(cost, sol):
    """``E[cost]/tau + log Z(s_0)`` of the model, exactly (from its visitation)."""
    rho = mg.forward_visitation(grid.mdp, sol.policy).state_actions
    expected_cost = np.sum(rho[rho > 0] * np.broadcast_to(cost, rho.shape)[rho > 0])
    return expected_cost / sol.temperature + sol.log_partition[grid.state_of(1, 1)]


temperatures = [2.0, 1.0, 0.5, 0.25, 0.1, 0.05]
entropies = [path_entropy(closed_cost, plan(closed_cost, temperature=t)[0]) for t in temperatures]
print("temperature :", temperatures)
print("path entropy:", np.round(entropies, 2), "nats")
hard_sol, _ = plan(closed_cost, temperature=0.0)
best = mg.sample_trajectories(grid.mdp, hard_sol, 1, rng=0)[0]
print("cost of a most probable path:", round(mg.trajectory_cost(grid.mdp, closed_cost, best), 3))

ax = plot_map(grid, legend=False)
sol_1, _ = plan(closed_cost, temperature=1.0)
plot_trajectories(grid, mg.sample_trajectories(grid.mdp, sol_1, 30, rng=4), ax=ax, alpha=0.25)
plot_trajectories(grid, [best], ax=ax, color="k", linewidth=3.0)
ax.set_title("road closed (cols 8-20 of row 7): samples at tau = 1, a most probable path")
ax.figure

# %% [markdown]
# **Summary.** Test-time shaping needs no new data and no re-training: a forbidden region
# is a $+\infty$ cost, a new preference is a term added to the learned cost, a deadline is
# a terminal cost, and the temperature trades coverage for the best plan. In a tabular
# model the hard constraints keep the policy and the probabilities exact (the softmin
# turns them into zeros); the chapter's warning about combining policies with hard
# constraints concerns the continuous, primal-dual setting (notebook 9).
