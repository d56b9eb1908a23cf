"""Demonstration sets: JSON/CSV round trips, action inference and validation messages."""

from __future__ import annotations

import json

import numpy as np
import pytest

import maxent_grid as mg

MAP = """
S..#
.w..
...G
"""


@pytest.fixture
def grid():
    return mg.GridWorld.from_text(MAP, terrain_names={"w": "water"})


@pytest.fixture
def demos(grid):
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=8)
    return mg.sample_trajectories(grid.mdp, sol, 12, rng=3)


@pytest.mark.parametrize("suffix", [".json", ".csv"])
@pytest.mark.parametrize("with_grid", [True, False])
def test_round_trip(tmp_path, grid, demos, suffix, with_grid):
    path = tmp_path / f"demos{suffix}"
    mg.save_demonstrations(path, demos, grid=grid if with_grid else None)
    loaded = mg.load_demonstrations(path, grid if with_grid else grid.mdp)
    assert len(loaded) == len(demos)
    assert all(a == b for a, b in zip(loaded, demos, strict=True))


def test_metadata_and_map_name_survive(tmp_path, grid, demos):
    path = tmp_path / "d.json"
    mg.save_demonstrations(path, demos, grid=grid, map_name="tiny", metadata={"weights": [1, 2]})
    loaded = mg.load_demonstrations(path, grid)
    assert loaded.map_name == "tiny"
    assert loaded.metadata == {"weights": [1, 2]}


def test_actions_are_inferred_when_unique(tmp_path, grid):
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"trajectories": [{"cells": [[0, 0], [0, 1], [1, 1], [2, 1]]}]}))
    (xi,) = mg.load_demonstrations(path, grid)
    assert xi.actions.tolist() == [1, 2, 2]  # right, down, down


def test_ambiguous_action_is_required(tmp_path, grid):
    # (0, 0) -> (0, 0): both "up" and "left" bump into the edge and stay put.
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"trajectories": [{"cells": [[0, 0], [0, 0]]}]}))
    with pytest.raises(ValueError, match=r"demonstration 0, step 0: the action is ambiguous"):
        mg.load_demonstrations(path, grid)
    path.write_text(json.dumps({"trajectories": [{"cells": [[0, 0], [0, 0]], "actions": [0]}]}))
    assert mg.load_demonstrations(path, grid)[0].actions.tolist() == [0]


def test_impossible_steps_name_demonstration_and_step(tmp_path, grid):
    path = tmp_path / "d.json"
    good = {"cells": [[0, 0], [0, 1]]}
    jump = {"cells": [[0, 0], [0, 1], [2, 2]]}
    path.write_text(json.dumps({"trajectories": [good, jump]}))
    with pytest.raises(ValueError, match=r"demonstration 1, step 1: no action moves"):
        mg.load_demonstrations(path, grid)
    wall = {"cells": [[0, 2], [0, 3]]}
    path.write_text(json.dumps({"trajectories": [wall]}))
    with pytest.raises(ValueError, match=r"demonstration 0, step 1: cell \(0, 3\) is a wall"):
        mg.load_demonstrations(path, grid)
    off = {"cells": [[0, 0], [-1, 0]]}
    path.write_text(json.dumps({"trajectories": [off]}))
    with pytest.raises(ValueError, match=r"demonstration 0, step 1: cell \(-1, 0\) is off"):
        mg.load_demonstrations(path, grid)
    wrong_action = {"cells": [[0, 0], [0, 1]], "actions": [2]}
    path.write_text(json.dumps({"trajectories": [wrong_action]}))
    with pytest.raises(ValueError, match=r"demonstration 0, step 0 moves .* probability 0"):
        mg.load_demonstrations(path, grid)


def test_csv_errors(tmp_path, grid):
    path = tmp_path / "d.csv"
    path.write_text("demo,t,row,col,action\n0,0,0,0,1\n0,1,0,1,\n1,0,0,0,\n1,1,2,2,\n")
    with pytest.raises(ValueError, match=r"demonstration 1 \(demo '1'\), step 0: no action"):
        mg.load_demonstrations(path, grid)
    path.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="is not a demonstration set"):
        mg.load_demonstrations(path, grid)


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("not json", "invalid JSON"),
        ('{"foo": 1}', "no 'trajectories' list"),
        ('{"trajectories": []}', "holds no demonstrations"),
        ('{"format": "other", "trajectories": [{"states": [0]}]}', "has format"),
        ('{"trajectories": [{"states": [0, 99]}]}', "state 99 .* out of range"),
    ],
)
def test_not_a_demonstration_set(tmp_path, grid, content, match):
    path = tmp_path / "d.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        mg.load_demonstrations(path, grid)


def test_failed_save_leaves_no_file(tmp_path, grid, demos):
    path = tmp_path / "d.json"
    with pytest.raises(ValueError, match="JSON-serialisable"):
        mg.save_demonstrations(path, demos, metadata={"x": object()})
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(ValueError, match=r"must end in \.json or \.csv"):
        mg.save_demonstrations(tmp_path / "d.txt", demos)
    assert list(tmp_path.iterdir()) == []


def test_infer_actions_directly(grid):
    s = [grid.state_of(0, 0), grid.state_of(1, 0), grid.state_of(2, 0)]
    np.testing.assert_array_equal(mg.infer_actions(grid.mdp, s), [2, 2])


@pytest.mark.parametrize("name", mg.list_example_demonstrations())
def test_example_sets_load_and_match_their_true_cost(name):
    grid, demos = mg.load_example_demonstrations(name)
    meta = demos.metadata
    assert {"true_weights", "horizon", "temperature", "seed"} <= set(meta)
    weights = np.zeros(len(grid.feature_names))
    for key, value in meta["true_weights"].items():
        weights[grid.feature_names.index(key)] = value
    goal = np.where(grid.mdp.terminal, 0.0, np.inf) if meta["goal_enforced"] else None
    _, grad = mg.maxent_loss_and_gradient(
        grid.mdp,
        grid.features,
        list(demos),
        weights,
        horizon=meta["horizon"],
        temperature=meta["temperature"],
        terminal_cost=goal,
    )
    # sampled from the true model: the moment gap is sampling noise, O(1/sqrt(N))
    assert (
        np.abs(grad * meta["temperature"]).max()
        < 6.0 / np.sqrt(len(demos)) * meta["horizon"] ** 0.5
    )


def test_unknown_example_set():
    with pytest.raises(ValueError, match="unknown example set"):
        mg.load_example_demonstrations("nope")


# ------------------------------------------------------ review probe (session 7)
def _classroom_file(tmp_path, **changes):
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=12)
    path = tmp_path / "demos.json"
    mg.save_demonstrations(path, mg.sample_trajectories(grid.mdp, sol, 3, rng=0), grid=grid)
    document = json.loads(path.read_text())
    document.update(changes)
    path.write_text(json.dumps(document))
    return grid, path


def test_a_file_of_another_map_is_not_read_into_this_one(tmp_path):
    """Its cells happened to be legal states of four-rooms and were read as such."""
    _, path = _classroom_file(tmp_path)
    with pytest.raises(ValueError, match="holds demonstrations of map 'classroom', not of"):
        mg.load_demonstrations(path, mg.load_map("four-rooms"))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        (dict(version=2), "has version 2; this maxent_grid reads version 1"),
        (dict(version="x"), "has version 'x'"),
        (dict(map=123), "names its map 123; a map name is a string"),
        (dict(metadata=None), "has metadata None; metadata is a JSON object"),
        (dict(metadata="hello"), "has metadata 'hello'"),
    ],
)
def test_malformed_headers_are_named(tmp_path, changes, match):
    grid, path = _classroom_file(tmp_path, **changes)
    with pytest.raises(ValueError, match=match):
        mg.load_demonstrations(path, grid)


def test_save_checks_what_it_writes(tmp_path):
    """An impossible trajectory used to be saved, and then the file could not be loaded;
    metadata with NaN was written as the non-standard token NaN; metadata given for a CSV
    file was dropped without a word."""
    grid = mg.load_map("classroom")
    with pytest.raises(ValueError, match="demonstration 0"):
        mg.save_demonstrations(tmp_path / "x.json", [mg.Trajectory([0, 5], [1])], grid=grid)
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=12)
    demos = mg.sample_trajectories(grid.mdp, sol, 2, rng=0)
    with pytest.raises(ValueError, match="metadata is not JSON-serialisable"):
        mg.save_demonstrations(tmp_path / "x.json", demos, grid=grid, metadata={"x": np.nan})
    with pytest.raises(ValueError, match="a .csv demonstration file holds trajectories only"):
        mg.save_demonstrations(tmp_path / "x.csv", demos, grid=grid, metadata={"seed": 1})
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ({"cells": [[0, 0], [0, 1, 2]]}, r"'cells' must be a non-empty list of \[row, col\]"),
        ({"cells": [[0, 0], [0, True]]}, "'cells' must hold integers, found True"),
        ({"cells": [[0, 0], [0, 1]], "actions": [True]}, "'actions' must hold integers"),
        ({"cells": [[0, 0], [0, 1]], "actions": [1.0]}, "'actions' must hold integers"),
        ({"cells": [[0, 0], [0, 1]], "actions": "1"}, "'actions' must be a list of integers"),
        ({"cells": [[0, 0], [0, 1]], "states": [0, 1]}, "both 'cells' and 'states'"),
        ({"states": [False, 1]}, "'states' must hold integers, found False"),
        ({"states": [2**70, 1]}, "too large for int64"),
    ],
)
def test_json_entries_are_checked_item_by_item(tmp_path, grid, entry, match):
    """JSON ``true`` used to be read as action 1, a ragged list got numpy's message and an
    entry with both ``cells`` and ``states`` silently ignored ``states``."""
    path = tmp_path / "d.json"
    path.write_text(json.dumps({"trajectories": [entry]}))
    with pytest.raises(ValueError, match=match):
        mg.load_demonstrations(path, grid)


@pytest.mark.parametrize(
    ("times", "match"),
    [("0,2", "line 3: t = 2 where 1 comes next"), ("0,0", "line 3: t = 0 where 1 comes next")],
)
def test_csv_time_steps_must_run_without_gaps_or_repeats(tmp_path, grid, times, match):
    first, second = times.split(",")
    path = tmp_path / "d.csv"
    path.write_text(f"demo,t,row,col\n0,{first},0,0\n0,{second},0,1\n")
    with pytest.raises(ValueError, match=match):
        mg.load_demonstrations(path, grid)
    path.write_text("demo,t,row,col\n0,1,0,1\n0,0,0,0\n")  # out of order is fine: sorted by t
    assert mg.load_demonstrations(path, grid)[0].states.tolist() == [0, 1]


def test_unreadable_files_and_directories_are_named(tmp_path, grid, demos, monkeypatch):
    """A PermissionError used to escape as a traceback (exit 1 from the CLI)."""
    path = tmp_path / "d.json"
    mg.save_demonstrations(path, demos, grid=grid)
    with pytest.raises(ValueError, match="is a directory, not a file"):
        mg.load_demonstrations(tmp_path, grid)

    def refuse(self, *args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(type(path), "read_text", refuse)
    with pytest.raises(ValueError, match=r"cannot read demonstration file .*d\.json.*denied"):
        mg.load_demonstrations(path, grid)


def test_a_csv_with_cells_and_states_is_refused(tmp_path, grid):
    """JSON refuses an entry with both; the CSV used the cells and ignored the states."""
    path = tmp_path / "d.csv"
    path.write_text("demo,t,row,col,state\n0,0,0,0,5\n0,1,0,1,6\n")
    with pytest.raises(ValueError, match="has both 'row','col' and 'state' columns"):
        mg.load_demonstrations(path, grid)


# ------------------------------------------------------ review probe 2
def _saved_csv(tmp_path, grid, demos, with_grid=True):
    path = tmp_path / "full.csv"
    mg.save_demonstrations(path, demos, grid=grid if with_grid else None)
    return path.read_text().splitlines(keepends=True)


@pytest.mark.parametrize("with_grid", [True, False])
def test_a_csv_cut_off_inside_a_demonstration_is_refused(tmp_path, grid, demos, with_grid):
    """The file stopped after a row that still had an action, and loaded as a shorter
    demonstration without a word."""
    lines = _saved_csv(tmp_path, grid, demos, with_grid)
    assert len(demos[0]) >= 3
    path = tmp_path / "cut.csv"
    path.write_text("".join(lines[:3]))  # the header and two rows of demonstration 0
    world = grid if with_grid else grid.mdp
    message = (
        r"^demonstration 0 \(demo '0'\) in '.*cut\.csv' looks truncated: its last row "
        r"\(line 3\) has action '\d', but a demonstration's last state has no action"
    )
    with pytest.raises(ValueError, match=message):
        mg.load_demonstrations(path, world)
    # cut after the complete demonstration 0: a whole (shorter) set, no error
    path.write_text("".join(lines[: len(demos[0]) + 2]))
    (only,) = mg.load_demonstrations(path, world)
    assert only == demos[0]


def test_the_last_row_of_any_demonstration_takes_no_action(tmp_path, grid):
    path = tmp_path / "d.csv"
    path.write_text("demo,t,row,col,action\n0,0,0,0,1\n0,1,0,1,\n1,0,0,0,1\n1,1,0,1,2\n")
    with pytest.raises(ValueError, match=r"demonstration 1 \(demo '1'\) .* looks truncated"):
        mg.load_demonstrations(path, grid)
    path.write_text("demo,t,row,col,action\n0,0,0,0,1\n0,1,0,1, \n")  # a blank is no action
    assert mg.load_demonstrations(path, grid)[0].actions.tolist() == [1]


@pytest.mark.parametrize(
    ("header", "row", "match"),
    [
        ("demo,state", "0,99999999999999999999999", r"column 'state' holds 999+, beyond int64"),
        ("demo,state", "0,-99999999999999999999999", r"column 'state' holds -999+, beyond"),
        ("demo,state", "0," + "9" * 5000, r"column 'state' holds '9{12}\.\.\.', beyond"),
        ("demo,row,col", "0,0,99999999999999999999999", r"column 'col' holds 999+, beyond"),
        ("demo,state", "0,x", r"column 'state' holds 'x', not an integer"),
        ("demo,row,col", "0,1.0,0", r"column 'row' holds '1.0', not an integer"),
        ("demo,row,col", "0,0", r"no 'col' field \(the row has too few fields\)"),
    ],
)
def test_csv_values_are_checked_and_named_by_line(tmp_path, grid, header, row, match):
    """A state id beyond int64 raised OverflowError (and the CLI printed a traceback)."""
    path = tmp_path / "d.csv"
    path.write_text(f"{header}\n{row}\n")
    match = match.replace("beyond int64", "beyond the int64 range")
    with pytest.raises(ValueError, match=r"^demonstration 0 \(demo '0'\), line 2: " + match):
        mg.load_demonstrations(path, grid)


@pytest.mark.parametrize(
    ("name", "content", "match"),
    [
        (
            "d.csv",
            "demo,state\n0," + "1" * 200_000 + "\n",
            r"d\.csv' is not a readable CSV file: field larger",
        ),
        ("d.json", '{"trajectories": ' + "[" * 100_000 + "]" * 100_000 + "}", "unreadable"),
        ("d.json", '{"trajectories": [{"states": [' + "9" * 5000 + "]}]}", "unreadable JSON"),
    ],
    ids=["csv field too large", "json nested too deep", "json integer too long"],
)
def test_what_the_parsers_raise_becomes_a_value_error(tmp_path, grid, name, content, match):
    """csv.Error and RecursionError escaped the loader (a traceback from the CLI)."""
    path = tmp_path / name
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        mg.load_demonstrations(path, grid)


def test_a_path_the_file_system_refuses_is_a_value_error(tmp_path, grid):
    with pytest.raises(ValueError, match="cannot read demonstration file .*File name too long"):
        mg.load_demonstrations(tmp_path / ("x" * 5000 + ".json"), grid)


@pytest.mark.parametrize("suffix", [".json", ".csv"])
@pytest.mark.parametrize("map_name", [3, ["classroom"], b"classroom", True])
def test_a_map_name_that_is_not_a_string_is_refused_before_writing(tmp_path, suffix, map_name):
    """``map_name=3`` was written, and load_demonstrations then refused the file."""
    with pytest.raises(TypeError, match=r"^map_name must be a str or None, got "):
        mg.save_demonstrations(
            tmp_path / f"d{suffix}", [mg.Trajectory([0, 1], [1])], map_name=map_name
        )
    assert list(tmp_path.iterdir()) == []
    tiny = mg.DemonstrationSet((mg.Trajectory([0, 1], [1]),), map_name="tiny")
    with pytest.raises(TypeError, match=r"^map_name must be a str or None, got 0\."):
        mg.save_demonstrations(tmp_path / f"d{suffix}", tiny, map_name=0)  # not falsy "none"
    # a set built by hand is checked by its constructor, with the same message
    with pytest.raises(TypeError, match=r"^map_name must be a str or None, got "):
        mg.DemonstrationSet((mg.Trajectory([0, 1], [1]),), map_name=map_name)
    assert list(tmp_path.iterdir()) == []
    path = tmp_path / "d.json"
    mg.save_demonstrations(path, [mg.Trajectory([0, 1], [1])], map_name="tiny")
    assert mg.load_demonstrations(path, mg.GridWorld.from_text("S.G").mdp).map_name == "tiny"


@pytest.mark.parametrize("suffix", [".json", ".csv"])
def test_save_takes_a_single_trajectory(tmp_path, grid, demos, suffix):
    path = tmp_path / f"one{suffix}"
    mg.save_demonstrations(path, demos[0], grid=grid)
    (loaded,) = mg.load_demonstrations(path, grid)
    assert loaded == demos[0]


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(trajectories=[]), ValueError, "trajectories is empty"),
        (dict(trajectories=[[0, 1]]), TypeError, r"trajectories\[0\] must be a Trajectory"),
        (dict(trajectories="01"), TypeError, "trajectories must be a Trajectory or a sequence"),
        (dict(metadata=[("seed", 1)]), TypeError, "metadata must be a mapping"),
        (dict(metadata="seed"), TypeError, "metadata must be a mapping"),
        (dict(grid="S.G"), TypeError, "grid must be a GridWorld or None, got str"),
    ],
)
def test_save_names_what_it_refuses(tmp_path, kwargs, error, match):
    arguments = {"trajectories": [mg.Trajectory([0, 1], [1])], **kwargs}
    with pytest.raises(error, match=match):
        mg.save_demonstrations(tmp_path / "d.json", arguments.pop("trajectories"), **arguments)
    assert list(tmp_path.iterdir()) == []


def test_save_takes_any_iterable_of_trajectories_as_before(tmp_path):
    """A generator or a dict's values were saved (the trajectories were listed first); the
    stricter checks of session 10 refused them for a while."""
    grid = mg.GridWorld.from_text("S..\n..G")
    demos = [mg.Trajectory([0, 1, 2], [1, 1]), mg.Trajectory([0, 3], [2])]
    path = tmp_path / "g.json"
    mg.save_demonstrations(path, (xi for xi in demos), grid=grid)
    assert [list(xi.states) for xi in mg.load_demonstrations(path, grid)] == [[0, 1, 2], [0, 3]]
    mg.save_demonstrations(path, {"a": demos[0]}.values(), grid=grid)
    assert len(mg.load_demonstrations(path, grid)) == 1


def test_numpy_numbers_in_metadata_are_saved_as_json_numbers(tmp_path):
    """A seed drawn as np.int64 or weights kept as an array made the metadata 'not
    JSON-serialisable'; NaN stays refused (strict JSON)."""
    grid = mg.GridWorld.from_text("S..\n..G")
    demos = [mg.Trajectory([0, 1, 2], [1, 1])]
    path = tmp_path / "meta.json"
    metadata = {"seed": np.int64(3), "weights": np.array([1.0, 2.5]), "ok": np.bool_(True)}
    mg.save_demonstrations(path, demos, grid=grid, metadata=metadata)
    loaded = mg.load_demonstrations(path, grid).metadata
    assert loaded == {"seed": 3, "weights": [1.0, 2.5], "ok": True}
    with pytest.raises(ValueError, match="metadata is not JSON-serialisable"):
        mg.save_demonstrations(path, demos, grid=grid, metadata={"w": np.array([np.nan])})
    with pytest.raises(ValueError, match="metadata is not JSON-serialisable"):
        mg.save_demonstrations(path, demos, grid=grid, metadata={"f": object()})
    assert mg.load_demonstrations(path, grid).metadata["seed"] == 3  # the file is intact


# ------------------------------------------------- DemonstrationSet checks its arguments
XI = mg.Trajectory([0, 1], [1])


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(trajectories=[[0, 1, 2]]), TypeError, r"^trajectories\[0\] must be a Trajectory"),
        (dict(trajectories="xi"), TypeError, r"^trajectories must be a Trajectory or a seq"),
        (dict(trajectories=()), ValueError, r"^trajectories is empty"),
        (dict(trajectories=(XI,), map_name=123), TypeError, r"^map_name must be a str or None"),
        (dict(trajectories=(XI,), metadata=[1, 2]), TypeError, r"^metadata must be a mapping"),
        (dict(trajectories=(XI,), metadata="seed"), TypeError, r"^metadata must be a mapping"),
    ],
)
def test_demonstration_set_refuses_what_it_cannot_hold(kwargs, error, match):
    with pytest.raises(error, match=match):
        mg.DemonstrationSet(**kwargs)


@pytest.mark.parametrize(
    "given", [(XI,), [XI], (xi for xi in [XI]), XI], ids=["tuple", "list", "generator", "one"]
)
def test_demonstration_set_stores_a_tuple_of_trajectories(given):
    """A generator was stored as given (and emptied by the first pass over it)."""
    demos = mg.DemonstrationSet(given)
    assert demos.trajectories == (XI,) and list(demos) == [XI] == list(demos)


class _OnlyIterable:
    """An iterable that is neither a Sequence nor an Iterator."""

    def __init__(self, items):
        self.items = list(items)

    def __iter__(self):
        return iter(self.items)


@pytest.mark.parametrize(
    "make",
    [lambda xs: {i: xi for i, xi in enumerate(xs)}.values(), _OnlyIterable],
    ids=["dict-values", "custom-iterable"],
)
def test_demonstration_set_accepts_any_iterable_of_trajectories(make):
    """Only a Sequence or an Iterator was accepted: dict.values() was a TypeError, although
    the docstring says "iterable of Trajectory"."""
    other = mg.Trajectory([0, 1, 2], [1, 1])
    demos = mg.DemonstrationSet(make([XI, other]))
    assert demos.trajectories == (XI, other) and list(demos) == [XI, other]


def test_demonstration_set_refuses_a_mapping_which_iterates_over_its_keys():
    with pytest.raises(TypeError, match=r"^trajectories must be a Trajectory or an iterable of "):
        mg.DemonstrationSet({"a": XI})
    with pytest.raises(TypeError, match=r"^trajectories\[0\] must be a Trajectory, got int"):
        mg.DemonstrationSet({0, 1})


def test_demonstration_set_keeps_its_own_copy_of_the_metadata():
    """The caller's dict was kept: changing it changed the set."""
    metadata = {"weights": [1.0, 2.0], "truth": np.array([3.0])}
    demos = mg.DemonstrationSet((XI,), metadata=metadata)
    metadata["weights"].append(9.0)
    metadata["extra"] = 1
    metadata["truth"][0] = -1.0
    assert demos.metadata == {"weights": [1.0, 2.0], "truth": demos.metadata["truth"]}
    assert demos.metadata["truth"].tolist() == [3.0]
    assert not demos.metadata["truth"].flags.writeable
    assert mg.DemonstrationSet((XI,), metadata=None).metadata == {}
