"""Bad input: every rule of CONVENTIONS.md "Bad input", pinned at every public entry point.

Each case calls a public function with one bad argument and checks that it raises
``ValueError`` (or ``TypeError``) whose message names the argument and what is wrong.  The
rules, in the order of the conventions (plus the neighbouring ones the brief lists):

* transition rows that do not sum to 1; a negative probability;
* a NaN cost (and NaN anywhere else numeric); a ``-inf`` cost;
* a shape mismatch of ``cost``, ``terminal_cost``, ``initial``, ``policy``;
* a demonstration that steps through a wall or makes a move of probability 0
  (``check_trajectory``, ``trajectory_log_likelihood``, ``trajectory_cost``);
* an unknown map character;
* a horizon < 1 or not an integer; a temperature < 0; a discount outside ``(0, 1]``;
* an initial distribution that does not sum to 1;
* ``log_partition`` at temperature 0.

Finally, valid but extreme inputs (``+inf`` costs, costs of 1e6, temperature 1e-6 and 0)
never produce NaN: a public function either raises or returns a NaN-free answer.
"""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
import scipy.sparse as sp

import maxent_grid as mg
from maxent_grid.dp import MSG_LOG_PARTITION_AT_ZERO

# The map, states numbered row-major over non-wall cells:
#     S . # .        0 1 # 2
#     . . . G        3 4 5 6      (6 is the goal, terminal)
GRID = mg.GridWorld.from_text("S.#.\n...G")
MDP = GRID.mdp
S, A = MDP.n_states, MDP.n_actions
UP, RIGHT, DOWN, LEFT = range(4)
COST = np.ones(S)
SOL = mg.soft_value_iteration(MDP, COST, horizon=4)
SOL_HARD = mg.soft_value_iteration(MDP, COST, horizon=4, temperature=0.0)
STATIONARY = SOL.policy[0]

GOOD = mg.Trajectory([0, 1, 4, 5, 6], [RIGHT, DOWN, RIGHT, RIGHT])
THROUGH_WALL = mg.Trajectory([0, 1, 2], [RIGHT, RIGHT])  # (0,1) -> (0,3) jumps the wall
ZERO_PROBABILITY = mg.Trajectory([0, 4], [RIGHT])  # right from (0,0) reaches (0,1), not (1,1)
OFF_GRID = mg.Trajectory([0, 3], [UP])  # up from the top row stays put
FROM_TERMINAL = mg.Trajectory([5, 6, 5], [RIGHT, LEFT])
# an impossible move at step 0 (right from (0,0) reaches (0,1)) comes before the action
# taken in the terminal state (1,3) at step 2: the first is reported
BAD_THEN_FROM_TERMINAL = mg.Trajectory([0, 4, 6, 5], [RIGHT, RIGHT, LEFT])
STATE_OUT_OF_RANGE = mg.Trajectory([0, 99], [RIGHT])
ACTION_OUT_OF_RANGE = mg.Trajectory([0, 1], [7])


def dense_chain(p_stay: float = 1.0) -> np.ndarray:
    """``P`` of a two-state, two-action chain; action 1 of state 0 has row ``[p_stay, 0]``."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 1] = 1.0
    P[0, 1, 0] = p_stay
    P[1, :, 1] = 1.0
    return P


def raises(error, match):
    return pytest.raises(error, match=match)


# ------------------------------------------------------- transitions and probabilities

ROW_SUM = r"{name}: the transition row \(state 0, action 1\) sums to .*must sum to 1"


@pytest.mark.parametrize(
    ("call", "name"),
    [
        pytest.param(
            lambda: mg.TabularMDP.from_dense(dense_chain(0.5), [1, 0]), "P", id="from_dense"
        ),
        pytest.param(
            lambda: mg.TabularMDP(
                np.array([[[1], [0]], [[1], [1]]]),
                np.array([[[1.0], [0.9]], [[1.0], [1.0]]]),
                [1, 0],
            ),
            "probabilities",
            id="constructor",
        ),
        pytest.param(
            lambda: mg.TabularMDP.from_sparse(
                [sp.csr_array(dense_chain(1.2)[:, a]) for a in range(2)], [1, 0]
            ),
            "transitions",
            id="from_sparse-list",
        ),
        pytest.param(
            lambda: mg.TabularMDP.from_sparse(
                sp.csr_array(dense_chain(0.5).reshape(4, 2)), [1, 0], n_actions=2
            ),
            "transitions",
            id="from_sparse-stacked",
        ),
    ],
)
def test_transition_rows_that_do_not_sum_to_one_are_rejected(call, name):
    """The message names the argument the caller passed."""
    with raises(ValueError, ROW_SUM.format(name=name)):
        call()


def test_non_finite_transitions_and_bad_n_actions_are_rejected():
    P = dense_chain()
    P[0, 1, 1] = np.inf
    with raises(ValueError, r"P\[0, 1, 1\] is inf; transition probabilities must be finite"):
        mg.TabularMDP.from_dense(P, [1, 0])
    with raises(ValueError, r"transitions gives P\(s'=1 \| s=0, a=1\) == inf.*must be finite"):
        mg.TabularMDP.from_sparse(sp.csr_array(P.reshape(4, 2)), [1, 0], n_actions=2)
    stacked = sp.csr_array(dense_chain().reshape(4, 2))
    with raises(TypeError, r"n_actions must be an integer, got float \(2\.5\)"):
        mg.TabularMDP.from_sparse(stacked, [1, 0], n_actions=2.5)
    with raises(ValueError, "n_actions == 0, must be >= 1"):
        mg.TabularMDP.from_sparse(stacked, [1, 0], n_actions=0)


def test_transition_rows_within_tolerance_are_accepted():
    mdp = mg.TabularMDP.from_dense(dense_chain(1.0 - 1e-12), [1, 0])
    assert mdp.n_states == 2


def test_float32_policies_are_checked_to_float32_precision():
    """The library's own policy cast to float32 was rejected by forward_visitation and
    sample_trajectories (rows summing to 1 + 3e-8 against a 1e-9 tolerance)."""
    grid = mg.load_map("classroom", slip=0.1)
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=6)
    policy32 = sol.policy.astype(np.float32)
    assert np.abs(policy32.astype(np.float64).sum(axis=-1)[:, ~grid.mdp.terminal] - 1).max() > 1e-9
    vis = mg.forward_visitation(grid.mdp, policy32)
    np.testing.assert_allclose(vis.states.sum(axis=1), 1.0, rtol=0, atol=1e-14)
    exact = mg.forward_visitation(grid.mdp, sol.policy)
    np.testing.assert_allclose(vis.state_actions, exact.state_actions, rtol=0, atol=1e-6)
    assert len(mg.sample_trajectories(grid.mdp, policy32, 3, rng=0)) == 3
    policy32[0, 0] = [0.5, 0.25, 0.25, 0.01]
    with raises(ValueError, r"policy row \[0, 0\] sums to 1\.00999"):
        mg.forward_visitation(grid.mdp, policy32)


def test_float32_probabilities_are_checked_to_float32_precision_and_renormalised():
    """Thirds in float32 sum to 1 + 3e-8: accepted (within 8 eps of float32), stored as
    float64 rows summing to 1 to float64 rounding; a real error is still caught."""
    third = np.float32(1 / 3)
    assert abs(3 * float(third) - 1.0) > 1e-9
    P = np.full((3, 2, 3), third, dtype=np.float32)
    initial = np.full(3, third, dtype=np.float32)
    for mdp in (
        mg.TabularMDP.from_dense(P, initial),
        mg.TabularMDP.from_sparse([sp.csr_array(P[:, a]) for a in range(2)], initial),
        mg.TabularMDP(np.broadcast_to(np.arange(3), (3, 2, 3)), P, initial),
    ):
        assert mdp.probabilities.dtype == np.float64 and mdp.initial.dtype == np.float64
        np.testing.assert_allclose(mdp.probabilities.sum(axis=2), 1.0, rtol=0, atol=1e-15)
        assert abs(mdp.initial.sum() - 1.0) <= 1e-15
    off = P.copy()
    off[1, 0] = [0.5, 0.25, 0.2499]
    with raises(ValueError, r"P: the transition row \(state 1, action 0\) sums to 0\.9998"):
        mg.TabularMDP.from_dense(off, initial)
    with raises(ValueError, "initial sums to 0.99"):
        mg.TabularMDP.from_dense(P, np.array([0.5, 0.25, 0.2499], dtype=np.float32))


def test_from_sparse_sequence_must_agree_with_n_actions():
    eye = sp.eye(2, format="csr")
    assert mg.TabularMDP.from_sparse([eye, eye], [1, 0], n_actions=2).n_actions == 2
    with raises(ValueError, r"n_actions == 3, but transitions holds 2 matrices"):
        mg.TabularMDP.from_sparse([eye, eye], [1, 0], n_actions=3)


def test_from_dense_with_no_action_names_P():
    with raises(ValueError, r"P has shape \(3, 0, 3\), expected \(n_states, n_actions"):
        mg.TabularMDP.from_dense(np.zeros((3, 0, 3)), [1, 0, 0])


def negative_dense() -> np.ndarray:
    P = dense_chain()
    P[0, 1] = [1.1, -0.1]
    return P


@pytest.mark.parametrize(
    ("call", "match"),
    [
        pytest.param(
            lambda: mg.TabularMDP.from_dense(negative_dense(), [1, 0]),
            r"P\[0, 1, 1\] == .*-0\.1.*must be >= 0",
            id="from_dense",
        ),
        pytest.param(
            lambda: mg.TabularMDP(
                np.array([[[1, 0], [0, 1]], [[1, 1], [1, 1]]]),
                np.array([[[1.0, 0.0], [1.1, -0.1]], [[1.0, 0.0], [1.0, 0.0]]]),
                [1, 0],
            ),
            r"probabilities\[0, 1, 1\] == .*-0\.1.*must be >= 0",
            id="constructor",
        ),
        pytest.param(
            lambda: mg.TabularMDP.from_sparse(
                sp.csr_array(negative_dense().reshape(4, 2)), [1, 0], n_actions=2
            ),
            # The user passed `transitions`; an ELL slot index means nothing to them.
            r"transitions.*-0\.1.*must be finite and >= 0",
            id="from_sparse",
        ),
        pytest.param(
            lambda: mg.TabularMDP.from_dense(dense_chain(), [1.5, -0.5]),
            r"initial has a negative probability .*-0\.5.* at state 1",
            id="initial",
        ),
    ],
)
def test_negative_probabilities_are_rejected(call, match):
    with raises(ValueError, match):
        call()


def test_non_finite_probabilities_are_rejected():
    P = dense_chain()
    P[0, 0, 0] = np.nan
    with raises(ValueError, match=r"P contains NaN \(first at index \(0, 0, 0\)\)"):
        mg.TabularMDP.from_dense(P, [1, 0])
    with raises(ValueError, match="probabilities contains NaN"):
        mg.TabularMDP(np.zeros((1, 1, 1), int), np.full((1, 1, 1), np.nan), [1.0])
    with raises(ValueError, match="probabilities contains inf"):
        mg.TabularMDP(np.zeros((1, 1, 2), int), np.array([[[np.inf, 0.0]]]), [1.0])


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: mg.TabularMDP.from_dense(np.ones((2, 2)), [1, 0]), ValueError, "P has shape"),
        (lambda: mg.TabularMDP.from_dense(np.ones((2, 1, 3)), [1, 0]), ValueError, "P has shape"),
        (
            lambda: mg.TabularMDP.from_dense(dense_chain(), [1, 0], terminal=[0, 1, 0]),
            ValueError,
            r"terminal has shape \(3,\), expected \(2,\)",
        ),
        (
            lambda: mg.TabularMDP.from_dense(dense_chain(), [1, 0], terminal=[0, 2]),
            ValueError,
            "terminal must be a boolean mask",
        ),
        (
            lambda: mg.TabularMDP(np.zeros((2, 1, 1), int), np.ones((2, 1, 2)), [1, 0]),
            ValueError,
            r"probabilities has shape \(2, 1, 2\), expected \(2, 1, 1\)",
        ),
        (
            lambda: mg.TabularMDP(np.zeros((2, 1), int), np.ones((2, 1)), [1, 0]),
            ValueError,
            "successors has shape",
        ),
        (
            lambda: mg.TabularMDP.from_sparse(np.eye(2), [1, 0], n_actions=1),
            TypeError,
            "transitions must be a scipy sparse matrix",
        ),
        (
            lambda: mg.TabularMDP.from_sparse(sp.eye_array(2), [1, 0]),
            TypeError,
            "n_actions is required",
        ),
        (
            lambda: mg.TabularMDP.from_sparse(sp.eye_array(2), [1, 0], n_actions=2),
            ValueError,
            r"transitions has shape \(2, 2\), expected \(4, 2\)",
        ),
        (
            lambda: mg.TabularMDP.from_sparse([sp.eye_array(2), sp.eye_array(3)], [1, 0]),
            ValueError,
            r"transitions\[1\] has shape \(3, 3\), expected \(2, 2\)",
        ),
        (
            lambda: mg.TabularMDP.from_sparse([], [1, 0]),
            ValueError,
            "transitions is an empty sequence",
        ),
    ],
)
def test_malformed_transition_arguments_are_named(call, error, match):
    with raises(error, match):
        call()


# --------------------------------------------------------------------------- costs

NAN_COST = np.where(np.arange(S) == 1, np.nan, 1.0)
NEG_INF_COST = np.where(np.arange(S) == 1, -np.inf, 1.0)


def cost_consumers(cost):
    """Every public function that takes a cost, called with ``cost``."""
    return {
        "soft_value_iteration": lambda: mg.soft_value_iteration(MDP, cost, horizon=3),
        "soft_value_iteration-stationary": lambda: mg.soft_value_iteration(
            MDP, cost, horizon=None, discount=0.9
        ),
        "expected_visitation": lambda: mg.expected_visitation(MDP, cost, horizon=3),
        "trajectory_cost": lambda: mg.trajectory_cost(MDP, cost, GOOD),
    }


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_nan_cost_is_rejected(name):
    with raises(ValueError, r"cost contains NaN \(first at index \(1, 0\)\)"):
        cost_consumers(NAN_COST)[name]()


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_costs_too_large_to_sum_are_rejected(name):
    """``-1e308`` used to overflow to ``-inf`` along a path and give NaN values."""
    cost = np.where(np.arange(S) == 1, -1e308, 1.0)
    with raises(ValueError, r"cost\[1, 0\] == -1e\+308: finite costs must lie within"):
        cost_consumers(cost)[name]()


#: Costs beyond float64: a list of Python integers, and (where the platform's long double
#: is wider than float64, as on x86-64 Linux) a long-double array.
BEYOND_FLOAT64 = {"int": [10**400] * S}
if np.finfo(np.longdouble).max > 1e400:
    BEYOND_FLOAT64["longdouble"] = np.full(S, np.longdouble(10) ** 400)
    BEYOND_FLOAT64["longdouble list"] = [np.longdouble(10) ** 400] + [1.0] * (S - 1)


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
@pytest.mark.parametrize("kind", list(BEYOND_FLOAT64))
def test_costs_beyond_float64_are_rejected_not_forbidden(name, kind):
    """A Python integer beyond float64 raised a raw OverflowError; a long double beyond
    float64 became +inf, "forbidden", without a word."""
    with raises(ValueError, r"cost holds a number too large for float64"):
        cost_consumers(BEYOND_FLOAT64[kind])[name]()


def test_terminal_costs_too_large_to_sum_are_rejected():
    with raises(ValueError, r"terminal_cost\[1\] == 1e\+301: finite costs must lie within"):
        mg.soft_value_iteration(MDP, COST, horizon=3, terminal_cost=np.eye(S)[1] * 1e301)
    big = mg.soft_value_iteration(MDP, COST * 1e300, horizon=3, terminal_cost=np.eye(S)[1] * 1e300)
    assert np.isfinite(big.values).all()


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_nan_state_action_cost_is_rejected(name):
    cost = np.ones((S, A))
    cost[2, 3] = np.nan
    with raises(ValueError, r"cost contains NaN \(first at index \(2, 3\)\)"):
        cost_consumers(cost)[name]()


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_minus_inf_cost_is_rejected(name):
    with raises(ValueError, r"cost contains -inf .*costs must be > -inf"):
        cost_consumers(NEG_INF_COST)[name]()


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_boolean_cost_is_rejected(name):
    """A mask is not a cost; it used to be read as costs 0 and 1."""
    with raises(TypeError, r"cost holds booleans; a cost is a number"):
        cost_consumers(np.ones(COST.shape, dtype=bool))[name]()


def test_boolean_terminal_costs_cost_lists_and_inferred_states_are_rejected():
    with raises(TypeError, r"terminal_cost holds booleans"):
        mg.soft_value_iteration(MDP, COST, horizon=2, terminal_cost=np.ones(S, dtype=bool))
    with raises(TypeError, r"cost holds booleans"):
        mg.soft_value_iteration(MDP, [True] + [0.0] * (S - 1), horizon=2)
    with raises(TypeError, r"states must hold integers, got a boolean"):
        mg.infer_actions(MDP, [True, False])


@pytest.mark.parametrize(
    ("states", "actions"),
    [([True, False], [1]), (np.array([1, 0], dtype=bool), [1]), ([0, 1], [True])],
)
def test_boolean_states_and_actions_are_rejected(states, actions):
    """``Trajectory([True, False], [True])`` used to become states [1, 0], action 1."""
    with raises(TypeError, r"(states|actions) must hold integers, got (a boolean|dtype bool)"):
        mg.Trajectory(states, actions)


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        (np.where(np.arange(S) == 2, np.nan, 0.0), "terminal_cost contains NaN"),
        (np.where(np.arange(S) == 2, -np.inf, 0.0), "terminal_cost contains -inf"),
        (np.zeros(S + 1), r"terminal_cost has shape \(8,\), expected \(7,\)"),
        (np.zeros((S, A)), r"terminal_cost has shape \(7, 4\), expected \(7,\)"),
    ],
)
@pytest.mark.parametrize(
    "call",
    [
        pytest.param(
            lambda tc: mg.soft_value_iteration(MDP, COST, horizon=3, terminal_cost=tc), id="svi"
        ),
        pytest.param(
            lambda tc: mg.expected_visitation(MDP, COST, horizon=3, terminal_cost=tc), id="ev"
        ),
        pytest.param(lambda tc: mg.trajectory_cost(MDP, COST, GOOD, terminal_cost=tc), id="cost"),
    ],
)
def test_bad_terminal_cost_is_rejected(call, bad, match):
    with raises(ValueError, match):
        call(bad)


@pytest.mark.parametrize(
    ("cost", "match"),
    [
        (np.ones(S + 1), r"cost has shape \(8,\), expected \(7,\) \(n_states,\)"),
        (np.ones((S, A + 1)), r"cost has shape \(7, 5\), expected \(7, 4\)"),
        (np.ones((A, S)), r"cost has shape \(4, 7\), expected \(7, 4\)"),
        (np.ones((1, S, A + 1)), r"cost has shape \(1, 7, 5\)[,:] "),
        (1.0, r"cost has shape \(\)"),
    ],
)
@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_cost_shape_mismatch_is_rejected(name, cost, match):
    with raises(ValueError, match):
        cost_consumers(cost)[name]()


def test_functions_of_a_constant_cost_refuse_a_time_varying_one():
    """Only soft_value_iteration (finite horizon) and trajectory_cost take a cost of shape
    (horizon, S, A); every other function taking a cost refuses it with a clear message."""
    cost = np.ones((3, S, A))
    calls = {
        "expected_visitation": lambda: mg.expected_visitation(MDP, cost, horizon=3),
        "sample_from_cost": lambda: mg.sample_from_cost(MDP, cost, 2, 0, horizon=3),
        "anomaly_scores": lambda: mg.anomaly_scores(MDP, cost, [GOOD], horizon=3),
        "score_demonstrations": lambda: mg.score_demonstrations(MDP, cost, [GOOD], horizon=3),
        "step_surprise": lambda: mg.step_surprise(MDP, cost, GOOD, horizon=3),
        "forecast_goals": lambda: mg.forecast_goals(MDP, cost, GOOD, [6], horizon=3),
    }
    for call in calls.values():
        with raises(ValueError, r"cost has shape \(3, 7, 4\)"):
            call()
    with raises(ValueError, r"expected_visitation takes a cost that is constant in time"):
        calls["expected_visitation"]()
    nested = cost.tolist()  # a nested list is recognised as time-varying too
    with raises(ValueError, r"time-varying cost .* needs a finite horizon"):
        mg.soft_value_iteration(MDP, nested, horizon=None, discount=0.9)
    assert mg.soft_value_iteration(MDP, nested, horizon=3).policy.shape == (3, S, A)


def test_non_numeric_cost_is_a_type_error():
    with raises(TypeError, "cost must be a numeric array"):
        mg.soft_value_iteration(MDP, ["a"] * S, horizon=2)


@pytest.mark.parametrize("name", list(cost_consumers(COST)))
def test_complex_cost_is_a_type_error_not_a_silent_cast(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's ComplexWarning would mean a silent cast
        with raises(TypeError, "cost must be real"):
            cost_consumers(np.ones(S) * (1 + 1j))[name]()


@pytest.mark.parametrize("ragged", [[1.0, [2.0], 3.0], [[1.0, 2.0], [3.0]]], ids=["1d", "2d"])
def test_ragged_nested_sequences_are_refused_by_name(ragged):
    """numpy's own "inhomogeneous shape" error escaped from the complex-number test that
    runs before the conversion, without the argument's name."""
    with raises(TypeError, "cost must be a numeric array of a regular shape, got a ragged"):
        mg.soft_value_iteration(MDP, ragged, horizon=2)
    with raises(TypeError, "initial must be a numeric array of a regular shape"):
        mg.forward_visitation(MDP, np.full((S, MDP.n_actions), 1.0 / MDP.n_actions),
                              horizon=2, initial=ragged)  # fmt: skip
    with raises(TypeError, "weights must be a numeric array of a regular shape"):
        GRID.cost([1.0, [2.0]])


def test_a_grid_in_place_of_its_mdp_is_a_type_error_that_says_what_to_pass():
    grid = mg.GridWorld.from_text("S.G")
    with raises(TypeError, r"mdp must be a TabularMDP, got GridWorld \(pass its \.mdp\)"):
        mg.soft_value_iteration(grid, np.ones(3), horizon=2)
    with raises(TypeError, r"got GridWorld \(pass its \.mdp\)"):
        mg.expected_visitation(grid, np.ones(3), horizon=2)


def test_complex_probabilities_are_a_type_error():
    dense = np.full((2, 1, 2), 0.5) + 0j
    with raises(TypeError, "must be real"):
        mg.TabularMDP.from_dense(dense, np.array([1.0, 0.0]))


@pytest.mark.parametrize("weights", [[1.0, np.nan], {"step_length": np.nan}])
def test_grid_cost_with_nan_weights_is_rejected(weights):
    """``GridWorld.cost`` must not turn a NaN weight into a NaN cost (dict form: bug)."""
    with raises(ValueError, "weights"):
        GRID.cost(weights)


@pytest.mark.parametrize(
    ("weights", "error", "match"),
    [
        ({"step_length": True}, TypeError, r"weights\['step_length'\] must be a real number"),
        ({"step_length": "2"}, TypeError, r"weights\['step_length'\] must be a real number"),
        ({"step_length": 10**400}, ValueError, r"weights\['step_length'\] holds a number too"),
        ({"step_length": [1.0, 2.0]}, TypeError, r"weights\['step_length'\] must be a single"),
        ("booleans", TypeError, r"weights holds booleans; a weight is a number"),
    ],
)
def test_grid_cost_weights_are_numbers(weights, error, match):
    """Booleans were taken as 0/1 weights, a string such as "2" as a number, and a huge
    integer gave a raw OverflowError; a 0-d array or a Decimal is still a number."""
    if weights == "booleans":
        weights = [True] * len(GRID.feature_names)
    with raises(error, match):
        GRID.cost(weights)
    from decimal import Decimal

    for number in (np.array(2.0), Decimal("2"), np.float32(2.0), 2):
        np.testing.assert_array_equal(
            GRID.cost({"step_length": number}), GRID.cost({"step_length": 2.0})
        )


# -------------------------------------------------------------------------- shapes


@pytest.mark.parametrize(
    ("initial", "match"),
    [
        (np.full(S + 1, 1 / (S + 1)), r"initial has shape \(8,\), expected \(7,\)"),
        (np.full((1, S), 1 / S), r"initial has shape \(1, 7\), expected \(7,\)"),
    ],
)
@pytest.mark.parametrize(
    "call",
    [
        pytest.param(lambda p0: mg.TabularMDP(MDP.successors, MDP.probabilities, p0), id="init"),
        pytest.param(lambda p0: MDP.with_initial(p0), id="with_initial"),
        pytest.param(lambda p0: mg.forward_visitation(MDP, SOL, initial=p0), id="forward"),
        pytest.param(
            lambda p0: mg.expected_visitation(MDP, COST, horizon=3, initial=p0), id="expected"
        ),
        pytest.param(lambda p0: mg.sample_trajectories(MDP, SOL, 2, 0, initial=p0), id="sample"),
    ],
)
def test_initial_shape_mismatch_is_rejected(call, initial, match):
    with raises(ValueError, match):
        call(initial)


@pytest.mark.parametrize(
    "policy",
    [
        pytest.param(np.full((S + 1, A), 1 / A), id="too-many-states"),
        pytest.param(np.full((S, A - 1), 1 / (A - 1)), id="too-few-actions"),
        pytest.param(np.full((3, S, A + 1), 1 / (A + 1)), id="time-varying-wrong-actions"),
        pytest.param(np.full(S, 1.0), id="1-D"),
        pytest.param(np.full((1, 1, S, A), 1 / A), id="4-D"),
    ],
)
@pytest.mark.parametrize(
    "call",
    [
        pytest.param(lambda pol: mg.forward_visitation(MDP, pol, horizon=3), id="forward"),
        pytest.param(lambda pol: mg.sample_trajectories(MDP, pol, 2, 0, horizon=3), id="sample"),
    ],
)
def test_policy_shape_mismatch_is_rejected(call, policy):
    with raises(ValueError, r"policy has shape .*expected \(n_states, n_actions\) = \(7, 4\)"):
        call(policy)


@pytest.mark.parametrize(
    ("policy", "match"),
    [
        (np.where(np.arange(A) == 0, np.nan, 1 / A) * np.ones((S, 1)), "policy contains NaN"),
        (np.tile([1.5, -0.5, 0.0, 0.0], (S, 1)), r"policy\[0, 0\] == .*1\.5.*must lie in \[0, 1\]"),
        (np.full((S, A), 0.2), r"policy row \[0\] sums to .*0\.8.*must sum to 1"),
    ],
)
def test_policy_values_are_validated(policy, match):
    with raises(ValueError, match):
        mg.forward_visitation(MDP, policy, horizon=2)
    with raises(ValueError, match):
        mg.sample_trajectories(MDP, policy, 1, 0, horizon=2)


def test_feature_and_visitation_shapes_are_validated():
    with raises(ValueError, "features has shape"):
        mg.feature_counts(np.ones(S), GOOD)
    with raises(ValueError, "features contains NaN"):
        mg.feature_counts(np.full((S, 2), np.nan), GOOD)
    with raises(ValueError, r"visitation has shape \(6, 4\)"):
        mg.expected_feature_counts(GRID.features, np.ones((S - 1, A)))


@pytest.mark.parametrize(
    ("entry", "match"), [(np.nan, "a NaN"), (np.inf, "an inf"), (-1.0, "a negative")]
)
def test_visitation_values_are_validated(entry, match):
    rho = np.ones((S, A))
    rho[2, 1] = entry
    with raises(ValueError, f"visitation contains {match} entry.*finite and non-negative"):
        mg.expected_feature_counts(GRID.features, rho)


def test_feature_counts_check_every_state_of_a_trajectory():
    """The last state takes no action and adds no features, but it must exist."""
    with raises(ValueError, r"trajectory 0 indexes a state or action beyond features"):
        mg.feature_counts(GRID.features, mg.Trajectory([0, 1, S], [0, 0]))
    with raises(ValueError, r"trajectory 1 indexes a state or action beyond features"):
        mg.feature_counts(GRID.features, [GOOD, mg.Trajectory([S + 3], [])])


# -------------------------------------------------------------------- demonstrations

BAD_DEMOS = [
    pytest.param(
        THROUGH_WALL,
        r"step 1 moves from state 1 to 2 with action 1.*probability 0",
        id="through-wall",
    ),
    pytest.param(
        ZERO_PROBABILITY,
        r"step 0 moves from state 0 to 4 with action 1.*probability 0",
        id="zero-probability-move",
    ),
    pytest.param(
        OFF_GRID, r"step 0 moves from state 0 to 3 with action 0.*probability 0", id="off-grid"
    ),
    pytest.param(FROM_TERMINAL, r"step 1 takes an action in terminal state 6", id="from-terminal"),
    pytest.param(
        BAD_THEN_FROM_TERMINAL,
        r"step 0 moves from state 0 to 4 with action 1.*probability 0",
        id="first-error-first",
    ),
    pytest.param(
        STATE_OUT_OF_RANGE, r"state 99 at step 1 is out of range 0\.\.6", id="state-out-of-range"
    ),
    pytest.param(
        ACTION_OUT_OF_RANGE, r"action 7 at step 0 is out of range 0\.\.3", id="action-out-of-range"
    ),
]


@pytest.mark.parametrize(("demo", "match"), BAD_DEMOS)
def test_check_trajectory_rejects_impossible_demonstrations(demo, match):
    with raises(ValueError, "^trajectory: " + match):
        mg.check_trajectory(MDP, demo)


@pytest.mark.parametrize(("demo", "match"), BAD_DEMOS)
def test_trajectory_log_likelihood_rejects_impossible_demonstrations(demo, match):
    with raises(ValueError, "^trajectory: " + match):
        mg.trajectory_log_likelihood(MDP, SOL, demo)
    with raises(ValueError, "^trajectory 1: " + match):  # a batch names the bad one
        mg.trajectory_log_likelihood(MDP, SOL, [GOOD, demo])


@pytest.mark.parametrize(("demo", "match"), BAD_DEMOS)
def test_trajectory_cost_rejects_impossible_demonstrations(demo, match):
    with raises(ValueError, "^trajectory: " + match):
        mg.trajectory_cost(MDP, COST, demo)
    with raises(ValueError, "^trajectory 1: " + match):
        mg.trajectory_cost(MDP, COST, [GOOD, demo])


def test_the_good_demonstration_passes_every_check():
    mg.check_trajectory(MDP, GOOD)
    assert mg.trajectory_cost(MDP, COST, GOOD) == 4.0
    assert np.isfinite(mg.trajectory_log_likelihood(MDP, SOL, GOOD))


def test_a_demonstration_longer_than_the_horizon_is_rejected():
    short = mg.soft_value_iteration(MDP, COST, horizon=2)
    with raises(ValueError, r"trajectory has 4 steps, more than horizon == 2"):
        mg.trajectory_log_likelihood(MDP, short, GOOD)
    with raises(ValueError, "more than horizon == 3"):
        mg.check_trajectory(MDP, GOOD, horizon=3)


@pytest.mark.parametrize(
    ("states", "actions", "error", "match"),
    [
        ([0, 1, 2], [1], ValueError, r"len\(states\) == len\(actions\) \+ 1"),
        ([0, -1], [1], ValueError, "non-negative"),
        ([0, 1.5], [1], TypeError, "states must hold integers"),
        ([[0, 1]], [1], ValueError, "states has shape"),
        ([0, 1], ["right"], TypeError, "actions must hold integers"),
    ],
)
def test_malformed_trajectories_are_rejected(states, actions, error, match):
    with raises(error, match):
        mg.Trajectory(states, actions)


def test_non_trajectory_demonstrations_are_type_errors():
    with raises(TypeError, "trajectory must be a Trajectory"):
        mg.check_trajectory(MDP, [0, 1])
    with raises(TypeError, r"trajectory\[1\] must be a Trajectory"):
        mg.trajectory_cost(MDP, COST, [GOOD, (0, 1)])
    with raises(ValueError, "trajectory is empty"):
        mg.trajectory_log_likelihood(MDP, SOL, [])
    with raises(TypeError, "solution must be a SoftSolution"):
        mg.trajectory_log_likelihood(MDP, SOL.policy, GOOD)


# -------------------------------------------------------------------- map characters


@pytest.mark.parametrize(
    ("text", "char", "row", "col"),
    [("S?G", "?", 0, 1), ("S.\n.1\n.G", "1", 1, 1), ("S.G\n@..", "@", 1, 0), ("S é", " ", 0, 1)],
)
def test_unknown_map_character_is_named_with_its_position(text, char, row, col):
    """The character is shown as itself (``'?'``), not as ``np.str_('?')``."""
    message = f"unknown map character {char!r} at row {row}, column {col}"
    with raises(ValueError, re.escape(message)):
        mg.GridWorld.from_text(text)


def test_unknown_map_character_in_cells_is_named():
    with raises(ValueError, r"unknown map character '\*' at row 1, column 0"):
        mg.GridWorld.from_cells([["S", "."], ["*", "G"]])


@pytest.mark.parametrize("cell", [".#", "#x", "Gx", ""])
def test_a_cell_of_more_or_less_than_one_character_is_not_truncated(cell):
    """``".#"`` used to become ``"."``: a wall lost without a word."""
    with raises(ValueError, f"unknown map character {cell!r} at row 0, column 1"):
        mg.GridWorld.from_cells([["S", cell], [".", "G"]])


def test_two_terrain_classes_of_one_map_cannot_share_a_name():
    """Shared names gave two ``terrain:water`` features, and ``cost({"water": 5})``
    weighted only the first of them."""
    with raises(ValueError, r"characters 'w' and 'x' of the map are both named 'water'"):
        mg.GridWorld.from_text("S.wxG", terrain_names={"w": "water", "x": "water"})
    with raises(ValueError, r"characters '\.' and 'w' of the map are both named 'free'"):
        mg.GridWorld.from_text("S.wG", terrain_names={"w": "free"})
    # A name is free to reuse when the letter it was given to is not on the map.
    grid = mg.GridWorld.from_text("S.xG", terrain_names={"x": "water"})
    assert grid.feature_names == ("terrain:free", "terrain:water", "step_length")


def test_ragged_or_empty_maps_are_rejected():
    with raises(
        ValueError, r"map row 1 has length 2, expected 3 \(all rows must be equally long\)\.$"
    ):
        mg.GridWorld.from_text("S.G\n..")
    # a first row on the line of the opening quotes, the others indented
    with raises(ValueError, r"map row 1 has length 7, expected 3 .*indent every row alike"):
        mg.GridWorld.from_text("S..\n    .#.\n    ..G")
    with raises(ValueError, "text is empty"):
        mg.GridWorld.from_text("\n   \n")
    with raises(TypeError, "text must be a str"):
        mg.GridWorld.from_text(["S.G"])


@pytest.mark.parametrize(
    ("options", "error", "match"),
    [
        (dict(connectivity=6), ValueError, "connectivity == 6, must be 4 or 8"),
        (dict(slip=1.0), ValueError, r"slip == 1\.0, must be < 1\.0"),
        (dict(slip=-0.1), ValueError, r"slip == -0\.1, must be >= 0"),
        (dict(slip=np.nan), ValueError, "slip == nan, must be finite"),
        (dict(terrain_names={"#": "wall"}), ValueError, "terrain_names key '#'"),
        (dict(connectivity=4.0), ValueError, r"connectivity == 4\.0, must be 4 or 8"),
        (dict(connectivity=True), ValueError, "connectivity == True, must be 4 or 8"),
        (dict(cut_corners="False"), TypeError, "cut_corners must be True or False"),
        (dict(terrain_names={"w": 5}), TypeError, r"terrain_names\['w'\] must be a non-empty"),
        (dict(terrain_names=[("w", "x")]), TypeError, "terrain_names must be a mapping"),
    ],
)
def test_grid_options_are_validated(options, error, match):
    with raises(error, match):
        mg.GridWorld.from_text("S.G", **options)


# ------------------------------------------------------------ horizon, temperature ...

HORIZON_TAKERS = {
    "soft_value_iteration": lambda h: mg.soft_value_iteration(MDP, COST, horizon=h),
    "expected_visitation": lambda h: mg.expected_visitation(MDP, COST, horizon=h),
    "forward_visitation": lambda h: mg.forward_visitation(MDP, STATIONARY, horizon=h),
    "sample_trajectories": lambda h: mg.sample_trajectories(MDP, STATIONARY, 2, 0, horizon=h),
}


@pytest.mark.parametrize("horizon", [0, -1, -100, np.int64(0)])
@pytest.mark.parametrize("name", list(HORIZON_TAKERS))
def test_horizon_below_one_is_rejected(name, horizon):
    with raises(ValueError, f"horizon == {int(horizon)}, must be >= 1"):
        HORIZON_TAKERS[name](horizon)


@pytest.mark.parametrize("horizon", [2.5, 3.0, "3", True, np.float64(2.0), [3]])
@pytest.mark.parametrize("name", list(HORIZON_TAKERS))
def test_non_integer_horizon_is_a_type_error(name, horizon):
    with raises(TypeError, "horizon must be an integer >= 1"):
        HORIZON_TAKERS[name](horizon)


@pytest.mark.parametrize("name", list(HORIZON_TAKERS))
def test_numpy_integer_horizon_is_accepted(name):
    assert HORIZON_TAKERS[name](np.int64(2)) is not None


def test_horizon_must_match_a_time_varying_policy():
    with raises(ValueError, "horizon == 3 but the time-varying policy has 4 steps"):
        mg.forward_visitation(MDP, SOL, horizon=3)
    with raises(ValueError, "horizon == 3 but the policy has 4 time steps"):
        mg.sample_trajectories(MDP, SOL, 1, 0, horizon=3)


TEMPERATURE_TAKERS = {
    "soft_value_iteration": lambda t: mg.soft_value_iteration(MDP, COST, horizon=2, temperature=t),
    "expected_visitation": lambda t: mg.expected_visitation(MDP, COST, horizon=2, temperature=t),
    "softmin": lambda t: mg.softmin(np.zeros((2, 3)), temperature=t),
    "softmin_policy": lambda t: mg.softmin_policy(np.zeros((2, 3)), temperature=t),
}


@pytest.mark.parametrize(
    ("temperature", "error", "match"),
    [
        (-1.0, ValueError, r"temperature == -1\.0, must be >= 0"),
        (-1e-12, ValueError, "temperature == -1e-12, must be >= 0"),
        (np.nan, ValueError, "temperature == nan, must be finite"),
        (np.inf, ValueError, "temperature == inf, must be finite"),
        ("1", TypeError, "temperature must be a real number"),
        (None, TypeError, "temperature must be a real number"),
        (1e-310, ValueError, r"temperature == 1e-310 is subnormal \(1 / temperature overflows"),
        (1e307, ValueError, r"temperature == 1e\+307 is too large: soft values grow by"),
    ],
)
@pytest.mark.parametrize("name", list(TEMPERATURE_TAKERS))
def test_bad_temperature_is_rejected(name, temperature, error, match):
    with raises(error, match):
        TEMPERATURE_TAKERS[name](temperature)


DISCOUNT_TAKERS = {
    "soft_value_iteration": lambda d: mg.soft_value_iteration(MDP, COST, horizon=2, discount=d),
    "expected_visitation": lambda d: mg.expected_visitation(MDP, COST, horizon=2, discount=d),
    "forward_visitation-occupancy": lambda d: mg.forward_visitation(MDP, STATIONARY, discount=d),
    "trajectory_cost": lambda d: mg.trajectory_cost(MDP, COST, GOOD, discount=d),
    "feature_counts": lambda d: mg.feature_counts(GRID.features, GOOD, discount=d),
}


@pytest.mark.parametrize(
    ("discount", "match"),
    [
        (0.0, r"discount == 0\.0, must be > 0"),
        (-0.5, r"discount == -0\.5, must be > 0"),
        (1.0 + 1e-9, r"discount == 1\.000000001, must be <= 1"),
        (2, "discount == 2, must be <= 1"),
        (np.nan, "discount == nan, must be finite"),
    ],
)
@pytest.mark.parametrize("name", list(DISCOUNT_TAKERS))
def test_discount_outside_zero_one_is_rejected(name, discount, match):
    with raises(ValueError, match):
        DISCOUNT_TAKERS[name](discount)


@pytest.mark.parametrize("discount", [1e-9, 0.5, 1.0])
@pytest.mark.parametrize("name", list(DISCOUNT_TAKERS))
def test_discount_inside_zero_one_is_accepted(name, discount):
    assert DISCOUNT_TAKERS[name](discount) is not None


# ---------------------------------------------------------------- initial distribution

INITIAL_TAKERS = {
    "TabularMDP": lambda p0: mg.TabularMDP(MDP.successors, MDP.probabilities, p0, MDP.terminal),
    "from_dense": lambda p0: mg.TabularMDP.from_dense(MDP.to_dense(), p0, MDP.terminal),
    "with_initial": lambda p0: MDP.with_initial(p0),
    "forward_visitation": lambda p0: mg.forward_visitation(MDP, SOL, initial=p0),
    "expected_visitation": lambda p0: mg.expected_visitation(MDP, COST, horizon=3, initial=p0),
    "sample_trajectories": lambda p0: mg.sample_trajectories(MDP, SOL, 3, 0, initial=p0),
}


@pytest.mark.parametrize(
    ("initial", "match"),
    [
        (np.full(S, 0.1), r"initial sums to .*0\.7.*must sum to 1"),
        (np.full(S, 0.2), r"initial sums to .*1\.4.*must sum to 1"),
        (np.zeros(S), r"initial sums to .*0\.0.*must sum to 1"),
        (np.r_[np.nan, np.zeros(S - 1)], "initial contains NaN"),
    ],
)
@pytest.mark.parametrize("name", list(INITIAL_TAKERS))
def test_initial_not_summing_to_one_is_rejected(name, initial, match):
    with raises(ValueError, match):
        INITIAL_TAKERS[name](initial)


# ------------------------------------------------------------------- sampling inputs


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(n=0, rng=0), ValueError, "n == 0, must be >= 1"),
        (dict(n=2.0, rng=0), TypeError, "n must be an integer"),
        (dict(n=2, rng=None), TypeError, "rng must be an int seed or a numpy.random.Generator"),
        (dict(n=2, rng=np.random.RandomState(0)), TypeError, "rng must be an int seed"),
        (dict(n=2, rng=1.5), TypeError, "rng must be an int seed"),
    ],
)
def test_sampling_arguments_are_validated(kwargs, error, match):
    with raises(error, match):
        mg.sample_trajectories(MDP, SOL, **kwargs)


def test_sample_count_accepts_numpy_integers():
    """``n`` is an integer argument; ``np.int64`` (e.g. ``len`` of an array) must be accepted."""
    assert len(mg.sample_trajectories(MDP, SOL, np.int64(3), rng=0)) == 3


def test_sampling_a_stationary_policy_needs_a_horizon():
    with raises(TypeError, "horizon is required to sample from a stationary policy"):
        mg.sample_trajectories(MDP, STATIONARY, 2, 0)


# -------------------------------------------------------------- log_partition at tau 0


def test_log_partition_raises_at_temperature_zero():
    with raises(ValueError, "log_partition is undefined at temperature 0"):
        _ = SOL_HARD.log_partition
    stationary = mg.soft_value_iteration(MDP, COST, horizon=None, temperature=0.0)
    with raises(ValueError, "log_partition is undefined at temperature 0"):
        _ = stationary.log_partition
    fused = mg.expected_visitation(MDP, COST, horizon=3, temperature=0.0)
    with raises(ValueError, "log_partition is undefined at temperature 0"):
        _ = fused.log_partition
    assert "temperature 0" in MSG_LOG_PARTITION_AT_ZERO
    # The values themselves are fine at temperature 0: the optimal costs-to-go.
    assert SOL_HARD.values[0, 0] == 4.0


def test_log_partition_is_defined_at_positive_temperature():
    np.testing.assert_allclose(SOL.log_partition, -SOL.values[0])
    assert not np.isnan(SOL.log_partition).any()


# -------------------------------------------------------------------- never NaN


def assert_no_nan(*arrays):
    for array in arrays:
        assert not np.isnan(np.asarray(array, dtype=float)).any()


EXTREME_COSTS = {
    "all-forbidden": np.full(S, np.inf),
    "huge": np.full(S, 1e6),
    "mixed-forbidden": np.where(np.arange(S) % 2 == 0, np.inf, 1.0),
    "forbidden-actions": np.where(np.arange(A) == RIGHT, np.inf, 1e6) * np.ones((S, 1)),
    "zero": np.zeros(S),
}


@pytest.mark.parametrize("temperature", [0.0, 1e-6, 1.0, 1e3])
@pytest.mark.parametrize("cost_name", list(EXTREME_COSTS))
@pytest.mark.parametrize("horizon", [1, 5, None])
def test_soft_value_iteration_never_returns_nan(cost_name, temperature, horizon):
    cost = EXTREME_COSTS[cost_name]
    discount = 0.9 if horizon is None else 1.0
    terminal_cost = np.where(MDP.terminal, 0.0, np.inf) if horizon == 5 else None
    sol = mg.soft_value_iteration(
        MDP,
        cost,
        horizon=horizon,
        temperature=temperature,
        discount=discount,
        terminal_cost=terminal_cost,
    )
    assert_no_nan(sol.values, sol.q_values, sol.policy)
    if temperature > 0:
        assert_no_nan(sol.log_partition)
    row_sums = sol.policy.sum(axis=-1)
    assert np.all(np.isclose(row_sums, 1.0) | (row_sums == 0.0))


@pytest.mark.parametrize("temperature", [0.0, 1e-6, 1.0])
def test_forward_passes_and_likelihoods_never_return_nan(temperature):
    cost = EXTREME_COSTS["forbidden-actions"]
    sol = mg.soft_value_iteration(MDP, cost, horizon=5, temperature=temperature)
    visitation = mg.forward_visitation(MDP, sol)
    fused = mg.expected_visitation(MDP, cost, horizon=5, temperature=temperature)
    assert_no_nan(visitation.states, visitation.state_actions, fused.states, fused.values)
    np.testing.assert_allclose(visitation.states.sum(axis=1), 1.0)
    samples = mg.sample_trajectories(MDP, sol, 50, rng=3)
    log_likelihood = mg.trajectory_log_likelihood(MDP, sol, samples)
    assert_no_nan(log_likelihood)
    assert np.isfinite(log_likelihood).all()
    # GOOD moves right, which this cost forbids: -inf, never NaN.
    assert mg.trajectory_log_likelihood(MDP, sol, GOOD) == -np.inf
    assert mg.trajectory_cost(MDP, cost, GOOD) == np.inf


def test_softmin_of_forbidden_rows_is_inf_with_a_zero_policy_not_nan():
    q_values = np.array([[np.inf, np.inf], [1e6, np.inf], [-1e6, 1e6]])
    for temperature in (0.0, 1e-6, 1.0):
        values, policy = mg.softmin_policy(q_values, temperature=temperature)
        assert_no_nan(values, policy)
        assert values[0] == np.inf
        np.testing.assert_array_equal(policy[0], [0.0, 0.0])
        np.testing.assert_array_equal(policy[1], [1.0, 0.0])


@pytest.mark.parametrize(
    "call",
    [
        lambda rng: mg.make_random_map((5, 5), rng),
        lambda rng: mg.sample_trajectories(MDP, STATIONARY, 2, rng, horizon=3),
    ],
    ids=["make_random_map", "sample_trajectories"],
)
def test_a_negative_seed_is_named(call):
    """numpy's own message ("expected non-negative integer") did not say which argument."""
    with raises(ValueError, r"rng == -1, an int seed must be >= 0"):
        call(-1)


def test_checkpoint_every_is_checked_even_for_the_stationary_form():
    with raises(ValueError, "checkpoint_every == 0, must be >= 1"):
        mg.expected_visitation(MDP, COST, horizon=None, discount=0.9, checkpoint_every=0)


@pytest.mark.parametrize("horizon", [3, None])
def test_start_mass_on_a_forbidden_terminal_state_is_an_error(horizon):
    """It used to be accepted silently, with p0 . V0 = inf; mass on a non-terminal state of
    infinite value already raised the dead-end error."""
    P = np.zeros((3, 2, 3))
    P[0, :, 1] = P[1, :, 1] = P[2, :, 2] = 1.0
    mdp = mg.TabularMDP.from_dense(P, initial=[0.5, 0, 0.5], terminal=[False, True, True])
    with raises(ValueError, r"mass 0\.5 on terminal state\(s\) \[2\] whose terminal_cost is"):
        mg.expected_visitation(mdp, np.ones((3, 2)), horizon=horizon, terminal_cost=[0, 0, np.inf])


# ------------------------------------------- arguments checked even where they are unused
@pytest.mark.parametrize(
    "discount, error, match",
    [
        ("x", TypeError, r"^discount must be a real number, got str"),
        (np.nan, ValueError, r"^discount == nan, must be finite"),
        (-1, ValueError, r"^discount == -1, must be > 0"),
        ([1], TypeError, r"^discount must be a real number, got list"),
        (0.9, ValueError, r"^discount == 0.9 applies to the occupancy only"),
    ],
)
@pytest.mark.parametrize("time_indexed", ["time-varying", "stationary-with-horizon"])
def test_forward_visitation_checks_a_discount_it_cannot_apply(discount, error, match, time_indexed):
    """A time-indexed visitation has no discount: it was ignored (and "x" accepted)."""
    policy, horizon = (SOL.policy, None) if time_indexed == "time-varying" else (STATIONARY, 4)
    with pytest.raises(error, match=match):
        mg.forward_visitation(MDP, policy, horizon=horizon, discount=discount)
    assert mg.forward_visitation(MDP, policy, horizon=horizon, discount=1.0).horizon == 4


@pytest.mark.parametrize("horizon", [5, None])
def test_forward_visitation_accepts_a_soft_solutions_own_discount(horizon):
    """``forward_visitation(mdp, sol, discount=0.9)`` with ``sol`` solved at discount 0.9 is
    consistent (D_t does not depend on the discount) and was refused."""
    if horizon is None:  # a stationary solution unrolled for 5 steps
        sol = mg.soft_value_iteration(MDP, COST, horizon=None, discount=0.9)
        kw = dict(horizon=5)
    else:
        sol = mg.soft_value_iteration(MDP, COST, horizon=horizon, discount=0.9)
        kw = {}
    got = mg.forward_visitation(MDP, sol, discount=0.9, **kw)
    want = mg.forward_visitation(MDP, sol, **kw)  # the default 1
    assert np.array_equal(got.states, want.states) and got.discount == 1.0 == want.discount
    assert np.array_equal(got.state_actions, want.state_actions) and got.horizon == 5
    # a discount that contradicts the solution's is refused, naming both
    with pytest.raises(ValueError, match=r"^discount == 0.8 contradicts the policy's own discount"):
        mg.forward_visitation(MDP, sol, discount=0.8, **kw)
    # the same numbers as a bare array: the discount would be ignored, so it is refused
    policy = sol.policy
    with pytest.raises(ValueError, match=r"^discount == 0.9 applies to the occupancy only"):
        mg.forward_visitation(MDP, policy, discount=0.9, **kw)


def test_a_soft_solution_of_discount_one_still_refuses_another_discount():
    with pytest.raises(ValueError, match=r"^discount == 0.9 contradicts the policy's own discount"):
        mg.forward_visitation(MDP, SOL, discount=0.9)


@pytest.mark.parametrize(
    "options, error, match",
    [
        (dict(tol="x"), TypeError, r"^tol must be a real number"),
        (dict(tol=0.0), ValueError, r"^tol == 0.0, must be > 0"),
        (dict(max_iter=None), TypeError, r"^max_iter must be an integer"),
        (dict(max_iter=0), ValueError, r"^max_iter == 0, must be >= 1"),
        (dict(method="pi"), ValueError, r"^method == 'pi'"),
    ],
)
@pytest.mark.parametrize("function", ["soft_value_iteration", "expected_visitation"])
def test_stationary_options_are_checked_at_a_finite_horizon(function, options, error, match):
    with pytest.raises(error, match=match):
        getattr(mg, function)(MDP, COST, horizon=3, **options)


@pytest.mark.parametrize("options", [dict(tol="x"), dict(max_iter=None)])
def test_forward_visitation_checks_tol_and_max_iter_where_unused(options):
    with pytest.raises(TypeError, match=r"^(tol|max_iter) must be"):
        mg.forward_visitation(MDP, SOL, **options)


@pytest.mark.parametrize(
    "horizon, error, match",
    [
        (np.nan, TypeError, r"^horizon must be an integer >= 1, got float \(nan\)"),
        (np.inf, TypeError, r"^horizon must be an integer >= 1, got float \(inf\)"),
        ("x", TypeError, r"^horizon must be an integer >= 1, got str"),
        (10**30, ValueError, r"^horizon == 10{30} is too large: must be <= 2\*\*63 - 1"),
        (0, ValueError, r"^horizon == 0, must be >= 1"),
    ],
)
def test_check_trajectory_checks_its_horizon(horizon, error, match):
    with pytest.raises(error, match=match):
        mg.check_trajectory(MDP, GOOD, horizon=horizon)
    mg.check_trajectory(MDP, GOOD, horizon=4)


# ----------------------------------------------------- text and masks are not numbers
@pytest.mark.parametrize(
    "call, name",
    [
        (lambda v: mg.soft_value_iteration(MDP, v, horizon=2), "cost"),
        (lambda v: mg.soft_value_iteration(MDP, COST, horizon=2, terminal_cost=v), "terminal_cost"),
        (lambda v: mg.forward_visitation(MDP, SOL, initial=v), "initial"),
    ],
)
@pytest.mark.parametrize(
    "as_text", [lambda a: a.astype(str).tolist(), lambda a: a.astype(str), lambda a: [*a[:-1], "0"]]
)
def test_numbers_given_as_strings_are_refused(call, name, as_text):
    """``[["1", "2"]]`` and ``initial=["1", "0"]`` were parsed as numbers."""
    value = np.eye(S)[0] if name == "initial" else np.ones(S)
    with pytest.raises(TypeError, match=rf"^{name} must be a numeric array, got text"):
        call(as_text(value))


def test_a_masked_array_is_refused_not_stripped_of_its_mask():
    masked = np.ma.array(np.ones(S), mask=np.arange(S) == 2)
    with pytest.raises(TypeError, match=r"^cost is a masked array; its mask would be dropped"):
        mg.soft_value_iteration(MDP, masked, horizon=2)
    start = np.ma.array(np.eye(S)[0], mask=np.arange(S) == 1)
    with pytest.raises(TypeError, match=r"^initial is a masked array; .*initial\.filled\("):
        mg.forward_visitation(MDP, SOL, initial=start)
    filled = mg.soft_value_iteration(MDP, masked.filled(np.inf), horizon=2)
    assert np.isinf(filled.q_values[0, 2]).all()


@pytest.mark.parametrize(
    "make",
    [np.ma.masked_invalid, np.ma.array, lambda a: np.ma.array(a, mask=np.zeros(a.shape, bool))],
    ids=["masked_invalid-of-clean", "no-mask", "all-false-mask"],
)
def test_a_masked_array_with_nothing_masked_is_read_for_its_data(make):
    """Every masked array was refused, even one with no masked entry (nothing to drop)."""
    cost = np.arange(1.0, S + 1.0)
    got = mg.soft_value_iteration(MDP, make(cost), horizon=2)
    want = mg.soft_value_iteration(MDP, cost, horizon=2)
    assert type(got.values) is np.ndarray and np.array_equal(got.values, want.values)
    visits = mg.forward_visitation(MDP, SOL, initial=make(np.eye(S)[0]))
    assert np.array_equal(visits.states, mg.forward_visitation(MDP, SOL).states)


# ------------------------------------------------------------------ huge horizons and n
@pytest.mark.parametrize(
    "call",
    [
        lambda h: mg.soft_value_iteration(MDP, COST, horizon=h),
        lambda h: mg.forward_visitation(MDP, STATIONARY, horizon=h),
        lambda h: mg.expected_visitation(MDP, COST, horizon=h),
        lambda h: mg.sample_trajectories(MDP, STATIONARY, 1, 0, horizon=h),
        lambda h: mg.sample_from_cost(MDP, COST, 1, 0, horizon=h),
    ],
)
def test_a_horizon_beyond_int64_is_refused_by_name(call):
    with pytest.raises(ValueError, match=r"^horizon == 1180591620717411303424 is too large"):
        call(2**70)


@pytest.mark.parametrize(
    "call, what",
    [
        (lambda h: mg.soft_value_iteration(MDP, COST, horizon=h), "solution's values"),
        (lambda h: mg.forward_visitation(MDP, STATIONARY, horizon=h), "visitation's states"),
    ],
)
def test_a_horizon_whose_arrays_cannot_fit_says_how_much_memory_and_what_to_use(call, what):
    """2**50 steps of (S, A) arrays: petabytes, on any machine."""
    with pytest.raises(ValueError, match=rf"^horizon == {2**50} is too large: the {what}.*PiB"):
        call(2**50)
    with pytest.raises(ValueError, match=r"expected_visitation sums the visitation"):
        call(2**50)


@pytest.mark.parametrize("function", ["expected_visitation", "sample_from_cost"])
def test_the_fused_passes_refuse_checkpoints_that_cannot_fit(function):
    args = (MDP, COST) if function == "expected_visitation" else (MDP, COST, 1, 0)
    with pytest.raises(ValueError, match=r"^horizon == \d+ is too large: the fused pass's"):
        getattr(mg, function)(*args, horizon=2**62)
    with pytest.raises(ValueError, match=r"a larger checkpoint_every stores fewer"):
        getattr(mg, function)(*args, horizon=2**50, checkpoint_every=1)


@pytest.mark.parametrize(
    "call",
    [
        lambda n: mg.sample_trajectories(MDP, STATIONARY, n, 0, horizon=3),
        lambda n: mg.sample_from_cost(MDP, COST, n, 0, horizon=3),
    ],
)
def test_too_many_paths_are_refused_by_name(call):
    with pytest.raises(ValueError, match=r"^n == 10{20} is too large: the arrays of"):
        call(10**20)


def test_sampling_the_start_states_from_one_cdf_draws_the_same_paths():
    """The start states are drawn from one (S,) CDF, not n copies: the same paths."""
    paths = mg.sample_trajectories(MDP, SOL, 50, 3, initial=np.full(S, 1 / S))
    cdf = np.cumsum(np.full(S, 1 / S))
    cdf /= cdf[-1]
    starts = np.minimum((cdf < np.random.default_rng(3).random(50)[:, None]).sum(axis=1), S - 1)
    assert [int(xi.states[0]) for xi in paths] == starts.tolist()


def _old_per_row_starts(initial: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """The start states as drawn before: inverse CDF over n copies of the (S,) CDF."""
    rows = np.broadcast_to(initial, (uniforms.size, initial.size))
    cdf = np.cumsum(rows, axis=1)
    cdf /= cdf[:, -1:]
    return np.minimum((cdf < uniforms[:, None]).sum(axis=1), initial.size - 1)


@pytest.mark.parametrize("seed", [0, 1, 7, 123, 2024])
@pytest.mark.parametrize(
    "initial",
    [
        [0.0, 0.5, 0.0, 0.1, 0.4, 0.0, 0.0],  # zeros first, between and last
        [0.7, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3],  # mass on the terminal goal too
        [0.0, 0.0, 0.0, 1e-12, 0.0, 1.0 - 1e-12, 0.0],  # one state holds nearly all
    ],
    ids=["zeros-between", "ends", "tiny-mass"],
)
def test_the_one_cdf_start_states_match_the_per_row_formula(initial, seed):
    """Zero entries (flat steps of the CDF) and uneven mass: the same start states as the
    per-row inverse CDF, never a state of probability 0."""
    initial = np.array(initial)
    n = 300
    uniforms = np.random.default_rng(seed).random(n)
    for paths in (
        mg.sample_trajectories(MDP, SOL, n, seed, initial=initial),
        mg.sample_from_cost(MDP, COST, n, seed, horizon=4, initial=initial),
    ):
        starts = np.array([int(xi.states[0]) for xi in paths])
        assert starts.tolist() == _old_per_row_starts(initial, uniforms).tolist()
        assert (initial[starts] > 0).all()


# ------------------------------------------------------------------------ minor rules
@pytest.mark.parametrize("function", [mg.soft_value_iteration, mg.expected_visitation])
def test_a_negative_zero_temperature_is_stored_as_zero(function):
    result = function(MDP, COST, horizon=2, temperature=-0.0)
    assert result.temperature == 0.0 and np.copysign(1.0, result.temperature) == 1.0


@pytest.mark.parametrize(
    "call",
    [
        lambda name: mg.make_random_map((6, 6), 0, name=name),
        lambda name: GRID.with_options(name=name),
        lambda name: mg.GridWorld.from_text("S.G", name=name),
    ],
)
@pytest.mark.parametrize("name", [5, b"x", ["a"], 1.5])
def test_a_map_name_is_a_str_or_none(call, name):
    with pytest.raises(TypeError, match=r"^name must be a str or None, got "):
        call(name)
    assert call("ok").name == "ok" and call(None).name is None


@pytest.mark.parametrize("value, expected", [(0, False), (1, True), (np.bool_(True), True)])
def test_cut_corners_reads_0_and_1_as_the_other_flags_do(value, expected):
    grid = mg.GridWorld.from_text("S.\n#G", connectivity=8, cut_corners=value)
    assert grid.cut_corners is expected
    # the same rule as the other flags
    assert mg.trajectory_log_likelihood(
        MDP, SOL, GOOD, include_dynamics=int(expected)
    ) == mg.trajectory_log_likelihood(MDP, SOL, GOOD, include_dynamics=expected)


@pytest.mark.parametrize("value", [2, -1, "True", None, 1.0, np.nan])
def test_cut_corners_refuses_what_is_not_a_flag(value):
    with pytest.raises(TypeError, match=r"^cut_corners must be True or False"):
        mg.GridWorld.from_text("S.\n#G", connectivity=8, cut_corners=value)


@pytest.mark.parametrize(
    "fill, error, match",
    [
        ("x", TypeError, r"^fill must be a real number \(NaN by default\), got str"),
        (True, TypeError, r"^fill must be a real number"),
        (None, TypeError, r"^fill must be a real number"),
        (np.array(1.0), TypeError, r"^fill must be a real number"),
        (10**400, ValueError, r"^fill is an integer of 1329 bits, too large for float64"),
    ],
)
def test_to_grid_checks_fill(fill, error, match):
    with pytest.raises(error, match=match):
        GRID.to_grid(np.ones(S), fill=fill)
    for good in (0, -1.5, np.inf, np.float32(2.0)):
        out = GRID.to_grid(np.ones(S), fill=good)
        assert out[0, 2] == float(good)


def test_large_but_feasible_fused_horizons_pass_the_memory_check(monkeypatch):
    """expected_visitation at horizon 2000 on a million states needs ~0.9 GB of checkpoints:
    it fits a machine of 2 GiB (memory and swap), whatever the host; on 512 MiB it does not."""
    from maxent_grid import _validation
    from maxent_grid.dp import _check_checkpoint_memory

    monkeypatch.setattr(_validation, "memory_limit", lambda: 2 * 2**30)
    assert _check_checkpoint_memory(2000, 10**6, 4, None) is None
    assert _check_checkpoint_memory(10**6, 1000, 4, None) is None
    monkeypatch.setattr(_validation, "memory_limit", lambda: 2**29)
    with pytest.raises(ValueError, match=r"^horizon == 2000 is too large: the fused pass's"):
        _check_checkpoint_memory(2000, 10**6, 4, None)


@pytest.fixture(autouse=True)
def _no_control_group(monkeypatch):
    """The memory tests state the machine's memory in a file of their own; a container
    limit of the machine that runs them must not take its place."""
    from maxent_grid import _validation

    monkeypatch.setattr(_validation, "CGROUP_PATH", "/nonexistent/maxent-grid/cgroup")


def _meminfo(tmp_path, text):
    path = tmp_path / "meminfo"
    path.write_text(text)
    return str(path)


def test_the_memory_limit_is_physical_memory_plus_swap(tmp_path, monkeypatch):
    """It was physical memory only (sysconf): a run that fits memory and swap was refused."""
    from maxent_grid import _validation

    text = "MemTotal:        1000 kB\nMemFree:          10 kB\nSwapTotal:        500 kB\n"
    monkeypatch.setattr(_validation, "MEMINFO_PATH", _meminfo(tmp_path, text))
    assert _validation.memory_limit() == 1500 * 1024
    _validation.check_memory(1500 * 1024, "horizon", 5, "the arrays")  # fits exactly
    message = (
        r"^horizon == 5 is too large: the arrays would need 1,536,001 bytes, more than the "
        r"1,536,000 bytes of memory and swap this machine allows \(or than is free\); use "
        r"less\.$"
    )
    with pytest.raises(ValueError, match=message):
        _validation.check_memory(1500 * 1024 + 1, "horizon", 5, "the arrays", "; use less")


def test_the_memory_limit_falls_back_to_sysconf_and_else_to_none(tmp_path, monkeypatch):
    from maxent_grid import _validation

    monkeypatch.setattr(_validation, "MEMINFO_PATH", str(tmp_path / "missing"))
    monkeypatch.setattr(_validation.os, "sysconf", {"SC_PAGE_SIZE": 4096, "SC_PHYS_PAGES": 3}.get)
    assert _validation.memory_limit() == 3 * 4096
    monkeypatch.setattr(_validation, "MEMINFO_PATH", _meminfo(tmp_path, "SwapTotal: 9 kB\n"))
    assert _validation.memory_limit() == 3 * 4096  # no MemTotal: the file says nothing

    def no_sysconf(name):
        raise ValueError(name)

    monkeypatch.setattr(_validation.os, "sysconf", no_sysconf)
    assert _validation.memory_limit() is None
    _validation.check_memory(2**62, "n", 1, "the paths")  # no limit but the address space
    with pytest.raises(ValueError, match=r"^n == 1 is too large: .* more than this process can"):
        _validation.check_memory(2**64, "n", 1, "the paths")


def _control_group(tmp_path, monkeypatch, proc_line, files):
    """A fake /proc/self/cgroup (one line) and cgroup tree: ``files`` maps a path under the
    root to its contents."""
    from maxent_grid import _validation

    tmp_path.mkdir(parents=True, exist_ok=True)
    root = tmp_path / "cgroup"
    root.mkdir()
    for relative, text in files.items():
        path = root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    proc = tmp_path / "proc-self-cgroup"
    proc.write_text(proc_line + "\n")
    monkeypatch.setattr(_validation, "CGROUP_PATH", str(proc))
    monkeypatch.setattr(_validation, "CGROUP_ROOT", str(root))
    text = "MemTotal: 1048576 kB\nSwapTotal: 1024 kB\n"  # 1 GiB + 1 MiB on the host
    monkeypatch.setattr(_validation, "MEMINFO_PATH", _meminfo(tmp_path, text))


def test_a_cgroup_v2_limit_below_the_machine_memory_is_the_limit(tmp_path, monkeypatch):
    """Inside a container /proc/meminfo shows the host; going past the group's memory.max
    gets the process killed, so the check must know the smaller number."""
    from maxent_grid import _validation

    files = {"app/memory.max": f"{2**20}\n", "app/memory.swap.max": "0\n"}
    _control_group(tmp_path, monkeypatch, "0::/app", files)
    assert _validation.memory_limit() == 2**20
    message = (
        r"^horizon == 5 is too large: the arrays would need 1,048,577 bytes, more than the "
        r"1,048,576 bytes of memory and swap this container \(its control group\) allows "
        r"\(or than is free\)\.$"
    )
    with pytest.raises(ValueError, match=message):
        _validation.check_memory(2**20 + 1, "horizon", 5, "the arrays")
    _validation.check_memory(2**20, "horizon", 5, "the arrays")  # fits exactly


def test_cgroup_v2_swap_max_and_ancestors(tmp_path, monkeypatch):
    """memory.swap.max "max" means the host's swap; a parent's tighter memory.max applies."""
    from maxent_grid import _validation

    files = {
        "memory.max": "max\n",
        "a/memory.max": f"{3 * 2**20}\n",
        "a/b/memory.max": f"{5 * 2**20}\n",
        "a/b/memory.swap.max": "max\n",
    }
    _control_group(tmp_path, monkeypatch, "0::/a/b", files)
    assert _validation.memory_limit() == 3 * 2**20 + 2**20  # the parent's 3 MiB + host swap


def test_cgroup_v1_memsw_or_memory_plus_host_swap(tmp_path, monkeypatch):
    from maxent_grid import _validation

    group = "7:memory:/docker/abc"
    files = {
        "memory/docker/abc/memory.limit_in_bytes": f"{2**20}\n",
        "memory/docker/abc/memory.memsw.limit_in_bytes": f"{3 * 2**20}\n",
        "memory/memory.limit_in_bytes": "9223372036854771712\n",  # PAGE_COUNTER_MAX: none
    }
    _control_group(tmp_path, monkeypatch, group, files)
    assert _validation.memory_limit() == 3 * 2**20  # memory and swap together
    del files["memory/docker/abc/memory.memsw.limit_in_bytes"]
    _control_group(tmp_path / "nomemsw", monkeypatch, group, files)
    assert _validation.memory_limit() == 2**20 + 2**20  # swap not accounted: the host's


def test_no_or_unreadable_cgroup_limits_leave_the_machine_limit(tmp_path, monkeypatch):
    """No limit ("max", huge, garbage, missing files, other controllers, no memory line)."""
    from maxent_grid import _validation

    machine = 2**30 + 2**20
    cases = [
        ("0::/", {"memory.max": "max\n"}),
        ("0::/", {"memory.max": "lots\n"}),
        ("0::/", {}),
        ("4:cpu,cpuacct:/x", {"memory/x/memory.limit_in_bytes": "1024\n"}),
        ("garbage line", {}),
        ("3:memory:/", {"memory/memory.limit_in_bytes": "9223372036854771712\n"}),
        ("0::/big", {"big/memory.max": f"{2**40}\n"}),  # above the machine: the machine
    ]
    for index, (line, files) in enumerate(cases):
        _control_group(tmp_path / str(index), monkeypatch, line, files)
        assert _validation.memory_limit() == machine, line
    monkeypatch.setattr(_validation, "CGROUP_PATH", str(tmp_path / "missing"))
    assert _validation.memory_limit() == machine


def test_the_memory_check_uses_memory_and_swap_at_the_entry_points(tmp_path, monkeypatch):
    """soft_value_iteration's (H, S, A) arrays fit 1 MiB of memory plus 1 MiB of swap."""
    from maxent_grid import _validation

    horizon, n_actions = 3000, MDP.n_actions
    needed = 8 * ((horizon + 1) * S + 2 * horizon * S * n_actions)  # values, Q, policy
    assert 2**20 < needed < 2**21
    text = "MemTotal: 1024 kB\nSwapTotal: 1024 kB\n"
    monkeypatch.setattr(_validation, "MEMINFO_PATH", _meminfo(tmp_path, text))
    assert mg.soft_value_iteration(MDP, COST, horizon=horizon).horizon == horizon
    text = "MemTotal: 1024 kB\nSwapTotal: 0 kB\n"
    monkeypatch.setattr(_validation, "MEMINFO_PATH", _meminfo(tmp_path, text))
    with pytest.raises(ValueError, match=r"^horizon == 3000 is too large: the solution's .*1\.44"):
        mg.soft_value_iteration(MDP, COST, horizon=horizon)


def test_every_flag_is_checked_by_the_one_validation_helper():
    """trajectories._check_flag wrapped _validation.check_flag, and continuous._checks
    wrapped that wrapper; the learners imported the private one.  One function now."""
    import importlib

    from maxent_grid import _validation, trajectories

    modules = [
        "sampling",
        "anomaly",
        "plot_anomaly",
        "irl.regressors",
        "irl.parametric",
        "continuous.costs",
        "continuous.dynamics",
        "continuous.anomaly",
    ]
    for name in modules:
        module = importlib.import_module(f"maxent_grid.{name}")
        assert module.check_flag is _validation.check_flag, name
    assert not hasattr(trajectories, "_check_flag")
    assert not hasattr(importlib.import_module("maxent_grid.continuous._checks"), "check_flag")


def test_the_learners_memory_check_is_the_validation_rule(monkeypatch):
    """irl._checks had its own physical-memory helper (1 TiB where unknown, not unlimited)
    and message; check_horizon_size now calls _validation.check_memory."""
    from maxent_grid import _validation
    from maxent_grid.irl._checks import check_horizon_size

    per_step = 10
    check_horizon_size(99, 2, 2, stored_per_step=per_step)  # 8 * 10 * 100 = 8000 bytes
    monkeypatch.setattr(_validation, "memory_limit", lambda: 8000)
    check_horizon_size(99, 2, 2, stored_per_step=per_step)  # fits exactly
    message = (
        r"^horizon == 100 is too large: keeping the values, Q-values and policy of every "
        r"step \(10 float64 numbers per step, for 101 steps\) would need 7\.89 KiB, more than "
        r"the 7\.81 KiB of memory and swap this machine allows \(or than is free\); use a smaller "
        r"horizon\.$"
    )
    with pytest.raises(ValueError, match=message):
        check_horizon_size(100, 2, 2, stored_per_step=per_step)
    monkeypatch.setattr(_validation, "memory_limit", lambda: None)  # unknown: no limit
    check_horizon_size(2**40, 1, 1, stored_per_step=per_step)  # 80 TiB: only the address space
