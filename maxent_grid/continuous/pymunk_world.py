"""A pymunk rigid-body car: the "real physics" option of the lane example.

:class:`PymunkCar` has the state and control layout of
:class:`~maxent_grid.continuous.lane.KinematicCar` (state ``(x, y, heading, speed)``,
control ``(acceleration, curvature)``) but integrates each step with the pymunk (Chipmunk2D)
rigid-body solver: a box-shaped body is pushed by a traction force along its heading, turned
towards the commanded curvature, and held on its path by a tyre-grip impulse that cancels
the sideways velocity up to the friction limit, smoothly saturating at
``friction * mass * g * h`` per substep (``-limit * tanh(mass * v_lat / limit)``, a smooth
tyre curve: no kink for the derivatives), so it skids when ``speed^2 * curvature`` exceeds
``friction * g``.  Jacobians are central finite differences of the (deterministic) step.

Determinism: every call builds a *fresh* :class:`pymunk.Space` per state with fixed solver
settings (``iterations``, substeps), so a step depends only on its inputs.  Between steps
only the kinematic state is carried: the residual sideways slip velocity of a step is not
(the state is the kinematic one, so lane costs apply unchanged).

pymunk is imported lazily, only when a :class:`PymunkCar` is built; ``import
maxent_grid.continuous`` does not import it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ._checks import check_int, check_positive
from .dynamics import Dynamics

__all__ = ["PymunkCar", "require_pymunk"]

MSG_NO_PYMUNK = (
    "{what} needs pymunk, the 2-D physics engine: pip install pymunk "
    "(or pip install 'maxent_grid[physics]')."
)
#: Gravitational acceleration used by the tyre-grip limit, m/s^2.
GRAVITY = 9.81


def require_pymunk(what: str) -> Any:
    """Import and return :mod:`pymunk`, or raise an ImportError saying how to install it."""
    try:
        import pymunk
    except ImportError as error:
        raise ImportError(MSG_NO_PYMUNK.format(what=what)) from error
    return pymunk


class PymunkCar(Dynamics):
    """A rigid-body car simulated with pymunk; the layout of :class:`KinematicCar`.

    Parameters
    ----------
    dt : float, default 0.2
        Time step in seconds.
    substeps : int, default 4
        pymunk steps per time step.
    mass : float, default 1500.0
        kg.
    length, width : float, default 4.5, 1.8
        Body size in metres (the moment of inertia is that of the box).
    friction : float, default 0.9
        Tyre-road friction coefficient of the grip limit.
    iterations : int, default 10
        pymunk solver iterations (fixed, for determinism).

    Examples
    --------
    >>> from maxent_grid.continuous.pymunk_world import PymunkCar
    >>> car = PymunkCar(dt=0.2)
    >>> car.step([0.0, 0.0, 0.0, 10.0], [1.0, 0.0], 0).round(3)
    array([ 2.015,  0.   ,  0.   , 10.2  ])
    """

    n_state = 4
    n_control = 2

    def __init__(
        self,
        dt: float = 0.2,
        *,
        substeps: int = 4,
        mass: float = 1500.0,
        length: float = 4.5,
        width: float = 1.8,
        friction: float = 0.9,
        iterations: int = 10,
    ) -> None:
        self._pymunk = require_pymunk("PymunkCar")
        self.dt = check_positive(dt, "dt")
        self.substeps = check_int(substeps, "substeps", min_value=1)
        self.mass = check_positive(mass, "mass")
        self.length = check_positive(length, "length")
        self.width = check_positive(width, "width")
        self.friction = check_positive(friction, "friction")
        self.iterations = check_int(iterations, "iterations", min_value=1)

    def _step_one(self, state: np.ndarray, control: np.ndarray) -> np.ndarray:
        pymunk = self._pymunk
        px, py, psi, v = (float(s) for s in state)
        accel, kappa = (float(c) for c in control)
        space = pymunk.Space()
        space.iterations = self.iterations
        space.gravity = (0.0, 0.0)
        moment = pymunk.moment_for_box(self.mass, (self.length, self.width))
        body = pymunk.Body(self.mass, moment)
        body.position = (px, py)
        body.angle = psi
        body.velocity = (v * np.cos(psi), v * np.sin(psi))
        shape = pymunk.Poly.create_box(body, (self.length, self.width))
        space.add(body, shape)
        h = self.dt / self.substeps
        grip = self.friction * self.mass * GRAVITY * h
        for _ in range(self.substeps):
            c, s = np.cos(body.angle), np.sin(body.angle)
            vx, vy = body.velocity
            v_long = vx * c + vy * s
            v_lat = -vx * s + vy * c
            # A smooth saturating tyre: full grip for small slip, at most `grip`.
            impulse = float(-grip * np.tanh(self.mass * v_lat / grip))
            body.apply_impulse_at_world_point((-s * impulse, c * impulse), body.position)
            body.apply_force_at_world_point(
                (self.mass * accel * c, self.mass * accel * s), body.position
            )
            body.angular_velocity = v_long * kappa
            space.step(h)
        c, s = np.cos(body.angle), np.sin(body.angle)
        vx, vy = body.velocity
        x, y = body.position
        return np.array([x, y, body.angle, vx * c + vy * s])

    def step(self, x: Any, u: Any, t: Any) -> np.ndarray:
        x, u = self._step_inputs(x, u)
        lead = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        xs = np.broadcast_to(x, lead + (4,)).reshape(-1, 4)
        us = np.broadcast_to(u, lead + (2,)).reshape(-1, 2)
        out = np.array([self._step_one(a, b) for a, b in zip(xs, us, strict=True)])
        return out.reshape(lead + (4,))

    def __repr__(self) -> str:
        return f"PymunkCar(dt={self.dt}, substeps={self.substeps}, friction={self.friction})"
