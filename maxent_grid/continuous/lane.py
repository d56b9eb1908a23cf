"""The lane-driving example of Figure 7.2.1: a car on a two-lane road.

The vehicle (a kinematic bicycle, :class:`KinematicCar`; or the pymunk rigid body of
:class:`~maxent_grid.continuous.pymunk_world.PymunkCar` with ``physics="pymunk"``) drives
along ``x`` on a road ``-road_half_width <= y <= road_half_width`` with lane centres at
``y = +-lane_offset``.  Its cost is a :class:`~maxent_grid.continuous.WeightedCost` of six
features (weights in :data:`DEFAULT_WEIGHTS`):

============  ==================================================  =======================
``speed``     ``(v - v_ref)^2 / 2``                               track the speed limit
``heading``   ``psi^2 / 2``                                       point along the road
``accel``     ``a^2 / 2``                                         longitudinal effort
``steer``     ``kappa^2 / 2``                                     steering effort
``lane``      ``((y^2 - c^2) / c^2)^2``, ``c = lane_offset``      two basins, the lanes
``boundary``  ``max^2(0, y - w) + max^2(0, -w - y)``              expensive road edges
============  ==================================================  =======================

The car starts on the lane divider ``y = 0`` heading along the road.  There the lane term is
stationary (it is the top of the hump between the two lanes) and its Gauss-Newton
curvature ``8 y^2 / c^4`` vanishes, so iLQR from the symmetric initial guess returns the
straight drive along the divider, and nothing lateral has curvature at that mode: the
Laplace sampler (:func:`~maxent_grid.continuous.sample_laplace`) lets the lateral position
diffuse like ``sqrt(t)`` straight through the boundaries (Figure 7.2.1, left).  The
re-linearised sampler (:func:`~maxent_grid.continuous.sample_relinearized`) re-expands at
each sampled state, feels the lane basins and the boundaries, and its samples split into
the two lanes (Figure 7.2.1, right).

States are ``(x, y, heading, speed)``, controls ``(acceleration, curvature)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validation import (
    FrozenArrays,
    _refuse_booleans,
    as_float_array,
    check_memory,
    check_scalar,
    check_temperature,
    memory_error,
    readonly,
)
from ._checks import as_real_array, check_finite, check_int, check_positive
from .costs import HalfPlaneCost, ResidualCost, TrackingCost, WeightedCost
from .dynamics import Dynamics

__all__ = [
    "KinematicCar",
    "LaneProblem",
    "make_lane_problem",
    "lane_features",
    "spread_exponent",
    "plot_lane_samples",
    "DEFAULT_WEIGHTS",
    "FEATURE_NAMES",
]

#: Names of the lane features, in order.
FEATURE_NAMES = ("speed", "heading", "accel", "steer", "lane", "boundary")
#: Default feature weights of the lane cost.
DEFAULT_WEIGHTS: dict[str, float] = {
    "speed": 1.0,
    "heading": 20.0,
    "accel": 1.0,
    "steer": 2.0,
    "lane": 2.0,
    "boundary": 50.0,
}
#: State and control layout.
STATE_NAMES = ("x", "y", "heading", "speed")
CONTROL_NAMES = ("acceleration", "curvature")


class KinematicCar(Dynamics):
    """A kinematic car (unicycle with curvature steering), Euler-discretised with step ``dt``.

    ::

        x'   = x + v cos(psi) dt          psi' = psi + v kappa dt
        y'   = y + v sin(psi) dt          v'   = v + a dt

    State ``(x, y, psi, v)``: position (m), heading (rad), speed (m/s).  Control
    ``(a, kappa)``: acceleration (m/s^2) and path curvature (1/m), the kinematic bicycle's
    ``tan(steering angle) / wheelbase`` (using the curvature directly keeps the model free
    of the ``tan`` singularity under Gaussian noise).  Analytic Jacobians.

    Parameters
    ----------
    dt : float, default 0.2
        Time step in seconds.

    Examples
    --------
    >>> from maxent_grid.continuous.lane import KinematicCar
    >>> KinematicCar(dt=0.5).step([0.0, 0.0, 0.0, 10.0], [1.0, 0.0], 0)
    array([ 5. ,  0. ,  0. , 10.5])
    """

    n_state = 4
    n_control = 2

    def __init__(self, dt: float = 0.2) -> None:
        self.dt = check_positive(dt, "dt")

    def step(self, x, u, t):
        x, u = self._step_inputs(x, u)
        px, py, psi, v = np.moveaxis(x, -1, 0)
        a, kappa = np.moveaxis(u, -1, 0)
        dt = self.dt
        return np.stack(
            np.broadcast_arrays(
                px + v * np.cos(psi) * dt,
                py + v * np.sin(psi) * dt,
                psi + v * kappa * dt,
                v + a * dt,
            ),
            axis=-1,
        )

    def jacobians(self, x, u, t):
        x, u = self._step_inputs(x, u)
        lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        x = np.broadcast_to(x, lead + (4,))
        u = np.broadcast_to(u, lead + (2,))
        psi, v = x[..., 2], x[..., 3]
        kappa = u[..., 1]
        dt = self.dt
        fx = np.broadcast_to(np.eye(4), lead + (4, 4)).copy()
        fx[..., 0, 2] = -v * np.sin(psi) * dt
        fx[..., 0, 3] = np.cos(psi) * dt
        fx[..., 1, 2] = v * np.cos(psi) * dt
        fx[..., 1, 3] = np.sin(psi) * dt
        fx[..., 2, 3] = kappa * dt
        fu = np.zeros(lead + (4, 2))
        fu[..., 3, 0] = dt
        fu[..., 2, 1] = v * dt
        return fx, fu

    def __repr__(self) -> str:
        return f"KinematicCar(dt={self.dt})"


class _LaneResidual:
    """``(y^2 - c^2) / c^2``, zero on both lane centres ``y = +-c``, and its Jacobian (a
    module-level class rather than a closure, so that lane costs can be pickled)."""

    def __init__(self, lane_offset: float) -> None:
        self.lane_offset = float(lane_offset)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        c, y = self.lane_offset, x[..., 1]
        return ((y * y - c * c) / (c * c))[..., None]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        c = self.lane_offset
        jac = np.zeros(x.shape[:-1] + (1, 4))
        jac[..., 0, 1] = 2.0 * x[..., 1] / (c * c)
        return jac


def lane_features(
    *, speed: float = 10.0, lane_offset: float = 1.75, road_half_width: float = 3.5
) -> WeightedCost:
    """The six lane features (unit weights), named as :data:`FEATURE_NAMES`.

    Examples
    --------
    >>> from maxent_grid.continuous.lane import lane_features
    >>> lane_features().names
    ('speed', 'heading', 'accel', 'steer', 'lane', 'boundary')
    """
    c = check_positive(lane_offset, "lane_offset")
    w = check_positive(road_half_width, "road_half_width")
    if not c < w:
        raise ValueError(
            f"lane_offset == {c} must be smaller than road_half_width == {w} (the lanes lie "
            "inside the road)."
        )
    v_ref = check_positive(speed, "speed")

    lane = _LaneResidual(c)
    terms = [
        TrackingCost([0, 0, 0, 1.0], [0, 0, 0, v_ref], n_control=2, name="speed"),
        TrackingCost([0, 0, 1.0, 0], n_control=2, name="heading"),
        TrackingCost([0, 0, 0, 0], control_weight=[1.0, 0.0], name="accel"),
        TrackingCost([0, 0, 0, 0], control_weight=[0.0, 1.0], name="steer"),
        ResidualCost(lane, lane.jacobian, name="lane", n_state=4),
        HalfPlaneCost([[0, 1.0, 0, 0], [0, -1.0, 0, 0]], [w, w], name="boundary"),
    ]
    return WeightedCost(terms)


@dataclass(frozen=True, eq=False)
class LaneProblem(FrozenArrays):
    """The lane-driving problem of Figure 7.2.1 (build it with :func:`make_lane_problem`).

    Attributes
    ----------
    dynamics : Dynamics
    cost : WeightedCost
        Features :data:`FEATURE_NAMES` with the problem's weights.
    x0 : ndarray, shape (4,)
    u_init : ndarray, shape (horizon, 2)
        Zeros (coast straight at the reference speed): the symmetric initial guess.
    horizon : int
    temperature : float
        The temperature of the example: pass it to :func:`~maxent_grid.continuous.ilqr` and
        the samplers (``temperature=problem.temperature``).
    lane_centres : tuple of float
        ``(-lane_offset, +lane_offset)``.
    road_half_width : float
    speed : float
    """

    dynamics: Dynamics
    cost: WeightedCost
    x0: np.ndarray
    u_init: np.ndarray
    horizon: int
    temperature: float
    lane_centres: tuple[float, float]
    road_half_width: float
    speed: float
    feature_names: tuple[str, ...] = field(default=FEATURE_NAMES)

    @property
    def weights(self) -> np.ndarray:
        return self.cost.weights


def make_lane_problem(
    *,
    horizon: int = 30,
    dt: float = 0.2,
    speed: float = 10.0,
    lane_offset: float = 1.75,
    road_half_width: float = 3.5,
    start_lateral: float = 0.0,
    weights: dict[str, float] | Any = None,
    temperature: float = 1.0,
    physics: str = "kinematic",
) -> LaneProblem:
    """The two-lane road of Figure 7.2.1.

    Parameters
    ----------
    horizon : int, default 30
    dt : float, default 0.2
    speed : float, default 10.0
        Reference (and initial) speed in m/s.
    lane_offset : float, default 1.75
        Lane centres at ``y = +-lane_offset`` (3.5 m lanes).
    road_half_width : float, default 3.5
        Road edges at ``y = +-road_half_width``.
    start_lateral : float, default 0.0
        Initial ``y`` (0: on the divider).
    weights : mapping of feature name to weight, or array of shape (6,), optional
        Overrides of :data:`DEFAULT_WEIGHTS`.
    temperature : float, default 1.0
    physics : {"kinematic", "pymunk"}, default "kinematic"
        ``"pymunk"`` drives a rigid-body car in pymunk
        (:class:`~maxent_grid.continuous.pymunk_world.PymunkCar`, finite-difference
        Jacobians; slower; needs ``pip install pymunk``).

    Examples
    --------
    >>> from maxent_grid.continuous.lane import make_lane_problem
    >>> problem = make_lane_problem(horizon=10)
    >>> problem.x0, problem.lane_centres
    (array([ 0.,  0.,  0., 10.]), (-1.75, 1.75))
    """
    horizon = check_int(horizon, "horizon", min_value=1)
    n_bytes = 16 * horizon  # u_init, (horizon, 2) float64
    what = f"the initial controls of {horizon} steps"
    check_memory(n_bytes, "horizon", horizon, what)
    temperature = check_temperature(temperature)
    if not isinstance(physics, str):
        raise TypeError(
            f"physics must be 'kinematic' or 'pymunk', got {type(physics).__name__} ({physics!r})."
        )
    features = lane_features(speed=speed, lane_offset=lane_offset, road_half_width=road_half_width)
    lateral = float(check_scalar(start_lateral, "start_lateral"))
    w = np.array([DEFAULT_WEIGHTS[name] for name in FEATURE_NAMES])
    if weights is not None:
        if isinstance(weights, dict):
            for key, value in weights.items():
                if key not in FEATURE_NAMES:
                    raise ValueError(
                        f"weights names {key!r}, not a lane feature; the features are "
                        f"{list(FEATURE_NAMES)}."
                    )
                w[FEATURE_NAMES.index(key)] = float(check_scalar(value, f"weights[{key!r}]"))
        else:
            _refuse_booleans(weights, "weights", "a weight is a number")
            w = as_float_array(weights, "weights")
            if w.shape != (len(FEATURE_NAMES),):
                raise ValueError(
                    f"weights has shape {w.shape}, expected ({len(FEATURE_NAMES)},) "
                    f"(one per feature: {list(FEATURE_NAMES)})."
                )
    check_finite(w, "weights")
    if (w < 0).any():
        raise ValueError("lane weights must be >= 0.")
    if physics == "kinematic":
        dyn: Dynamics = KinematicCar(dt=dt)
    elif physics == "pymunk":
        from .pymunk_world import PymunkCar

        dyn = PymunkCar(dt=dt)
    else:
        raise ValueError(f"physics == {physics!r}, must be 'kinematic' or 'pymunk'.")
    x0 = np.array([0.0, lateral, 0.0, float(speed)])
    try:
        u_init = np.zeros((horizon, 2))
    except MemoryError:  # the check passed, but other programs hold the memory
        raise memory_error(n_bytes, "horizon", horizon, what) from None
    return LaneProblem(
        dynamics=dyn,
        cost=features.with_weights(w),
        x0=readonly(x0),
        u_init=readonly(u_init),
        horizon=horizon,
        temperature=float(temperature),
        lane_centres=(-float(lane_offset), float(lane_offset)),
        road_half_width=float(road_half_width),
        speed=float(speed),
    )


def spread_exponent(
    samples_x: Any,
    *,
    axis: int = 1,
    first: int = 2,
    last: int | None = None,
    origin: int | None = None,
) -> float:
    """Fit ``std_t ∝ (t - origin)^beta`` to the spread of one state variable; return ``beta``.

    Least squares of ``log std(x_t[axis])`` on ``log(t - origin)`` over ``t = first ..
    last``.  A random walk gives ``beta = 0.5`` (Figure 7.2.1: "expansion in time at
    approximately ``O(sqrt(T))``").  The clock starts where the spread starts: a variable
    that the noise reaches through a chain of integrators is still exact for a few steps
    (the lane's lateral position ``y`` is 0 in every sample at ``t = 0`` and ``t = 1``:
    steering turns the heading first), and fitting on ``log t`` from ``t = 0`` then reads
    that delay as a faster spread (0.59 on the default lane problem where the linearised
    marginals give 0.50 from ``t = 1``).

    Parameters
    ----------
    samples_x : array_like, shape (n_samples, horizon + 1, n_state)
        Finite, with ``n_samples >= 2`` (the spread is the sample standard deviation).
    axis : int, default 1
        The state variable (1 is the lateral position of the lane example).
    first, last : int
        Time range of the fit (``last`` defaults to the horizon).
    origin : int, optional
        Where the clock starts, ``0 <= origin < first``.  Default: the last time before
        ``first`` at which all samples agree in ``axis`` (zero spread; ``0`` if there is
        none), i.e. the last step before any noise has reached the variable.

    Raises
    ------
    ValueError
        For a bad shape, ``axis`` or time range, fewer than 2 samples, or a zero spread at
        some fitted time (``log std = -inf``: e.g. samples drawn at temperature 0), where
        no exponent exists.

    Examples
    --------
    >>> import numpy as np
    >>> from maxent_grid.continuous.lane import spread_exponent
    >>> walk = np.cumsum(np.random.default_rng(0).standard_normal((4000, 40)), axis=1)
    >>> x = np.concatenate([np.zeros((4000, 1, 1)), walk[..., None]], axis=1)
    >>> round(spread_exponent(x, axis=0), 1)
    0.5
    """
    x = as_real_array(samples_x, "samples_x")
    if x.ndim != 3:
        raise ValueError(f"samples_x has shape {x.shape}, expected (n_samples, horizon + 1, n).")
    check_finite(x, "samples_x")
    axis = check_int(axis, "axis", min_value=0)
    if axis >= x.shape[2]:
        raise ValueError(
            f"axis == {axis}, must be < n_state == {x.shape[2]} (samples_x has shape {x.shape})."
        )
    if x.shape[0] < 2:
        raise ValueError(
            f"samples_x holds {x.shape[0]} sample(s); the spread is a standard deviation "
            "across samples and needs n_samples >= 2."
        )
    first = check_int(first, "first", min_value=1)
    last = x.shape[1] - 1 if last is None else check_int(last, "last", min_value=1)
    if not first < last <= x.shape[1] - 1:
        raise ValueError(
            f"need 1 <= first < last <= horizon == {x.shape[1] - 1}, got first={first}, "
            f"last={last}."
        )
    if origin is None:
        before = np.flatnonzero(~(x[:, :first, axis].std(axis=0, ddof=1) > 0))
        origin = int(before[-1]) if before.size else 0
    else:
        origin = check_int(origin, "origin", min_value=0)
        if origin >= first:
            raise ValueError(f"origin == {origin}, must be < first == {first}.")
    times = np.arange(first, last + 1)
    std = x[:, times, axis].std(axis=0, ddof=1)
    flat = ~(std > 0)
    if flat.any():
        t = int(times[np.argmax(flat)])
        raise ValueError(
            f"samples_x has zero spread in state variable {axis} at t == {t} (all samples "
            "agree there), so log std is -inf and no exponent can be fitted; sample at a "
            "temperature > 0, or fit from a later time (first)."
        )
    if not np.isfinite(std).all():
        raise ValueError(
            f"the spread of samples_x in state variable {axis} overflows float64; rescale "
            "the samples."
        )
    slope, _ = np.polyfit(np.log(times - origin), np.log(std), 1)
    return float(slope)


def plot_lane_samples(
    problem: LaneProblem,
    samples_x: Any,
    *,
    ax: Any = None,
    color: str = "C0",
    alpha: float = 0.3,
    title: str | None = None,
):
    """Draw sampled trajectories on the road (Figure 7.2.1): boundaries in red.

    Parameters
    ----------
    problem : LaneProblem
    samples_x : array_like, shape (n_samples, horizon + 1, 4)
    ax : matplotlib Axes, optional
        Drawn into when given, else a new Figure is made (not through pyplot).

    Returns
    -------
    matplotlib.axes.Axes
    """
    if not isinstance(problem, LaneProblem):
        raise TypeError(
            f"problem must be a LaneProblem (make_lane_problem), got {type(problem).__name__}."
        )
    x = as_real_array(samples_x, "samples_x")
    if x.ndim != 3 or x.shape[-1] < 2:
        raise ValueError(f"samples_x has shape {x.shape}, expected (n_samples, horizon + 1, 4).")
    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(8, 3)).add_subplot()
    length = float(np.nanmax(x[..., 0])) if x.size else 1.0
    w = problem.road_half_width
    for y in (-w, w):
        ax.axhline(y, color="red", linewidth=2)
    ax.axhline(0.0, color="0.5", linestyle="--", linewidth=1)
    for y in problem.lane_centres:
        ax.axhline(y, color="0.8", linestyle=":", linewidth=1)
    for path in x:
        ax.plot(path[:, 0], path[:, 1], color=color, alpha=alpha, linewidth=0.8)
    ax.set_xlim(0.0, max(length, 1.0))
    ax.set_ylim(-2.0 * w, 2.0 * w)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("lateral position y (m)")
    if title:
        ax.set_title(title)
    return ax
