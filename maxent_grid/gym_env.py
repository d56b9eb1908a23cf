"""A Gymnasium environment for any :class:`~maxent_grid.GridWorld` (needs Gymnasium).

This module imports Gymnasium and registers :class:`GridWorldEnv` as
``maxent_grid/GridWorld-v0`` when it is imported; ``import maxent_grid`` does not import it.
Build an environment with :meth:`GridWorld.to_gymnasium`, :func:`maxent_grid.interop.to_gymnasium`,
``GridWorldEnv(grid)`` or ``gymnasium.make("maxent_grid/GridWorld-v0", grid=grid)``.

The environment is a sampler of the grid's :class:`~maxent_grid.TabularMDP`, so
:func:`maxent_grid.from_gymnasium` of it gives back that MDP: the same states, actions,
initial distribution, terminal mask, costs and transitions (goals are self-loops on both
sides).  The conventions:

* observations are the grid's states (non-wall cells in row-major order, ``Discrete(S)``),
  actions the grid's actions (clockwise from "up": up, right, down, left with
  4-connectivity; ``Discrete(A)``); note that FrozenLake orders its actions left, down,
  right, up;
* ``reset`` draws the start state from the MDP's initial distribution with the seeded
  ``np_random``; ``step`` draws the successor from the MDP (slip included);
* the reward is ``-cost[s, a]`` of the state and action taken, ``terminated`` is True on
  entering a goal (terminal) state, ``truncated`` is True once ``max_episode_steps`` steps
  have been taken;
* ``P[s][a]`` is the FrozenLake-style table of ``(prob, next_state, reward, terminated)``
  (goal states: ``[(1.0, s, 0.0, True)]``), built on first access;
* ``render()`` returns the map as text with the agent drawn as ``@`` (``"ansi"``) or a small
  ``uint8`` image of shape ``(rows * k, cols * k, 3)`` drawn with numpy only
  (``"rgb_array"``, ``k`` pixels per cell, from 16 down to 1 for large maps).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec

from ._validation import check_cost, check_horizon, readonly
from .grid import DEFAULT_PALETTE, WALL, GridWorld
from .interop import GYMNASIUM_ENV_ID
from .maps import DEFAULT_MAP, load_map

__all__ = ["GridWorldEnv", "register"]

#: Entry point of :class:`GridWorldEnv` for ``gymnasium.register``.
ENTRY_POINT = f"{__name__}:GridWorldEnv"
#: Colour of the agent in ``rgb_array`` frames.
AGENT_COLOUR = (255, 140, 0)
#: Largest and smallest cell size of ``rgb_array`` frames, in pixels.
MAX_CELL_PIXELS, MAX_FRAME_PIXELS = 16, 512
AGENT_CHAR = "@"


def _terrain_colour(char: str) -> tuple[int, int, int]:
    """The palette colour of a map character; a fixed made-up colour for unknown letters."""
    for colour, known in DEFAULT_PALETTE.items():
        if known == char:
            return colour
    code = ord(char)
    return (40 + (67 * code) % 180, 40 + (131 * code) % 180, 40 + (29 * code) % 180)


class GridWorldEnv(gym.Env):
    """A grid world as a Gymnasium environment (see the module docstring for the rules).

    Parameters
    ----------
    grid : GridWorld, or str or Path, optional
        The grid, or a map for :func:`maxent_grid.load_map`; defaults to the built-in
        default map.
    cost : array_like, shape (n_states,) or (n_states, n_actions), optional
        Finite cost of each action, the negated reward.  Defaults to
        ``grid.cost({"step_length": 1.0})`` (1 per orthogonal move, ``sqrt(2)`` per diagonal).
    max_episode_steps : int, optional
        Truncate episodes after this many steps; ``None`` (default) never truncates.
    render_mode : {None, "ansi", "rgb_array"}, optional

    Attributes
    ----------
    grid : GridWorld
    mdp : TabularMDP
        ``grid.mdp``, which ``step`` samples.
    cost : ndarray, shape (n_states, n_actions)
        Read-only; the reward of ``step`` is ``-cost[s, a]``.
    initial_state_distrib : ndarray, shape (n_states,)
        The toy-text name of ``mdp.initial``.
    max_episode_steps : int or None
    s : int or None
        The current state (``None`` before the first reset).
    lastaction : int or None

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.gym_env import GridWorldEnv
    >>> env = GridWorldEnv(mg.GridWorld.from_text("S.#\\n..G"), render_mode="ansi")
    >>> env.observation_space, env.action_space
    (Discrete(5), Discrete(4))
    >>> _ = env.reset(seed=1)
    >>> print(env.render(), end="")
    <BLANKLINE>
    @.#
    ..G
    >>> env.P[0][2]  # down from the start
    [(1.0, 2, -1.0, False)]
    >>> env.render_mode = "rgb_array"
    >>> env.render().shape
    (32, 48, 3)
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        grid: Any = None,
        cost: Any = None,
        *,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if grid is None:
            grid = load_map(DEFAULT_MAP)
        elif isinstance(grid, str | Path):
            grid = load_map(grid)
        elif not isinstance(grid, GridWorld):
            raise TypeError(
                f"grid must be a GridWorld or a map name or path, got {type(grid).__name__}."
            )
        mdp = grid.mdp
        if cost is None:
            cost = grid.cost({"step_length": 1.0})
        costs = np.array(check_cost(cost, mdp.n_states, mdp.n_actions), dtype=np.float64)
        if not np.isfinite(costs).all():
            index = tuple(int(i) for i in np.argwhere(~np.isfinite(costs))[0])
            raise ValueError(
                f"cost contains inf (first at index {index}); an environment needs finite "
                "rewards (forbid an action with a large finite cost instead)."
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode == {render_mode!r}, must be None or one of "
                f"{self.metadata['render_modes']}."
            )
        self.grid = grid
        self.mdp = mdp
        self.cost = readonly(costs)
        self.initial_state_distrib = mdp.initial
        self.max_episode_steps = check_horizon(
            max_episode_steps, allow_none=True, name="max_episode_steps"
        )
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(mdp.n_states)
        self.action_space = spaces.Discrete(mdp.n_actions)
        self.s: int | None = None
        self.lastaction: int | None = None
        self._elapsed_steps = 0
        self._table: dict[int, dict[int, list[tuple[float, int, float, bool]]]] | None = None
        self._background: np.ndarray | None = None
        # gymnasium.make replaces this spec; built directly, the environment can still be
        # rebuilt from it (env.spec.make(render_mode=...), as check_env does).
        self.spec = EnvSpec(
            id=GYMNASIUM_ENV_ID,
            entry_point=ENTRY_POINT,
            kwargs={"grid": grid, "cost": self.cost, "max_episode_steps": self.max_episode_steps},
        )

    # ----------------------------------------------------------------- model table
    @property
    def P(self) -> dict[int, dict[int, list[tuple[float, int, float, bool]]]]:
        """The toy-text table ``P[s][a] = [(prob, next_state, reward, terminated), ...]``."""
        if self._table is None:
            mdp, terminal = self.mdp, self.mdp.terminal
            table: dict[int, dict[int, list[tuple[float, int, float, bool]]]] = {}
            for s in range(mdp.n_states):
                if terminal[s]:
                    table[s] = {a: [(1.0, s, 0.0, True)] for a in range(mdp.n_actions)}
                    continue
                table[s] = {
                    a: [
                        (float(p), int(t), float(-self.cost[s, a]), bool(terminal[t]))
                        for t, p in zip(
                            mdp.successors[s, a].tolist(),
                            mdp.probabilities[s, a].tolist(),
                            strict=True,
                        )
                        if p > 0
                    ]
                    for a in range(mdp.n_actions)
                }
            self._table = table
        return self._table

    # ---------------------------------------------------------------- environment API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[int, dict[str, Any]]:
        """Start an episode; ``options={"state": s}`` starts in the non-terminal state ``s``."""
        super().reset(seed=seed)
        options = {} if options is None else dict(options)
        unknown = sorted(set(options) - {"state"})
        if unknown:
            raise ValueError(f"options has unknown key(s) {unknown}; the only option is 'state'.")
        if "state" in options:
            state = options["state"]
            if not self.observation_space.contains(state):
                raise ValueError(
                    f"options['state'] == {state!r} is not in {self.observation_space}."
                )
            if self.mdp.terminal[int(state)]:
                raise ValueError(f"options['state'] == {int(state)} is a terminal (goal) state.")
            self.s = int(state)
        else:
            cdf = np.cumsum(self.mdp.initial)
            u = self.np_random.random() * cdf[-1]
            self.s = int(min(np.searchsorted(cdf, u, side="right"), cdf.size - 1))
        self.lastaction = None
        self._elapsed_steps = 0
        return self.s, {"prob": float(self.mdp.initial[self.s])}

    def step(self, action: Any) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """Take ``action``: ``(next_state, reward, terminated, truncated, {"prob": P(s'|s,a)})``."""
        if self.s is None:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset().")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}.")
        s, a = self.s, int(action)
        if self.mdp.terminal[s]:
            # Stepping on after the episode ended: the goal is absorbing (like FrozenLake).
            next_state, reward, probability = s, 0.0, 1.0
        else:
            probs = self.mdp.probabilities[s, a]
            cdf = np.cumsum(probs)
            u = self.np_random.random() * cdf[-1]
            k = int(min(np.searchsorted(cdf, u, side="right"), cdf.size - 1))
            next_state = int(self.mdp.successors[s, a, k])
            reward = float(-self.cost[s, a])
            probability = float(probs[self.mdp.successors[s, a] == next_state].sum())
        self.s, self.lastaction = next_state, a
        self._elapsed_steps += 1
        terminated = bool(self.mdp.terminal[next_state])
        truncated = bool(
            self.max_episode_steps is not None and self._elapsed_steps >= self.max_episode_steps
        )
        return next_state, reward, terminated, truncated, {"prob": probability}

    def render(self) -> str | np.ndarray | None:
        """The current frame: text (``"ansi"``) or an ``uint8`` image (``"rgb_array"``)."""
        if self.render_mode is None:
            gym.logger.warn(
                "You are calling render method without specifying any render mode. Build the "
                'environment with render_mode="ansi" or render_mode="rgb_array".'
            )
            return None
        if self.s is None:
            raise gym.error.ResetNeeded("Cannot call env.render() before calling env.reset().")
        if self.render_mode == "ansi":
            return self._render_text()
        return self._render_rgb()

    # -------------------------------------------------------------------- rendering
    def _render_text(self) -> str:
        cells = self.grid.cells.tolist()
        row, col = (int(i) for i in self.grid.state_cells[self.s])
        cells[row][col] = AGENT_CHAR
        header = (
            f"  ({self.grid.action_names[self.lastaction]})" if self.lastaction is not None else ""
        )
        return header + "\n" + "\n".join("".join(line) for line in cells) + "\n"

    @property
    def cell_pixels(self) -> int:
        """Side of one cell in ``rgb_array`` frames, in pixels."""
        n_rows, n_cols = self.grid.shape
        return max(1, min(MAX_CELL_PIXELS, MAX_FRAME_PIXELS // max(n_rows, n_cols)))

    def _render_rgb(self) -> np.ndarray:
        k = self.cell_pixels
        if self._background is None:
            chars = self.grid.cells
            colours = np.zeros(chars.shape + (3,), dtype=np.uint8)
            for char in np.unique(chars).tolist():
                colours[chars == char] = _terrain_colour(char)
            image = np.repeat(np.repeat(colours, k, axis=0), k, axis=1)
            if k >= 4:  # darken the top and left edge of every non-wall cell: a grid
                edge = np.zeros((k, k), dtype=bool)
                edge[0, :] = edge[:, 0] = True
                floor = np.repeat(np.repeat(chars != WALL, k, axis=0), k, axis=1)
                lines = np.tile(edge, chars.shape) & floor
                image[lines] = (image[lines] * 0.75).astype(np.uint8)
            self._background = readonly(image)
        frame = self._background.copy()
        row, col = (int(i) for i in self.grid.state_cells[self.s])
        yy, xx = np.mgrid[0:k, 0:k]
        centre = (k - 1) / 2
        disc = (yy - centre) ** 2 + (xx - centre) ** 2 <= (0.35 * k) ** 2 + 0.5
        block = frame[row * k : (row + 1) * k, col * k : (col + 1) * k]
        block[disc] = AGENT_COLOUR
        return frame

    def __repr__(self) -> str:
        return f"<GridWorldEnv grid={self.grid.name or self.grid.shape!r}>"


def register() -> str:
    """Register :class:`GridWorldEnv` as ``maxent_grid/GridWorld-v0`` (idempotent); give its id."""
    if GYMNASIUM_ENV_ID not in gym.envs.registry:
        gym.register(id=GYMNASIUM_ENV_ID, entry_point=ENTRY_POINT)
    return GYMNASIUM_ENV_ID


register()
