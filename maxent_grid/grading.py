"""Autograder checks for the classroom exercises: a student's function against the library.

Each ``check_*`` function takes a function a student wrote, runs it on a fixed battery of
small MDPs (including the edge cases: terminal states, ``+inf`` costs, temperature 0 and low
temperatures, large costs), compares every output with the library to a tolerance, and
returns a :class:`CheckResult`: a score, the per-case records, and feedback that teaches:
which case failed, the expected and the received values, and the likely mistake, found by
comparing the student's output with deliberately wrong variants of the reference (hard min
instead of softmin, forgotten terminal states, the wrong axis, a sign error in the gradient,
...) and naming the one that matches.

Unlike the validating ``check_*`` helpers of the library, these never raise on a student's
mistake: a function that raises scores zero on that case, with the exception named.  Call
:meth:`CheckResult.assert_passed` for a check that raises (Otter-Grader test cells), or
:meth:`CheckResult.scaled` for a partial-credit number (nbgrader autograded cells).

==================================  ==========================================================
check                               the student function it grades
==================================  ==========================================================
:func:`check_combination_gap`       ``combination_gap(p, q, outcome_features, coefficients)``
:func:`check_exponential_family`    ``maxent_distribution(outcome_features, weights)``
:func:`check_likelihood_gradient`   ``nll_and_gradient(outcome_features, weights, observed)``
:func:`check_softmin_backup`        ``softmin_backup(q_values, temperature)``
:func:`check_soft_backup`           ``soft_backup(P, cost, next_values, temperature,
                                    terminal)``
:func:`check_forward_step`          ``forward_step(P, distribution, policy, terminal)``
:func:`check_maxent_gradient`       ``maxent_gradient(P, features, demonstrations, weights,
                                    horizon, terminal)``
:func:`check_learch_round`          ``learch_round(P, features, demonstrations, cost,
                                    horizon, terminal, step_size, regressor)``
:func:`check_log_likelihood`        ``log_likelihood(P, cost, trajectory, horizon,
                                    temperature, terminal)``
==================================  ==========================================================

``P`` is always a dense transition tensor of shape ``(n_states, n_actions, n_states)`` with
``P[s, a, s'] = P(s' | s, a)``, and ``terminal`` a boolean mask of shape ``(n_states,)``;
the conventions are those of the library (CONVENTIONS.md): costs, softmin, terminal states
that take no action and keep the mass that reaches them.

Every case is worth one point; a check's ``max_score`` is its number of cases.  The batteries
are fixed (seeded), so a check is deterministic; each runs in well under a second.  Messages
are the module-level ``MSG_*`` constants and the explanations of :data:`DIAGNOSES`, keyed by
stable names, so an autograder may match them (:data:`CHECK_DIAGNOSES` holds the few that a
check words in its exercise's own notation; :data:`TIE_PRIORITY` decides which of two
mistakes that explain as many cases is named first).

In an autograder (``notebooks/exercises/README.md`` has both workflows), an Otter-Grader
test cell checks one case for one point::

    grading.check_softmin_backup(softmin_backup, cases="ties at temperature 0").assert_passed()

and an nbgrader autograded test cell ends with the number nbgrader takes as partial credit::

    result = grading.check_softmin_backup(softmin_backup)
    print(result.report())
    result.scaled(6)

Examples
--------
The library's own softmin passes; a hard minimum gets partial credit and the diagnosis:

>>> import numpy as np
>>> from maxent_grid import grading, softmin_policy
>>> grading.check_softmin_backup(softmin_policy).passed
True
>>> def hard_min(q_values, temperature):
...     q = np.asarray(q_values, dtype=float)
...     values = q.min(axis=1)
...     best = (q == values[:, None]) & np.isfinite(q)
...     counts = np.maximum(best.sum(axis=1, keepdims=True), 1)
...     return values, best / counts
>>> result = grading.check_softmin_backup(hard_min)
>>> 0 < result.score < result.max_score, result.diagnoses[0]
(True, 'hard_min')
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io
import signal
import threading
import time
import warnings
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ._validation import check_scalar
from .dp import expected_visitation, forward_visitation, soft_value_iteration
from .grid import GridWorld
from .irl.linear import maxent_loss_and_gradient
from .irl.regressors import LinearLeastSquares, RegressionTree
from .mdp import TabularMDP
from .sampling import sample_trajectories, trajectory_log_likelihood
from .softmin import softmin_policy
from .trajectories import Trajectory, expected_feature_counts, feature_counts, trajectory_cost

__all__ = [
    "CaseResult",
    "CheckResult",
    "CHECK_DIAGNOSES",
    "DIAGNOSES",
    "TIE_PRIORITY",
    "case_names",
    "check_combination_gap",
    "check_exponential_family",
    "check_likelihood_gradient",
    "check_softmin_backup",
    "check_soft_backup",
    "check_forward_step",
    "check_maxent_gradient",
    "check_learch_round",
    "check_log_likelihood",
]

# ------------------------------------------------------------------------------ messages
MSG_SUMMARY = "{check}: {n_passed} of {n_cases} cases passed (score {score:g} / {max_score:g})."
MSG_ALL_PASSED = "All cases passed: {function} agrees with the library on every case."
MSG_CASE_PASSED = "case {case!r}: passed."
MSG_NOT_CALLABLE = (
    "{function} must be a function, got {type}. Run the cell that defines it and pass the "
    "function itself (without calling it)."
)
MSG_NOT_IMPLEMENTED = (
    "{function} is not implemented yet (it raised NotImplementedError or returned None). "
    "Replace the placeholder (`raise NotImplementedError()`, or `...`) with your code, run "
    "that cell, then run this check again."
)
MSG_PRINTED_NOT_RETURNED = (
    "{function} printed its result instead of returning it: every case returned None after "
    "printing. End the function with `return ...` (print shows a value, return hands it to "
    "the caller), run that cell, then run this check again."
)
MSG_SOME_PRINTED_NOT_RETURNED = (
    "{function} printed its result instead of returning it: {counts}. End every path through "
    "the function with `return ...` (print shows a value, return hands it to the caller), "
    "run that cell, then run this check again."
)
MSG_COUNT_PRINTED = "{n} of {n_cases} cases returned None after printing"
MSG_COUNT_NOT_IMPLEMENTED = (
    "{n} raised NotImplementedError (a placeholder such as `raise NotImplementedError()` "
    "still runs on those inputs: replace it with your code)"
)
MSG_COUNT_RETURNED_NONE = (
    "{n} returned None without printing (a path through the function that never reaches `return`)"
)
MSG_CASE_NOT_IMPLEMENTED = "case {case!r}: not implemented yet (NotImplementedError)."
MSG_CASE_PRINTED_NONE = (
    "case {case!r}: {function} returned None after printing {text!r}: did you print instead "
    "of return?"
)
MSG_CASE_RETURNED_NONE = (
    "case {case!r}: {function} returned None: is it finished, and does it `return` its result?"
)
MSG_CASE_FAILED = "case {case!r}: {details}"
MSG_RAISED = "{function} raised {error_type}: {error}"
MSG_WRONG_RETURN = "{function} must return {returns}; got {got}."
MSG_NOT_NUMERIC = "{name} is not an array of numbers ({error})."
MSG_WRONG_SHAPE = "{name} has shape {got}, expected {expected}."
MSG_HAS_NAN = "{name}{index} is NaN, expected {expected}."
MSG_MISMATCH = (
    "{name}{index} is {got}, expected {expected} (tolerance rtol={rtol:g}, atol={atol:g})."
)
MSG_WARNED = "your function warned: {category}: {message}"
MSG_EXITED = (
    "{function} called sys.exit() (SystemExit {code!r}); a function must return its result, "
    "not end the program."
)
MSG_TIMED_OUT = (
    "{function} ran for more than {seconds:.2g} s on this case and was stopped (an endless "
    "loop, or a loop over every path?)."
)
MSG_BUDGET_SPENT = (
    "not run: the earlier cases used up the {seconds:g} s that check_{check} allows your "
    "function in all (a correct answer takes milliseconds per case: look for an endless "
    "loop, or a loop over every path)."
)
MSG_COMPLEX = "{name} has complex values; return real numbers."
MSG_LOW_PRECISION = (
    "{names} came back as {dtype}, which keeps about {digits} significant digits: compute "
    "and return float64."
)
MSG_TEXT = "{name} is a {kind}, not an array of numbers."
MSG_STDOUT = (
    "Note: your function printed {n} line(s) while it was graded (first: {text!r}); the check "
    "keeps that output out of the cell. Call your function yourself on one case to see it."
)
MSG_STDERR = (
    "Note: your function wrote to stderr ({text!r}); the check captured it, but in a "
    "notebook graded by nbgrader any output to stderr (print(..., file=sys.stderr), "
    "logging, progress bars) makes the cell score 0."
)
#: Wall-clock limit of one case of a check, in seconds (where a timer can interrupt it:
#: the main thread of a Unix process).  A correct answer takes milliseconds per case.
CASE_TIME_LIMIT = 5.0
#: Wall-clock budget of a whole check: a case gets at most what is left of it, so an
#: endless loop is reported well inside nbgrader's default 30 s cell timeout.
CHECK_TIME_LIMIT = 20.0
MSG_LIKELY = "Likely mistake ({key}): {explanation}"
MSG_ALSO = "Also consistent with ({key}): {explanation}"
MSG_NO_SINGLE_DIAGNOSIS = (
    "No single common mistake explains most of the wrong cases (two mistakes at once?); "
    "compare your code, line by line, with the equations of the exercise and run it on the "
    "failing case by hand."
)
MSG_WEAK = "In {k} of {n} wrong cases only, consistent with ({key}): {explanation}"
MSG_NO_DIAGNOSIS = (
    "No common mistake matches your output; compare your code, line by line, with the "
    "equations of the exercise and run it on the failing case by hand."
)
MSG_FIX_RETURN = (
    "Every failure above is about what {function} returns (its type, shape or precision), "
    "not about the numbers: make it return {returns}, in float64, with the shapes the case "
    "lines expect (a column (n, 1) or a row (1, n) is not a 1-D array of shape (n,): "
    "np.ravel it), then run this check again; the values are judged once the shape is right."
)
MSG_FIX_PRECISION = (
    "Every failing case came back in low precision (float32 or float16), which rounds the "
    "values past the tolerance: compute and return float64 (no .astype(np.float32), no "
    "dtype=np.float32), then run this check again. Rounded values are not diagnosed: they "
    "can look like another mistake (rounding 999999.9997 to float32 gives the hard min 1e6)."
)
MSG_UNKNOWN_CASE = "case {case!r} is not a case of {check}; its cases are {names}."
MSG_UNKNOWN_CHECK = "{check!r} is not a check; the checks are {names}."

# -------------------------------------------------------------------------- diagnoses
DIAG_HARD_MIN = (
    "hard min used instead of softmin. V = min_a Q is only the temperature-0 limit; at a "
    "temperature tau > 0, V(s) = -tau * log(sum_a exp(-Q(s, a) / tau)) and "
    "pi(a|s) = exp((V(s) - Q(s, a)) / tau) (chapter Sec. 7.2, 'Markov structure')."
)
DIAG_MAX_INSTEAD_OF_MIN = (
    "max used instead of min: costs are minimised, so the soft minimum is "
    "-tau * log(sum_a exp(-Q / tau)) (two minus signs) and cheap actions get the most "
    "probability."
)
DIAG_TEMPERATURE_IGNORED = (
    "temperature ignored: divide the costs by tau inside the exponential (and multiply the "
    "log-sum-exp by tau); p(xi) is proportional to exp(-cost(xi) / tau)."
)
DIAG_TEMPERATURE_ZERO = (
    "temperature 0 not handled: tau = 0 is the hard-min limit, computed exactly (V = min_a Q, "
    "ties split evenly among the minimising actions), not by dividing by zero."
)
DIAG_POLICY_NOT_NORMALISED = (
    "probability mass not conserved: each policy row pi(.|s) must sum to 1. Use "
    "pi(a|s) = exp((V(s) - Q(s, a)) / tau), which is exp(-Q/tau) divided by its sum over "
    "actions."
)
DIAG_WRONG_AXIS = (
    "reduced over the wrong axis: q_values[s, a] has states on axis 0 and actions on the last "
    "axis; the softmin and the normalisation run over actions (axis=-1), one value per state."
)
DIAG_OVERFLOW = (
    "overflow/underflow: exp(-Q / tau) underflows to 0 (or overflows to inf) for large costs "
    "or small temperatures, and 0/0 gives NaN. Subtract the row minimum before "
    "exponentiating (the log-sum-exp trick): V = m - tau * log(sum_a exp(-(Q - m) / tau))."
)
DIAG_OVERFLOW_FEATURES = (
    "overflow/underflow: exp(-F @ w) underflows to 0 when the costs c = F @ w are large (or "
    "overflows to inf when they are large and negative), and 0/0 or inf/inf gives NaN. "
    "Shift the costs by their minimum m = c.min() before exponentiating (the log-sum-exp "
    "trick): p = exp(-(c - m)) / sum(exp(-(c - m))), and log Z = -m + log(sum(exp(-(c - m)))) "
    "(or scipy.special.logsumexp(-c))."
)
DIAG_INF_ROW = (
    "forbidden actions mishandled: +inf means 'forbidden'. A forbidden action gets "
    "probability 0, and a row where every action is forbidden has value +inf and an all-zero "
    "policy row, never NaN (guard the row minimum m = inf before computing Q - m)."
)
DIAG_FORGOT_TERMINAL = (
    "forgot terminal states: a terminal state takes no action. Its value stays its terminal "
    "value (V_t(g) = V_{t+1}(g)), its policy row is all zeros, it accrues no cost or features, "
    "and the probability mass that reaches it stays in it."
)
DIAG_ZERO_TIMES_INF = (
    "0 * inf = NaN: a successor with value +inf but probability 0 must not contribute to "
    "Q(s, a) = c(s, a) + sum_s' P(s'|s, a) V(s'); sum only over successors with P > 0."
)
DIAG_TRANSPOSED_P = (
    "summed over the wrong axis of P: P[s, a, s'] = P(s' | s, a), so the backup averages the "
    "next values over the last axis, sum_s' P[s, a, s'] V[s'], and the forward step sends "
    "the mass of (s, a) to P[s, a, :]."
)
DIAG_FORGOT_COST = "forgot the immediate cost: Q(s, a) = c(s, a) + sum_s' P(s'|s, a) V_{t+1}(s')."
DIAG_MASS_NOT_CONSERVED = (
    "probability mass not conserved: the next distribution must hold exactly the mass of "
    "the current one (D_{t+1} sums to what D_t sums to). Mass leaves each state s through "
    "its policy and the dynamics, sum_a D(s) pi(a|s) P(s'|s, a), except at terminal states, "
    "where it stays."
)
DIAG_POLICY_IGNORED = (
    "policy ignored (every action counted alike): weight each action by its probability, "
    "rho(s, a) = D(s) * pi(a|s), before pushing it through the dynamics."
)
DIAG_TEMPERATURE_ONE_TERM = (
    "the temperature in only one of the two terms: log p(xi) = -cost(xi) / tau - log Z(s_0), "
    "where log Z = -V_0 / tau comes from the softmin at the same temperature tau."
)
DIAG_GRADIENT_SIGN = (
    "sign error: empirical and expected swapped. The gradient of the loss being minimised is "
    "empirical minus expected, (mean_i phi(xi_i) - E_theta[sum_t phi(s_t, a_t)]) / tau "
    "(Eq. 7.2.8 averaged): where the demonstrations use a feature more than the model does, "
    "the descent step lowers its weight."
)
DIAG_SUM_NOT_MEAN = (
    "summed over demonstrations instead of averaging: the empirical term is the mean "
    "(1/N) sum_i phi(xi_i), which the model's expectation for one trajectory is compared with."
)
DIAG_WRONG_START = (
    "model started from the wrong distribution: start the model's forward pass from the "
    "demonstrations' own start states (their empirical distribution)."
)
DIAG_HORIZON = (
    "wrong horizon (off by one, or taken from the demonstrations): the horizon counts "
    "actions, a horizon-H path takes H actions (t = 0 .. H-1) and visits H+1 states, and "
    "the model runs for the horizon given, however early the demonstrations stop."
)
DIAG_GAP_SIGN = (
    "sign: the gap of Eq. 7.2.3 is E_p[f] - E_q[f], the first distribution minus the second."
)
DIAG_IGNORED_PROBABILITIES = (
    "probabilities ignored: an expectation weights each outcome by its probability, "
    "E_p[f] = sum_x p(x) f(x); averaging f over the outcomes gives the same answer for p and q."
)
DIAG_FORGOT_COEFFICIENTS = (
    "coefficients ignored: the combined function is f = sum_k lambda_k f_k, so its gap is "
    "sum_k lambda_k (E_p[f_k] - E_q[f_k])."
)
DIAG_IPM_MAX = (
    "max taken over the functions: the moment-matching metric (Eq. 7.2.3) maximises over the "
    "class, but the gap of one combined function is linear in its coefficients, "
    "sum_k lambda_k (E_p[f_k] - E_q[f_k]) (Eq. 7.2.2)."
)
DIAG_COST_SIGN = (
    "sign error: the maximum entropy distribution is p(x) = exp(-cost(x)) / Z with "
    "cost(x) = lambda . f(x) (Eq. 7.2.7): lower cost, higher probability."
)
DIAG_NOT_NORMALISED = (
    "probability mass not conserved: divide by the partition function "
    "Z = sum_x exp(-cost(x)) so the probabilities sum to 1."
)
DIAG_FORGOT_LOG_Z = (
    "forgot the partition function: log p(xi) = -cost(xi)/tau - log Z(s_0), and the gradient "
    "of log Z is -E_p[phi]; -cost/tau alone is not a log-probability."
)
DIAG_LOG_Z_SIGN = (
    "sign of log Z: p = exp(-cost/tau) / Z, so log p = -cost/tau - log Z (subtract log Z; "
    "log Z = -V_0(s_0)/tau)."
)
DIAG_UNIFORM_EXPECTATION = (
    "expectation under the wrong distribution: the model term is E_p[f] under the current "
    "model p(x) = exp(-lambda . f(x)) / Z, not a plain average over outcomes."
)
DIAG_PLANNER_APPROXIMATION = (
    "used the planner approximation log p ~ -(cost(xi) - min_xi cost(xi))/tau (chapter "
    "Sec. 7.4, 'rough and ready'); the exact score uses the soft value, "
    "log Z(s_0) = -V_0(s_0)/tau from softmin value iteration."
)
DIAG_WRONG_START_STATE = (
    "log Z taken at the wrong state: the normaliser is the one of the trajectory's own start "
    "state, log Z(s_0) with s_0 = trajectory.states[0]."
)
DIAG_LEARCH_NO_UPDATE = (
    "no update: the cost came back unchanged, although the teacher and the model visit "
    "different states, so the round must move the cost. Likely causes: the step was not "
    "added (return cost + step_size * h.predict(features)), or its result was not assigned "
    "or returned (a line `cost + step_size * step` on its own, or np.add(...) without "
    "`out=`, computes the new cost and throws it away: assign it, new_cost = ..., and "
    "return new_cost). If you did add the step, your regressor predicted 0 everywhere: with "
    "every row of weight 1, the +1 and -1 rows of each state cancel, so pass the visits as "
    "sample_weight."
)
DIAG_FORWARD_NO_STEP = (
    "no step: the distribution came back unchanged. D_{t+1} is the mass of D_t pushed "
    "through the policy and the dynamics, D_{t+1}(s') = sum_{s, a} D_t(s) pi_t(a|s) "
    "P(s'|s, a), plus the mass that terminal states keep; likely the new array was "
    "computed but not returned (return next_distribution, not distribution), or a loop "
    "added into a copy it then threw away."
)
DIAG_LEARCH_SIGN = (
    "direction reversed: the cost must rise where the model goes and the teacher does not. "
    "The model's visited states get target +1, the demonstrations' -1, and the update adds "
    "step_size * h (chapter Sec. 7.3, MaxEnt-LEARCH)."
)
DIAG_LEARCH_NO_STEP = (
    "step size ignored: the update is new_cost = cost + step_size * h(features) (line 27 of "
    "the pseudo-code, s_{t+1} = s_t + alpha_t h_t)."
)
DIAG_LEARCH_REPLACED = (
    "cost replaced instead of updated: boosting adds the new predictor to the old cost, "
    "new_cost = cost + step_size * h(features)."
)
DIAG_LEARCH_REGRESSOR = (
    "the regressor given was not used: fit a copy of the regressor argument (it may be a "
    "regression tree, not least squares) once per round, and step along its prediction."
)
DIAG_LEARCH_UNWEIGHTED = (
    "visits not weighted: each data point carries the expected number of visits of its state "
    "(per trajectory) as its sample_weight, the model's with target +1 and the teacher's "
    "with target -1; regressor.fit(X, y, sample_weight=w)."
)
DIAG_LEARCH_FINAL_STATE = (
    "counted the final state: only states where an action is taken carry cost, so count "
    "s_t for t < len(trajectory) (and the model's state-action visits), not the last state, "
    "on the demonstrations' side as on the model's."
)
DIAG_FINAL_STATE_COST = (
    "charged the final state: a path of T actions pays c(s_t, a_t) for t < T, one cost per "
    "action taken, plus the terminal cost c_T(s_T); the last state s_T takes no action, so "
    "sum the cost over the trajectory's actions (cost[states[:-1], actions]), not over all "
    "its states."
)
DIAG_SAMPLED_EXPECTATION = (
    "close but not exact: your output is within a few percent of the expected one, with no "
    "pattern a common mistake explains. Did you sample trajectories to estimate the expected "
    "feature counts? The exercise asks for the exact expectation, "
    "E_theta[sum_t phi] = sum_t sum_(s, a) rho_t(s, a) phi(s, a) from the forward pass "
    "(rho_t = D_t(s) pi_t(a|s)), which has no sampling noise; a sampled estimate is off by "
    "about 1/sqrt(n_samples) and changes from run to run."
)

#: Every diagnosis key and its explanation; ``CheckResult.diagnoses`` holds these keys.
DIAGNOSES: dict[str, str] = {
    "hard_min": DIAG_HARD_MIN,
    "max_instead_of_min": DIAG_MAX_INSTEAD_OF_MIN,
    "temperature_ignored": DIAG_TEMPERATURE_IGNORED,
    "temperature_zero": DIAG_TEMPERATURE_ZERO,
    "temperature_one_term": DIAG_TEMPERATURE_ONE_TERM,
    "policy_not_normalised": DIAG_POLICY_NOT_NORMALISED,
    "wrong_axis": DIAG_WRONG_AXIS,
    "overflow": DIAG_OVERFLOW,
    "inf_row": DIAG_INF_ROW,
    "forgot_terminal": DIAG_FORGOT_TERMINAL,
    "zero_times_inf": DIAG_ZERO_TIMES_INF,
    "transposed_P": DIAG_TRANSPOSED_P,
    "forgot_cost": DIAG_FORGOT_COST,
    "mass_not_conserved": DIAG_MASS_NOT_CONSERVED,
    "policy_ignored": DIAG_POLICY_IGNORED,
    "gradient_sign": DIAG_GRADIENT_SIGN,
    "sum_not_mean": DIAG_SUM_NOT_MEAN,
    "wrong_start": DIAG_WRONG_START,
    "horizon": DIAG_HORIZON,
    "gap_sign": DIAG_GAP_SIGN,
    "ignored_probabilities": DIAG_IGNORED_PROBABILITIES,
    "forgot_coefficients": DIAG_FORGOT_COEFFICIENTS,
    "ipm_max": DIAG_IPM_MAX,
    "cost_sign": DIAG_COST_SIGN,
    "not_normalised": DIAG_NOT_NORMALISED,
    "forgot_log_z": DIAG_FORGOT_LOG_Z,
    "log_z_sign": DIAG_LOG_Z_SIGN,
    "uniform_expectation": DIAG_UNIFORM_EXPECTATION,
    "planner_approximation": DIAG_PLANNER_APPROXIMATION,
    "wrong_start_state": DIAG_WRONG_START_STATE,
    "learch_no_update": DIAG_LEARCH_NO_UPDATE,
    "forward_no_step": DIAG_FORWARD_NO_STEP,
    "learch_sign": DIAG_LEARCH_SIGN,
    "learch_no_step": DIAG_LEARCH_NO_STEP,
    "learch_replaced": DIAG_LEARCH_REPLACED,
    "learch_unweighted": DIAG_LEARCH_UNWEIGHTED,
    "learch_regressor": DIAG_LEARCH_REGRESSOR,
    "learch_final_state": DIAG_LEARCH_FINAL_STATE,
    "final_state_cost": DIAG_FINAL_STATE_COST,
    "sampled_expectation": DIAG_SAMPLED_EXPECTATION,
}


#: Diagnoses that describe a symptom rather than a cause: named after any cause that also
#: explains the output (summing over actions without the policy also breaks the mass).
SYMPTOMS = frozenset({"mass_not_conserved"})

#: Diagnoses that win a tie, first first: when two keys explain as many wrong cases, the
#: one earlier here is named the likely mistake (keys not listed follow, in the order of
#: :data:`DIAGNOSES`).  An answer that returns its input unchanged comes first (nothing in
#: it can be judged), then the sign errors, ahead of every other key in a tie: one flipped
#: term, specific and common, that changes every number, where a numerical symptom such as
#: ``overflow`` shows on the extreme cases only (``exp(+F @ w) / sum`` explains two wrong
#: cases by its sign and two by overflow: fix the sign first), and where a structural
#: mistake (``transposed_P``, ``forgot_cost``) that explains as many cases is the less
#: likely reading of one wrong term.  ``max_instead_of_min`` (a flipped comparison) is
#: listed with them, so it also comes before ``hard_min`` in a tie.
TIE_PRIORITY: tuple[str, ...] = (
    "learch_no_update",
    "forward_no_step",
    "cost_sign",
    "gradient_sign",
    "gap_sign",
    "learch_sign",
    "log_z_sign",
    "max_instead_of_min",
)

#: Explanations a check words in its own exercise's notation, in place of
#: ``DIAGNOSES[key]``: ``CHECK_DIAGNOSES[check][key]``.  The margin tasks write the costs as
#: ``F @ w`` (outcome features and weights), not ``Q``, ``tau`` and ``V``.
CHECK_DIAGNOSES: dict[str, dict[str, str]] = {
    "exponential_family": {"overflow": DIAG_OVERFLOW_FEATURES},
    "likelihood_gradient": {"overflow": DIAG_OVERFLOW_FEATURES},
}


def _explain(check: str, key: str) -> str:
    """The explanation of ``key`` as the check ``check`` words it."""
    return CHECK_DIAGNOSES.get(check, {}).get(key, DIAGNOSES[key])


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class CaseResult:
    """The record of one case of a battery.

    Attributes
    ----------
    name : str
        The case's name (stable; see :func:`case_names`).
    passed : bool
    score, max_score : float
        ``1.0`` / ``1.0`` for a passed case, ``0.0`` / ``1.0`` otherwise.
    message : str
        What happened: :data:`MSG_CASE_PASSED`, or the first mismatch (expected vs got), the
        exception raised, or the wrong shape.
    diagnoses : tuple of str
        Keys of :data:`DIAGNOSES` whose deliberately wrong variant matches the output.
    error_type : str or None
        The name of the exception the student's function raised, if it did (``"None"``
        when it returned None, as an unfinished function does; ``"SystemExit"`` when it
        called ``sys.exit``; ``"TimedOut"`` when it ran past :data:`CASE_TIME_LIMIT`).
    problem : str or None
        What kind of failure it is when it is not about the values: ``"return"`` (the
        wrong type or structure, or only the wrong shape), ``"precision"`` (returned in
        float32 or float16: its values are then not diagnosed), ``"printed"`` (returned
        None after printing); None otherwise.
    """

    name: str
    passed: bool
    score: float
    max_score: float
    message: str
    diagnoses: tuple[str, ...] = ()
    error_type: str | None = None
    problem: str | None = None


@dataclass(frozen=True)
class CheckResult:
    """The result of a ``check_*`` function.

    Attributes
    ----------
    check : str
        Name of the exercise (e.g. ``"softmin_backup"``).
    score, max_score : float
        Points earned and available: one per case.
    passed : bool
        ``score == max_score``.
    feedback : tuple of str
        The summary line, one message per failed case, then the likely mistakes.
    cases : tuple of CaseResult
    diagnoses : tuple of str
        Keys of :data:`DIAGNOSES`, most likely first (the one that explains the most failed
        cases).
    """

    check: str
    score: float
    max_score: float
    passed: bool
    feedback: tuple[str, ...]
    cases: tuple[CaseResult, ...] = field(repr=False)
    diagnoses: tuple[str, ...] = ()

    @property
    def fraction(self) -> float:
        """``score / max_score`` (0 for an empty battery)."""
        return self.score / self.max_score if self.max_score else 0.0

    def scaled(self, points: float) -> float:
        """The score rescaled to ``points`` (nbgrader partial credit: ``result.scaled(5)``).

        ``points`` is what the whole exercise is worth, a finite real ``>= 0`` (a string
        such as ``"6"`` is refused, not parsed); the result is ``points * fraction``.
        """
        points = check_scalar(points, "points", min_value=0.0)
        return float(points) * self.fraction

    def report(self) -> str:
        """The feedback as text, one message per line."""
        return "\n".join(self.feedback)

    def assert_passed(self) -> None:
        """Raise ``AssertionError`` with the report unless every case passed (Otter tests)."""
        if not self.passed:
            raise AssertionError(self.report())

    def __str__(self) -> str:
        return self.report()


# ----------------------------------------------------------------------- the runner
@dataclass(frozen=True, eq=False)
class _Case:
    name: str
    args: tuple
    rtol: float = 1e-6
    atol: float = 1e-9
    nan_diagnosis: str | None = None
    masks: dict = field(default_factory=dict)  # output name -> entries to compare


@dataclass(frozen=True, eq=False)
class _Spec:
    check: str
    function: str
    returns: str
    outputs: tuple[str, ...]
    battery: Callable[[], tuple[_Case, ...]]
    reference: Callable[..., tuple]
    variants: tuple[tuple[str, Callable[..., tuple | None]], ...]
    properties: Callable[[_Case, tuple], list[str]] | None = None
    #: Diagnosis key for an output close to the expected one that no variant explains
    #: (a sampled estimate in place of an exact expectation).
    near_miss: str | None = None
    #: ``(diagnosis key, index of an argument)`` for an answer that returns that argument
    #: unchanged (a LEARCH round that never adds its step): checked before the variants,
    #: and then the case's only diagnosis (a variant that happens to leave the argument
    #: unchanged on this case would only blur it).
    unchanged: tuple[str, int] | None = None


#: Relative size of the error (to ``max |expected|`` of the case) that counts as "close but
#: not exact" for :attr:`_Spec.near_miss`; a case expected to be zero is never close.
NEAR_MISS = 0.05


class _BadOutput(Exception):
    pass


class _TimedOut(BaseException):
    """Not an :class:`Exception`: a student's ``except Exception: pass`` inside a loop
    must not swallow the timer.

    A bare ``except:`` (or ``except BaseException:``) in an endless loop still does: no
    Python exception escapes it.  (Re-raising from a trace function does not help: CPython
    removes a trace function that raises.)  Such a check runs until nbgrader's own cell
    timeout stops the cell.
    """


@contextmanager
def _time_limit(seconds: float):
    """Raise :class:`_TimedOut` in the block after ``seconds`` of wall time (a no-op where
    no interval timer is available: off the main thread, or on Windows)."""
    usable = hasattr(signal, "setitimer") and threading.current_thread() is threading.main_thread()
    if not usable:
        yield
        return

    def stop(signum, frame):
        raise _TimedOut

    previous = signal.signal(signal.SIGALRM, stop)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


@contextmanager
def _sandbox(
    record: bool = True, stderr: io.StringIO | None = None, stdout: io.StringIO | None = None
):
    """Record (not raise, not print) warnings; overflow, 0/0 and x/0 become warnings;
    what the student writes to stderr goes to ``stderr`` (nbgrader scores a cell that
    writes to stderr 0), and what it prints to ``stdout`` (kept out of the cell, where six
    cases of debugging output would bury the report)."""
    with (
        warnings.catch_warnings(record=True) as caught,
        np.errstate(over="warn", divide="warn", invalid="warn", under="ignore"),
        contextlib.redirect_stderr(io.StringIO() if stderr is None else stderr),
        contextlib.redirect_stdout(io.StringIO() if stdout is None else stdout),
    ):
        warnings.simplefilter("always" if record else "ignore")
        yield caught


def _fmt_pair(got: float, expected: float, atol: float = 0.0) -> tuple[str, str]:
    """Both numbers with just enough digits to tell them apart.

    An expected value within ``atol`` of 0 is shown as 0: it is 0 in exact arithmetic, and
    rounding noise such as ``-4.44089e-16`` would only puzzle a student.  This is display
    only (the comparison used the value itself), and it is done only when ``got`` is not
    within ``atol`` of 0 either, so the pair shown still differs by more than the tolerance.
    """
    if abs(expected) <= atol and not abs(got) <= atol:  # (a NaN got is never within atol)
        expected = 0.0
    for digits in (6, 9, 12, 17):
        pair = (f"{got:.{digits}g}", f"{expected:.{digits}g}")
        if pair[0] != pair[1]:
            return pair
    return pair


def _describe(value: Any) -> str:
    if isinstance(value, tuple | list):
        return f"a {type(value).__name__} of {len(value)} item(s)"
    shape = getattr(value, "shape", None)
    return f"{type(value).__name__}" + (f" of shape {shape}" if shape is not None else "")


def _low_precision(raw: Any, spec: _Spec) -> str:
    """A note naming the outputs returned in a float type less precise than float64."""
    items = (raw,) if len(spec.outputs) == 1 else tuple(raw)
    low = [
        (name, np.asarray(item).dtype)
        for name, item in zip(spec.outputs, items, strict=True)
        if np.asarray(item).dtype in (np.float32, np.float16)
    ]
    if not low:
        return ""
    dtype = low[0][1]
    digits = {np.dtype(np.float32): 7, np.dtype(np.float16): 3}[np.dtype(dtype)]
    names = " and ".join(name for name, _ in low)
    return MSG_LOW_PRECISION.format(names=names, dtype=np.dtype(dtype).name, digits=digits)


def _as_outputs(raw: Any, spec: _Spec, expected: tuple) -> tuple[np.ndarray, ...]:
    n = len(spec.outputs)
    if n == 1:
        items = (raw,)
    else:
        if not isinstance(raw, tuple | list) or len(raw) != n:
            raise _BadOutput(
                MSG_WRONG_RETURN.format(
                    function=spec.function, returns=spec.returns, got=_describe(raw)
                )
            )
        items = tuple(raw)
    out = []
    for name, item, reference in zip(spec.outputs, items, expected, strict=True):
        if isinstance(item, str | bytes):
            raise _BadOutput(MSG_TEXT.format(name=name, kind=type(item).__name__))
        try:  # (iscomplexobj raises too, on a ragged list: inside the same guard)
            if np.iscomplexobj(item):
                raise _BadOutput(MSG_COMPLEX.format(name=name))
            array = np.array(item, dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise _BadOutput(MSG_NOT_NUMERIC.format(name=name, error=error)) from None
        if reference.shape == () and array.size == 1:
            array = array.reshape(())  # a number returned as a 1-element array is fine
        out.append(array)
    return tuple(out)


def _first_mismatch(got, expected, rtol, atol, mask, equal_nan=False):
    """Index of the first entry where ``got`` and ``expected`` differ, or None."""
    if got.shape != expected.shape:
        return "shape"
    close = np.isclose(got, expected, rtol=rtol, atol=atol, equal_nan=equal_nan)
    if mask is not None:
        close = close | ~mask
    if np.all(close):
        return None
    return tuple(int(i) for i in np.argwhere(~close)[0]) if np.ndim(close) else ()


def _index_text(index: tuple) -> str:
    return "" if not index else "[" + ", ".join(str(i) for i in index) + "]"


def _compare(spec, case, got, expected) -> tuple[list[str], list[str]]:
    """Messages for the wrong outputs, and the names of the wrong outputs."""
    messages, wrong = [], []
    for name, g, e in zip(spec.outputs, got, expected, strict=True):
        mask = case.masks.get(name)
        where = _first_mismatch(g, e, case.rtol, case.atol, mask)
        if where is None:
            continue
        wrong.append(name)
        if where == "shape":
            messages.append(MSG_WRONG_SHAPE.format(name=name, got=g.shape, expected=e.shape))
        elif np.isnan(g[where]):
            got_text, expected_text = _fmt_pair(np.nan, float(e[where]), case.atol)
            messages.append(
                MSG_HAS_NAN.format(name=name, index=_index_text(where), expected=expected_text)
            )
        else:
            got_text, expected_text = _fmt_pair(float(g[where]), float(e[where]), case.atol)
            messages.append(
                MSG_MISMATCH.format(
                    name=name,
                    index=_index_text(where),
                    got=got_text,
                    expected=expected_text,
                    rtol=case.rtol,
                    atol=case.atol,
                )
            )
    return messages, wrong


def _diagnose(spec, case, got, expected, wrong) -> list[str]:
    """Keys of the variants that explain every wrong output of this case."""
    if spec.unchanged is not None:
        key, index = spec.unchanged
        given = np.asarray(case.args[index], dtype=np.float64)
        if all(
            _first_mismatch(
                got[spec.outputs.index(name)], given, case.rtol, case.atol, case.masks.get(name)
            )
            is None
            for name in wrong
        ):
            return [key]
    keys: list[str] = []
    for key, variant in spec.variants:
        try:
            with _sandbox(record=False):
                produced = variant(*_fresh(case.args))
        except Exception:  # a variant that does not apply to this case
            continue
        if produced is None:
            continue
        produced = tuple(np.asarray(p, dtype=np.float64) for p in produced)
        explains = True
        for name in wrong:
            i = spec.outputs.index(name)
            mask = case.masks.get(name)
            differs = _first_mismatch(produced[i], expected[i], case.rtol, case.atol, mask, True)
            same = _first_mismatch(got[i], produced[i], case.rtol, case.atol, mask, True)
            if differs is None or same is not None:
                explains = False
                break
        if explains and key not in keys:
            keys.append(key)
    if case.nan_diagnosis is not None and any(np.isnan(g).any() for g in got):
        keys.append(case.nan_diagnosis)
    if not keys and spec.near_miss is not None and _near_miss(spec, case, got, expected, wrong):
        keys.append(spec.near_miss)
    if spec.properties is not None:
        for key in spec.properties(case, got):
            if key not in keys:
                keys.append(key)
    return keys


def _near_miss(spec: _Spec, case: _Case, got: tuple, expected: tuple, wrong: list[str]) -> bool:
    """Whether every wrong output is finite and within :data:`NEAR_MISS` of the expected,
    relative to that output's largest expected value in this case.  An output expected to
    be zero (to within the case's ``atol``) has no relative scale: any nonzero answer there
    is wrong, not "close", so such a case is never a near miss."""
    for name in wrong:
        i = spec.outputs.index(name)
        g, e = got[i], expected[i]
        if g.shape != e.shape or not (np.isfinite(g).all() and np.isfinite(e).all()):
            return False
        scale = float(np.abs(e).max(initial=0.0))
        if scale <= case.atol:
            return False
        if float(np.abs(g - e).max(initial=0.0)) > NEAR_MISS * scale:
            return False
    return True


def _fresh(args: tuple) -> tuple:
    """Writable deep copies, so a function that modifies its inputs changes nothing."""
    return copy.deepcopy(args)


def _select(spec: _Spec, cases: Any) -> tuple[_Case, ...]:
    battery = spec.battery()
    if cases is None:
        return battery
    valid = [case.name for case in battery]
    if isinstance(cases, str):
        names = [cases]
    elif isinstance(cases, bytes | bytearray) or not isinstance(cases, Iterable):
        raise TypeError(
            f"cases must be a case name (str), a sequence of them, or None, got "
            f"{type(cases).__name__} ({cases!r}); the cases of {spec.check} are {valid}."
        )
    else:
        names = list(cases)
        for i, name in enumerate(names):
            if not isinstance(name, str):
                raise TypeError(
                    f"cases[{i}] must be a case name (str), got {type(name).__name__} "
                    f"({name!r}); the cases of {spec.check} are {valid}."
                )
    if not names:
        raise ValueError(f"cases is empty; name at least one case of {spec.check}, or pass None.")
    by_name = {case.name: case for case in battery}
    for name in names:
        if name not in by_name:
            raise ValueError(
                MSG_UNKNOWN_CASE.format(case=name, check=spec.check, names=list(by_name))
            )
    return tuple(by_name[name] for name in names)


def _run_case(
    spec: _Spec,
    student: Callable,
    case: _Case,
    stderr: io.StringIO | None = None,
    seconds: float = CASE_TIME_LIMIT,
    stdout: io.StringIO | None = None,
) -> CaseResult:
    expected = tuple(np.asarray(e, dtype=np.float64) for e in spec.reference(*case.args))
    if seconds <= 0.0:
        details = MSG_BUDGET_SPENT.format(check=spec.check, seconds=CHECK_TIME_LIMIT)
        message = MSG_CASE_FAILED.format(case=case.name, details=details)
        return CaseResult(case.name, False, 0.0, 1.0, message, (), "TimedOut")
    printed = io.StringIO()
    try:
        return _run_case_captured(spec, student, case, expected, stderr, seconds, printed)
    finally:
        if stdout is not None:
            stdout.write(printed.getvalue())


def _run_case_captured(spec, student, case, expected, stderr, seconds, printed) -> CaseResult:
    with _sandbox(stderr=stderr, stdout=printed) as caught:
        try:
            with _time_limit(seconds):
                raw = student(*_fresh(case.args))
            if raw is None:
                text = printed.getvalue().strip()
                if text:
                    message = MSG_CASE_PRINTED_NONE.format(
                        case=case.name, function=spec.function, text=_first_line(text)
                    )
                    return CaseResult(case.name, False, 0.0, 1.0, message, (), "None", "printed")
                message = MSG_CASE_RETURNED_NONE.format(case=case.name, function=spec.function)
                return CaseResult(case.name, False, 0.0, 1.0, message, (), "None")
            got = _as_outputs(raw, spec, expected)
            low = _low_precision(raw, spec)
        except NotImplementedError:
            message = MSG_CASE_NOT_IMPLEMENTED.format(case=case.name)
            return CaseResult(case.name, False, 0.0, 1.0, message, (), "NotImplementedError")
        except SystemExit as exit_:
            details = MSG_EXITED.format(function=spec.function, code=exit_.code)
            message = MSG_CASE_FAILED.format(case=case.name, details=details)
            return CaseResult(case.name, False, 0.0, 1.0, message, (), "SystemExit")
        except _TimedOut:
            details = MSG_TIMED_OUT.format(function=spec.function, seconds=seconds)
            message = MSG_CASE_FAILED.format(case=case.name, details=details)
            return CaseResult(case.name, False, 0.0, 1.0, message, (), "TimedOut")
        except _BadOutput as bad:
            message = MSG_CASE_FAILED.format(case=case.name, details=bad)
            return CaseResult(case.name, False, 0.0, 1.0, message, problem="return")
        except KeyboardInterrupt:
            raise  # the user's own interrupt (Ctrl-C) stops the check
        except BaseException as error:  # Exception, and GeneratorExit or a student's own
            details = MSG_RAISED.format(
                function=spec.function, error_type=type(error).__name__, error=error
            )
            message = MSG_CASE_FAILED.format(case=case.name, details=details)
            return CaseResult(case.name, False, 0.0, 1.0, message, (), type(error).__name__)
    messages, wrong = _compare(spec, case, got, expected)
    if not wrong:
        return CaseResult(case.name, True, 1.0, 1.0, MSG_CASE_PASSED.format(case=case.name))
    problem = None
    if low:
        # Rounded values can look like a wrong formula (float32 rounds 999999.9997 to the
        # hard min 1e6): a precision problem is named, the values are not diagnosed.
        keys: list[str] = []
        messages.append(low)
        problem = "precision"
    else:
        keys = _diagnose(spec, case, got, expected, wrong)
        shapes = [
            got[spec.outputs.index(n)].shape != expected[spec.outputs.index(n)].shape for n in wrong
        ]
        if all(shapes):
            problem = "return"
    if caught:
        first = caught[0]
        messages.append(MSG_WARNED.format(category=first.category.__name__, message=first.message))
    message = MSG_CASE_FAILED.format(case=case.name, details=" ".join(messages))
    return CaseResult(case.name, False, 0.0, 1.0, message, tuple(keys), None, problem)


def _first_line(text: str, width: int = 80) -> str:
    return text.strip().splitlines()[0][:width]


def _closing_advice(spec: _Spec, failed: list[CaseResult], weak: list[str]) -> str:
    """The closing line when no mistake explains most wrong cases: about the return type,
    shape or precision when every wrong case is such a problem, else the generic advice."""
    problems = {r.problem for r in failed if r.error_type is None}
    if problems == {"precision"}:
        return MSG_FIX_PRECISION
    if problems and None not in problems:
        return MSG_FIX_RETURN.format(function=spec.function, returns=spec.returns)
    return MSG_NO_SINGLE_DIAGNOSIS if weak else MSG_NO_DIAGNOSIS


def _printed_advice(spec: _Spec, records: tuple[CaseResult, ...]) -> str:
    """The closing line when no case returned a value and some printed one: it says
    "every case" only when every case printed, else counts each way the cases failed."""
    printed = sum(r.problem == "printed" for r in records)
    if printed == len(records):
        return MSG_PRINTED_NOT_RETURNED.format(function=spec.function)
    counts = [MSG_COUNT_PRINTED.format(n=printed, n_cases=len(records))]
    unimplemented = sum(r.error_type == "NotImplementedError" for r in records)
    if unimplemented:
        counts.append(MSG_COUNT_NOT_IMPLEMENTED.format(n=unimplemented))
    silent = len(records) - printed - unimplemented
    if silent:
        counts.append(MSG_COUNT_RETURNED_NONE.format(n=silent))
    return MSG_SOME_PRINTED_NOT_RETURNED.format(function=spec.function, counts="; ".join(counts))


def _rank(key: str, count: int) -> tuple:
    """Sort key of a diagnosis: causes before symptoms, then the most wrong cases explained,
    then :data:`TIE_PRIORITY`, then the order of :data:`DIAGNOSES`."""
    priority = TIE_PRIORITY.index(key) if key in TIE_PRIORITY else len(TIE_PRIORITY)
    order = list(DIAGNOSES).index(key) if key in DIAGNOSES else len(DIAGNOSES)
    return (key in SYMPTOMS, -count, priority, order)


def _run(spec: _Spec, student: Any, cases: Any) -> CheckResult:
    selected = _select(spec, cases)
    n_cases = len(selected)
    if not callable(student):
        message = MSG_NOT_CALLABLE.format(function=spec.function, type=type(student).__name__)
        records = tuple(CaseResult(c.name, False, 0.0, 1.0, message) for c in selected)
        summary = MSG_SUMMARY.format(
            check=spec.check, n_passed=0, n_cases=n_cases, score=0, max_score=n_cases
        )
        return CheckResult(spec.check, 0.0, float(n_cases), False, (summary, message), records)
    stderr, stdout = io.StringIO(), io.StringIO()
    deadline = time.monotonic() + CHECK_TIME_LIMIT
    records = tuple(
        _run_case(
            spec,
            student,
            case,
            stderr,
            min(CASE_TIME_LIMIT, deadline - time.monotonic()),
            stdout,
        )
        for case in selected
    )
    counts = Counter(key for record in records for key in record.diagnoses)
    score = float(sum(r.score for r in records))
    ranked = tuple(sorted(counts, key=lambda k: _rank(k, counts[k])))
    feedback = [
        MSG_SUMMARY.format(
            check=spec.check,
            n_passed=int(score),
            n_cases=n_cases,
            score=score,
            max_score=float(n_cases),
        )
    ]
    failed = [r for r in records if not r.passed]
    if not failed:
        feedback.append(MSG_ALL_PASSED.format(function=spec.function))
    elif all(r.error_type in ("NotImplementedError", "None") for r in records):
        if any(r.problem == "printed" for r in records):
            feedback.extend(r.message for r in failed)
            feedback.append(_printed_advice(spec, records))
        else:
            feedback.append(MSG_NOT_IMPLEMENTED.format(function=spec.function))
    else:
        feedback.extend(r.message for r in failed)
        # A variant can match one case by coincidence (a case where that mistake happens to
        # give the same numbers): only one that explains at least half of the wrong outputs
        # is named the likely mistake.
        wrong = sum(r.error_type is None for r in failed)
        strong = [key for key in ranked if 2 * counts[key] >= wrong]
        weak = [key for key in ranked if key not in strong]
        if strong:
            explain = functools.partial(_explain, spec.check)
            feedback.append(MSG_LIKELY.format(key=strong[0], explanation=explain(strong[0])))
            feedback.extend(
                MSG_ALSO.format(key=key, explanation=explain(key)) for key in strong[1:3]
            )
        elif wrong:
            feedback.append(_closing_advice(spec, failed, weak))
        feedback.extend(
            MSG_WEAK.format(key=key, k=counts[key], n=wrong, explanation=_explain(spec.check, key))
            for key in weak[: max(0, 3 - len(strong))]
        )
        ranked = tuple(strong + weak)
    shown = stdout.getvalue().strip()
    if shown and not any(r.problem == "printed" for r in records):
        n_lines = len(shown.splitlines())
        feedback.append(MSG_STDOUT.format(n=n_lines, text=_first_line(shown)))
    written = stderr.getvalue().strip()
    if written:
        feedback.append(MSG_STDERR.format(text=written.splitlines()[0][:80]))
    return CheckResult(
        check=spec.check,
        score=score,
        max_score=float(n_cases),
        passed=not failed,
        feedback=tuple(feedback),
        cases=records,
        diagnoses=ranked,
    )


# ------------------------------------------------------------------ shared helpers
def _frozen(*arrays: Any) -> tuple:
    out = []
    for a in arrays:
        if isinstance(a, np.ndarray):
            a = np.array(a)
            a.setflags(write=False)
        out.append(a)
    return tuple(out)


def _mdp(P: np.ndarray, terminal: np.ndarray | None, initial: np.ndarray | None = None):
    n_states = P.shape[0]
    term = np.zeros(n_states, dtype=bool) if terminal is None else np.asarray(terminal, bool)
    if initial is None:
        live = ~term
        initial = live / live.sum()
    return TabularMDP.from_dense(P, initial=initial, terminal=term)


def _chain(n_states: int, terminal_last: bool) -> tuple[np.ndarray, np.ndarray]:
    """A line of states; action 0 moves left, action 1 right (walls stay put)."""
    P = np.zeros((n_states, 2, n_states))
    for s in range(n_states):
        P[s, 0, max(s - 1, 0)] = 1.0
        P[s, 1, min(s + 1, n_states - 1)] = 1.0
    terminal = np.zeros(n_states, dtype=bool)
    if terminal_last:
        terminal[-1] = True
        P[-1] = 0.0
        P[-1, :, -1] = 1.0
    return P, terminal


def _random_dynamics(rng: np.random.Generator, n_states: int, n_actions: int) -> np.ndarray:
    """Each (s, a) reaches two random successors (sometimes the same) with random weights."""
    P = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            targets = rng.integers(0, n_states, size=2)
            weights = rng.random(2) + 0.2
            for target, weight in zip(targets, weights / weights.sum(), strict=True):
                P[s, a, target] += weight
    return P


def _small_grid(slip: float = 0.0) -> GridWorld:
    return GridWorld.from_text("S.w\n..G", terrain_names={"w": "water"}, slip=slip)


def _softmax_rows(q: np.ndarray, temperature: float):
    """``tau log sum exp(Q/tau)`` and its policy: the 'max instead of min' variant."""
    values, policy = softmin_policy(-q, temperature)
    return -values, policy


def _expect_next(P: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``sum_s' P[s, a, s'] V[s']`` summing only over successors with ``P > 0``."""
    with np.errstate(invalid="ignore"):
        return np.where(P > 0, P * values[None, None, :], 0.0).sum(axis=-1)


def _start_distribution(demonstrations: Sequence[Trajectory], n_states: int) -> np.ndarray:
    starts = [int(xi.states[0]) for xi in demonstrations]
    return np.bincount(starts, minlength=n_states) / len(starts)


# --------------------------------------------------------------- margin task: Eq. 7.2.2
def _gap_reference(p, q, outcome_features, coefficients):
    p, q = np.asarray(p, float), np.asarray(q, float)
    gaps = p @ outcome_features - q @ outcome_features
    return (float(gaps @ coefficients),)


_GAP_VARIANTS = (
    ("gap_sign", lambda p, q, F, lam: (float((q - p) @ F @ lam),)),
    ("forgot_coefficients", lambda p, q, F, lam: (float(((p - q) @ F).sum()),)),
    ("ipm_max", lambda p, q, F, lam: (float(((p - q) @ F).max()),)),
    ("ignored_probabilities", lambda p, q, F, lam: (0.0 * float(lam.sum()),)),
)


@functools.cache
def _gap_battery() -> tuple[_Case, ...]:
    rng = np.random.default_rng(72)
    F = rng.integers(-2, 4, size=(5, 3)).astype(float)
    p = rng.random(5)
    p /= p.sum()
    q = rng.random(5)
    q /= q.sum()
    # two different distributions over 4 outcomes with the same means of f_1 and f_2
    G = np.array([[0.0, 1.0], [1.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    p_match = np.array([0.25, 0.25, 0.25, 0.25])
    q_match = np.array([0.4, 0.4, 0.1, 0.1])
    return (
        _Case("random distributions", _frozen(p, q, F, np.array([1.0, -2.0, 0.5]))),
        _Case("one function", _frozen(p, q, F[:, :1], np.array([3.0]))),
        _Case("p equals q", _frozen(p, p.copy(), F, np.array([2.0, 1.0, -1.0]))),
        _Case(
            "moments matched, distributions differ",
            _frozen(p_match, q_match, G, np.array([1.5, -0.5])),
        ),
        _Case("negative coefficients", _frozen(q, p, F, np.array([-1.0, -1.0, -3.0]))),
    )


_GAP_SPEC = _Spec(
    check="combination_gap",
    function="combination_gap",
    returns="a number",
    outputs=("gap",),
    battery=_gap_battery,
    reference=_gap_reference,
    variants=_GAP_VARIANTS,
)


def check_combination_gap(combination_gap: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``combination_gap``: the moment gap of a linear combination (Eq. 7.2.2).

    The student function must have the signature::

        combination_gap(p, q, outcome_features, coefficients) -> float

    * ``p``, ``q``: ndarray, shape ``(n_outcomes,)``: two distributions over a finite set of
      outcomes (trajectories);
    * ``outcome_features``: ndarray, shape ``(n_outcomes, n_functions)``: ``f_k(x)``;
    * ``coefficients``: ndarray, shape ``(n_functions,)``: ``lambda``;

    and return ``E_p[f] - E_q[f]`` for ``f = sum_k lambda_k f_k``.  Matching every moment
    ``E_p[f_k] = E_q[f_k]`` makes this 0 for every ``lambda`` ("Prove it in the margin").

    Battery: random distributions; one function; ``p == q``; two different distributions
    with matched moments; negative coefficients.  Diagnoses: ``gap_sign`` (``q - p``),
    ``forgot_coefficients``, ``ipm_max``, ``ignored_probabilities``.

    Parameters
    ----------
    combination_gap : callable
    cases : str or sequence of str, optional
        Run only these cases (names from :func:`case_names`); default all.

    Returns
    -------
    CheckResult
    """
    return _run(_GAP_SPEC, combination_gap, cases)


# -------------------------------------------------------- margin task: Eq. 7.2.7 (form)
def _family_reference(outcome_features, weights):
    return (softmin_policy(outcome_features @ weights, 1.0)[1],)


_FAMILY_VARIANTS = (
    ("cost_sign", lambda F, w: (softmin_policy(-(F @ w), 1.0)[1],)),
    ("not_normalised", lambda F, w: (np.exp(-(F @ w)),)),
)


def _family_properties(case: _Case, got: tuple) -> list[str]:
    probabilities = got[0]
    if probabilities.ndim == 1 and np.isfinite(probabilities).all():
        if abs(probabilities.sum() - 1.0) > 1e-6:
            return ["not_normalised"]
    return []


@functools.cache
def _family_battery() -> tuple[_Case, ...]:
    F = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rng = np.random.default_rng(77)
    many = rng.integers(0, 3, size=(8, 2)).astype(float)
    return (
        _Case("three outcomes", _frozen(F, np.array([1.0, 2.0]))),
        _Case("zero weights: uniform", _frozen(F, np.zeros(2))),
        _Case("eight outcomes", _frozen(many, np.array([0.5, -0.25]))),
        _Case(
            "large costs (log-sum-exp)",
            _frozen(F, np.array([1000.0, 1001.0])),
            nan_diagnosis="overflow",
        ),
        _Case(
            "large negative costs",
            _frozen(F, np.array([-800.0, -800.5])),
            nan_diagnosis="overflow",
        ),
    )


_FAMILY_SPEC = _Spec(
    check="exponential_family",
    function="maxent_distribution",
    returns="an array of probabilities",
    outputs=("probabilities",),
    battery=_family_battery,
    reference=_family_reference,
    variants=_FAMILY_VARIANTS,
    properties=_family_properties,
)


def check_exponential_family(maxent_distribution: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``maxent_distribution``: the maximum entropy form ``p ∝ exp(-cost)`` (Eq. 7.2.7).

    The student function must have the signature::

        maxent_distribution(outcome_features, weights) -> probabilities

    * ``outcome_features``: ndarray, shape ``(n_outcomes, n_features)``, ``phi(x)``;
    * ``weights``: ndarray, shape ``(n_features,)``, the Lagrange multipliers ``lambda``;

    and return the ndarray of shape ``(n_outcomes,)`` with
    ``p(x) = exp(-lambda . phi(x)) / Z``, the solution of the maximum entropy problem
    (Eqs. 7.2.4-7.2.6) found with Lagrange multipliers ("Derive this in the margin").

    Battery: three outcomes; zero weights (uniform); eight outcomes; large costs and large
    negative costs (a naive ``exp`` under- or overflows).  Diagnoses: ``cost_sign``,
    ``not_normalised`` (mass not conserved), ``overflow`` (explained in this exercise's
    notation, :data:`CHECK_DIAGNOSES`); a sign error wins a tie with overflow
    (:data:`TIE_PRIORITY`).

    Parameters
    ----------
    maxent_distribution : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_FAMILY_SPEC, maxent_distribution, cases)


# -------------------------------------------------- margin task: "Check it!" (gradient)
def _one_step_problem(outcome_features: np.ndarray, observed: np.ndarray):
    """One start state whose ``n`` actions are the outcomes, each ending in a goal."""
    n, d = outcome_features.shape
    P = np.zeros((2, n, 2))
    P[:, :, 1] = 1.0
    mdp = _mdp(P, np.array([False, True]), initial=np.array([1.0, 0.0]))
    features = np.zeros((2, n, d))
    features[0] = outcome_features
    demos = [Trajectory([0, 1], [int(x)]) for x in observed]
    return mdp, features, demos


def _likelihood_reference(outcome_features, weights, observed):
    mdp, features, demos = _one_step_problem(outcome_features, observed)
    return maxent_loss_and_gradient(mdp, features, demos, weights, horizon=1)


def _likelihood_parts(F, w, observed):
    cost = F @ w
    log_z = -softmin_policy(cost, 1.0)[0]
    expected = softmin_policy(cost, 1.0)[1] @ F
    return cost[observed], F[observed], log_z, expected


def _v_sign(F, w, observed):
    costs, phis, log_z, expected = _likelihood_parts(F, w, observed)
    return float(costs.mean() + log_z), expected - phis.mean(axis=0)


def _v_sum(F, w, observed):
    costs, phis, log_z, expected = _likelihood_parts(F, w, observed)
    return float(costs.sum() + log_z), phis.sum(axis=0) - expected


def _v_sum_all(F, w, observed):
    costs, phis, log_z, expected = _likelihood_parts(F, w, observed)
    n = len(costs)
    return float(costs.sum() + n * log_z), n * (phis.mean(axis=0) - expected)


def _v_log_z_sign(F, w, observed):
    costs, phis, log_z, expected = _likelihood_parts(F, w, observed)
    return float(costs.mean() - log_z), phis.mean(axis=0) + expected  # d/dw of that loss


def _v_no_log_z(F, w, observed):
    costs, phis, _, _ = _likelihood_parts(F, w, observed)
    return float(costs.mean()), phis.mean(axis=0)


def _v_uniform(F, w, observed):
    costs, phis, log_z, _ = _likelihood_parts(F, w, observed)
    return float(costs.mean() + log_z), phis.mean(axis=0) - F.mean(axis=0)


@functools.cache
def _likelihood_battery() -> tuple[_Case, ...]:
    F = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    return (
        _Case("four outcomes", _frozen(F, np.array([0.5, 1.0]), np.array([0, 3, 3, 1, 2]))),
        _Case("one observation", _frozen(F, np.array([1.0, -0.5]), np.array([2]))),
        _Case(
            "data match the model (gradient 0)",
            _frozen(F, np.zeros(2), np.array([0, 1, 2, 3])),
        ),
        _Case("all data on one outcome", _frozen(F, np.array([2.0, 0.0]), np.array([1, 1, 1]))),
        _Case(
            "large costs (log-sum-exp)",
            _frozen(F, np.array([-900.0, -901.0]), np.array([3, 0])),
            nan_diagnosis="overflow",
        ),
    )


_LIKELIHOOD_SPEC = _Spec(
    check="likelihood_gradient",
    function="nll_and_gradient",
    returns="a tuple (nll, gradient)",
    outputs=("nll", "gradient"),
    battery=_likelihood_battery,
    reference=_likelihood_reference,
    variants=(
        ("gradient_sign", _v_sign),
        ("sum_not_mean", _v_sum),
        ("sum_not_mean", _v_sum_all),
        ("forgot_log_z", _v_no_log_z),
        ("log_z_sign", _v_log_z_sign),
        ("uniform_expectation", _v_uniform),
    ),
)


def check_likelihood_gradient(nll_and_gradient: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``nll_and_gradient``: the likelihood of the exponential family and its gradient.

    The student function must have the signature::

        nll_and_gradient(outcome_features, weights, observed) -> (nll, gradient)

    * ``outcome_features``: ndarray ``(n_outcomes, n_features)``; ``weights``: ``(n_features,)``;
    * ``observed``: ndarray of int, shape ``(N,)``: the indices of the observed outcomes;

    returning ``nll = (1/N) sum_i lambda . phi(x_i) + log Z`` (a float) and its gradient
    ``mean_i phi(x_i) - E_p[phi]`` (ndarray ``(n_features,)``), for
    ``p(x) = exp(-lambda . phi(x)) / Z`` ("Check it!", footnote 13: plugging the MaxEnt
    family into Eq. 7.2.4 gives maximum likelihood, whose gradient is the moment gap).
    The reference is :func:`maxent_grid.maxent_loss_and_gradient` on a one-step MDP.

    Battery: four outcomes; one observation; data matching the model (gradient 0); all data
    on one outcome; large costs.  Diagnoses: ``gradient_sign``, ``sum_not_mean``,
    ``forgot_log_z``, ``log_z_sign``, ``uniform_expectation``, ``overflow``.

    Parameters
    ----------
    nll_and_gradient : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_LIKELIHOOD_SPEC, nll_and_gradient, cases)


# ---------------------------------------------------------------------- softmin backup
def _softmin_reference(q_values, temperature):
    return softmin_policy(q_values, temperature)


def _v_soft_hard_min(q, temperature):
    return softmin_policy(q, 0.0)


def _v_soft_max(q, temperature):
    if temperature == 0:
        return None
    return _softmax_rows(q, temperature)


def _v_soft_unit_temperature(q, temperature):
    if temperature in (0.0, 1.0):
        return None
    return softmin_policy(q, 1.0)


def _v_soft_unnormalised(q, temperature):
    if temperature == 0:
        return None
    values = softmin_policy(q, temperature)[0]
    return values, np.exp(-q / temperature)


def _v_soft_argmin(q, temperature):
    """tau = 0 with a one-hot argmin: ties not split."""
    if temperature != 0:
        return None
    values, _ = softmin_policy(q, 0.0)
    policy = np.zeros_like(q, dtype=np.float64)
    live = np.isfinite(values)
    policy[np.flatnonzero(live), np.argmin(q[live], axis=1)] = 1.0
    return values, policy


def _v_soft_wrong_axis(q, temperature):
    if temperature == 0 or q.shape[0] != q.shape[1]:
        return None
    values, policy = softmin_policy(q.T, temperature)
    return values, policy.T


def _softmin_properties(case: _Case, got: tuple) -> list[str]:
    q = case.args[0]
    values, policy = got
    keys = []
    if q.shape[0] != q.shape[1] and (
        values.shape == (q.shape[1],) or policy.shape == q.shape[::-1]
    ):
        keys.append("wrong_axis")  # one value per action, or the policy (actions, states)
    if policy.shape == q.shape and np.isfinite(policy).all():
        sums = policy.sum(axis=-1)
        live = np.isfinite(q).any(axis=-1)
        if np.any(np.abs(sums[live] - 1.0) > 1e-6):
            # columns that sum to 1 where rows should: normalised over the wrong axis
            by_column = np.allclose(policy.sum(axis=0), 1.0)
            keys.append("wrong_axis" if by_column else "policy_not_normalised")
    return keys


@functools.cache
def _softmin_battery() -> tuple[_Case, ...]:
    inf = np.inf
    rng = np.random.default_rng(71)
    return (
        _Case(
            "two actions, temperature 1",
            _frozen(np.array([[0.0, np.log(3.0)], [1.0, 1.0], [2.0, 0.0]]), 1.0),
        ),
        _Case(
            "three actions, temperature 0.5",
            _frozen(np.round(rng.random((3, 3)) * 4.0, 3), 0.5),
        ),
        _Case(
            "ties at temperature 0",
            _frozen(np.array([[1.0, 1.0, 2.0], [0.0, 3.0, 0.0], [5.0, 4.0, 4.0]]), 0.0),
            nan_diagnosis="temperature_zero",
        ),
        _Case(
            "forbidden actions (+inf)",
            _frozen(np.array([[0.0, inf, 1.0], [inf, inf, inf], [2.0, 2.0, inf]]), 1.0),
            nan_diagnosis="inf_row",
        ),
        _Case(
            "low temperature, large costs",
            _frozen(1e6 + np.array([[0.0, 1e-3], [2e-3, 0.0], [0.0, 0.0]]), 1e-3),
            rtol=0.0,
            # Q near 1e6 is stored to ulp(1e6) = 1.2e-10, which 1 / tau magnifies to 1.2e-7
            # in (V - Q) / tau: pi = exp((V - Q) / tau), the formula taught, and the
            # normalised shifted weights differ by up to about 3e-8 (0.2% of what the
            # wrong answers miss by).
            atol=1e-6,
            nan_diagnosis="overflow",
        ),
        _Case(
            "high temperature",
            _frozen(np.array([[0.0, 10.0, 20.0], [5.0, 5.0, 0.0]]), 100.0),
        ),
    )


_SOFTMIN_SPEC = _Spec(
    check="softmin_backup",
    function="softmin_backup",
    returns="a tuple (values, policy)",
    outputs=("values", "policy"),
    battery=_softmin_battery,
    reference=_softmin_reference,
    variants=(
        ("hard_min", _v_soft_hard_min),
        ("max_instead_of_min", _v_soft_max),
        ("temperature_ignored", _v_soft_unit_temperature),
        ("policy_not_normalised", _v_soft_unnormalised),
        ("wrong_axis", _v_soft_wrong_axis),
        ("temperature_zero", _v_soft_argmin),
    ),
    properties=_softmin_properties,
)


def check_softmin_backup(softmin_backup: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``softmin_backup``: the soft minimum over actions and the policy it induces.

    The student function must have the signature::

        softmin_backup(q_values, temperature) -> (values, policy)

    * ``q_values``: ndarray, shape ``(n_states, n_actions)``: ``Q(s, a)``; ``+inf`` marks a
      forbidden action;
    * ``temperature``: float ``tau >= 0``;

    returning ``values`` ``(n_states,)``, ``V(s) = -tau log sum_a exp(-Q(s, a)/tau)``, and
    ``policy`` ``(n_states, n_actions)``, ``pi(a|s) = exp((V(s) - Q(s, a))/tau)``.  At
    ``tau = 0``: ``V = min_a Q`` and the policy splits evenly among the minimising actions.
    A row with every action forbidden has ``V = +inf`` and a zero policy row.  The reference
    is :func:`maxent_grid.softmin_policy`.

    Battery: two actions at temperature 1; three actions at 0.5 (square, so a reduction over
    the wrong axis shows); ties at temperature 0; forbidden actions including a fully
    forbidden row; costs of 1e6 at temperature 1e-3; temperature 100.  Diagnoses:
    ``hard_min``, ``max_instead_of_min``, ``temperature_ignored``, ``temperature_zero``,
    ``policy_not_normalised``, ``wrong_axis``, ``overflow``, ``inf_row``.

    Parameters
    ----------
    softmin_backup : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_SOFTMIN_SPEC, softmin_backup, cases)


# ------------------------------------------------------------------ one Bellman backup
def _soft_backup_reference(P, cost, next_values, temperature, terminal):
    mdp = _mdp(P, terminal)
    sol = soft_value_iteration(
        mdp, cost, horizon=1, temperature=temperature, terminal_cost=next_values
    )
    return sol.values[0], sol.q_values[0], sol.policy[0]


def _with_terminal(values, q_values, policy, terminal, next_values):
    values, q_values, policy = np.array(values), np.array(q_values), np.array(policy)
    values[terminal] = next_values[terminal]
    q_values[terminal] = np.inf
    policy[terminal] = 0.0
    return values, q_values, policy


def _backup_variant(q_of, reduce=softmin_policy, keep_terminal=True, terminal_value=None):
    def variant(P, cost, next_values, temperature, terminal):
        q = q_of(P, cost, next_values)
        values, policy = reduce(q, temperature)
        if terminal_value is not None:  # e.g. V(g) = 0 in place of V_{t+1}(g)
            if not np.any(terminal) or np.all(next_values[terminal] == terminal_value):
                return None
            kept = np.where(terminal, terminal_value, next_values)
            return _with_terminal(values, q, policy, terminal, kept)
        if keep_terminal:
            return _with_terminal(values, q, policy, terminal, next_values)
        return values, q, policy

    return variant


def _q_right(P, cost, V):
    return cost + _expect_next(P, V)


def _q_transposed(P, cost, V):
    return cost + _expect_next(np.transpose(P, (2, 1, 0)), V)


def _q_no_cost(P, cost, V):
    return _expect_next(P, V)


def _reduce_hard(q, temperature):
    return softmin_policy(q, 0.0)


def _reduce_max(q, temperature):
    if temperature == 0:
        raise ValueError("not applicable")
    return _softmax_rows(q, temperature)


def _reduce_unit(q, temperature):
    if temperature in (0.0, 1.0):
        raise ValueError("not applicable")
    return softmin_policy(q, 1.0)


@functools.cache
def _soft_backup_battery() -> tuple[_Case, ...]:
    inf = np.inf
    rng = np.random.default_rng(73)
    P_chain, no_terminal = _chain(3, terminal_last=False)
    P_goal, goal = _chain(3, terminal_last=True)
    P_random = _random_dynamics(rng, 4, 2)
    cost_random = np.round(rng.random((4, 2)) * 3.0, 3)
    V_random = np.round(rng.random(4) * 2.0, 3)
    # stochastic dynamics with zero probabilities, next to a forbidden end state
    P_inf = np.zeros((3, 2, 3))
    P_inf[0, 0] = [0.5, 0.0, 0.5]
    P_inf[0, 1] = [0.0, 0.5, 0.5]
    P_inf[1, 0] = [1.0, 0.0, 0.0]
    P_inf[1, 1] = [0.0, 1.0, 0.0]
    P_inf[2, 0] = [0.2, 0.0, 0.8]
    P_inf[2, 1] = [0.0, 0.0, 1.0]
    grid = _small_grid()
    P_grid = grid.mdp.to_dense()
    cost_grid = grid.cost({"water": 3.0, "step_length": 1.0})
    V_grid = np.array([4.0, 3.0, 2.0, 3.0, 1.0, 0.0])
    return (
        _Case(
            "deterministic chain, temperature 1",
            _frozen(P_chain, np.ones((3, 2)), np.array([2.0, 1.0, 0.0]), 1.0, no_terminal),
        ),
        _Case(
            "stochastic dynamics, temperature 0.7",
            _frozen(P_random, cost_random, V_random, 0.7, np.zeros(4, dtype=bool)),
        ),
        _Case(
            "terminal state (goal)",
            _frozen(P_goal, np.ones((3, 2)), np.array([3.0, 1.0, 0.5]), 1.0, goal),
            masks={"q_values": np.broadcast_to(~goal[:, None], (3, 2))},
        ),
        _Case(
            "forbidden end state (+inf value)",
            _frozen(
                P_inf,
                np.array([[1.0, 0.5], [0.0, 0.0], [1.0, 2.0]]),
                np.array([0.0, inf, 1.0]),
                1.0,
                np.zeros(3, dtype=bool),
            ),
            nan_diagnosis="zero_times_inf",
        ),
        _Case(
            "temperature 0 (hard min), grid with a goal",
            _frozen(P_grid, cost_grid, V_grid, 0.0, np.array(grid.mdp.terminal)),
            masks={"q_values": np.broadcast_to(~grid.mdp.terminal[:, None], cost_grid.shape)},
            nan_diagnosis="temperature_zero",
        ),
        _Case(
            "low temperature, grid with a goal",
            _frozen(P_grid, cost_grid + 100.0, V_grid * 100.0, 0.01, np.array(grid.mdp.terminal)),
            masks={"q_values": np.broadcast_to(~grid.mdp.terminal[:, None], cost_grid.shape)},
            nan_diagnosis="overflow",
        ),
    )


_SOFT_BACKUP_SPEC = _Spec(
    check="soft_backup",
    function="soft_backup",
    returns="a tuple (values, q_values, policy)",
    outputs=("values", "q_values", "policy"),
    battery=_soft_backup_battery,
    reference=_soft_backup_reference,
    variants=(
        ("hard_min", _backup_variant(_q_right, _reduce_hard)),
        ("forgot_terminal", _backup_variant(_q_right, keep_terminal=False)),
        ("forgot_terminal", _backup_variant(_q_right, terminal_value=0.0)),
        ("transposed_P", _backup_variant(_q_transposed)),
        ("forgot_cost", _backup_variant(_q_no_cost)),
        ("max_instead_of_min", _backup_variant(_q_right, _reduce_max)),
        ("temperature_ignored", _backup_variant(_q_right, _reduce_unit)),
    ),
)


def check_soft_backup(soft_backup: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``soft_backup``: one soft Bellman backup ``V_{t+1} -> (V_t, Q_t, pi_t)``.

    The student function must have the signature::

        soft_backup(P, cost, next_values, temperature, terminal) -> (values, q_values, policy)

    * ``P``: ndarray ``(n_states, n_actions, n_states)``, ``P[s, a, s'] = P(s'|s, a)``;
    * ``cost``: ndarray ``(n_states, n_actions)``, ``c(s, a)`` (``+inf``: forbidden);
    * ``next_values``: ndarray ``(n_states,)``, ``V_{t+1}`` (``+inf``: a forbidden state);
    * ``temperature``: float ``tau >= 0``; ``terminal``: bool ndarray ``(n_states,)``;

    returning ``Q_t(s, a) = c(s, a) + sum_s' P(s'|s, a) V_{t+1}(s')`` (summing only over
    successors with ``P > 0``), ``V_t = softmin_tau Q_t`` and ``pi_t = exp((V_t - Q_t)/tau)``
    (hard min with ties split evenly at ``tau = 0``).  A terminal state ``g`` takes no
    action: ``V_t(g) = V_{t+1}(g)``, a zero policy row (its ``q_values`` row is not checked;
    the library puts ``+inf`` there).  The reference is one step of
    :func:`maxent_grid.soft_value_iteration` (``horizon=1``, ``terminal_cost=next_values``).

    Battery: a deterministic chain; random stochastic dynamics; a chain ending in a goal; a
    next value of ``+inf`` reached with probability 0 from some actions; a grid with a goal
    at temperature 0 and at temperature 0.01 with costs near 100.  Diagnoses: ``hard_min``,
    ``forgot_terminal``, ``transposed_P``, ``forgot_cost``, ``max_instead_of_min``,
    ``temperature_ignored``, ``zero_times_inf``, ``temperature_zero``, ``overflow``.

    Parameters
    ----------
    soft_backup : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_SOFT_BACKUP_SPEC, soft_backup, cases)


# ---------------------------------------------------------------------- forward step
def _forward_reference(P, distribution, policy, terminal):
    mdp = _mdp(P, terminal)
    return (forward_visitation(mdp, policy[None], initial=distribution).states[1],)


def _push(P, distribution, policy, terminal, *, axes="sat", keep=True, use_policy=True):
    if use_policy == "uniform":  # every action equally likely, whatever pi says
        weights = np.full_like(policy, 1.0 / policy.shape[1])
    else:
        weights = policy if use_policy else np.ones_like(policy)
    rho = distribution[:, None] * weights
    rho[terminal] = 0.0
    moved = np.einsum("sa,sat->t", rho, P if axes == "sat" else np.transpose(P, (2, 1, 0)))
    if keep:
        moved = moved + np.where(terminal, distribution, 0.0)
    return (moved,)


def _forward_properties(case: _Case, got: tuple) -> list[str]:
    distribution = case.args[1]
    nxt = got[0]
    if nxt.shape == distribution.shape and np.isfinite(nxt).all():
        if abs(nxt.sum() - distribution.sum()) > 1e-6 or (nxt < -1e-12).any():
            return ["mass_not_conserved"]
    return []


@functools.cache
def _forward_battery() -> tuple[_Case, ...]:
    rng = np.random.default_rng(74)
    P_chain, no_terminal = _chain(4, terminal_last=False)
    P_goal, goal = _chain(4, terminal_last=True)
    right = np.tile([0.0, 1.0], (4, 1))
    right_goal = right.copy()
    right_goal[goal] = 0.0
    P_random = _random_dynamics(rng, 4, 3)
    policy_random = rng.random((4, 3)) + 0.1
    policy_random /= policy_random.sum(axis=1, keepdims=True)
    dist_random = rng.random(4) + 0.1
    dist_random /= dist_random.sum()
    grid = _small_grid(slip=0.2)
    sol = soft_value_iteration(grid.mdp, grid.cost({"water": 2.0, "step_length": 1.0}), horizon=1)
    P_walk = np.zeros((4, 1, 4))
    for s in range(4):
        P_walk[s, 0, (s - 1) % 4] = 0.5
        P_walk[s, 0, (s + 1) % 4] = 0.5
    return (
        _Case(
            "deterministic chain",
            _frozen(P_chain, np.array([1.0, 0.0, 0.0, 0.0]), right, no_terminal),
        ),
        _Case(
            "stochastic dynamics and policy",
            _frozen(P_random, dist_random, policy_random, np.zeros(4, dtype=bool)),
        ),
        _Case(
            "mass arrives at the goal",
            _frozen(P_goal, np.array([0.0, 0.25, 0.75, 0.0]), right_goal, goal),
        ),
        _Case(
            "mass at the goal stays",
            _frozen(P_goal, np.array([0.5, 0.0, 0.0, 0.5]), right_goal, goal),
        ),
        _Case(
            "slippery grid with a goal",
            _frozen(
                grid.mdp.to_dense(),
                np.array([0.3, 0.2, 0.1, 0.2, 0.1, 0.1]),
                np.array(sol.policy[0]),
                np.array(grid.mdp.terminal),
            ),
        ),
        _Case(
            "symmetric random walk (one action)",
            _frozen(P_walk, np.array([0.7, 0.1, 0.2, 0.0]), np.ones((4, 1)), np.zeros(4, bool)),
        ),
    )


_FORWARD_SPEC = _Spec(
    check="forward_step",
    function="forward_step",
    returns="next_distribution, an array of shape (n_states,)",
    outputs=("next_distribution",),
    battery=_forward_battery,
    reference=_forward_reference,
    variants=(
        ("forgot_terminal", lambda P, d, pi, term: _push(P, d, pi, term, keep=False)),
        ("transposed_P", lambda P, d, pi, term: _push(P, d, pi, term, axes="tas")),
        ("policy_ignored", lambda P, d, pi, term: _push(P, d, pi, term, use_policy=False)),
        ("policy_ignored", lambda P, d, pi, term: _push(P, d, pi, term, use_policy="uniform")),
    ),
    properties=_forward_properties,
    unchanged=("forward_no_step", 1),  # next_distribution is distribution
)


def check_forward_step(forward_step: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``forward_step``: one step of forward visitation ``D_t -> D_{t+1}``.

    The student function must have the signature::

        forward_step(P, distribution, policy, terminal) -> next_distribution

    * ``P``: ndarray ``(n_states, n_actions, n_states)``, ``P[s, a, s'] = P(s'|s, a)``;
    * ``distribution``: ndarray ``(n_states,)``, ``D_t``;
    * ``policy``: ndarray ``(n_states, n_actions)``, ``pi_t(a|s)``: rows sum to 1, except the
      all-zero rows of terminal states;
    * ``terminal``: bool ndarray ``(n_states,)``;

    returning ``D_{t+1}(s') = sum_{s, a} D_t(s) pi_t(a|s) P(s'|s, a) + [s' terminal] D_t(s')``
    (terminal states take no action and keep their mass), shape ``(n_states,)``.  The
    reference is one step of :func:`maxent_grid.forward_visitation`.

    Battery: a deterministic chain; random stochastic dynamics and policy; mass arriving at
    a goal; mass already at the goal; a slippery grid with a goal; a symmetric random walk
    with one action.  Diagnoses: ``forward_no_step`` (the distribution came back
    unchanged; checked first), ``forgot_terminal``, ``mass_not_conserved``,
    ``transposed_P``, ``policy_ignored``.

    Parameters
    ----------
    forward_step : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_FORWARD_SPEC, forward_step, cases)


# ------------------------------------------------------------------- MaxEnt gradient
def _gradient_reference(P, features, demonstrations, weights, horizon, terminal):
    mdp = _mdp(P, terminal)
    return (maxent_loss_and_gradient(mdp, features, demonstrations, weights, horizon=horizon)[1],)


def _model_counts(P, features, weights, horizon, start, terminal):
    mdp = _mdp(P, terminal)
    ev = expected_visitation(mdp, features @ weights, horizon=horizon, initial=start)
    return expected_feature_counts(features, ev)


def _gradient_variant(kind: str):
    def variant(P, features, demonstrations, weights, horizon, terminal):
        demos = list(demonstrations)
        counts = feature_counts(features, demos)
        start = _start_distribution(demos, P.shape[0])
        empirical = counts.mean(axis=0)
        if kind == "sign":
            return (_model_counts(P, features, weights, horizon, start, terminal) - empirical,)
        if kind == "sum":
            return (
                counts.sum(axis=0) - _model_counts(P, features, weights, horizon, start, terminal),
            )
        if kind == "sum_all":  # the sum of the per-demonstration gaps: N x the gradient
            model = _model_counts(P, features, weights, horizon, start, terminal)
            return (len(demos) * (empirical - model),)
        if kind == "uniform_all":  # uniform over every state, terminal ones included
            uniform = np.full(P.shape[0], 1.0 / P.shape[0])
            return (empirical - _model_counts(P, features, weights, horizon, uniform, terminal),)
        if kind == "uniform_start":
            live = ~np.asarray(terminal)
            uniform = live / live.sum()
            return (empirical - _model_counts(P, features, weights, horizon, uniform, terminal),)
        if kind == "first_start":
            first = np.zeros(P.shape[0])
            first[int(demos[0].states[0])] = 1.0
            return (empirical - _model_counts(P, features, weights, horizon, first, terminal),)
        if kind == "forgot_terminal":
            if not np.any(terminal):
                return None
            no_terminal = np.zeros_like(np.asarray(terminal))
            return (empirical - _model_counts(P, features, weights, horizon, start, no_terminal),)
        if kind in ("horizon_plus", "horizon_minus", "horizon_longest"):
            h = {
                "horizon_plus": horizon + 1,
                "horizon_minus": horizon - 1,
                "horizon_longest": max(len(xi) for xi in demos),  # not the model's own
            }[kind]
            if h < 1 or h == horizon:
                return None
            return (empirical - _model_counts(P, features, weights, h, start, terminal),)
        raise AssertionError(kind)

    return variant


@functools.cache
def _gradient_battery() -> tuple[_Case, ...]:
    P_chain, goal = _chain(4, terminal_last=True)
    chain_features = np.zeros((4, 2, 2))
    chain_features[:, :, 0] = 1.0  # a step
    chain_features[:, 0, 1] = 1.0  # a move to the left
    chain_demo = [Trajectory([0, 1, 2, 3], [1, 1, 1])]

    grid = _small_grid()
    mdp = grid.mdp.with_initial([0.5, 0.0, 0.0, 0.5, 0.0, 0.0])
    true_cost = grid.cost({"water": 2.0, "step_length": 1.0})
    goal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    sol = soft_value_iteration(mdp, true_cost, horizon=4, terminal_cost=goal_cost)
    grid_demos = sample_trajectories(mdp, sol, 6, rng=11)
    slippery = _small_grid(slip=0.2)
    slip_sol = soft_value_iteration(slippery.mdp, true_cost, horizon=3)
    slip_demos = sample_trajectories(slippery.mdp, slip_sol, 5, rng=12)

    def on_grid(horizon: int) -> tuple:
        """The grid's demonstrations (horizon-4 paths to the goal) at ``horizon``."""
        dense, terminal = grid.mdp.to_dense(), np.array(grid.mdp.terminal)
        return _frozen(
            dense, grid.features, grid_demos, np.array([0.2, 1.0, 0.5]), horizon, terminal
        )

    P_flat, no_terminal = _chain(3, terminal_last=False)
    flat = np.broadcast_to(np.array([1.0, 0.5]), (3, 2, 2)).copy()
    flat_demos = [Trajectory([0, 1, 2], [1, 1]), Trajectory([1, 0, 0], [0, 0])]
    return (
        _Case(
            "one demonstration on a chain",
            _frozen(P_chain, chain_features, chain_demo, np.array([1.0, 0.5]), 3, goal),
        ),
        _Case("grid, two start states, paths end at the goal", on_grid(4)),
        _Case("paths end at the goal well before the horizon", on_grid(7)),
        _Case(
            "slippery grid (stochastic dynamics)",
            _frozen(
                slippery.mdp.to_dense(),
                slippery.features,
                slip_demos,
                np.array([0.0, 1.5, 1.0]),
                3,
                np.array(slippery.mdp.terminal),
            ),
        ),
        _Case(
            "every step has the same features (gradient 0)",
            _frozen(P_flat, flat, flat_demos, np.array([1.0, 1.0]), 2, no_terminal),
        ),
        _Case(
            "horizon 1",
            _frozen(
                P_chain,
                chain_features,
                [Trajectory([1, 2], [1]), Trajectory([1, 0], [0])],
                np.array([0.5, 0.0]),
                1,
                goal,
            ),
        ),
    )


_GRADIENT_SPEC = _Spec(
    check="maxent_gradient",
    function="maxent_gradient",
    returns="gradient, an array of shape (n_features,)",
    outputs=("gradient",),
    battery=_gradient_battery,
    reference=_gradient_reference,
    variants=(
        ("gradient_sign", _gradient_variant("sign")),
        ("sum_not_mean", _gradient_variant("sum")),
        ("sum_not_mean", _gradient_variant("sum_all")),
        ("wrong_start", _gradient_variant("uniform_start")),
        ("wrong_start", _gradient_variant("uniform_all")),
        ("wrong_start", _gradient_variant("first_start")),
        ("forgot_terminal", _gradient_variant("forgot_terminal")),
        ("horizon", _gradient_variant("horizon_plus")),
        ("horizon", _gradient_variant("horizon_minus")),
        ("horizon", _gradient_variant("horizon_longest")),
    ),
    near_miss="sampled_expectation",
)


def check_maxent_gradient(maxent_gradient: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``maxent_gradient``: the gradient of the MaxEnt loss, the moment gap (Eq. 7.2.8).

    The student function must have the signature::

        maxent_gradient(P, features, demonstrations, weights, horizon, terminal) -> gradient

    * ``P``: ndarray ``(n_states, n_actions, n_states)``;
    * ``features``: ndarray ``(n_states, n_actions, n_features)``, ``phi(s, a)``;
    * ``demonstrations``: list of :class:`~maxent_grid.Trajectory` (``.states`` of length
      ``L + 1``, ``.actions`` of length ``L``; ``L == horizon``, or fewer steps ending in a
      terminal state);
    * ``weights``: ndarray ``(n_features,)``, ``theta``: the cost is ``features @ weights``;
    * ``horizon``: int, the number of actions; ``terminal``: bool ndarray ``(n_states,)``;

    returning, at temperature 1 and terminal cost 0, the gradient of
    ``L(theta) = (1/N) sum_i [cost(xi_i) + log Z(s_0^i)]``::

        mean_i sum_t phi(s_t^i, a_t^i) - E_theta[sum_t phi(s_t, a_t)]

    with the model started from the demonstrations' empirical start distribution: empirical
    minus expected feature counts, ndarray ``(n_features,)``.  The reference is
    :func:`maxent_grid.maxent_loss_and_gradient`.

    Battery: one demonstration on a chain with a goal; a grid with two start states and
    paths ending at the goal, at their own horizon and at a longer one (the model runs the
    horizon given, not the demonstrations' length); a slippery grid; an MDP where every
    step has the same features (gradient 0); horizon 1.  Diagnoses: ``gradient_sign``
    (empirical and expected swapped), ``sum_not_mean``, ``wrong_start``,
    ``forgot_terminal``, ``horizon``, and ``sampled_expectation`` for an answer within a
    few percent of the exact one that no mistake explains (a sampled estimate).

    Parameters
    ----------
    maxent_gradient : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_GRADIENT_SPEC, maxent_gradient, cases)


# ---------------------------------------------------------------------- LEARCH round
def _learch_data(
    P, features, demonstrations, cost, horizon, terminal, *, start=None, final: bool | str = False
):
    """The LEARCH data set; ``final=True`` counts ``s_T`` on both sides (the model's state
    visits, the demonstrations' every state), ``final="demo"`` on the teacher's only."""
    demos = list(demonstrations)
    n_states = P.shape[0]
    if start is None:
        start = _start_distribution(demos, n_states)
    mdp = _mdp(P, terminal)
    ev = expected_visitation(mdp, cost, horizon=horizon, initial=start)
    model = np.array(ev.states) if final is True else ev.state_actions.sum(axis=1)
    demo = np.zeros(n_states)
    for xi in demos:
        np.add.at(demo, xi.states if final else xi.states[:-1], 1.0)
    demo /= len(demos)
    X = np.vstack([features, features])
    y = np.concatenate([np.ones(n_states), -np.ones(n_states)])
    w = np.concatenate([model, demo])
    return X, y, w


def _learch_fit(regressor, X, y, w, unweighted: bool = False):
    """Fit a copy of ``regressor`` on the rows of non-zero weight; ``unweighted=True``
    gives those rows weight 1.

    (Keeping every row, each of weight 1, is no variant: each state then has a row of
    target +1 and one of -1 with the same features, the fit predicts 0 everywhere and the
    cost comes back unchanged, which is the ``learch_no_update`` diagnosis.)
    """
    keep = w > 0
    h = copy.deepcopy(regressor)
    weights = np.ones(int(keep.sum())) if unweighted else w[keep]
    h.fit(X[keep], y[keep], weights)
    return h


def _learch_reference(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
    X, y, w = _learch_data(P, features, demonstrations, cost, horizon, terminal)
    h = _learch_fit(regressor, X, y, w)
    return (cost + step_size * h.predict(features),)


def _learch_variant(kind: str):
    def variant(P, features, demonstrations, cost, horizon, terminal, step_size, regressor):
        options = {}
        if kind == "uniform_start":
            live = ~np.asarray(terminal)
            options["start"] = live / live.sum()
        if kind == "final":
            options["final"] = True
        if kind == "final_demo":  # s_T counted for the teacher only
            options["final"] = "demo"
        X, y, w = _learch_data(P, features, demonstrations, cost, horizon, terminal, **options)
        if kind == "least_squares":
            regressor = LinearLeastSquares()
        h = _learch_fit(regressor, X, y, w, unweighted=kind == "unweighted")
        step = h.predict(features)
        if kind == "sign":
            return (cost - step_size * step,)
        if kind == "no_step":
            return (cost + step,)
        if kind == "replaced":
            return (step_size * step,)
        if kind == "replaced_no_step":
            return (step,)
        return (cost + step_size * step,)

    return variant


@functools.cache
def _learch_battery() -> tuple[_Case, ...]:
    P_chain, goal = _chain(4, terminal_last=True)
    chain_features = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.0, 0.0]])
    chain_demos = [Trajectory([0, 1, 2, 3], [1, 1, 1])]

    grid = GridWorld.from_text(
        """
        S.ww
        .g.w
        ..gG
        """,
        terrain_names={"w": "water", "g": "grass"},
    )
    terrain = grid.features[:, 0, :-1]  # one-hot terrain of each state
    true_cost = grid.cost({"water": 3.0, "grass": 0.5, "step_length": 1.0})
    goal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    sol = soft_value_iteration(grid.mdp, true_cost, horizon=6, terminal_cost=goal_cost)
    grid_demos = sample_trajectories(grid.mdp, sol, 8, rng=21)
    rng = np.random.default_rng(75)
    uneven = np.round(1.0 + rng.random(grid.n_states), 3)

    P_line = np.zeros((3, 1, 3))
    P_line[0, 0, 1] = P_line[1, 0, 2] = P_line[2, 0, 2] = 1.0
    line_features = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    no_terminal = np.zeros(3, dtype=bool)
    return (
        _Case(
            "chain, linear least squares",
            _frozen(
                P_chain, chain_features, chain_demos, np.ones(4), 3, goal, 0.5, LinearLeastSquares()
            ),
        ),
        _Case(
            "grid with terrain, regression tree, constant cost",
            _frozen(
                grid.mdp.to_dense(),
                terrain,
                grid_demos,
                np.ones(grid.n_states),
                6,
                np.array(grid.mdp.terminal),
                0.5,
                RegressionTree(max_depth=2),
            ),
        ),
        _Case(
            "grid with terrain, uneven cost, step size 1",
            _frozen(
                grid.mdp.to_dense(),
                terrain,
                grid_demos,
                uneven,
                6,
                np.array(grid.mdp.terminal),
                1.0,
                RegressionTree(max_depth=2),
            ),
        ),
        _Case(
            "grid, linear least squares, step size 0.25",
            _frozen(
                grid.mdp.to_dense(),
                terrain,
                grid_demos[:3],
                uneven,
                6,
                np.array(grid.mdp.terminal),
                0.25,
                LinearLeastSquares(),
            ),
        ),
        _Case(
            # a split on a coordinate is not a plane through them: a function that swaps in
            # least squares for the regressor it was given fails here
            "grid with cell coordinates, regression tree of depth 1",
            _frozen(
                grid.mdp.to_dense(),
                grid.state_cells.astype(np.float64),
                grid_demos,
                uneven,
                6,
                np.array(grid.mdp.terminal),
                0.5,
                RegressionTree(max_depth=1),
            ),
        ),
        _Case(
            "one possible path: teacher and model agree",
            _frozen(
                P_line,
                line_features,
                [Trajectory([0, 1, 2], [0, 0])],
                np.array([1.0, 2.0, 0.5]),
                2,
                no_terminal,
                0.5,
                LinearLeastSquares(),
            ),
        ),
    )


_LEARCH_SPEC = _Spec(
    check="learch_round",
    function="learch_round",
    returns="new_cost, an array of shape (n_states,)",
    outputs=("new_cost",),
    battery=_learch_battery,
    reference=_learch_reference,
    variants=(
        ("learch_sign", _learch_variant("sign")),
        ("learch_no_step", _learch_variant("no_step")),
        ("learch_replaced", _learch_variant("replaced")),
        ("learch_replaced", _learch_variant("replaced_no_step")),
        ("learch_unweighted", _learch_variant("unweighted")),
        ("learch_regressor", _learch_variant("least_squares")),
        ("wrong_start", _learch_variant("uniform_start")),
        ("learch_final_state", _learch_variant("final")),
        ("learch_final_state", _learch_variant("final_demo")),
    ),
    unchanged=("learch_no_update", 3),  # new_cost is cost
)


def check_learch_round(learch_round: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``learch_round``: one round of MaxEnt-LEARCH on a state cost (chapter Sec. 7.3).

    The student function must have the signature::

        learch_round(P, features, demonstrations, cost, horizon, terminal, step_size,
                     regressor) -> new_cost

    * ``P``: ndarray ``(n_states, n_actions, n_states)``;
    * ``features``: ndarray ``(n_states, n_features)``, state features ``f(s)``;
    * ``demonstrations``: list of :class:`~maxent_grid.Trajectory`;
    * ``cost``: ndarray ``(n_states,)``, the current state cost ``s_t(f)`` (paid by every
      action taken in a state);
    * ``horizon``: int; ``terminal``: bool ndarray ``(n_states,)``; ``step_size``: float
      ``alpha_t``;
    * ``regressor``: a fresh, unfitted object with ``fit(X, y, sample_weight)`` and
      ``predict(X)`` (:class:`~maxent_grid.irl.regressors.LinearLeastSquares` or
      :class:`~maxent_grid.irl.regressors.RegressionTree`); use it, once;

    and perform the four steps of the pseudo-code at temperature 1 and terminal cost 0,
    with the exact expected visits in place of samples: (a) the MaxEnt policy of ``cost``
    and its expected visits per trajectory ``model[s] = sum_t sum_a rho_t(s, a)``, started
    from the demonstrations' start distribution; (b) the teacher's visits
    ``demo[s] = (1/N) sum_i #{t < L_i : s_t^i = s}`` and the data set of rows
    ``(f(s), +1)`` weighted ``model[s]`` and ``(f(s), -1)`` weighted ``demo[s]`` (rows of
    weight 0 may be dropped); (c)
    ``h = regressor.fit(X, y, sample_weight=w)``; (d) return
    ``cost + step_size * h.predict(features)``, ndarray ``(n_states,)``.

    Battery: a chain with a goal and linear least squares; a terrain grid with a regression
    tree from a constant cost and from an uneven cost; linear least squares with few
    demonstrations; a depth-1 tree on cell coordinates (where least squares in its place
    gives another step); an MDP with one possible path (teacher and model agree: the cost
    is unchanged).  Diagnoses: ``learch_no_update`` (the cost came back unchanged: the step
    not added, or its result not assigned or returned; checked first), ``learch_sign``,
    ``learch_no_step``, ``learch_replaced``, ``learch_unweighted`` (the visited states'
    rows given weight 1), ``learch_regressor``, ``wrong_start``, ``learch_final_state``
    (``s_T`` counted on both sides or on the teacher's only).

    Parameters
    ----------
    learch_round : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_LEARCH_SPEC, learch_round, cases)


# ------------------------------------------------------------- anomaly score (Sec. 7.4)
def _ll_reference(P, cost, trajectory, horizon, temperature, terminal):
    mdp = _mdp(P, terminal)
    sol = soft_value_iteration(mdp, cost, horizon=horizon, temperature=temperature)
    return (trajectory_log_likelihood(mdp, sol, trajectory),)


def _ll_variant(kind: str):
    def variant(P, cost, trajectory, horizon, temperature, terminal):
        mdp = _mdp(P, terminal)
        tau = 1.0 if kind == "unit" else temperature
        if kind == "no_terminal":  # the DP ignores `terminal`: the goal keeps paying cost
            if not np.any(terminal):
                return None
            open_mdp = _mdp(P, np.zeros_like(np.asarray(terminal)))
            sol = soft_value_iteration(open_mdp, cost, horizon=horizon, temperature=tau)
            path_cost = trajectory_cost(mdp, cost, trajectory)
            return (-path_cost / tau - sol.log_partition[int(trajectory.states[0])],)
        if kind == "unit" and temperature == 1.0:
            return None
        path_cost = trajectory_cost(mdp, cost, trajectory)
        sol = soft_value_iteration(mdp, cost, horizon=horizon, temperature=tau)
        s0 = int(trajectory.states[0])
        log_z = sol.log_partition
        if kind == "final_state":  # c(s_T) added: the cheapest action of the last state
            final = float(np.min(np.asarray(cost)[int(trajectory.states[-1])]))
            return (-(path_cost + final) / tau - log_z[s0],) if final != 0.0 else None
        if kind == "no_log_z":
            return (-path_cost / tau,)
        if kind == "log_z_sign":
            return (-path_cost / tau + log_z[s0],)
        if kind == "planner":
            hard = soft_value_iteration(mdp, cost, horizon=horizon, temperature=0.0)
            return (-(path_cost - hard.values[0][s0]) / tau,)
        if kind == "state_zero":
            if s0 == 0:
                return None
            return (-path_cost / tau - log_z[0],)
        if kind == "cost_not_tempered":  # -cost - log Z_tau
            return (-path_cost - log_z[s0],) if tau != 1.0 else None
        if kind == "log_z_not_tempered":  # -cost / tau - log Z_1
            if tau == 1.0:
                return None
            unit = soft_value_iteration(mdp, cost, horizon=horizon, temperature=1.0)
            return (-path_cost / tau - unit.log_partition[s0],)
        if kind == "log_z_undivided":  # log Z taken as -V_0, not -V_0 / tau
            return (-path_cost / tau + sol.values[0][s0],) if tau != 1.0 else None
        if kind in ("horizon_plus", "horizon_minus", "horizon_own"):
            h = {
                "horizon_plus": horizon + 1,
                "horizon_minus": horizon - 1,
                "horizon_own": len(trajectory),  # the path's length, not the model's horizon
            }[kind]
            if h == horizon or h < max(1, len(trajectory)):
                return None
            other = soft_value_iteration(mdp, cost, horizon=h, temperature=tau)
            return (-path_cost / tau - other.log_partition[s0],)
        return (-path_cost / tau - log_z[s0],)

    return variant


@functools.cache
def _ll_battery() -> tuple[_Case, ...]:
    grid = GridWorld.from_text(
        """
        S..
        .w.
        ..G
        """,
        terrain_names={"w": "water"},
    )
    P = grid.mdp.to_dense()
    terminal = np.array(grid.mdp.terminal)
    cost = grid.cost({"water": 2.0, "step_length": 1.0})
    forbidden = cost.copy()
    forbidden[grid.state_of(0, 1), 2] = np.inf  # no stepping down from (0, 1)
    up, right, down, left = 0, 1, 2, 3
    s = grid.state_of

    def path(cells, actions):
        return Trajectory([s(r, c) for r, c in cells], actions)

    shortest = path([(0, 0), (0, 1), (0, 2), (1, 2), (2, 2)], [right, right, down, down])
    through_water = path([(0, 0), (0, 1), (1, 1), (1, 2), (2, 2)], [right, down, right, down])
    dawdle = path([(0, 0), (0, 0), (1, 0), (2, 0), (2, 1), (2, 2)], [up, down, down, right, right])
    from_middle = path([(1, 2), (1, 1), (2, 1), (2, 2)], [left, down, right])
    return (
        _Case("a shortest path, temperature 1", _frozen(P, cost, shortest, 6, 1.0, terminal)),
        _Case("through the water", _frozen(P, cost, through_water, 6, 1.0, terminal)),
        _Case("a dawdling path, temperature 0.25", _frozen(P, cost, dawdle, 6, 0.25, terminal)),
        _Case("a shortest path, temperature 5", _frozen(P, cost, shortest, 4, 5.0, terminal)),
        _Case("start in the middle", _frozen(P, cost, from_middle, 5, 1.0, terminal)),
        _Case(
            "a forbidden move (+inf cost): log p = -inf",
            _frozen(P, forbidden, through_water, 6, 1.0, terminal),
        ),
    )


_LL_SPEC = _Spec(
    check="log_likelihood",
    function="log_likelihood",
    returns="a number (the log-probability)",
    outputs=("log_likelihood",),
    battery=_ll_battery,
    reference=_ll_reference,
    variants=(
        ("forgot_log_z", _ll_variant("no_log_z")),
        ("log_z_sign", _ll_variant("log_z_sign")),
        ("planner_approximation", _ll_variant("planner")),
        ("temperature_ignored", _ll_variant("unit")),
        ("temperature_one_term", _ll_variant("cost_not_tempered")),
        ("temperature_one_term", _ll_variant("log_z_not_tempered")),
        ("temperature_one_term", _ll_variant("log_z_undivided")),
        ("horizon", _ll_variant("horizon_plus")),
        ("horizon", _ll_variant("horizon_minus")),
        ("horizon", _ll_variant("horizon_own")),
        ("wrong_start_state", _ll_variant("state_zero")),
        ("forgot_terminal", _ll_variant("no_terminal")),
        ("final_state_cost", _ll_variant("final_state")),
    ),
)


def check_log_likelihood(log_likelihood: Callable, *, cases: Any = None) -> CheckResult:
    """Check ``log_likelihood``: the exact log-probability of a path, the anomaly score.

    The student function must have the signature::

        log_likelihood(P, cost, trajectory, horizon, temperature, terminal) -> float

    * ``P``: ndarray ``(n_states, n_actions, n_states)``, deterministic dynamics;
    * ``cost``: ndarray ``(n_states, n_actions)`` (``+inf``: forbidden);
    * ``trajectory``: a :class:`~maxent_grid.Trajectory` of at most ``horizon`` steps that
      either takes ``horizon`` steps or ends in a terminal state;
    * ``horizon``: int; ``temperature``: float ``tau > 0``; ``terminal``: bool ndarray;

    returning ``log p(xi) = -cost(xi)/tau - log Z(s_0)`` (chapter Sec. 7.4) with
    ``log Z(s_0) = -V_0(s_0)/tau`` from softmin value iteration over ``horizon`` steps
    (terminal cost 0); ``-inf`` for a path through a forbidden move.  The anomaly score of
    the exercise is ``-log p``.  The reference is
    :func:`maxent_grid.trajectory_log_likelihood`.

    Battery: a shortest path at temperatures 1 and 5; a path through water; a dawdling path
    at temperature 0.25; a path from a middle state; a forbidden move.  Diagnoses:
    ``forgot_log_z``, ``log_z_sign``, ``planner_approximation``, ``temperature_ignored``,
    ``temperature_one_term``, ``horizon``, ``wrong_start_state``, ``forgot_terminal``,
    ``final_state_cost``.

    Parameters
    ----------
    log_likelihood : callable
    cases : str or sequence of str, optional

    Returns
    -------
    CheckResult
    """
    return _run(_LL_SPEC, log_likelihood, cases)


# ----------------------------------------------------------------------------- registry
_SPECS: dict[str, _Spec] = {
    spec.check: spec
    for spec in (
        _GAP_SPEC,
        _FAMILY_SPEC,
        _LIKELIHOOD_SPEC,
        _SOFTMIN_SPEC,
        _SOFT_BACKUP_SPEC,
        _FORWARD_SPEC,
        _GRADIENT_SPEC,
        _LEARCH_SPEC,
        _LL_SPEC,
    )
}


def case_names(check: str | Callable) -> tuple[str, ...]:
    """The names of a check's cases, in order (for ``cases=`` and per-case test cells).

    Parameters
    ----------
    check : str or callable
        The exercise name (``"softmin_backup"``), the check's name
        (``"check_softmin_backup"``) or the check function itself.

    Examples
    --------
    >>> from maxent_grid import grading
    >>> grading.case_names(grading.check_softmin_backup)[:2]
    ('two actions, temperature 1', 'three actions, temperature 0.5')
    """
    name = (check.__name__ if callable(check) else str(check)).removeprefix("check_")
    if name not in _SPECS:
        raise ValueError(MSG_UNKNOWN_CHECK.format(check=name, names=list(_SPECS)))
    return tuple(case.name for case in _SPECS[name].battery())
