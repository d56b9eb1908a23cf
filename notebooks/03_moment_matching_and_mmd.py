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
# # 3. Moment matching, integral probability metrics and MMD from samples
#
# What should it mean for a model $p$ of behaviour to match the demonstrations $q$? The
# chapter's answer (Sec. 7.2) is *moment matching*: for a class $\mathcal F$ of cost
# functions,
#
# $$\forall f \in \mathcal F:\quad E_p[f] = E_q[f] \qquad (7.2.1)$$
#
# and, allowing slack, the *moment matching metric* or integral probability metric
#
# $$D_{\mathcal F}(p, q) = \max_{f \in \mathcal F} E_p[f] - E_q[f]. \qquad (7.2.3)$$
#
# Both are measured from samples. This notebook measures them on grid paths: the feature
# moments of a "teacher" and of two models, the linear-combination property (Eq. 7.2.2), the
# maximum mean discrepancy (MMD, the IPM of an RKHS ball), and the $O(1/\sqrt N)$ rate at
# which sample estimates converge.

# %%
# %matplotlib inline
import numpy as np
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid.irl import empirical_visits
from maxent_grid.plot import new_axes, plot_visitation_difference

# %% [markdown]
# ## A teacher and two models
#
# The teacher is the MaxEnt model of a cost that dislikes water; model A is the teacher
# itself, model B ignores the water. Features per step: terrain (free / water) and step
# length, so $f_k(\xi) = \sum_t \phi_k(s_t, a_t)$ counts steps on floor, steps in water and
# path length.

# %%
grid = mg.load_map("classroom")
horizon = 12
must_reach_goal = np.where(grid.mdp.terminal, 0.0, np.inf)
costs = {
    "teacher": grid.cost({"water": 4.0, "step_length": 2.0}),
    "model B (water-blind)": grid.cost({"step_length": 2.0}),
}
solutions = {
    name: mg.soft_value_iteration(grid.mdp, c, horizon=horizon, terminal_cost=must_reach_goal)
    for name, c in costs.items()
}
exact = {
    name: mg.expected_feature_counts(grid.features, mg.forward_visitation(grid.mdp, sol))
    for name, sol in solutions.items()
}
print(" " * 24 + "  ".join(f"{name:>13}" for name in grid.feature_names))
for name, moments in exact.items():
    print(f"{name:>22}: " + "  ".join(f"{m:13.3f}" for m in moments))

# %% [markdown]
# 200 demonstrations sampled from the teacher play the role of $q$. The moment gap
# $E_{\text{demo}}[\phi] - E_{\text{model}}[\phi]$, its max norm (the IPM of Eq. 7.2.3 over
# the features and their negations) and its L2 norm (which the chapter suggests is often
# the more natural measure):

# %%
demos = mg.sample_trajectories(grid.mdp, solutions["teacher"], 200, rng=1)
models = {"model A (teacher)": "teacher", "model B (water-blind)": "model B (water-blind)"}
for label, key in models.items():
    visitation = mg.forward_visitation(grid.mdp, solutions[key])
    gap = mg.moment_gap(grid.features, demos, visitation)
    print(f"{label:>22}: gap {np.round(gap.gap, 3)}  max |gap| {gap.max_abs:.3f}  L2 {gap.l2:.3f}")

# %% [markdown]
# The per-cell picture of the gap: model B sends its paths through the water, where the
# teacher's do not go.

# %%
demo_visits = empirical_visits(grid.n_states, demos)
fig = Figure(figsize=(9.0, 4.0), layout="compressed")
axes = fig.subplots(1, 2)
for ax, (label, key) in zip(axes, models.items(), strict=True):
    model_visits = mg.expected_visitation(
        grid.mdp, costs[key], horizon=horizon, terminal_cost=must_reach_goal
    ).states
    plot_visitation_difference(grid, demo_visits, model_visits, ax=ax, limit=0.6)
    ax.set_title(f"demos - {label}")
fig

# %% [markdown]
# ## Matching moments matches every linear combination (Eq. 7.2.2)
#
# For $f_\lambda = \sum_k \lambda_k f_k$, linearity of expectation gives
# $E_p[f_\lambda] - E_q[f_\lambda] = \sum_k \lambda_k (E_p[f_k] - E_q[f_k])$: if every
# moment matches, so does every combination (the margin exercise asks for the proof). With
# $f_\lambda$ a path cost $\lambda^\top\phi(\xi)$ we can check it without the features: the
# average cost of the demonstrations under random weights equals $\lambda \cdot$ their mean
# feature counts.

# %%
rng = np.random.default_rng(0)
mean_counts = mg.feature_counts(grid.features, demos).mean(axis=0)
for lam in rng.normal(size=(3, 3)):
    direct = mg.trajectory_cost(grid.mdp, grid.features @ lam, demos).mean()
    combined = lam @ mean_counts
    print(
        f"lambda = {np.round(lam, 2)}:  mean cost {direct:8.4f}   lambda . moments {combined:8.4f}"
    )

# %% [markdown]
# So for the linear class $\{\lambda^\top \phi : \|\lambda\|_\infty \le 1\}$ the IPM is the
# L1 norm of the moment gap, and for $\|\lambda\|_2 \le 1$ its L2 norm: the choice of the
# class $\mathcal F$ *is* the choice of metric.

# %%
exact_gap = exact["teacher"] - exact["model B (water-blind)"]
# (each number is the IPM, the largest gap over the class named: not a bound on lambda)
l1_ipm, l2_ipm = np.abs(exact_gap).sum(), np.linalg.norm(exact_gap)
print(f"IPM over the class ||lambda||_inf <= 1 (the L1 norm of the gap): {l1_ipm:.4f}")
print(f"IPM over the class ||lambda||_2 <= 1   (the L2 norm of the gap): {l2_ipm:.4f}")

# %% [markdown]
# ## MMD: an IPM over a ball of a reproducing kernel Hilbert space
#
# With a kernel $k$ the supremum over the unit ball has a closed form, and its square is
# estimated without bias from two samples (`mmd_rbf`, a U-statistic, which can dip slightly
# below 0). Each path is embedded by its visit counts, a far richer description than three
# feature counts. The teacher against fresh teacher samples gives about 0; model B does not,
# and the noise of the estimate shrinks as $N$ grows until the two separate.


# %%
def visit_embedding(paths):
    return np.stack([np.bincount(xi.states, minlength=grid.n_states) for xi in paths]).astype(float)


def sample(key, n, seed):
    return mg.sample_trajectories(grid.mdp, solutions[key], n, rng=seed)


sizes = [10, 20, 40, 80, 160, 320]
trials = 8
mmd = {label: np.zeros((len(sizes), trials)) for label in models}
for i, n in enumerate(sizes):
    for j in range(trials):
        reference = visit_embedding(sample("teacher", n, seed=1000 * i + j))
        for label, key in models.items():
            other = visit_embedding(sample(key, n, seed=1000 * i + j + 500))
            mmd[label][i, j] = mg.mmd_rbf(reference, other, bandwidth=3.0)

ax = new_axes(figsize=(6.0, 3.6))
for label, values in mmd.items():
    mean, spread = values.mean(axis=1), values.std(axis=1)
    ax.semilogx(sizes, mean, "o-", label=f"teacher vs {label}")
    ax.fill_between(sizes, mean - spread, mean + spread, alpha=0.2)
ax.axhline(0.0, color="grey", linewidth=0.8)
ax.set_xlabel("samples per side N")
ax.set_ylabel(r"unbiased MMD$^2$ estimate (mean $\pm$ sd of 8)")
ax.legend(frameon=False)
ax.figure

# %% [markdown]
# ## The $O(1/\sqrt{N})$ rate
#
# "The standard deviation of an average of random variables must decrease as
# $O(1/\sqrt N)$" (Sec. 7.2, "Measuring by samples"). We measure it: for each $N$, draw 30
# independent sets of $N$ teacher paths and record the error of their mean feature counts
# against the exact moments. On a log-log plot the slope is $-1/2$.

# %%
repeats = 30
ns = np.array([10, 30, 100, 300, 1000])
pool = mg.sample_trajectories(grid.mdp, solutions["teacher"], repeats * ns.max(), rng=7)
counts = mg.feature_counts(grid.features, pool).reshape(repeats, ns.max(), -1)
errors = np.array(
    [np.linalg.norm(counts[:, :n].mean(axis=1) - exact["teacher"], axis=1).mean() for n in ns]
)
slope = np.polyfit(np.log(ns), np.log(errors), 1)[0]
print(f"fitted slope of log(error) against log(N): {slope:.3f}  (theory: -0.5)")

ax = new_axes(figsize=(6.0, 3.6))
ax.loglog(ns, errors, "o-", label="mean error of the empirical moments")
ax.loglog(ns, errors[0] * np.sqrt(ns[0] / ns), "--", label=r"$\propto 1/\sqrt{N}$")
ax.set_xlabel("number of demonstrations N")
ax.set_ylabel(r"$\|\hat E_N[\phi] - E[\phi]\|_2$")
ax.legend(frameon=False)
ax.figure

# %% [markdown]
# The same rate governs the sample gradient of Eq. 7.2.8,
# $\phi(\xi_{\text{demo}}) - \phi(\xi_{\text{sample}})$, averaged over pairs: its standard
# error shrinks like $1/\sqrt N$, and its mean is 0 (up to that error) when the model is
# right, which is what makes it a diagnostic (Sec. 7.4, "Gradient estimates").

# %%
for n in (25, 100, 400):
    teacher_paths = sample("teacher", n, seed=300 + n)
    for label, key in models.items():
        estimate = mg.gradient_estimate(grid.features, teacher_paths, sample(key, n, seed=400 + n))
        z_max = np.abs(estimate.z_scores).max()
        print(
            f"N = {n:4d}  {label:>22}: mean {np.round(estimate.mean, 2)}  "
            f"s.e. {np.round(estimate.standard_error, 2)}  |z| max {z_max:.1f}"
        )

# %% [markdown]
# **Next:** notebook 4 closes the gap: it finds the weights $\lambda$ whose MaxEnt model
# matches the demonstrations' moments.
