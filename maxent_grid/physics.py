"""Physics-derived tabular dynamics: grid transitions estimated by pushing a pymunk puck.

:func:`physics_transitions` estimates ``P(s' | s, a)`` of a grid world by simulation: for every
free cell and action, a puck (a pymunk circle) placed at the cell centre receives an impulse
in the direction of the action, slides on a damped floor, collides with the walls, and
stops; the cell it stops in is the successor.  Repeating this ``n_rollouts`` times with
noisy impulses gives the empirical successor distribution.  :func:`from_physics` returns a
:class:`~maxent_grid.GridWorld` with the same cells, states, features and terminal states as
:meth:`GridWorld.from_cells <maxent_grid.GridWorld.from_cells>` and these transitions.

The simulation
--------------
* Coordinates: cell ``(row, col)`` is the unit square ``[col, col + 1] x [row, row + 1]``;
  an action ``(d_row, d_col)`` pushes along ``(d_col, d_row)``.  No gravity (a top view).
* Walls are static segments on every edge between a free cell and a wall (or the map
  border), elasticity 0 and friction 0: a puck pushed into a wall stops against it, one
  pushed along it slides.  Only the walls within Chebyshev distance 3 of the start cell are
  built (the puck cannot travel further: see ``speed_noise``).
* The floor damps velocity exponentially (pymunk ``space.damping``, rate ``damping_rate``
  per second); the initial speed is calibrated once, by a rollout in empty space, so that an
  unobstructed push travels exactly the length of the move (1 cell, or ``sqrt(2)`` for a
  diagonal) in ``sim_time`` seconds of fixed ``dt`` steps.
* Time step: pymunk detects collisions at the end of each step, so a puck that moves its
  radius or more in one step can pass through a wall (a wall segment has no thickness).
  :func:`physics_transitions` therefore raises ``ValueError`` unless every push it draws
  moves less than ``puck_radius`` per step (``speed * dt < puck_radius``); the default
  ``dt = 1/60`` leaves a wide margin.  Any rollout that still ends outside the free cells
  is counted in ``n_escaped``, and :func:`from_physics` refuses such an estimate.
* Noise, per rollout: with probability ``slip`` the executed move is one of the two
  neighbouring actions in the clockwise order (``slip / 2`` each, exactly the slip model of
  :mod:`maxent_grid.grid`); then the push direction is rotated by ``N(0, angle_noise^2)``
  radians and its speed scaled by ``clip(1 + N(0, speed_noise^2), 0, 2)``.

Where it agrees with the analytic slip model
--------------------------------------------
On open floor and with small continuous noise every push lands in the neighbouring cell it
aims at, so the estimate equals the analytic model of the same ``slip`` up to binomial
sampling error (and exactly, for ``slip = 0``); pushes straight into walls stay put in
both.  They differ where physics differs: large noise (pushes that fall short or overshoot
a cell), and, with 8-connectivity, diagonal pushes next to walls.  A diagonal push into a
wall or the map's border slides along it into the cell beside (from the top row, up-right
ends one cell to the right), where the analytic model stays put.  One aimed past a wall
corner hits the corner and may slide off it into a straight neighbour, where the analytic
model (without ``cut_corners``) stays put too; it never passes the corner, so
:func:`from_physics` refuses ``cut_corners=True``.

Determinism
-----------
Every state builds a fresh :class:`pymunk.Space` with its walls and fixed solver settings
(``iterations``, ``dt``, number of steps); each of its rollouts adds a fresh puck, runs, and
removes it, which gives the same bits as a fresh space per rollout (tested) in less than
half the time (building the walls was most of a rollout: whole estimates run 2.3-3x
faster; the cached classroom model, 33,600 rollouts, in 4.7 s instead of 14.4 s).  The
noise of state ``s`` and action ``a`` comes from its own stream
``numpy.random.default_rng([seed, s, a])``, where ``seed`` is ``rng`` itself when it is an
int (a ``Generator`` contributes one draw).  The estimate is therefore reproducible
bit for bit for a seed (on a given pymunk build), and any subset of states can be
re-simulated alone.

Caching
-------
pymunk is an optional dependency, imported lazily inside the functions here; ``import
maxent_grid`` and ``import maxent_grid.physics`` do not import it.  Notebooks and graders
use :func:`load_physics_map`, which reads cached estimates for built-in maps from
``assets/physics/<name>.npz`` (:data:`CACHED_MAPS` lists them and their settings) without
pymunk; ``python assets/physics/generate_physics.py`` rebuilds the files.
"""

from __future__ import annotations

import dataclasses
import io
import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import FrozenArrays, check_memory, check_rng, check_scalar, readonly
from .grid import WALL, GridWorld, _parse_text
from .mdp import TabularMDP

__all__ = [
    "PhysicsSettings",
    "PhysicsTransitions",
    "physics_transitions",
    "from_physics",
    "load_physics_map",
    "write_physics_cache",
    "CACHED_MAPS",
]

MSG_NO_PYMUNK = (
    "{what} needs pymunk, the 2-D physics engine: pip install pymunk "
    "(or pip install 'maxent_grid[physics]'); cached models load without it "
    "(maxent_grid.physics.load_physics_map)."
)

#: Chebyshev radius (cells) of the walls built around a start cell.
WALL_RADIUS = 3
#: Largest ``angle_noise`` (radians) and ``speed_noise``: beyond a few radians the push
#: direction is already uniform, and beyond a few units the speed scale is already 0 or 2
#: (it is clipped); the bound keeps ``noise * N(0, 1)`` far from overflow.
MAX_NOISE = 1e3
#: Smallest ``puck_radius`` (cells): the puck's moment of inertia ``r^2 / 2`` must not
#: underflow to 0 (pymunk refuses a body without one).
MIN_PUCK_RADIUS = 1e-150
#: Bytes per rollout of one (state, action): its noise arrays and their Python lists.
BYTES_PER_ROLLOUT = 160

MSG_COARSE_DT = (
    "dt == {dt!r} is too coarse for puck_radius == {radius!r}: the fastest push (state "
    "{state}, action {action}, {speed:.3g} cells/s) moves the puck {step:.3g} cells in one "
    "time step, not less than its radius, so it can pass through a wall between two steps; "
    "use dt < {limit:.3g} (or lower speed_noise, or a larger puck_radius)."
)
MSG_ESCAPED = (
    "{n_escaped} of {n_total} rollouts ended outside the free cells (the puck passed through "
    "a wall or left the map), so the estimate is no model of the map, where a push into a "
    "wall stays put; lower dt (now {dt!r}) or the push noise."
)

#: Built-in maps with cached physics estimates in ``assets/physics`` and their settings.
CACHED_MAPS: dict[str, dict[str, Any]] = {
    "classroom": dict(
        connectivity=4, slip=0.1, angle_noise=0.15, speed_noise=0.15, n_rollouts=400, seed=0
    ),
    "four-rooms": dict(
        connectivity=4, slip=0.1, angle_noise=0.15, speed_noise=0.15, n_rollouts=200, seed=0
    ),
}


def _require_pymunk(what: str) -> Any:
    try:
        import pymunk
    except ImportError as error:
        raise ImportError(MSG_NO_PYMUNK.format(what=what)) from error
    return pymunk


@dataclass(frozen=True)
class PhysicsSettings:
    """Settings of the puck simulation (see the module docstring).

    Attributes
    ----------
    slip : float in [0, 1)
        Probability that the executed move is a neighbouring action.
    angle_noise : float in [0, 1e3]
        Standard deviation of the push direction, radians (at most :data:`MAX_NOISE`).
    speed_noise : float in [0, 1e3]
        Standard deviation of the relative push speed (at most :data:`MAX_NOISE`).
    n_rollouts : int >= 1
        Rollouts per (state, action); their noise must fit in memory
        (:data:`BYTES_PER_ROLLOUT` each, checked by :func:`physics_transitions`).
    puck_radius : float in [1e-150, 0.5)
        Cells (at least :data:`MIN_PUCK_RADIUS`).
    damping_rate : float > 0
        Velocity decay rate of the floor, 1/s.
    sim_time : float >= dt
        Simulated seconds per rollout, as ``round(sim_time / dt)`` steps of ``dt``
        (``sim_time=0.5, dt=0.3`` simulates 2 steps, 0.6 s).
    dt : float > 0
        pymunk time step.
    iterations : int >= 1
        pymunk solver iterations.
    """

    slip: float = 0.0
    angle_noise: float = 0.05
    speed_noise: float = 0.05
    n_rollouts: int = 100
    puck_radius: float = 0.25
    damping_rate: float = 4.0
    sim_time: float = 2.0
    dt: float = 1.0 / 60.0
    iterations: int = 10

    def __post_init__(self) -> None:
        check_scalar(self.slip, "slip", min_value=0.0, max_value=1.0, include_max=False)
        check_scalar(self.angle_noise, "angle_noise", min_value=0.0, max_value=MAX_NOISE)
        check_scalar(self.speed_noise, "speed_noise", min_value=0.0, max_value=MAX_NOISE)
        check_scalar(self.n_rollouts, "n_rollouts", kind=int, min_value=1)
        check_scalar(
            self.puck_radius,
            "puck_radius",
            min_value=0.0,
            max_value=0.5,
            include_min=False,
            include_max=False,
        )
        if self.puck_radius < MIN_PUCK_RADIUS:
            raise ValueError(
                f"puck_radius == {self.puck_radius!r} is too small: the puck's moment of "
                f"inertia r^2 / 2 underflows float64; use puck_radius >= {MIN_PUCK_RADIUS:g}."
            )
        check_scalar(self.damping_rate, "damping_rate", min_value=0.0, include_min=False)
        check_scalar(self.sim_time, "sim_time", min_value=0.0, include_min=False)
        check_scalar(self.dt, "dt", min_value=0.0, include_min=False)
        check_scalar(self.iterations, "iterations", kind=int, min_value=1)
        if self.sim_time < self.dt:
            raise ValueError(
                f"sim_time == {self.sim_time!r} is shorter than one time step dt == "
                f"{self.dt!r}: a rollout simulates round(sim_time / dt) steps of dt; give "
                "sim_time >= dt."
            )

    @property
    def n_steps(self) -> int:
        return max(1, int(round(self.sim_time / self.dt)))


@dataclass(frozen=True, eq=False)
class PhysicsTransitions(FrozenArrays):
    """Estimated transitions of a grid world (the result of :func:`physics_transitions`).

    Attributes
    ----------
    successors : ndarray of int, shape (n_states, n_actions, n_successors)
    probabilities : ndarray, shape (n_states, n_actions, n_successors)
        ``counts / n_rollouts``; each non-terminal row sums to 1.
    counts : ndarray of int, shape (n_states, n_actions, n_successors)
    settings : PhysicsSettings
    seed : int
        The base seed of the per-(state, action) noise streams.
    states : ndarray of int
        The states simulated (all non-terminal states unless a subset was asked for);
        other rows stay put with probability 1.
    n_escaped : int
        Rollouts whose puck ended outside the free cells (counted as staying).  It is 0
        unless the simulation failed; :func:`from_physics` and :func:`write_physics_cache`
        refuse an estimate with escapes.
    pymunk_version : str

    Notes
    -----
    The arrays are read-only, in pickles and deep copies too.
    """

    successors: np.ndarray
    probabilities: np.ndarray
    counts: np.ndarray
    settings: PhysicsSettings
    seed: int
    states: np.ndarray
    n_escaped: int
    pymunk_version: str


def _base_seed(rng: Any) -> int:
    if isinstance(rng, np.random.Generator):
        return int(rng.integers(0, 2**63 - 1))
    check_rng(rng)  # validates the type and the sign of a seed
    return int(rng)


def _wall_edges(free: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Unit edges ``(x0, y0, x1, y1)`` between free cells and walls / the border."""
    n_rows, n_cols = free.shape
    padded = np.zeros((n_rows + 2, n_cols + 2), dtype=bool)
    padded[1:-1, 1:-1] = free
    edges = []
    for r, c in np.argwhere(free):
        r, c = int(r), int(c)
        if not padded[r, c + 1]:  # above
            edges.append((c, r, c + 1, r))
        if not padded[r + 2, c + 1]:  # below
            edges.append((c, r + 1, c + 1, r + 1))
        if not padded[r + 1, c]:  # left
            edges.append((c, r, c, r + 1))
        if not padded[r + 1, c + 2]:  # right
            edges.append((c + 1, r, c + 1, r + 1))
    return edges


class _Simulator:
    """Rollouts of one puck with fixed settings, in a space with the walls of its state
    (:meth:`walls`, :meth:`rollout_in`) or, for reference, in a fresh space each
    (:meth:`rollout`)."""

    def __init__(self, pymunk: Any, settings: PhysicsSettings) -> None:
        self.pymunk = pymunk
        self.settings = settings
        self.damping = float(np.exp(-settings.damping_rate))
        self.speed_per_cell = 1.0 / self._travel(1.0)

    def _space(self):
        space = self.pymunk.Space()
        space.iterations = self.settings.iterations
        space.gravity = (0.0, 0.0)
        space.damping = self.damping
        return space

    def _run(self, space, body) -> None:
        for _ in range(self.settings.n_steps):
            space.step(self.settings.dt)

    def _puck(self, space, x: float, y: float, vx: float, vy: float):
        pymunk = self.pymunk
        r = self.settings.puck_radius
        body = pymunk.Body(1.0, pymunk.moment_for_circle(1.0, 0.0, r))
        body.position = (x, y)
        body.velocity = (vx, vy)
        shape = pymunk.Circle(body, r)
        shape.elasticity = 0.0
        shape.friction = 0.0
        space.add(body, shape)
        return body

    def _travel(self, speed: float) -> float:
        space = self._space()
        body = self._puck(space, 0.0, 0.0, speed, 0.0)
        self._run(space, body)
        return float(body.position[0])

    def walls(self, edges):
        """A fresh space holding the wall segments ``edges`` (rows ``x0, y0, x1, y1``)."""
        space = self._space()
        static = space.static_body
        for x0, y0, x1, y1 in edges:
            seg = self.pymunk.Segment(static, (x0, y0), (x1, y1), 0.0)
            seg.elasticity = 0.0
            seg.friction = 0.0
            space.add(seg)
        return space

    def rollout_in(self, space, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """Push a fresh puck through ``space`` (from :meth:`walls`), then remove it.

        The space holds only its walls again afterwards, so the next rollout in it starts
        from the same state: it gives the same bits as a rollout in a fresh space (a test
        checks this), without rebuilding the walls, which took most of a fresh rollout.
        """
        body = self._puck(space, x, y, vx, vy)
        self._run(space, body)
        px, py = body.position
        space.remove(body, *body.shapes)
        return float(px), float(py)

    def rollout(self, edges, x: float, y: float, vx: float, vy: float) -> tuple[float, float]:
        """One rollout in a fresh space with the walls ``edges``."""
        return self.rollout_in(self.walls(edges), x, y, vx, vy)


def _push_noise(
    seed: int, state: int, action: int, settings: PhysicsSettings, n_actions: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The executed actions, angle offsets and speed scales of the rollouts of one
    ``(state, action)``, drawn from its own stream ``default_rng([seed, state, action])``."""
    n = settings.n_rollouts
    stream = np.random.default_rng([seed, state, action])
    u = stream.random(n)
    angle = stream.standard_normal(n) * settings.angle_noise
    scale = np.clip(1.0 + stream.standard_normal(n) * settings.speed_noise, 0.0, 2.0)
    executed = np.where(
        u < settings.slip / 2,
        (action - 1) % n_actions,
        np.where(u < settings.slip, (action + 1) % n_actions, action),
    )
    return executed, angle, scale


def _check_time_step(
    seed: int,
    states: np.ndarray,
    n_actions: int,
    settings: PhysicsSettings,
    speeds: np.ndarray,
) -> None:
    """Raise ``ValueError`` if any push drawn moves ``puck_radius`` or more in one ``dt``.

    ``speeds[e]`` is the unscaled initial speed of executed action ``e`` (cells/s).  The
    first step moves at most ``speed * dt``: below the radius, the puck's centre cannot
    cross a wall segment between two collision checks, so it cannot tunnel.
    """
    fastest, where = 0.0, (0, 0)
    for s in states.tolist():
        for a in range(n_actions):
            executed, _, scale = _push_noise(seed, s, a, settings, n_actions)
            top = float(np.max(speeds[executed] * scale))
            if top > fastest:
                fastest, where = top, (s, a)
    if fastest * settings.dt >= settings.puck_radius:
        raise ValueError(
            MSG_COARSE_DT.format(
                dt=settings.dt,
                radius=settings.puck_radius,
                state=where[0],
                action=where[1],
                speed=fastest,
                step=fastest * settings.dt,
                limit=settings.puck_radius / fastest,
            )
        )


def _check_grid(grid: Any) -> GridWorld:
    if isinstance(grid, GridWorld):
        return grid
    raise TypeError(f"grid must be a GridWorld, got {type(grid).__name__}.")


def physics_transitions(
    grid: GridWorld,
    *,
    rng: Any = 0,
    settings: PhysicsSettings | None = None,
    states: Any = None,
    **options: Any,
) -> PhysicsTransitions:
    """Estimate ``P(s' | s, a)`` of a grid world by pushing a pymunk puck.

    Parameters
    ----------
    grid : GridWorld
        Its cells, connectivity and state numbering are used (its slip is not).
    rng : int or numpy.random.Generator, default 0
        The base seed of the per-(state, action) noise streams.
    settings : PhysicsSettings, optional
    states : array_like of int, optional
        Simulate only these states (others stay put); all non-terminal states by default.
    **options
        Fields of :class:`PhysicsSettings` (``slip``, ``angle_noise``, ``speed_noise``,
        ``n_rollouts``, ...), when ``settings`` is not given.

    Returns
    -------
    PhysicsTransitions

    Raises
    ------
    ImportError
        If pymunk is not installed (with the ``pip install pymunk`` hint).
    ValueError
        If ``dt`` is too coarse: a push drawn moves the puck ``puck_radius`` or more in one
        step, so it could pass through a wall (see the module docstring).
    """
    grid = _check_grid(grid)
    if settings is None:
        settings = PhysicsSettings(**options)
    elif options:
        raise TypeError("give either settings or keyword options, not both.")
    elif not isinstance(settings, PhysicsSettings):
        raise TypeError(f"settings must be a PhysicsSettings, got {type(settings).__name__}.")
    seed = _base_seed(rng)
    n = settings.n_rollouts
    check_memory(
        BYTES_PER_ROLLOUT * n,
        "n_rollouts",
        n,
        f"the push noise of {n} rollouts of one (state, action)",
    )
    pymunk = _require_pymunk("physics_transitions")
    n_states, n_actions = grid.n_states, grid.n_actions
    terminal = np.asarray(grid.mdp.terminal)
    if states is None:
        todo = np.flatnonzero(~terminal)
    else:
        given = np.asarray(states)
        if given.size and not np.issubdtype(given.dtype, np.integer):
            raise TypeError(f"states must hold integer state indices, got dtype {given.dtype}.")
        todo = np.unique(given.astype(np.int64).reshape(-1))
        if todo.size and (todo.min() < 0 or todo.max() >= n_states):
            raise ValueError(f"states must be state indices in 0..{n_states - 1}.")
        if terminal[todo].any():
            raise ValueError(
                f"states includes terminal state(s) {todo[terminal[todo]][:5].tolist()}, which "
                "take no action (their rows stay put): pass non-terminal states only."
            )
    free = grid.cells != WALL
    state_index = np.asarray(grid.state_index)
    n_rows, n_cols = free.shape
    sim = _Simulator(pymunk, settings)
    moves = np.asarray(grid.actions, dtype=np.float64)  # (A, 2) as (d_row, d_col)
    lengths = np.hypot(moves[:, 0], moves[:, 1])
    _check_time_step(seed, todo, n_actions, settings, sim.speed_per_cell * lengths)
    all_edges = _wall_edges(free)
    edge_array = np.array(all_edges, dtype=np.float64).reshape(-1, 4)
    rows: dict[tuple[int, int], dict[int, int]] = {}
    escaped = 0
    n = settings.n_rollouts
    for s in todo.tolist():
        r, c = (int(v) for v in grid.state_cells[s])
        if edge_array.size:
            mid_x = 0.5 * (edge_array[:, 0] + edge_array[:, 2])
            mid_y = 0.5 * (edge_array[:, 1] + edge_array[:, 3])
            near = (np.abs(mid_x - (c + 0.5)) <= WALL_RADIUS + 1) & (
                np.abs(mid_y - (r + 0.5)) <= WALL_RADIUS + 1
            )
            edges = [all_edges[i] for i in np.flatnonzero(near)]
        else:
            edges = []
        space = sim.walls(edges)
        for a in range(n_actions):
            executed, angle, scale = _push_noise(seed, s, a, settings, n_actions)
            tally: dict[int, int] = {}
            for e, th, sc in zip(executed.tolist(), angle.tolist(), scale.tolist(), strict=True):
                d_row, d_col = moves[e]
                length = lengths[e]
                cos, sin = np.cos(th), np.sin(th)
                dx, dy = d_col / length, d_row / length
                speed = sim.speed_per_cell * length * sc
                vx = speed * (cos * dx - sin * dy)
                vy = speed * (sin * dx + cos * dy)
                px, py = sim.rollout_in(space, c + 0.5, r + 0.5, vx, vy)
                fr, fc = int(np.floor(py)), int(np.floor(px))
                if 0 <= fr < n_rows and 0 <= fc < n_cols and state_index[fr, fc] >= 0:
                    dest = int(state_index[fr, fc])
                else:
                    escaped += 1
                    dest = s
                tally[dest] = tally.get(dest, 0) + 1
            rows[(s, a)] = tally
    width = max([len(t) for t in rows.values()] + [1])
    successors = np.repeat(np.arange(n_states)[:, None, None], n_actions, axis=1)
    successors = np.repeat(successors, width, axis=2)
    counts = np.zeros((n_states, n_actions, width), dtype=np.int64)
    counts[:, :, 0] = n  # untouched rows: stay put
    for (s, a), tally in rows.items():
        items = sorted(tally.items())
        counts[s, a, :] = 0
        for k, (dest, count) in enumerate(items):
            successors[s, a, k] = dest
            counts[s, a, k] = count
    probabilities = counts / float(n)
    return PhysicsTransitions(
        successors=readonly(successors),
        probabilities=readonly(probabilities),
        counts=readonly(counts),
        settings=settings,
        seed=seed,
        states=readonly(todo),
        n_escaped=escaped,
        pymunk_version=str(getattr(pymunk, "version", "unknown")),
    )


def _check_no_escapes(estimate: PhysicsTransitions) -> None:
    """Raise ``ValueError`` (:data:`MSG_ESCAPED`) if any rollout escaped the free cells."""
    if estimate.n_escaped:
        settings = estimate.settings
        n_total = settings.n_rollouts * estimate.counts.shape[1] * int(estimate.states.size)
        raise ValueError(
            MSG_ESCAPED.format(n_escaped=estimate.n_escaped, n_total=n_total, dt=settings.dt)
        )


def _with_transitions(grid: GridWorld, successors, probabilities, slip: float) -> GridWorld:
    mdp = TabularMDP(successors, probabilities, grid.mdp.initial, grid.mdp.terminal)
    return dataclasses.replace(grid, mdp=mdp, slip=float(slip))


def _as_grid(map: Any, connectivity, cut_corners, terrain_names, name) -> GridWorld:
    array_like = hasattr(map, "__array__") and not isinstance(map, GridWorld)  # a DataFrame
    if not (isinstance(map, GridWorld | str | list | tuple | np.ndarray) or array_like):
        raise TypeError(
            "map must be a GridWorld, a text map (str) or a 2-D array of cell characters, "
            f"got {type(map).__name__} ({map!r})."
        )
    asked = isinstance(cut_corners, bool | np.bool_) and bool(cut_corners)
    if asked or (isinstance(map, GridWorld) and map.cut_corners):
        raise ValueError(
            "cut_corners=True describes diagonal moves past a wall corner, which the "
            "simulated puck never makes (it hits the corner); give cut_corners=False (the "
            "default), or a grid built with it."
        )
    if isinstance(map, GridWorld):
        given = [k for k, v in (("terrain_names", terrain_names), ("name", name)) if v is not None]
        if given:
            raise ValueError(
                f"{' and '.join(given)} appl{'y' if len(given) > 1 else 'ies'} to a text map "
                "or cells; a GridWorld keeps its own (rebuild it first with "
                "grid.with_options(...))."
            )
        if connectivity is not None and connectivity != map.connectivity:
            return map.with_options(connectivity=connectivity, slip=0.0)
        return map.with_options(slip=0.0)
    cells = _parse_text(map) if isinstance(map, str) else np.asarray(map)
    return GridWorld.from_cells(
        cells,
        connectivity=4 if connectivity is None else connectivity,
        cut_corners=cut_corners,
        terrain_names=terrain_names,
        name=name,
    )


def from_physics(
    map: Any,
    *,
    rng: Any = 0,
    connectivity: int | None = None,
    cut_corners: bool = False,
    terrain_names: dict[str, str] | None = None,
    name: str | None = None,
    **options: Any,
) -> GridWorld:
    """A :class:`~maxent_grid.GridWorld` whose transitions come from pymunk rollouts.

    The grid's cells, states (non-wall cells, row-major), actions (clockwise from up),
    features, initial distribution and terminal states are those of
    :meth:`GridWorld.from_cells <maxent_grid.GridWorld.from_cells>`; only ``mdp``'s
    transitions are replaced by :func:`physics_transitions`.  Its ``slip`` attribute is the
    discrete slip used in the simulation (:meth:`GridWorld.with_options` rebuilds the
    *analytic* model).

    Parameters
    ----------
    map : GridWorld, str or array of str
        A grid world, a text map, or cells.
    rng : int or numpy.random.Generator, default 0
    connectivity : {4, 8}, optional
        Default: the grid's, or 4.
    cut_corners : bool, default False
        Must be False: the puck never passes a wall corner diagonally.
    terrain_names, name
        As in :meth:`GridWorld.from_text`, for a text map or cells only (a GridWorld keeps
        its own: giving them with one is an error).
    **options
        :class:`PhysicsSettings` fields: ``slip``, ``angle_noise``, ``speed_noise``,
        ``n_rollouts``, ``puck_radius``, ...

    Returns
    -------
    GridWorld

    Raises
    ------
    ImportError
        If pymunk is not installed.
    ValueError
        If ``dt`` is too coarse for the pushes drawn (see :func:`physics_transitions`), or
        a rollout ended outside the free cells (``n_escaped > 0``): the estimate would not
        keep a push into a wall in place; for ``cut_corners=True`` (or a grid built with
        it); for ``terrain_names`` or ``name`` given with a GridWorld.

    Examples
    --------
    >>> from maxent_grid.physics import from_physics
    >>> grid = from_physics("S..", n_rollouts=4, angle_noise=0.0, speed_noise=0.0, rng=0)
    >>> grid.mdp.to_dense()[0]  # from the left cell: up, right, down, left
    array([[1., 0., 0.],
           [0., 1., 0.],
           [1., 0., 0.],
           [1., 0., 0.]])
    """
    grid = _as_grid(map, connectivity, cut_corners, terrain_names, name)
    estimate = physics_transitions(grid, rng=rng, **options)
    _check_no_escapes(estimate)
    return _with_transitions(
        grid, estimate.successors, estimate.probabilities, estimate.settings.slip
    )


# ---------------------------------------------------------------------------------- cache
def _physics_dir():
    return resources.files("maxent_grid.assets").joinpath("physics")


def _cache_payload(grid: GridWorld, estimate: PhysicsTransitions, map_name: str) -> dict:
    meta = dict(
        map=map_name,
        text=grid.text,
        connectivity=grid.connectivity,
        cut_corners=grid.cut_corners,
        settings=dataclasses.asdict(estimate.settings),
        seed=estimate.seed,
        pymunk_version=estimate.pymunk_version,
        n_escaped=estimate.n_escaped,
    )
    width = estimate.successors.shape[2]
    index_dtype = np.int16 if grid.n_states < 2**15 else np.int32
    count_dtype = np.uint16 if estimate.settings.n_rollouts < 2**16 else np.uint32
    return dict(
        meta=np.array(json.dumps(meta, sort_keys=True)),
        successors=estimate.successors.astype(index_dtype),
        counts=estimate.counts.astype(count_dtype),
        width=np.array(width),
    )


def write_physics_cache(name: str, path: str | Path | None = None) -> Path:
    """Simulate a built-in map with its :data:`CACHED_MAPS` settings and write the cache.

    Parameters
    ----------
    name : str
        A key of :data:`CACHED_MAPS`.
    path : str or Path, optional
        Output file; default ``assets/physics/<name>.npz`` of the source tree.
        The file is written to a temporary name and renamed (no partial file).

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If ``name`` is not cached, ``path``'s directory does not exist, or a rollout ended
        outside the free cells (nothing is written then).
    """
    from .maps import load_map

    if name not in CACHED_MAPS:
        raise ValueError(
            f"name == {name!r} is not a cached map; choose from {sorted(CACHED_MAPS)}."
        )
    spec = dict(CACHED_MAPS[name])
    seed = spec.pop("seed")
    connectivity = spec.pop("connectivity")
    grid = load_map(name, connectivity=connectivity)
    if path is None:
        path = Path(__file__).resolve().parent.parent / "assets" / "physics" / f"{name}.npz"
    path = Path(path)
    if not path.parent.is_dir():  # checked before the simulation, not after it
        raise ValueError(
            f"path == {str(path)!r}: the directory {str(path.parent)!r} does not exist."
        )
    estimate = physics_transitions(grid, rng=seed, **spec)
    _check_no_escapes(estimate)
    payload = _cache_payload(grid, estimate, name)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **payload)
    tmp = path.with_name(path.name + ".tmp")
    try:
        tmp.write_bytes(buffer.getvalue())
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_physics_map(name: str) -> GridWorld:
    """A built-in map with its cached physics-derived transitions (no pymunk needed).

    Parameters
    ----------
    name : str
        A key of :data:`CACHED_MAPS` (``"classroom"``, ``"four-rooms"``).

    Returns
    -------
    GridWorld
        The map's grid world with the cached transitions; ``slip`` is the simulation's.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.physics import load_physics_map
    >>> grid = load_physics_map("classroom")
    >>> grid.shape, grid.n_states
    ((7, 7), 21)
    >>> bool(np.allclose(grid.mdp.to_dense().sum(axis=2)[~grid.mdp.terminal], 1.0))
    True
    """
    from .maps import load_map

    if name not in CACHED_MAPS:
        raise ValueError(
            f"name == {name!r} has no cached physics model; cached: {sorted(CACHED_MAPS)}."
        )
    resource = _physics_dir().joinpath(f"{name}.npz")
    with resources.as_file(resource) as path:
        if not Path(path).is_file():
            raise ValueError(
                f"the cache file for {name!r} is missing; run "
                "python assets/physics/generate_physics.py"
            )
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            successors = data["successors"].astype(np.int64)
            counts = data["counts"].astype(np.int64)
    grid = load_map(name, connectivity=meta["connectivity"])
    if grid.text != meta["text"]:
        raise ValueError(
            f"the physics cache of {name!r} was built for a different map; regenerate it with "
            "python assets/physics/generate_physics.py"
        )
    if int(meta.get("n_escaped", 0)):
        raise ValueError(
            f"the physics cache of {name!r} records {int(meta['n_escaped'])} rollouts that "
            "ended outside the free cells; regenerate it with python "
            "assets/physics/generate_physics.py"
        )
    n = int(meta["settings"]["n_rollouts"])
    return _with_transitions(grid, successors, counts / float(n), meta["settings"]["slip"])


def cache_metadata(name: str) -> dict[str, Any]:
    """The metadata stored with a cached physics model (settings, seed, pymunk version)."""
    if name not in CACHED_MAPS:
        raise ValueError(
            f"name == {name!r} has no cached physics model; cached: {sorted(CACHED_MAPS)}."
        )
    with resources.as_file(_physics_dir().joinpath(f"{name}.npz")) as path:
        with np.load(path, allow_pickle=False) as data:
            return json.loads(str(data["meta"]))
