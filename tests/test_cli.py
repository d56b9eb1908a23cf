"""End-to-end tests of the ``maxent-grid`` command line.

The slow part is starting Python, so the rendering commands run once per module, in
parallel, and the tests inspect their results; error cases stop before matplotlib loads.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from conftest import FakeTerminal

import maxent_grid as mg
from maxent_grid import cli

SCRIPT = shutil.which("maxent-grid")
INVOCATIONS = {
    "script": [SCRIPT] if SCRIPT else None,
    "module": [sys.executable, "-m", "maxent_grid"],
}
ERROR_PREFIX = "maxent-grid: error: "
#: Small renders keep the tests fast: 8 x 5 inches at 50 dpi is 400 x 250 pixels.
SMALL = ["--dpi", "50", "--figsize", "8,5"]
VIRIDIS_TOP = np.array([253, 231, 37])  # viridis(1.0): the hottest colour
WALL_RGB = np.array([60, 60, 60])  # maxent_grid.plot.WALL_COLOR "#3c3c3c"


def run(invocation: str, *args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    command = INVOCATIONS[invocation]
    if command is None:
        pytest.fail("the console script 'maxent-grid' is not installed (pip install -e .)")
    return subprocess.run(
        [*command, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.fixture(scope="module")
def renders(tmp_path_factory):
    """Run every rendering command once, two at a time; map name -> (result, output path)."""
    out = tmp_path_factory.mktemp("renders")
    jobs = {
        "png-script": ("script", "render", *SMALL, "-o", out / "script.png"),
        "png-module": ("module", "render", *SMALL, "-o", out / "module.png"),
        "svg-1": ("script", "render", "classroom", "--policy", "-o", out / "one.svg"),
        "svg-2": ("script", "render", "classroom", "--policy", "-o", out / "two.svg"),
        "pdf-1": ("module", "render", "four-rooms", "--log", "-o", out / "one.pdf"),
        "pdf-2": ("module", "render", "four-rooms", "--log", "-o", out / "two.pdf"),
        "maps": ("script", "maps"),
    }
    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        futures = {name: pool.submit(run, *job) for name, job in jobs.items()}
        results = {name: future.result() for name, future in futures.items()}
    paths = {name: Path(job[-1]) for name, job in jobs.items() if name != "maps"}
    return {name: (results[name], paths.get(name)) for name in jobs}


def shortest_moves(grid, initial=None):
    """Moves from the farthest start to the goal, by hard-min value iteration with unit step
    costs."""
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    sol = mg.soft_value_iteration(
        grid.mdp, np.ones(grid.n_states), horizon=grid.n_states, temperature=0.0,
        terminal_cost=terminal_cost,
    )  # fmt: skip
    starts = (grid.mdp.initial if initial is None else initial) > 0
    return int(round(float(sol.values[0][starts].max())))


def reference_visits(grid):
    """Expected visits with the documented ``render`` defaults (goal enforced, horizon twice
    the shortest start-goal path)."""
    weights = {"step_length": 1.0, **{n: 0.5 for n in grid.terrain_names if n != "free"}}
    horizon = 2 * shortest_moves(grid)
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    return mg.expected_visitation(
        grid.mdp, grid.cost(weights), horizon=horizon, terminal_cost=terminal_cost
    ).states


def map_box(pixels):
    """Pixel bounding box ``(top, bottom, left, right)`` of the map: its outer wall ring."""
    wall = np.all(np.abs(pixels[..., :3].astype(int) - WALL_RGB) <= 2, axis=-1)
    rows = np.flatnonzero(wall.sum(axis=1) >= 0.5 * wall.sum(axis=1).max())
    cols = np.flatnonzero(wall.sum(axis=0) >= 0.5 * wall.sum(axis=0).max())
    return rows.min(), rows.max(), cols.min(), cols.max()


# -------------------------------------------------------------------------- render
@pytest.mark.parametrize("invocation", ["script", "module"])
def test_render_default_map_png(renders, invocation):
    from PIL import Image

    result, path = renders[f"png-{invocation}"]
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    summary = result.stdout.strip().splitlines()
    assert len(summary) == 1
    horizon = 2 * shortest_moves(mg.load_map("campus"))
    assert horizon == 90  # the campus start is 45 moves from the goal
    assert "campus" in summary[0] and "19x32" in summary[0] and f"horizon {horizon}," in summary[0]
    assert str(path) in summary[0]
    with Image.open(path) as png:
        assert png.format == "PNG"
        assert png.size == (400, 250)
        pixels = np.asarray(png.convert("RGB"))
    assert len(np.unique(pixels.reshape(-1, 3), axis=0)) > 50  # not blank


def test_render_hot_pixels_lie_where_the_visits_are(renders):
    from PIL import Image

    _, path = renders["png-script"]
    with Image.open(path) as png:
        pixels = np.asarray(png.convert("RGB")).astype(int)
    grid = mg.load_map(mg.DEFAULT_MAP)
    visits = reference_visits(grid)
    top, bottom, left, right = map_box(pixels)
    n_rows, n_cols = grid.shape
    # The wall ring spans the whole map, so the box is the map's extent in pixels.
    assert (right - left + 1) / n_cols == pytest.approx((bottom - top + 1) / n_rows, rel=0.05)
    inside = pixels[top : bottom + 1, left : right + 1]
    hot = np.argwhere(np.abs(inside - VIRIDIS_TOP).sum(axis=-1) < 60)
    assert hot.shape[0] > 10
    # Position of each hot pixel in cell units; the layers may snap to pixels 1 px apart,
    # so judge the cell of pixels away from the cell borders only.
    position = (hot + 0.5) * np.array([n_rows / (bottom - top + 1), n_cols / (right - left + 1)])
    cells = np.floor(position).astype(int)
    interior = np.all(np.abs(position - cells - 0.5) < 0.35, axis=1)
    values = grid.to_grid(visits)[cells[interior, 0], cells[interior, 1]]
    assert values.size > 5
    assert np.all(values >= 0.8 * visits.max())
    # The brightest region is the start cell, where the expected visits peak.
    start = int(grid.start_states[0])
    assert int(np.argmax(visits)) == start
    centre = position.mean(axis=0)
    np.testing.assert_allclose(centre, np.array(grid.cell_of(start)) + 0.5, atol=0.25)


def test_repeat_renders_are_byte_identical(renders):
    for first, second in (("png-script", "png-module"), ("svg-1", "svg-2"), ("pdf-1", "pdf-2")):
        for name in (first, second):
            assert renders[name][0].returncode == 0, renders[name][0].stderr
        assert renders[first][1].read_bytes() == renders[second][1].read_bytes(), first


def test_render_svg_and_pdf(renders):
    svg = renders["svg-1"][1].read_text(encoding="utf-8")
    assert svg.startswith("<?xml") and "<svg" in svg and "</svg>" in svg
    assert "<dc:date>" not in svg
    pdf = renders["pdf-1"][1].read_bytes()
    assert pdf.startswith(b"%PDF-") and b"%%EOF" in pdf[-32:]
    assert b"CreationDate" not in pdf
    for name in ("svg-1", "pdf-1"):
        directory = renders[name][1].parent
        assert not [p for p in directory.iterdir() if p.name.endswith(".tmp")]


def test_maps_lists_every_built_in_map(renders):
    result, _ = renders["maps"]
    assert result.returncode == 0, result.stderr
    lines = result.stdout.strip().splitlines()
    assert lines[0].split()[:3] == ["name", "size", "states"]
    listed = [line.split()[0] for line in lines[1:]]
    assert listed == [info.name for info in mg.list_maps()]
    campus = next(line for line in lines if line.startswith("campus"))
    assert "19x32" in campus and "454" in campus and "(default)" in campus
    assert any("512x512" in line for line in lines)


# ---------------------------------------------------------------------------- help
@pytest.mark.parametrize(("invocation", "command"), [("script", []), ("module", ["render"])])
def test_help_shows_an_example(invocation, command):
    result = run(invocation, *command, "--help")
    assert result.returncode == 0, result.stderr
    assert "Example" in result.stdout
    assert result.stdout.startswith(f"usage: maxent-grid {' '.join(command)}".rstrip())


@pytest.mark.parametrize("command", [[], *([c.name] for c in cli.SUBCOMMANDS)])
def test_every_help_shows_an_example(command, capsys):
    assert cli.main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert "Example" in out
    assert out.startswith(f"usage: maxent-grid {' '.join(command)}".rstrip())


# -------------------------------------------------------------------------- errors
BAD_MAP = "S..\n.#\n"  # rows of unequal length
BAD_CHAR = "S.@\n..G\n"
#: (arguments, the problem the one-line message must name); ``-o {out}/out.png`` is added to
#: ``render`` commands without ``-o``.
ERROR_CASES = {
    "unknown map": (["render", "no-such-map"], "unknown map 'no-such-map'"),
    "ragged map": (["render", "{bad_map}"], "map row 1 has length 2, expected 3"),
    "bad character": (["render", "{bad_char}"], "unknown map character '@'"),
    "bad cell": (["render", "--start", "1;1"], "argument --start: invalid cell '1;1'"),
    "wall cell": (["render", "classroom", "--start", "0,0"], "--start: cell (0, 0) is a wall"),
    "off grid": (["render", "classroom", "--goal", "9,9"], "--goal: cell (9, 9) is off the 7x7"),
    "unknown cost": (["render", "classroom", "--cost", "lava=3"], "unknown cost name 'lava'"),
    "malformed cost": (["render", "--cost", "water"], "--cost: malformed item 'water'"),
    "overflowing cost": (
        ["render", "classroom", "--cost", "step_length=1e308,water=1e308"],
        "--cost: weights too large",
    ),
    "bad json": (["render", "--weights", "{bad_json}"], "is not valid JSON"),
    "temperature": (["render", "--temperature", "-1"], "--temperature: -1 must be >= 0"),
    "connectivity": (["render", "--connectivity", "6"], "--connectivity: invalid choice"),
    "extension": (["render", "-o", "{out}/out.jpg"], "unsupported extension '.jpg'"),
    "no directory": (["render", "-o", "{out}/missing/out.png"], "does not exist"),
    "file as directory": (["render", "-o", "{bad_map}/out.png"], "is not a directory"),
    "no output": (["render"], "the following arguments are required: -o/--output"),
    "dpi too low": (["render", "--dpi", "0.5"], "argument --dpi: '0.5' must be between 10"),
    "dpi too high": (["render", "--dpi", "1e6"], "argument --dpi: '1e6' must be between 10"),
    "tiny figure": (["render", "--figsize", "1e-3,1e-3"], "each side must be between 2 and"),
    "huge image": (
        ["render", "classroom", "--dpi", "2400", "--figsize", "12.8,7.2"],
        "the image would be 30720 x 17280 pixels",
    ),
    "negative figsize after a space": (
        ["render", "--figsize", "-3,4"],
        "argument --figsize: expected one argument (a value starting with '-' must be given "
        "as --figsize=-3,4)",
    ),
    "negative start after a space": (
        ["render", "--start", "-1,-1"],
        "(a value starting with '-' must be given as --start=-1,-1)",
    ),
    "negative figsize with =": (["render", "--figsize=-3,4"], "argument --figsize: '-3' must"),
    "no command": ([], "a command is required"),
    "unknown command": (["frobnicate"], "invalid choice: 'frobnicate'"),
}


@pytest.fixture(scope="module")
def error_runs(tmp_path_factory):
    """Run every ERROR_CASES command (in parallel); name -> (result, its output directory)."""
    base = tmp_path_factory.mktemp("errors")
    inputs = base / "inputs"
    inputs.mkdir()
    (inputs / "bad.txt").write_text(BAD_MAP, encoding="utf-8")
    (inputs / "badchar.txt").write_text(BAD_CHAR, encoding="utf-8")
    (inputs / "bad.json").write_text('{"weights": {"water": 5,}}', encoding="utf-8")
    commands = {}
    for i, (name, (args, problem)) in enumerate(ERROR_CASES.items()):
        out = base / f"out{i}"
        out.mkdir()
        values = {
            "bad_map": inputs / "bad.txt",
            "bad_char": inputs / "badchar.txt",
            "bad_json": inputs / "bad.json",
            "out": out,
        }
        args = [arg.format(**values) for arg in args]
        if args[:1] == ["render"] and "-o" not in args and "required" not in problem:
            args += ["-o", str(out / "out.png")]
        invocation = "module" if i % 2 else "script"
        commands[name] = (invocation, args, out)
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {name: pool.submit(run, inv, *args) for name, (inv, args, _) in commands.items()}
        return {name: (futures[name].result(), commands[name][2]) for name in commands}


@pytest.mark.parametrize("case", list(ERROR_CASES))
def test_user_errors_exit_2_with_one_line_and_no_file(error_runs, case):
    result, out = error_runs[case]
    problem = ERROR_CASES[case][1]
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(ERROR_PREFIX)
    assert problem in lines[0]
    assert "Traceback" not in result.stderr
    assert result.stdout == ""
    assert list(out.iterdir()) == []


# ------------------------------------------------------------ in-process details
def test_unwritable_output_directory_in_process(tmp_path, capsys, monkeypatch):
    from maxent_grid import _io

    monkeypatch.setattr(_io.os, "access", lambda path, mode: False)
    status = cli.main(["render", "classroom", "-o", str(tmp_path / "out.png")])
    err = capsys.readouterr().err
    assert status == 2
    assert err == f"{ERROR_PREFIX}output directory {str(tmp_path)!r} is not writable.\n"
    assert list(tmp_path.iterdir()) == []


def test_main_in_process_with_start_goal_weights_and_policy(tmp_path, capsys):
    weights = tmp_path / "w.json"
    weights.write_text(json.dumps({"weights": {"water": 4.0, "step_length": 1.0}}))
    out = tmp_path / "rooms.png"
    argv = ["render", "classroom", "--start", "1,5", "--goal", "5,1", "--weights", str(weights)]
    status = cli.main([*argv, "--policy", "--temperature", "0.5", *SMALL, "-o", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "classroom (7x7" in captured.out and "goal enforced" in captured.out
    assert out.is_file()


def test_place_endpoints_moves_start_and_goal():
    grid = mg.load_map("classroom")
    placed = cli.place_endpoints(grid, (3, 1), (1, 5))
    assert list(placed.grid.goal_states) == [placed.grid.state_of(1, 5)]
    assert placed.grid.cells[5, 5] == "."  # the old goal is free floor
    assert placed.initial[placed.grid.state_of(3, 1)] == 1.0
    assert placed.initial.sum() == 1.0
    # A start on water keeps its terrain (and so its cost).
    placed = cli.place_endpoints(grid, (3, 3), None)
    assert placed.grid.cells[3, 3] == "w"
    assert placed.grid.start_states.size == 0
    with pytest.raises(cli.CLIError, match="the same cell"):
        cli.place_endpoints(grid, (3, 1), (3, 1))


def test_default_horizon_is_twice_the_shortest_path():
    grid = mg.load_map("classroom")  # shortest start-goal path: 8 moves
    assert cli.goal_distance(grid, None) == 8 == shortest_moves(grid)
    assert cli.default_horizon(grid, None) == 16
    # Two starts: the farther one sets it.
    near = np.eye(grid.n_states)[grid.state_of(3, 1)]
    assert shortest_moves(grid, near) == 6
    assert cli.default_horizon(grid, near) == 12
    two = (grid.mdp.initial + near) / 2
    assert cli.default_horizon(grid, two) == 16 == 2 * shortest_moves(grid, two)
    # No certain path (slip) or no goal: the size-based default.
    assert cli.default_horizon(grid.with_options(slip=0.1), None) == 2 * (7 + 7)
    assert cli.default_horizon(mg.GridWorld.from_text("S.."), None) == 2 * (1 + 3)


def test_goal_enforced_only_when_feasible():
    grid = mg.load_map("classroom")
    assert cli.goal_reachable(grid, None, horizon=8)  # shortest path: 8 moves
    assert not cli.goal_reachable(grid, None, horizon=7)
    assert not cli.goal_reachable(grid.with_options(slip=0.1), None, horizon=100)
    assert not cli.goal_reachable(mg.GridWorld.from_text("S.."), None, horizon=100)


@pytest.mark.parametrize("temperature", [1.0, 0.0])
def test_initial_policy_equals_soft_value_iteration(temperature):
    grid = mg.load_map("classroom")
    cost = grid.cost(cli.default_weights(grid))
    terminal_cost = np.where(grid.mdp.terminal, 0.0, np.inf)
    sol = mg.soft_value_iteration(
        grid.mdp, cost, horizon=12, temperature=temperature, terminal_cost=terminal_cost
    )
    policy = cli.initial_policy(grid, cost, 12, temperature, terminal_cost)
    np.testing.assert_allclose(policy, sol.policy[0], atol=1e-12)


def test_cost_spec_and_defaults():
    assert cli.parse_cost_spec("water=5, grass=2,step_length=1") == {
        "water": 5.0,
        "grass": 2.0,
        "step_length": 1.0,
    }
    grid = mg.load_map("campus")
    assert cli.default_weights(grid) == {
        "step_length": 1.0,
        "terrain:grass": 0.5,
        "terrain:road": 0.5,
        "terrain:water": 0.5,
    }
    assert cli.resolve_weights(grid, [0, 1, 2, 3, 4], "--weights")["step_length"] == 4.0
    with pytest.raises(cli.CLIError, match="2 weights given, this map has 5 features"):
        cli.resolve_weights(grid, [1.0, 2.0], "--weights")
    with pytest.raises(cli.CLIError, match="given twice"):
        cli.parse_cost_spec("water=1,water=2")
    with pytest.raises(cli.CLIError, match="must be finite"):
        cli.parse_cost_spec("water=inf")


def test_slip_render_reports_plain_horizon(tmp_path, capsys):
    out = tmp_path / "slip.svg"
    status = cli.main(["render", "cliff", "--slip", "0.2", "--connectivity", "8", "-o", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "goal not enforced (slip)" in captured.out
    assert out.read_text(encoding="utf-8").startswith("<?xml")


def test_a_closed_pipe_ends_quietly():
    """``maxent-grid maps | head -1`` printed a BrokenPipeError traceback."""
    command = INVOCATIONS["module"]
    child = subprocess.Popen(
        [*command, "maps"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    child.stdout.close()  # the reader goes away before the command writes
    _, stderr = child.communicate(timeout=120)
    assert stderr == "" and child.returncode == cli.EXIT_BROKEN_PIPE


def test_render_draws_the_demonstrations_given(tmp_path, monkeypatch):
    """Issue 5's ``render --demos FILE``: one path per demonstration, through its cells."""
    from maxent_grid import plot

    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=12)
    demos = mg.sample_trajectories(grid.mdp, sol, 7, rng=0)
    mg.save_demonstrations(tmp_path / "d.json", demos, grid=grid, map_name="classroom")
    drawn = []
    original = plot.save_figure

    def keep(figure, path, **kwargs):
        drawn.append(figure.axes[0])
        return original(figure, path, **kwargs)

    monkeypatch.setattr(plot, "save_figure", keep)
    out = tmp_path / "out.png"
    assert (
        cli.main(["render", "classroom", "--demos", str(tmp_path / "d.json"), "-o", str(out)]) == 0
    )
    assert out.is_file()
    lines = [line for line in drawn[0].lines if line.get_color() == cli.DEMO_COLOR]
    assert len(lines) == 7
    for line, xi in zip(lines, demos, strict=True):
        cells = np.array([grid.cell_of(int(s)) for s in xi.states])
        np.testing.assert_array_equal(line.get_xdata(), cells[:, 1])
        np.testing.assert_array_equal(line.get_ydata(), cells[:, 0])


def test_render_refuses_impossible_demonstrations_and_its_own_map_as_output(tmp_path):
    (tmp_path / "d.json").write_text('{"trajectories": [{"cells": [[1, 1], [2, 2]]}]}')
    result = run("module", "render", "classroom", "--demos", "d.json", "-o", "x.png", cwd=tmp_path)
    assert result.returncode == 2
    assert "error: --demos: 'd.json': demonstration 0, step 1: cell (2, 2) is a wall" in (
        result.stderr
    )
    mg.load_map("classroom").to_image(tmp_path / "m.png")
    before = (tmp_path / "m.png").read_bytes()
    result = run("module", "render", "m.png", "-o", "m.png", cwd=tmp_path)
    assert result.returncode == 2 and "output 'm.png' is also an input file" in result.stderr
    assert (tmp_path / "m.png").read_bytes() == before
    assert not (tmp_path / "x.png").exists()


# ------------------------------------------------------ review probe 2: bad input files
def _one_error_line(capsys, status):
    captured = capsys.readouterr()
    assert status == cli.EXIT_USAGE, captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(ERROR_PREFIX), captured.err
    assert captured.out == ""
    return lines[0]


def test_render_refuses_a_truncated_or_overflowing_csv(tmp_path, capsys):
    """A CSV cut inside a demonstration was drawn as a shorter path; a state id beyond
    int64 escaped as OverflowError (a traceback, exit status 1)."""
    grid = mg.load_map("classroom")
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=12)
    mg.save_demonstrations(tmp_path / "d.csv", mg.sample_trajectories(grid.mdp, sol, 2, rng=0))
    rows = (tmp_path / "d.csv").read_text().splitlines(keepends=True)
    (tmp_path / "cut.csv").write_text("".join(rows[:3]))
    (tmp_path / "big.csv").write_text("demo,state\n0,99999999999999999999999\n")
    (tmp_path / "d.csv").unlink()
    out = tmp_path / "out.png"
    for name, problem in [
        ("cut.csv", "demonstration 0 (demo '0') in"),
        ("big.csv", "column 'state' holds 99999999999999999999999, beyond the int64 range"),
    ]:
        demos = str(tmp_path / name)
        line = _one_error_line(
            capsys, cli.main(["render", "classroom", "--demos", demos, "-o", str(out)])
        )
        assert line.startswith(f"{ERROR_PREFIX}--demos: ") and problem in line
        assert line.count(name) == 1  # the file named once (it was "cut.csv: ... 'cut.csv'")
        if name == "cut.csv":
            action = rows[2].strip().split(",")[-1]
            assert f"looks truncated: its last row (line 3) has action {action!r}, " in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.csv", "cut.csv"]


@pytest.mark.parametrize("error", [OSError(5, "Input/output error"), TypeError("bad world")])
def test_any_error_the_loader_raises_is_one_line(tmp_path, capsys, monkeypatch, error):
    def fail(path, world):
        raise error

    monkeypatch.setattr(mg, "load_demonstrations", fail)
    (tmp_path / "d.json").write_text("{}")
    out = tmp_path / "out.png"
    status = cli.main(["render", "classroom", "--demos", str(tmp_path / "d.json"), "-o", str(out)])
    line = _one_error_line(capsys, status)
    assert str(error) in line
    assert not out.exists()


@pytest.mark.parametrize(
    ("table", "shown"),
    [
        ([True, 1.0, 1.0], "true"),
        ([[1.0, 1.0], [1.0, False]], "false"),
        ([1.0, "1.5"], '"1.5"'),
        ([1.0, None], "null"),
        ([1.0, {"a": 1}], "an object"),
        ([[1.0] * 3, [1.0, 2, [3.0, True]]], "true"),
    ],
)
def test_a_cost_table_holds_numbers_only(tmp_path, capsys, table, shown):
    """``{"cost": [true, ...]}`` was read as cost 1 (and "1.5" as 1.5), while
    ``{"weights": {...: true}}`` was refused."""
    weights = tmp_path / "w.json"
    weights.write_text(json.dumps({"cost": table}))
    out = tmp_path / "out.png"
    status = cli.main(["render", "classroom", "--weights", str(weights), "-o", str(out)])
    line = _one_error_line(capsys, status)
    assert (
        line == f'{ERROR_PREFIX}--weights: "cost" in {str(weights)!r} holds {shown}, not a number'
    )
    assert not out.exists()
    weights.write_text(json.dumps({"weights": {"water": True}}))
    line = _one_error_line(
        capsys, cli.main(["render", "classroom", "--weights", str(weights), "-o", str(out)])
    )
    assert "weight of 'water' is True, not a number" in line


def test_a_weights_file_json_cannot_hold_is_one_line(tmp_path, capsys):
    weights = tmp_path / "w.json"
    out = tmp_path / "out.png"
    for text in ("[" * 100_000 + "]" * 100_000, '{"cost": [' + "9" * 5000 + "]}"):
        weights.write_text(text)
        line = _one_error_line(
            capsys, cli.main(["render", "classroom", "--weights", str(weights), "-o", str(out)])
        )
        assert line.startswith(f"{ERROR_PREFIX}--weights: {str(weights)!r} is not readable JSON")
    assert not out.exists()


# ------------------------------------------------------ review probe 4: the environment
LONG = "a" * 300  # a file name longer than the 255 bytes file systems allow


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["render", "classroom", "-o", f"{LONG}.png"], "-o"),
        (["sample", "--map", "classroom", "-o", f"{LONG}.json"], "-o"),
        (["fit", "d.json", "--map", "classroom", "-o", f"{LONG}.json"], "-o"),
        (["fit", "d.json", "--map", "m", "--curve", f"{LONG}.png", "-o", "w.json"], "--curve"),
        (["score", "d.json", "--map", "m", "--weights", "w.json", "-o", f"{LONG}.csv"], "-o"),
    ],
)  # fmt: skip
def test_a_file_name_too_long_is_one_line(tmp_path, capsys, monkeypatch, args, option):
    """``Path(text).is_dir()`` on a 300-byte name raised OSError (ENAMETOOLONG) before the
    output check: a traceback, exit status 1."""
    monkeypatch.chdir(tmp_path)
    line = _one_error_line(capsys, cli.main(args))
    assert line.startswith(f"{ERROR_PREFIX}{option} '{LONG}.")
    assert "bytes, more than the 255 bytes a file name may have" in line
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("where", [["render"], ["fit", "d.json", "--map"]])
def test_a_map_name_too_long_is_one_line(tmp_path, capsys, monkeypatch, where):
    """The handler of ``_load_grid`` called ``Path(name).is_file()``, which raised again."""
    monkeypatch.chdir(tmp_path)
    out = "x.png" if where == ["render"] else "x.json"
    (tmp_path / "d.json").write_text('{"trajectories": [{"cells": [[1, 1]]}]}')
    line = _one_error_line(capsys, cli.main([*where, f"{LONG}.txt", "-o", out]))
    assert line.startswith(f"{ERROR_PREFIX}map '{LONG}.txt' cannot be used: File name too long")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.json"]
    assert not cli._is_file(LONG) and not cli._is_dir(LONG)


class FullStdout:
    """A stdout on a full disk: every write and flush fails with ENOSPC."""

    def write(self, text):
        raise OSError(28, "No space left on device")

    def flush(self):
        raise OSError(28, "No space left on device")


FULL = f"{ERROR_PREFIX}cannot write to standard output: No space left on device\n"


@pytest.mark.parametrize("stdout", [None, FullStdout()], ids=["closed", "full"])
@pytest.mark.parametrize("argv", [["maps"], ["render", "--help"], ["--version"]])
def test_a_closed_or_full_stdout_is_one_line(capsys, monkeypatch, stdout, argv):
    """``maps >&-`` raised AttributeError on ``None.flush()``, ``maps >/dev/full`` OSError
    (tracebacks, status 1), and ``render --help >/dev/full`` exited 0."""
    monkeypatch.setattr(sys, "stdout", stdout)
    status = cli.main(argv)
    err = capsys.readouterr().err
    assert status == cli.EXIT_USAGE
    if stdout is None:
        assert err.startswith(f"{ERROR_PREFIX}cannot write to standard output: it is closed")
        assert err.count("\n") == 1
    else:
        assert err == FULL


def test_render_to_a_full_stdout_keeps_the_image_complete(tmp_path, capsys, monkeypatch):
    from PIL import Image

    out = tmp_path / "out.png"
    monkeypatch.setattr(sys, "stdout", FullStdout())
    status = cli.main(["render", "classroom", *SMALL, "-o", str(out)])
    assert status == cli.EXIT_USAGE and capsys.readouterr().err == FULL
    with Image.open(out) as png:  # written (atomically) before the summary line failed
        png.verify()
    assert [p.name for p in tmp_path.iterdir()] == ["out.png"]


def test_a_closed_or_full_stdout_in_a_real_process(tmp_path):
    """No second message from the interpreter's final flush, and no traceback (Linux: the
    full stdout is /dev/full, which the project's CI machines have)."""
    command = [*INVOCATIONS["module"], "render", "classroom", *SMALL, "-o", "x.png"]
    with open("/dev/full", "w") as full:
        result = subprocess.run(
            command, stdout=full, stderr=subprocess.PIPE, text=True, cwd=tmp_path, timeout=120
        )
    assert result.returncode == cli.EXIT_USAGE and result.stderr == FULL
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    closed = subprocess.run(
        [*INVOCATIONS["module"], "maps"],
        stdout=subprocess.DEVNULL,  # replaced below: the child starts with fd 1 closed
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
        preexec_fn=lambda: os.close(1),
    )
    assert closed.returncode == cli.EXIT_USAGE
    lines = closed.stderr.splitlines()
    assert len(lines) == 1 and "standard output: it is closed" in lines[0], closed.stderr


def test_a_huge_image_is_refused_before_the_solve(tmp_path, capsys, monkeypatch):
    """``render terrain-512 --figsize 100,100 --dpi 2400`` solved for 30 s before
    refusing the image."""

    def no_work(*args, **kwargs):
        raise AssertionError("the map was loaded or solved before the size check")

    out = tmp_path / "t.png"
    monkeypatch.setattr(cli, "_load_grid", no_work)
    line = _one_error_line(
        capsys, cli.main(["render", "--figsize", "100,100", "--dpi", "2400", "-o", str(out)])
    )
    assert "the image would be 240000 x 240000 pixels" in line
    monkeypatch.undo()
    # The default size depends on the map only: refused right after loading it.
    monkeypatch.setattr(mg, "expected_visitation", no_work)
    line = _one_error_line(
        capsys, cli.main(["render", "classroom", "--dpi", "2400", "-o", str(out)])
    )
    assert line == (
        f"{ERROR_PREFIX}the image would be 19200 x 17760 pixels (--dpi 2400 times this map's "
        "default figure size 8,7.4 inches); it must stay within 16384 pixels a side: use "
        "--dpi 2048 or less, or a smaller --figsize"
    )
    assert not out.exists()


def test_an_image_map_not_named_png_is_explained(tmp_path, capsys):
    """A JPEG map was 'not a UTF-8 text map'."""
    from PIL import Image

    Image.new("RGB", (5, 5)).save(tmp_path / "ok.jpg")
    mg.load_map("classroom").to_image(tmp_path / "m.png")
    (tmp_path / "m.png").rename(tmp_path / "m.jpeg")
    out = tmp_path / "x.png"
    line = _one_error_line(capsys, cli.main(["render", str(tmp_path / "ok.jpg"), "-o", str(out)]))
    assert (
        f"map {str(tmp_path / 'ok.jpg')!r} is a JPEG image, but only .png files are read as "
        in line
    )
    assert f"convert it to PNG (e.g. save it as {str(tmp_path / 'ok.png')!r}" in line
    line = _one_error_line(capsys, cli.main(["render", str(tmp_path / "m.jpeg"), "-o", str(out)]))
    assert (
        "is a PNG image named '.jpeg': image maps are read only from files ending in .png, so "
        f"rename it to {str(tmp_path / 'm.png')!r}" in line
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.jpeg", "ok.jpg"]


def test_counts_and_articles_are_grammatical(tmp_path, capsys):
    """'1 states', 'is a int', '1 weights given'."""
    assert [cli._plural(n, "state") for n in (0, 1, 2)] == ["0 states", "1 state", "2 states"]
    assert cli._plural(1, "trajectory", "trajectories") == "1 trajectory"
    assert cli._article("int") == "an int" and cli._article("list") == "a list"
    (tmp_path / "one.txt").write_text("S\n")
    status = cli.main(["render", str(tmp_path / "one.txt"), *SMALL, "-o", str(tmp_path / "o.png")])
    assert status == 0 and "(1x1, 1 state)," in capsys.readouterr().out
    weights = tmp_path / "w.json"
    out = str(tmp_path / "x.png")
    weights.write_text('{"weights": 3}')
    line = _one_error_line(
        capsys, cli.main(["render", "classroom", "--weights", str(weights), "-o", out])
    )
    assert f'"weights" in {str(weights)!r} is an int;' in line
    weights.write_text('{"weights": [1]}')
    line = _one_error_line(
        capsys, cli.main(["render", "classroom", "--weights", str(weights), "-o", out])
    )
    assert "--weights: 1 weight given, this map has 3 features" in line


def test_render_help_says_unvisited_cells_are_white(capsys):
    assert cli.main(["render", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert (
        "Cells never visited (expected visits 0, e.g. off the paths at --temperature 0) are "
        "left white" in help_text
    )


def test_the_dash_hint_only_follows_a_value(capsys):
    """A value after a space that starts with '-' gets the '=' hint; a real option does not."""
    line = _one_error_line(capsys, cli.main(["render", "classroom", "-o", "-x.png"]))
    assert line.endswith("(a value starting with '-' must be given as --output=-x.png)")
    line = _one_error_line(capsys, cli.main(["render", "--fig", "-3,4", "-o", "x.png"]))
    assert line.endswith("(a value starting with '-' must be given as --fig=-3,4)")
    # the occurrence argparse stopped at is named, not an earlier one with a good value
    args = ["render", "classroom", "--start", "1,1", "-o", "x.png", "--start", "-2,1"]
    line = _one_error_line(capsys, cli.main(args))
    assert line.endswith("(a value starting with '-' must be given as --start=-2,1)")
    args = ["render", "classroom", "--horizon", "5", "--start", "1,1", "--horizon", "-o", "x"]
    line = _one_error_line(capsys, cli.main(args))
    assert line == f"{ERROR_PREFIX}argument --horizon: expected one argument"
    for follower in ("--dpi", "--dp"):
        line = _one_error_line(capsys, cli.main(["render", "--figsize", follower, "50"]))
        assert line == f"{ERROR_PREFIX}argument --figsize: expected one argument"


def test_a_long_solve_says_so_on_a_terminal(monkeypatch, tmp_path):
    """render, score and sample announce a solve of LONG_SOLVE_WORK state-action-steps or
    more on a terminal's stderr (here the threshold is lowered to the classroom map's)."""
    grid = mg.load_map("classroom")
    work = grid.mdp.n_states * grid.mdp.n_actions * 24
    monkeypatch.setattr(cli, "LONG_SOLVE_WORK", work)
    terminal = FakeTerminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    out = tmp_path / "long.png"
    argv = ["render", "classroom", "--horizon", "24", *SMALL, "-o", str(out)]
    assert cli.main(argv) == 0 and out.exists()
    expected = (
        f"maxent-grid render: solving {grid.mdp.n_states} states x {grid.mdp.n_actions} "
        f"actions x 24 steps ({float(work):.2g} state-action-steps), which takes a while; "
        "Ctrl-C stops it\n"
    )
    assert terminal.text == expected
    terminal.text = ""
    assert cli.main(["render", "classroom", "--horizon", "23", *SMALL, "-o", str(out)]) == 0
    assert terminal.text == ""  # below the threshold: nothing
    demos = tmp_path / "d.json"
    assert cli.main(["sample", "--map", "classroom", "--horizon", "24", "-o", str(demos)]) == 0
    assert terminal.text.startswith("maxent-grid sample: solving ")


def test_a_long_solve_is_silent_when_stderr_is_not_a_terminal(tmp_path):
    grid = mg.load_map("classroom")
    with open(tmp_path / "stderr.txt", "w") as handle:
        assert not cli.note_long_solve("render", grid.mdp, 10**9, stream=handle)
    assert (tmp_path / "stderr.txt").read_text() == ""
    assert cli.note_long_solve("render", grid.mdp, 10**9, stream=FakeTerminal())
    assert not cli.note_long_solve("render", grid.mdp, 10, stream=FakeTerminal())
    # beyond the work limit the solve refuses at once: no "takes a while" before the error
    from maxent_grid._validation import MAX_BACKUP_ENTRIES

    beyond = MAX_BACKUP_ENTRIES // (grid.mdp.n_states * grid.mdp.n_actions) + 1
    assert cli.note_long_solve("render", grid.mdp, beyond - 1, stream=FakeTerminal())
    assert not cli.note_long_solve("render", grid.mdp, beyond, stream=FakeTerminal())


def test_ctrl_c_stops_with_one_line_and_no_file(monkeypatch, tmp_path, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(mg, "expected_visitation", interrupted)
    out = tmp_path / "out.png"
    assert cli.main(["render", "classroom", *SMALL, "-o", str(out)]) == cli.EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "\nmaxent-grid: interrupted\n"
    assert list(tmp_path.iterdir()) == []


def test_ctrl_c_while_writing_leaves_no_partial_file(monkeypatch, tmp_path, capsys):
    """Interrupted while the output is being staged: neither the file nor its temporary."""
    from maxent_grid import _io

    real_fsync = os.fsync

    def interrupted(fd):
        real_fsync(fd)
        raise KeyboardInterrupt

    monkeypatch.setattr(_io.os, "fsync", interrupted)
    out = tmp_path / "demos.json"
    assert cli.main(["sample", "--map", "classroom", "-o", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
