"""Every notebook runs, and the exercises grade as they should in both autograders.

The notebooks are jupytext percent-format scripts (``notebooks/*.py``,
``notebooks/exercises/{solutions,student}/*.py``): their cells are plain Python separated
by ``# %%`` comments, and the one IPython magic (``# %matplotlib inline``) is a comment.
So a notebook is executed here by running its file as a script, in-process with
``runpy`` (no kernel, no network, figures are matplotlib ``Figure`` objects that need no
display), under the suite's ``filterwarnings = error``.  Further tests (their tools are in
the dev extra) also execute a notebook through a Jupyter kernel (jupytext + nbclient +
ipykernel), build and grade an Otter-Grader assignment end to end (otter-grader), and
check the nbgrader source notebooks' autograded cells.
"""

from __future__ import annotations

import ast
import importlib.util
import json
import re
import runpy
import subprocess
import sys
import time
from pathlib import Path

import pytest

from maxent_grid import grading

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ROOT / "notebooks"
EXERCISES = NOTEBOOKS / "exercises"
LESSONS = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.py"))
SOLUTIONS = sorted((EXERCISES / "solutions").glob("*.py"))
STUDENT = sorted((EXERCISES / "student").glob("*.py"))
CHECK_CALL = re.compile(r"grading\.(check_\w+)\(\s*(\w+)")


def _build():
    spec = importlib.util.spec_from_file_location("exercise_build", EXERCISES / "build.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


build = _build()


def run_notebook(path: Path, workdir: Path, monkeypatch) -> dict:
    """Execute a percent-format notebook as a script in ``workdir``; return its namespace."""
    monkeypatch.chdir(workdir)
    start = time.perf_counter()
    namespace = runpy.run_path(str(path), run_name="__main__")
    elapsed = time.perf_counter() - start
    print(f"{path.relative_to(ROOT)}: {elapsed:.1f} s")
    return namespace


def graded_functions(master: Path) -> list[tuple[str, str]]:
    """``(check name, student function name)`` of every question of an exercise master."""
    pairs = dict.fromkeys(CHECK_CALL.findall(master.read_text(encoding="utf-8")))
    return list(pairs)


def test_the_lessons_and_the_exercises_are_all_here():
    assert [p.name[:2] for p in LESSONS][:6] == ["01", "02", "03", "04", "05", "06"]
    assert len(SOLUTIONS) == 6
    assert [p.name for p in STUDENT] == [p.name for p in SOLUTIONS]


# ------------------------------------------------------------------ every notebook runs
@pytest.mark.parametrize("path", LESSONS, ids=[p.stem for p in LESSONS])
def test_lesson_notebook_runs(path, tmp_path, monkeypatch):
    run_notebook(path, tmp_path, monkeypatch)
    assert list(tmp_path.iterdir()) == []  # a lesson writes no files


@pytest.mark.parametrize("path", SOLUTIONS, ids=[p.stem for p in SOLUTIONS])
def test_exercise_solution_runs_and_scores_full_marks(path, tmp_path, monkeypatch):
    namespace = run_notebook(path, tmp_path, monkeypatch)
    pairs = graded_functions(path)
    assert pairs
    for check, function in pairs:
        result = getattr(grading, check)(namespace[function])
        assert result.passed, result.report()


@pytest.mark.parametrize("path", STUDENT, ids=[p.stem for p in STUDENT])
def test_blank_student_version_runs_and_scores_zero(path, tmp_path, monkeypatch, capsys):
    namespace = run_notebook(path, tmp_path, monkeypatch)
    printed = capsys.readouterr().out
    for check, function in graded_functions(EXERCISES / "solutions" / path.name):
        result = getattr(grading, check)(namespace[function])
        expected = grading.MSG_NOT_IMPLEMENTED.format(function=function)
        assert result.score == 0 and result.feedback[-1] == expected
        assert expected in printed  # the notebook's own check cell says so


def test_student_versions_are_up_to_date():
    assert build.main(["check"]) == 0


def test_student_version_replaces_solutions_with_the_nbgrader_stub():
    for master, student in zip(SOLUTIONS, STUDENT, strict=True):
        text = student.read_text(encoding="utf-8")
        assert "BEGIN SOLUTION" not in text and "```otter" not in text
        assert "BEGIN TESTS" not in text and "assert_passed" not in text
        lines = master.read_text(encoding="utf-8").splitlines()
        n_regions = sum(line.strip() == "# BEGIN SOLUTION" for line in lines)  # in code
        assert text.count("raise NotImplementedError()") == n_regions >= 1


@pytest.mark.parametrize("path", LESSONS + SOLUTIONS, ids=[p.stem for p in LESSONS + SOLUTIONS])
def test_notebooks_are_clients_that_teach(path):
    text = path.read_text(encoding="utf-8")
    assert text.startswith("# ---\n# jupyter:\n")  # jupytext header with the kernelspec
    assert "format_name: percent" in text and "name: python3" in text
    assert text.count("# %% [markdown]") >= 3
    # tied to the chapter: its equations, sections or figures
    assert re.search(r"Eq\. 7\.\d\.\d|Eqs\. 7\.\d|Sec\. 7\.\d|Figure 7\.\d|chapter", text)
    assert "matplotlib.pyplot" not in text  # figures come from maxent_grid.plot (Figure-based)


@pytest.mark.parametrize(
    "path", LESSONS + SOLUTIONS + STUDENT, ids=[p.stem for p in LESSONS + SOLUTIONS + STUDENT]
)
def test_markdown_cells_hold_no_code(path):
    """Code after a markdown cell needs its own ``# %%`` line: as a script it runs either
    way, but in a notebook it would be text, and later cells would fail."""
    region = None
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if line.startswith("# %%"):
            region = "markdown" if "[markdown]" in line else "code"
        elif region == "markdown" and line.strip() and not line.startswith("#"):
            pytest.fail(f"{path.name}:{number} is code inside a markdown cell: {line!r}")


# --------------------------------------------------------- the Jupyter route (optional)
def test_notebooks_convert_to_valid_ipynb():
    import jupytext
    import nbformat

    for path in LESSONS + SOLUTIONS + STUDENT:
        notebook = jupytext.read(path)
        nbformat.validate(notebook)
        assert notebook.metadata["kernelspec"]["name"] == "python3"
        if path in LESSONS:
            assert any(cell.source.startswith("%matplotlib inline") for cell in notebook.cells), (
                f"{path.name}: the magic that makes Figure objects display"
            )


def test_a_lesson_runs_in_a_kernel_and_shows_figures():
    import ipykernel  # noqa: F401
    import jupytext
    import nbclient

    notebook = jupytext.read(LESSONS[0])
    client = nbclient.NotebookClient(notebook, timeout=120, kernel_name="python3")
    client.execute(cwd=str(NOTEBOOKS))
    images = [
        output
        for cell in notebook.cells
        for output in cell.get("outputs", [])
        if "image/png" in output.get("data", {})
    ]
    errors = [o for c in notebook.cells for o in c.get("outputs", []) if o.output_type == "error"]
    assert not errors and len(images) >= 3


# -------------------------------------------------------------- Otter-Grader (optional)
HARD_MIN_ANSWERS = {
    "softmin_backup": (
        "def softmin_backup(q_values, temperature):\n"
        "    q = np.asarray(q_values, dtype=float)\n"
        "    values = q.min(axis=1)\n"
        "    best = (q == values[:, None]) & np.isfinite(q)\n"
        "    return values, best / np.maximum(best.sum(axis=1, keepdims=True), 1)\n"
    ),
    "soft_backup": (
        "def soft_backup(P, cost, next_values, temperature, terminal):\n"
        "    with np.errstate(invalid='ignore'):\n"
        "        q = cost + np.where(P > 0, P * next_values, 0.0).sum(axis=-1)\n"
        "    values, policy = softmin_backup(q, temperature)\n"
        "    values[terminal] = next_values[terminal]\n"
        "    policy[terminal] = 0.0\n"
        "    return values, q, policy\n"
    ),
}


def _otter(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "otter", *args]
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    return done


def _scores(results: Path) -> dict[str, tuple[float, float, str]]:
    tests = json.loads(results.read_text(encoding="utf-8"))["tests"]
    return {t["name"]: (t["score"], t["max_score"], t["output"]) for t in tests if "score" in t}


def test_otter_assignment_builds_and_grades_a_solution_and_a_wrong_answer(tmp_path):
    import jupytext  # noqa: F401
    import nbformat
    import otter  # noqa: F401

    master = tmp_path / "ex2_softmin_backup.ipynb"
    source = (EXERCISES / "solutions" / f"{master.stem}.py").read_text(encoding="utf-8")
    nbformat.write(build.otter_master(source), master)
    _otter("assign", "--no-run-tests", master.name, "dist", cwd=tmp_path)
    (autograder,) = (tmp_path / "dist" / "autograder").glob("*.zip")

    # the solution notebook gets full marks
    solution_out = tmp_path / "solution-results"
    solution_out.mkdir()
    solution = tmp_path / "dist" / "autograder" / master.name
    _otter("run", "-a", str(autograder), "-o", str(solution_out), str(solution), cwd=tmp_path)
    scores = _scores(solution_out / "results.json")
    assert scores["softmin_backup"][:2] == (6, 6) and scores["soft_backup"][:2] == (6, 6)

    # a student who used a hard min gets partial credit and the diagnosis
    student = nbformat.read(tmp_path / "dist" / "student" / master.name, as_version=4)
    answered = 0
    for cell in student.cells:
        if "otter_answer_cell" in cell.metadata.get("tags", []):
            name = re.match(r"def (\w+)", cell.source).group(1)
            cell.source = HARD_MIN_ANSWERS[name]
            answered += 1
    assert answered == 2
    submission = tmp_path / "submission" / master.name
    submission.parent.mkdir()
    nbformat.write(student, submission)
    wrong_out = tmp_path / "wrong-results"
    wrong_out.mkdir()
    _otter("run", "-a", str(autograder), "-o", str(wrong_out), str(submission), cwd=tmp_path)
    scores = _scores(wrong_out / "results.json")
    for question in ("softmin_backup", "soft_backup"):
        score, max_score, output = scores[question]
        assert 0 < score < max_score == 6
        assert "Likely mistake (hard_min)" in output


# ----------------------------------------------------------------------- nbgrader
def _run_cells(notebook) -> dict[str, object]:
    """Execute the code cells in order; return the value of each graded cell's last line."""
    namespace: dict = {"__name__": "__main__"}
    values = {}
    for cell in notebook.cells:
        if cell.cell_type != "code":
            continue
        tree = ast.parse(cell.source)
        last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
        exec(compile(tree, "<cell>", "exec"), namespace)
        value = (
            eval(compile(ast.Expression(last.value), "<cell>", "eval"), namespace) if last else None
        )
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("grade") and not meta.get("solution"):
            values[meta["grade_id"]] = (value, meta["points"])
    return values


def test_nbgrader_autograded_cells_give_partial_credit(tmp_path, monkeypatch, capsys):
    import jupytext  # noqa: F401
    import nbformat

    monkeypatch.chdir(tmp_path)
    master = EXERCISES / "solutions" / "ex3_forward_visitation.py"
    source = build.nbgrader_source(master.read_text(encoding="utf-8"))
    nbformat.validate(source)
    kinds = [c.metadata["nbgrader"] for c in source.cells if "nbgrader" in c.metadata]
    assert {m["grade_id"] for m in kinds} == {"forward_step_code", "forward_step_tests"}
    # the solution earns every point of the autograded cell ...
    values = _run_cells(source)
    assert values == {"forward_step_tests": (6.0, 6.0)}
    # ... a student who forgot terminal states earns part of them
    for cell in source.cells:
        if cell.metadata.get("nbgrader", {}).get("solution"):
            cell.source = (
                "def forward_step(P, distribution, policy, terminal):\n"
                "    return np.einsum('s,sa,sat->t', distribution, policy, P)\n"
            )
    ((value, points),) = _run_cells(source).values()
    assert 0 < value < points
    assert "Likely mistake (forgot_terminal)" in capsys.readouterr().out


def test_nbgrader_sources_build_for_every_exercise(tmp_path):
    import jupytext  # noqa: F401
    import nbformat

    assert build.main(["nbgrader", str(tmp_path)]) == 0
    for master in SOLUTIONS:
        notebook = nbformat.read(tmp_path / "source" / master.stem / f"{master.stem}.ipynb", 4)
        nbformat.validate(notebook)
        ids = [
            c.metadata["nbgrader"]["grade_id"] for c in notebook.cells if "nbgrader" in c.metadata
        ]
        assert len(ids) == len(set(ids)) >= 2
        tests = [i for i in ids if i.endswith("_tests")]
        assert len(tests) == len(graded_functions(master))


def test_nbgrader_generates_and_autogrades_the_assignment(tmp_path):
    import nbformat

    assert build.main(["nbgrader", str(tmp_path)]) == 0
    (tmp_path / "nbgrader_config.py").write_text(
        'c = get_config()\nc.CourseDirectory.course_id = "maxent"\nc.CourseDirectory.root = "."\n'
    )
    name = "ex3_forward_visitation"

    def nbgrader(*args):
        done = subprocess.run(
            ["nbgrader", *args], cwd=tmp_path, capture_output=True, text=True, timeout=300
        )
        assert done.returncode == 0, done.stdout + done.stderr

    nbgrader("generate_assignment", name, "--force")
    released = nbformat.read(tmp_path / "release" / name / f"{name}.ipynb", 4)
    answers = {
        "right": "def forward_step(P, d, pi, terminal):\n"
        "    rho = d[:, None] * pi\n    rho[terminal] = 0.0\n"
        "    return np.einsum('sa,sat->t', rho, P) + np.where(terminal, d, 0.0)\n",
        "wrong": "def forward_step(P, d, pi, terminal):\n"
        "    return np.einsum('s,sa,sat->t', d, pi, P)\n",
        "blank": None,
    }
    for student, code in answers.items():
        notebook = nbformat.from_dict(released)
        for cell in notebook.cells:
            if code and cell.metadata.get("nbgrader", {}).get("solution"):
                cell.source = code
        folder = tmp_path / "submitted" / student / name
        folder.mkdir(parents=True)
        nbformat.write(notebook, folder / f"{name}.ipynb")
    nbgrader("autograde", name, "--create", "--force")
    nbgrader("export")
    rows = (tmp_path / "grades.csv").read_text().splitlines()
    header = rows[0].split(",")
    scores = {
        row.split(",")[header.index("student_id")]: float(row.split(",")[header.index("score")])
        for row in rows[1:]
    }
    assert scores["right"] == 6.0 and 0 < scores["wrong"] < 6.0 and scores["blank"] == 0.0


@pytest.mark.parametrize("path", SOLUTIONS, ids=lambda p: p.stem)
def test_otter_test_cells_cover_every_case_of_each_check_once(path):
    """ex5's Otter tests left out the case that catches an ignored regressor: an answer
    the check gives 5 of 6 got 5.000/5.000 from Otter."""
    text = path.read_text()
    tested = re.findall(r"grading\.(check_\w+)\(\s*\w+,\s*cases=\"([^\"]+)\"", text)
    checks = {check for check, _ in tested}
    assert checks, "no Otter test cells"
    for check in checks:
        cases = [case for name, case in tested if name == check]
        assert sorted(cases) == sorted(grading.case_names(check)), check


# ------------------------------------------------------ review probe 3 (fixC)
def test_lesson_08_shows_the_visitation_widening_with_slip(tmp_path, monkeypatch, capsys):
    """The lesson claimed the visitation widens with slip while its entropy fell (3.362,
    3.343, 3.342: nothing drew the agent out of the start room) and its panels had no start
    or goal markers."""
    path = NOTEBOOKS / "08_stochastic_dynamics_and_causal_entropy.py"
    namespace = run_notebook(path, tmp_path, monkeypatch)
    spread = namespace["spread"]
    assert spread[0] < spread[1] < spread[2]
    assert "slip 0.4: visit entropy" in capsys.readouterr().out  # the numbers are printed


def test_lessons_03_and_07_label_what_they_show(tmp_path, monkeypatch, capsys):
    """Lesson 03 printed "||lambda||_inf <= 1: 1.97" (a false inequality, not the IPM's
    label); lesson 07's title said "60 normal paths, then 5 detours" over bars sorted by
    rank."""
    run_notebook(NOTEBOOKS / "03_moment_matching_and_mmd.py", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "IPM over the class ||lambda||_inf <= 1" in out
    assert not re.search(r"\|\|lambda\|\|_inf <= 1: \d", out)
    source = (NOTEBOOKS / "07_anomalies_diagnostics_forecasting.py").read_text()
    assert "paths ranked by score, most anomalous first" in source
    assert "then 5 detours" not in source
