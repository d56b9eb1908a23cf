"""Softmin dynamic programming and forward visitation (chapter Sec. 7.2, "Markov structure").

The backward pass is value iteration with the min replaced by a softmin
(CONVENTIONS.md, "Soft (softmin) dynamic programming")::

    Q_t(s, a) = c(s, a) + discount * sum_s' P(s' | s, a) V_{t+1}(s')
    V_t(s)    = softmin_tau Q_t(s, .)              V_H = c_T
    pi_t(a|s) = exp((V_t(s) - Q_t(s, a)) / tau)

and the forward pass pushes the initial distribution through the resulting policy::

    D_0 = p_0,   rho_t(s, a) = D_t(s) pi_t(a | s),
    D_{t+1}(s') = sum_{s,a} rho_t(s, a) P(s' | s, a) + [s' terminal] D_t(s').

With deterministic dynamics, ``exp(-V_0(s)/tau)`` is the partition function of
``p(xi) ∝ exp(-cost(xi)/tau)`` over all feasible paths from ``s`` (Eq. 7.2.7); with stochastic
dynamics the same recursion is the maximum *causal* entropy model (Ziebart et al. 2010).

Transitions are applied as sparse matrix-vector products (``P @ V`` backward, ``P.T @ rho``
forward); nothing here builds a dense ``(S, A, S)`` array.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.lib.mixins import NDArrayOperatorsMixin
from scipy.sparse.csgraph import breadth_first_order
from scipy.sparse.linalg import MatrixRankWarning, splu, spsolve

from ._auto import compiled_pass_suits
from ._validation import (
    SUM_TOLERANCE,
    FrozenArrays,
    as_dtype,
    as_float_array,
    check_cost,
    check_discount,
    check_distribution,
    check_dtype,
    check_horizon,
    check_horizon_size,
    check_memory,
    check_no_nan,
    check_scalar,
    check_temperature,
    check_terminal_cost,
    cost_steps,
    memory_error,
    readonly,
    store_as,
    sum_tolerance,
)
from .exceptions import ConvergenceWarning, StuckMassError
from .mdp import TabularMDP, check_mdp
from .softmin import _softmin_rows

__all__ = [
    "SoftSolution",
    "Visitation",
    "ExpectedVisitation",
    "soft_value_iteration",
    "forward_visitation",
    "expected_visitation",
]

#: Probability mass that reaches a non-terminal state with no allowed action.
MSG_DEAD_END = (
    "probability mass {mass:.3g} reaches non-terminal state(s) {states} {when}, where "
    "the policy row is all zeros (no allowed action): the initial distribution puts mass on "
    "states with no feasible trajectory (infinite value)."
)
#: Largest probability mass that may be lost at dead ends (rounding) before
#: :data:`MSG_DEAD_END` is raised; both backends use it.
LOST_MASS_TOLERANCE = 1e-9
#: Default relative tolerance of the stationary (infinite-horizon) iterations.
DEFAULT_TOL = 1e-10
#: Default iteration cap of the stationary iterations.
DEFAULT_MAX_ITER = 100_000
#: How often (in iterations) the stationary iteration checks for a constant drift.
STALL_CHECK_EVERY = 1000
#: The solvers of the stationary form (``soft_value_iteration(horizon=None, method=...)``).
STATIONARY_METHODS = ("value_iteration", "policy_iteration")
#: Policy iteration falls back to plain backups after this many evaluations that do not
#: shrink the Bellman residual (Newton's steps shrink it fast near the solution).
NEWTON_MAX_STALLS = 3
#: First exit: policy iteration gives up (not converged) after this many stops whose last
#: change times the expected steps to exit stays above ``tol``.
NEWTON_MAX_REFUSALS = 10
#: Policy iteration refuses to evaluate a policy that takes more than this many steps on
#: average to reach a terminal state (the evaluation's condition number): its solve would
#: be accurate to about ``eps * steps`` relative only.
POLICY_EVALUATION_MAX_STEPS = 1e9
#: Below this many bytes, expected_visitation keeps every V_t instead of checkpointing.
STORE_ALL_VALUES_BYTES = 256 * 2**20
#: Below this many bytes (``8 H S A``), expected_visitation keeps every ``pi_t`` of the
#: backward pass, so the forward pass recomputes nothing.
STORE_ALL_POLICIES_BYTES = 256 * 2**20

MSG_LOG_PARTITION_AT_ZERO = (
    "log_partition is undefined at temperature 0 (log Z = -V/tau diverges); "
    "use values (the optimal cost-to-go) instead."
)


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True, eq=False)
class SoftSolution(FrozenArrays):
    """The result of :func:`soft_value_iteration`.

    Attributes
    ----------
    values : ndarray, shape (horizon + 1, n_states), or (n_states,) when stationary
        Soft values ``V_t(s)``; ``values[horizon]`` is the terminal cost.  ``+inf`` marks a
        state from which every path is forbidden.
    q_values : ndarray, shape (horizon, n_states, n_actions), or (n_states, n_actions)
        ``Q_t(s, a)``; ``+inf`` at terminal states (they take no action) and for forbidden
        actions.
    policy : ndarray, shape (horizon, n_states, n_actions), or (n_states, n_actions)
        ``pi_t(a | s)``; rows sum to 1, except zero rows at terminal states and at states
        with no allowed action.
    temperature, discount : float
        The parameters the solution was computed with.
    horizon : int or None
        Number of actions of the finite-horizon problem; ``None`` for the stationary
        (discounted or first-exit) solution, whose arrays carry no time axis.
    converged : bool
        Always True for a finite horizon; for the stationary form, whether the iteration met
        ``tol``.
    n_iterations : int
        Backups performed.
    residual : float
        Final relative change of the values (0 for a finite horizon).
    """

    values: np.ndarray
    q_values: np.ndarray
    policy: np.ndarray
    temperature: float
    discount: float
    horizon: int | None
    converged: bool = True
    n_iterations: int = 0
    residual: float = 0.0

    @property
    def stationary(self) -> bool:
        """True for the infinite-horizon (time-invariant) solution."""
        return self.horizon is None

    @property
    def initial_values(self) -> np.ndarray:
        """``V_0(s)``, shape ``(n_states,)`` (the stationary ``V`` when stationary)."""
        return self.values if self.horizon is None else self.values[0]

    @property
    def log_partition(self) -> np.ndarray:
        """``log Z(s) = -V_0(s) / tau``, shape ``(n_states,)``; ``-inf`` where infeasible.

        Raises
        ------
        ValueError
            At temperature 0, where ``log Z`` diverges.
        """
        if self.temperature == 0.0:
            raise ValueError(MSG_LOG_PARTITION_AT_ZERO)
        return _log_partition(self.initial_values, self.temperature)

    def policy_at(self, t: int) -> np.ndarray:
        """The policy used at time ``t``, shape ``(n_states, n_actions)``.

        ``t`` is an integer time step (a numpy integer or a 0-d integer array will do):
        ``0 <= t < horizon`` for a finite horizon (no wrap-around: ``-1`` is not the last
        step), any ``t >= 0`` for a stationary solution, whose one policy is used at every
        time.

        Raises
        ------
        TypeError
            If ``t`` is not an integer (a float such as ``1.0``, a bool, a string).
        ValueError
            If ``t < 0``, or ``t >= horizon`` for a finite horizon.
        """
        t = int(check_scalar(t, "t", kind=int, min_value=0))
        if self.horizon is None:
            return self.policy
        if t >= self.horizon:
            raise ValueError(
                f"t == {t}, must be a time step in 0..{self.horizon - 1} (the solution's "
                f"horizon is {self.horizon}: its policies are pi_0 .. pi_{self.horizon - 1})."
            )
        return self.policy[t]


def _with_dtype(result: Any, dtype: np.dtype, **fields: str) -> Any:
    """``result`` (a frozen result) with its array ``fields`` in ``dtype``, each checked by
    :func:`~maxent_grid._validation.as_dtype` under the name given; ``result`` itself when
    they already are."""
    if all(getattr(result, field).dtype == dtype for field in fields):
        return result
    converted = {
        field: readonly(as_dtype(getattr(result, field), dtype, what))
        for field, what in fields.items()
    }
    return dataclasses.replace(result, **converted)


def _log_partition(values: np.ndarray, temperature: float) -> np.ndarray:
    """``-V_0 / tau`` in ``values``' dtype, divided in float64: a float32 ``V_0`` of 1e33 at
    ``tau = 1e-6`` would overflow to ``-inf`` ("infeasible"); a ValueError says so instead."""
    with np.errstate(over="ignore"):
        log_z = -values.astype(np.float64, copy=False) / temperature
    overflow = np.isinf(log_z) & np.isfinite(values)
    if overflow.any():
        state = int(np.argmax(overflow))
        raise ValueError(
            f"log_partition overflows float64: V_0[{state}] == {float(values[state]):.3g} "
            f"divided by temperature == {temperature:.3g} is beyond 1.8e308 (it would read "
            "as -inf, infeasible); work with values / temperature in cost units instead."
        )
    return readonly(as_dtype(log_z, values.dtype, "the log-partition values -V_0 / temperature"))


@dataclass(frozen=True, eq=False)
class Visitation(FrozenArrays):
    """The result of :func:`forward_visitation`.

    Attributes
    ----------
    states : ndarray, shape (horizon + 1, n_states), or (n_states,) for an occupancy
        Finite horizon: ``D_t(s)``, each row summing to 1 (mass that reaches a terminal
        state stays there).  Occupancy (``horizon=None``): the expected (discounted) number
        of visits, ``sum_t discount**t P(s_t = s, path not ended before t)``, so a terminal
        state counts once, when the path arrives and ends.
    state_actions : ndarray, shape (horizon, n_states, n_actions), or (n_states, n_actions)
        ``rho_t(s, a) = D_t(s) pi_t(a | s)``; for an occupancy, its discounted sum over time.
    horizon : int or None
        The horizon, or ``None`` for an occupancy.
    discount : float
        Discount applied to the occupancy (1 for time-indexed visitation).
    """

    states: np.ndarray
    state_actions: np.ndarray
    horizon: int | None
    discount: float = 1.0


@dataclass(frozen=True, eq=False)
class ExpectedVisitation(FrozenArrays, NDArrayOperatorsMixin):
    """The result of :func:`expected_visitation`: time-summed visitation and ``V_0``.

    The result also *is* the summed visitation ``sum_t rho_t`` of shape ``(S, A)``: it
    behaves as the array :attr:`state_actions` in numpy functions and arithmetic
    (``np.asarray(ev)``, ``ev.shape``, ``ev[s, a]``, ``ev.sum()``, ``ev * 2``,
    ``np.tensordot(ev, features, 2)``), while its attributes carry the rest.

    Attributes
    ----------
    state_actions : ndarray, shape (n_states, n_actions)
        ``sum_t discount**t rho_t(s, a)``.  This is the derivative of
        ``p_0 . V_0`` with respect to ``cost(s, a)``, so expected feature counts are
        ``np.tensordot(state_actions, features, 2)``.
    states : ndarray, shape (n_states,)
        Expected (discounted) number of visits, with a terminal state counted once on
        arrival (the definition of :class:`Visitation` occupancies).
    values : ndarray, shape (n_states,)
        ``V_0(s)`` (the stationary ``V`` when ``horizon`` is None).
    temperature, discount : float
    horizon : int or None
    """

    state_actions: np.ndarray
    states: np.ndarray
    values: np.ndarray
    temperature: float
    discount: float
    horizon: int | None

    @property
    def log_partition(self) -> np.ndarray:
        """``log Z(s) = -V_0(s) / tau``; raises at temperature 0."""
        if self.temperature == 0.0:
            raise ValueError(MSG_LOG_PARTITION_AT_ZERO)
        return _log_partition(self.values, self.temperature)

    # --- the array protocol: the result stands for state_actions ----------------------
    def __array__(self, dtype: Any = None, copy: bool | None = None) -> np.ndarray:
        if copy:
            return np.array(self.state_actions, dtype=dtype, copy=True)
        if dtype is None or np.dtype(dtype) == self.state_actions.dtype:
            return self.state_actions
        if copy is False:
            raise ValueError("converting ExpectedVisitation to another dtype needs a copy.")
        return self.state_actions.astype(dtype)

    # a result object all the same: equality is identity and it hashes, as every result
    __eq__ = object.__eq__
    __ne__ = object.__ne__
    __hash__ = object.__hash__

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        if any(isinstance(o, ExpectedVisitation) for o in kwargs.get("out", ())):
            raise TypeError(
                "an ExpectedVisitation is frozen and is not written into (ev += 1); compute "
                "a new array instead: ev.state_actions + 1."
            )
        plain = [x.state_actions if isinstance(x, ExpectedVisitation) else x for x in inputs]
        return getattr(ufunc, method)(*plain, **kwargs)

    def __getattr__(self, name: str) -> Any:
        # only reached for names the dataclass lacks: ndarray's (shape, sum, T, ...)
        state_actions = self.__dict__.get("state_actions")
        if name.startswith("_") or state_actions is None or not hasattr(state_actions, name):
            raise AttributeError(f"'ExpectedVisitation' object has no attribute {name!r}")
        return getattr(state_actions, name)

    def __len__(self) -> int:
        return len(self.state_actions)

    def __getitem__(self, index: Any) -> Any:
        return self.state_actions[index]

    def __iter__(self) -> Any:
        return iter(self.state_actions)

    def __contains__(self, value: Any) -> bool:
        return value in self.state_actions


# ------------------------------------------------------------------- sparse operators
def _operators(mdp: TabularMDP) -> tuple[sp.csr_array, sp.csr_array, np.ndarray]:
    """``P`` as a CSR matrix ``(S*A, S)``, its transpose as CSR, and terminal indices.

    Built once per MDP and cached on the (immutable) instance.
    """
    cached = mdp.__dict__.get("_operators")
    if cached is None:
        forward = mdp.transition_matrix()
        cached = (forward, sp.csr_array(forward.T), np.flatnonzero(mdp.terminal))
        mdp.__dict__["_operators"] = cached
    return cached


def _check_mdp(mdp: Any) -> TabularMDP:
    """:func:`maxent_grid.mdp.check_mdp` (the name the learners import)."""
    return check_mdp(mdp)


#: What to use where a horizon's ``(H, S, A)`` arrays do not fit in memory.
MSG_USE_FUSED = (
    "; expected_visitation sums the visitation in a fused pass without them (memory about "
    "sqrt(horizon) * n_states values), and sample_from_cost samples paths in the same way"
)


def _allocate_steps(
    shapes: tuple[tuple[int, ...], ...],
    horizon: int,
    what: str,
    dtype: Any = np.float64,
) -> tuple[np.ndarray, ...]:
    """Empty arrays of ``shapes`` (each led by a time axis of about ``horizon``) in
    ``dtype``, or a ValueError naming ``horizon`` and the memory they would need
    (:data:`MSG_USE_FUSED`): numpy's own errors ("Maximum allowed dimension exceeded")
    name neither."""
    n_bytes = np.dtype(dtype).itemsize * sum(int(np.prod(shape, dtype=object)) for shape in shapes)
    check_memory(n_bytes, "horizon", horizon, what, MSG_USE_FUSED)
    try:
        return tuple(np.empty(shape, dtype=dtype) for shape in shapes)
    except MemoryError:
        raise memory_error(n_bytes, "horizon", horizon, what, MSG_USE_FUSED) from None


def _check_checkpoint_memory(
    horizon: int, n_states: int, n_actions: int, checkpoint_every: int | None
) -> None:
    """Refuse a fused pass (:func:`_policies_forward`) whose checkpoints of ``V_t`` (every
    ``k``-th of ``horizon + 1`` vectors) and recomputed segment (``k`` more) would not fit
    in memory, naming ``horizon`` (and ``checkpoint_every`` if it was given)."""
    if checkpoint_every is None and horizon * n_states * n_actions * 8 <= STORE_ALL_POLICIES_BYTES:
        return
    if checkpoint_every is not None:
        spacing = checkpoint_every
    elif (horizon + 1) * n_states * 8 <= STORE_ALL_VALUES_BYTES:
        return
    else:
        spacing = max(1, math.isqrt(horizon - 1) + 1)  # ceil(sqrt(horizon)), exactly
    vectors = horizon // spacing + 2 + min(spacing, horizon)
    n_bytes = 8 * (vectors * n_states + 4 * n_states * n_actions)
    what = f"the fused pass's {vectors} value vectors (checkpoints every {spacing} steps)"
    hint = (
        "; a larger checkpoint_every stores fewer"
        if checkpoint_every is not None and spacing * spacing < horizon
        else ""
    )
    check_memory(n_bytes, "horizon", horizon, what, hint)


def _expected_next(matrix: sp.csr_array, values: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``sum_s' P(s'|s,a) values[s']`` as an ``(S, A)`` array (inf-safe: zeros are dropped)."""
    return (matrix @ values).reshape(shape)


def _backup(
    matrix: sp.csr_array,
    cost: np.ndarray,
    next_values: np.ndarray,
    temperature: float,
    discount: float,
    terminal_index: np.ndarray,
    terminal_values: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One soft Bellman backup: returns ``(V_t, Q_t, pi_t)`` from ``V_{t+1}``."""
    q_values = _expected_next(matrix, next_values, cost.shape)
    if discount != 1.0:
        q_values *= discount
    q_values += cost
    values, policy = _softmin_rows(q_values, temperature)
    if terminal_index.size:
        values[terminal_index] = terminal_values[terminal_index]
        policy[terminal_index] = 0.0
        q_values[terminal_index] = np.inf
    return values, q_values, policy


def _backup_rows(
    matrix: sp.csr_array,
    cost: np.ndarray,
    next_values: np.ndarray,
    temperature: float,
    discount: float,
    terminal: np.ndarray,
    terminal_values: np.ndarray,
    states: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The rows ``states`` of :func:`_backup`'s ``(V_t, Q_t, pi_t)`` in ``O(len(states) A)``
    work, for passes that read a few rows per step.  ``Q_t`` is the same bit for bit (a CSR
    product sums each row in the same order whichever rows it computes); ``V_t`` and
    ``pi_t`` agree to rounding (``_row_sum``'s BLAS product may sum a row in another order
    in a batch of another size)."""
    n_actions = cost.shape[1]
    rows = (states[:, None] * n_actions + np.arange(n_actions)).ravel()
    q_values = _expected_next(matrix[rows], next_values, (states.size, n_actions))
    if discount != 1.0:
        q_values *= discount
    q_values += cost[states]
    values, policy = _softmin_rows(q_values, temperature)
    ends = terminal[states]
    if ends.any():
        values[ends] = terminal_values[states[ends]]
        policy[ends] = 0.0
        q_values[ends] = np.inf
    return values, q_values, policy


#: ``backend="auto"`` compiles (numba) only when ``n_states * n_actions * horizon`` reaches
#: this, so small problems never pay the JIT start-up.
NUMBA_MIN_WORK = 2**25


def _compiled_backend(mdp: TabularMDP, horizon: int | None, backend: Any, who: str) -> bool:
    """Whether a finite-horizon pass of ``who`` runs on the compiled kernels
    (:mod:`maxent_grid._kernels`): ``backend`` checked, and ``"auto"`` decided as
    :func:`expected_visitation` documents it.  An ImportError, naming ``who``, when
    ``backend="numba"`` and the kernels cannot be imported; ``"auto"`` then runs numpy
    (a numba that is installed but fails to import, say)."""
    if not isinstance(backend, str) or backend not in ("auto", "numpy", "numba"):
        raise ValueError(f"backend == {backend!r}, must be 'auto', 'numpy' or 'numba'.")
    compiled = horizon is not None and (
        backend == "numba"
        or (
            backend == "auto"
            and mdp.n_states * mdp.n_actions * horizon >= NUMBA_MIN_WORK
            and importlib.util.find_spec("numba") is not None
            and compiled_pass_suits(mdp)
        )
    )
    if compiled:
        try:
            from . import _kernels  # noqa: F401  (imported here for the message below)
        except ImportError as error:
            if backend == "auto":
                return False
            raise ImportError(
                f"{who}(backend='numba') needs numba: pip install numba "
                "(or pip install 'maxent_grid[fast]')."
            ) from error
    return compiled


# ------------------------------------------------------------------ backward passes
def soft_value_iteration(
    mdp: TabularMDP,
    cost: Any,
    *,
    horizon: int | None,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    method: str = "value_iteration",
    dtype: Any = np.float64,
) -> SoftSolution:
    """Soft (softmin) value iteration: the MaxEnt backward pass.

    Parameters
    ----------
    mdp : TabularMDP
        The dynamics.
    cost : array_like, shape (n_states,), (n_states, n_actions) or (horizon, n_states, n_actions)
        ``c(s, a)``; a state cost is paid by every action taken in that state.  ``+inf``
        forbids an action.  Terminal states accrue no cost.  With a finite horizon the cost
        may change with time: ``cost[t]`` is ``c_t(s, a)``, paid by the action taken at
        step ``t`` (Sec. 7.2: "nothing essentially different about making each weight or
        cost a function of t"; its footnote 7 warns that such costs can make decisions
        time-inconsistent).  Broadcast a time-varying state cost to ``(horizon, n_states,
        n_actions)``; :func:`expected_visitation` takes constant costs only.
    horizon : int or None
        Number of actions ``H >= 1`` of the finite-horizon problem, or ``None`` for the
        stationary fixed point (needs ``discount < 1`` or terminal states: first exit).
        In the first-exit form, states from which no policy of allowed actions reaches a
        terminal state of finite cost with probability 1 have ``V = +inf`` (no path from
        them exits for sure; :func:`first_exit_support`) and a zero policy row.
    temperature : float, default 1.0
        ``tau >= 0`` in ``p(xi) ∝ exp(-cost(xi)/tau)``; ``0`` is exact hard-min value
        iteration (ties split evenly among minimising actions; actions whose ``Q`` is
        within ``TIE_RTOL * max(1, |min Q|)`` of the minimum count as tied, with
        ``maxent_grid.softmin.TIE_RTOL = 1e-10``, so that sums of the same costs taken in
        different orders still tie).  Where optimal paths
        branch, that even split is not the limit ``tau -> 0`` of the soft policy, which
        weights each tied action by its number of optimal continuations (the path
        distribution tends to the uniform one over optimal paths): on an open 3 x 4 grid,
        with the goal in the far corner enforced at horizon 5, the first move is split
        0.5 / 0.5 at ``tau = 0`` and 0.6 / 0.4 (6 and 4 of the 10 shortest paths) at
        ``tau = 1e-8``.
    discount : float, default 1.0
        Discount in ``(0, 1]`` applied to the next value.
    terminal_cost : array_like, shape (n_states,), optional
        ``c_T``: ``V_H = c_T``, and ``V_t(g) = c_T(g)`` at every ``t`` for a terminal state
        ``g``.  ``+inf`` forbids ending in a state.  Defaults to 0.  Finite terminal costs
        may reach ``+-1e300``, as costs may, but float64 rounding applies: a value of size
        ``|c_T|`` carries no step costs below about ``|c_T| * 2.2e-16``.  Where that
        swallows the differences between the actions' ``Q`` (step costs of 1 beside
        ``c_T = 1e200`` or ``-1e300``), the policy follows rounding, not the costs, and
        the two ``method`` s may return different policies; shift such a cost (every path
        of a first-exit problem pays the terminal cost of the goal it reaches, so a
        common goal cost can be subtracted: the policy is unchanged and ``V`` drops by it).
    tol, max_iter : float, int
        Stationary form only: stop when ``max |V_new - V| <= tol * max(1, |V_new|)`` and,
        at a positive temperature, every state's ``|V_new - V|`` is at most
        ``max(tol * temperature, 4 ulp of V_new)`` (the policy magnifies errors in ``V``
        by ``1 / temperature``); or warn with a :class:`~maxent_grid.ConvergenceWarning`
        after ``max_iter`` backups.  The rule bounds the last change, not the error: a
        discounted backup contracts by ``discount``, so ``V`` can still be up to
        ``discount / (1 - discount)`` times the last change from the fixed point (999x at
        discount 0.999); lower ``tol`` where that matters.
    method : {"value_iteration", "policy_iteration"}, default "value_iteration"
        Stationary form only.  ``"value_iteration"`` repeats the backup above, which
        contracts by ``discount`` per sweep: about ``log(tol) / log(discount)`` sweeps,
        23,000 at discount 0.999 and beyond the default ``max_iter`` at 0.99999.
        ``"policy_iteration"`` is soft policy iteration (Newton's method on the soft
        Bellman equation): after each backup it evaluates the backup's policy exactly,
        solving ``(I - discount P_pi) V = sum_a pi (c + tau log pi)`` by sparse LU on the
        states of finite value, so it converges in a few dozen iterations at any discount
        (each costs a sparse factorisation: on terrain-512, 230,686 states, about 3.5 s).
        Where an evaluation fails (a singular system, or in the first-exit form a policy
        that takes more than ``POLICY_EVALUATION_MAX_STEPS`` = 1e9 steps on average to
        exit, whose solve float64 cannot resolve) or stops shrinking the Bellman residual,
        it goes on with plain backups.  Both methods stop by the rule above on the last
        backup and return that backup's ``(V, Q, pi)``; in the first-exit form policy
        iteration also needs the last change times the expected number of steps to exit
        within ``tol`` (the error bound of a first-exit fixed point: its jumps could
        otherwise stop on the ever slower fall of values that diverge to ``-inf``).
    dtype : {numpy.float64, numpy.float32}, default numpy.float64
        The precision of the returned arrays.  Every backup is computed in float64 either
        way, so a float32 solution is the float64 one rounded, bit for bit, in half the
        memory (``8 H S A + 4 (H + 1) S`` bytes instead of ``16 H S A + 8 (H + 1) S``:
        ``q_values`` and ``policy``, then ``values``).  Rounded to float32, values near
        ``1e6`` keep about 0.06 of a cost unit, and probabilities below about ``1.2e-38``
        lose relative precision (below ``1.4e-45`` they become 0).  Functions that read
        the solution work in float64 from it: :func:`forward_visitation` and the samplers
        read ``policy`` one step at a time (no float64 copy of the whole array), and
        :func:`~maxent_grid.trajectory_log_likelihood` reads ``q_values``, so it stays
        finite where a rounded policy entry is 0.  A finite value beyond float32's range
        (``3.4e38``) is a ValueError, not ``inf``; so is a ``log_partition`` beyond it.

    Returns
    -------
    SoftSolution
        ``values`` ``(H+1, S)``, ``q_values`` and ``policy`` ``(H, S, A)``, and the
        ``log_partition`` property ``-V_0 / tau``; without the time axis when stationary.
        Arrays in ``dtype``.

    Notes
    -----
    The recursion is the chapter's softmin value iteration (Sec. 7.2, "Markov structure"):
    ``Q_t = c + discount * P V_{t+1}``, ``V_t = -tau log sum_a exp(-Q_t/tau)``.  With
    deterministic dynamics and ``discount == 1``, ``exp(-V_0(s)/tau) = sum_xi
    exp(-cost(xi)/tau)`` over all feasible paths from ``s`` (Eq. 7.2.7).  A discount < 1
    discounts the entropy too (each later step acts as if at temperature
    ``discount**t * tau``), so the path distribution is then *not* proportional to
    ``exp(-discounted cost/tau)``.  With stochastic dynamics it is the maximum causal
    entropy model, whose policy minimises the free energy ``E[sum_t c + tau log pi_t] +
    E[c_T]``.  Computed in log space: stable for costs up to ``1e6`` and ``tau`` down to
    ``1e-6``.

    References
    ----------
    B. D. Ziebart, J. A. Bagnell, A. K. Dey. Modeling interaction via the principle of
    maximum causal entropy. ICML 2010.

    Examples
    --------
    Three cells in a row, the right one a goal; each step costs 1:

    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4,
    ...                               temperature=0.0)
    >>> sol.values[0]
    array([2., 1., 0.])
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon, allow_none=True)
    tau = check_temperature(temperature)
    gamma = check_discount(discount)
    if horizon is None and cost_steps(cost) is not None:
        raise ValueError(
            f"cost has shape {np.shape(cost)}: a time-varying cost (horizon, n_states, n_actions) "
            "needs a finite horizon; the stationary form (horizon=None) takes a cost of shape "
            "(n_states,) or (n_states, n_actions)."
        )
    cost = check_cost(cost, mdp.n_states, mdp.n_actions, steps=horizon)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    # checked even where unused (a finite horizon): a misspelt option must not pass
    tol = float(check_scalar(tol, "tol", min_value=0.0, include_min=False))
    max_iter = int(check_scalar(max_iter, "max_iter", kind=int, min_value=1))
    _check_method(method)
    dtype = check_dtype(dtype)
    matrix, _, terminal_index = _operators(mdp)
    shape = (mdp.n_states, mdp.n_actions)

    if horizon is None:
        sol = _stationary_soft_value_iteration(
            matrix, cost, c_term, tau, gamma, terminal_index, mdp, tol, max_iter, method
        )
        return _with_dtype(
            sol, dtype, values="the values V", q_values="the q_values Q", policy="the policy"
        )

    values, q_values, policy = _allocate_steps(
        ((horizon + 1, mdp.n_states), (horizon, *shape), (horizon, *shape)),
        horizon,
        "the solution's values, q_values and policy (horizon, n_states, n_actions)",
        dtype,
    )
    store_as(values[horizon], c_term, "the terminal costs c_T")
    next_values = c_term  # V_{t+1}, carried in float64 whatever dtype stores
    for t in range(horizon - 1, -1, -1):
        next_values, q_t, policy[t] = _backup(
            matrix,
            cost if cost.ndim == 2 else cost[t],
            next_values,
            tau,
            gamma,
            terminal_index,
            c_term,
        )
        store_as(values[t], next_values, f"the values V_{t}")
        store_as(q_values[t], q_t, f"the q_values Q_{t}")
    return SoftSolution(
        values=readonly(values),
        q_values=readonly(q_values),
        policy=readonly(policy),
        temperature=tau,
        discount=gamma,
        horizon=horizon,
        converged=True,
        n_iterations=horizon,
    )


def _policy_settled(
    new: np.ndarray,
    old: np.ndarray,
    tol: float,
    tau: float,
    matrix: sp.csr_array,
    cost: np.ndarray,
    gamma: float,
) -> bool:
    """Whether the last change of the values also leaves the policy settled.

    The policy ``exp((V - Q) / tau)`` magnifies an error in ``V`` by ``1 / tau``, so a
    relative change of ``tol`` is not enough at small temperatures (costs 1e6 at
    ``tau = 1e-6`` once stopped with the policy at ``[1, 0]`` for ``[0.618, 0.382]``): the
    absolute change of every state must also be at most ``tol * tau``, or its own
    rounding floor, below which no iteration can go: 4 ulp of the largest term its
    backup adds, ``|V(s)|`` or ``|c(s, a)| + discount sum_s' P(s'|s, a) |V(s')|`` (costs of
    1e6 that cancel against the next values to a ``V`` of 1e5 leave rounding cycles of
    several ulp of ``V``, which never settled).  The floor is per state and looks only at
    the state's successors: one expensive state elsewhere (even an unreachable one) must
    not loosen it for the others.
    """
    finite = np.isfinite(new) & np.isfinite(old)
    step = np.abs(new[finite] - old[finite])
    eps = np.finfo(np.float64).eps
    if np.all(step <= np.maximum(tol * tau, 4.0 * eps * np.abs(new[finite]))):
        return True  # within the floor of V itself, never above the full floor
    bound = np.abs(np.where(np.isfinite(cost), cost, 0.0)).max(initial=0.0)
    bound += gamma * np.abs(old[np.isfinite(old)]).max(initial=0.0)
    if np.any(step > max(tol * tau, 4.0 * eps * max(bound, np.abs(new[finite]).max()))):
        return False  # above the full floor of every state: no need to compute it
    magnitude = np.where(np.isfinite(old), np.abs(old), 0.0)
    with np.errstate(invalid="ignore"):
        terms = np.abs(cost) + gamma * _expected_next(matrix, magnitude, cost.shape)
    largest = np.where(np.isfinite(cost), terms, 0.0).max(axis=1)
    scale = np.maximum(np.abs(new), largest)[finite]
    floor = 4.0 * np.finfo(np.float64).eps * scale
    return bool(np.all(step <= np.maximum(tol * tau, floor)))


def _relative_change(new: np.ndarray, old: np.ndarray) -> float:
    same = new == old  # also covers inf == inf
    with np.errstate(invalid="ignore"):
        diff = np.where(same, 0.0, np.abs(new - old))
        scale = np.maximum(1.0, np.where(np.isfinite(new), np.abs(new), 1.0))
    change = diff / scale
    return float(np.nanmax(change, initial=0.0)) if not np.isnan(change).all() else np.inf


def first_exit_support(
    matrix: sp.csr_array, cost: np.ndarray, c_term: np.ndarray, terminal: np.ndarray
) -> np.ndarray:
    """The states whose first-exit value can be finite: those from which a terminal state
    of finite terminal cost can be reached for sure, through allowed actions.

    An action is allowed when its cost is finite and all its successors are in the set;
    the set is the states that reach a finite terminal state through allowed actions
    (with positive probability, hence, under a policy that tries every allowed action,
    with probability 1).  The two conditions are iterated to their fixed point.  Every
    other state has ``V = +inf`` in the first-exit form: every path from it either takes
    a forbidden action or, with positive probability, never exits, so the sum over
    exiting paths (the partition function) is 0.

    Parameters
    ----------
    matrix : csr_array, shape (S * A, S)
        The transitions, row ``s * A + a`` (:meth:`TabularMDP.transition_matrix`).
    cost : ndarray, shape (S, A)
    c_term : ndarray, shape (S,)
    terminal : ndarray of bool, shape (S,)

    Returns
    -------
    ndarray of bool, shape (S,)
        Terminal states with a finite terminal cost, and the non-terminal states above.
    """
    n_states, n_actions = cost.shape
    allowed = np.isfinite(cost).ravel() & ~np.repeat(terminal, n_actions)
    return _exit_support(matrix, allowed, terminal & np.isfinite(c_term), terminal, False)


def _exit_support(
    matrix: sp.csr_array,
    allowed: np.ndarray,
    goal: np.ndarray,
    terminal: np.ndarray,
    every_action: bool,
) -> np.ndarray:
    """The fixed point behind :func:`first_exit_support` and :func:`_never_exits`.

    ``allowed`` marks the ``(s, a)`` rows that may be taken.  With ``every_action=False``
    (a planner) an allowed action that can leave the set is dropped; with ``True`` (a
    stochastic policy, which takes every allowed action) the state itself leaves the set.
    Either way the set keeps the states that reach a ``goal`` through kept actions.
    """
    n_states = terminal.size
    n_actions = allowed.size // n_states
    row_of_entry = np.repeat(np.arange(n_states * n_actions), np.diff(matrix.indptr))
    state_of_entry = row_of_entry // n_actions
    support = goal | ~terminal
    while True:
        outside = np.zeros(n_states * n_actions, dtype=bool)
        np.logical_or.at(outside, row_of_entry, ~support[matrix.indices])
        if every_action:
            leaves = (allowed & outside).reshape(n_states, n_actions).any(axis=1)
            keep = allowed[row_of_entry] & ~leaves[state_of_entry]
        else:
            keep = (allowed & ~outside)[row_of_entry]  # entries of allowed actions
        # Edges from each successor back to its state: the states found from the goals
        # along them are those that reach a goal through kept actions.
        back = sp.csr_array(
            (np.ones(int(keep.sum()), dtype=np.int8), (matrix.indices[keep], state_of_entry[keep])),
            shape=(n_states, n_states),
        )
        reached = _reached_from(back, goal)
        if np.array_equal(reached, support):
            return reached
        support = reached


def _never_exits(
    matrix: sp.csr_array, policy: np.ndarray, values: np.ndarray, terminal: np.ndarray
) -> np.ndarray:
    """Non-terminal states of finite value from which ``policy`` (stationary, ``(S, A)``)
    fails to reach a terminal state with probability 1: it can enter a cycle it never
    leaves.  A first-exit fixed point with such states is not the first-exit solution
    (zero-cost cycles at temperature 0, or policies that underflow to 0 at tiny ones)."""
    n_actions = policy.shape[1]
    allowed = (policy > 0).ravel() & ~np.repeat(terminal, n_actions)
    exits = _exit_support(matrix, allowed, terminal.copy(), terminal, True)
    return ~exits & ~terminal & np.isfinite(values)


def _check_method(method: Any, name: str = "method") -> str:
    """``method``, one of :data:`STATIONARY_METHODS`; else a TypeError or ValueError whose
    message names the argument ``name`` (the learners call it ``stationary_method``)."""
    if not isinstance(method, str):
        raise TypeError(
            f"{name} must be a str, 'value_iteration' or 'policy_iteration', got "
            f"{type(method).__name__}."
        )
    if method not in STATIONARY_METHODS:
        raise ValueError(f"{name} == {method!r}, must be 'value_iteration' or 'policy_iteration'.")
    return method


def _evaluate_policy(
    matrix: sp.csr_array,
    cost: np.ndarray,
    values: np.ndarray,
    q_values: np.ndarray,
    policy: np.ndarray,
    tau: float,
    gamma: float,
    terminal: np.ndarray,
) -> np.ndarray | None:
    """The value ``V^pi`` of the stationary ``policy`` (one backup's), or None.

    ``V^pi = c_pi + discount P_pi V^pi`` with ``c_pi(s) = sum_a pi(a|s) (c(s, a) + tau log
    pi(a|s))``, the expected cost plus ``tau`` times the negative entropy of the policy
    (the soft Bellman equation of a fixed policy; policy iteration's evaluation step).  The
    policy comes from the backup that produced ``values`` and ``q_values``, so ``tau log pi
    = values - q_values`` wherever ``pi > 0``.  Solved on the non-terminal states of finite
    value; terminal states keep their terminal cost, and states of infinite value keep it
    (a backup's policy never moves into them).  None where the solve cannot be trusted
    (:func:`_solve_policy_values`).
    """
    with np.errstate(invalid="ignore"):
        entropy = (values[:, None] - q_values) if tau > 0.0 else 0.0
        step = np.where(policy > 0, cost + entropy, 0.0)
    c_pi = (policy * step).sum(axis=1)
    solved = _solve_policy_values(matrix, policy, c_pi, values, gamma, terminal)
    return None if solved is None else solved[0]


def _evaluate_uniform_policy(
    matrix: sp.csr_array,
    cost: np.ndarray,
    values: np.ndarray,
    q_values: np.ndarray,
    tau: float,
    gamma: float,
    terminal: np.ndarray,
) -> np.ndarray | None:
    """The value of the uniform policy over each state's actions of finite ``Q``, or None.

    Policy iteration for first-exit (stochastic shortest path) problems needs a *proper*
    initial policy, one that exits with probability 1.  The backup's own policy may not be
    one: from ``V = 0`` with an expensive goal (``terminal_cost = 1e5``) the actions into
    the goal get probability ``exp(-1e5 / tau)``, which underflows to 0, so the policy never
    exits and its evaluation is refused.  The uniform policy over the allowed actions (finite
    ``Q``: finite cost, every successor of finite value) takes every allowed action, so it
    exits with probability 1 from every state of finite value (:func:`first_exit_support`),
    and its soft value (cost minus ``tau log(n_allowed)`` per step) bounds ``V*`` from above:
    Newton's steps from there decrease monotonically to the fixed point.  None where this
    evaluation is refused too (:func:`_solve_policy_values`).
    """
    allowed = np.isfinite(q_values)
    allowed[terminal] = False
    counts = allowed.sum(axis=1)
    policy = allowed / np.maximum(counts, 1)[:, None]
    with np.errstate(invalid="ignore"):
        mean_cost = np.where(allowed, cost, 0.0).sum(axis=1) / np.maximum(counts, 1)
    entropy = tau * np.log(np.maximum(counts, 1)) if tau > 0.0 else 0.0
    solved = _solve_policy_values(matrix, policy, mean_cost - entropy, values, gamma, terminal)
    return None if solved is None else solved[0]


def _policy_matrix(matrix: sp.csr_array, policy: np.ndarray, rows: np.ndarray) -> sp.csr_array:
    """``P_pi[s, s'] = sum_a pi(a|s) P(s'|s, a)`` for the states ``rows`` (in that order),
    a csr matrix ``(rows.size, S)`` without stored zeros (``matrix`` is ``(S * A, S)``)."""
    n_actions = policy.shape[1]
    pick = sp.csr_array(
        (
            policy[rows].ravel(),
            (
                np.repeat(np.arange(rows.size), n_actions),
                (rows[:, None] * n_actions + np.arange(n_actions)).ravel(),
            ),
        ),
        shape=(rows.size, matrix.shape[0]),
    )
    p_pi = sp.csr_array(pick @ matrix)
    p_pi.eliminate_zeros()
    return p_pi


def _solve_policy_values(
    matrix: sp.csr_array,
    policy: np.ndarray,
    step_cost: np.ndarray,
    values: np.ndarray,
    gamma: float,
    terminal: np.ndarray,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Solve ``V = step_cost + gamma P_pi V`` by sparse LU on the live states.

    The live states are the non-terminal ones where ``values`` is finite; every other state
    keeps its entry of ``values``.  Returns ``(V, steps)``, where ``steps`` solves the same
    system for a unit cost and zero boundary values: the expected number of (discounted)
    steps before a terminal state, 0 off the live states.  ``steps`` bounds the system's
    condition (its inverse's infinity norm), so where it exceeds
    :data:`POLICY_EVALUATION_MAX_STEPS` the solve is refused: a first-exit policy that
    exits with probability ``1e-18`` per step leaves an LU solution of size 1e30.  None
    then, and when the system is singular, its solution not finite, or the policy moves
    from a live state into one of infinite value.
    """
    n_states = values.size
    live = np.isfinite(values) & ~terminal
    index = np.flatnonzero(live)
    if index.size == 0:
        return values.copy(), np.zeros(n_states)
    p_pi = _policy_matrix(matrix, policy, index)
    known = np.flatnonzero(~live)
    into_known = sp.csr_array(p_pi[:, known])
    known_values = values[known]
    if not np.isfinite(known_values[into_known.indices]).all():
        return None
    boundary = into_known @ np.where(np.isfinite(known_values), known_values, 0.0)
    rhs = np.column_stack([step_cost[index] + gamma * boundary, np.ones(index.size)])
    system = sp.eye_array(index.size, format="csc") - gamma * sp.csc_array(p_pi[:, index])
    with warnings.catch_warnings():
        warnings.simplefilter("error", MatrixRankWarning)
        try:
            solution = splu(system).solve(rhs)
        except (RuntimeError, MatrixRankWarning):  # "Factor is exactly singular"
            return None
    if not np.isfinite(solution).all():
        return None
    steps = solution[:, 1]
    if steps.min() < 0.0 or (gamma == 1.0 and steps.max() > POLICY_EVALUATION_MAX_STEPS):
        return None  # (with a discount, steps <= 1 / (1 - discount) bounds the condition)
    solved = values.copy()
    solved[index] = solution[:, 0]
    all_steps = np.zeros(n_states)
    all_steps[index] = steps
    return solved, all_steps


def _exit_times(
    matrix: sp.csr_array, policy: np.ndarray, values: np.ndarray, terminal: np.ndarray
) -> np.ndarray:
    """Expected number of steps to a terminal state under ``policy``, from each state of
    finite value (0 elsewhere; ``+inf`` everywhere if the policy may never exit, or takes
    more than :data:`POLICY_EVALUATION_MAX_STEPS` steps on average)."""
    solved = _solve_policy_values(matrix, policy, np.zeros(values.size), values, 1.0, terminal)
    return np.full(values.size, np.inf) if solved is None else solved[1]


def _stationary_soft_value_iteration(
    matrix, cost, c_term, tau, gamma, terminal_index, mdp, tol, max_iter, method
) -> SoftSolution:
    tol = float(check_scalar(tol, "tol", min_value=0.0, include_min=False))
    max_iter = int(check_scalar(max_iter, "max_iter", kind=int, min_value=1))
    newton = _check_method(method) == "policy_iteration"
    if gamma == 1.0 and terminal_index.size == 0:
        raise ValueError(
            "horizon=None with discount == 1.0 needs terminal states (the first-exit form); "
            "give a discount < 1, a finite horizon, or an MDP with terminal states."
        )
    values = np.zeros(mdp.n_states)
    values[terminal_index] = c_term[terminal_index]
    if gamma == 1.0:  # first exit: +inf where no terminal state can be reached for sure
        values[~first_exit_support(matrix, cost, c_term, mdp.terminal)] = np.inf
    residual = np.inf
    converged = diverging = stalled = never_exits = False
    iteration = 0
    reference_change = None  # the change at the last stall check
    last_residual = None  # the residual before policy iteration's last evaluation
    newton_steps = stalls = refusals = 0
    uncertified = None  # (change, steps to exit) where the last stop was not certified
    times = None  # expected steps to exit under the last certified policy
    previous = values
    while iteration < max_iter:
        iteration += 1
        new_values, q_values, policy = _backup(
            matrix, cost, values, tau, gamma, terminal_index, c_term
        )
        residual = _relative_change(new_values, values)
        settled = residual <= tol and (
            tau == 0.0 or _policy_settled(new_values, values, tol, tau, matrix, cost, gamma)
        )
        uncertified = None
        if settled and gamma == 1.0 and newton_steps:
            # Where cheap cycles make the first-exit values fall to -inf, their fall slows
            # as it goes (the backup's change is exp(V / tau)-small), and Newton's steps run
            # down that slope quickly, to where a change below tol no longer means a fixed
            # point.  The error of V is at most its last change times the expected steps to
            # exit, so that product must meet tol: else iterate on (Newton's next step
            # shrinks the change quadratically), and give up after a few refusals.
            if newton or times is None:  # (plain backups hardly move the policy: reuse)
                times = _exit_times(matrix, policy, new_values, mdp.terminal)
            finite = np.isfinite(new_values) & np.isfinite(values)
            change = float(np.abs(new_values[finite] - values[finite]).max(initial=0.0))
            scale = np.maximum(1.0, np.abs(np.where(finite, new_values, 0.0)))
            if np.any(change * times > tol * scale):
                settled, uncertified = False, (change, float(times.max()))
                refusals += newton
        if iteration % STALL_CHECK_EVERY == 0:
            finite = np.isfinite(new_values) & np.isfinite(values)
            if gamma == 1.0:
                # A contraction shrinks the change geometrically; a soft first-exit problem
                # with cheap cycles drifts *down* to -inf at a constant rate instead.  Values
                # that climb at a constant rate (from V = 0, through cheap cycles in front of
                # an expensive exit) are still converging: only a fall counts.
                change = float((values[finite] - new_values[finite]).max(initial=0.0))
                diverging = reference_change is not None and change >= 0.999 * reference_change > 0
            else:
                # With a discount the backup contracts (the change shrinks by the discount per
                # sweep), so a change that has not shrunk at all is float64 rounding cycling.
                change = float(np.abs(values[finite] - new_values[finite]).max(initial=0.0))
                stalled = reference_change is not None and change >= reference_change > 0
            reference_change = change
        previous, values = values, new_values
        if settled:
            converged = True
            break
        if diverging or stalled or np.isneginf(values).any():
            break
        if uncertified is not None and (
            not np.isfinite(uncertified[1]) or refusals >= NEWTON_MAX_REFUSALS
        ):
            # a policy that takes more than 1e9 steps to exit (no fixed point in sight), or
            # Newton's steps no longer shrink the change below what the exit time needs
            break
        if newton and iteration < max_iter:  # the last backup's triple is returned as is
            # Newton's step: jump to the value of the backup's policy.  The plain backups
            # resume if the Bellman residual (the change of the backup after a step) stops
            # shrinking.
            if last_residual is not None and residual >= last_residual:
                stalls += 1  # (not reset: at temperature 0 near-ties can make Newton's
                # steps alternate between two policies, every other step a stall)
            if stalls >= NEWTON_MAX_STALLS:
                newton = False
            else:
                evaluated = _evaluate_policy(
                    matrix, cost, values, q_values, policy, tau, gamma, mdp.terminal
                )
                proper_start = False
                if evaluated is None and newton_steps == 0:
                    # No Newton step yet: the backup's policy (from V = 0) may never exit,
                    # e.g. where an expensive goal makes its entering moves underflow to
                    # probability 0.  Start Newton from a proper policy instead.
                    evaluated = _evaluate_uniform_policy(
                        matrix, cost, values, q_values, tau, gamma, mdp.terminal
                    )
                    proper_start = evaluated is not None
                if evaluated is None:  # singular: a plain backup instead, this once
                    stalls += 1
                    last_residual = None
                else:
                    values = evaluated
                    newton_steps += 1
                    # the first residual measures the start (V = 0), not a Newton step, and
                    # so does the one before a jump to the uniform policy's value
                    last_residual = residual if iteration > 1 and not proper_start else None
    if converged and gamma == 1.0:
        stuck = np.flatnonzero(_never_exits(matrix, policy, values, mdp.terminal))
        if stuck.size:
            converged, never_exits = False, True
            warnings.warn(
                "soft_value_iteration (horizon=None) reached a fixed point whose policy never "
                f"exits from state(s) {stuck[:5].tolist()}: cycles of zero cost at this "
                "temperature make the first-exit fixed point not unique, and this one is not "
                "the cheapest exiting solution. Give the cycles a positive cost, use a "
                "discount < 1, or a finite horizon with terminal_cost = +inf off the goal.",
                ConvergenceWarning,
                stacklevel=3,
            )
    if converged or never_exits:
        pass
    elif diverging:
        warnings.warn(
            f"soft_value_iteration (horizon=None) is diverging: after {iteration} iterations "
            "the values still change at a constant rate (the soft values of a first-exit "
            "problem go to -inf when cycles are cheap compared with temperature * log "
            "n_actions). Use a discount < 1, a finite horizon, higher costs or a lower "
            "temperature.",
            ConvergenceWarning,
            stacklevel=3,
        )
    elif stalled:
        warnings.warn(
            f"soft_value_iteration (horizon=None) stalled: after {iteration} iterations the "
            f"values change by {reference_change:.3g} per backup, no less than "
            f"{STALL_CHECK_EVERY} backups before; float64 rounding keeps them cycling above "
            f"the stopping rule (tol={tol:g}, relative, and tol * temperature, absolute). "
            "Loosen tol.",
            ConvergenceWarning,
            stacklevel=3,
        )
    elif uncertified is not None:
        change, steps = uncertified
        how_long = (
            f"takes up to {steps:.3g} steps to exit"
            if np.isfinite(steps)
            else f"may never exit (or takes over {POLICY_EVALUATION_MAX_STEPS:g} steps)"
        )
        also = (
            ""
            if np.isfinite(steps)
            else "; or costs of very different magnitudes (a terminal cost of 1e200 beside "
            "step costs of 1) leave the values' differences below float64 rounding, and the "
            "policy follows the rounding"
        )
        warnings.warn(
            "soft_value_iteration (horizon=None, method='policy_iteration') stopped where "
            f"the policy {how_long}: its last change {change:.3g} times that is beyond "
            f"tol={tol:g}, so the first-exit values are not settled (they fall to -inf when "
            f"cycles are cheap compared with temperature * log n_actions{also}). Use a "
            "discount < 1, a finite horizon, higher costs or a lower temperature.",
            ConvergenceWarning,
            stacklevel=3,
        )
    else:
        if residual > tol:
            unmet = f"relative change {residual:.3g} > tol={tol:g}"
        else:  # the policy's rule: an absolute change of at most tol * temperature
            finite = np.isfinite(values) & np.isfinite(previous)
            change = float(np.abs(values[finite] - previous[finite]).max(initial=0.0))
            unmet = (
                f"a value still changes by {change:.3g} > tol * temperature = {tol * tau:.3g} "
                "(the policy magnifies it by 1 / temperature)"
            )
        other = (
            "" if method == "policy_iteration" else
            ", or use method='policy_iteration' (a few dozen iterations at any discount)"
        )  # fmt: skip
        finite = np.isfinite(values) & np.isfinite(previous)
        rise = values[finite] - previous[finite]
        climb = float(rise.max(initial=0.0))
        exit_costs = c_term[terminal_index]
        exit_costs = exit_costs[np.isfinite(exit_costs)]
        if gamma == 1.0 and climb > 0.0 and rise.min(initial=0.0) >= 0.0:
            # Value iteration starts at V = 0 and climbs by about one step cost per sweep:
            # where exiting is expensive (a large terminal cost), it needs ~c_T / c sweeps.
            target = float(np.abs(exit_costs).max(initial=0.0))
            sweeps = (
                f" (about {target / climb:.3g} sweeps in all to climb to the terminal cost "
                f"{target:.3g})"
                if target > 0.0
                else ""
            )
            why = (
                "; the values are still climbing: value iteration starts from V = 0 and "
                f"climbs towards an expensive exit by only {climb:.3g} per sweep here"
                f"{sweeps}. method='policy_iteration' starts Newton's method from a proper "
                "policy and needs a few iterations there"
            )
        elif gamma == 1.0 and tau > 0.0:
            why = (
                "; with first exit at a positive temperature the soft values diverge when "
                "zero-cost cycles exist"
            )
        else:
            why = ""
        warnings.warn(
            f"soft_value_iteration (horizon=None, method={method!r}) did not converge: "
            f"{unmet} after {iteration} iterations. Raise max_iter (now {max_iter}), loosen "
            f"tol, lower discount{other}{why}.",
            ConvergenceWarning,
            stacklevel=3,
        )
    return SoftSolution(
        values=readonly(values),
        q_values=readonly(q_values),
        policy=readonly(policy),
        temperature=tau,
        discount=gamma,
        horizon=None,
        converged=converged,
        n_iterations=iteration,
        residual=float(residual),
    )


# ------------------------------------------------------------------- forward passes
class _RenormalisedSteps:
    """A float32 time-varying policy ``(H, S, A)`` read one step at a time: ``steps[t]`` is
    ``pi_t`` in float64 with its rows renormalised (the bits of renormalising the whole
    array at once), so that no float64 copy of the whole array, nor of its row sums, is
    made: a float32 :class:`SoftSolution` is asked for to halve the memory."""

    ndim = 3

    def __init__(self, policy: np.ndarray) -> None:
        self.policy, self.shape = policy, policy.shape

    def __getitem__(self, t: int) -> np.ndarray:
        step = self.policy[t].astype(np.float64)
        sums = step.sum(axis=-1)[:, None]
        return np.divide(step, sums, out=np.zeros_like(step), where=sums > 0)


def _zero_rows(policy: np.ndarray | _RenormalisedSteps) -> np.ndarray:
    """Where a checked policy's row is all zeros (no allowed action): ``(H, S)`` or ``(S,)``."""
    if isinstance(policy, _RenormalisedSteps):
        return ~policy.policy.any(axis=-1)  # entries are >= 0: sum 0 iff all 0
    return policy.sum(axis=-1) == 0


def _check_policy(policy: Any, mdp: TabularMDP) -> np.ndarray | _RenormalisedSteps:
    """``policy`` checked (shape, ``[0, 1]``, rows summing to 1 or 0) as a float64 array,
    or, for a float32 ``(H, S, A)`` array, as :class:`_RenormalisedSteps` (checked step by
    step: no float64 copy).  Less precise rows are checked to their precision and
    renormalised."""
    if isinstance(policy, SoftSolution):
        policy = policy.policy
    tolerance = sum_tolerance(policy)  # 8 eps for float32 rows, else SUM_TOLERANCE
    stepwise = (
        isinstance(policy, np.ndarray)
        and not isinstance(policy, np.ma.MaskedArray)  # as_float_array refuses a mask
        and policy.dtype == np.float32
        and policy.ndim == 3
    )
    # (a float64 copy of a float32 (H, S, A) policy would double its memory)
    array = policy if stepwise else as_float_array(policy, "policy")
    shape = (mdp.n_states, mdp.n_actions)
    if array.ndim not in (2, 3) or array.shape[-2:] != shape:
        raise ValueError(
            f"policy has shape {array.shape}, expected (n_states, n_actions) = {shape} or "
            f"(horizon, n_states, n_actions)."
        )
    check_no_nan(array, "policy")
    if (array < 0).any() or (array > 1 + tolerance).any():
        index = tuple(int(i) for i in np.argwhere((array < 0) | (array > 1 + tolerance))[0])
        raise ValueError(f"policy{list(index)} == {float(array[index])!r}, must lie in [0, 1].")
    live = ~mdp.terminal
    for t in range(array.shape[0]) if stepwise else [None]:
        rows = array if t is None else array[t]
        sums = rows.sum(axis=-1, dtype=np.float64)
        bad = (np.abs(sums - 1.0) > tolerance) & (sums != 0.0) & live
        if bad.any():
            index = tuple(int(i) for i in np.argwhere(bad)[0])
            index = index if t is None else (t, *index)
            raise ValueError(
                f"policy row {list(index)} sums to {float(sums[index[-bad.ndim :]])!r}; each "
                "row must sum to 1 (or be all zeros where no action is possible)."
            )
    if stepwise:
        return _RenormalisedSteps(array)
    if tolerance > SUM_TOLERANCE:  # float32 rows: renormalised in float64
        array = np.divide(
            array, sums[..., None], out=np.zeros_like(array), where=sums[..., None] > 0
        )
    return array


def _check_initial(initial: Any, mdp: TabularMDP) -> np.ndarray:
    if initial is None:
        return np.array(mdp.initial)
    return check_distribution(initial, mdp.n_states, "initial")


def _forward_step(
    transpose: sp.csr_array,
    dist: np.ndarray,
    policy_t: np.ndarray,
    terminal_index: np.ndarray,
    t: int,
    dead_rows: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``rho_t`` and ``D_{t+1}`` from ``D_t`` and ``pi_t`` (terminal mass stays put).

    Raises :class:`StuckMassError` when more than ``LOST_MASS_TOLERANCE`` of the mass sits
    on non-terminal states whose policy row is zero (``dead_rows``, if the caller knows
    them).  The lost mass is summed directly, in state order as the compiled passes sum
    it, so that the backends decide alike for the same ``D_t`` (at ``t = 0`` exactly; later
    ``D_t`` itself differs between backends by rounding).
    """
    state_actions = dist[:, None] * policy_t
    if terminal_index.size:
        state_actions[terminal_index] = 0.0
    next_dist = transpose @ state_actions.ravel()
    if terminal_index.size:
        next_dist[terminal_index] += dist[terminal_index]
    if dead_rows is None:
        # softmin policies: rows sum to 1 within rounding, so a cheap screen (it errs by
        # about 1e-16) finds the steps that can lose mass
        live_mass = state_actions.sum()
        expected = dist.sum() - (dist[terminal_index].sum() if terminal_index.size else 0.0)
        if expected - live_mass <= 0.5 * LOST_MASS_TOLERANCE:
            return state_actions, next_dist
        dead_rows = policy_t.sum(axis=1) == 0
        dead_rows[terminal_index] = False
    elif not dead_rows.any():
        return state_actions, next_dist
    _check_lost_mass(dist, np.flatnonzero(dead_rows & (dist > 0)), t)
    return state_actions, next_dist


def _check_lost_mass(dist: np.ndarray, stuck: np.ndarray, t: int) -> None:
    """Raise :class:`StuckMassError` if the mass ``dist`` puts on the states ``stuck``
    (non-terminal, no allowed action, in increasing order) exceeds ``LOST_MASS_TOLERANCE``.

    The one rule of every backend: the mass is added in state order, as the compiled
    single call adds it, so equal ``D_t`` give equal decisions.
    """
    lost = float(np.cumsum(dist[stuck])[-1]) if stuck.size else 0.0
    if lost > LOST_MASS_TOLERANCE:
        raise StuckMassError(
            MSG_DEAD_END.format(mass=lost, states=stuck[:5].tolist(), when=f"at time {t}")
        )


def _check_time_indexed_discount(gamma: float, policy: Any) -> None:
    """Refuse a ``discount != 1`` that a time-indexed visitation would ignore, unless it is
    the discount of the :class:`SoftSolution` given as ``policy`` (a consistent call)."""
    own = policy.discount if isinstance(policy, SoftSolution) else None
    if own is not None and gamma == own:
        return
    if own is not None:
        raise ValueError(
            f"discount == {gamma!r} contradicts the policy's own discount == {own!r} (the "
            "SoftSolution was solved with it); the time-indexed visitation D_t does not "
            "depend on the discount: pass discount=1 (the default) or the solution's own."
        )
    raise ValueError(
        f"discount == {gamma!r} applies to the occupancy only (a stationary policy with "
        "horizon=None); the time-indexed visitation D_t is a distribution at each t, "
        "with no discount: weight state_actions[t] by discount**t yourself, or use "
        "expected_visitation(..., discount=...), which returns the discounted sum."
    )


def forward_visitation(
    mdp: TabularMDP,
    policy: Any,
    *,
    horizon: int | None = None,
    discount: float = 1.0,
    initial: Any = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    dtype: Any = np.float64,
) -> Visitation:
    """Push the initial distribution through a policy: ``D_t`` and ``rho_t``.

    Parameters
    ----------
    mdp : TabularMDP
    policy : array_like or SoftSolution
        ``(horizon, n_states, n_actions)`` for a time-varying policy, or
        ``(n_states, n_actions)`` for a stationary one.  A :class:`SoftSolution` is read
        for its ``policy``.
    horizon : int, optional
        For a stationary policy: the number of steps to unroll.  ``None`` (with a stationary
        policy) computes the discounted / first-exit occupancy instead.  For a time-varying
        policy it must be ``None`` or equal to ``policy.shape[0]``.
    discount : float, default 1.0
        Occupancy only: ``sum_t discount**t``.  ``discount == 1`` needs every path to reach a
        terminal state (first exit).  Checked always (a number in ``(0, 1]``).  A
        time-indexed visitation (a time-varying policy, or a ``horizon``) has no discount:
        each ``D_t`` is a distribution and does not depend on the discount the policy was
        solved with, so there the discount is only checked for consistency: ``1`` (the
        default) is accepted, and so is the :class:`SoftSolution`'s own ``discount`` when
        ``policy`` is one (``forward_visitation(mdp, sol, discount=sol.discount)``, the same
        ``D_t``).  Any other value is a ValueError, as it would otherwise be silently
        ignored: a discount that contradicts the solution's, or a ``discount != 1`` with a
        policy array (weight ``state_actions[t]`` by ``discount**t`` yourself, or use
        :func:`expected_visitation`, which sums them).  The returned time-indexed
        visitation is undiscounted (its ``discount`` is 1).
    initial : array_like, shape (n_states,), optional
        Start distribution; defaults to ``mdp.initial``.
    tol, max_iter : float, int
        Occupancy only: ``d = p_0 + discount P_pi^T d`` is solved exactly (sparse LU on the
        states reachable from the start), then refined until its normwise backward error
        is at most ``tol`` (at most ``min(max_iter, 10)`` refinements).  With
        ``discount == 1`` every state the policy reaches must reach a terminal state, or
        the visits are infinite and a ValueError says so; and the arrivals at terminal
        states must add up to the start mass: off by more than ``OCCUPANCY_WARNING``
        (1e-9, relative) gives a ConvergenceWarning, by more than ``OCCUPANCY_ACCURACY``
        (1e-6) a ValueError (paths that take ~1e12 steps or more to exit defeat float64).
    dtype : {numpy.float64, numpy.float32}, default numpy.float64
        The precision of the returned arrays.  Each step is computed in float64 either way
        (a float32 policy, such as that of a float32 :class:`SoftSolution`, is read in
        float64 and its rows renormalised), so a float32 visitation is the float64 one
        rounded, in half the memory; its rows sum to 1 within float32's rounding (about
        ``1e-7`` relative), not float64's.

    Returns
    -------
    Visitation
        ``states`` ``(H+1, S)`` with rows summing to 1 and ``state_actions`` ``(H, S, A)``;
        or, for an occupancy, ``(S,)`` and ``(S, A)``.  Arrays in ``dtype``.

    Notes
    -----
    ``D_0 = p_0``, ``rho_t(s,a) = D_t(s) pi_t(a|s)``,
    ``D_{t+1}(s') = sum_{s,a} rho_t(s,a) P(s'|s,a) + [s' terminal] D_t(s')``: the exact
    forward integration of the chapter's "push through forward dynamics" (Sec. 7.2).
    Expected feature counts are ``sum_{t,s,a} rho_t(s,a) phi(s,a)``.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=3,
    ...                               temperature=0.0)
    >>> mg.forward_visitation(grid.mdp, sol.policy).states[-1]
    array([0., 0., 1.])
    """
    mdp = _check_mdp(mdp)
    pol = _check_policy(policy, mdp)
    dist0 = _check_initial(initial, mdp)
    gamma = check_discount(discount)  # checked even where unused, as tol and max_iter
    check_scalar(tol, "tol", min_value=0.0, include_min=False)
    check_scalar(max_iter, "max_iter", kind=int, min_value=1)
    dtype = check_dtype(dtype)
    _, transpose, terminal_index = _operators(mdp)
    if gamma != 1.0 and (pol.ndim == 3 or horizon is not None):
        _check_time_indexed_discount(gamma, policy)

    if pol.ndim == 3:
        if horizon is not None and check_horizon(horizon) != pol.shape[0]:
            raise ValueError(
                f"horizon == {horizon} but the time-varying policy has {pol.shape[0]} steps."
            )
        steps = pol.shape[0]
        if steps < 1:
            raise ValueError("policy has 0 time steps; the horizon must be >= 1.")
        policy_at = pol.__getitem__
    elif horizon is not None:
        steps = check_horizon(horizon)
        policy_at = lambda t: pol  # noqa: E731
    else:
        occ = _occupancy(mdp, pol, terminal_index, dist0, discount, tol, max_iter)
        visits = "the occupancy's visits"
        return _with_dtype(occ, dtype, states=visits, state_actions=visits)

    # a caller's rows may sum to 1 +- SUM_TOLERANCE, which would hide lost mass from the
    # cheap screen: the zero rows are found once, here
    dead = _zero_rows(pol)
    dead[..., terminal_index] = False
    dead_at = dead.__getitem__ if pol.ndim == 3 else (lambda t: dead)  # noqa: E731
    states, state_actions = _allocate_steps(
        ((steps + 1, mdp.n_states), (steps, mdp.n_states, mdp.n_actions)),
        steps,
        "the visitation's states and state_actions (horizon, n_states, n_actions)",
        dtype,
    )
    states[0] = dist = dist0  # D_t, carried in float64 whatever dtype stores
    for t in range(steps):
        state_actions[t], dist = _forward_step(
            transpose, dist, policy_at(t), terminal_index, t, dead_at(t)
        )
        states[t + 1] = dist
    return Visitation(readonly(states), readonly(state_actions), horizon=steps, discount=1.0)


def _reached_from(graph: sp.csr_array, sources: np.ndarray) -> np.ndarray:
    """States reachable from ``sources`` along the edges of ``graph`` (sources included)."""
    n = graph.shape[0]
    start = np.flatnonzero(sources)
    coo = graph.tocoo()
    rows = np.concatenate([coo.row, np.full(start.size, n)])  # an extra node n -> sources
    cols = np.concatenate([coo.col, start])
    edges = sp.csr_array((np.ones(rows.size, dtype=np.int8), (rows, cols)), shape=(n + 1, n + 1))
    order = breadth_first_order(edges, n, directed=True, return_predecessors=False)
    reached = np.zeros(n + 1, dtype=bool)
    reached[order] = True
    return reached[:n]


def _occupancy(mdp, pol, terminal_index, dist0, discount, tol, max_iter) -> Visitation:
    """``d = p_0 + discount P_pi^T d`` solved exactly (sparse LU) on the reachable states.

    The fixed-point iteration this replaces stopped on the relative *change* per sweep,
    which on a slowly mixing chain (thousands of expected visits) left relative errors of
    5e-7 at ``tol=1e-10``.  ``tol`` now bounds the relative residual, refined by at most
    ``max_iter`` (and 10) steps of iterative refinement.
    """
    gamma = check_discount(discount)
    tol = float(check_scalar(tol, "tol", min_value=0.0, include_min=False))
    max_iter = int(check_scalar(max_iter, "max_iter", kind=int, min_value=1))
    n_states = mdp.n_states
    live_policy = np.array(pol)
    live_policy[terminal_index] = 0.0
    forward, _, _ = _operators(mdp)
    p_pi = _policy_matrix(forward, live_policy, np.arange(n_states))
    reached = _reached_from(p_pi, dist0 > 0)
    dead_end = (live_policy.sum(axis=1) == 0) & ~mdp.terminal
    if gamma == 1.0:
        # every reachable state must reach an exit (a terminal state, or a dead end, which
        # is reported below) with positive probability, or the chain has a closed class
        # it never leaves and the occupancy is infinite
        can_exit = _reached_from(sp.csr_array(p_pi.T), mdp.terminal | dead_end)
        trapped = reached & ~can_exit
        if trapped.any():
            raise ValueError(
                "with discount == 1 the occupancy needs every path to reach a terminal state, "
                f"but under this policy states {np.flatnonzero(trapped)[:5].tolist()} (reached "
                "from the start) never do: their expected visits are infinite. Use a "
                "discount < 1, a finite horizon, or a policy that reaches a terminal state."
            )
    index = np.flatnonzero(reached)
    system = sp.eye_array(index.size, format="csc") - gamma * sp.csc_array(p_pi[index][:, index].T)
    rhs = dist0[index]
    scale = float(abs(system).sum(axis=1).max())  # ||A||_inf (columns of P_pi^T: <= 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error", MatrixRankWarning)
        try:
            solution = np.atleast_1d(spsolve(system, rhs))
            backward = np.inf
            for _ in range(min(max_iter, 10) + 1):
                error = rhs - system @ solution
                # normwise backward error: once it is tiny the solve is as good as the
                # conditioning of the chain allows (checked below)
                backward = float(np.abs(error).max()) / (
                    scale * float(np.abs(solution).max()) + float(np.abs(rhs).max())
                )
                if backward <= tol:
                    break
                solution = solution + np.atleast_1d(spsolve(system, error))
        except MatrixRankWarning:
            solution = np.full(index.size, np.nan)
            backward = np.inf
    # Forward checks: visits are >= 0, and at discount 1 every path ends once, in a terminal
    # state or a dead end, so the arrivals there add up to the start mass.  A chain whose
    # paths take ~1e16 steps to leave defeats float64 (its matrix is that ill-conditioned).
    mass = float(rhs.sum())
    ends = (mdp.terminal | dead_end)[index]
    exits = float(solution[ends].sum()) if gamma == 1.0 else mass
    lost = abs(exits - mass) / mass if np.isfinite(exits) else np.inf
    biggest = float(np.abs(solution).max()) if np.isfinite(solution).all() else np.inf
    negative = not np.isfinite(biggest) or bool((solution < -1e-9 * max(1.0, biggest)).any())
    if negative or lost > OCCUPANCY_ACCURACY:
        how_long = (
            f"take about {biggest:.3g} steps or more to reach a terminal state"
            if np.isfinite(biggest)
            else "leave with a probability below float64 resolution"
        )
        raise ValueError(
            "the stationary occupancy cannot be computed to float64 accuracy: under this "
            f"policy paths {how_long} (the linear system is that ill-conditioned). Use a "
            "discount < 1, a finite horizon, or a policy that exits sooner."
        )
    if backward > tol or lost > OCCUPANCY_WARNING:
        warnings.warn(
            f"forward_visitation (occupancy): accurate only to about {max(backward, lost):.3g} "
            f"(> tol={tol:g}): the chain takes long to reach a terminal state. Use a "
            "discount < 1 or a finite horizon for more accuracy.",
            ConvergenceWarning,
            stacklevel=3,
        )
    occupancy = np.zeros(n_states)
    occupancy[index] = solution
    if occupancy[dead_end].sum() > LOST_MASS_TOLERANCE:
        states = np.flatnonzero(dead_end & (occupancy > 0))[:5].tolist()
        when = "in the stationary occupancy"
        raise StuckMassError(
            MSG_DEAD_END.format(mass=occupancy[dead_end].sum(), states=states, when=when)
        )
    state_actions = occupancy[:, None] * live_policy
    return Visitation(readonly(occupancy), readonly(state_actions), horizon=None, discount=gamma)


def _policies_forward(
    backup: Any,
    c_term: np.ndarray,
    horizon: int,
    n_states: int,
    n_actions: int,
    checkpoint_every: int | None = None,
) -> tuple[np.ndarray, Any]:
    """Run the backward pass and return ``V_0`` and an iterator over ``(t, pi_t)`` for
    ``t = 0 .. H-1``, in time order, without holding every ``pi_t`` at once.

    Small problems keep ``pi_0 .. pi_{H-1}`` from the backward pass (``8 H S A`` bytes up
    to :data:`STORE_ALL_POLICIES_BYTES`).  Otherwise the backward pass keeps ``V_t`` every
    ``k`` steps (every step if all fit :data:`STORE_ALL_VALUES_BYTES`, else
    ``k = ceil(sqrt(H))``, or ``checkpoint_every``), and each segment's policies are
    recomputed from its checkpoint just before they are needed: memory ``O(S H / k + S A)``
    for one extra backup per step.  ``backup(V_{t+1})`` returns ``(V_t, Q_t, pi_t)``.
    """
    if checkpoint_every is None and horizon * n_states * n_actions * 8 <= STORE_ALL_POLICIES_BYTES:
        stored: list[np.ndarray] = [np.empty(0)] * horizon
        values0 = c_term.copy()
        for t in range(horizon - 1, -1, -1):
            values0, _, stored[t] = backup(values0)

        def from_storage():
            for t in range(horizon):
                policy_t, stored[t] = stored[t], np.empty(0)  # free as we go
                yield t, policy_t

        return values0, from_storage()
    if checkpoint_every is not None:
        spacing = checkpoint_every
    elif (horizon + 1) * n_states * 8 <= STORE_ALL_VALUES_BYTES:
        spacing = 1
    else:
        spacing = max(1, int(np.ceil(np.sqrt(horizon))))
    # Backward pass: keep V_t for t = 0, k, 2k, ... and V_H.
    checkpoints: dict[int, np.ndarray] = {horizon: c_term.copy()}
    values = c_term.copy()
    for t in range(horizon - 1, -1, -1):
        values = backup(values)[0]
        if t % spacing == 0:
            checkpoints[t] = values

    def recomputed():
        for start in range(0, horizon, spacing):
            stop = min(start + spacing, horizon)
            # Values V_{start+1} .. V_{stop}: recompute from the checkpoint at `stop`.
            segment = {stop: checkpoints[stop]}
            for t in range(stop - 1, start, -1):
                segment[t] = backup(segment[t + 1])[0]
            for t in range(start, stop):
                yield t, backup(segment[t + 1])[2]

    return checkpoints[0], recomputed()


# ---------------------------------------------------------------- fused large pass
#: Relative error of the stationary occupancy's mass balance (the arrivals at terminal
#: states against the start mass, at discount 1) beyond which a ConvergenceWarning says
#: so, and beyond which the occupancy is not returned at all (a ValueError).
OCCUPANCY_WARNING = 1e-9
OCCUPANCY_ACCURACY = 1e-6


def expected_visitation(
    mdp: TabularMDP,
    cost: Any,
    *,
    horizon: int | None,
    temperature: float = 1.0,
    discount: float = 1.0,
    terminal_cost: Any = None,
    initial: Any = None,
    checkpoint_every: int | None = None,
    tol: float = DEFAULT_TOL,
    max_iter: int = DEFAULT_MAX_ITER,
    backend: str = "auto",
    method: str = "value_iteration",
    dtype: Any = np.float64,
) -> ExpectedVisitation:
    """Backward and forward pass fused: ``sum_t discount**t rho_t`` without ``(H, S, A)`` arrays.

    Memory is ``O((H / k + k) S + S A)`` for checkpoint spacing ``k`` (default about
    ``sqrt(H)``): the backward pass keeps every ``k``-th value vector, and the forward pass
    recomputes each segment's values from its checkpoint.  Small problems keep every
    ``pi_t`` of the backward pass (``8 H S A`` bytes up to ``STORE_ALL_POLICIES_BYTES``) and
    recompute nothing; mid-sized ones keep every ``V_t``.  The compiled backend
    (``backend="numba"``) keeps each recomputed segment's policies instead, within a fixed
    memory budget (see :mod:`maxent_grid._kernels`).

    Parameters
    ----------
    mdp, cost, horizon, temperature, discount, terminal_cost
        As in :func:`soft_value_iteration`.  ``horizon=None`` solves the stationary form and
        returns its discounted / first-exit occupancy.
    initial : array_like, shape (n_states,), optional
        Start distribution (defaults to ``mdp.initial``), e.g. the demonstrations' empirical
        start states.
    checkpoint_every : int, optional
        Spacing ``k`` of stored value vectors; ``None`` chooses automatically.
    tol, max_iter, method
        Stationary form only, as in :func:`soft_value_iteration`
        (``method="policy_iteration"`` for discounts near 1).
    backend : {"auto", "numpy", "numba"}, default "auto"
        ``"numba"`` runs the finite-horizon pass in compiled, multi-threaded kernels (needs
        the optional ``numba``, ``pip install maxent_grid[fast]``; the results agree with
        ``"numpy"`` to rounding, and are the same bits on any number of threads: the
        kernels' layout depends on the problem's size only); a small problem (up to
        ``2**23`` state-action-steps and ``2**18`` state-action pairs) runs in a single
        compiled call instead, 2.3-7.7x faster than ``"numpy"`` on 10 x 10 to 80 x 80
        grids.  ``"auto"`` uses them only when numba is installed,
        ``n_states * n_actions * horizon >= NUMBA_MIN_WORK`` and the MDP's dynamics are
        regular enough for the kernels' compact encoding
        (:func:`maxent_grid._auto.compiled_pass_suits`: grids are; irregular random
        dynamics, or one state with many more successors than the rest, run several
        times faster with numpy).  ``horizon=None`` always runs the numpy solver.
    dtype : {numpy.float64, numpy.float32}, default numpy.float64
        The precision of the returned arrays: the pass runs in float64 either way and a
        float32 result is the float64 one rounded (a ValueError where a finite ``V_0``
        exceeds float32's range).

    Returns
    -------
    ExpectedVisitation
        ``state_actions`` ``(S, A)``, ``states`` ``(S,)`` and ``values`` ``V_0`` ``(S,)``,
        in ``dtype``.  The result itself behaves as the ``(S, A)`` array ``state_actions``
        (``ev.shape``, ``np.asarray(ev)``, ``ev.sum()``, arithmetic).

    Notes
    -----
    ``state_actions`` is ``d (p_0 . V_0) / d c``, so the MaxEnt gradient's expected feature
    counts (Eq. 7.2.8, the model side of the moment gap) are one contraction away.

    Examples
    --------
    >>> import numpy as np
    >>> import maxent_grid as mg
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> ev = mg.expected_visitation(grid.mdp, grid.cost({"step_length": 1.0}), horizon=3,
    ...                             temperature=0.0)
    >>> ev.states
    array([1., 1., 1.])
    """
    mdp = _check_mdp(mdp)
    horizon = check_horizon(horizon, allow_none=True)
    tau = check_temperature(temperature)
    gamma = check_discount(discount)
    if cost_steps(cost) is not None:
        raise ValueError(
            f"cost has shape {np.shape(cost)}: expected_visitation takes a cost that is "
            "constant in time, of shape (n_states,) or (n_states, n_actions); for a "
            "time-varying cost use soft_value_iteration and forward_visitation."
        )
    cost_arr = check_cost(cost, mdp.n_states, mdp.n_actions)
    c_term = check_terminal_cost(terminal_cost, mdp.n_states)
    dist0 = _check_initial(initial, mdp)
    compiled = _compiled_backend(mdp, horizon, backend, "expected_visitation")
    _check_method(method)
    dtype = check_dtype(dtype)
    check_scalar(tol, "tol", min_value=0.0, include_min=False)  # checked even where unused
    check_scalar(max_iter, "max_iter", kind=int, min_value=1)
    if terminal_cost is not None:  # the default c_T = 0 forbids no start
        forbidden_start = (dist0 > 0) & mdp.terminal & np.isposinf(c_term)
        if forbidden_start.any():
            raise ValueError(
                f"initial puts probability mass {float(dist0[forbidden_start].sum()):.3g} on "
                f"terminal state(s) {np.flatnonzero(forbidden_start)[:5].tolist()} whose "
                "terminal_cost is +inf: those starts have no feasible trajectory (infinite value)."
            )
    if checkpoint_every is not None:  # checked even where unused (horizon=None)
        checkpoint_every = int(
            check_scalar(checkpoint_every, "checkpoint_every", kind=int, min_value=1)
        )
    if horizon is not None:
        _check_checkpoint_memory(horizon, mdp.n_states, mdp.n_actions, checkpoint_every)
        check_horizon_size(horizon, mdp.n_states, mdp.n_actions)  # the work: 2**44 entries
    if compiled:
        from . import _kernels

        total_sa, total_s, values0 = _kernels.expected_visitation(
            mdp, cost_arr, c_term, dist0, horizon, tau, gamma, checkpoint_every=checkpoint_every
        )
        return _expected_result(total_sa, total_s, values0, tau, gamma, horizon, dtype)
    matrix, transpose, terminal_index = _operators(mdp)

    if horizon is None:
        sol = soft_value_iteration(
            mdp,
            cost_arr,
            horizon=None,
            temperature=tau,
            discount=gamma,
            terminal_cost=c_term,
            tol=tol,
            max_iter=max_iter,
            method=method,
        )
        try:
            occ = _occupancy(mdp, sol.policy, terminal_index, dist0, gamma, tol, max_iter)
        except ValueError as error:
            if sol.converged:
                raise
            # An unconverged policy (say value iteration still climbing from V = 0 towards
            # an expensive goal) may avoid the terminal states: say that first.
            raise type(error)(
                f"the stationary solve (method={method!r}) did not converge after "
                f"{sol.n_iterations} iterations (see the ConvergenceWarning), so its policy "
                "is not the first-exit / discounted solution, and its occupancy fails: "
                f"{error}"
            ) from None
        return _expected_result(occ.state_actions, occ.states, sol.values, tau, gamma, None, dtype)

    n_states, n_actions = mdp.n_states, mdp.n_actions

    def backup(next_values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _backup(matrix, cost_arr, next_values, tau, gamma, terminal_index, c_term)

    total_sa = np.zeros((n_states, n_actions))
    total_s = np.zeros(n_states)
    dist = dist0.copy()
    arrived = dist0.copy()  # visits counted this step (terminal states: on arrival only)
    weight = 1.0

    def forward(t: int, policy_t: np.ndarray) -> None:
        nonlocal dist, arrived, weight, total_sa, total_s
        state_actions, next_dist = _forward_step(transpose, dist, policy_t, terminal_index, t)
        total_sa += weight * state_actions
        total_s += weight * arrived
        arrived = next_dist.copy()
        if terminal_index.size:
            arrived[terminal_index] -= dist[terminal_index]
        dist = next_dist
        weight *= gamma

    values0, policies = _policies_forward(
        backup, c_term, horizon, n_states, n_actions, checkpoint_every
    )
    for t, policy_t in policies:
        forward(t, policy_t)
    total_s += weight * arrived
    return _expected_result(total_sa, total_s, values0, tau, gamma, horizon, dtype)


def _expected_result(
    total_sa: np.ndarray,
    total_s: np.ndarray,
    values0: np.ndarray,
    temperature: float,
    discount: float,
    horizon: int | None,
    dtype: np.dtype,
) -> ExpectedVisitation:
    """The :class:`ExpectedVisitation` of a pass's float64 sums, in ``dtype``."""
    return ExpectedVisitation(
        state_actions=readonly(as_dtype(total_sa, dtype, "the expected visits")),
        states=readonly(as_dtype(total_s, dtype, "the expected visits")),
        values=readonly(as_dtype(values0, dtype, "the values V_0")),
        temperature=temperature,
        discount=discount,
        horizon=horizon,
    )
