"""TabularMDP: its constructors agree, its exports invert them, and it is immutable.

What this file proves:

* ``from_dense`` -> ``to_dense`` is the identity on random MDPs, including rows with several
  distinct successors and terminal states whose rows are all zeros;
* ``from_sparse`` with a stacked ``(S*A, S)`` matrix, with a list of ``A`` ``(S, S)`` matrices
  and ``from_dense`` build the same MDP;
* ``transition_matrix()`` and ``transition_probability()`` sum duplicate successor slots;
* the stored arrays are read-only and the object cannot be mutated, not even through the
  caller's own arrays;
* ``is_deterministic`` and ``with_initial`` behave as documented.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given, settings
from hypothesis import strategies as st

import maxent_grid as mg

# --------------------------------------------------------------------------- helpers


def random_dense_mdp(
    rng: np.random.Generator,
    n_states: int,
    n_actions: int,
    max_successors: int,
    n_terminal: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random dense ``P`` (distinct successors per row), ``initial`` and ``terminal``.

    Terminal rows are all zeros, as a user who "ignores" those rows would write them.
    """
    P = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            k = int(rng.integers(1, min(max_successors, n_states) + 1))
            targets = rng.choice(n_states, size=k, replace=False)
            P[s, a, targets] = rng.dirichlet(np.ones(k))
    # Renormalise so every row sums to 1 to rounding.
    P /= P.sum(axis=2, keepdims=True)
    terminal = np.zeros(n_states, dtype=bool)
    if n_terminal:
        terminal[rng.choice(n_states, size=n_terminal, replace=False)] = True
        P[terminal] = 0.0
    initial = rng.dirichlet(np.ones(n_states))
    return P, initial, terminal


def assert_same_mdp(left: mg.TabularMDP, right: mg.TabularMDP) -> None:
    """Same sizes, dynamics, initial distribution and terminal mask."""
    assert (left.n_states, left.n_actions) == (right.n_states, right.n_actions)
    np.testing.assert_allclose(left.to_dense(), right.to_dense(), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(left.initial, right.initial)
    np.testing.assert_array_equal(left.terminal, right.terminal)


@pytest.fixture
def chain() -> mg.TabularMDP:
    """Two states: action 0 stays, action 1 moves to the absorbing state 1."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    return mg.TabularMDP.from_dense(P, initial=[1.0, 0.0], terminal=[False, True])


@pytest.fixture
def duplicate_slots() -> mg.TabularMDP:
    """One state-action row that lists state 1 twice (0.25 + 0.5) and state 0 once."""
    successors = np.array([[[1, 1, 0]], [[1, 1, 1]]])
    probabilities = np.array([[[0.25, 0.5, 0.25]], [[1.0, 0.0, 0.0]]])
    return mg.TabularMDP(successors, probabilities, initial=[1.0, 0.0])


# ------------------------------------------------------------------- dense round trip


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(
    ("n_states", "n_actions", "max_successors", "n_terminal"),
    [(1, 1, 1, 0), (2, 3, 2, 1), (5, 4, 3, 0), (7, 2, 7, 2), (12, 5, 4, 3)],
)
def test_from_dense_to_dense_round_trip_on_random_mdps(
    seed, n_states, n_actions, max_successors, n_terminal
):
    rng = np.random.default_rng(seed)
    P, initial, terminal = random_dense_mdp(rng, n_states, n_actions, max_successors, n_terminal)
    mdp = mg.TabularMDP.from_dense(P, initial, terminal)

    np.testing.assert_array_equal(mdp.to_dense(), P)
    np.testing.assert_array_equal(mdp.initial, initial)
    np.testing.assert_array_equal(mdp.terminal, terminal)
    assert mdp.to_dense().dtype == np.float64


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(
    n_states=st.integers(1, 6),
    n_actions=st.integers(1, 4),
    max_successors=st.integers(1, 6),
    seed=st.integers(0, 2**32 - 1),
)
def test_from_dense_round_trip_property(n_states, n_actions, max_successors, seed):
    rng = np.random.default_rng(seed)
    P, initial, terminal = random_dense_mdp(
        rng, n_states, n_actions, max_successors, n_terminal=int(rng.integers(0, n_states))
    )
    mdp = mg.TabularMDP.from_dense(P, initial, terminal)
    np.testing.assert_array_equal(mdp.to_dense(), P)
    # The ELL width is the largest number of distinct successors of a live row (>= 1).
    assert mdp.n_successors == max(1, int((P != 0).sum(axis=2).max()))


def test_from_dense_keeps_rows_duplicate_free_and_pads_with_zero_probability():
    P = np.zeros((3, 1, 3))
    P[0, 0] = [0.2, 0.0, 0.8]
    P[1, 0] = [0.0, 1.0, 0.0]
    P[2, 0] = [1 / 3, 1 / 3, 1 / 3]
    mdp = mg.TabularMDP.from_dense(P, initial=[1.0, 0.0, 0.0])

    assert mdp.n_successors == 3
    for s in range(3):
        live = mdp.probabilities[s, 0] > 0
        assert len(set(mdp.successors[s, 0][live].tolist())) == live.sum()
    # The deterministic row has one live slot; the rest is zero-probability padding.
    assert np.count_nonzero(mdp.probabilities[1, 0]) == 1
    assert mdp.transition_probability(1, 0, 1) == 1.0


def test_terminal_rows_may_be_all_zero_and_round_trip_as_zero(chain):
    assert chain.terminal.tolist() == [False, True]
    np.testing.assert_array_equal(chain.to_dense()[1], np.zeros((2, 2)))
    # A non-terminal all-zero row is an error (it does not sum to 1).
    P = np.zeros((2, 1, 2))
    P[0, 0, 0] = 1.0
    with pytest.raises(ValueError, match=r"transition row \(state 1, action 0\)"):
        mg.TabularMDP.from_dense(P, initial=[1.0, 0.0])


def test_terminal_rows_that_do_not_sum_to_one_are_ignored_not_rejected():
    P = np.zeros((2, 1, 2))
    P[0, 0, 1] = 1.0
    P[1, 0] = [0.3, 0.3]  # garbage in a terminal row
    mdp = mg.TabularMDP.from_dense(P, initial=[1.0, 0.0], terminal=[0, 1])
    assert mdp.terminal.dtype == bool
    assert mdp.terminal.tolist() == [False, True]


# ------------------------------------------------------------------- sparse constructors


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("fmt", ["csr", "csc", "coo", "lil"])
def test_from_sparse_stacked_and_list_forms_match_from_dense(seed, fmt):
    rng = np.random.default_rng(100 + seed)
    n_states, n_actions = 6, 3
    P, initial, terminal = random_dense_mdp(rng, n_states, n_actions, 3, n_terminal=1)
    dense_mdp = mg.TabularMDP.from_dense(P, initial, terminal)

    stacked = sp.csr_array(P.reshape(n_states * n_actions, n_states)).asformat(fmt)
    stacked_mdp = mg.TabularMDP.from_sparse(stacked, initial, terminal, n_actions=n_actions)
    per_action = [sp.csr_array(P[:, a, :]).asformat(fmt) for a in range(n_actions)]
    list_mdp = mg.TabularMDP.from_sparse(per_action, initial, terminal)
    tuple_mdp = mg.TabularMDP.from_sparse(tuple(per_action), initial, terminal)

    for other in (stacked_mdp, list_mdp, tuple_mdp):
        assert_same_mdp(dense_mdp, other)
        assert (other.transition_matrix() != dense_mdp.transition_matrix()).nnz == 0


def test_from_sparse_accepts_legacy_spmatrix_and_sums_duplicate_entries():
    # COO with the entry (0 -> 1) split in two: 0.3 + 0.7.
    rows = np.array([0, 0, 1])
    cols = np.array([1, 1, 1])
    data = np.array([0.3, 0.7, 1.0])
    stay = sp.coo_matrix((data, (rows, cols)), shape=(2, 2))
    mdp = mg.TabularMDP.from_sparse([stay], initial=[1.0, 0.0])
    assert mdp.n_successors == 1
    np.testing.assert_allclose(mdp.to_dense()[:, 0, :], [[0.0, 1.0], [0.0, 1.0]])
    assert mdp.is_deterministic


def test_from_sparse_drops_explicit_zeros():
    matrix = sp.csr_array(
        (np.array([1.0, 0.0, 1.0]), np.array([0, 1, 1]), np.array([0, 2, 3])), shape=(2, 2)
    )
    assert matrix.nnz == 3
    mdp = mg.TabularMDP.from_sparse([matrix], initial=[0.5, 0.5])
    assert mdp.n_successors == 1


def test_stacked_row_order_is_state_major():
    """Row ``s * A + a`` of the stacked form is ``P(. | s, a)``."""
    n_states, n_actions = 3, 2
    rows = []
    for s in range(n_states):
        for a in range(n_actions):
            row = np.zeros(n_states)
            row[(s + a + 1) % n_states] = 1.0
            rows.append(row)
    mdp = mg.TabularMDP.from_sparse(
        sp.csr_array(np.array(rows)), initial=[1, 0, 0], n_actions=n_actions
    )
    for s in range(n_states):
        for a in range(n_actions):
            assert mdp.transition_probability(s, a, (s + a + 1) % n_states) == 1.0


# ------------------------------------------------------------------------- exports


def test_transition_matrix_sums_duplicate_successors(duplicate_slots):
    matrix = duplicate_slots.transition_matrix()
    assert isinstance(matrix, sp.csr_array)
    assert matrix.shape == (2, 2)
    assert matrix.nnz == 3  # (0,0), (0,1), (1,1): duplicates merged, padding dropped
    np.testing.assert_allclose(matrix.toarray(), [[0.25, 0.75], [0.0, 1.0]])
    np.testing.assert_allclose(duplicate_slots.to_dense()[0, 0], [0.25, 0.75])
    assert duplicate_slots.transition_probability(0, 0, 1) == pytest.approx(0.75)
    assert duplicate_slots.transition_probability(0, 0, 0) == pytest.approx(0.25)


def test_transition_matrix_layout_is_s_times_A_plus_a():
    rng = np.random.default_rng(7)
    P, initial, _ = random_dense_mdp(rng, 4, 3, 2)
    mdp = mg.TabularMDP.from_dense(P, initial)
    np.testing.assert_allclose(mdp.transition_matrix().toarray(), P.reshape(12, 4))


def test_sizes_and_repr(chain):
    assert (chain.n_states, chain.n_actions, chain.n_successors) == (2, 2, 1)
    assert repr(chain) == "TabularMDP(n_states=2, n_actions=2, n_successors=1, n_terminal=1)"
    assert np.issubdtype(chain.successors.dtype, np.integer)
    assert chain.probabilities.dtype == np.float64
    assert chain.initial.dtype == np.float64
    assert chain.terminal.dtype == bool


# ---------------------------------------------------------------------- immutability


@pytest.mark.parametrize("attribute", ["successors", "probabilities", "initial", "terminal"])
def test_arrays_are_read_only(chain, attribute):
    array = getattr(chain, attribute)
    assert not array.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        array[0] = array[0]


def test_dataclass_is_frozen(chain):
    with pytest.raises(dataclasses.FrozenInstanceError):
        chain.initial = np.array([0.0, 1.0])


def test_mutating_the_callers_arrays_does_not_change_the_mdp():
    """The constructor validates its inputs, so it must not keep aliases to them.

    Currently ``probabilities`` (float64, contiguous) and ``successors`` (int32) are stored
    without a copy: a view's base stays writable, and writing to it breaks the validated
    "rows sum to 1" invariant of an "immutable" MDP.
    """
    base = np.ones((4, 1, 1))
    probabilities = base[:2]  # a view into a writable array
    successors = np.zeros((2, 1, 1), dtype=np.int32)
    mdp = mg.TabularMDP(successors, probabilities, initial=[1.0, 0.0])
    base[0, 0, 0] = 5.0
    successors_base = np.zeros((4, 1, 1), dtype=np.int32)
    mdp2 = mg.TabularMDP(successors_base[:2], np.ones((2, 1, 1)), initial=[1.0, 0.0])
    successors_base[0, 0, 0] = 1

    np.testing.assert_array_equal(mdp.probabilities.ravel(), [1.0, 1.0])
    np.testing.assert_array_equal(mdp2.successors.ravel(), [0, 0])


def test_constructor_does_not_freeze_the_callers_arrays():
    successors = np.zeros((2, 1, 1), dtype=np.int32)
    probabilities = np.ones((2, 1, 1))
    mg.TabularMDP(successors, probabilities, initial=[1.0, 0.0])
    assert successors.flags.writeable
    assert probabilities.flags.writeable


# ---------------------------------------------------------------------- properties


def test_is_deterministic_true_for_one_successor_per_row(chain):
    assert chain.is_deterministic


def test_is_deterministic_false_for_a_stochastic_row():
    P = np.zeros((2, 1, 2))
    P[0, 0] = [0.5, 0.5]
    P[1, 0, 1] = 1.0
    assert not mg.TabularMDP.from_dense(P, initial=[1.0, 0.0]).is_deterministic


def test_is_deterministic_ignores_terminal_rows():
    P = np.zeros((3, 1, 3))
    P[0, 0, 1] = 1.0
    P[1, 0, 2] = 1.0
    P[2, 0] = [0.5, 0.5, 0.0]  # stochastic garbage in the terminal row
    mdp = mg.TabularMDP.from_dense(P, initial=[1.0, 0.0, 0.0], terminal=[0, 0, 1])
    assert mdp.n_successors == 2
    assert mdp.is_deterministic


def test_is_deterministic_when_all_states_are_terminal():
    mdp = mg.TabularMDP.from_dense(np.zeros((2, 1, 2)), initial=[0.5, 0.5], terminal=[1, 1])
    assert mdp.is_deterministic


def test_is_deterministic_sees_through_duplicate_slots():
    """Duplicate slots are documented to add up, so 0.5 + 0.5 to one state is deterministic.

    The same dynamics built by ``from_dense`` report True, so the answer must not depend on
    the layout.
    """
    mdp = mg.TabularMDP(np.zeros((1, 1, 2), dtype=int), np.array([[[0.5, 0.5]]]), [1.0])
    same = mg.TabularMDP.from_dense(mdp.to_dense(), [1.0])
    assert same.is_deterministic
    assert mdp.is_deterministic


def test_with_initial_returns_a_copy_with_the_new_distribution(chain):
    moved = chain.with_initial([0.25, 0.75])
    assert moved is not chain
    np.testing.assert_array_equal(moved.initial, [0.25, 0.75])
    np.testing.assert_array_equal(chain.initial, [1.0, 0.0])  # the original is unchanged
    assert_same_mdp(moved.with_initial(chain.initial), chain)
    assert not moved.initial.flags.writeable


def test_with_initial_validates_the_distribution(chain):
    with pytest.raises(ValueError, match="initial sums to"):
        chain.with_initial([0.5, 0.4])
    with pytest.raises(ValueError, match=r"initial has shape \(3,\)"):
        chain.with_initial([1.0, 0.0, 0.0])


def test_integral_float_successors_are_accepted_and_non_integral_rejected():
    mdp = mg.TabularMDP(np.array([[[0.0]], [[1.0]]]), np.ones((2, 1, 1)), [1.0, 0.0])
    assert np.issubdtype(mdp.successors.dtype, np.integer)
    with pytest.raises(TypeError, match="successors"):
        mg.TabularMDP(np.array([[[0.5]], [[1.0]]]), np.ones((2, 1, 1)), [1.0, 0.0])


def test_out_of_range_successor_is_rejected_by_index():
    with pytest.raises(ValueError, match=r"successors\[1, 0, 0\] == 2"):
        mg.TabularMDP(np.array([[[0]], [[2]]]), np.ones((2, 1, 1)), [1.0, 0.0])


def test_pickles_and_copies_hold_the_fields_only_and_stay_frozen():
    """Cached operators (underscore names on the instance) are left out of pickles and
    deep copies and rebuilt on use; the unpickled arrays are read-only, as built."""
    import copy
    import pickle

    grid = mg.GridWorld.from_text("S.#\n..G", connectivity=8, slip=0.1)
    cost = grid.cost({"step_length": 1.0})
    before = mg.expected_visitation(grid.mdp, cost, horizon=4)
    assert any(key.startswith("_") for key in grid.mdp.__dict__)  # the numpy operators
    for twin in (pickle.loads(pickle.dumps(grid.mdp)), copy.deepcopy(grid.mdp)):
        assert sorted(twin.__dict__) == ["initial", "probabilities", "successors", "terminal"]
        for name in ("successors", "probabilities", "initial", "terminal"):
            np.testing.assert_array_equal(getattr(twin, name), getattr(grid.mdp, name))
            assert not getattr(twin, name).flags.writeable
        after = mg.expected_visitation(twin, cost, horizon=4)
        np.testing.assert_array_equal(after.state_actions, before.state_actions)


# ------------------------------------------------------------------- bad input (probe 3)


def _complex_chain() -> np.ndarray:
    """A (2 * 1, 2) stacked transition matrix with an imaginary part in row 0."""
    matrix = np.array([[0.0, 1.0], [0.0, 1.0]], dtype=complex)
    matrix[0, 1] = 1 + 5j
    return matrix


def test_from_sparse_refuses_complex_matrices_as_from_dense_does():
    """from_sparse kept the real part with only a ComplexWarning."""
    import warnings

    matrix = _complex_chain()
    with pytest.raises(TypeError, match="P must be real, got complex values"):
        mg.TabularMDP.from_dense(matrix.reshape(2, 1, 2), [1.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TypeError, match=r"^transitions must be real, got complex values"):
            mg.TabularMDP.from_sparse(sp.csr_array(matrix), [1.0, 0.0], n_actions=1)
        with pytest.raises(TypeError, match=r"^transitions\[1\] must be real, got complex values"):
            mg.TabularMDP.from_sparse([sp.csr_array(matrix.real), sp.csr_array(matrix)], [1.0, 0.0])
    # a complex dtype is refused even with zero imaginary parts, as from_dense refuses it
    with pytest.raises(TypeError, match="must be real"):
        mg.TabularMDP.from_sparse(sp.csr_array(matrix.real.astype(complex)), [1, 0], n_actions=1)


@pytest.mark.parametrize(
    ("args", "error", "match"),
    [
        ((-1, 0, 1), ValueError, r"^state == -1, must be a state index in 0\.\.1\.$"),
        ((2, 0, 1), ValueError, r"^state == 2, must be a state index in 0\.\.1\.$"),
        ((0, -1, 1), ValueError, r"^action == -1, must be an action index in 0\.\.1\.$"),
        ((0, 2, 1), ValueError, r"^action == 2, must be an action index in 0\.\.1\.$"),
        ((0, 1, 7), ValueError, r"^next_state == 7, must be a state index in 0\.\.1\.$"),
        ((0, 1, -1), ValueError, r"^next_state == -1, must be a state index in 0\.\.1\.$"),
        ((0.0, 1, 1), TypeError, r"^state must be an integer \(a state index\), got float"),
        ((0, 1.0, 1), TypeError, r"^action must be an integer \(an action index\), got float"),
        ((0, 1, "1"), TypeError, r"^next_state must be an integer \(a state index\), got str"),
        ((True, 1, 1), TypeError, r"^state must be an integer \(a state index\), got bool"),
        ((np.array([0]), 1, 1), TypeError, r"^state must be an integer .* got ndarray"),
    ],
)
def test_transition_probability_checks_its_indices(chain, args, error, match):
    """-1 wrapped around to the last state, an out-of-range next state gave 0.0 and an
    out-of-range state a bare IndexError."""
    with pytest.raises(error, match=match):
        chain.transition_probability(*args)


def test_transition_probability_accepts_numpy_integers(chain):
    assert chain.transition_probability(np.int64(0), np.int32(1), np.uint8(1)) == 1.0
    assert chain.transition_probability(np.array(0), 1, 0) == 0.0


@pytest.mark.parametrize(
    ("successors", "error", "match"),
    [
        (np.full((2, 1, 1), 1e20), ValueError, r"successors\[0, 0, 0\] == 1e\+20 is not one"),
        (np.full((2, 1, 1), 5.0), ValueError, r"successors\[0, 0, 0\] == 5\.0 is not one"),
        (np.full((2, 1, 1), -1.0), ValueError, r"successors\[0, 0, 0\] == -1\.0 is not one"),
        (np.array([[[0.0]], [[np.inf]]]), TypeError, r"successors\[1, 0, 0\] == inf is not"),
        (np.array([[[0.0]], [[np.nan]]]), TypeError, r"successors\[1, 0, 0\] == nan is not"),
        (np.array([[[0.0]], [[0.5]]]), TypeError, r"successors\[1, 0, 0\] == 0\.5 is not one"),
        (np.array([[["0"]], [["1"]]]), TypeError, r", got an array of dtype <U1"),
        (np.array([[[0j]], [[1j]]]), TypeError, r", got an array of dtype complex"),
        (np.array([[[0]], [["a"]]], dtype=object), TypeError, r"got an array of dtype object"),
        (np.array([[[0]], [[2]]]), ValueError, r"successors\[1, 0, 0\] == 2 is not one"),
    ],
)
def test_bad_successors_are_named_without_warnings(successors, error, match):
    """1e20 was reported as -9223372036854775808 after a cast warning, inf raised a
    RuntimeWarning before the TypeError, and strings reached a numpy ufunc error."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(
            error, match=r"^successors must hold integer state indices in 0\.\.1.*" + match
        ):
            mg.TabularMDP(successors, np.ones((2, 1, 1)), [1.0, 0.0])


def test_whole_float_and_boolean_successors_are_indices():
    for successors in (np.array([[[0.0]], [[1.0]]]), np.array([[[False]], [[True]]])):
        mdp = mg.TabularMDP(successors, np.ones((2, 1, 1)), [1.0, 0.0])
        assert mdp.successors.tolist() == [[[0]], [[1]]]
    mdp = mg.TabularMDP(np.array([[[0]], [[1]]], dtype=object), np.ones((2, 1, 1)), [1, 0])
    assert mdp.successors.tolist() == [[[0]], [[1]]]


# ------------------------------------------- from_sparse: items scipy would report itself
@pytest.mark.parametrize(
    "item, error, match",
    [
        (None, TypeError, r"^transitions\[1\] must be a scipy sparse matrix \(or a 2-D"),
        ("ab", TypeError, r"^transitions\[1\] must be a scipy sparse matrix"),
        (np.eye(2).astype(object), TypeError, r"^transitions\[1\] must hold numeric .*object"),
        (np.eye(2).astype(str), TypeError, r"^transitions\[1\] must hold numeric .*<U"),
        (
            [["1", "0"], ["0", "1"]],
            TypeError,
            r"^transitions\[1\] must be a numeric array, got text",
        ),
        (np.ones((2, 2, 2)) / 2, ValueError, r"^transitions\[1\] has shape \(2, 2, 2\), expected"),
    ],
)
def test_from_sparse_names_a_bad_item_of_the_sequence(item, error, match):
    with pytest.raises(error, match=match):
        mg.TabularMDP.from_sparse([np.eye(2), item], [1.0, 0.0])


def test_from_sparse_refuses_a_string_for_transitions():
    with pytest.raises(TypeError, match=r"^transitions must be a scipy sparse matrix or a seq"):
        mg.TabularMDP.from_sparse("ab", [1.0, 0.0])


def test_from_sparse_reads_dense_float16_items_to_their_own_precision():
    """Dense float16 (which scipy.sparse does not hold) rows within 8 eps of 1."""
    row = np.array([[0.3333, 0.6667], [0.0, 1.0]], dtype=np.float16)
    mdp = mg.TabularMDP.from_sparse([row, np.eye(2, dtype=np.float16)], [1.0, 0.0])
    np.testing.assert_allclose(mdp.to_dense()[0, 0], row[0] / row[0].astype(float).sum())
    assert mdp.probabilities.sum(axis=-1) == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("form", ["stacked", "sequence"])
def test_from_sparse_names_a_column_index_beyond_the_shape(form):
    """A csr built from raw (data, indices, indptr) is not checked by scipy: the index 7
    was reported as ``successors[2, 0, 0] == 7``, an internal array."""
    indices = np.array([0, 1, 7, 0, 1, 2])
    if form == "stacked":
        bad = sp.csr_array((np.ones(6), indices, np.arange(7)), shape=(6, 3))
        match = (
            r"^transitions: row 2 \(state 1, action 0\) has an entry in column 7, outside 0\.\.2"
        )
        with pytest.raises(ValueError, match=match):
            mg.TabularMDP.from_sparse(bad, [1.0, 0.0, 0.0], n_actions=2)
    else:
        bad = sp.csr_array((np.ones(3), indices[:3], np.arange(4)), shape=(3, 3))
        with pytest.raises(ValueError, match=r"^transitions\[1\]: row 2 has an entry in column 7"):
            mg.TabularMDP.from_sparse([sp.eye_array(3), bad], [1.0, 0.0, 0.0])
