"""Anomaly scores, per-axis k-sigma tests and gradient diagnostics (chapter Sec. 7.4).

What this file proves:

* the exact score is the log-likelihood: ``-cost/tau - log Z(s_0)`` by brute-force path
  enumeration on tiny deterministic MDPs (forbidden actions giving ``-inf``), the causal
  likelihood ``prod_t pi_t P`` of the reference soft DP on stochastic ones, the marginal of a
  prefix (the sum over its extensions), and ``trajectory_log_likelihood`` on a slippery grid;
* the min-cost approximation is ``-(cost - min cost)/tau`` with the minimum by enumeration;
  for deterministic dynamics it is an **upper bound** of the exact score (hypothesis), off by
  ``log Z + min cost/tau``, which lies in ``[0, log(number of feasible paths)]``;
  for stochastic dynamics no per-path bound holds (counterexamples are exhibited), but over
  the model's own paths it over-estimates on average by ``(V*_0 - V_0)/tau >= 0``;
* on a synthetic benchmark (normal demonstrations sampled from the true model; injected
  random walks, detours through water and inserted loops) the exact score ranks anomalies
  with ROC AUC >= 0.95 on a deterministic and a slippery grid; the test prints the AUCs of
  both methods, per trajectory and per step;
* the per-step surprise sums to minus the score and peaks at the anomalous step; the
  scikit-learn-style detector's offset is the contamination quantile and ``decision = score -
  offset``; the Mann-Whitney AUC equals the pairwise definition;
* per-axis k-sigma tests match a hand computation and flag reversals and hard detours;
* gradient diagnostics average to ``tau`` times the MaxEnt gradient; on a model fitted with a
  feature removed, exactly that feature is flagged (exact and sampled expectations), and
  none on the full fit;
* bad input raises errors that name the argument.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import PROPERTY_SETTINGS, tiny_problems
from hypothesis import given
from hypothesis import strategies as st
from reference import (
    INF,
    brute_force_log_partition,
    enumerate_paths,
    path_cost,
    policy_path_probabilities,
    random_problem,
    soft_backward,
)

import maxent_grid as mg
from maxent_grid import anomaly as an

# ------------------------------------------------------------------------------- helpers
BENCHMARK_MAP = """
############
#S...gggg..#
#..www.....#
#S.www..##.#
#..www..#..#
#S......#.G#
############
"""
TERRAIN = {"w": "water", "g": "grass"}
TRUE_WEIGHTS = {"step_length": 1.0, "water": 6.0, "grass": 1.0}
HORIZON = 30
TAU = 0.4


def benchmark_grid(slip: float = 0.0) -> mg.GridWorld:
    return mg.GridWorld.from_text(BENCHMARK_MAP, terrain_names=TERRAIN, slip=slip)


def not_at_goal_cost(grid: mg.GridWorld, value: float = 15.0) -> np.ndarray:
    """Terminal cost ``value`` for ending anywhere but the goal (paths head for the goal)."""
    return np.where(grid.mdp.terminal, 0.0, value)


def paths_of(problem, start):
    """Enumerated paths from ``start`` as (Trajectory, cost) pairs."""
    return [
        (mg.Trajectory(p.states, p.actions), path_cost(problem, p))
        for p in enumerate_paths(problem, start)
    ]


def starts_of(problem):
    return [int(s) for s in np.flatnonzero(problem.initial > 0)]


def insert_loop(grid: mg.GridWorld, xi: mg.Trajectory, rng, horizon: int) -> mg.Trajectory:
    """``xi`` with a 4-step cycle (e.g. right, down, left, up) inserted at a random step."""
    cycles = ([1, 2, 3, 0], [2, 1, 0, 3], [3, 0, 1, 2], [0, 3, 2, 1], [1, 0, 3, 2], [3, 2, 1, 0])
    for _ in range(100):
        k = int(rng.integers(0, len(xi)))
        row, col = grid.cell_of(int(xi.states[k]))
        for cycle in cycles:
            cells = [(row, col)]
            for a in cycle:
                dr, dc = grid.actions[a]
                cells.append((cells[-1][0] + dr, cells[-1][1] + dc))
            if all(grid.cells[r, c] not in "#G" for r, c in cells) and len(xi) + 4 <= horizon:
                loop = [grid.state_of(r, c) for r, c in cells[1:]]
                states = [*xi.states[: k + 1], *loop, *xi.states[k + 1 :]]
                actions = [*xi.actions[:k], *cycle, *xi.actions[k:]]
                return mg.Trajectory(states, actions)
    raise AssertionError("no loop fits")


def make_benchmark(grid: mg.GridWorld, seed: int = 0):
    """Normal demonstrations from the true model plus three kinds of injected anomalies."""
    rng = np.random.default_rng(seed)
    c_term = not_at_goal_cost(grid)
    cost = grid.cost(TRUE_WEIGHTS)
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    normal = mg.sample_trajectories(grid.mdp, sol, 150, rng)
    uniform = np.full((grid.n_states, grid.n_actions), 1.0 / grid.n_actions)
    walks = mg.sample_trajectories(grid.mdp, uniform, 20, rng, horizon=HORIZON)
    wet_cost = grid.cost({**TRUE_WEIGHTS, "water": -0.9})  # a model that likes water
    wet = mg.soft_value_iteration(
        grid.mdp, wet_cost, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    water = grid.terrain_names.index("water")
    detours = [
        xi
        for xi in mg.sample_trajectories(grid.mdp, wet, 80, rng)
        if (grid.terrain[xi.states] == water).sum() >= 2
    ][:20]
    bases = [xi for xi in mg.sample_trajectories(grid.mdp, sol, 80, rng) if len(xi) <= 26][:20]
    loops = [insert_loop(grid, xi, rng, HORIZON) for xi in bases]
    assert len(detours) == 20 and len(loops) == 20
    return cost, c_term, normal, {"random walks": walks, "detours": detours, "loops": loops}


# --------------------------------------------------------------------- exact = log p(xi)
@pytest.mark.parametrize("seed", range(12))
def test_exact_score_equals_brute_force_enumeration(seed):
    problem = random_problem(
        seed, terminal=seed % 2 == 0, forbidden=seed % 3 == 0, inf_terminal_cost=seed % 4 == 1
    )
    mdp, tau = problem.mdp(), problem.temperature
    for start in starts_of(problem):
        pairs = paths_of(problem, start)
        demos = [xi for xi, _ in pairs]
        costs = np.array([c for _, c in pairs])
        log_z = brute_force_log_partition(problem, start)
        expected = np.where(np.isinf(costs), -np.inf, -costs / tau - log_z)
        scores = an.anomaly_scores(
            mdp,
            problem.cost,
            demos,
            horizon=problem.horizon,
            temperature=tau,
            terminal_cost=problem.terminal_cost,
        )
        np.testing.assert_array_equal(np.isneginf(scores), np.isneginf(expected))
        finite = np.isfinite(expected)
        np.testing.assert_allclose(scores[finite], expected[finite], rtol=1e-9, atol=1e-9)
        # exp(score) is a distribution over the complete paths from the start
        assert math.isclose(np.exp(scores).sum(), 1.0, rel_tol=1e-9)


@pytest.mark.parametrize("seed", range(8))
def test_exact_score_is_the_causal_likelihood_with_stochastic_dynamics(seed):
    problem = random_problem(seed, stochastic=True, terminal=seed % 2 == 1)
    mdp, tau = problem.mdp(), problem.temperature
    _, _, policy = soft_backward(problem)
    for start in starts_of(problem):
        weighted = policy_path_probabilities(problem, policy, start)
        demos = [mg.Trajectory(p.states, p.actions) for p, _ in weighted]
        prob = np.array([w for _, w in weighted])
        dynamics = np.array([p.dynamics_probability for p, _ in weighted])
        kwargs = dict(horizon=problem.horizon, temperature=tau, terminal_cost=problem.terminal_cost)
        full = an.anomaly_scores(mdp, problem.cost, demos, **kwargs)
        policy_only = an.anomaly_scores(mdp, problem.cost, demos, include_dynamics=False, **kwargs)
        live = prob > 0
        np.testing.assert_allclose(full[live], np.log(prob[live]), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            policy_only[live], np.log(prob[live] / dynamics[live]), rtol=1e-9, atol=1e-9
        )
        assert np.isneginf(full[~live]).all()


def test_exact_score_equals_trajectory_log_likelihood_on_a_slippery_grid():
    grid = benchmark_grid(slip=0.2)
    cost, c_term = grid.cost(TRUE_WEIGHTS), not_at_goal_cost(grid)
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    demos = mg.sample_trajectories(grid.mdp, sol, 50, rng=3)
    scores = an.anomaly_scores(
        grid.mdp, cost, demos, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    reference = mg.trajectory_log_likelihood(grid.mdp, sol, demos)
    np.testing.assert_allclose(scores, reference, rtol=1e-10, atol=1e-10)
    # A single Trajectory gives one score.
    assert an.anomaly_scores(
        grid.mdp, cost, demos[0], horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    ) == pytest.approx(scores[:1])


@pytest.mark.parametrize("seed", range(6))
def test_a_prefix_is_scored_by_its_marginal(seed):
    problem = random_problem(seed, terminal=True, horizon=4, n_states=3)
    mdp, tau = problem.mdp(), problem.temperature
    for start in starts_of(problem):
        pairs = paths_of(problem, start)
        log_z = brute_force_log_partition(problem, start)
        for xi, _ in pairs:
            for length in range(len(xi)):
                prefix = mg.Trajectory(xi.states[: length + 1], xi.actions[:length])
                weights = [
                    math.exp(-c / tau - log_z)
                    for other, c in pairs
                    if c < INF
                    and len(other) >= length
                    and np.array_equal(other.states[: length + 1], prefix.states)
                    and np.array_equal(other.actions[:length], prefix.actions)
                ]
                score = an.anomaly_scores(
                    mdp,
                    problem.cost,
                    [prefix],
                    horizon=problem.horizon,
                    temperature=tau,
                    terminal_cost=problem.terminal_cost,
                )[0]
                if sum(weights) == 0:
                    assert score == -np.inf
                else:
                    assert score == pytest.approx(math.log(sum(weights)), rel=1e-9, abs=1e-9)


# ------------------------------------------------------------- the min-cost approximation
@pytest.mark.parametrize("seed", range(12))
def test_min_cost_score_equals_cost_gap_by_enumeration(seed):
    problem = random_problem(seed, terminal=seed % 2 == 0, forbidden=seed % 3 == 0)
    mdp, tau = problem.mdp(), problem.temperature
    for start in starts_of(problem):
        pairs = paths_of(problem, start)
        costs = np.array([c for _, c in pairs])
        best = costs.min()
        expected = np.where(np.isinf(costs), -np.inf, -(costs - best) / tau)
        scores = an.anomaly_scores(
            mdp,
            problem.cost,
            [xi for xi, _ in pairs],
            horizon=problem.horizon,
            temperature=tau,
            terminal_cost=problem.terminal_cost,
            method="min-cost",
        )
        np.testing.assert_allclose(scores, expected, rtol=1e-9, atol=1e-9)


@PROPERTY_SETTINGS
@given(tiny_problems(stochastic=False))
def test_min_cost_is_an_upper_bound_of_the_exact_score_for_deterministic_dynamics(problem):
    mdp = problem.mdp()
    for start in starts_of(problem):
        pairs = paths_of(problem, start)
        demos = [xi for xi, c in pairs if c < INF]
        if not demos:
            continue
        result = an.score_demonstrations(
            mdp,
            problem.cost,
            demos,
            horizon=problem.horizon,
            temperature=problem.temperature,
            terminal_cost=problem.terminal_cost,
        )
        error = result.approximation_error
        # the error is log Z(s_0) + min cost / tau, the same for every path from s_0, and lies
        # between 0 (one path dominates) and log(number of feasible paths)
        expected = result.log_partition + result.min_costs / problem.temperature
        np.testing.assert_allclose(error, expected, rtol=1e-7, atol=1e-7)
        assert (error >= -1e-9).all()
        assert (error <= math.log(len(demos)) + 1e-9).all()
        np.testing.assert_allclose(
            result.min_cost_score,
            -(result.costs - result.min_costs) / problem.temperature,
            rtol=1e-9,
            atol=1e-9,
        )


def test_min_cost_has_no_per_path_bound_with_stochastic_dynamics_but_errs_upward_on_average():
    below = above = 0
    for seed in range(40):
        problem = random_problem(seed, stochastic=True, terminal=seed % 2 == 0)
        mdp, tau = problem.mdp(), problem.temperature
        _, _, policy = soft_backward(problem)
        for start in starts_of(problem):
            weighted = [(p, w) for p, w in policy_path_probabilities(problem, policy, start)]
            demos = [mg.Trajectory(p.states, p.actions) for p, w in weighted if w > 0]
            prob = np.array([w for _, w in weighted if w > 0])
            result = an.score_demonstrations(
                mdp,
                problem.cost,
                demos,
                horizon=problem.horizon,
                temperature=tau,
                terminal_cost=problem.terminal_cost,
                include_dynamics=False,
            )
            error = result.approximation_error
            below += int((error < -1e-9).sum())
            above += int((error > 1e-9).sum())
            # E_p[min-cost - log pi-part] = (V*_0 - V_0)/tau = log Z + min cost / tau >= 0
            mean_error = float(prob @ error)
            gap = float(result.log_partition[0] + result.min_costs[0] / tau)
            assert mean_error == pytest.approx(gap, rel=1e-7, abs=1e-9)
            assert gap >= -1e-12
    print(
        f"\nstochastic dynamics: min-cost above the exact score on {above} paths, below on {below}"
    )
    assert below > 0 and above > below


def test_min_cost_score_is_minus_inf_where_the_min_cost_is_infinite():
    """Slip and a "must reach the goal" terminal cost: from (0, 0) every policy may slip
    off course and end outside the goal, so V*_0 = +inf, and a lucky straight path of
    finite cost scored +inf ("most normal"); the exact score says -inf."""
    grid = mg.GridWorld.from_text("S..G\n....", slip=0.2)
    mdp, horizon = grid.mdp, 3
    must_reach = np.where(mdp.terminal, 0.0, np.inf)
    cost = grid.cost({"step_length": 1.0})
    lucky = mg.Trajectory([0, 1, 2, 3], [1, 1, 1])
    common = dict(horizon=horizon, terminal_cost=must_reach)
    assert mg.anomaly_scores(mdp, cost, [lucky], **common).tolist() == [-np.inf]
    assert mg.anomaly_scores(mdp, cost, [lucky], method="min-cost", **common).tolist() == [-np.inf]
    result = an.score_demonstrations(mdp, cost, [lucky], **common)
    assert result.min_costs.tolist() == [np.inf] and result.min_cost_score.tolist() == [-np.inf]
    # the detector fits on such scores (it refused them as "+inf scores" before)
    detector = an.fit_anomaly_detector(mdp, cost, [lucky, lucky], method="min-cost", **common)
    assert detector.score_samples([lucky]).tolist() == [-np.inf]


# ---------------------------------------------------------------------------- benchmark
@pytest.mark.parametrize("slip", [0.0, 0.1])
def test_benchmark_ranks_injected_anomalies(slip):
    grid = benchmark_grid(slip=slip)
    cost, c_term, normal, anomalies = make_benchmark(grid)
    kinds = list(anomalies)
    demos = normal + [xi for kind in kinds for xi in anomalies[kind]]
    labels = np.repeat([False, *([True] * len(kinds))], [len(normal)] + [20] * len(kinds))
    kind_of = np.repeat(["normal", *kinds], [len(normal)] + [20] * len(kinds))
    rows = {}
    for method in an.METHODS:
        for per_step in (False, True):
            scores = an.anomaly_scores(
                grid.mdp,
                cost,
                demos,
                horizon=HORIZON,
                temperature=TAU,
                method=method,
                per_step=per_step,
                terminal_cost=c_term,
            )
            aucs = [an.anomaly_roc_auc(scores, labels)]
            for kind in kinds:
                keep = (kind_of == "normal") | (kind_of == kind)
                aucs.append(an.anomaly_roc_auc(scores[keep], labels[keep]))
            rows[(method, per_step)] = aucs
    print(f"\nbenchmark (slip={slip}, tau={TAU}, {len(normal)} normal + 3 x 20 anomalies): ROC AUC")
    print(f"  {'method':<20}{'all':>8}" + "".join(f"{k:>14}" for k in kinds))
    for (method, per_step), aucs in rows.items():
        name = method + (" / step" if per_step else "")
        print(f"  {name:<20}" + f"{aucs[0]:>8.4f}" + "".join(f"{a:>14.4f}" for a in aucs[1:]))
    assert rows[("exact", False)][0] >= 0.95
    assert rows[("exact", True)][0] >= 0.95
    # the rough-and-ready approximation, measured: >= 0.99 / 0.95 (deterministic / slip 0.1)
    assert rows[("min-cost", False)][0] >= (0.99 if slip == 0 else 0.95)
    # walks and water detours are easy for both; loops are the hard case
    for key in rows:
        assert rows[key][1] == 1.0 and rows[key][2] == 1.0


def test_min_cost_and_exact_rank_identically_from_a_single_start():
    grid = mg.GridWorld.from_text(BENCHMARK_MAP.replace("S", ".", 2), terrain_names=TERRAIN)
    assert len(grid.start_states) == 1
    cost, c_term, normal, anomalies = make_benchmark(grid, seed=4)
    demos = normal + anomalies["loops"]
    kwargs = dict(horizon=HORIZON, temperature=TAU, terminal_cost=c_term)
    exact = an.anomaly_scores(grid.mdp, cost, demos, **kwargs)
    approx = an.anomaly_scores(grid.mdp, cost, demos, method="min-cost", **kwargs)
    offset = approx - exact
    np.testing.assert_allclose(offset, offset[0], rtol=1e-9, atol=1e-9)
    assert offset[0] > 0


# ------------------------------------------------------------------------ per-step views
def test_step_surprise_sums_to_minus_the_score_and_peaks_at_the_detour():
    grid = benchmark_grid()
    cost, c_term = grid.cost(TRUE_WEIGHTS), not_at_goal_cost(grid)
    # along the top row, then one step down into the water at (2, 3) and back up
    cells = [(1, 1), (1, 2), (1, 3), (2, 3), (1, 3), (1, 4)]
    states = [grid.state_of(r, c) for r, c in cells]
    xi = mg.Trajectory(states, mg.infer_actions(grid.mdp, states))
    kwargs = dict(horizon=HORIZON, temperature=TAU, terminal_cost=c_term)
    surprise = an.step_surprise(grid.mdp, cost, xi, **kwargs)
    assert surprise.shape == (len(xi),)
    assert (surprise >= 0).all()
    assert int(surprise.argmax()) == 2  # the step into the water
    score = an.anomaly_scores(grid.mdp, cost, [xi], **kwargs)[0]
    assert surprise.sum() == pytest.approx(-score, rel=1e-12)


def test_per_step_scores_divide_by_the_number_of_steps():
    grid = benchmark_grid()
    cost, c_term, normal, _ = make_benchmark(grid)
    kwargs = dict(horizon=HORIZON, temperature=TAU, terminal_cost=c_term)
    result = an.score_demonstrations(grid.mdp, cost, normal, **kwargs)
    lengths = np.array([len(xi) for xi in normal])
    np.testing.assert_allclose(result.log_likelihood_per_step, result.log_likelihood / lengths)
    np.testing.assert_allclose(result.min_cost_score_per_step, result.min_cost_score / lengths)
    for method in an.METHODS:
        np.testing.assert_allclose(
            an.anomaly_scores(grid.mdp, cost, normal, method=method, per_step=True, **kwargs),
            an.anomaly_scores(grid.mdp, cost, normal, method=method, **kwargs) / lengths,
        )
    assert result.complete.all()
    np.testing.assert_allclose(
        result.costs, mg.trajectory_cost(grid.mdp, cost, normal, terminal_cost=c_term)
    )


def test_scores_stay_finite_where_the_policy_underflows():
    grid = mg.GridWorld.from_text("S...G")
    cost = grid.cost({"step_length": 1.0})
    back = mg.Trajectory([0, 1, 0, 1, 2], [1, 3, 1, 1])
    c_term = not_at_goal_cost(grid, 10.0)
    kwargs = dict(horizon=4, temperature=1e-3, terminal_cost=c_term)
    score = an.anomaly_scores(grid.mdp, cost, [back], **kwargs)[0]
    assert score == pytest.approx(-10.0 / 1e-3, rel=1e-9)  # exp(score) underflows; it does not
    sol = mg.soft_value_iteration(grid.mdp, cost, **kwargs)
    assert sol.policy[1, 1, 3] == 0.0  # the linear-space policy underflows ...
    assert mg.trajectory_log_likelihood(grid.mdp, sol, back) == pytest.approx(score, rel=1e-12)


# ------------------------------------------------------------------ detector and the AUC
def test_the_detector_does_not_split_equally_likely_paths():
    """The 57 sampled shortest paths (cost 9) have one likelihood, -cost/tau - log Z, but
    their per-step sums differ by a few ulps (7 distinct values), and the 5% offset fell
    inside the group: predict flagged 2 of them.  Scores within the rounding of the offset
    are on the threshold now."""
    grid = mg.GridWorld.from_text(
        """
        S....
        .www.
        .....
        ....G
        """,
        terrain_names={"w": "water"},
    )
    cost = grid.cost({"water": 4.0, "step_length": 1.0})
    goal_only = np.where(grid.mdp.terminal, 0.0, np.inf)
    options = dict(horizon=9, temperature=0.5, terminal_cost=goal_only)
    paths = mg.sample_from_cost(grid.mdp, cost, 200, 0, **options)
    scored = mg.score_demonstrations(grid.mdp, cost, paths, **options)
    detector = an.fit_anomaly_detector(grid.mdp, cost, paths, contamination=0.05, **options)
    shortest = scored.costs == scored.costs.min()
    assert shortest.sum() > 20
    assert len(np.unique(scored.log_likelihood[shortest])) > 1  # the rounding is there
    spread = np.ptp(scored.log_likelihood[shortest])
    assert spread <= 4 * 10 * np.finfo(float).eps * abs(detector.offset)
    assert (
        len(np.unique(detector.predict([p for p, s in zip(paths, shortest, strict=True) if s])))
        == 1
    )
    decision = detector.decision_function(paths)
    near = np.abs(scored.log_likelihood - detector.offset) <= spread
    assert np.all(decision[near] == 0.0)
    # a real anomaly is still one: through the water, (0,0) -> (0,1) -> (1,1..3) -> goal
    cells = [(0, 0), (0, 1), (1, 1), (1, 2), (1, 3), (1, 4), (2, 4), (3, 4)]
    moves = [tuple(move) for move in grid.actions]
    steps = zip(cells, cells[1:], strict=False)
    actions = [moves.index((r1 - r0, c1 - c0)) for (r0, c0), (r1, c1) in steps]
    wet = mg.Trajectory([grid.state_of(*cell) for cell in cells], actions)
    assert detector.score_samples([wet])[0] < detector.offset - 1.0
    assert detector.predict([wet]).tolist() == [-1]


def test_detector_follows_scikit_learn_conventions():
    grid = benchmark_grid()
    cost, c_term, normal, anomalies = make_benchmark(grid)
    train = normal + anomalies["random walks"][:10]
    detector = an.fit_anomaly_detector(
        grid.mdp,
        cost,
        train,
        horizon=HORIZON,
        temperature=TAU,
        terminal_cost=c_term,
        contamination=0.1,
    )
    scores = an.anomaly_scores(
        grid.mdp, cost, train, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    np.testing.assert_allclose(detector.training_scores, scores)
    assert detector.offset == pytest.approx(np.percentile(scores, 10.0))
    # scores - offset, and exactly 0 within the rounding of a sum of HORIZON terms
    tol = 4 * (HORIZON + 1) * np.finfo(float).eps * max(1.0, abs(detector.offset))
    decision = detector.decision_function(train)
    np.testing.assert_allclose(decision, scores - detector.offset, atol=tol)
    assert np.all(decision[np.abs(scores - detector.offset) <= tol] == 0.0)
    predicted = detector.predict(train)
    assert set(np.unique(predicted)) <= {-1, 1}
    # 10% below the offset, give or take one, except that scores tied with the offset
    # (to rounding) are inliers
    flagged, tied = (predicted == -1).sum(), (np.abs(scores - detector.offset) <= tol).sum()
    assert flagged <= 0.1 * len(train) + 1.0
    assert flagged + tied >= 0.1 * len(train) - 1.0
    # the held-out anomalies are all below the threshold
    held_out = anomalies["random walks"][10:] + anomalies["detours"]
    assert (detector.predict(held_out) == -1).all()
    assert (detector.score_samples(held_out) < detector.offset).all()
    # the min-cost detector scores with the planner only
    planner = an.fit_anomaly_detector(
        grid.mdp,
        cost,
        train,
        horizon=HORIZON,
        temperature=TAU,
        terminal_cost=c_term,
        method="min-cost",
        per_step=True,
    )
    assert planner.solution.temperature == 0.0
    np.testing.assert_allclose(
        planner.score_samples(held_out),
        an.anomaly_scores(
            grid.mdp,
            cost,
            held_out,
            horizon=HORIZON,
            temperature=TAU,
            terminal_cost=c_term,
            method="min-cost",
            per_step=True,
        ),
    )


def test_contamination_offset_handles_minus_inf():
    scores = np.array([-np.inf, -np.inf, -3.0, -2.0, -1.0])
    assert an.contamination_offset(scores, 0.2) == -np.inf
    assert an.contamination_offset(scores, 0.5) == -3.0
    assert an.contamination_offset([-4.0, -2.0], 0.5) == -3.0
    decision = an._decision(scores, -np.inf, 4)
    assert not np.isnan(decision).any()
    assert decision.tolist() == [0.0, 0.0, np.inf, np.inf, np.inf]  # no tolerance at -inf


SCORE_VALUES = st.sampled_from([-np.inf, -3.0, -2.0, -1.5, -1.0, -0.5, 0.0])


@PROPERTY_SETTINGS
@given(
    st.lists(st.tuples(SCORE_VALUES, st.booleans()), min_size=2, max_size=15).filter(
        lambda rows: 0 < sum(label for _, label in rows) < len(rows)
    )
)
def test_roc_auc_is_the_pairwise_probability(rows):
    scores = np.array([score for score, _ in rows])
    labels = np.array([label for _, label in rows])
    normal, anomaly = scores[~labels], scores[labels]
    pairs = [(a, b) for a in normal for b in anomaly]
    expected = sum(1.0 if a > b else 0.5 if a == b else 0.0 for a, b in pairs) / len(pairs)
    assert an.anomaly_roc_auc(scores, labels) == pytest.approx(expected, abs=1e-12)
    assert an.anomaly_roc_auc(scores, ~labels) == pytest.approx(1 - expected, abs=1e-12)
    assert an.anomaly_roc_auc(scores, labels.astype(int)) == an.anomaly_roc_auc(scores, labels)


# ---------------------------------------------------------------------- per-axis k-sigma
def test_axis_deviations_match_a_hand_computation():
    grid = mg.GridWorld.from_text("S..\n...\n..G")
    cost = grid.cost({"step_length": 1.0})
    xi = mg.Trajectory([0, 1, 0, 3], [1, 3, 2])
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=8, temperature=0.5)
    dev = an.axis_deviations(grid, cost, xi, horizon=8, temperature=0.5)
    moves = np.array(grid.actions, dtype=float)
    for t, (s, s_next) in enumerate(zip(xi.states[:-1], xi.states[1:], strict=True)):
        pi = sol.policy[t, s]
        realised = np.array([grid.cell_of(int(grid.mdp.successors[s, a, 0])) for a in range(4)])
        displacement = realised - np.array(grid.cell_of(int(s)))
        mean = pi @ displacement
        std = np.sqrt(pi @ displacement**2 - mean**2)
        observed = np.subtract(grid.cell_of(int(s_next)), grid.cell_of(int(s)))
        np.testing.assert_allclose(dev.expected[t], mean, atol=1e-12)
        np.testing.assert_allclose(dev.std[t], std, atol=1e-12)
        np.testing.assert_allclose(dev.z[t], (observed - mean) / std, atol=1e-9)
        intended = an.axis_deviations(grid, cost, xi, horizon=8, temperature=0.5, moves="intended")
        np.testing.assert_allclose(intended.expected[t], pi @ moves, atol=1e-12)
    assert dev.trajectory.tolist() == [0, 0, 0] and dev.time.tolist() == [0, 1, 2]
    assert dev.max_sigma.shape == (1,)
    assert dev.max_sigma[0] == pytest.approx(np.abs(dev.z).max())


def test_axis_deviations_flag_reversals_and_hard_detours():
    grid = benchmark_grid()
    cost, c_term = grid.cost(TRUE_WEIGHTS), not_at_goal_cost(grid)
    kwargs = dict(horizon=HORIZON, temperature=TAU, terminal_cost=c_term)
    # from the bottom-left start, heading right along row 5 to the gap at column 7...
    cells = [(5, 1), (5, 2), (5, 3), (5, 4), (5, 3), (5, 4), (5, 5), (4, 5), (5, 5)]
    states = [grid.state_of(r, c) for r, c in cells]
    xi = mg.Trajectory(states, mg.infer_actions(grid.mdp, states))
    dev = an.axis_deviations(grid, cost, xi, **kwargs)
    flags = dev.flagged(3.0)
    assert flags[3, 1] and dev.z[3, 1] < -3  # the reversal: left, against the column flow
    assert flags[6, 0] and dev.z[6, 0] < -3  # the detour up into the water at (4, 5)
    assert not flags[[0, 1, 2, 4, 5]].any()
    report = dev.report(3.0).splitlines()
    assert len(report) == int(flags.sum())
    assert "t=3, cell (5, 4): col move -1" in dev.report(3.0)
    assert dev.report(1e6) == "no step is 1e+06 sigma or more from the model"
    # normal demonstrations are rarely 3 sigma away
    sol = mg.soft_value_iteration(grid.mdp, cost, **kwargs)
    normal = mg.sample_trajectories(grid.mdp, sol, 100, rng=0)
    rate = an.axis_deviations(grid, cost, normal, **kwargs).flagged(3.0).mean()
    assert rate < 0.02
    print(f"\nnormal demonstrations: {rate:.3%} of step-axes flagged at 3 sigma")


def test_axis_deviations_at_temperature_zero_are_zero_or_infinite_where_certain():
    grid = mg.GridWorld.from_text("S...G")
    cost = grid.cost({"step_length": 1.0})
    xi = mg.Trajectory([0, 1, 0, 1, 2, 3, 4], [1, 3, 1, 1, 1, 1])
    dev = an.axis_deviations(grid, cost, xi, horizon=6, temperature=0.0)
    assert not np.isnan(dev.z).any()
    assert dev.z[1, 1] == -np.inf  # the planner never reverses
    assert dev.z[0, 1] == 0.0 and dev.std[0, 1] == 0.0  # the move it was sure of


def test_axis_deviations_with_slip_use_the_realised_move():
    grid = benchmark_grid(slip=0.2)
    cost, c_term = grid.cost(TRUE_WEIGHTS), not_at_goal_cost(grid)
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=HORIZON, temperature=TAU, terminal_cost=c_term
    )
    demos = mg.sample_trajectories(grid.mdp, sol, 200, rng=2)
    kwargs = dict(horizon=HORIZON, temperature=TAU, terminal_cost=c_term)
    dev = an.axis_deviations(grid, cost, demos, **kwargs)
    # the realised move is a sample of the distribution it is compared with: z has mean ~0
    # and variance ~1 over the model's own samples
    assert abs(dev.z.mean()) < 0.05
    assert 0.9 < dev.z.var() < 1.1
    intended = an.axis_deviations(grid, cost, demos, moves="intended", **kwargs)
    assert np.isfinite(intended.z).all()
    assert intended.observed.shape == dev.observed.shape


# ------------------------------------------------------------------ gradient diagnostics
DIAGNOSTIC_WEIGHTS = np.array([1.0, 3.0, 5.0])  # free, grass, water (one-hot terrain)


@pytest.fixture(scope="module")
def diagnostic_problem():
    grid = benchmark_grid()
    features = np.array(grid.features[:, :, :3])  # terrain one-hots, no step_length
    assert grid.feature_names[:3] == ("terrain:free", "terrain:grass", "terrain:water")
    c_term = not_at_goal_cost(grid)
    sol = mg.soft_value_iteration(
        grid.mdp,
        features @ DIAGNOSTIC_WEIGHTS,
        horizon=HORIZON,
        temperature=1.0,
        terminal_cost=c_term,
    )
    demos = mg.sample_trajectories(grid.mdp, sol, 300, rng=11)
    return grid, features, c_term, demos


def test_diagnostics_average_to_the_maxent_gradient(diagnostic_problem):
    grid, features, c_term, demos = diagnostic_problem
    weights = np.array([1.2, 1.0, 4.0])
    diag = an.gradient_diagnostics(
        grid.mdp,
        features @ weights,
        features,
        demos,
        horizon=HORIZON,
        temperature=0.5,
        terminal_cost=c_term,
    )
    _, grad = mg.maxent_loss_and_gradient(
        grid.mdp,
        features,
        demos,
        weights,
        horizon=HORIZON,
        temperature=0.5,
        terminal_cost=c_term,
    )
    np.testing.assert_allclose(diag.mean, 0.5 * grad, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(diag.gradient, grad, rtol=1e-8, atol=1e-10)
    empirical = diag.differences.std(axis=0, ddof=1) / np.sqrt(len(demos))
    np.testing.assert_allclose(diag.empirical_standard_error, empirical)
    np.testing.assert_array_equal(
        diag.standard_error, np.maximum(diag.empirical_standard_error, diag.model_standard_error)
    )
    assert diag.differences.shape == (len(demos), 3)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
@pytest.mark.parametrize("seed", range(8))
def test_the_model_standard_error_is_the_variance_of_the_counts_by_enumeration(seed, backend):
    """Var(F | s_0) of the feature counts F = sum_t phi(s_t, a_t) over the model's complete
    paths (enumerated, with their causal probabilities), against model_standard_error; on
    both backends (the compiled moment recursion, _kernels.count_moments, included)."""
    problem = random_problem(seed, stochastic=seed % 2 == 0, terminal=seed % 4 < 2)
    mdp, tau = problem.mdp(), problem.temperature
    phi = np.random.default_rng(seed).uniform(0.0, 3.0, (mdp.n_states, mdp.n_actions, 2))
    _, _, policy = soft_backward(problem)
    kwargs = dict(
        horizon=problem.horizon, temperature=tau, terminal_cost=problem.terminal_cost,
        backend=backend,
    )  # fmt: skip
    for start in starts_of(problem):
        weighted = [(p, w) for p, w in policy_path_probabilities(problem, policy, start) if w > 0]
        prob = np.array([w for _, w in weighted])
        counts = np.array(
            [phi[list(p.states[:-1]), list(p.actions)].sum(axis=0) for p, _ in weighted]
        ).reshape(len(weighted), 2)
        mean = prob @ counts
        variance = prob @ (counts - mean) ** 2
        likely = weighted[int(np.argmax(prob))][0]
        demos = [mg.Trajectory(likely.states, likely.actions)] * 3
        diag = an.gradient_diagnostics(mdp, problem.cost, phi, demos, **kwargs)
        np.testing.assert_allclose(diag.model_standard_error, np.sqrt(3 * variance) / 3,
                                   rtol=1e-9, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(diag.mean, counts[int(np.argmax(prob))] - mean, atol=1e-12)
        sampled = an.gradient_diagnostics(
            mdp, problem.cost, phi, demos, n_samples=4, rng=seed, **kwargs
        )
        np.testing.assert_allclose(  # (the sampled form's moments come from numpy here)
            sampled.model_standard_error, diag.model_standard_error * np.sqrt(1.25),
            rtol=1e-12 if backend == "numpy" else 1e-9,
        )  # fmt: skip


def test_demonstrations_of_the_true_model_that_agree_are_not_flagged_at_infinite_z():
    """200 paths sampled from the true cost all have the same counts (reaching the goal
    early is possible but rare), so their spread is 0; the model's expected counts differ by
    ~1e-3.  The empirical standard error alone flagged both features at z = +inf."""
    grid = mg.GridWorld.from_text("S.....\n......\n.....G")
    cost, horizon = grid.cost({"step_length": 1.0}), 8
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon)
    demos = mg.sample_trajectories(grid.mdp, sol, 200, rng=0)
    diag = an.gradient_diagnostics(
        grid.mdp, cost, grid.features, demos, horizon=horizon, feature_names=grid.feature_names
    )
    assert np.all(diag.empirical_standard_error == 0.0) and np.all(diag.mean != 0.0)
    assert np.all(np.isfinite(diag.z)) and np.all(np.abs(diag.z) < 1.0)
    assert diag.flagged_features == ()


def test_diagnostics_flag_the_feature_a_fit_is_missing(diagnostic_problem):
    grid, features, c_term, demos = diagnostic_problem
    names = grid.feature_names[:3]
    kwargs = dict(horizon=HORIZON, temperature=1.0, terminal_cost=c_term)
    for missing in range(3):
        keep = [k for k in range(3) if k != missing]
        fit = mg.fit_maxent_linear(grid.mdp, features[:, :, keep], demos, **kwargs)
        for n_samples, rng in ((None, None), (10, 5)):
            diag = an.gradient_diagnostics(
                grid.mdp,
                fit.cost,
                features,
                demos,
                feature_names=names,
                n_samples=n_samples,
                rng=rng,
                **kwargs,
            )
            assert diag.flagged_features == (names[missing],), diag.table()
            assert names[missing] in diag.table()
        print(f"\nfit without {names[missing]}:\n{diag.table()}")
    full = mg.fit_maxent_linear(grid.mdp, features, demos, **kwargs)
    diag = an.gradient_diagnostics(grid.mdp, full.cost, features, demos, **kwargs)
    assert diag.flagged_features == ()
    assert np.abs(diag.z).max() < 1e-2
    assert diag.feature_names == ("feature 0", "feature 1", "feature 2")


def test_diagnostics_handle_constant_features(diagnostic_problem):
    grid, features, c_term, demos = diagnostic_problem
    zero = np.zeros(features.shape[:2] + (1,))
    diag = an.gradient_diagnostics(
        grid.mdp,
        features @ DIAGNOSTIC_WEIGHTS,
        np.concatenate([features, zero], axis=2),
        demos,
        horizon=HORIZON,
        terminal_cost=c_term,
    )
    assert diag.z[3] == 0.0 and diag.p_value[3] == 1.0 and not diag.significant[3]
    assert not np.isnan(diag.z).any()


# --------------------------------------------------------------------------- bad input
GRID = mg.GridWorld.from_text("S..\n.w.\n..G", terrain_names={"w": "water"})
COST = GRID.cost({"water": 5.0, "step_length": 1.0})
GOOD = mg.Trajectory([0, 1, 2, 5, 8], [1, 1, 2, 2])


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, method="soft"),
            ValueError,
            "method == 'soft'",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, temperature=0.0),
            ValueError,
            "temperature == 0",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, temperature=-1.0),
            ValueError,
            "temperature == -1.0",
        ),
        (lambda: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=0), ValueError, "horizon == 0"),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=3),
            ValueError,
            r"demonstrations\[0\] has 4 steps, more than horizon == 3",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [], horizon=4),
            ValueError,
            "demonstrations is empty",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, "path", horizon=4),
            TypeError,
            "demonstrations must be",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST[:2], [GOOD], horizon=4),
            ValueError,
            "cost has shape",
        ),
        (
            lambda: an.anomaly_scores(GRID, COST, [GOOD], horizon=4),
            TypeError,
            "mdp must be a TabularMDP",
        ),
        (
            lambda: an.anomaly_scores(GRID.mdp, COST, [mg.Trajectory([0, 4], [2])], horizon=4),
            ValueError,
            "probability 0",
        ),
        (
            lambda: an.step_surprise(GRID.mdp, COST, [GOOD], horizon=4),
            TypeError,
            "trajectory must be a Trajectory",
        ),
        (
            lambda: an.fit_anomaly_detector(GRID.mdp, COST, [GOOD], horizon=4, contamination=0.7),
            ValueError,
            "contamination == 0.7",
        ),
        (lambda: an.contamination_offset([np.nan, 1.0]), ValueError, "scores contains NaN"),
        (lambda: an.anomaly_roc_auc([1.0, 2.0], [True, True]), ValueError, "both classes"),
        (lambda: an.anomaly_roc_auc([1.0, 2.0], [True]), ValueError, "is_anomaly has shape"),
        (
            lambda: an.axis_deviations(GRID.mdp, COST, [GOOD], horizon=4),
            TypeError,
            "grid must be a GridWorld",
        ),
        (
            lambda: an.axis_deviations(GRID, COST, [GOOD], horizon=4, moves="planned"),
            ValueError,
            "moves == 'planned'",
        ),
        (
            lambda: an.axis_deviations(GRID, COST, [GOOD], horizon=4).flagged(-1.0),
            ValueError,
            "k == -1.0",
        ),
        (
            lambda: an.gradient_diagnostics(GRID.mdp, COST, GRID.features, [GOOD], horizon=4),
            ValueError,
            "at least 2",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [mg.Trajectory([0, 1], [1])] * 2, horizon=4
            ),
            ValueError,
            r"demonstrations\[0\] has 1 steps and ends in non-terminal state 1",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features[:3], [GOOD] * 2, horizon=4
            ),
            ValueError,
            "features has shape",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, feature_names=["a"]
            ),
            ValueError,
            "feature_names has 1",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, n_samples=3
            ),
            TypeError,
            "rng is required",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, rng="garbage"
            ),
            TypeError,
            "rng must be an int seed or a numpy.random.Generator, got str",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, rng=-5
            ),
            ValueError,
            "rng == -5, an int seed must be >= 0",
        ),
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp,
                COST,
                GRID.features,
                [GOOD] * 2,
                horizon=4,
                n_samples=3,
                rng=np.random.RandomState(0),
            ),
            TypeError,
            "rng must be an int seed or a numpy.random.Generator, got RandomState",
        ),  # fmt: skip
        (
            lambda: an.gradient_diagnostics(
                GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, alpha=1.5
            ),
            ValueError,
            "alpha == 1.5",
        ),
    ],
)
def test_bad_input_names_the_argument(call, error, match):
    with pytest.raises(error, match=match):
        call()


@pytest.mark.parametrize("forecast", [an.forecast_goals, an.forecast_visitation])
@pytest.mark.parametrize("miss_cost", [-1.0, -1e-9, np.float64(-5.0), -3])
def test_negative_miss_cost_is_refused(forecast, miss_cost):
    """A negative miss_cost made missing the goal cheaper than reaching it (the goal's
    terminal cost is 0): a model of avoiding the goal, silently."""
    with pytest.raises(ValueError, match=r"^miss_cost == -.*, must be >= 0 \(or inf\): it is"):
        forecast(GRID.mdp, COST, GOOD, [8, 2], horizon=4, miss_cost=miss_cost)


def test_miss_cost_zero_and_inf_are_allowed_and_minus_inf_is_not_finite():
    prefix = mg.Trajectory([0, 1], [1])
    zero = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=0.0)
    minus_zero = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=-0.0)
    np.testing.assert_array_equal(zero, minus_zero)
    assert np.isfinite(zero).all() and zero.sum() == pytest.approx(1.0)
    hard = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=math.inf)
    assert hard.sum() == pytest.approx(1.0)
    with pytest.raises(ValueError, match=r"^miss_cost == -inf, must be finite"):
        an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=-math.inf)
    # numpy spellings of inf and of a number read as the scalar they hold
    for spelling in (np.array(np.inf), np.float32(np.inf)):
        same = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=spelling)
        np.testing.assert_array_equal(same, hard)
    two = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=np.array(2.0))
    np.testing.assert_array_equal(
        two, an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=4, miss_cost=2.0)
    )


def test_gradient_diagnostics_accept_an_unused_valid_rng():
    """A valid rng without n_samples is checked, then unused: the exact method's result."""
    exact = an.gradient_diagnostics(GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4)
    for rng in (0, np.random.default_rng(1)):
        same = an.gradient_diagnostics(
            GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=4, rng=rng
        )
        assert same.method == exact.method == "exact"
        np.testing.assert_array_equal(same.differences, exact.differences)


def test_message_constants_are_used():
    with pytest.raises(ValueError, match="temperature == 0 has no likelihood"):
        an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, temperature=0.0)
    assert an.MSG_TEMPERATURE_ZERO.startswith("temperature == 0")
    assert an.MSG_METHOD.format(method="x") == "method == 'x', must be 'exact' or 'min-cost'."


def test_results_are_frozen_and_read_only():
    result = an.score_demonstrations(GRID.mdp, COST, [GOOD], horizon=4)
    with pytest.raises(AttributeError):
        result.log_likelihood = None
    with pytest.raises(ValueError):
        result.log_likelihood[0] = 0.0
    dev = an.axis_deviations(GRID, COST, [GOOD], horizon=4)
    with pytest.raises(ValueError):
        dev.z[0, 0] = 0.0


def test_importing_the_module_does_not_import_matplotlib():
    import subprocess
    import sys

    code = "import sys, maxent_grid.anomaly; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_diagnostics_do_not_flag_rounding_noise():
    # A feature neither the demonstrations nor the model ever touch has an exactly-zero gap
    # up to the rounding of the exact expectations: it must not come out "infinitely
    # significant".
    grid, demos = mg.load_example_demonstrations("campus-commute")
    meta = demos.metadata
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    blind = [i for i, n in enumerate(grid.feature_names) if n != "terrain:water"]
    fit = mg.fit_maxent_linear(
        grid.mdp,
        grid.features[..., blind],
        list(demos)[:30],
        horizon=meta["horizon"],
        terminal_cost=goal,
        tol=1e-5,  # without water the features leave a flat direction: 1e-6 is out of reach
    )
    diagnostics = mg.gradient_diagnostics(
        grid.mdp,
        fit.cost,
        grid.features,
        list(demos)[:30],
        horizon=meta["horizon"],
        terminal_cost=goal,
        feature_names=grid.feature_names,
    )
    water = grid.feature_names.index("terrain:water")
    assert np.isfinite(diagnostics.z[water])
    assert not diagnostics.significant[water]


def test_paths_with_no_allowed_completion_score_minus_inf():
    """A path of no steps used to score log p = 0 (the empty product) at a start whose
    every completion is forbidden; now it is -inf like any impossible path, in both entry
    points, and its approximation error is 0, not -inf."""
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = P[1, 0, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0], terminal=[False, True])
    paths = [mg.Trajectory([1], []), mg.Trajectory([0], []), mg.Trajectory([0, 1], [0])]
    cost = np.zeros((2, 1))
    forbidden = mg.score_demonstrations(mdp, cost, paths, horizon=1, terminal_cost=[0, np.inf])
    assert np.all(forbidden.log_likelihood == -np.inf)
    assert np.all(forbidden.min_cost_score == -np.inf)
    np.testing.assert_array_equal(forbidden.approximation_error, 0.0)
    sol = mg.soft_value_iteration(mdp, cost, horizon=1, terminal_cost=[0, np.inf])
    assert np.all(mg.trajectory_log_likelihood(mdp, sol, paths) == -np.inf)
    allowed = mg.score_demonstrations(mdp, cost, paths, horizon=1)  # terminal cost 0
    np.testing.assert_array_equal(allowed.log_likelihood, 0.0)  # the only path, p = 1
    sol = mg.soft_value_iteration(mdp, cost, horizon=1)
    np.testing.assert_array_equal(mg.trajectory_log_likelihood(mdp, sol, paths), 0.0)


@pytest.mark.parametrize(("step_cost", "temperature"), [(1e6, 1.0), (1.0, 1e-6)])
def test_exact_scores_count_shortest_paths_at_large_costs_or_small_temperatures(
    step_cost, temperature
):
    """Every shortest path of an open grid ties and every other path is exp(-1e6) less
    likely, so each shortest one has log p = -log(number of shortest paths), a binomial
    count, at the contract's extremes (costs 1e6, or temperature 1e-6)."""
    from math import comb, log

    n = 8
    rows = ["S" + "." * (n - 1)] + ["." * n] * (n - 2) + ["." * (n - 1) + "G"]
    grid = mg.GridWorld.from_text("\n".join(rows))
    cost = grid.cost({"step_length": step_cost})
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    horizon = 2 * (n - 1)
    right, down = grid.action_names.index("right"), grid.action_names.index("down")
    cells = [(0, c) for c in range(n)] + [(r, n - 1) for r in range(1, n)]
    actions = [right] * (n - 1) + [down] * (n - 1)
    xi = mg.Trajectory([grid.state_of(*cell) for cell in cells], actions)
    want = -log(comb(horizon, n - 1))
    options = dict(horizon=horizon, temperature=temperature, terminal_cost=goal)
    scores = mg.score_demonstrations(grid.mdp, cost, [xi], **options)
    np.testing.assert_allclose(scores.log_likelihood, want, rtol=1e-9)
    sol = mg.soft_value_iteration(grid.mdp, cost, **options)
    np.testing.assert_allclose(mg.trajectory_log_likelihood(grid.mdp, sol, xi), want, rtol=1e-9)


def test_log_policy_is_computed_from_q_differences():
    """A two-way tie at costs 1e6 and temperature 1e-6 together (beyond the contract's
    "or"): log pi is exactly log 0.5 from ``Q - min Q``; ``(V - Q) / tau`` gave -0.6931368.
    (Over many steps the values themselves cannot hold ``tau log(count)`` next to 1e7.)"""
    P = np.zeros((3, 2, 3))
    P[0, 0, 1] = P[0, 1, 2] = 1.0
    P[1, :, 1] = P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, [1, 0, 0], [False, True, True])
    cost = np.array([[1e6 + 0.1, 1e6 + 0.1], [0, 0], [0, 0]])
    xi = mg.Trajectory([0, 1], [0])
    sol = mg.soft_value_iteration(mdp, cost, horizon=1, temperature=1e-6)
    assert mg.trajectory_log_likelihood(mdp, sol, xi) == np.log(0.5)
    scores = mg.score_demonstrations(mdp, cost, [xi], horizon=1, temperature=1e-6)
    assert scores.log_likelihood[0] == np.log(0.5)


def test_step_surprise_of_a_forced_move_is_plus_zero():
    """A move with probability 1 has surprise 0.0, not -0.0."""
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = P[1, 0, 1] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[1, 0], terminal=[False, True])
    surprise = mg.step_surprise(mdp, np.zeros((2, 1)), mg.Trajectory([0, 1], [0]), horizon=1)
    assert surprise[0] == 0.0 and not np.signbit(surprise[0])


def test_gradient_diagnostics_hold_their_false_alarm_rate_with_few_demonstrations():
    """Demonstrations drawn from the model itself: every flag is a false alarm, and the
    family-wise rate must stay near alpha = 0.05.  Normal p-values with an estimated
    standard error flagged 11% of the sets of 10 demonstrations (21% of sets of 5)."""
    grid = mg.GridWorld.from_text("S..\n...\n..G", slip=0.2)
    rng = np.random.default_rng(0)
    features = rng.random((grid.n_states, 3))
    cost = features @ np.array([1.0, 0.5, 2.0])
    goal = np.where(grid.mdp.terminal, 0.0, 10.0)  # slip: a soft deadline, not +inf
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=6, terminal_cost=goal)
    runs, alarms = 600, 0
    for seed in range(runs):
        demos = mg.sample_trajectories(grid.mdp, sol, 10, rng=seed)
        diag = mg.gradient_diagnostics(
            grid.mdp, cost, features, demos, horizon=6, terminal_cost=goal
        )
        alarms += bool(diag.significant.any())
    rate = alarms / runs
    assert rate <= 0.05 + 3.0 * np.sqrt(0.05 * 0.95 / runs)  # 0.077


@pytest.mark.parametrize("temperature", [1.0, 0.0])
def test_scores_read_only_the_steps_they_need_and_get_the_same_bits(temperature):
    """score_demonstrations & co. keep Q, pi and V only at the demonstrations' own (t, s)
    (a 512 x 512 map needed 20 GB of (H, S, A) arrays): the numbers are those of the full
    solution, to the bit."""
    from maxent_grid import anomaly

    grid = mg.GridWorld.from_text("S..#\n.w..\n..wG", terrain_names={"w": "water"}, slip=0.2)
    cost = grid.cost({"water": 2.0, "step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=7)
    demos = mg.sample_trajectories(grid.mdp, sol, 25, rng=3)
    demos += [mg.Trajectory(xi.states[:2], xi.actions[:1]) for xi in demos[:3]]  # prefixes
    steps = anomaly._steps(grid.mdp, demos, 7)
    c_term = np.zeros(grid.n_states)
    full = anomaly._solve(grid.mdp, cost, 7, temperature, c_term)
    light = anomaly._solve(grid.mdp, cost, 7, temperature, c_term, steps)
    t, s = steps.time, steps.states
    np.testing.assert_array_equal(light.q_values[t, s], full.q_values[t, s])
    np.testing.assert_array_equal(light.policy[t, s], full.policy[t, s])
    ends = (steps.lengths, steps.last)
    np.testing.assert_array_equal(light.values[ends], full.values[ends])
    if temperature > 0:
        np.testing.assert_array_equal(
            light.log_partition[steps.first], full.log_partition[steps.first]
        )
        scores = mg.score_demonstrations(grid.mdp, cost, demos, horizon=7)
        reference = mg.trajectory_log_likelihood(grid.mdp, sol, demos)  # (own summation)
        np.testing.assert_allclose(scores.log_likelihood, reference, rtol=1e-14, atol=0)


# ------------------------------------------------------ review probe 2: flags and labels
NOT_FLAGS = ["False", "True", 2, -1, None, np.nan, [False]]  # 0 and 1 are flags


@pytest.mark.parametrize("value", NOT_FLAGS, ids=repr)
@pytest.mark.parametrize(
    ("name", "call"),
    [
        ("per_step", lambda v: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, per_step=v)),
        (
            "include_dynamics",
            lambda v: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=4, include_dynamics=v),
        ),
        (
            "include_dynamics",
            lambda v: an.score_demonstrations(
                GRID.mdp, COST, [GOOD], horizon=4, include_dynamics=v
            ),
        ),
        (
            "per_step",
            lambda v: an.fit_anomaly_detector(GRID.mdp, COST, [GOOD], horizon=4, per_step=v),
        ),
        (
            "include_dynamics",
            lambda v: an.fit_anomaly_detector(
                GRID.mdp, COST, [GOOD], horizon=4, include_dynamics=v
            ),
        ),
    ],
)
def test_flags_must_be_true_or_false(name, call, value):
    """``per_step="False"`` was truthy: the scores were silently divided by the length."""
    with pytest.raises(TypeError, match=rf"^{name} must be True or False, got "):
        call(value)


def test_numpy_booleans_are_flags():
    wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    for flag in (False, True):
        np.testing.assert_array_equal(
            an.anomaly_scores(GRID.mdp, COST, [GOOD, wet], horizon=4, per_step=np.bool_(flag)),
            an.anomaly_scores(GRID.mdp, COST, [GOOD, wet], horizon=4, per_step=flag),
        )
    detector = an.fit_anomaly_detector(
        GRID.mdp, COST, [GOOD, wet], horizon=4, include_dynamics=np.bool_(False)
    )
    assert detector.include_dynamics is False


@pytest.mark.parametrize(
    ("labels", "shown"),
    [(["no", "yes"], "'no'"), ([2, 0], "2"), ([np.nan, 1.0], "nan"), ([None, True], "None")],
)
def test_labels_are_booleans_or_zero_one(labels, shown):
    message = rf"^is_anomaly must be a boolean mask \(or 0/1 values\), got {shown}\.$"
    with pytest.raises(ValueError, match=message):
        an.anomaly_roc_auc([-1.0, -2.0], labels)


@pytest.mark.parametrize(
    "labels",
    [[False, True], [0, 1], [0.0, 1.0], np.array([False, True]), np.array([0, 1], np.uint8)],
    ids=repr,
)
def test_accepted_labels_give_the_same_auc(labels):
    assert an.anomaly_roc_auc([-1.0, -2.0], labels) == 1.0


@pytest.mark.parametrize(
    "call",
    [
        lambda: an.contamination_offset([True, False]),
        lambda: an.contamination_offset(np.array([True, False, True])),
        lambda: an.anomaly_roc_auc([True, False], [True, False]),
    ],
)
def test_booleans_are_not_scores(call):
    """``contamination_offset([True, False])`` returned a threshold of 0.1."""
    with pytest.raises(TypeError, match="^scores must hold numbers, got booleans"):
        call()


@pytest.mark.parametrize(
    ("i", "error", "match"),
    [
        ("a", TypeError, r"^i must be an integer, got str \('a'\)"),
        (True, TypeError, r"^i must be an integer, got bool \(True\)"),
        (1.5, TypeError, r"^i must be an integer, got float \(1\.5\)"),
        (1.0, TypeError, r"^i must be an integer, got float"),
        (2, ValueError, r"^i == 2, must lie in 0\.\.1"),
        (-1, ValueError, r"^i == -1, must lie in 0\.\.1"),
    ],
)
def test_for_trajectory_takes_an_integer_index(i, error, match):
    """``True`` and ``1.5`` silently selected demonstration 1; ``"a"`` gave int()'s message."""
    dev = an.axis_deviations(GRID, COST, [GOOD, GOOD], horizon=4)
    with pytest.raises(error, match=match):
        dev.for_trajectory(i)
    np.testing.assert_array_equal(dev.for_trajectory(np.int64(1)), dev.for_trajectory(1))


@pytest.mark.parametrize("n_demonstrations", [2, 3, 4, 6, 10, 40])
def test_critical_value_is_the_threshold_of_the_t_test(n_demonstrations):
    """``|z| > critical_value`` exactly when ``p_value < alpha / d``: Student's t on N - 1
    degrees of freedom, Bonferroni over the d features."""
    from scipy import stats

    wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    demos = [wet] * (n_demonstrations - 1) + [GOOD]
    diag = an.gradient_diagnostics(GRID.mdp, COST, GRID.features, demos, horizon=4, alpha=0.1)
    d = len(diag.feature_names)
    assert diag.degrees_of_freedom == n_demonstrations - 1
    expected = stats.t.isf(0.1 / (2 * d), n_demonstrations - 1)
    assert diag.critical_value == pytest.approx(expected, rel=1e-12)
    assert diag.critical_value > stats.norm.isf(0.1 / (2 * d))  # wider than the normal one
    for z in (0.5, 0.999, 1.001, 2.0):
        p = 2.0 * stats.t.sf(z * diag.critical_value, n_demonstrations - 1)
        assert (p < diag.alpha / d) == (z > 1.0)


# --------------------------------------------------------------------- huge horizons
HUGE = 2**50  # under int64, far beyond any backward pass that could finish


@pytest.mark.parametrize(
    "call",
    [
        lambda h: an.score_demonstrations(GRID.mdp, COST, [GOOD], horizon=h),
        lambda h: an.anomaly_scores(GRID.mdp, COST, [GOOD], horizon=h),
        lambda h: an.step_surprise(GRID.mdp, COST, GOOD, horizon=h),
        lambda h: an.axis_deviations(GRID, COST, [GOOD], horizon=h),
        lambda h: an.fit_anomaly_detector(GRID.mdp, COST, [GOOD, GOOD], horizon=h),
        lambda h: an.gradient_diagnostics(GRID.mdp, COST, GRID.features, [GOOD] * 2, horizon=h),
        lambda h: an.forecast_goals(GRID.mdp, COST, GOOD, [8, 2], horizon=h),
        lambda h: an.forecast_visitation(GRID.mdp, COST, GOOD, [8, 2], horizon=h),
    ],
)
def test_huge_horizons_are_refused_with_the_work_they_need(call):
    match = rf"horizon == {HUGE} is too large: the backward pass makes {HUGE} backups of"
    with pytest.raises(ValueError, match=match):
        call(HUGE)


def test_horizons_whose_solution_does_not_fit_in_memory_state_the_memory():
    horizon = 4 * 10**11  # 36 entries per step: under the work limit, ~236 TB to keep
    match = (
        rf"^horizon == {horizon} is too large: keeping the values, Q-values and policy of "
        rf"every step \(\d+ float64 numbers per step, for {horizon + 1} steps\) would need "
        r"2\d\d TiB, more than the .* of memory and swap this (machine|container \(its control "
        r"group\)) allows \(or than is free\); "
        r"use a smaller horizon\.$"
    )
    with pytest.raises(ValueError, match=match):
        an.fit_anomaly_detector(GRID.mdp, COST, [GOOD, GOOD], horizon=horizon)
    # (gradient_diagnostics keeps one step of the solution at a time, sampled or not: it
    # has only the work limit, tested with HUGE above)
    with pytest.raises(ValueError, match="the values of every goal"):
        an.forecast_visitation(GRID.mdp, COST, GOOD, [8, 2], horizon=10**11)


def test_large_feasible_horizons_still_work():
    horizon = 20_000  # short demonstrations, long model horizon: the compact solve
    scores = an.score_demonstrations(GRID.mdp, COST, [GOOD], horizon=horizon)
    assert scores.horizon == horizon and np.isfinite(scores.log_likelihood).all()
    prefix = mg.Trajectory([0, 1, 2], [1, 1])
    post = an.forecast_goals(GRID.mdp, COST, prefix, [8, 2], horizon=2_000)
    assert post.sum() == pytest.approx(1.0)


def test_exact_gradient_diagnostics_keep_no_solution(monkeypatch):
    """The exact expectations and the model's variances need each pi_t once, backward:
    the (H, S, A) solution is not kept (27 GiB at 512 x 512, H = 1024, was refused), so a
    memory limit below it refuses only the sampled form, which samples from it."""
    from maxent_grid import _validation

    grid = mg.GridWorld.from_text("S.....\n......\n.....G")
    cost, horizon = grid.cost({"step_length": 1.0}), 8
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=horizon)
    demos = mg.sample_trajectories(grid.mdp, sol, 20, rng=0)
    full = an.gradient_diagnostics(grid.mdp, cost, grid.features, demos, horizon=horizon)
    kept = 8 * (horizon + 1) * grid.n_states * (2 * grid.mdp.n_actions + 1)
    monkeypatch.setattr(_validation, "memory_limit", lambda: kept // 2)
    small = an.gradient_diagnostics(grid.mdp, cost, grid.features, demos, horizon=horizon)
    np.testing.assert_array_equal(small.z, full.z)
    np.testing.assert_array_equal(small.model_standard_error, full.model_standard_error)
    # the sampled form samples from the full solution where it fits SAMPLE_SOLUTION_BUDGET,
    # else from checkpointed policies: the same paths, the same result
    kw = dict(horizon=horizon, n_samples=3, rng=5)
    monkeypatch.undo()
    sampled = an.gradient_diagnostics(grid.mdp, cost, grid.features, demos, **kw)
    monkeypatch.setattr(an, "SAMPLE_SOLUTION_BUDGET", 0)
    calls = []
    original = an.sample_from_cost
    monkeypatch.setattr(
        an, "sample_from_cost", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    checkpointed = an.gradient_diagnostics(grid.mdp, cost, grid.features, demos, **kw)
    assert calls  # one call per start state
    np.testing.assert_array_equal(checkpointed.differences, sampled.differences)
    np.testing.assert_array_equal(checkpointed.z, sampled.z)
