"""Brute-force and plain-loop reference implementations of the CONVENTIONS.md math.

This module is the independent side of the core dynamic-programming tests.  It shares no
code with :mod:`maxent_grid` except :meth:`Problem.mdp`, which builds the
:class:`maxent_grid.TabularMDP` under test from the same dense arrays.  Everything else is
written from CONVENTIONS.md in plain Python loops over states, actions and successors
(``math.fsum``, ``math.exp``, ``math.log``), with no vectorised shortcut and no sparse
matrix, so that a bug in the package cannot be mirrored here by shared code.

What it provides
----------------
* :class:`Problem` and the seeded generators :func:`random_problem`,
  :func:`first_exit_problem`, :func:`discounted_problem`: tiny dense MDPs with a cost, a
  terminal cost, a terminal mask, an initial distribution, a horizon and a temperature.
* :func:`enumerate_paths`: every path ``(s_0, a_0, s_1, ...)`` with non-zero dynamics
  probability, ending early at a terminal state (which takes no action).
* :func:`brute_force_log_partition` and :func:`gibbs_path_probabilities`: ``log Z(s_0)`` and
  ``p(xi) = exp(-cost(xi)/tau) / Z`` by summing over the enumerated paths (deterministic
  dynamics).
* :func:`policy_path_probabilities` and :func:`visitation_from_paths`: path probabilities
  ``p_0(s_0) prod_t pi_t(a_t|s_t) P(s_{t+1}|s_t,a_t)`` and the ``D_t`` / ``rho_t`` they imply.
* :func:`soft_backward`, :func:`stationary_soft_values`, :func:`soft_bellman_backup`: the soft
  Bellman equations (finite horizon, discounted, first exit) in plain loops.
* :func:`free_energy` and :func:`expected_policy_kl`: the free energy
  ``F(pi) = E[sum_t c + tau log pi_t] + E[c_T]`` and ``tau E[sum_t KL(pi_t || pi*_t)]`` by an
  explicit forward recursion.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

INF = math.inf

__all__ = [
    "INF",
    "Path",
    "Problem",
    "brute_force_log_partition",
    "discounted_problem",
    "enumerate_paths",
    "expected_policy_kl",
    "feasible_states",
    "first_exit_problem",
    "free_energy",
    "gibbs_path_probabilities",
    "logsumexp",
    "path_cost",
    "policy_path_probabilities",
    "random_problem",
    "soft_backward",
    "soft_bellman_backup",
    "softmin",
    "stationary_soft_values",
    "visitation_from_paths",
]


# --------------------------------------------------------------------------- scalars
def logsumexp(terms: list[float]) -> float:
    """``log sum_i exp(x_i)`` of a list of floats (``-inf`` entries allowed)."""
    finite = [x for x in terms if x != -INF]
    if not finite:
        return -INF
    top = max(finite)
    return top + math.log(math.fsum(math.exp(x - top) for x in finite))


def softmin(q_values: list[float], temperature: float) -> float:
    """``-tau log sum_a exp(-Q_a / tau)``; the plain minimum at ``tau == 0``."""
    if temperature == 0.0:
        return min(q_values)
    return -temperature * logsumexp([-q / temperature for q in q_values])


def _boltzmann(q_values: list[float], temperature: float) -> list[float]:
    """``exp((V - Q_a)/tau)``, normalised explicitly; zeros when every ``Q_a`` is inf.

    At ``tau == 0`` the mass is split evenly among actions within ``1e-9 * max(1, |min Q|)``
    of the minimum.
    """
    finite = [q for q in q_values if q != INF]
    if not finite:
        return [0.0] * len(q_values)
    best = min(finite)
    if temperature == 0.0:
        tol = 1e-9 * max(1.0, abs(best))
        weights = [1.0 if q - best <= tol else 0.0 for q in q_values]
    else:
        weights = [0.0 if q == INF else math.exp(-(q - best) / temperature) for q in q_values]
    total = math.fsum(weights)
    return [w / total for w in weights]


# -------------------------------------------------------------------------- problems
@dataclass(frozen=True, eq=False)
class Problem:
    """A tiny dense MDP together with the parameters of a MaxEnt problem on it.

    Attributes
    ----------
    P : ndarray, shape (S, A, S)
        ``P[s, a, s'] = P(s' | s, a)``; rows of terminal states are ignored.
    cost : ndarray, shape (S, A)
        ``c(s, a)``; ``inf`` forbids an action.
    terminal_cost : ndarray, shape (S,)
        ``c_T``; ``inf`` forbids ending in a state.
    terminal : ndarray of bool, shape (S,)
    initial : ndarray, shape (S,)
    horizon : int or None
    temperature, discount : float
    """

    P: np.ndarray
    cost: np.ndarray
    terminal_cost: np.ndarray
    terminal: np.ndarray
    initial: np.ndarray
    horizon: int | None
    temperature: float
    discount: float = 1.0

    @property
    def n_states(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.P.shape[1])

    @property
    def is_deterministic(self) -> bool:
        live = ~self.terminal
        return bool(np.all(self.P[live].max(axis=-1) == 1.0))

    def mdp(self):
        """The :class:`maxent_grid.TabularMDP` under test (the only package code used here)."""
        from maxent_grid import TabularMDP

        return TabularMDP.from_dense(self.P, self.initial, self.terminal)

    def successors(self, state: int, action: int) -> list[tuple[int, float]]:
        """``[(s', P(s'|s,a)), ...]`` over successors of non-zero probability."""
        row = self.P[state, action]
        return [(nxt, float(row[nxt])) for nxt in range(self.n_states) if row[nxt] > 0.0]

    def with_(self, **changes) -> Problem:
        """A copy with some fields replaced."""
        return replace(self, **changes)


def _random_dynamics(
    rng: np.random.Generator, n_states: int, n_actions: int, stochastic: bool, max_successors: int
) -> np.ndarray:
    P = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            k = int(rng.integers(1, max_successors + 1)) if stochastic else 1
            targets = rng.choice(n_states, size=min(k, n_states), replace=False)
            if len(targets) == 1:
                P[s, a, targets[0]] = 1.0
            else:
                probs = rng.dirichlet(np.ones(len(targets)))
                probs = np.maximum(probs, 0.05)
                P[s, a, targets] = probs / probs.sum()
    return P


def random_problem(
    seed: int,
    *,
    stochastic: bool = False,
    terminal: bool = False,
    inf_terminal_cost: bool = False,
    forbidden: bool = False,
    discount: float = 1.0,
    n_states: int | None = None,
    n_actions: int | None = None,
    horizon: int | None = None,
    temperature: float | None = None,
    max_successors: int = 2,
    finite_terminal_cost: bool = True,
) -> Problem:
    """A seeded random finite-horizon problem with 2-4 states, 2-3 actions, horizon 1-4.

    Parameters
    ----------
    seed : int
    stochastic : bool
        Up to ``max_successors`` successors per ``(s, a)`` (else deterministic).
    terminal : bool
        Make one or two states terminal (their transition rows are junk or zero, to check
        that they are ignored).
    inf_terminal_cost : bool
        Put ``c_T = inf`` on some states.
    forbidden : bool
        Put ``c = inf`` on about a quarter of the state-action pairs (and a whole row
        sometimes).
    finite_terminal_cost : bool
        Random ``c_T`` in [0, 1) (else zero).

    The initial distribution is a random mixture of states from which some path is
    feasible; the generator retries until at least one non-terminal state is feasible.
    """
    rng = np.random.default_rng(seed)
    for _ in range(1000):
        S = int(n_states or rng.integers(2, 5))
        A = int(n_actions or rng.integers(2, 4))
        H = int(horizon or rng.integers(1, 5))
        tau = float(temperature if temperature is not None else rng.uniform(0.3, 2.0))
        P = _random_dynamics(rng, S, A, stochastic, max_successors)
        cost = rng.uniform(-1.0, 2.0, size=(S, A))
        c_T = rng.uniform(0.0, 1.0, size=S) if finite_terminal_cost else np.zeros(S)
        term = np.zeros(S, dtype=bool)
        if terminal:
            n_term = int(rng.integers(1, min(2, S - 1) + 1))
            term[rng.choice(S, size=n_term, replace=False)] = True
            for g in np.flatnonzero(term):
                # Ignored rows: zero, or arbitrary non-negative junk.
                P[g] = 0.0 if rng.random() < 0.5 else rng.uniform(0.0, 3.0, size=(A, S))
        if inf_terminal_cost:
            c_T[rng.random(S) < 0.4] = INF
        if forbidden:
            cost[rng.random((S, A)) < 0.25] = INF
            if rng.random() < 0.5:
                cost[int(rng.integers(S))] = INF
        problem = Problem(P, cost, c_T, term, np.full(S, 1.0 / S), H, tau, float(discount))
        ok = feasible_states(problem)
        if not (ok & ~term).any():
            continue
        weights = rng.uniform(0.2, 1.0, size=S) * ok
        weights[rng.random(S) < 0.3] = 0.0
        # At least one feasible non-terminal start, so that some action is always taken.
        weights[rng.choice(np.flatnonzero(ok & ~term))] = rng.uniform(0.2, 1.0)
        return problem.with_(initial=weights / weights.sum())
    raise RuntimeError("could not draw a feasible problem")


def first_exit_problem(seed: int, *, stochastic: bool = False, n_states: int = 4) -> Problem:
    """A first-exit problem (discount 1, terminal states) whose soft values are finite.

    State 0 (and sometimes state 1) is terminal; action 0 of every other state ``s`` moves
    only to states ``< s``, so every state can exit; the other actions are random and make
    cycles.  Costs lie in [1, 2] and ``tau`` in [0.2, 0.8], so ``c > tau log A`` and the
    soft path sums converge.
    """
    rng = np.random.default_rng(seed)
    S = n_states
    A = int(rng.integers(2, 4))
    P = _random_dynamics(rng, S, A, stochastic, 2)
    for s in range(1, S):
        P[s, 0] = 0.0
        below = rng.choice(s, size=min(s, 2 if stochastic else 1), replace=False)
        probs = rng.dirichlet(np.ones(len(below))) * 0.9 + 0.1 / len(below)
        P[s, 0, below] = probs / probs.sum()
    term = np.zeros(S, dtype=bool)
    term[0] = True
    if rng.random() < 0.5:
        term[1] = True
    P[term] = 0.0
    cost = rng.uniform(1.0, 2.0, size=(S, A))
    c_T = np.where(term, rng.uniform(0.0, 1.0, size=S), 0.0)
    initial = rng.uniform(0.1, 1.0, size=S)
    return Problem(
        P, cost, c_T, term, initial / initial.sum(), None, float(rng.uniform(0.2, 0.8)), 1.0
    )


def discounted_problem(
    seed: int,
    *,
    stochastic: bool = False,
    forbidden: bool = False,
    terminal: bool = False,
    n_states: int | None = None,
) -> Problem:
    """A stationary discounted problem (discount in [0.5, 0.9]).

    With ``forbidden``, some costs are inf but action 0 always has a finite cost, so every
    value is finite.  With ``terminal``, one state is terminal with a finite ``c_T``.
    """
    rng = np.random.default_rng(seed)
    S = int(n_states or rng.integers(2, 5))
    A = int(rng.integers(2, 4))
    P = _random_dynamics(rng, S, A, stochastic, 2)
    cost = rng.uniform(-1.0, 2.0, size=(S, A))
    if forbidden:
        mask = rng.random((S, A)) < 0.3
        mask[:, 0] = False
        cost[mask] = INF
    term = np.zeros(S, dtype=bool)
    c_T = np.zeros(S)
    if terminal:
        term[int(rng.integers(S))] = True
        c_T[term] = rng.uniform(-1.0, 1.0)
        P[term] = 0.0
    initial = rng.uniform(0.1, 1.0, size=S)
    return Problem(
        P,
        cost,
        c_T,
        term,
        initial / initial.sum(),
        None,
        float(rng.uniform(0.2, 2.0)),
        float(rng.uniform(0.5, 0.9)),
    )


# ------------------------------------------------------------------ soft Bellman
def soft_bellman_backup(
    problem: Problem,
    next_values: list[float],
    *,
    temperature: float | None = None,
    discount: float | None = None,
    cost: np.ndarray | None = None,
) -> tuple[list[float], list[list[float]], list[list[float]]]:
    """One backup ``V_t`` from ``V_{t+1}``: returns ``(V, Q, pi)`` as nested lists.

    ``Q(s,a) = c(s,a) + discount * sum_s' P(s'|s,a) V(s')`` (inf if ``c`` is inf or a
    successor of non-zero probability has inf value); ``V = softmin_tau Q``; terminal states
    keep ``c_T``, with ``Q = inf`` and a zero policy row.
    """
    tau = problem.temperature if temperature is None else temperature
    gamma = problem.discount if discount is None else discount
    c = problem.cost if cost is None else cost
    S, A = problem.n_states, problem.n_actions
    values, q_table, policy = [], [], []
    for s in range(S):
        if problem.terminal[s]:
            values.append(float(problem.terminal_cost[s]))
            q_table.append([INF] * A)
            policy.append([0.0] * A)
            continue
        row = []
        for a in range(A):
            if c[s, a] == INF:
                row.append(INF)
                continue
            terms = []
            for nxt, p in problem.successors(s, a):
                if next_values[nxt] == INF:
                    terms = None
                    break
                terms.append(p * next_values[nxt])
            row.append(INF if terms is None else float(c[s, a]) + gamma * math.fsum(terms))
        q_table.append(row)
        values.append(softmin(row, tau))
        policy.append(_boltzmann(row, tau))
    return values, q_table, policy


def soft_backward(
    problem: Problem,
    *,
    horizon: int | None = None,
    temperature: float | None = None,
    discount: float | None = None,
    cost: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite-horizon soft value iteration in plain loops: ``V (H+1,S)``, ``Q``, ``pi (H,S,A)``."""
    H = problem.horizon if horizon is None else horizon
    values = [None] * (H + 1)
    q_values = [None] * H
    policy = [None] * H
    values[H] = [float(x) for x in problem.terminal_cost]
    for t in range(H - 1, -1, -1):
        values[t], q_values[t], policy[t] = soft_bellman_backup(
            problem, values[t + 1], temperature=temperature, discount=discount, cost=cost
        )
    return np.array(values), np.array(q_values), np.array(policy)


def stationary_soft_values(
    problem: Problem, *, tol: float = 1e-15, max_iter: int = 200_000
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stationary soft value iteration (discount < 1 or first exit) run to convergence.

    Starts from ``V = 0`` (``c_T`` on terminal states) and iterates :func:`soft_bellman_backup`
    until ``max |V_new - V| <= tol * max(1, |V_new|)``.  Returns ``(V, Q, pi)``.
    """
    values = [
        float(problem.terminal_cost[s]) if problem.terminal[s] else 0.0
        for s in range(problem.n_states)
    ]
    for _ in range(max_iter):
        new, q_table, policy = soft_bellman_backup(problem, values)
        change = max(
            0.0 if n == v else abs(n - v) / max(1.0, abs(n))
            for n, v in zip(new, values, strict=True)
        )
        values = new
        if change <= tol:
            return np.array(values), np.array(q_table), np.array(policy)
    raise RuntimeError("reference stationary value iteration did not converge")


def feasible_states(problem: Problem) -> np.ndarray:
    """States ``s`` from which a path of finite cost exists (finite ``V_0``), shape (S,)."""
    H = problem.horizon
    ok = [problem.terminal_cost[s] != INF for s in range(problem.n_states)]
    for _ in range(H):
        new = []
        for s in range(problem.n_states):
            if problem.terminal[s]:
                new.append(problem.terminal_cost[s] != INF)
                continue
            new.append(
                any(
                    problem.cost[s, a] != INF
                    and all(ok[nxt] for nxt, _ in problem.successors(s, a))
                    for a in range(problem.n_actions)
                )
            )
        ok = new
    return np.array(ok, dtype=bool)


# ----------------------------------------------------------------- path enumeration
@dataclass(frozen=True)
class Path:
    """An enumerated path and its dynamics probability ``prod_t P(s_{t+1}|s_t,a_t)``."""

    states: tuple[int, ...]
    actions: tuple[int, ...]
    dynamics_probability: float


def enumerate_paths(problem: Problem, start: int, horizon: int | None = None) -> list[Path]:
    """All paths of non-zero dynamics probability from ``start`` with at most ``H`` actions.

    A path ends when it enters a terminal state (a terminal start gives the empty path) and
    otherwise after exactly ``H`` actions.  Forbidden actions are included (their paths have
    infinite cost).
    """
    H = problem.horizon if horizon is None else horizon
    paths: list[Path] = []

    def extend(states: list[int], actions: list[int], prob: float) -> None:
        here = states[-1]
        if problem.terminal[here] or len(actions) == H:
            paths.append(Path(tuple(states), tuple(actions), prob))
            return
        for a in range(problem.n_actions):
            for nxt, p in problem.successors(here, a):
                extend([*states, nxt], [*actions, a], prob * p)

    extend([start], [], 1.0)
    return paths


def path_cost(problem: Problem, path: Path, discount: float | None = None) -> float:
    """``sum_t gamma**t c(s_t, a_t) + gamma**L c_T(s_L)`` (inf if any term is inf)."""
    gamma = problem.discount if discount is None else discount
    terms = [
        gamma**t * float(problem.cost[s, a])
        for t, (s, a) in enumerate(zip(path.states[:-1], path.actions, strict=True))
    ]
    terms.append(gamma ** len(path.actions) * float(problem.terminal_cost[path.states[-1]]))
    if any(x == INF for x in terms):
        return INF
    return math.fsum(terms)


def brute_force_log_partition(problem: Problem, start: int) -> float:
    """``log Z(s_0) = logsumexp(-cost(xi)/tau)`` over all feasible paths from ``start``.

    Deterministic dynamics only (where ``p(xi) ∝ exp(-cost(xi)/tau)`` is exact).
    """
    if not problem.is_deterministic:
        raise ValueError("brute-force partition functions need deterministic dynamics")
    tau = problem.temperature
    return logsumexp([-path_cost(problem, xi) / tau for xi in enumerate_paths(problem, start)])


def gibbs_path_probabilities(problem: Problem, start: int) -> list[tuple[Path, float]]:
    """``[(xi, exp(-cost(xi)/tau) / Z(s_0)), ...]`` for every enumerated path (deterministic)."""
    log_z = brute_force_log_partition(problem, start)
    tau = problem.temperature
    out = []
    for xi in enumerate_paths(problem, start):
        c = path_cost(problem, xi)
        out.append((xi, 0.0 if c == INF else math.exp(-c / tau - log_z)))
    return out


def policy_path_probabilities(
    problem: Problem, policy: np.ndarray, start: int
) -> list[tuple[Path, float]]:
    """``[(xi, prod_t pi_t(a_t|s_t) P(s_{t+1}|s_t,a_t)), ...]`` for every enumerated path."""
    out = []
    for xi in enumerate_paths(problem, start):
        prob = xi.dynamics_probability
        for t, (s, a) in enumerate(zip(xi.states[:-1], xi.actions, strict=True)):
            prob *= float(policy[t, s, a])
        out.append((xi, prob))
    return out


def visitation_from_paths(
    problem: Problem, weighted_paths: list[tuple[Path, float]], horizon: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``D_t(s)`` (H+1, S) and ``rho_t(s, a)`` (H, S, A) by summing path weights.

    A path of ``L < H`` actions sits in its last (terminal) state at every ``t >= L``.
    """
    H = problem.horizon if horizon is None else horizon
    S, A = problem.n_states, problem.n_actions
    D = [[[] for _ in range(S)] for _ in range(H + 1)]
    rho = [[[[] for _ in range(A)] for _ in range(S)] for _ in range(H)]
    for xi, weight in weighted_paths:
        length = len(xi.actions)
        for t in range(H + 1):
            D[t][xi.states[min(t, length)]].append(weight)
        for t in range(length):
            rho[t][xi.states[t]][xi.actions[t]].append(weight)
    D_arr = np.array([[math.fsum(cell) for cell in row] for row in D])
    rho_arr = np.array([[[math.fsum(cell) for cell in r] for r in row] for row in rho])
    return D_arr, rho_arr.reshape(H, S, A)


# ------------------------------------------------------------------ free energy
def _forward_accumulate(problem: Problem, policy: np.ndarray, step_term) -> float:
    """``sum_t sum_{s live} D_t(s) sum_a pi_t(a|s) step_term(t, s, a)`` plus ``E[c_T(s_H)]``.

    ``D`` follows ``policy`` (terminal mass stays).  Discount 1 only.
    """
    S, A, H = problem.n_states, problem.n_actions, policy.shape[0]
    dist = [float(x) for x in problem.initial]
    total = []
    for t in range(H):
        new = [0.0] * S
        for s in range(S):
            if dist[s] == 0.0:
                continue
            if problem.terminal[s]:
                new[s] += dist[s]
                continue
            for a in range(A):
                p = float(policy[t, s, a])
                if p == 0.0:
                    continue
                total.append(dist[s] * p * step_term(t, s, a, p))
                for nxt, q in problem.successors(s, a):
                    new[nxt] += dist[s] * p * q
        dist = new
    for s in range(S):
        if dist[s] > 0.0:
            total.append(dist[s] * float(problem.terminal_cost[s]))
    if any(x == INF for x in total):
        return INF
    return math.fsum(total)


def free_energy(problem: Problem, policy: np.ndarray) -> float:
    """``F(pi) = E_pi[sum_t (c(s_t,a_t) + tau log pi_t(a_t|s_t))] + E_pi[c_T(s_H)]``.

    Computed by an explicit forward recursion from ``problem.initial`` (discount 1); a path
    that enters a terminal state stops accruing and pays that state's ``c_T``.
    """
    tau = problem.temperature

    def step(t: int, s: int, a: int, p: float) -> float:
        return float(problem.cost[s, a]) + tau * math.log(p)

    return _forward_accumulate(problem, policy, step)


def expected_policy_kl(problem: Problem, policy: np.ndarray, reference: np.ndarray) -> float:
    """``tau E_policy[sum_t KL(policy_t(.|s_t) || reference_t(.|s_t))]`` (forward recursion).

    By the chain rule of relative entropy this equals ``F(policy) - F(reference)`` when
    ``reference`` is the soft-optimal policy.
    """
    tau = problem.temperature

    def step(t: int, s: int, a: int, p: float) -> float:
        return tau * (math.log(p) - math.log(float(reference[t, s, a])))

    kl_problem = problem.with_(terminal_cost=np.zeros(problem.n_states))
    return _forward_accumulate(kl_problem, policy, step)


def sure_exit_states(problem: Problem) -> np.ndarray:
    """Reference for the first-exit support: the states from which some stationary
    deterministic policy of finite-cost actions reaches a finite-cost terminal state with
    probability 1.  Every such policy (at most 3**5 here) is enumerated, and its
    reach probabilities solved exactly on the states from which its chain can reach a
    goal (the others have probability 0)."""
    S, A = problem.n_states, problem.n_actions
    goal = problem.terminal & np.isfinite(problem.terminal_cost)
    live = np.flatnonzero(~problem.terminal)
    choices = [[a for a in range(A) if np.isfinite(problem.cost[s, a])] or [None] for s in live]
    best = goal.astype(float)
    for actions in itertools.product(*choices):
        chain = np.zeros((S, S))
        for s, a in zip(live, actions, strict=True):
            if a is not None:
                chain[s] = problem.P[s, a]
        can = goal.copy()  # graph search: states whose chain can reach a goal
        for _ in range(S):
            can = can | (~problem.terminal & ((chain > 0) & can[None, :]).any(axis=1))
        unknown = np.flatnonzero(can & ~problem.terminal)
        reach = goal.astype(float)
        if unknown.size:
            system = np.eye(unknown.size) - chain[np.ix_(unknown, unknown)]
            reach[unknown] = np.linalg.solve(system, chain[unknown][:, goal].sum(axis=1))
        best = np.maximum(best, reach)
    return best > 1.0 - 1e-9


def central_difference(fun, w: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """Central finite differences of the scalar ``fun`` at ``w``, one coordinate at a time."""
    out = np.empty_like(w)
    for k in range(w.size):
        e = np.zeros_like(w)
        e[k] = eps
        out[k] = (fun(w + e) - fun(w - e)) / (2 * eps)
    return out
