"""The README's Python examples run as printed (docs that drift fail here)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S)


def test_the_first_session_runs_and_its_comments_hold():
    blocks = python_blocks()
    assert blocks, "README.md has no ```python block"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102 - our own README
    grid, sol, vis, fit = (namespace[k] for k in ("grid", "sol", "vis", "fit"))
    assert sol.values.shape == (21, 21) and sol.policy.shape == (20, 21, 4)
    assert vis.states.shape == (21, 21) and vis.state_actions.shape == (20, 21, 4)
    s0 = grid.state_of(1, 1)
    assert sol.log_partition[s0] == -sol.values[0, s0]  # temperature 1
    assert fit.converged and fit.history.gap_max[-1] < 1e-5
    demo = namespace["demos"][0]
    import maxent_grid as mg

    assert demo.states[0] == s0  # the comment's s0 is the map's start
    expected = -mg.trajectory_cost(grid.mdp, namespace["cost"], demo) - sol.log_partition[s0]
    assert np.isclose(mg.trajectory_log_likelihood(grid.mdp, sol, demo), expected, rtol=1e-12)
