"""Shared fixtures and Hypothesis strategies for the dynamic-programming test suite.

The strategies draw tiny random MDPs (2-4 states, 2-3 actions, horizon 1-4) element by
element, so Hypothesis can shrink a failure to a small counterexample; the problems are the
:class:`reference.Problem` objects of ``tests/reference.py``.  ``PROPERTY_SETTINGS`` keeps the
property tests deterministic (``derandomize=True``, no example database) and quick.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from reference import INF, Problem, feasible_states

#: Settings shared by the property tests: deterministic, modest, no deadline.
PROPERTY_SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)

# Hypothesis's pytest plugin imports its patch writer (and through it libcst) only when a
# property fails; libcst's import raises a DeprecationWarning that the project's
# ``filterwarnings = error`` would turn into an INTERNALERROR hiding the real failure.
# Import it once here, with warnings silenced.
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    try:
        import hypothesis.extra._patching  # noqa: F401
    except ImportError:  # pragma: no cover - optional dependency of Hypothesis
        pass


@st.composite
def tiny_problems(
    draw,
    *,
    stochastic: bool | None = None,
    allow_terminal: bool = True,
    allow_inf: bool = True,
    min_temperature: float = 0.05,
    max_temperature: float = 5.0,
) -> Problem:
    """A random finite-horizon :class:`reference.Problem` with a feasible initial distribution.

    Parameters
    ----------
    stochastic : bool, optional
        Force deterministic (False) or stochastic (True) dynamics; drawn when None.
    allow_terminal : bool
        Allow terminal states (never all of them).
    allow_inf : bool
        Allow ``inf`` entries in the cost and the terminal cost.
    """
    S = draw(st.integers(2, 4), label="n_states")
    A = draw(st.integers(2, 3), label="n_actions")
    H = draw(st.integers(1, 4), label="horizon")
    is_stochastic = draw(st.booleans()) if stochastic is None else stochastic
    P = np.zeros((S, A, S))
    for s in range(S):
        for a in range(A):
            if is_stochastic:
                targets = draw(st.lists(st.integers(0, S - 1), min_size=1, max_size=2, unique=True))
                weights = [draw(st.integers(1, 4)) for _ in targets]
                P[s, a, targets] = np.array(weights, dtype=float) / sum(weights)
            else:
                P[s, a, draw(st.integers(0, S - 1))] = 1.0
    finite_cost = st.floats(-2.0, 3.0, allow_nan=False)
    cost_element = st.one_of(finite_cost, st.just(INF)) if allow_inf else finite_cost
    cost = np.array([[draw(cost_element) for _ in range(A)] for _ in range(S)])
    term_element = (
        st.one_of(st.floats(0.0, 2.0), st.just(INF)) if allow_inf else st.floats(0.0, 2.0)
    )
    c_T = np.array([draw(term_element) for _ in range(S)])
    if allow_terminal:
        terminal = np.array([draw(st.booleans()) for _ in range(S)])
        if terminal.all():
            terminal[0] = False
    else:
        terminal = np.zeros(S, dtype=bool)
    tau = draw(st.floats(min_temperature, max_temperature), label="temperature")
    problem = Problem(P, cost, c_T, terminal, np.full(S, 1.0 / S), H, tau)
    ok = feasible_states(problem)
    if not ok.any():
        # Make state 0 feasible: a terminal state with a finite terminal cost.
        terminal = terminal.copy()
        terminal[0] = True
        c_T = c_T.copy()
        c_T[0] = 0.0
        if terminal.all():
            terminal[1:] = False
        problem = problem.with_(terminal=terminal, terminal_cost=c_T)
        ok = feasible_states(problem)
    return problem.with_(initial=ok / ok.sum())


@pytest.fixture
def zero_cost_cycle_problem() -> Problem:
    """First exit where state 0 can loop at zero cost forever: soft values diverge at tau=1.

    State 0: action 0 stays, action 1 exits to the terminal state 1; all costs are zero.
    """
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    return Problem(
        P,
        np.zeros((2, 2)),
        np.zeros(2),
        np.array([False, True]),
        np.array([1.0, 0.0]),
        None,
        1.0,
        1.0,
    )


class FakeTerminal:
    """A stream that says it is a terminal (``isatty``) and keeps what is written to it, for
    the CLI's terminal-only output (progress bar, long-solve note)."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, text):
        self.text += text

    def flush(self):
        pass
