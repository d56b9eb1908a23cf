"""Frozen results stay frozen through pickle and deep copy.

The result dataclasses hold read-only arrays, but an unpickled (or deep-copied) array was
writeable: ``pickle.loads(pickle.dumps(solution)).policy[0, 0, 0] = 99`` went through.
Every result class now re-freezes its arrays on unpickling
(:class:`maxent_grid._validation.FrozenArrays`), also those inside tuples, lists and dicts.
"""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np
import pytest

import maxent_grid as mg

GRID = mg.GridWorld.from_text("S..\n.#G")
COST = GRID.cost({"step_length": 1.0})
SOLUTION = mg.soft_value_iteration(GRID.mdp, COST, horizon=3)


def _results() -> dict[str, object]:
    stationary = mg.soft_value_iteration(GRID.mdp, COST, horizon=None, discount=0.9)
    return {
        "SoftSolution": SOLUTION,
        "SoftSolution-stationary": stationary,
        "Visitation": mg.forward_visitation(GRID.mdp, SOLUTION),
        "Visitation-occupancy": mg.forward_visitation(GRID.mdp, stationary.policy, discount=0.9),
        "ExpectedVisitation": mg.expected_visitation(GRID.mdp, COST, horizon=3),
        "Trajectory": mg.Trajectory([0, 1, 2], [1, 1]),
        "DemonstrationSet": mg.DemonstrationSet(
            (mg.Trajectory([0, 1, 2], [1, 1]),),
            map_name="tiny",
            metadata={"weights": np.array([1.0, 2.0]), "nested": [np.zeros(2)]},
        ),
    }


RESULTS = _results()
ROUND_TRIPS = {
    "pickle": lambda obj: pickle.loads(pickle.dumps(obj)),
    "deepcopy": copy.deepcopy,
}


def _arrays(value, where: str):
    """Every ndarray in ``value`` (also inside tuples, lists, dicts and Trajectory)."""
    if isinstance(value, np.ndarray):
        yield where, value
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            yield from _arrays(item, f"{where}[{i}]")
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _arrays(item, f"{where}[{key!r}]")
    elif dataclasses.is_dataclass(value):
        for field in dataclasses.fields(value):
            yield from _arrays(getattr(value, field.name), f"{where}.{field.name}")


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return isinstance(b, np.ndarray) and a.dtype == b.dtype and np.array_equal(a, b, True)
    if isinstance(a, list | tuple):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if dataclasses.is_dataclass(a):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    return a == b


def test_no_result_class_has_a_field_the_pickle_would_drop():
    """FrozenArrays leaves out attributes named ``_...`` (caches): no real field may be."""
    for obj in RESULTS.values():
        assert not [f.name for f in dataclasses.fields(obj) if f.name.startswith("_")]


@pytest.mark.parametrize("how", ROUND_TRIPS)
@pytest.mark.parametrize("kind", RESULTS)
def test_round_trip_keeps_values_and_read_only_arrays(kind, how):
    original = RESULTS[kind]
    copied = ROUND_TRIPS[how](original)
    assert type(copied) is type(original)
    assert _same(copied, original)
    arrays = list(_arrays(copied, kind))
    assert arrays
    for where, array in arrays:
        assert not array.flags.writeable, where
        with pytest.raises(ValueError, match="read-only"):
            array[(0,) * array.ndim] = 99


def test_an_unpickled_solution_is_not_written_into():
    """The probe's case, as it was reported."""
    solution = pickle.loads(pickle.dumps(SOLUTION))
    with pytest.raises(ValueError, match="read-only"):
        solution.policy[0, 0, 0] = 99
    assert solution.log_partition.tolist() == SOLUTION.log_partition.tolist()


def test_an_unpickled_expected_visitation_still_acts_as_its_array():
    ev = copy.deepcopy(RESULTS["ExpectedVisitation"])
    assert ev.shape == ev.state_actions.shape
    np.testing.assert_array_equal(np.asarray(ev) * 2, ev * 2)
    with pytest.raises(AttributeError):
        _ = ev._no_such_attribute


def test_an_unpickled_demonstration_set_is_a_sequence_of_frozen_trajectories():
    demos = pickle.loads(pickle.dumps(RESULTS["DemonstrationSet"]))
    assert len(demos) == 1 and demos[0] == mg.Trajectory([0, 1, 2], [1, 1])
    assert demos.map_name == "tiny"
    with pytest.raises(ValueError, match="read-only"):
        demos[0].states[0] = 5
