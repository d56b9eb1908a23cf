"""End-to-end tests of ``maxent-grid sample`` and ``maxent-grid fit`` (installed script)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest
from conftest import FakeTerminal
from PIL import Image

import maxent_grid as mg
from maxent_grid import cli

SCRIPT = shutil.which("maxent-grid")


def run(*args, cwd):
    command = [SCRIPT] if SCRIPT else [sys.executable, "-m", "maxent_grid"]
    return subprocess.run(
        [*command, *map(str, args)], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    path = tmp_path_factory.mktemp("cli")
    result = run(
        "sample",
        "--map",
        "classroom",
        "--cost",
        "water=3,step_length=1",
        "-n",
        "40",
        "--seed",
        "1",
        "-o",
        "demos.json",
        cwd=path,
    )
    assert result.returncode == 0, result.stderr
    (path / "single.json").write_text('{"trajectories": [{"cells": [[1, 1]]}]}')
    mg.load_map("classroom").to_image(path / "m.png")
    (path / "m.csv").write_text(mg.load_map("classroom").text)  # a text map named .csv
    grid = mg.load_map("classroom")
    mg.save_demonstrations(path / "full.csv", mg.load_demonstrations(path / "demos.json", grid))
    rows = (path / "full.csv").read_text().splitlines(keepends=True)
    (path / "truncated.csv").write_text("".join(rows[:4]))  # cut inside demonstration 0
    (path / "full.csv").unlink()
    (path / "big_state.csv").write_text("demo,state\n0,99999999999999999999999\n")
    return path


def test_sample_writes_valid_reproducible_demonstrations(workdir):
    grid = mg.load_map("classroom")
    demos = mg.load_demonstrations(workdir / "demos.json", grid)
    assert len(demos) == 40
    assert all(grid.mdp.terminal[xi.states[-1]] for xi in demos)  # goal enforced
    again = run(
        "sample",
        "--map",
        "classroom",
        "--cost",
        "water=3,step_length=1",
        "-n",
        "40",
        "--seed",
        "1",
        "-o",
        "again.json",
        cwd=workdir,
    )
    assert again.returncode == 0
    assert (workdir / "again.json").read_bytes() == (workdir / "demos.json").read_bytes()
    csv = run("sample", "--map", "classroom", "-n", "3", "-o", "d.csv", cwd=workdir)
    assert csv.returncode == 0 and len(mg.load_demonstrations(workdir / "d.csv", grid)) == 3


@pytest.mark.parametrize("method", ["maxent", "learch", "max-margin"])
def test_fit_writes_cost_history_and_curve(workdir, method):
    out = f"fit-{method}.json"
    result = run(
        "fit",
        "demos.json",
        "--map",
        "classroom",
        "--method",
        method,
        "--rounds",
        "20",
        "-o",
        out,
        cwd=workdir,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no progress bar when stderr is not a terminal
    document = json.loads((workdir / out).read_text())
    assert document["method"] == method and document["map"] == "classroom"
    assert len(document["history"]["loss"]) >= 1
    grid = mg.load_map("classroom")
    if method == "learch":
        assert np.asarray(document["cost"]).shape == (grid.n_states, grid.n_actions)
    else:
        assert set(document["weights"]) == set(grid.feature_names)
    with Image.open(workdir / out.replace(".json", ".curve.png")) as image:
        assert (
            image.size[0] > 100
            and len(np.unique(np.asarray(image.convert("RGB")).reshape(-1, 3), axis=0)) > 2
        )
    rendered = run("render", "classroom", "--weights", out, "-o", f"{method}.png", cwd=workdir)
    assert rendered.returncode == 0, rendered.stderr


def test_fitted_maxent_weights_recover_the_visitation(workdir):
    run("fit", "demos.json", "--map", "classroom", "-o", "w.json", cwd=workdir)
    grid = mg.load_map("classroom")
    weights = json.loads((workdir / "w.json").read_text())["weights"]
    demos = list(mg.load_demonstrations(workdir / "demos.json", grid))
    goal = np.where(grid.mdp.terminal, 0.0, np.inf)
    horizon = max(len(xi) for xi in demos)
    _, grad = mg.maxent_loss_and_gradient(
        grid.mdp,
        grid.features,
        demos,
        [weights[n] for n in grid.feature_names],
        horizon=horizon,
        terminal_cost=goal,
    )
    assert np.abs(grad).max() < 1e-4  # the written weights match the demonstrations' moments


@pytest.mark.parametrize(
    ("args", "problem"),
    [
        (("fit", "missing.json", "--map", "classroom", "-o", "x.json"), "does not exist"),
        (
            ("fit", "demos.json", "--map", "four-rooms", "-o", "x.json"),
            "holds demonstrations of map 'classroom', not of 'four-rooms'",
        ),
        (("fit", "demos.json", "--map", "classroom", "-o", "x.txt"), "unsupported extension"),
        (
            ("fit", "demos.json", "--map", "classroom", "--horizon", "2", "-o", "x.json"),
            "shorter than the longest",
        ),
        (
            ("fit", "single.json", "--map", "classroom", "-o", "x.json"),
            "every demonstration is a single cell (no moves), so the horizon cannot be taken",
        ),
        (("sample", "--map", "nowhere", "-o", "x.json"), "unknown map"),
        (("sample", "--map", "classroom", "--cost", "lava=1", "-o", "x.json"), "unknown cost"),
        (
            ("sample", "--map", "classroom", "--seed", "-1", "-o", "x.json"),
            "argument --seed: -1 must be >= 0",
        ),
        (
            ("sample", "--map", "classroom", "--horizon", "999999999999", "-o", "x.json"),
            "argument --horizon: 999999999999 must be <= 100000",
        ),
        (
            ("sample", "--map", "classroom", "-n", "99999999999999999999", "-o", "x.json"),
            "argument -n: 99999999999999999999 must be <= 1000000",
        ),
        (
            ("fit", "demos.json", "--map", "classroom", "-o", "demos.json"),
            "output 'demos.json' is also an input file",
        ),
        (
            ("fit", "demos.json", "--map", "m.png", "--curve", "m.png", "-o", "x.json"),
            "output 'm.png' is also an input file",
        ),
        (
            ("sample", "--map", "m.csv", "-o", "m.csv"),
            "output 'm.csv' is also an input file",
        ),
        (
            ("fit", "truncated.csv", "--map", "classroom", "-o", "x.json"),
            "error: DEMOS: demonstration 0 (demo '0') in 'truncated.csv' looks truncated",
        ),
        (
            ("fit", "big_state.csv", "--map", "classroom", "-o", "x.json"),
            "error: DEMOS: 'big_state.csv': demonstration 0 (demo '0'), line 2: column 'state' "
            "holds 99999999999999999999999, beyond the int64 range",
        ),
    ],
)
def test_user_errors_exit_2_with_one_line_and_no_file(workdir, args, problem):
    before = set(p.name for p in workdir.iterdir())
    result = run(*args, cwd=workdir)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and problem in lines[0], result.stderr
    assert lines[0].startswith("maxent-grid: error: ")
    assert set(p.name for p in workdir.iterdir()) == before


def test_fit_writes_both_files_or_neither(workdir, monkeypatch, capsys):
    """The weights used to be written before the curve was tried: a failing curve left
    them behind, and the message named the temporary file."""
    import errno
    import tempfile

    from maxent_grid import _io

    real_mkstemp = tempfile.mkstemp

    def full_disk_for_images(*args, **kwargs):
        if kwargs.get("prefix", "").endswith(".png."):
            raise OSError(errno.ENOSPC, "No space left on device", "/tmp/.x.png.tmp")
        return real_mkstemp(*args, **kwargs)

    monkeypatch.setattr(_io.tempfile, "mkstemp", full_disk_for_images)
    (workdir / "kept.json").write_text("old weights\n")
    before = set(workdir.iterdir())
    demos = str(workdir / "demos.json")
    for output in ("new.json", "kept.json"):
        status = cli.main(["fit", demos, "--map", "classroom", "-o", str(workdir / output)])
        err = capsys.readouterr().err
        curve = workdir / output.replace(".json", ".curve.png")
        assert status == 2
        assert err == f"maxent-grid: error: cannot write {str(curve)!r}: No space left on device\n"
        assert set(workdir.iterdir()) == before  # no new file, no temporary file
    assert (workdir / "kept.json").read_text() == "old weights\n"
    (workdir / "kept.json").unlink()


def test_fit_and_score_with_slip_do_not_enforce_the_goal(tmp_path):
    """With slip no policy reaches the goal for sure: enforcing it made every path
    impossible (score wrote -inf for all, fit failed with a dead-end message)."""
    for args in (
        ("sample", "--map", "classroom", "-n", "20", "--seed", "1", "--slip", "0.1", "-o",
         "d.json"),
        ("fit", "d.json", "--map", "classroom", "--slip", "0.1", "-o", "w.json"),
        ("score", "d.json", "--map", "classroom", "--weights", "w.json", "--slip", "0.1", "-o",
         "s.csv"),
    ):  # fmt: skip
        result = run(*args, cwd=tmp_path)
        assert result.returncode == 0, result.stderr
    rows = (tmp_path / "s.csv").read_text().splitlines()[1:]
    assert len(rows) == 20 and all(np.isfinite(float(row.split(",")[2])) for row in rows)


def test_progress_bar_on_a_terminal():
    stream = FakeTerminal()
    bar = cli.Progress(10, "fit", stream=stream)
    bar(5, 1.25)
    bar.close()
    assert "5/10" in stream.text and "#" * 15 in stream.text and stream.text.endswith("\n")
    with open(__file__) as handle:  # a file is not a terminal
        silent = cli.Progress(10, "fit", stream=handle)
        silent(5, 1.0)
        assert not silent.enabled


def test_help_has_examples():
    for command in ("fit", "sample"):
        result = subprocess.run(
            [sys.executable, "-m", "maxent_grid", command, "--help"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 0 and "Example" in result.stdout


def test_score_ranks_an_injected_anomaly_first(workdir):
    grid = mg.load_map("classroom")
    demos = list(mg.load_demonstrations(workdir / "demos.json", grid))
    run("fit", "demos.json", "--map", "classroom", "-o", "w.json", cwd=workdir)
    # a path that wades back and forth through the pond (water costs 3 in the teacher)
    path = "1,1 2,1 3,1 3,2 3,3 3,4 3,3 3,4 3,3 3,4 3,5 4,5 5,5"
    cells = [tuple(map(int, cell.split(","))) for cell in path.split()]
    states = [grid.state_of(r, c) for r, c in cells]
    weird = mg.Trajectory(states, mg.infer_actions(grid.mdp, states))
    mg.save_demonstrations(workdir / "mixed.json", [*demos[:20], weird], grid=grid)
    result = run(
        "score",
        "mixed.json",
        "--map",
        "classroom",
        "--weights",
        "w.json",
        "-o",
        "scores.csv",
        cwd=workdir,
    )
    assert result.returncode == 0, result.stderr
    rows = (workdir / "scores.csv").read_text().splitlines()
    assert rows[0].split(",")[:3] == ["rank", "demo", "log_likelihood"]
    first = rows[1].split(",")
    assert first[1] == "20"  # the injected path is the most anomalous
    scores = [float(r.split(",")[2]) for r in rows[1:]]
    assert scores == sorted(scores)
    bad = run(
        "score",
        "mixed.json",
        "--map",
        "classroom",
        "--weights",
        "missing.json",
        "-o",
        "x.csv",
        cwd=workdir,
    )
    assert bad.returncode == 2 and not (workdir / "x.csv").exists()


# ------------------------------------------------------ review probe 3 (fixC)
def test_fit_does_not_overwrite_a_render_with_its_learning_curve(workdir):
    """``fit -o mine.json`` wrote its curve to mine.png, silently replacing the user's own
    ``render ... -o mine.png``; the default is now mine.curve.png, named on stdout."""
    (workdir / "mine.png").write_bytes(b"my render")
    result = run("fit", "demos.json", "--map", "classroom", "-o", "mine.json", cwd=workdir)
    assert result.returncode == 0, result.stderr
    assert (workdir / "mine.png").read_bytes() == b"my render"
    assert (workdir / "mine.curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert result.stdout.rstrip().endswith("-> mine.json; learning curve -> mine.curve.png")
    assert cli.curve_path("a/w.json") == cli.Path("a/w.curve.png")
    explicit = run(
        "fit", "demos.json", "--map", "classroom", "--curve", "c.svg", "-o", "e.json", cwd=workdir
    )
    assert explicit.returncode == 0 and "learning curve -> c.svg" in explicit.stdout
    assert not (workdir / "e.curve.png").exists()
    for name in ("mine.png", "mine.json", "mine.curve.png", "e.json", "c.svg"):
        (workdir / name).unlink()


@pytest.mark.parametrize("command", ["fit", "sample", "score", "render"])
def test_every_option_has_help_and_the_ranges_are_stated(command):
    parser = cli.build_parser()
    sub = parser._subparsers._group_actions[0].choices[command]
    for action in sub._actions:
        assert action.help, f"{command} {action.option_strings or action.dest} has no help"
    text = sub.format_help()
    assert "1 to 100000" in text  # --horizon
    assert "[0, 1)" in text  # --slip
    assert ("tau >= 0" if command == "render" else "tau > 0") in text  # --temperature


@pytest.mark.parametrize(
    "args",
    [
        ("fit", "demos.json", "--map", "classroom", "-o", "adir/"),
        ("fit", "demos.json", "--map", "classroom", "--curve", "adir", "-o", "x.json"),
        ("sample", "--map", "classroom", "-o", "adir"),
        ("score", "demos.json", "--map", "classroom", "--weights", "w.json", "-o", "adir/"),
        ("render", "classroom", "-o", "adir/"),
    ],
)
def test_an_output_directory_is_named_as_a_directory(tmp_path, args):
    (tmp_path / "adir").mkdir()
    result = run(*args, cwd=tmp_path)
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "is a directory; give a file name" in line and "unsupported extension" not in line
    assert line.count("\n") == 0 and sorted(p.name for p in tmp_path.iterdir()) == ["adir"]


def test_a_bad_demonstration_file_is_named_once_after_its_argument(workdir):
    (workdir / "trunc.json").write_text('{"trajectories": [{"cells": [[1, 1]')
    fit = run("fit", "trunc.json", "--map", "classroom", "-o", "x.json", cwd=workdir)
    render = run("render", "classroom", "--demos", "trunc.json", "-o", "x.png", cwd=workdir)
    for result, option in ((fit, "DEMOS"), (render, "--demos")):
        line = result.stderr.strip()
        assert result.returncode == 2
        assert line.startswith(f"maxent-grid: error: {option}: 'trunc.json' is not a ")
        assert line.count("trunc.json") == 1
    (workdir / "trunc.json").unlink()


def test_demonstrations_read_with_other_map_options_get_a_hint(workdir):
    """A 4-connected sample read with --connectivity 8 failed with a correct but unhelpful
    'probability 0' step: sample now records its map options, and the error names them."""
    document = json.loads((workdir / "demos.json").read_text())
    assert document["metadata"]["map_options"] == {"connectivity": 4, "slip": 0.0}
    result = run(
        "fit", "demos.json", "--map", "classroom", "--connectivity", "8", "-o", "x.json",
        cwd=workdir,
    )  # fmt: skip
    assert result.returncode == 2
    line = result.stderr.strip()
    assert "probability 0" in line
    assert line.endswith(
        "; the file records --connectivity 4 in its map_options and this command uses "
        "--connectivity 8, --slip 0: run it with the file's options"
    )
    assert not (workdir / "x.json").exists()


# ------------------------------------------------------ review probe 4 (fixD)
def _one_line_err(capsys, status):
    captured = capsys.readouterr()
    assert status == cli.EXIT_USAGE, captured.err
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("maxent-grid: error: "), captured.err
    assert "Traceback" not in captured.err and captured.out == ""
    return lines[0]


@pytest.fixture(scope="module")
def short_and_fitted(tmp_path_factory):
    """``d1.json`` sampled with --horizon 1, ``d.json`` with the default 16, and
    ``w.json`` fitted on ``d.json`` (its horizon, the longest demonstration, stored)."""
    path = tmp_path_factory.mktemp("horizon")
    for args in (
        ["sample", "--map", "classroom", "--horizon", "1", "-n", "3", "-o", "d1.json"],
        ["sample", "--map", "classroom", "-n", "10", "-o", "d.json"],
        ["fit", "d.json", "--map", "classroom", "-o", "w.json"],
    ):
        assert cli.main([str(path / a) if a.endswith(".json") else a for a in args]) == 0
    return path


def test_score_names_the_horizon_of_the_weights_file(short_and_fitted, capsys):
    """score said 'with --horizon 16' when the 16 came from the weights file."""
    capsys.readouterr()
    path = short_and_fitted
    stored = json.loads((path / "w.json").read_text())["horizon"]
    assert stored > 1
    out = path / "s.csv"
    argv = ["score", str(path / "d1.json"), "--map", "classroom", "--weights", str(path / "w.json")]
    line = _one_line_err(capsys, cli.main([*argv, "-o", str(out)]))
    assert line == (
        "maxent-grid: error: demonstration 0 has 1 step and does not end at a goal; with the "
        f"horizon {stored} stored in the weights file {str(path / 'w.json')!r} (the fit's "
        f"horizon) every demonstration needs {stored} steps or a goal; give --horizon 1"
    )
    assert "--horizon 16" not in line and not out.exists()
    assert cli.main([*argv, "--horizon", "1", "-o", str(out)]) == 0  # the suggestion works
    assert "scored 3 demonstrations" in capsys.readouterr().out
    out.unlink()
    # The default horizon and an explicit --horizon are named as such; with several
    # lengths no single horizon fits.
    (path / "mixed.json").write_text(
        '{"trajectories": [{"cells": [[1, 1], [2, 1]]}, {"cells": [[1, 1], [2, 1], [3, 1]]}]}'
    )
    fit = ["fit", str(path / "mixed.json"), "--map", "classroom", "-o", str(path / "x.json")]
    line = _one_line_err(capsys, cli.main([*fit, "--horizon", "3"]))
    assert "with --horizon 3 every demonstration needs 3 steps or a goal; no single" in line
    line = _one_line_err(capsys, cli.main(fit))
    assert "with the default horizon 2 (the longest demonstration) every demonstration" in line
    assert line.endswith(
        "no single --horizon fits them all: the demonstrations that do not end at a goal are "
        "1, 2 steps long, and the horizon must equal each of them and be at least 2"
    )
    # A weights file whose horizon is shorter than the longest demonstration is not used:
    # the default horizon is named, not a --horizon the user never gave.
    w1 = path / "w1.json"
    short = ["fit", str(path / "d1.json"), "--map", "classroom", "-o", str(w1)]
    assert cli.main(short) == 0 and json.loads(w1.read_text())["horizon"] == 1
    capsys.readouterr()
    scored = ["score", str(path / "mixed.json"), "--map", "classroom", "--weights", str(w1)]
    line = _one_line_err(capsys, cli.main([*scored, "-o", str(out)]))
    assert "with the default horizon 2 (the longest demonstration) every demonstration" in line
    assert "--horizon 2 every" not in line and not out.exists()


@pytest.mark.parametrize("command", ["sample", "score"])
def test_a_full_disk_is_named_as_in_render_and_fit(short_and_fitted, monkeypatch, capsys, command):
    """sample printed "[Errno 28] No space left on device: 'keep.json'" where render and fit
    print "cannot write 'keep.json': No space left on device"."""
    import errno

    from maxent_grid import _io

    path = short_and_fitted
    keep = path / ("keep.json" if command == "sample" else "keep.csv")
    keep.write_text("old\n")
    before = set(path.iterdir())

    def full_disk(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(_io.os, "fsync", full_disk)
    if command == "sample":
        argv = ["sample", "--map", "classroom", "-n", "2", "-o", str(keep)]
    else:
        argv = ["score", str(path / "d.json"), "--map", "classroom", "--weights"]
        argv += [str(path / "w.json"), "-o", str(keep)]
    line = _one_line_err(capsys, cli.main(argv))
    assert line == f"maxent-grid: error: cannot write {str(keep)!r}: No space left on device"
    assert keep.read_text() == "old\n" and set(path.iterdir()) == before  # no temporary file
    keep.unlink()


def test_fit_counts_one_demonstration_in_the_singular(short_and_fitted, capsys):
    path = short_and_fitted
    demos = mg.load_demonstrations(path / "d.json", mg.load_map("classroom"))[:1]
    mg.save_demonstrations(path / "one.json", demos, grid=mg.load_map("classroom"))
    capsys.readouterr()
    out = path / "one_w.json"
    assert cli.main(["fit", str(path / "one.json"), "--map", "classroom", "-o", str(out)]) == 0
    summary = capsys.readouterr().out
    assert "(1 demonstration, horizon" in summary and "demonstrations" not in summary
    assert cli.main(["sample", "--map", "classroom", "-n", "1", "-o", str(path / "s1.json")]) == 0
    assert capsys.readouterr().out.startswith("sampled 1 trajectory on classroom")


def test_a_deeply_nested_demonstration_file_is_one_line(tmp_path, capsys):
    """Reading the file's map options for a hint raised RecursionError (a traceback)."""
    (tmp_path / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    out = tmp_path / "x.json"
    line = _one_line_err(
        capsys, cli.main(["fit", str(tmp_path / "deep.json"), "--map", "classroom", "-o", str(out)])
    )
    assert "is not a demonstration set: unreadable JSON" in line and not out.exists()
