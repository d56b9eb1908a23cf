"""Linear MaxEnt inverse optimal control: the objective, its gradient and the fit.

For demonstrations ``xi_1..xi_N`` and a linear cost ``c = theta . phi`` the objective of
CONVENTIONS.md is

.. math::

    L(\\theta) = \\frac1N \\sum_i \\Big[\\frac{\\mathrm{cost}_\\theta(\\xi_i)}{\\tau}
                 + \\log Z_\\theta(s_0^i)\\Big],\\qquad
    \\nabla L = \\frac1\\tau\\Big(\\frac1N\\sum_i \\phi(\\xi_i)
                 - E_\\theta\\big[\\textstyle\\sum_t \\phi(s_t, a_t)\\big]\\Big),

a loss to *minimise*; its gradient is the moment gap of Eq. (7.2.1) (empirical minus expected
feature counts), the derivative the chapter computes "after eliminating p" (Sec. 7.2, Markov
structure).  The expectation is over the model started from the demonstrations' own start
states.

Two objectives, never mixed
---------------------------
* :func:`maxent_loss_and_gradient` computes ``L``.  With deterministic dynamics and
  ``discount=1`` ``L`` is the average negative log-likelihood
  ``-(1/N) sum_i log p(xi_i | s_0^i)``.  With stochastic dynamics it is the
  maximum-causal-entropy *dual*: its minimiser matches feature moments, but it is not a
  likelihood.  Nor is it one with ``discount < 1``: the demonstrations' costs are then
  discounted while ``log Z`` comes from the discounted recursion, whose policy is not the
  distribution ``exp(-discounted cost / tau) / Z`` over paths (summed over all paths,
  ``exp(-L(xi))`` is not 1); ``L`` stays the dual of the discounted moment matching.
* :func:`causal_nll_and_gradient` computes the causal negative log-likelihood
  ``-(1/N) sum_i sum_t log pi_t(a_t | s_t)`` and its exact gradient, which carries the extra
  term ``E[phi | s_t, a_t] - E[phi | s_t]`` along the *observed* transitions; it equals ``L``
  (up to the dynamics' own log-probabilities, which do not depend on ``theta``) for
  deterministic dynamics with ``discount=1``, and agrees with ``grad L`` only on average
  over the dynamics.  With ``discount < 1`` the two differ even for deterministic dynamics
  (the causal NLL is the likelihood of the discounted model's policy; ``L`` is not).

Weights are not identifiable in general (adding a constant to every step cost of a
fixed-horizon problem changes nothing): judge a fit by its visitation and held-out NLL.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import optimize

from .._validation import (
    FrozenArrays,
    as_float_array,
    check_discount,
    check_horizon,
    check_scalar,
    check_temperature,
    check_terminal_cost,
    linear_cost,
    readonly,
)
from ..dp import _check_mdp, _check_method, expected_visitation, soft_value_iteration
from ..exceptions import ConvergenceWarning
from ..grid import GridWorld
from ..mdp import TabularMDP
from ..softmin import _log_policy_entries
from ..trajectories import Trajectory, _as_trajectory_list, check_trajectory, feature_counts
from ._checks import (
    check_demonstrations_feasible,
    check_feature_array,
    check_horizon_size,
    refuse_boolean_weights,
    stable_norm,
)

__all__ = [
    "Problem",
    "FitHistory",
    "LinearFit",
    "maxent_loss_and_gradient",
    "causal_nll_and_gradient",
    "fit_maxent_linear",
]

MSG_TEMPERATURE_ZERO = (
    "temperature == 0 has no likelihood (log Z diverges); the temperature -> 0 limit is "
    "maximum margin planning: use fit_max_margin."
)


@dataclass(frozen=True, eq=False)
class Problem(FrozenArrays):
    """One planning problem: an MDP, its features and its demonstrations (validated).

    ``features`` and ``terminal_cost`` are read-only views of the arrays given, not copies
    (a large grid's ``(S, A, d)`` features are big): the caller's arrays stay writeable, and
    changing them changes the problem.
    """

    mdp: TabularMDP
    features: np.ndarray
    demonstrations: tuple[Trajectory, ...]
    terminal_cost: np.ndarray

    @property
    def n_features(self) -> int:
        return int(self.features.shape[-1])


def _check_features(features: Any, mdp: TabularMDP) -> np.ndarray:
    return check_feature_array(features, mdp.n_states, mdp.n_actions)


def make_problem(
    mdp: TabularMDP,
    features: Any,
    demonstrations: Any,
    *,
    horizon: int | None,
    terminal_cost: Any = None,
    label: str = "",
    what: str = "demonstration",
) -> Problem:
    """Validate one ``(mdp, features, demonstrations)`` triple against a horizon.

    With a finite horizon every demonstration must have exactly ``horizon`` steps or end in a
    terminal state earlier (a shorter path that stops elsewhere is not a complete sample of
    the model).  A demonstration may not end where the terminal cost is ``+inf``: with a
    finite horizon in any state, in the stationary forms (``horizon=None``) in a terminal
    state (the only states whose terminal cost the stationary model uses).
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon, allow_none=True)  # the type and >= 1 before the size
    if horizon is not None:
        check_horizon_size(horizon, mdp.n_states, mdp.n_actions)
    phi = _check_features(features, mdp)
    demos, _ = _as_trajectory_list(
        getattr(demonstrations, "trajectories", demonstrations), "demonstrations"
    )
    prefix = f"{label}{what}"
    for i, xi in enumerate(demos):
        name = f"{prefix} {i}"
        check_trajectory(mdp, xi, horizon=horizon, name=name)
        if horizon is not None and len(xi) < horizon and not mdp.terminal[xi.states[-1]]:
            paths = what if what != "held_out" else "held_out path"
            raise ValueError(
                f"{name} has {len(xi)} steps and ends in non-terminal state {int(xi.states[-1])}; "
                f"with horizon == {horizon} every {paths} must have {horizon} steps or end in a "
                "terminal state."
            )
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    for i, xi in enumerate(demos):
        last = int(xi.states[-1])
        if c_term[last] == np.inf and (horizon is not None or mdp.terminal[last]):
            raise ValueError(
                f"{prefix} {i} ends in state {last}, whose terminal_cost is +inf: the model "
                "gives it probability 0 (a demonstration must end where the terminal cost is "
                "finite)."
            )
    return Problem(mdp, readonly(phi), tuple(demos), readonly(c_term))


def _demo_terminal_costs(problem: Problem, horizon: int | None, gamma: float) -> np.ndarray:
    """``discount**len(xi) * terminal_cost(s_end)`` of each demonstration, where the model
    counts it: with a finite horizon at every end state (``V_horizon = terminal_cost``, and a
    terminal state keeps its terminal cost), in the stationary forms only at terminal states
    (the stationary model never uses the terminal cost of a non-terminal state; a
    discounted demonstration that stops elsewhere adds nothing)."""
    c_term, terminal = problem.terminal_cost, problem.mdp.terminal
    out = np.zeros(len(problem.demonstrations))
    for i, xi in enumerate(problem.demonstrations):
        last = int(xi.states[-1])
        if horizon is not None or terminal[last]:
            out[i] = gamma ** len(xi) * c_term[last]
    return out


def _check_feasible(
    problems: Sequence[Problem], horizon: int | None, gamma: float, what: str = "demonstration"
) -> None:
    """Every demonstration of every problem is a path the model can take (probability > 0):
    see :func:`~maxent_grid.irl._checks.check_demonstrations_feasible`.  Linear costs are
    finite, so this depends on the problems only, not on the weights."""
    for k, problem in enumerate(problems):
        check_demonstrations_feasible(
            problem.mdp,
            problem.demonstrations,
            problem.terminal_cost,
            horizon=horizon,
            discount=gamma,
            label=f"problem {k}: " if len(problems) > 1 else "",
            what=what,
        )


def _looks_like_demonstrations(value: Any) -> bool:
    """A Trajectory, a DemonstrationSet, or a list or tuple of Trajectory objects (an empty
    one too: it cannot be features, and the demonstrations check names the problem)."""
    if isinstance(value, Trajectory) or hasattr(value, "trajectories"):
        return True
    return isinstance(value, (list, tuple)) and all(isinstance(x, Trajectory) for x in value)


def _shift_grid_arguments(mdp: Any, features: Any, demonstrations: Any, weights: Any) -> tuple:
    """``f(grid, demos, weights)`` read as ``f(grid, None, demos, weights)``: the grid's own
    features fill the skipped slot (see :func:`_unpack_world`)."""
    if isinstance(mdp, GridWorld) and weights is None and _looks_like_demonstrations(features):
        return mdp, None, features, demonstrations
    return mdp, features, demonstrations, weights


def _unpack_world(world: Any, features: Any, demonstrations: Any) -> tuple[Any, Any, Any]:
    """``(mdp, features, demonstrations)`` of a :class:`GridWorld` call.

    ``fit(grid, demos)`` takes the grid's own features; ``fit(grid, features, demos)``
    overrides them.
    """
    if demonstrations is None and _looks_like_demonstrations(features):
        features, demonstrations = None, features
    return world.mdp, world.features if features is None else features, demonstrations


def _as_problems(
    problems: Any, features: Any, demonstrations: Any, horizon: int | None, terminal_cost: Any
) -> list[Problem]:
    """Accept ``(mdp, features, demos)``, ``(grid, demos)`` or a list of such tuples."""
    if isinstance(problems, GridWorld):
        problems, features, demonstrations = _unpack_world(problems, features, demonstrations)
    if isinstance(problems, TabularMDP):
        return [
            make_problem(
                problems, features, demonstrations, horizon=horizon, terminal_cost=terminal_cost
            )
        ]
    if features is not None or demonstrations is not None:
        raise TypeError(
            "pass either (mdp, features, demonstrations), (grid, demonstrations) or a list "
            f"of problems; got a {type(problems).__name__} as the first argument."
        )
    if not isinstance(problems, Sequence) or not problems:
        raise TypeError(
            "problems must be a TabularMDP or a non-empty list of "
            "(mdp, features, demonstrations) triples."
        )
    out = []
    names: dict[int, tuple[str, ...]] = {}  # feature names of problems on a grid's own features
    for k, item in enumerate(problems):
        if isinstance(item, Problem):
            out.append(item)
            continue
        if isinstance(item, Sequence) and len(item) == 2 and isinstance(item[0], GridWorld):
            names[k] = tuple(item[0].feature_names)
            item = _unpack_world(item[0], item[1], None)
        elif isinstance(item, Sequence) and len(item) in (3, 4) and isinstance(item[0], GridWorld):
            if item[2] is None or _looks_like_demonstrations(item[1]):
                names[k] = tuple(item[0].feature_names)
            item = (*_unpack_world(item[0], item[1], item[2]), *item[3:])
        if not isinstance(item, Sequence) or len(item) not in (3, 4):
            raise TypeError(
                f"problems[{k}] must be a (mdp, features, demonstrations) triple or a "
                "(grid, demonstrations) pair."
            )
        c_term = item[3] if len(item) == 4 else terminal_cost
        out.append(
            make_problem(
                item[0],
                item[1],
                item[2],
                horizon=horizon,
                terminal_cost=c_term,
                label=f"problem {k}: ",
            )
        )
    widths = {p.n_features for p in out}
    if len(widths) != 1:
        raise ValueError(
            f"all problems must have the same number of features, got {sorted(widths)}."
        )
    if len(set(names.values())) > 1:
        j = min(names)
        k = next(i for i in sorted(names) if names[i] != names[j])
        raise ValueError(
            f"problems {j} and {k} have different features, {list(names[j])} and "
            f"{list(names[k])}: "
            "one weight vector needs the same feature in each column (pass feature arrays "
            "built on one list of names)."
        )
    return out


#: How far above the last good loss a trial step into a diverging first-exit model is
#: put (relative), so that the line search steps back from it.
DIVERGED_LOSS_WALL = 1e3


class FirstExitDiverges(ValueError):
    """The first-exit MaxEnt model of these weights has no finite partition function."""


MSG_FIRST_EXIT_DIVERGES = (
    "the first-exit model (horizon=None, discount=1) diverges at these weights: its soft "
    "values go to -inf, because some cycle costs less per step than temperature * "
    "log(n_actions), so infinitely many paths share the mass ({detail}). Use weights that "
    "make every step cost more (initial_weights, or initial_params of a parametric fit), "
    "a discount < 1, or a finite horizon."
)


def _require_complete(problem: Problem, horizon: int | None, gamma: float) -> None:
    """The first-exit form models complete paths: every demonstration must end in a
    terminal state (a prefix scored as a complete path gave a negative NLL)."""
    if horizon is not None or gamma != 1.0:
        return
    terminal = problem.mdp.terminal
    for i, xi in enumerate(problem.demonstrations):
        if not terminal[xi.states[-1]]:
            raise ValueError(
                f"demonstration {i} ends in non-terminal state {int(xi.states[-1])} after "
                f"{len(xi)} steps; the first-exit form (horizon=None, discount=1) models "
                "complete paths, which end in a terminal state. Pass complete "
                "demonstrations, a discount < 1, or a finite horizon."
            )


#: The default first-exit start tries weights ``k * ones`` for these ``k`` in turn.
FIRST_EXIT_START_SCALES = tuple(2.0**k for k in range(11))


def _first_exit_start(evaluate: Any, n_weights: int) -> np.ndarray:
    """The default start of a first-exit fit: the first of ``k * ones`` (k = 1, 2, 4, ...,
    1024) at which the model exists (its soft values do not diverge); a higher
    temperature needs a higher cost per step."""
    for scale in FIRST_EXIT_START_SCALES:
        theta = np.full(n_weights, scale)
        try:
            evaluate(theta)
        except FirstExitDiverges:
            continue
        return theta
    largest = FIRST_EXIT_START_SCALES[-1]
    raise FirstExitDiverges(
        MSG_FIRST_EXIT_DIVERGES.format(detail=f"at every default start k * ones, k <= {largest:g}")
    )


def _first_exit_visitation(
    mdp, cost, tau, terminal_cost, start_dist, stationary_method: str = "value_iteration"
):
    """``expected_visitation`` of the first-exit form, or :class:`FirstExitDiverges`
    where the soft values diverge (it used to hand the learner a garbage gradient);
    ``stationary_method`` is its ``method``."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        try:
            ev = expected_visitation(
                mdp,
                cost,
                horizon=None,
                temperature=tau,
                terminal_cost=terminal_cost,
                initial=start_dist,
                method=stationary_method,
            )
        except ValueError as error:
            # a diverging value iteration hands on a policy that (all but) never exits
            diverged = any(issubclass(w.category, ConvergenceWarning) for w in caught)
            if not diverged and "never do" not in str(error):
                raise
            raise FirstExitDiverges(MSG_FIRST_EXIT_DIVERGES.format(detail=error)) from None
    for warning in caught:
        if issubclass(warning.category, ConvergenceWarning):
            detail = str(warning.message).replace(
                "method='policy_iteration'", "stationary_method='policy_iteration'"
            )  # the solver's advice, in the learner's own argument name
            raise FirstExitDiverges(MSG_FIRST_EXIT_DIVERGES.format(detail=detail))
        warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    return ev


def _model_visitation(
    problem: Problem,
    cost: np.ndarray,
    horizon: int | None,
    tau: float,
    gamma: float,
    stationary_method: str = "value_iteration",
) -> tuple[Any, np.ndarray]:
    """The model's expected visitation of ``cost``, started from the demonstrations' own
    start states (and those states): the model side of every MaxEnt gradient here.  The
    first-exit form raises :class:`FirstExitDiverges` where its values diverge.  The
    stationary forms (``horizon=None``) are solved by ``stationary_method``."""
    mdp, demos = problem.mdp, problem.demonstrations
    starts = np.array([xi.states[0] for xi in demos])
    start_dist = np.bincount(starts, minlength=mdp.n_states) / len(demos)
    if horizon is None and gamma == 1.0:
        ev = _first_exit_visitation(
            mdp, cost, tau, problem.terminal_cost, start_dist, stationary_method
        )
    else:
        ev = expected_visitation(
            mdp,
            cost,
            horizon=horizon,
            temperature=tau,
            discount=gamma,
            terminal_cost=problem.terminal_cost,
            initial=start_dist,
            method=stationary_method,
        )
    return ev, starts


def _problem_loss_and_gradient(
    problem: Problem,
    weights: np.ndarray,
    horizon: int | None,
    tau: float,
    gamma: float,
    stationary_method: str = "value_iteration",
) -> tuple[float, np.ndarray, float]:
    """Sum (not mean) over the problem's demonstrations of the loss terms, and the gradient."""
    _require_complete(problem, horizon, gamma)
    phi = problem.features
    cost = linear_cost(phi, weights)
    demos = problem.demonstrations
    counts = feature_counts(phi, list(demos), discount=gamma)  # (N, d)
    ev, starts = _model_visitation(problem, cost, horizon, tau, gamma, stationary_method)
    demo_costs = counts @ weights + _demo_terminal_costs(problem, horizon, gamma)
    log_z = -ev.values[starts] / tau
    if not np.isfinite(log_z).all():
        i = int(np.argmax(~np.isfinite(log_z)))
        raise ValueError(
            f"demonstration {i} starts in state {int(starts[i])}, from which no "
            "path is feasible under this cost (log Z = -inf)."
        )
    # each demonstration's cost minus V_0 first, in cost units: cost/tau and log Z can be
    # ~1e12 apiece (costs 1e6, tau 1e-6) and cancel to a loss of a few units
    loss_sum = float((demo_costs - ev.values[starts]).sum() / tau)
    if phi.ndim == 2:
        expected = ev.state_actions.sum(axis=1) @ phi
    else:
        expected = np.tensordot(ev.state_actions, phi, axes=([0, 1], [0, 1]))
    with np.errstate(over="ignore", invalid="ignore"):  # _check_gradient names an overflow
        grad_sum = (counts.sum(axis=0) - len(demos) * expected) / tau
    return loss_sum, grad_sum, float(len(demos))


def maxent_loss_and_gradient(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    weights: Any = None,
    *,
    horizon: int | None,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    stationary_method: str = "value_iteration",
) -> tuple[float, np.ndarray]:
    """The MaxEnt objective ``L(theta)`` of CONVENTIONS.md and its exact gradient.

    Parameters
    ----------
    mdp : TabularMDP, GridWorld, or a list of (mdp, features, demonstrations) triples
        With a :class:`~maxent_grid.GridWorld`, ``features`` defaults to the grid's own
        (``fit(grid, demonstrations)``).  With a list (whose items may also be
        ``(grid, demonstrations)`` pairs), ``features`` and ``demonstrations`` are omitted
        and ``L`` averages over all demonstrations of all problems.
    features : array_like, shape (n_states, n_features) or (n_states, n_actions, n_features)
    demonstrations : sequence of Trajectory (or a DemonstrationSet)
    weights : array_like, shape (n_features,)
        ``theta``; the cost is ``features @ theta``.
    horizon : int or None
        Finite horizon, or ``None`` for the stationary (discounted / first-exit) model.
    temperature : float, default 1.0
        Must be > 0 (the 0 limit is :func:`fit_max_margin`).
    discount : float, default 1.0
        Costs and features are discounted by ``discount**t`` on both sides.
    terminal_cost : array_like, shape (n_states,), optional
        ``c_T``, added to a demonstration's cost (discounted, ``discount**len(xi)``) at the
        state where it ends.  With a finite horizon it counts at every end state; in the
        stationary forms (``horizon=None``) only at terminal states, as in the model, which
        never uses the terminal cost of a non-terminal state (a discounted demonstration
        that stops in one adds nothing, and ``+inf`` there forbids nothing).
    stationary_method : {'value_iteration', 'policy_iteration'}, default 'value_iteration'
        The solver of the stationary forms (``horizon=None``); see
        :func:`~maxent_grid.soft_value_iteration`.  ``'policy_iteration'`` takes far fewer
        iterations at discounts near 1 (a 32x32 fit at discount 0.999: 1.9 s against 17.5 s).

    Returns
    -------
    loss : float
        ``(1/N) sum_i [cost(xi_i)/tau + log Z(s_0^i)]``: the average negative
        log-likelihood for deterministic dynamics with ``discount=1``, the
        maximum-causal-entropy dual otherwise (with ``discount < 1`` the soft recursion's
        ``log Z`` is not the log-sum over paths of their discounted costs, so
        ``exp(-L(xi))`` summed over all paths is not 1; see the module docstring).
        It is formed as ``(cost(xi_i) - V_0(s_0^i)) / tau``, so it carries the rounding of
        ``V_0``: an ulp or two of ``V_0`` divided by ``tau`` (an ulp of 4e6 is 4.7e-10, so
        up to about 1e-3 where costs add up to 4e6 at ``tau = 1e-6``); the gradient does
        not.
        :func:`~maxent_grid.trajectory_log_likelihood` sums ``log pi_t`` step by step and
        stays exact there (deterministic dynamics).
    gradient : ndarray, shape (n_features,)
        ``(mean_i phi(xi_i) - E[sum_t phi])/tau``: the gradient of the loss being minimised,
        the moment gap of Eq. (7.2.1) (Eq. 7.2.8 averaged).

    Raises
    ------
    ValueError
        For a demonstration the model gives probability 0 (a step whose soft Q-value is
        ``+inf``: the action risks, with positive probability, a state from which every
        path is forbidden, e.g. by ``terminal_cost = +inf``); the message names the
        demonstration, the step, the state and the action, as
        :func:`causal_nll_and_gradient`'s does.  Also for features beyond ``+-1e300``,
        whose feature counts would overflow.
    TypeError
        For boolean ``weights`` (a mask is not a weight vector).

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> demo = mg.Trajectory([0, 1, 2], [1, 1])
    >>> loss, grad = mg.maxent_loss_and_gradient(grid.mdp, grid.features, [demo],
    ...                                          [0.0, 1.0], horizon=2)
    >>> bool(loss > 0), grad.shape
    (True, (2,))

    The gradient imitation's ``MCEIRL`` follows, rebuilt with public calls (see the
    Notes): demonstration counts over ``s_0 .. s_H`` minus the model's expected counts over
    ``s_0 .. s_H`` started from the environment's ``initial_state_dist``.

    >>> import numpy as np
    >>> P = np.zeros((3, 2, 3))  # a 3-state chain: action 0 left, 1 right; no terminal state
    >>> for s in range(3):
    ...     P[s, 0, max(s - 1, 0)] = P[s, 1, min(s + 1, 2)] = 1.0
    >>> p0 = np.array([0.5, 0.5, 0.0])  # the environment's initial_state_dist
    >>> chain = mg.TabularMDP.from_dense(P, p0)
    >>> phi = np.eye(3)  # state features (imitation's default: one-hot observations)
    >>> theta, H = np.array([0.3, -0.2, 0.1]), 4  # cost weights (reward weights = -theta)
    >>> demos = [mg.Trajectory([0, 1, 2, 2, 2], [1, 1, 1, 1]),
    ...          mg.Trajectory([1, 2, 2, 1, 2], [1, 1, 0, 1])]
    >>> demo_counts = np.mean([phi[xi.states].sum(axis=0) for xi in demos], axis=0)  # t <= H
    >>> model = mg.expected_visitation(chain, phi @ theta, horizon=H, initial=p0)
    >>> (demo_counts - model.states @ phi).round(4)  # imitation's gradient, in cost terms
    array([-1.3151, -0.3745,  1.6896])
    >>> _, grad = mg.maxent_loss_and_gradient(chain, phi, demos, theta, horizon=H)
    >>> grad.round(4)  # this function's: t < H, the model started where the demos start
    array([-0.9875, -0.0594,  1.0469])

    Notes
    -----
    **Comparing with imitation's MCEIRL** (imitation 1.0.1).  Its gradient, written for
    costs (``reward = -cost``, so its reward weights are ``-theta``), is
    ``mean_i sum_{t=0}^{H} phi(s_t^i) - E[sum_{t=0}^{H} phi(s_t)]`` with the model started
    from the environment's ``initial_state_dist``.  This function's gradient (times
    ``tau``) counts ``t < H`` (the states where actions are taken; a state cost is paid by
    every action taken in its state, CONVENTIONS.md) and starts the model from the
    demonstrations' empirical start states.  The example above rebuilds imitation's
    number exactly: the demonstrations' counts over all ``H + 1`` states minus
    ``expected_visitation(mdp, cost, horizon=H, initial=env_p0).states @ phi``.  Both
    gradients vanish together only when ``env_p0`` is the demonstrations' start
    distribution and the final states' features also match.  The recipe assumes state
    features, demonstrations of exactly ``H`` steps and no terminal states (seals' models
    have none: an absorbing state is an ordinary self-loop, counted at every step, whereas
    a terminal state here is counted once, on arrival).  Also, imitation's
    ``MCEIRL(discount < 1)`` plans *undiscounted* (its ``_train_step`` calls
    ``mce_occupancy_measures`` without passing the discount on to ``mce_partition_fh``),
    while ``discount < 1`` here discounts the planning too: compare at ``discount=1``.
    """
    tau = check_temperature(temperature)
    if tau == 0.0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    gamma = check_discount(discount)
    horizon = check_horizon(horizon, allow_none=True)
    # checked even where unused (a finite horizon): a misspelt option must not pass
    _check_method(stationary_method, "stationary_method")
    mdp, features, demonstrations, weights = _shift_grid_arguments(
        mdp, features, demonstrations, weights
    )
    problems = _as_problems(mdp, features, demonstrations, horizon, terminal_cost)
    theta = _check_weights(weights, problems[0].n_features)
    _check_feasible(problems, horizon, gamma)
    loss, grad = _total_loss_and_gradient(problems, theta, horizon, tau, gamma, stationary_method)
    return loss, _check_gradient(grad, problems, tau)


def _check_weights(weights: Any, n_features: int, name: str = "weights") -> np.ndarray:
    if weights is None:
        raise TypeError(f"{name} is required (shape (n_features,)).")
    refuse_boolean_weights(weights, name)
    theta = as_float_array(weights, name)
    if theta.shape != (n_features,):
        raise ValueError(f"{name} has shape {theta.shape}, expected ({n_features},) (n_features,).")
    if not np.isfinite(theta).all():
        raise ValueError(f"{name} must be finite (no NaN or inf).")
    return theta


def _check_gradient(grad: np.ndarray, problems: Sequence[Problem], tau: float) -> np.ndarray:
    """The gradient, unless it overflowed: features (within +-1e300) whose moment gap
    divided by a tiny temperature leaves float64 raise instead of returning inf or NaN."""
    if np.isfinite(grad).all():
        return grad
    largest = max(float(np.abs(p.features).max(initial=0.0)) for p in problems)
    raise ValueError(
        f"the gradient overflows float64 (features up to {largest:g} in magnitude, "
        f"temperature == {tau!r}): the moment gap divided by the temperature is beyond "
        "float64; rescale the features or raise the temperature."
    )


def _total_loss_and_gradient(
    problems, theta, horizon, tau, gamma, stationary_method: str = "value_iteration"
) -> tuple[float, np.ndarray]:
    loss, grad, count = 0.0, np.zeros_like(theta), 0.0
    for problem in problems:
        l_k, g_k, n_k = _problem_loss_and_gradient(
            problem, theta, horizon, tau, gamma, stationary_method
        )
        loss += l_k
        grad += g_k
        count += n_k
    return loss / count, grad / count


def causal_nll_and_gradient(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    weights: Any = None,
    *,
    horizon: int,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
) -> tuple[float, np.ndarray]:
    """Causal negative log-likelihood ``-(1/N) sum_i sum_t log pi_t(a_t|s_t)`` and its gradient.

    Finite horizon only.  ``log pi_t(a|s) = (V_t(s) - Q_t(s, a))/tau``, so the exact
    gradient along a demonstration is ``sum_t (dQ_t(s_t, a_t) - dV_t(s_t))/tau``, where
    ``dV_t(s) = E[discounted feature counts from (t, s)]`` and
    ``dQ_t(s, a) = phi(s, a) + discount * sum_s' P(s'|s,a) dV_{t+1}(s')``.  For
    deterministic dynamics and ``discount=1`` this equals :func:`maxent_loss_and_gradient`;
    for stochastic dynamics the two gradients agree only in expectation over the dynamics,
    and with ``discount < 1`` they differ (only this one is a likelihood then).

    Parameters and returns as in :func:`maxent_loss_and_gradient` (``horizon`` must be an
    integer).  Memory: the soft solution of every step (``V``, ``Q`` and the policy,
    ``O(horizon * n_states * n_actions)``, checked against the machine's memory like
    :func:`~maxent_grid.soft_value_iteration`'s) plus ``O(n_states * n_actions *
    n_features)`` for ``dQ_t`` and ``dV_t``, whose demonstration terms are summed step by
    step.

    Raises
    ------
    ValueError
        For a demonstration the model gives probability 0 (``log pi_t(a_t | s_t) = -inf``,
        so the causal NLL is ``+inf`` and has no gradient): the message names the
        demonstration, the step, the state and the action, the same error as
        :func:`maxent_loss_and_gradient` raises.
    TypeError
        For boolean ``weights``.
    """
    tau = check_temperature(temperature)
    if tau == 0.0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    gamma = check_discount(discount)
    horizon = check_horizon(horizon)
    mdp, features, demonstrations, weights = _shift_grid_arguments(
        mdp, features, demonstrations, weights
    )
    problems = _as_problems(mdp, features, demonstrations, horizon, terminal_cost)
    theta = _check_weights(weights, problems[0].n_features)
    # never an infinite NLL with a finite gradient: a step of probability 0 is an error
    _check_feasible(problems, horizon, gamma)
    loss, grad, count = 0.0, np.zeros_like(theta), 0
    for problem in problems:
        m, phi = problem.mdp, problem.features
        phi_sa = (
            phi
            if phi.ndim == 3
            else np.broadcast_to(phi[:, None, :], (m.n_states, m.n_actions, phi.shape[-1]))
        )
        sol = soft_value_iteration(
            m,
            linear_cost(phi, theta),
            horizon=horizon,
            temperature=tau,
            discount=gamma,
            terminal_cost=problem.terminal_cost,
        )
        matrix = m.transition_matrix()
        d = phi.shape[-1]
        items = problem.demonstrations
        # every demonstration step (t, s_t, a_t), grouped by t: the gradient terms of step
        # t are added while dQ_t and dV_t are at hand, so no (H, S, A, d) array is kept
        times = np.concatenate([np.arange(len(xi)) for xi in items]).astype(np.intp)
        states = np.concatenate([xi.states[:-1] for xi in items]).astype(np.intp)
        actions = np.concatenate([xi.actions for xi in items]).astype(np.intp)
        order = np.argsort(times, kind="stable")
        first = np.searchsorted(times[order], np.arange(horizon + 1))
        terms = np.empty((times.size, d))  # dQ_t - dV_t of each step: O(N T d)
        dv_next = np.zeros((m.n_states, d))
        for t in range(horizon - 1, -1, -1):
            dq = phi_sa + gamma * (matrix @ dv_next).reshape(m.n_states, m.n_actions, d)
            dv = np.einsum("sa,sad->sd", sol.policy[t], dq)
            dv[m.terminal] = 0.0
            at_t = order[first[t] : first[t + 1]]
            with np.errstate(over="ignore", invalid="ignore"):  # see _check_gradient
                terms[at_t] = dq[states[at_t], actions[at_t]] - dv[states[at_t]]
            dv_next = dv
        end = 0
        for xi in items:
            t = np.arange(len(xi))
            s, a = xi.states[:-1], xi.actions
            # log pi in log space from Q (log of the stored policy underflows to -inf
            # for a possible but improbable move at low temperature)
            loss -= float(_log_policy_entries(sol.q_values[t, s], a, tau).sum())
            # summed per demonstration, in its order (the sums of the (H, S, A, d) version)
            with np.errstate(over="ignore", invalid="ignore"):  # see _check_gradient
                grad += terms[end : end + len(xi)].sum(axis=0) / tau
            end += len(xi)
            count += 1
    return loss / count, _check_gradient(grad / count, problems, tau)


# --------------------------------------------------------------------------- fitting
@dataclass(frozen=True, eq=False)
class FitHistory(FrozenArrays):
    """Record of a fit, one entry per objective evaluation.

    The first entry is at the initial weights.  L-BFGS records every evaluation it makes,
    line-search trial points included (but not a rejected trial step into a diverging
    first-exit model), so it has at least ``n_iterations + 1`` entries and usually exactly
    that many; exponentiated gradient (and Adam, in
    :func:`~maxent_grid.fit_maxent_parametric`) records the start and the accepted point of
    each iteration: exactly ``n_iterations + 1`` entries.  (The functional learners'
    history is one entry per round instead: see :class:`~maxent_grid.irl.FunctionalFit`.)

    Attributes
    ----------
    loss : ndarray, shape (n_evaluations,)
        The objective (``L`` plus regularisation).
    gap_norm : ndarray, shape (n_evaluations,)
        ``||grad L||_2 * tau``: the L2 norm of the feature-moment gap.
    gap_max : ndarray, shape (n_evaluations,)
        ``max_k |gap_k|``: the moment-matching metric of Eq. (7.2.3) over the linear class
        (features and their negations).
    step_size : ndarray, shape (n_evaluations,)
        :func:`fit_maxent_linear`: with L-BFGS the distance from the previous evaluation's
        point, with exponentiated gradient the step ``eta`` taken (0 at the first entry of
        both).  :func:`~maxent_grid.fit_maxent_parametric`: 0 with L-BFGS,
        ``learning_rate`` with Adam.
    """

    loss: np.ndarray
    gap_norm: np.ndarray
    gap_max: np.ndarray
    step_size: np.ndarray


@dataclass(frozen=True, eq=False)
class LinearFit(FrozenArrays):
    """The result of :func:`fit_maxent_linear`.

    Attributes
    ----------
    weights : ndarray, shape (n_features,)
    cost : ndarray or tuple of ndarray
        ``features @ weights`` for the problem (a tuple for several problems).
    history : FitHistory
    converged : bool
    n_iterations : int
    message : str
        Why the optimiser stopped.
    """

    weights: np.ndarray
    cost: Any
    history: FitHistory
    converged: bool
    n_iterations: int
    message: str


def fit_maxent_linear(
    mdp: Any,
    features: Any = None,
    demonstrations: Any = None,
    *,
    horizon: int | None,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    l2: float = 0.0,
    l1: float = 0.0,
    method: str = "lbfgs",
    initial_weights: Any = None,
    tol: float = 1e-6,
    max_iter: int = 500,
    step_size: float = 0.5,
    callback: Any = None,
    stationary_method: str = "value_iteration",
) -> LinearFit:
    """Fit a linear cost ``theta . phi`` by minimising the MaxEnt objective.

    Parameters
    ----------
    mdp, features, demonstrations, horizon, temperature, discount, terminal_cost
        As in :func:`maxent_loss_and_gradient` (a list of problems is accepted).
    l2, l1 : float, default 0
        Regularisation ``l2/2 ||theta||^2 + l1 ||theta||_1``.  Slack in the primal moment
        constraints is regularisation in the dual (Dudik et al. 2004): ``l1`` allows a
        max-norm moment gap of ``l1 * tau``, ``l2`` an L2 penalty on the gap.  A penalty
        that overflows float64 at the initial weights (or, with L-BFGS, whose gradient
        ``l2 * weights`` exceeds :data:`MAX_PENALTY_GRADIENT`, beyond which L-BFGS-B's own
        arithmetic overflows to NaN weights) is a ``ValueError`` naming ``l2`` (``l1``);
        a trial step into such weights is rejected like a diverging one.
    method : {"lbfgs", "exponentiated"}
        ``"lbfgs"``: scipy's L-BFGS-B (with ``l1`` the weights are split into positive and
        negative parts under bounds).  ``"exponentiated"``: exponentiated gradient
        ``theta <- theta * exp(-step_size * grad)``, which keeps every weight positive (and
        so costs positive for non-negative features); starts from ``initial_weights`` or 1.
    initial_weights : array_like, shape (n_features,), optional
        Defaults to zeros (L-BFGS) or ones (exponentiated).  A first-exit fit
        (``horizon=None`` with ``discount=1``, whose partition function is infinite at zero
        costs) starts from the first of ``k * ones``, ``k = 1, 2, 4, ..., 1024``, at which
        its model exists.  A first-exit model that diverges at the initial weights is a ValueError;
        a trial step into such weights is rejected (the line search sees a loss far above
        the last good one and steps back).
    tol : float, default 1e-6
        L-BFGS: stop when the max-norm of the (regularised) gradient is below ``tol``.
        Exponentiated: stop when the KKT conditions of the positive orthant hold to ``tol``
        (``max |theta_k grad_k| <= tol`` and ``grad_k >= -tol``).
    max_iter : int, default 500
    callback : callable, optional
        ``callback(evaluation, loss)`` after every objective evaluation (progress bars).
    step_size : float, default 0.5
        Exponentiated gradient only: the initial step, grown by 1.25 after every step that
        lowers the loss (up to ``20 * step_size``) and halved after one that does not ("bold
        driver").
    stationary_method : {'value_iteration', 'policy_iteration'}, default 'value_iteration'
        The solver of the stationary forms (``horizon=None``); see
        :func:`~maxent_grid.soft_value_iteration`.  ``'policy_iteration'`` takes far fewer
        iterations at discounts near 1 (a 32x32 fit at discount 0.999: 1.9 s against 17.5 s).

    Returns
    -------
    LinearFit
        ``weights``, ``cost``, ``history`` (loss, moment gap, step sizes), ``converged``.

    Notes
    -----
    At the optimum of the unregularised problem the moment gap vanishes: the fitted model
    matches the demonstrations' feature counts (Eq. 7.2.1), the maximum entropy
    distribution of Eqs. (7.2.4-7.2.7).
    """
    tau = check_temperature(temperature)
    if tau == 0.0:
        raise ValueError(MSG_TEMPERATURE_ZERO)
    gamma = check_discount(discount)
    horizon = check_horizon(horizon, allow_none=True)
    l2 = float(check_scalar(l2, "l2", min_value=0.0))
    l1 = float(check_scalar(l1, "l1", min_value=0.0))
    tol = float(check_scalar(tol, "tol", min_value=0.0, include_min=False))
    max_iter = int(check_scalar(max_iter, "max_iter", kind=int, min_value=1))
    if method not in ("lbfgs", "exponentiated"):
        raise ValueError(f"method == {method!r}, must be 'lbfgs' or 'exponentiated'.")
    # checked whichever method runs (L-BFGS does not use it: a NaN was silently ignored)
    check_scalar(step_size, "step_size", min_value=0.0, include_min=False)
    # checked even where unused (a finite horizon): a misspelt option must not pass
    _check_method(stationary_method, "stationary_method")
    problems = _as_problems(mdp, features, demonstrations, horizon, terminal_cost)
    _check_feasible(problems, horizon, gamma)
    d = problems[0].n_features
    # zero costs make the first-exit partition function infinite (every cycle is free)
    first_exit = horizon is None and gamma == 1.0
    default = np.zeros(d) if method == "lbfgs" and not first_exit else np.ones(d)
    theta0 = (
        default
        if initial_weights is None
        else _check_weights(initial_weights, d, "initial_weights")
    )

    record: dict[str, Any] = {"loss": [], "gap_norm": [], "gap_max": [], "step": []}
    if callback is not None:
        if not callable(callback):
            raise TypeError("callback must be callable as callback(evaluation, loss).")
        record["callback"] = callback

    if first_exit:
        if initial_weights is None:
            theta0 = _first_exit_start(
                lambda theta: _total_loss_and_gradient(
                    problems, theta, horizon, tau, gamma, stationary_method
                ),
                d,
            )
        else:
            try:
                _total_loss_and_gradient(problems, theta0, horizon, tau, gamma, stationary_method)
            except FirstExitDiverges as error:
                raise FirstExitDiverges(f"initial_weights: {error}") from None

    last_good: dict[str, Any] = {}

    def wall() -> tuple[float, np.ndarray, None]:
        # A trial step of the line search into weights where the loss cannot be used (never
        # the start, checked there).  +inf would end L-BFGS-B at once (its relative
        # reduction test); a finite wall above the last good loss, with that point's
        # gradient, makes its line search step back.
        loss, grad = last_good["loss"], last_good["grad"]
        return loss + DIVERGED_LOSS_WALL * (1.0 + abs(loss)), grad, None

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        if not np.isfinite(theta).all():
            raise ValueError(_weights_overflow_message(theta, last_good, problems, l2))
        try:
            loss, grad = _total_loss_and_gradient(
                problems, theta, horizon, tau, gamma, stationary_method
            )
        except FirstExitDiverges:
            return wall()  # weights whose first-exit model diverges
        grad = _check_gradient(grad, problems, tau)
        gap = grad * tau
        with np.errstate(over="ignore", invalid="ignore"):
            square = float(theta @ theta) if l2 else 0.0
            l2_part = 0.5 * l2 * square if l2 else 0.0
            l1_part = l1 * float(np.abs(theta).sum()) if l1 else 0.0
            pull = l2 * theta
        problem = _penalty_problem(square, l2_part, l1_part, pull, l2, l1, method)
        if problem:
            if last_good:
                return wall()  # a trial step to weights of an overflowing penalty
            raise ValueError(problem)
        loss += l2_part + l1_part
        grad = grad + pull
        last_good.update(loss=loss, grad=grad)
        return loss, grad, gap

    if method == "lbfgs":
        theta, converged, n_iter, message = _fit_lbfgs(objective, theta0, l1, tol, max_iter, record)
    else:
        theta, converged, n_iter, message = _fit_exponentiated(
            objective, theta0, l1, tol, max_iter, step_size, record
        )
    if not converged:
        warnings.warn(
            f"fit_maxent_linear did not reach tol={tol:g}: {message}; {_advice(message)}.",
            ConvergenceWarning,
            stacklevel=2,
        )
    costs = tuple(readonly(linear_cost(p.features, theta)) for p in problems)
    history = FitHistory(
        *(readonly(np.array(record[k])) for k in ("loss", "gap_norm", "gap_max", "step"))
    )
    return LinearFit(
        weights=readonly(theta),
        cost=costs[0] if len(costs) == 1 else costs,
        history=history,
        converged=converged,
        n_iterations=n_iter,
        message=message,
    )


#: Largest entry of the penalty's gradient ``l2 * weights`` passed to L-BFGS-B (or Adam):
#: their updates multiply gradients (``y . y``, ``grad**2``), which overflow float64 beyond
#: about ``1e154`` (NaN weights followed).
MAX_PENALTY_GRADIENT = 1e150


def _penalty_problem(
    square: float,
    l2_part: float,
    l1_part: float,
    pull: np.ndarray,
    l2: float,
    l1: float,
    method: str,
    weights: str = "weights",
    start: str = "initial_weights",
) -> str:
    """Why the regularisation ``l2/2 |w|^2`` (``square = |w|^2``, value ``l2_part``,
    gradient ``pull``) plus ``l1 |w|_1`` (value ``l1_part``) cannot be used at the starting
    ``weights`` (the argument ``start`` sets them), or ``""``."""
    largest = float(np.max(np.abs(pull), initial=0.0))
    if l2 and not np.isfinite(square):
        return (
            f"the initial {weights} are too large: |{weights}|^2 overflows float64, so the "
            f"penalty l2/2 |{weights}|^2 (l2 == {l2!r}) is infinite; use smaller {start}."
        )
    if not (np.isfinite(l2_part) and np.isfinite(largest)):
        return (
            f"l2 == {l2!r} is too large for these {weights}: the penalty l2/2 |{weights}|^2 "
            f"overflows float64 at the initial {weights}; use a smaller l2 (or smaller "
            f"{start})."
        )
    if not np.isfinite(l1_part + l2_part):
        return (
            f"l1 == {l1!r} is too large for these {weights}: the penalty l1 |{weights}|_1 (plus "
            f"the l2 term) overflows float64 at the initial {weights}; use a smaller l1 (or "
            f"smaller {start})."
        )
    if method in ("lbfgs", "adam") and largest > MAX_PENALTY_GRADIENT:
        return (
            f"l2 == {l2!r} is too large for these {weights}: the penalty's gradient l2 * "
            f"{weights} reaches {largest:.3g} at the initial {weights}, beyond the "
            f"{MAX_PENALTY_GRADIENT:g} the optimiser's float64 arithmetic handles (it "
            f"multiplies gradients); use a smaller l2 (or smaller {start})."
        )
    return ""


def _weights_overflow_message(theta, last_good, problems, l2, weights="weights") -> str:
    """The optimiser's ``weights`` came back NaN or inf: its arithmetic overflowed."""
    largest = max(float(np.abs(p.features).max(initial=0.0)) for p in problems)
    grad = last_good.get("grad")
    size = "" if grad is None else f" on gradients up to {float(np.abs(grad).max()):.3g}"
    return (
        f"the optimiser's {weights} overflowed to {float(theta[~np.isfinite(theta)][0])!r}: "
        f"its float64 arithmetic overflowed{size} (features up to {largest:g} in "
        f"magnitude, l2 == {l2!r}); rescale the features or use a smaller l2."
    )


def _record(record, loss, gap, step):
    record["loss"].append(float(loss))
    record["gap_norm"].append(stable_norm(gap))
    record["gap_max"].append(float(np.abs(gap).max(initial=0.0)))
    record["step"].append(float(step))
    if "callback" in record:
        record["callback"](len(record["loss"]), float(loss))


def _fit_lbfgs(objective, theta0, l1, tol, max_iter, record):
    d = theta0.size
    last = {"theta": None}
    # The last few evaluations, by the exact weights: the optimality check at the end
    # reads the gradient at ``result.x``, which L-BFGS has almost always just evaluated
    # (one full solve saved per fit: 23 solves for 22 recorded evaluations before).
    seen: dict[bytes, tuple] = {}

    def evaluate(theta):
        key = np.ascontiguousarray(theta, dtype=np.float64).tobytes()
        if key not in seen:
            if len(seen) >= 4:
                seen.pop(next(iter(seen)))
            seen[key] = objective(theta)
        return seen[key]

    if l1 > 0:

        def fun(z):
            theta = z[:d] - z[d:]
            loss, grad, gap = evaluate(theta)
            # objective already adds l1*|theta|; on the split variables that is l1*sum(z) at
            # the optimum, and its gradient is l1 on both halves.
            loss = loss - l1 * float(np.abs(theta).sum()) + l1 * float(z.sum())
            return loss, np.concatenate([grad, -grad]) + l1, gap

        z0 = np.concatenate([np.maximum(theta0, 0), np.maximum(-theta0, 0)])
        bounds = [(0, None)] * (2 * d)
    else:

        def fun(z):
            return evaluate(z)

        z0 = theta0.copy()
        bounds = None

    def wrapped(z):
        loss, grad, gap = fun(z)
        step = 0.0 if last["theta"] is None else stable_norm(z - last["theta"])
        last["theta"] = z.copy()
        if gap is not None:  # (None: a diverging trial step, rejected by the line search)
            _record(record, loss, gap, step)
        return loss, grad

    result = optimize.minimize(
        wrapped,
        z0,
        jac=True,
        method="L-BFGS-B",
        bounds=bounds,
        options={"maxiter": max_iter, "gtol": tol, "ftol": 1e-15, "maxfun": 4 * max_iter},
    )
    z = result.x
    theta = z[:d] - z[d:] if l1 > 0 else z
    _, grad, _ = evaluate(theta)
    if l1 > 0:
        # subgradient optimality: grad + l1 sign(theta) == 0 off zero, |grad| <= l1 at zero
        residual = np.where(
            theta != 0, np.abs(grad + l1 * np.sign(theta)), np.maximum(np.abs(grad) - l1, 0.0)
        )
    else:
        residual = np.abs(grad)
    return theta, *_tol_met(residual, tol, result)


#: What the ConvergenceWarning of a fit suggests, by why it stopped.
ADVICE_STALLED = (
    "loosen tol, or add l2 regularisation (a flat direction of the loss, e.g. from collinear "
    "features, limits how small the gradient can get)"
)
ADVICE_MAX_ITER = "raise max_iter, loosen tol, or add l2 regularisation"


def _advice(message: str) -> str:
    return ADVICE_STALLED if "no longer decreases" in message else ADVICE_MAX_ITER


def _tol_met(residual: np.ndarray, tol: float, result: Any) -> tuple[bool, int, str]:
    """``converged`` by the documented rule (max-norm of the optimality residual <= tol),
    not by scipy's ``success``, which is also True when the loss merely stopped decreasing
    (its ``ftol`` rule); then the message says so."""
    worst = float(residual.max(initial=0.0))
    message = str(result.message)
    if worst > tol and result.success:
        message = (
            f"L-BFGS-B stopped ({message}) with the gradient's max-norm at {worst:.3g} > "
            f"tol={tol:g}: the loss no longer decreases at float64 precision"
        )
    return worst <= tol, int(result.nit), message


def _fit_exponentiated(objective, theta0, l1, tol, max_iter, step_size, record):
    if (theta0 <= 0).any():
        raise ValueError("exponentiated gradient needs initial_weights > 0.")
    theta = theta0.copy()
    loss, grad, gap = objective(theta)
    _record(record, loss, gap, 0.0)
    eta = float(check_scalar(step_size, "step_size", min_value=0.0, include_min=False))
    # On the positive orthant the l1 term is l1 * sum(theta): its gradient is l1 everywhere
    # (objective() adds the term to the loss only, as L-BFGS splits the weights instead).
    grad = grad + l1
    for iteration in range(1, max_iter + 1):
        # KKT on the positive orthant: complementary slackness theta_k * grad_k == 0 and
        # dual feasibility grad_k >= 0 (an exact zero is never reached multiplicatively)
        kkt = np.maximum(np.abs(theta * grad), np.maximum(-grad, 0.0))
        if kkt.max(initial=0.0) <= tol:
            return theta, True, iteration - 1, "KKT conditions of the positive orthant hold to tol"
        while True:
            candidate = theta * np.exp(-eta * np.clip(grad, -50 / eta, 50 / eta))
            new_loss, new_grad, new_gap = objective(candidate)
            if new_loss <= loss + 1e-12 or eta < 1e-12:
                break
            eta *= 0.5
        theta, loss, grad = candidate, new_loss, new_grad + l1
        _record(record, loss, new_gap, eta)
        # bold driver: grow after a successful step (up to 20x the initial step), halve
        # after a failed one
        eta = min(eta * 1.25, 20.0 * step_size)
    return theta, False, max_iter, f"max_iter={max_iter} reached"
