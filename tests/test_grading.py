"""The autograder checks of maxent_grid.grading, graded on answers students would write.

For every exercise: an independent numpy solution scores full marks, a blank function (the
student version's ``raise NotImplementedError()``) scores zero with the "not implemented"
message, and typical wrong answers get partial credit with the right diagnosis.  Then the
checker's contract: it never crashes on a raising or ill-typed function, it captures
warnings (nbgrader gives zero to a cell that writes to stderr), it is deterministic and
fast, its inputs are protected from a function that modifies them, and its reference for a
LEARCH round is the library's own MaxEnt-LEARCH.
"""

from __future__ import annotations

import re
import time

import numpy as np
import pytest
from scipy.special import logsumexp

import maxent_grid as mg
from maxent_grid import grading
from maxent_grid.irl import LinearLeastSquares, RegressionTree


# ------------------------------------------------------------ independent solutions
def combination_gap(p, q, outcome_features, coefficients):
    return float((p @ outcome_features - q @ outcome_features) @ coefficients)


def maxent_distribution(outcome_features, weights):
    log_weights = -(outcome_features @ weights)
    log_weights -= log_weights.max()
    weights_ = np.exp(log_weights)
    return weights_ / weights_.sum()


def nll_and_gradient(outcome_features, weights, observed):
    cost = outcome_features @ weights
    log_z = logsumexp(-cost)
    p = np.exp(-cost - log_z)
    empirical = outcome_features[observed].mean(axis=0)
    return float(cost[observed].mean() + log_z), empirical - p @ outcome_features


def softmin_backup(q_values, temperature):
    q = np.asarray(q_values, dtype=float)
    row_min = q.min(axis=1)
    finite = np.isfinite(row_min)
    if temperature == 0:
        best = (q == row_min[:, None]) & finite[:, None]
        return row_min, best / np.maximum(best.sum(axis=1, keepdims=True), 1)
    shift = np.where(finite, row_min, 0.0)
    weights = np.exp(-(q - shift[:, None]) / temperature)
    total = weights.sum(axis=1)
    with np.errstate(divide="ignore"):
        values = shift - temperature * np.log(total)
    return values, weights / np.where(total > 0, total, 1.0)[:, None]


def expected_next(P, values):
    with np.errstate(invalid="ignore"):
        return np.where(P > 0, P * values, 0.0).sum(axis=-1)


def soft_backup(P, cost, next_values, temperature, terminal):
    q_values = cost + expected_next(P, next_values)
    values, policy = softmin_backup(q_values, temperature)
    values[terminal] = next_values[terminal]
    policy[terminal] = 0.0
    q_values[terminal] = np.inf
    return values, q_values, policy


def forward_step(P, distribution, policy, terminal):
    rho = distribution[:, None] * policy
    rho[terminal] = 0.0
    return np.einsum("sa,sat->t", rho, P) + np.where(terminal, distribution, 0.0)


def soft_policies(P, cost, horizon, terminal, temperature=1.0):
    values = np.zeros(P.shape[0])
    policies = []
    for _ in range(horizon):
        values, _, policy = soft_backup(P, cost, values, temperature, terminal)
        policies.append(policy)
    return values, policies[::-1]


def start_distribution(demonstrations, n_states):
    dist = np.zeros(n_states)
    for xi in demonstrations:
        dist[xi.states[0]] += 1.0 / len(demonstrations)
    return dist


def expected_counts(P, features, policies, start, terminal):
    dist, total = start, 0.0
    for policy in policies:
        total = total + np.einsum("sa,sad->d", dist[:, None] * policy, features)
        dist = forward_step(P, dist, policy, terminal)
    return total


def empirical_counts(features, demonstrations):
    return np.mean([features[xi.states[:-1], xi.actions].sum(axis=0) for xi in demonstrations], 0)


def maxent_gradient(P, features, demonstrations, weights, horizon, terminal):
    _, policies = soft_policies(P, features @ weights, horizon, terminal)
    start = start_distribution(demonstrations, P.shape[0])
    expected = expected_counts(P, features, policies, start, terminal)
    return empirical_counts(features, demonstrations) - expected


def visits(P, cost, demonstrations, horizon, terminal, start=None):
    n_states, n_actions = P.shape[:2]
    _, policies = soft_policies(P, np.repeat(cost[:, None], n_actions, 1), horizon, terminal)
    dist = start_distribution(demonstrations, n_states) if start is None else start
    model = np.zeros(n_states)
    for policy in policies:
        model += (dist[:, None] * policy).sum(axis=1)
        dist = forward_step(P, dist, policy, terminal)
    demo = np.zeros(n_states)
    for xi in demonstrations:
        np.add.at(demo, xi.states[:-1], 1.0 / len(demonstrations))
    return model, demo


def learch_round(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    model, demo = visits(P, cost, demonstrations, horizon, terminal)
    n_states = P.shape[0]
    X = np.vstack([features, features])
    y = np.concatenate([np.ones(n_states), -np.ones(n_states)])
    regressor.fit(X, y, sample_weight=np.concatenate([model, demo]))
    return cost + step_size * regressor.predict(features)


def log_likelihood(P, cost, trajectory, horizon, temperature, terminal):
    values, _ = soft_policies(P, cost, horizon, terminal, temperature)
    path_cost = cost[trajectory.states[:-1], trajectory.actions].sum()
    return float(-path_cost / temperature + values[trajectory.states[0]] / temperature)


# --------------------------------------------------------------- typical wrong answers
def gap_swapped(p, q, outcome_features, coefficients):
    return float((q @ outcome_features - p @ outcome_features) @ coefficients)


def gap_without_coefficients(p, q, outcome_features, coefficients):
    return float((p @ outcome_features - q @ outcome_features).sum())


def distribution_cost_sign(outcome_features, weights):
    log_weights = outcome_features @ weights
    log_weights -= log_weights.max()
    return np.exp(log_weights) / np.exp(log_weights).sum()


def distribution_naive(outcome_features, weights):
    unnormalised = np.exp(-(outcome_features @ weights))
    return unnormalised / unnormalised.sum()


def gradient_swapped(outcome_features, weights, observed):
    nll, gradient = nll_and_gradient(outcome_features, weights, observed)
    return nll, -gradient


def nll_summed(outcome_features, weights, observed):
    cost = outcome_features @ weights
    log_z = logsumexp(-cost)
    p = np.exp(-cost - log_z)
    return (
        float(cost[observed].sum() + log_z),
        outcome_features[observed].sum(axis=0) - p @ outcome_features,
    )


def softmin_hard_min(q_values, temperature):
    return softmin_backup(q_values, 0.0)


def softmin_unit_temperature(q_values, temperature):
    return softmin_backup(q_values, 1.0 if temperature > 0 else 0.0)


def softmin_naive(q_values, temperature):
    if temperature == 0:
        return softmin_backup(q_values, 0.0)
    weights = np.exp(-np.asarray(q_values) / temperature)
    total = weights.sum(axis=1)
    return -temperature * np.log(total), weights / total[:, None]


def softmin_unnormalised_policy(q_values, temperature):
    values, policy = softmin_backup(q_values, temperature)
    if temperature == 0:
        return values, policy
    return values, np.exp(-np.asarray(q_values) / temperature)


def backup_hard_min(P, cost, next_values, temperature, terminal):
    return soft_backup(P, cost, next_values, 0.0, terminal)


def backup_without_terminal(P, cost, next_values, temperature, terminal):
    q_values = cost + expected_next(P, next_values)
    values, policy = softmin_backup(q_values, temperature)
    return values, q_values, policy


def backup_naive_expectation(P, cost, next_values, temperature, terminal):
    q_values = cost + np.einsum("sat,t->sa", P, next_values)
    values, policy = softmin_backup(q_values, temperature)
    values[terminal] = next_values[terminal]
    policy[terminal] = 0.0
    return values, q_values, policy


def step_without_terminal(P, distribution, policy, terminal):
    return np.einsum("s,sa,sat->t", distribution, policy, P)


def step_transposed(P, distribution, policy, terminal):
    rho = distribution[:, None] * policy
    return np.einsum("sa,tas->t", rho, P) + np.where(terminal, distribution, 0.0)


def step_without_policy(P, distribution, policy, terminal):
    moved = np.einsum("s,sat->t", np.where(terminal, 0.0, distribution), P)
    return moved + np.where(terminal, distribution, 0.0)


def gradient_expected_minus_empirical(P, features, demonstrations, weights, horizon, terminal):
    return -maxent_gradient(P, features, demonstrations, weights, horizon, terminal)


def gradient_summed(P, features, demonstrations, weights, horizon, terminal):
    _, policies = soft_policies(P, features @ weights, horizon, terminal)
    start = start_distribution(demonstrations, P.shape[0])
    expected = expected_counts(P, features, policies, start, terminal)
    return len(demonstrations) * empirical_counts(features, demonstrations) - expected


def gradient_uniform_start(P, features, demonstrations, weights, horizon, terminal):
    _, policies = soft_policies(P, features @ weights, horizon, terminal)
    start = np.where(terminal, 0.0, 1.0) / np.sum(~terminal)
    expected = expected_counts(P, features, policies, start, terminal)
    return empirical_counts(features, demonstrations) - expected


def learch_reversed(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    new = learch_round(P, features, demonstrations, cost, horizon, terminal, step_size, regressor)
    return 2 * cost - new


def learch_no_step(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    return learch_round(P, features, demonstrations, cost, horizon, terminal, 1.0, regressor)


def learch_unweighted(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    model, demo = visits(P, cost, demonstrations, horizon, terminal)
    X = np.vstack([features[model > 0], features[demo > 0]])
    y = np.concatenate([np.ones(int((model > 0).sum())), -np.ones(int((demo > 0).sum()))])
    regressor.fit(X, y, sample_weight=np.ones(len(y)))
    return cost + step_size * regressor.predict(features)


def learch_least_squares(P, features, demonstrations, cost, horizon, terminal, step_size, _):
    """Ignores the regressor it is given (one-hot terrain cannot tell the two apart)."""
    return learch_round(
        P, features, demonstrations, cost, horizon, terminal, step_size, LinearLeastSquares()
    )


def ll_without_log_z(P, cost, trajectory, horizon, temperature, terminal):
    return float(-cost[trajectory.states[:-1], trajectory.actions].sum() / temperature)


def ll_unit_temperature(P, cost, trajectory, horizon, temperature, terminal):
    return log_likelihood(P, cost, trajectory, horizon, 1.0, terminal)


def ll_log_z_of_state_zero(P, cost, trajectory, horizon, temperature, terminal):
    values, _ = soft_policies(P, cost, horizon, terminal, temperature)
    path_cost = cost[trajectory.states[:-1], trajectory.actions].sum()
    return float(-path_cost / temperature + values[0] / temperature)


def nll_summed_fully(outcome_features, weights, observed):
    nll, gradient = nll_and_gradient(outcome_features, weights, observed)
    return len(observed) * nll, len(observed) * gradient


def softmin_transposed_policy(q_values, temperature):
    values, policy = softmin_backup(q_values, temperature)
    return values, policy.T


def step_uniform_policy(P, distribution, policy, terminal):
    return forward_step(P, distribution, np.full_like(policy, 1.0 / policy.shape[1]), terminal)


def gradient_n_times(P, features, demonstrations, weights, horizon, terminal):
    n = len(demonstrations)
    return n * maxent_gradient(P, features, demonstrations, weights, horizon, terminal)


def gradient_uniform_over_all_states(P, features, demonstrations, weights, horizon, terminal):
    _, policies = soft_policies(P, features @ weights, horizon, terminal)
    start = np.full(P.shape[0], 1.0 / P.shape[0])
    expected = expected_counts(P, features, policies, start, terminal)
    return empirical_counts(features, demonstrations) - expected


def ll_horizon_plus_one(P, cost, trajectory, horizon, temperature, terminal):
    return log_likelihood(P, cost, trajectory, horizon + 1, temperature, terminal)


def ll_cost_not_tempered(P, cost, trajectory, horizon, temperature, terminal):
    values, _ = soft_policies(P, cost, horizon, terminal, temperature)
    path_cost = cost[trajectory.states[:-1], trajectory.actions].sum()
    return float(-path_cost + values[trajectory.states[0]] / temperature)


def ll_log_z_undivided(P, cost, trajectory, horizon, temperature, terminal):
    values, _ = soft_policies(P, cost, horizon, terminal, temperature)
    path_cost = cost[trajectory.states[:-1], trajectory.actions].sum()
    return float(-path_cost / temperature + values[trajectory.states[0]])


def softmin_ties_not_split(q_values, temperature):
    if temperature != 0:
        return softmin_backup(q_values, temperature)
    values, _ = softmin_backup(q_values, 0.0)
    q = np.asarray(q_values, dtype=float)
    policy = np.zeros_like(q)
    live = np.isfinite(values)
    policy[np.flatnonzero(live), np.argmin(q[live], axis=1)] = 1.0
    return values, policy


def nll_log_z_added(outcome_features, weights, observed):
    nll, gradient = nll_and_gradient(outcome_features, weights, observed)
    costs = (outcome_features @ weights)[observed]
    log_z = nll - costs.mean()
    return costs.mean() - log_z, gradient


def backup_terminal_value_zero(P, cost, next_values, temperature, terminal):
    values, q_values, policy = soft_backup(P, cost, next_values, temperature, terminal)
    values = np.where(terminal, 0.0, values)
    return values, q_values, policy


def gradient_horizon_of_the_demonstrations(P, features, demonstrations, weights, _, terminal):
    horizon = max(len(xi) for xi in demonstrations)
    return maxent_gradient(P, features, demonstrations, weights, horizon, terminal)


def ll_horizon_of_the_path(P, cost, trajectory, horizon, temperature, terminal):
    return log_likelihood(P, cost, trajectory, len(trajectory.actions), temperature, terminal)


EXERCISES = {
    "combination_gap": (
        grading.check_combination_gap,
        combination_gap,
        [(gap_swapped, "gap_sign"), (gap_without_coefficients, "forgot_coefficients")],
    ),
    "exponential_family": (
        grading.check_exponential_family,
        maxent_distribution,
        [(distribution_cost_sign, "cost_sign"), (distribution_naive, "overflow")],
    ),
    "likelihood_gradient": (
        grading.check_likelihood_gradient,
        nll_and_gradient,
        [
            (gradient_swapped, "gradient_sign"),
            (nll_summed, "sum_not_mean"),
            (nll_summed_fully, "sum_not_mean"),
        ],
    ),
    "softmin_backup": (
        grading.check_softmin_backup,
        softmin_backup,
        [
            (softmin_hard_min, "hard_min"),
            (softmin_unit_temperature, "temperature_ignored"),
            (softmin_naive, "overflow"),
            (softmin_unnormalised_policy, "policy_not_normalised"),
            (softmin_transposed_policy, "wrong_axis"),
            (softmin_ties_not_split, "temperature_zero"),
        ],
    ),
    "soft_backup": (
        grading.check_soft_backup,
        soft_backup,
        [
            (backup_hard_min, "hard_min"),
            (backup_without_terminal, "forgot_terminal"),
            (backup_naive_expectation, "zero_times_inf"),
            (backup_terminal_value_zero, "forgot_terminal"),
        ],
    ),
    "forward_step": (
        grading.check_forward_step,
        forward_step,
        [
            (step_without_terminal, "forgot_terminal"),
            (step_transposed, "transposed_P"),
            (step_without_policy, "policy_ignored"),
            (step_uniform_policy, "policy_ignored"),
        ],
    ),
    "maxent_gradient": (
        grading.check_maxent_gradient,
        maxent_gradient,
        [
            (gradient_expected_minus_empirical, "gradient_sign"),
            (gradient_summed, "sum_not_mean"),
            (gradient_uniform_start, "wrong_start"),
            (gradient_n_times, "sum_not_mean"),
            (gradient_uniform_over_all_states, "wrong_start"),
            (gradient_horizon_of_the_demonstrations, "horizon"),
        ],
    ),
    "learch_round": (
        grading.check_learch_round,
        learch_round,
        [
            (learch_reversed, "learch_sign"),
            (learch_no_step, "learch_no_step"),
            (learch_unweighted, "learch_unweighted"),
            (learch_least_squares, "learch_regressor"),
        ],
    ),
    "log_likelihood": (
        grading.check_log_likelihood,
        log_likelihood,
        [
            (ll_without_log_z, "forgot_log_z"),
            (ll_unit_temperature, "temperature_ignored"),
            (ll_log_z_of_state_zero, "wrong_start_state"),
            (ll_horizon_plus_one, "horizon"),
            (ll_horizon_of_the_path, "horizon"),
            (ll_cost_not_tempered, "temperature_one_term"),
            (ll_log_z_undivided, "temperature_one_term"),
        ],
    ),
}

WRONG = [
    pytest.param(name, wrong, key, id=f"{name}-{wrong.__name__}")
    for name, (_, _, wrongs) in EXERCISES.items()
    for wrong, key in wrongs
]


def not_implemented(*args):
    # YOUR CODE HERE
    raise NotImplementedError()


# ------------------------------------------------------------------ the three grades
@pytest.mark.parametrize("name", list(EXERCISES))
def test_solution_scores_full_marks(name):
    check, solution, _ = EXERCISES[name]
    result = check(solution)
    assert result.passed, result.report()
    assert result.score == result.max_score == len(grading.case_names(check)) >= 5
    assert result.diagnoses == ()
    assert result.feedback[-1] == grading.MSG_ALL_PASSED.format(function=_function_name(check))


@pytest.mark.parametrize("name", list(EXERCISES))
def test_blank_student_version_scores_zero_with_a_helpful_message(name):
    check, _, _ = EXERCISES[name]
    result = check(not_implemented)
    assert result.score == 0 and not result.passed
    assert result.feedback[-1] == grading.MSG_NOT_IMPLEMENTED.format(function=_function_name(check))
    assert all(case.error_type == "NotImplementedError" for case in result.cases)


@pytest.mark.parametrize(("name", "wrong", "key"), WRONG)
def test_typical_wrong_answer_gets_partial_credit_and_the_right_diagnosis(name, wrong, key):
    check, _, _ = EXERCISES[name]
    result = check(wrong)
    print(result.report())
    assert 0 < result.score < result.max_score
    assert result.diagnoses[0] == key  # named first: "Likely mistake"
    assert any(explanation_of(name, key) in line for line in result.feedback)
    # each failed case says what was expected and what came back
    for case in result.cases:
        if not case.passed:
            assert case.name in case.message


@pytest.mark.parametrize(
    ("name", "wrong", "key"),
    [
        ("softmin_backup", softmin_hard_min, "hard_min"),
        ("soft_backup", backup_without_terminal, "forgot_terminal"),
        ("forward_step", step_without_terminal, "forgot_terminal"),
        ("maxent_gradient", gradient_expected_minus_empirical, "gradient_sign"),
        ("log_likelihood", ll_unit_temperature, "temperature_ignored"),
    ],
)
def test_the_named_mistake_is_the_most_likely_one(name, wrong, key):
    check, _, _ = EXERCISES[name]
    result = check(wrong)
    assert result.diagnoses[0] == key
    assert grading.MSG_LIKELY.format(key=key, explanation=grading.DIAGNOSES[key]) in result.feedback


def test_a_mass_losing_forward_step_is_told_mass_is_not_conserved():
    result = grading.check_forward_step(step_without_terminal)
    assert "mass_not_conserved" in result.diagnoses
    failed = {case.name: case for case in result.cases if not case.passed}
    assert set(failed) == {
        "mass at the goal stays",
        "slippery grid with a goal",
    }


def softmin_by_the_formula(q_values, temperature):
    """The exercise's formula taken literally: ``V`` from the shifted log-sum-exp, then
    ``pi = exp((V - Q) / tau)`` (not the normalised weights)."""
    if temperature == 0:
        return softmin_backup(q_values, 0.0)
    q = np.asarray(q_values, dtype=float)
    row_min = q.min(axis=1)
    finite = np.isfinite(row_min)
    shift = np.where(finite, row_min, 0.0)
    with np.errstate(divide="ignore"):
        values = shift - temperature * np.log(
            np.exp(-(q - shift[:, None]) / temperature).sum(axis=1)
        )
    with np.errstate(invalid="ignore"):
        policy = np.where(finite[:, None], np.exp((values[:, None] - q) / temperature), 0.0)
    return values, policy


def test_softmin_by_the_taught_formula_gets_full_marks():
    """At costs 1e6 and temperature 1e-3, ``exp((V - Q) / tau)`` carries the rounding of
    ``Q`` magnified by ``1 / tau`` (about 3e-8 in the policy): still a correct answer."""
    values, policy = softmin_by_the_formula(1e6 + np.array([[0.0, 1e-3]]), 1e-3)
    _, reference = softmin_backup(1e6 + np.array([[0.0, 1e-3]]), 1e-3)
    assert 1e-8 < np.abs(policy - reference).max() < 1e-7  # the case this test is about
    result = grading.check_softmin_backup(softmin_by_the_formula)
    assert result.passed, result.report()
    assert result.score == result.max_score


def test_naive_softmin_names_each_edge_case():
    result = grading.check_softmin_backup(softmin_naive)
    by_name = {case.name: case for case in result.cases}
    assert "inf_row" in by_name["forbidden actions (+inf)"].diagnoses
    assert "overflow" in by_name["low temperature, large costs"].diagnoses
    assert by_name["two actions, temperature 1"].passed


def test_expected_and_received_values_are_in_the_message():
    result = grading.check_softmin_backup(softmin_hard_min, cases="two actions, temperature 1")
    (case,) = result.cases
    mismatch = grading.MSG_MISMATCH.format(
        name="values",
        index="[0]",
        got="0",
        expected=f"{-np.log(1 + 1 / 3):.6g}",
        rtol=1e-6,
        atol=1e-9,
    )
    assert case.message.startswith(
        grading.MSG_CASE_FAILED.format(case="two actions, temperature 1", details=mismatch)
    )


def test_numbers_that_agree_to_six_digits_are_shown_with_more():
    result = grading.check_softmin_backup(softmin_hard_min, cases="low temperature, large costs")
    assert "values[0] is 1000000, expected 999999.999687" in result.cases[0].message


# ------------------------------------------------------------------ never crash
def raises_index_error(*args):
    return np.zeros(2)[5]


@pytest.mark.parametrize("name", list(EXERCISES))
def test_a_raising_function_scores_zero_with_the_exception_named(name):
    check, _, _ = EXERCISES[name]
    result = check(raises_index_error)
    assert result.score == 0
    assert all(case.error_type == "IndexError" for case in result.cases)
    assert any("raised IndexError" in line for line in result.feedback)


@pytest.mark.parametrize("name", list(EXERCISES))
def test_an_unfinished_otter_prompt_returning_none_is_not_implemented(name):
    check, _, _ = EXERCISES[name]

    def unfinished(*args): ...  # what Otter leaves in place of the solution

    result = check(unfinished)
    assert result.score == 0
    assert result.feedback[-1] == grading.MSG_NOT_IMPLEMENTED.format(function=_function_name(check))


def test_a_wrong_return_structure_is_explained():
    result = grading.check_softmin_backup(lambda q, tau: np.min(q, axis=1))
    assert result.score == 0
    assert "must return a tuple (values, policy)" in result.cases[0].message


def test_a_wrong_shape_is_explained():
    result = grading.check_softmin_backup(
        lambda q, tau: softmin_backup(np.asarray(q).T, tau)[0:1] + (np.ones(3),)
    )
    assert result.score == 0
    assert "has shape" in result.cases[0].message


def test_reducing_over_the_wrong_axis_is_diagnosed():
    def wrong_axis(q_values, temperature):
        values, policy = softmin_backup(np.asarray(q_values).T, temperature)
        return values, policy.T

    result = grading.check_softmin_backup(wrong_axis)
    assert "wrong_axis" in result.diagnoses


def softmin_softmax(q_values, temperature):
    q = np.asarray(q_values, dtype=float)
    if temperature == 0:
        return softmin_backup(-q, 0.0)
    values = temperature * logsumexp(q / temperature, axis=1)
    return values, np.exp((q - values[:, None]) / temperature)


def backup_transposed(P, cost, next_values, temperature, terminal):
    return soft_backup(np.transpose(P, (2, 1, 0)), cost, next_values, temperature, terminal)


@pytest.mark.parametrize(
    ("check", "wrong", "key"),
    [
        (grading.check_softmin_backup, softmin_softmax, "max_instead_of_min"),
        (grading.check_soft_backup, backup_transposed, "transposed_P"),
    ],
)
def test_other_mistakes_are_named(check, wrong, key):
    result = check(wrong)
    assert not result.passed and key in result.diagnoses


def test_not_a_function_scores_zero():
    result = grading.check_forward_step(np.zeros(3))
    assert result.score == 0
    assert result.feedback[1] == grading.MSG_NOT_CALLABLE.format(
        function="forward_step", type="ndarray"
    )


def test_unknown_case_names_raise_for_the_instructor():
    with pytest.raises(ValueError, match="is not a case of softmin_backup"):
        grading.check_softmin_backup(softmin_backup, cases=["no such case"])
    with pytest.raises(ValueError, match="is not a check"):
        grading.case_names("no_such_check")


def test_warnings_are_captured_and_reported_not_raised(capsys):
    # the suite runs with filterwarnings=error: a leaked warning would fail this test
    result = grading.check_exponential_family(distribution_naive)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""
    assert any("RuntimeWarning" in case.message for case in result.cases if not case.passed)


def test_a_function_that_modifies_its_inputs_changes_nothing():
    def destructive(q_values, temperature):
        values, policy = softmin_backup(q_values, temperature)
        q_values[...] = 0.0
        return values, policy

    first = grading.check_softmin_backup(destructive)
    second = grading.check_softmin_backup(softmin_backup)
    assert first.passed and second.passed


def test_checks_are_deterministic():
    for check, solution, wrongs in EXERCISES.values():
        assert check(wrongs[0][0]) == check(wrongs[0][0])
        assert check(solution) == check(solution)


@pytest.mark.parametrize("name", list(EXERCISES))
def test_each_check_runs_from_a_cold_start(name):
    # The "< 1 s per check" target is measured, not asserted (benchmarks/grading_speed.py
    # prints it); here the cold start must give the same scores as a warm one.
    check, solution, wrongs = EXERCISES[name]
    warm = (check(solution).score, check(wrongs[0][0]).score)
    grading._SPECS[name].battery.cache_clear()
    start = time.perf_counter()
    cold = (check(solution).score, check(wrongs[0][0]).score)
    print(f"{name}: {time.perf_counter() - start:.3f} s from a cold start")
    assert cold == warm


def test_per_case_selection_and_helpers():
    names = grading.case_names("forward_step")
    one = grading.check_forward_step(step_without_terminal, cases=[names[0]])
    assert one.passed and one.max_score == 1
    bad = grading.check_forward_step(step_without_terminal, cases="mass at the goal stays")
    assert not bad.passed
    with pytest.raises(AssertionError, match="mass at the goal stays"):
        bad.assert_passed()
    one.assert_passed()
    full = grading.check_forward_step(step_without_terminal)
    assert full.scaled(12) == pytest.approx(12 * full.score / full.max_score)
    assert str(full) == full.report() == "\n".join(full.feedback)


# ----------------------------------------------------------- the references
def test_learch_round_reference_is_the_librarys_first_round():
    (case,) = grading._SPECS["learch_round"].battery()[1:2]
    P, features, demos, cost, horizon, terminal, step, regressor = case.args
    assert np.all(cost == 1.0)
    grid_mdp = mg.TabularMDP.from_dense(
        P, initial=start_distribution(demos, len(P)), terminal=terminal
    )
    fit = mg.fit_maxent_learch(
        grid_mdp,
        features,
        list(demos),
        horizon=horizon,
        regressor=RegressionTree(max_depth=2),
        n_rounds=1,
        step_size=step,
        base_cost=1.0,
        tol=0.0,
    )
    ours = learch_round(
        P, features, demos, np.array(cost), horizon, terminal, step, RegressionTree(max_depth=2)
    )
    np.testing.assert_allclose(fit.cost, ours, rtol=1e-10)
    assert grading.check_learch_round(learch_round, cases=case.name).passed


def test_the_library_functions_pass_their_own_checks():
    assert grading.check_softmin_backup(mg.softmin_policy).passed


def _function_name(check):
    return grading._SPECS[check.__name__.removeprefix("check_")].function


def explanation_of(name, key):
    """The explanation of ``key`` as the check of exercise ``name`` words it."""
    return grading.CHECK_DIAGNOSES.get(name, {}).get(key, grading.DIAGNOSES[key])


# ------------------------------------------------------ review probe (session 7)
def test_a_correct_answer_that_writes_to_stderr_keeps_its_marks_and_is_told_why():
    """nbgrader scores a cell that writes to stderr 0, while the report said "all cases
    passed": the check now captures the student's stderr and says what would happen."""
    import logging
    import sys

    def noisy(*args):
        print("debug", file=sys.stderr)
        logging.warning("still here")
        return combination_gap(*args)

    result = grading.check_combination_gap(noisy)
    assert result.passed and result.score == result.max_score
    assert any("wrote to stderr ('debug')" in line for line in result.feedback)
    assert grading.check_combination_gap(combination_gap).feedback[-1].startswith("All")


def test_sys_exit_does_not_escape_the_check():
    import sys

    result = grading.check_combination_gap(lambda *args: sys.exit(3))
    assert result.score == 0
    assert all(case.error_type == "SystemExit" for case in result.cases)
    assert "called sys.exit() (SystemExit 3)" in result.cases[0].message


def _endless(*args):
    """A student function that never returns."""
    while True:
        time.sleep(0.01)


def test_an_endless_loop_is_stopped_at_the_time_limit(monkeypatch):
    monkeypatch.setattr(grading, "CASE_TIME_LIMIT", 0.2)

    result = grading.check_combination_gap(
        _endless, cases=grading.case_names("combination_gap")[:1]
    )
    assert result.score == 0 and result.cases[0].error_type == "TimedOut"
    assert "ran for more than 0.2 s" in result.cases[0].message


def test_a_loop_that_swallows_exceptions_is_stopped_too(monkeypatch):
    """The timer's exception was an Exception: ``except Exception: pass`` swallowed it and
    the check never returned."""
    monkeypatch.setattr(grading, "CASE_TIME_LIMIT", 0.2)

    def stubborn(*args):
        while True:
            try:
                time.sleep(0.01)
            except Exception:
                pass

    result = grading.check_combination_gap(
        stubborn, cases=grading.case_names("combination_gap")[:1]
    )
    assert result.cases[0].error_type == "TimedOut"


def test_a_check_stops_within_its_time_budget(monkeypatch):
    monkeypatch.setattr(grading, "CASE_TIME_LIMIT", 0.2)
    monkeypatch.setattr(grading, "CHECK_TIME_LIMIT", 0.3)

    names = grading.case_names("combination_gap")[:3]
    result = grading.check_combination_gap(_endless, cases=names)
    assert [c.error_type for c in result.cases] == ["TimedOut"] * 3
    assert "not run: the earlier cases used up the 0.3 s" in result.cases[2].message


@pytest.mark.parametrize(
    ("wrap", "match"),
    [
        (lambda value: np.array([value + 5j]), "has complex values"),
        (lambda value: str(value), "is a str, not an array of numbers"),
    ],
)
def test_complex_and_text_answers_are_not_converted_into_marks(wrap, match):
    """A complex result lost its imaginary part (and the warning), a str was parsed."""
    result = grading.check_combination_gap(lambda *args: wrap(combination_gap(*args)))
    assert result.score == 0
    assert match in result.cases[0].message


def test_an_empty_case_list_is_an_error():
    with pytest.raises(ValueError, match="cases is empty"):
        grading.check_combination_gap(combination_gap, cases=[])


def test_a_float32_answer_is_told_to_use_float64():
    """It failed the low-temperature case with the unrelated diagnosis hard_min."""

    def in_float32(q_values, temperature):
        values, policy = softmin_backup(q_values, temperature)
        return np.float32(values), np.float32(policy)

    result = grading.check_softmin_backup(in_float32)
    failed = [case for case in result.cases if not case.passed]
    assert failed and result.score > 0
    assert all("came back as float32, which keeps about 7" in case.message for case in failed)


def test_adding_log_z_in_the_likelihood_is_diagnosed():
    """Wrong in every case (no partial credit), but named: it used to get "No common
    mistake matches", though log_z_sign has its explanation."""
    result = grading.check_likelihood_gradient(nll_log_z_added)
    assert result.score == 0 and result.diagnoses[0] == "log_z_sign"


def test_a_ragged_answer_is_the_answer_s_fault_not_a_raise():
    """The grader's own complex-number test raised numpy's 'inhomogeneous shape' error on
    a ragged list, and the feedback said the student's function had raised it."""
    result = grading.check_forward_step(lambda *args: [[0.5], [0.25, 0.25]])
    first = result.cases[0]
    assert result.score == 0 and first.error_type is None
    assert "is not an array of numbers" in first.message
    assert "raised" not in first.message


class StudentsOwnSignal(BaseException):
    pass


@pytest.mark.parametrize("error", [GeneratorExit, StudentsOwnSignal])
def test_base_exceptions_of_the_student_are_case_failures_not_grader_crashes(error):
    def raises(*args):
        raise error("stop")

    result = grading.check_combination_gap(raises, cases=grading.case_names("combination_gap")[:2])
    assert [c.error_type for c in result.cases] == [error.__name__] * 2
    assert f"raised {error.__name__}" in result.cases[0].message


def test_keyboard_interrupt_still_stops_the_check():
    def interrupted(*args):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        grading.check_combination_gap(interrupted)


# ------------------------------------------------------ review probe 3 (fixC)
def test_a_float32_answer_is_told_about_precision_not_a_wrong_formula():
    """float32 rounds 999999.9997 to 1e6, the hard min: the report added "Likely mistake
    (hard_min)" to a correct softmin returned as float32."""

    def as_float32(q_values, temperature):
        values, policy = softmin_backup(q_values, temperature)
        return values.astype(np.float32), policy.astype(np.float32)

    result = grading.check_softmin_backup(as_float32)
    assert 0 < result.score < result.max_score
    assert result.diagnoses == ()
    assert not any(line.startswith("Likely mistake") for line in result.feedback)
    assert result.feedback[-1] == grading.MSG_FIX_PRECISION
    assert all(case.problem == "precision" for case in result.cases if not case.passed)


def test_precision_suppresses_diagnoses_in_every_check():
    for name, (check, solution, _) in EXERCISES.items():

        def low(*args, solution=solution):
            out = solution(*args)
            if isinstance(out, tuple):
                return tuple(np.asarray(o, dtype=np.float16) for o in out)
            return np.asarray(out, dtype=np.float16)

        result = check(low)
        for case in result.cases:
            if not case.passed and case.error_type is None:
                assert case.problem == "precision" and case.diagnoses == (), (name, case)
        assert not any(line.startswith("Likely mistake") for line in result.feedback), name


def _learch_parts(P, features, demonstrations, cost, horizon, terminal):
    n = P.shape[0]
    start = np.bincount([xi.states[0] for xi in demonstrations], minlength=n) / len(demonstrations)
    mdp = mg.TabularMDP.from_dense(P, initial=start, terminal=terminal)
    model = mg.expected_visitation(mdp, cost, horizon=horizon).state_actions.sum(axis=1)
    return model


def learch_final_on_demo_side(P, features, demos, cost, horizon, terminal, step, regressor):
    model = _learch_parts(P, features, demos, cost, horizon, terminal)
    demo = np.zeros(len(cost))
    for xi in demos:
        np.add.at(demo, xi.states, 1 / len(demos))  # s_T counted for the teacher only
    n = len(cost)
    X, y = np.vstack([features, features]), np.r_[np.ones(n), -np.ones(n)]
    regressor.fit(X, y, sample_weight=np.r_[model, demo])
    return cost + step * regressor.predict(features)


def learch_no_weights(P, features, demos, cost, horizon, terminal, step, regressor):
    n = len(cost)
    X, y = np.vstack([features, features]), np.r_[np.ones(n), -np.ones(n)]
    regressor.fit(X, y, sample_weight=np.ones(2 * n))  # zero-weight rows kept
    return cost + step * regressor.predict(features)


def log_likelihood_ignoring_terminal(P, cost, trajectory, horizon, temperature, terminal):
    n = P.shape[0]
    mdp = mg.TabularMDP.from_dense(P, initial=np.full(n, 1 / n))  # `terminal` not passed
    sol = mg.soft_value_iteration(mdp, cost, horizon=horizon, temperature=temperature)
    s0 = trajectory.states[0]
    path = cost[trajectory.states[:-1], trajectory.actions].sum()
    return float(-path / temperature + sol.values[0, s0] / temperature)


def log_likelihood_charging_the_final_state(P, cost, trajectory, horizon, temperature, terminal):
    n = P.shape[0]
    mdp = mg.TabularMDP.from_dense(P, initial=np.full(n, 1 / n), terminal=terminal)
    sol = mg.soft_value_iteration(mdp, cost, horizon=horizon, temperature=temperature)
    s0 = trajectory.states[0]
    path = cost[trajectory.states[:-1], trajectory.actions].sum()
    path += cost[trajectory.states[-1]].min()  # the last state takes no action
    return float(-path / temperature + sol.values[0, s0] / temperature)


@pytest.mark.parametrize(
    ("check", "wrong", "key"),
    [
        (grading.check_log_likelihood, log_likelihood_charging_the_final_state, "final_state_cost"),
        (grading.check_learch_round, learch_final_on_demo_side, "learch_final_state"),
        (grading.check_learch_round, learch_no_weights, "learch_no_update"),
        (grading.check_log_likelihood, log_likelihood_ignoring_terminal, "forgot_terminal"),
    ],
)
def test_mistakes_that_were_left_undiagnosed_are_named(check, wrong, key):
    result = check(wrong)
    assert 0 < result.score < result.max_score
    assert result.diagnoses[0] == key
    assert grading.MSG_LIKELY.format(key=key, explanation=grading.DIAGNOSES[key]) in (
        result.feedback
    )


def test_a_sampled_gradient_is_told_it_is_close_but_not_exact():
    def sampled_gradient(P, features, demos, weights, horizon, terminal):
        n = P.shape[0]
        start = np.bincount([xi.states[0] for xi in demos], minlength=n) / len(demos)
        mdp = mg.TabularMDP.from_dense(P, initial=start, terminal=terminal)
        sol = mg.soft_value_iteration(mdp, features @ weights, horizon=horizon)
        samples = mg.sample_trajectories(mdp, sol, 2000, rng=5)
        counts = [features[xi.states[:-1], xi.actions].sum(axis=0) for xi in demos]
        model = [features[xi.states[:-1], xi.actions].sum(axis=0) for xi in samples]
        return np.mean(counts, axis=0) - np.mean(model, axis=0)

    result = grading.check_maxent_gradient(sampled_gradient)
    assert result.score < result.max_score
    assert result.diagnoses[0] == "sampled_expectation"
    assert any("did you sample" in line.lower() for line in result.feedback)
    # an exact answer never gets it, nor does a clear mistake
    assert "sampled_expectation" not in grading.check_maxent_gradient(maxent_gradient).diagnoses


@pytest.mark.parametrize(
    ("case", "offset"),
    [
        ("every step has the same features (gradient 0)", 0.01),
        ("horizon 1", -0.02),  # also expected to be zero
        ("slippery grid (stochastic dynamics)", 0.02),  # 0.02 is 66% of max |expected| 0.03
    ],
)
def test_a_small_but_wrong_gradient_is_not_called_a_sampling_near_miss(case, offset):
    def off_by_a_little(*args):
        return maxent_gradient(*args) + offset

    result = grading.check_maxent_gradient(off_by_a_little, cases=case)
    assert result.score == 0
    assert "sampled_expectation" not in result.diagnoses
    assert not any("did you sample" in line.lower() for line in result.feedback)


def test_a_gradient_within_a_few_percent_of_a_small_expected_one_is_a_near_miss():
    def one_percent_off(*args):
        return maxent_gradient(*args) * 1.01

    result = grading.check_maxent_gradient(
        one_percent_off, cases="slippery grid (stochastic dynamics)"
    )
    assert result.score == 0
    assert result.diagnoses == ("sampled_expectation",)


def test_printing_instead_of_returning_is_named_and_the_print_is_captured(capsys):
    def prints(q_values, temperature):
        print(softmin_backup(q_values, temperature))

    result = grading.check_softmin_backup(prints)
    assert result.score == 0
    assert capsys.readouterr().out == ""  # the student's print does not leak into the cell
    assert all(case.error_type == "None" and case.problem == "printed" for case in result.cases)
    assert "did you print instead of return?" in result.cases[0].message
    assert result.feedback[-1] == grading.MSG_PRINTED_NOT_RETURNED.format(function="softmin_backup")
    assert "every case returned None after printing" in result.feedback[-1]
    assert grading.MSG_NOT_IMPLEMENTED.format(function="softmin_backup") not in result.feedback


@pytest.mark.parametrize(
    ("other", "error_type"), [(NotImplementedError, "NotImplementedError"), (None, "None")]
)
def test_printing_on_some_cases_only_counts_each_kind_of_case(other, error_type):
    # prints and returns None on odd calls; raises `other`, or returns None silently, on even
    calls = []

    def half_done(q_values, temperature):
        calls.append(None)
        if len(calls) % 2:
            print(softmin_backup(q_values, temperature))
            return None
        if other is not None:
            raise other()
        return None

    result = grading.check_softmin_backup(half_done)
    assert result.score == 0 and len(result.cases) == 6
    assert [case.problem == "printed" for case in result.cases] == [True, False] * 3
    assert [case.error_type for case in result.cases[1::2]] == [error_type] * 3
    closing = result.feedback[-1]
    assert "every case" not in closing
    assert closing.startswith(
        "softmin_backup printed its result instead of returning it: "
        "3 of 6 cases returned None after printing; 3 "
    )
    if other is None:
        count = grading.MSG_COUNT_RETURNED_NONE.format(n=3)
    else:
        count = grading.MSG_COUNT_NOT_IMPLEMENTED.format(n=3)
    counts = "; ".join([grading.MSG_COUNT_PRINTED.format(n=3, n_cases=6), count])
    assert closing == grading.MSG_SOME_PRINTED_NOT_RETURNED.format(
        function="softmin_backup", counts=counts
    )
    # every case is listed, not only the ones that printed
    assert all(case.message in result.feedback for case in result.cases)


def test_a_correct_answer_that_prints_passes_with_a_note(capsys):
    def chatty(*args):
        print("debug", args[0].shape)
        return combination_gap(*args)

    result = grading.check_combination_gap(chatty)
    assert result.passed and capsys.readouterr().out == ""
    assert result.feedback[-1].startswith("Note: your function printed 5 line(s)")


@pytest.mark.parametrize(
    ("check", "wrong"),
    [
        (grading.check_softmin_backup, lambda q, tau: softmin_backup(q, tau)[:1] * 2),
        (grading.check_soft_backup, lambda *args: soft_backup(*args)[:2]),
        (grading.check_soft_backup, lambda *args: dict(enumerate(soft_backup(*args)))),
        (grading.check_exponential_family, lambda F, w: maxent_distribution(F, w)[:, None]),
        (grading.check_exponential_family, lambda F, w: maxent_distribution(F, w)[None, :]),
    ],
)
def test_when_every_failure_is_the_return_type_or_shape_the_advice_is_about_it(check, wrong):
    result = check(wrong)
    assert result.score == 0
    assert all(case.problem == "return" for case in result.cases)
    assert result.feedback[-1].startswith("Every failure above is about what")
    assert grading.MSG_NO_DIAGNOSIS not in result.feedback


# ------------------------------------------- review: diagnoses, display, time budget
def learch_returns_its_input(P, features, demos, cost, horizon, terminal, step, regressor):
    return cost


def _fit_learch_data(P, features, demos, cost, horizon, terminal, regressor):
    model, demo = visits(P, cost, demos, horizon, terminal)
    n = len(cost)
    X, y = np.vstack([features, features]), np.r_[np.ones(n), -np.ones(n)]
    regressor.fit(X, y, sample_weight=np.r_[model, demo])
    return regressor


def learch_step_not_added(P, features, demos, cost, horizon, terminal, step, regressor):
    _fit_learch_data(P, features, demos, cost, horizon, terminal, regressor)
    return cost  # the step h.predict(features) never added


def learch_result_not_assigned(P, features, demos, cost, horizon, terminal, step, regressor):
    h = _fit_learch_data(P, features, demos, cost, horizon, terminal, regressor)
    np.add(cost, step * h.predict(features))  # no out=: the sum is thrown away
    return cost


@pytest.mark.parametrize(
    "wrong", [learch_returns_its_input, learch_step_not_added, learch_result_not_assigned]
)
def test_a_learch_round_that_changes_nothing_is_told_the_cost_came_back_unchanged(wrong):
    """A no-op answer was told "visits not weighted": a variant that kept every row at
    weight 1 fits +1 and -1 on the same features, predicts 0 and returns the cost."""
    result = grading.check_learch_round(wrong)
    assert result.score == 1  # only the case where the cost should not move
    assert result.diagnoses == ("learch_no_update",)
    for case in result.cases:
        assert case.passed or case.diagnoses == ("learch_no_update",), case
    likely = grading.MSG_LIKELY.format(
        key="learch_no_update", explanation=grading.DIAGNOSES["learch_no_update"]
    )
    assert likely in result.feedback
    assert not any("learch_unweighted" in line for line in result.feedback)
    explanation = grading.DIAGNOSES["learch_no_update"]
    assert "unchanged" in explanation and "not added" in explanation
    assert "not assigned or returned" in explanation
    assert check_is_deterministic(grading.check_learch_round, wrong)


def test_a_forward_step_that_returns_its_input_is_told_the_distribution_came_back():
    """A forward step returning ``distribution`` itself (or an untouched copy) got "No
    common mistake matches your output"."""
    for wrong in (lambda P, d, pi, term: d, lambda P, d, pi, term: np.array(d, copy=True)):
        result = grading.check_forward_step(wrong)
        assert result.diagnoses == ("forward_no_step",)
        assert 0 <= result.score < result.max_score
        for case in result.cases:
            assert case.passed or case.diagnoses == ("forward_no_step",), case
        likely = grading.MSG_LIKELY.format(
            key="forward_no_step", explanation=grading.DIAGNOSES["forward_no_step"]
        )
        assert likely in result.feedback
        assert check_is_deterministic(grading.check_forward_step, wrong)


def test_fitting_every_row_at_weight_1_is_a_no_update_told_about_sample_weight():
    """Every row at weight 1 predicts 0: the cost comes back unchanged, and the no-update
    explanation names that cause too."""
    result = grading.check_learch_round(learch_no_weights)
    assert result.diagnoses[0] == "learch_no_update"
    assert "sample_weight" in grading.DIAGNOSES["learch_no_update"]
    # weighting only the visited states' rows at 1 is still its own, different mistake
    assert grading.check_learch_round(learch_unweighted).diagnoses[0] == "learch_unweighted"


def _returns_an_input(case, produced) -> bool:
    arrays = [np.asarray(a, dtype=float) for a in case.args if isinstance(a, np.ndarray)]
    return all(
        any(a.shape == p.shape and np.allclose(a, p, equal_nan=True) for a in arrays)
        for p in produced
    )


@pytest.mark.parametrize("name", list(grading._SPECS))
def test_no_variant_returns_its_input_unchanged_on_every_case(name):
    """Such a variant is a no-op in disguise: it would name its mistake for any answer that
    forgot to change its input."""
    spec = grading._SPECS[name]
    for key, variant in spec.variants:
        verdicts = []
        for case in spec.battery():
            try:
                produced = variant(*grading._fresh(case.args))
            except Exception:
                continue
            if produced is not None:
                produced = tuple(np.asarray(p, dtype=float) for p in produced)
                verdicts.append(_returns_an_input(case, produced))
        assert verdicts and not all(verdicts), (name, key)


def test_an_expected_value_that_is_rounding_noise_is_shown_as_zero():
    case = "one demonstration on a chain"
    (spec_case,) = [c for c in grading._SPECS["maxent_gradient"].battery() if c.name == case]
    (expected,) = grading._SPECS["maxent_gradient"].reference(*spec_case.args)
    assert 0 < abs(expected[0]) <= spec_case.atol  # the noise this test is about

    def off_by_one(*args):
        return maxent_gradient(*args) + 1.0

    message = grading.check_maxent_gradient(off_by_one, cases=case).cases[0].message
    assert "gradient[0] is 1, expected 0 (tolerance" in message
    assert "e-16" not in message
    # display only: the comparison is unchanged, an exact 0 still passes where 0 is expected
    assert grading.check_maxent_gradient(maxent_gradient, cases=case).passed


@pytest.mark.parametrize(
    ("got", "expected", "atol", "shown"),
    [
        (1.0, -4.440892098500626e-16, 1e-9, ("1", "0")),
        (np.nan, 3e-17, 1e-9, ("nan", "0")),
        (0.5, 2e-3, 1e-9, ("0.5", "0.002")),  # larger than atol: shown as it is
        (-6e-10, 5e-10, 1e-9, ("-6e-10", "5e-10")),  # both near 0: "0" would hide the gap
    ],
)
def test_the_formatting_helper_shows_zero_only_for_noise(got, expected, atol, shown):
    assert grading._fmt_pair(got, expected, atol) == shown


def test_the_time_budget_message_names_the_check_not_the_student_function(monkeypatch):
    monkeypatch.setattr(grading, "CASE_TIME_LIMIT", 0.2)
    monkeypatch.setattr(grading, "CHECK_TIME_LIMIT", 0.3)

    result = grading.check_combination_gap(
        _endless, cases=grading.case_names("combination_gap")[:3]
    )
    message = result.cases[2].message
    assert "the 0.3 s that check_combination_gap allows your function" in message
    assert "that combination_gap allows" not in message


def test_exercise_notebooks_run_each_full_check_once():
    """A report cell and an ``if check(...).passed`` cell ran the battery twice: an endless
    loop cost twice the check's time budget."""
    from pathlib import Path

    exercises = Path(__file__).resolve().parents[1] / "notebooks" / "exercises"
    paths = sorted(exercises.glob("solutions/*.py")) + sorted(exercises.glob("student/*.py"))
    assert len(paths) == 12
    full_call = re.compile(r"grading\.(check_\w+)\(\s*\w+\s*\)")  # no cases=: every case
    for path in paths:
        calls = full_call.findall(path.read_text(encoding="utf-8"))
        assert calls, path
        repeated = sorted({c for c in calls if calls.count(c) > 1})
        assert not repeated, (path.name, repeated)


def distribution_sign_and_naive(outcome_features, weights):
    unnormalised = np.exp(outcome_features @ weights)  # sign flipped, no log-sum-exp
    return unnormalised / unnormalised.sum()


def test_a_sign_error_wins_a_tie_with_overflow_and_overflow_speaks_of_features():
    result = grading.check_exponential_family(distribution_sign_and_naive)
    counts = {key: sum(key in c.diagnoses for c in result.cases) for key in result.diagnoses}
    assert counts == {"cost_sign": 2, "overflow": 2}  # a tie, which this test is about
    assert result.diagnoses == ("cost_sign", "overflow")
    likely = [line for line in result.feedback if line.startswith("Likely mistake")]
    assert likely == [
        grading.MSG_LIKELY.format(key="cost_sign", explanation=grading.DIAGNOSES["cost_sign"])
    ]
    overflow = explanation_of("exponential_family", "overflow")
    assert grading.MSG_ALSO.format(key="overflow", explanation=overflow) in result.feedback
    assert "F @ w" in overflow and "log-sum-exp" in overflow
    for softmin_notation in ("Q", "tau", "V ="):
        assert softmin_notation not in overflow
    assert check_is_deterministic(grading.check_exponential_family, distribution_sign_and_naive)


def test_the_tie_priority_names_known_diagnoses_and_puts_sign_errors_before_overflow():
    assert set(grading.TIE_PRIORITY) <= set(grading.DIAGNOSES)
    assert "overflow" not in grading.TIE_PRIORITY
    for check, overrides in grading.CHECK_DIAGNOSES.items():
        assert check in grading._SPECS and set(overrides) <= set(grading.DIAGNOSES)


def test_a_naive_likelihood_is_told_about_overflow_in_its_own_notation():
    def naive(outcome_features, weights, observed):
        cost = outcome_features @ weights
        z = np.exp(-cost).sum()
        p = np.exp(-cost) / z
        return float(cost[observed].mean() + np.log(z)), (
            outcome_features[observed].mean(axis=0) - p @ outcome_features
        )

    result = grading.check_likelihood_gradient(naive)
    assert result.diagnoses[0] == "overflow"
    assert any(
        explanation_of("likelihood_gradient", "overflow") in line for line in result.feedback
    )
    assert not any(grading.DIAGNOSES["overflow"] in line for line in result.feedback)


def check_is_deterministic(check, answer) -> bool:
    return check(answer).report() == check(answer).report()
