"""The learners' ``stationary_method``: the solver of their stationary forms (``horizon=None``).

Every public learner and loss that takes ``horizon=None`` passes ``stationary_method`` on to
each stationary ``soft_value_iteration`` / ``expected_visitation`` it makes: value iteration
(the default, the chapter's algorithm) or soft policy iteration (Newton's method; far fewer
iterations at discounts near 1).  Both solve the same fixed point, so the losses, gradients
and fits must agree to the solvers' tolerance; a spy on ``maxent_grid.dp``'s stationary
solver shows which one actually ran.  Finite horizons never use it, but it is still checked.

Tolerances.  Both solvers stop at the default ``tol = 1e-10`` (``DEFAULT_TOL``) on the
relative last change of ``V``.  For value iteration that bounds the error only up to the
factor ``discount / (1 - discount)`` (99 at discount 0.99: about 1e-8 relative), and in the
first-exit form up to the expected number of steps to exit (about 30 on this map: 3e-9);
policy iteration's evaluations are exact to rounding.  So losses and gradients are compared
to 1e-8 relative (measured: 1e-10 to 1e-9).  The fits take the same optimiser path from the
same start, so their results differ by the gradients' 1e-8 times the inverse curvature:
weights are compared to 1e-6 (measured: about 1e-11).
"""

from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable

import numpy as np
import pytest

import maxent_grid as mg
from maxent_grid import dp
from maxent_grid.irl import parametric_loss_and_gradient
from maxent_grid.irl.parametric import LinearCost

VI, PI = "value_iteration", "policy_iteration"
#: The discount of the discounted form: near 1, where policy iteration pays.
GAMMA = 0.99
#: Loss / gradient agreement: value iteration's error bound at GAMMA, 0.99 / 0.01 * 1e-10.
LOSS_RTOL = 1e-8
#: Fitted weights and costs: the gradients' agreement through the optimiser's path.
FIT_ATOL = 1e-6
#: The forms: (discount, description); ``horizon=None`` throughout.
FORMS = {"discounted": GAMMA, "first_exit": 1.0}
WEIGHTS = np.array([0.35, 0.7, 1.4, 1.05])  # (terrain:free, grass, water, step_length)


@pytest.fixture(scope="module")
def world() -> tuple[mg.GridWorld, list[mg.Trajectory]]:
    """A 10 x 10 random map (85 free cells, slip 0.1, one terminal goal) and 12 complete
    demonstrations (each ends in the goal: usable by every form, finite horizons too)."""
    grid = mg.make_random_map((10, 10), rng=3, slip=0.1)
    truth = np.array([0.5, 1.0, 2.0, 1.5])
    sol = mg.soft_value_iteration(grid.mdp, grid.features @ truth, horizon=None, method=PI)
    demos = mg.sample_trajectories(grid.mdp, sol, 14, rng=0, horizon=80)
    demos = [xi for xi in demos if grid.mdp.terminal[xi.states[-1]]][:12]
    assert len(demos) == 12
    return grid, demos


def finite_horizon(demos: list[mg.Trajectory]) -> int:
    """A finite horizon the (complete) demonstrations fit in."""
    return max(len(xi) for xi in demos)


@pytest.fixture
def spy(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The ``method`` of every stationary solve ``maxent_grid.dp`` makes (its
    ``_stationary_soft_value_iteration``, behind ``soft_value_iteration(horizon=None)`` and
    ``expected_visitation(horizon=None)``), in order."""
    calls: list[str] = []
    original = dp._stationary_soft_value_iteration

    def recording(*args):
        calls.append(args[-1])  # (..., tol, max_iter, method)
        return original(*args)

    monkeypatch.setattr(dp, "_stationary_soft_value_iteration", recording)
    return calls


def quiet(call: Callable[[], object]) -> object:
    """``call()`` with ConvergenceWarnings (fits cut at a small ``max_iter``) ignored."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mg.ConvergenceWarning)
        return call()


# Every public learner and loss that takes horizon=None, as a call of (world, form options).
# Fits run a few iterations / rounds: where convergence is not the point.
CALLS: dict[str, Callable] = {
    "maxent_loss_and_gradient": lambda grid, demos, **kw: mg.maxent_loss_and_gradient(
        grid, demos, WEIGHTS, **kw
    ),
    "parametric_loss_and_gradient": lambda grid, demos, **kw: parametric_loss_and_gradient(
        grid, demos, model=LinearCost(4), params=WEIGHTS, **kw
    ),
    "fit_maxent_linear": lambda grid, demos, **kw: mg.fit_maxent_linear(
        grid, demos, max_iter=2, **kw
    ),
    "fit_maxent_parametric": lambda grid, demos, **kw: mg.fit_maxent_parametric(
        grid, demos, model=LinearCost(4), initial_params=WEIGHTS, max_iter=2, **kw
    ),
    "fit_maxent_learch": lambda grid, demos, **kw: mg.fit_maxent_learch(
        grid, demos, regressor="gradient", n_rounds=2, base_cost=2.0, **kw
    ),
    "fit_maxent_kernel": lambda grid, demos, **kw: mg.fit_maxent_kernel(
        grid, demos, n_rounds=2, base_cost=2.0, **kw
    ),
    "fit_max_margin": lambda grid, demos, **kw: mg.fit_max_margin(
        grid, demos, n_rounds=2, base_cost=2.0, **kw
    ),
}
#: fit_max_margin's first-exit form collapses (zero-cost cycles at temperature 0), so it
#: is exercised in the discounted form only.
DISCOUNTED_ONLY = {"fit_max_margin"}
FUNCTIONS = {
    "maxent_loss_and_gradient": mg.maxent_loss_and_gradient,
    "parametric_loss_and_gradient": parametric_loss_and_gradient,
    "fit_maxent_linear": mg.fit_maxent_linear,
    "fit_maxent_parametric": mg.fit_maxent_parametric,
    "fit_maxent_learch": mg.fit_maxent_learch,
    "fit_maxent_kernel": mg.fit_maxent_kernel,
    "fit_max_margin": mg.fit_max_margin,
}


def call_cases() -> list:
    return [
        pytest.param(name, form, id=f"{name}-{form}")
        for name in CALLS
        for form in FORMS
        if not (form == "first_exit" and name in DISCOUNTED_ONLY)
    ]


# ------------------------------------------------------------------ the signature
@pytest.mark.parametrize("name", FUNCTIONS)
def test_every_stationary_learner_takes_the_keyword(name):
    """Keyword-only, default ``"value_iteration"``, documented by the one sentence."""
    parameter = inspect.signature(FUNCTIONS[name]).parameters["stationary_method"]
    assert parameter.kind is inspect.Parameter.KEYWORD_ONLY
    assert parameter.default == VI
    doc = inspect.getdoc(FUNCTIONS[name])
    assert "stationary_method : {'value_iteration', 'policy_iteration'}, default" in doc
    assert "The solver of the stationary forms (``horizon=None``); see" in " ".join(doc.split())


# ------------------------------------------------------------------ the spy
@pytest.mark.parametrize(("name", "form"), call_cases())
def test_the_requested_solver_is_the_one_that_runs(world, spy, name, form):
    """Policy iteration when asked, value iteration by default: every stationary solve the
    function makes (the spy records each) uses it."""
    grid, demos = world
    options = dict(horizon=None, discount=FORMS[form])
    quiet(lambda: CALLS[name](grid, demos, stationary_method=PI, **options))
    assert spy and set(spy) == {PI}
    spy.clear()
    quiet(lambda: CALLS[name](grid, demos, **options))
    assert spy and set(spy) == {VI}


def test_policy_iteration_takes_far_fewer_iterations(world, monkeypatch):
    """The point of the option: at discount 0.99 each of the loss's stationary solves takes
    a handful of Newton iterations against about log(1e-10) / log(0.99) = 2,300 sweeps."""
    grid, demos = world
    iterations: dict[str, list[int]] = {VI: [], PI: []}
    original = dp._stationary_soft_value_iteration

    def counting(*args):
        sol = original(*args)
        iterations[args[-1]].append(sol.n_iterations)
        return sol

    monkeypatch.setattr(dp, "_stationary_soft_value_iteration", counting)
    for method in (VI, PI):
        mg.maxent_loss_and_gradient(
            grid, demos, WEIGHTS, horizon=None, discount=GAMMA, stationary_method=method
        )
    assert len(iterations[VI]) == len(iterations[PI]) == 1
    assert iterations[PI][0] <= 15
    assert iterations[VI][0] >= 1000


# ------------------------------------------------------------------ the numbers agree
@pytest.mark.parametrize("form", FORMS)
def test_losses_and_gradients_agree(world, form):
    grid, demos = world
    for loss_of in (CALLS["maxent_loss_and_gradient"], CALLS["parametric_loss_and_gradient"]):
        options = dict(horizon=None, discount=FORMS[form])
        loss_vi, grad_vi = loss_of(grid, demos, **options)
        loss_pi, grad_pi = loss_of(grid, demos, stationary_method=PI, **options)
        assert loss_pi == pytest.approx(loss_vi, rel=LOSS_RTOL)
        scale = np.abs(grad_vi).max()
        np.testing.assert_allclose(grad_pi, grad_vi, rtol=0, atol=LOSS_RTOL * scale)


def test_the_default_is_value_iteration_bit_for_bit(world):
    """Passing ``stationary_method="value_iteration"`` is exactly the default call."""
    grid, demos = world
    options = dict(horizon=None, discount=GAMMA)
    default = mg.maxent_loss_and_gradient(grid, demos, WEIGHTS, **options)
    explicit = mg.maxent_loss_and_gradient(grid, demos, WEIGHTS, stationary_method=VI, **options)
    assert default[0] == explicit[0]
    np.testing.assert_array_equal(default[1], explicit[1])
    fit = mg.fit_maxent_linear(grid, demos, **options)
    same = mg.fit_maxent_linear(grid, demos, stationary_method=VI, **options)
    np.testing.assert_array_equal(fit.weights, same.weights)


@pytest.mark.parametrize("form", FORMS)
def test_fit_maxent_linear_converges_to_the_same_weights(world, form):
    grid, demos = world
    options = dict(horizon=None, discount=FORMS[form])
    vi = mg.fit_maxent_linear(grid, demos, **options)
    pi = mg.fit_maxent_linear(grid, demos, stationary_method=PI, **options)
    assert vi.converged and pi.converged
    assert pi.n_iterations == vi.n_iterations
    np.testing.assert_allclose(pi.weights, vi.weights, rtol=0, atol=FIT_ATOL)
    np.testing.assert_allclose(pi.history.loss[-1], vi.history.loss[-1], rtol=LOSS_RTOL)


@pytest.mark.parametrize("form", FORMS)
def test_fit_maxent_parametric_converges_to_the_same_params(world, form):
    grid, demos = world
    options = dict(
        horizon=None, discount=FORMS[form], model=LinearCost(4), initial_params=WEIGHTS, l2=0.0
    )
    vi = mg.fit_maxent_parametric(grid, demos, **options)
    pi = mg.fit_maxent_parametric(grid, demos, stationary_method=PI, **options)
    assert vi.converged and pi.converged
    assert pi.n_iterations == vi.n_iterations
    np.testing.assert_allclose(pi.params, vi.params, rtol=0, atol=FIT_ATOL)


@pytest.mark.parametrize(
    ("name", "form"),
    [
        pytest.param(name, form, id=f"{name}-{form}")
        for name in ("fit_maxent_learch", "fit_maxent_kernel", "fit_max_margin")
        for form in FORMS
        if not (form == "first_exit" and name in DISCOUNTED_ONLY)
    ],
)
def test_functional_learners_take_the_same_steps(world, name, form):
    """A few rounds of each functional learner: the same costs, objectives and moment gaps
    (each round's regressor is fitted to the model's counts, which agree to 1e-8).  Each
    round's objective is a difference ``demo cost - V(s_0)`` (over the temperature, 1 or,
    for max-margin, none) of two terms the size of a demonstration's cost, so the solvers'
    1e-8 relative error in ``V`` is relative to that size, not to the difference (at
    max-margin's collapsing cost, 242 from terms of about 1000)."""
    grid, demos = world
    discount = FORMS[form]
    options = dict(horizon=None, discount=discount)
    vi = CALLS[name](grid, demos, **options)
    pi = CALLS[name](grid, demos, stationary_method=PI, **options)
    assert pi.n_rounds == vi.n_rounds == 2
    np.testing.assert_allclose(pi.cost, vi.cost, rtol=0, atol=FIT_ATOL * np.abs(vi.cost).max())
    cost = np.asarray(vi.cost)
    scale = max(
        abs(float(np.sum(discount ** np.arange(len(xi)) * cost[xi.states[:-1], xi.actions])))
        for xi in demos
    )
    np.testing.assert_allclose(pi.history.loss, vi.history.loss, rtol=0, atol=LOSS_RTOL * scale)
    np.testing.assert_allclose(
        pi.history.gap_max, vi.history.gap_max, rtol=0, atol=LOSS_RTOL * vi.history.gap_max.max()
    )
    if vi.weights is not None:
        np.testing.assert_allclose(pi.weights, vi.weights, rtol=0, atol=FIT_ATOL)


def test_first_exit_divergence_is_still_reported_with_policy_iteration(world):
    """At zero weights the first-exit soft values go to -inf: both solvers say so (the
    learners' start search and line-search wall rely on it)."""
    grid, demos = world
    for method in (VI, PI):
        with pytest.raises(ValueError, match=r"the first-exit model .* diverges at these weights"):
            mg.maxent_loss_and_gradient(
                grid, demos, np.zeros(4), horizon=None, stationary_method=method
            )
        with pytest.raises(ValueError, match=r"first-exit .* did not converge .* Raise base_cost"):
            mg.fit_maxent_learch(
                grid, demos, horizon=None, n_rounds=2, base_cost=0.5, stationary_method=method
            )


# ------------------------------------------------------------------ finite horizons
@pytest.mark.parametrize("name", CALLS)
def test_finite_horizons_ignore_it(world, spy, name):
    """No stationary solve at all, and the same numbers bit for bit."""
    grid, demos = world
    options = dict(horizon=finite_horizon(demos), discount=GAMMA)
    vi = quiet(lambda: CALLS[name](grid, demos, **options))
    pi = quiet(lambda: CALLS[name](grid, demos, stationary_method=PI, **options))
    assert spy == []
    if isinstance(vi, tuple):  # a loss and its gradient
        assert pi[0] == vi[0]
        np.testing.assert_array_equal(pi[1], vi[1])
    else:
        np.testing.assert_array_equal(pi.cost, vi.cost)
        np.testing.assert_array_equal(pi.history.loss, vi.history.loss)


# ------------------------------------------------------------------ bad values
BAD_VALUES = [
    pytest.param(
        "newton",
        ValueError,
        r"^stationary_method == 'newton', must be 'value_iteration' or 'policy_iteration'\.$",
        id="unknown",
    ),
    pytest.param(
        "Policy_Iteration",
        ValueError,
        r"^stationary_method == 'Policy_Iteration', must be",
        id="case",
    ),
    pytest.param(
        None,
        TypeError,
        r"^stationary_method must be a str, 'value_iteration' or 'policy_iteration', got "
        r"NoneType\.$",
        id="None",
    ),
    pytest.param(1, TypeError, r"^stationary_method must be a str, .* got int\.$", id="int"),
]


@pytest.mark.parametrize("finite", [False, True], ids=["horizon=None", "finite_horizon"])
@pytest.mark.parametrize(("value", "error", "match"), BAD_VALUES)
@pytest.mark.parametrize("name", CALLS)
def test_bad_values_are_refused_naming_the_argument(world, name, value, error, match, finite):
    """Checked even with a finite horizon, where it is unused: a misspelt option must not
    pass.  The messages are ``dp._check_method``'s, naming ``stationary_method``."""
    grid, demos = world
    horizon = finite_horizon(demos) if finite else None
    with pytest.raises(error, match=match):
        CALLS[name](grid, demos, horizon=horizon, discount=GAMMA, stationary_method=value)


def test_the_messages_are_the_solvers_own(world):
    """The same check as ``soft_value_iteration(method=...)``, with the argument renamed."""
    grid, _ = world
    with pytest.raises(ValueError) as solver:
        mg.soft_value_iteration(grid.mdp, np.ones(grid.n_states), horizon=None, method="newton")
    with pytest.raises(ValueError) as learner:
        dp._check_method("newton", "stationary_method")
    assert str(learner.value) == "stationary_" + str(solver.value)


def test_learners_advise_their_own_argument_name(world, monkeypatch):
    """The solver's not-converged advice says method='policy_iteration'; a learner's
    argument is stationary_method, which its messages now name."""
    import maxent_grid.irl.functional as functional

    grid, demos = world

    def not_converged(*args, **kwargs):
        raise mg.ConvergenceWarning("did not converge: ... or use method='policy_iteration'")

    monkeypatch.setattr(functional, "_model_counts_unchecked", not_converged)
    with pytest.raises(ValueError) as caught:
        mg.fit_maxent_learch(grid, demos, horizon=None, discount=0.99, n_rounds=1)
    message = str(caught.value)
    assert "stationary_method='policy_iteration'" in message
    assert " method='policy_iteration'" not in message.replace("stationary_method", "")
