"""Grid worlds: maps from text and images, terrain features, and their tabular MDPs.

Legend of text maps
-------------------
====================  ======================================================================
``#``                 wall (not a state; moves into it stay put)
``.``                 free floor (terrain class ``free``)
``S``                 a start cell (free floor); the initial distribution is uniform over them
``G``                 a goal cell: a terminal (absorbing) state; every action stays there
a letter (``a-z``,    a terrain class, e.g. ``w`` water or ``g`` grass; name it with
``A-Z`` but S, G)     ``terrain_names={"w": "water"}``
====================  ======================================================================

If a map has no ``S``, the initial distribution is uniform over all non-goal cells.  A map
may have no ``G`` (then no state is terminal: finite-horizon and discounted problems need
none), and a goal that no start can reach is not an error either (a first-exit problem on
such a map gives ``V = +inf`` where no exit is sure, see
:func:`~maxent_grid.first_exit_support`).

States and cells
----------------
States are the non-wall cells numbered in row-major order (row 0 is the top row).
:meth:`GridWorld.state_of` and :meth:`GridWorld.cell_of` convert, and
:meth:`GridWorld.to_grid` scatters a per-state array back onto the map (walls become NaN).

Actions and the slip model
--------------------------
Actions are moves listed clockwise from "up": with ``connectivity=4`` they are up, right,
down, left; with ``connectivity=8`` up, up-right, right, down-right, down, down-left, left,
up-left.  A move off the grid or into a wall leaves the agent where it is; with
``connectivity=8`` a diagonal move is also blocked when it would cut a wall corner (either
orthogonal neighbour is a wall), unless ``cut_corners=True``.  With ``slip = p`` the intended
move happens with probability ``1 - p`` and each of the two neighbouring directions in the
clockwise order (90 degrees off with 4-connectivity, 45 degrees with 8) with probability
``p / 2``; each of these moves is blocked by walls by the same rule.  ``connectivity=4,
slip=2/3`` is FrozenLake's "slippery" model.  A goal's rows are self-loops (a terminal
state takes no action: the mass that reaches it stays, as in Gymnasium's toy-text tables).

Features
--------
``features`` has shape ``(n_states, n_actions, n_features)``: a one-hot indicator of the
terrain class of the cell the action is taken in, then ``step_length``, the length of the
intended move (1, or ``sqrt(2)`` for a diagonal).  A linear cost is ``features @ weights``.
"""

from __future__ import annotations

import numbers
import string
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._validation import (
    FrozenArrays,
    _refuse_booleans,
    as_float_array,
    beyond_float64,
    check_flag,
    check_memory,
    check_name,
    check_rng,
    check_scalar,
    linear_cost,
    memory_error,
    readonly,
    scalar_of,
)
from .mdp import TabularMDP

__all__ = ["GridWorld", "make_random_map", "ACTIONS_4", "ACTIONS_8", "DEFAULT_PALETTE"]

#: Moves of a 4-connected grid as ``(d_row, d_col)``: up, right, down, left.
ACTIONS_4: tuple[tuple[int, int], ...] = ((-1, 0), (0, 1), (1, 0), (0, -1))
#: Moves of an 8-connected grid, clockwise from up.
ACTIONS_8: tuple[tuple[int, int], ...] = (
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
)
ACTION_NAMES_4 = ("up", "right", "down", "left")
ACTION_NAMES_8 = ("up", "up-right", "right", "down-right", "down", "down-left", "left", "up-left")

WALL, FREE, START, GOAL = "#", ".", "S", "G"
TERRAIN_LETTERS = frozenset(string.ascii_letters) - {START, GOAL}
#: Every character a map may hold.
_LEGEND = TERRAIN_LETTERS | {WALL, FREE, START, GOAL}

#: Colours of image maps, ``(r, g, b) -> map character``.
DEFAULT_PALETTE: dict[tuple[int, int, int], str] = {
    (0, 0, 0): WALL,
    (255, 255, 255): FREE,
    (0, 200, 0): START,
    (220, 0, 0): GOAL,
    (40, 90, 200): "w",  # water
    (120, 180, 80): "g",  # grass
    (30, 110, 50): "f",  # forest
    (150, 150, 150): "r",  # road
    (200, 170, 110): "s",  # sand
    (120, 90, 60): "m",  # mud
    (240, 240, 250): "i",  # ice
}
#: Terrain names used when a map does not name its letters.
DEFAULT_TERRAIN_NAMES: dict[str, str] = {
    FREE: "free",
    "w": "water",
    "g": "grass",
    "f": "forest",
    "r": "road",
    "s": "sand",
    "m": "mud",
    "i": "ice",
}

MSG_UNKNOWN_CHARACTER = "unknown map character {char!r} at row {row}, column {col}"


def _parse_text(text: str) -> np.ndarray:
    if not isinstance(text, str):
        raise TypeError(f"text must be a str, got {type(text).__name__}.")
    lines = [line.rstrip() for line in textwrap.dedent(text).splitlines()]
    while lines and not lines[0].strip():
        lines.pop(0)
    while lines and not lines[-1].strip():
        lines.pop()
    if not lines:
        raise ValueError("text is empty; a map needs at least one row.")
    width = len(lines[0])
    for i, line in enumerate(lines):
        if len(line) != width:
            hint = ""
            if any(row[:1].isspace() for row in lines):
                hint = (
                    "; some rows are indented and others not: indent every row alike (a "
                    "first row on the line of the opening quotes has no indent, so start "
                    "the map on a new line)"
                )
            raise ValueError(
                f"map row {i} has length {len(line)}, expected {width} (all rows must be "
                f"equally long{hint})."
            )
    cells = np.array([list(line) for line in lines], dtype="<U1")
    for (row, col), char in np.ndenumerate(cells):
        if char not in _LEGEND:
            raise ValueError(
                MSG_UNKNOWN_CHARACTER.format(char=str(char), row=row, col=col)
                + "; the legend is '#' wall, '.' free, 'S' start, 'G' goal, letters terrain."
            )
    return cells


def _weight(value: Any, key: str) -> float:
    """One weight of a ``{name: weight}`` mapping as a finite float: a number, or anything
    that holds exactly one (a 0-d array); booleans and strings are refused by name."""
    if isinstance(value, bool | np.bool_ | str | bytes):
        raise TypeError(
            f"weights[{key!r}] must be a real number, got {type(value).__name__} ({value!r})."
        )
    array = as_float_array(value, f"weights[{key!r}]")
    if array.ndim != 0:
        raise TypeError(f"weights[{key!r}] must be a single number, got shape {array.shape}.")
    return float(check_scalar(float(array), f"weights[{key!r}]"))


@dataclass(frozen=True, eq=False)
class GridWorld(FrozenArrays):
    """A grid map with its tabular MDP and features.

    Build one with :meth:`from_text`, :meth:`from_image`, :func:`make_random_map` or
    :func:`maxent_grid.load_map`; see the module docstring for the legend, the state
    numbering, the action order and the slip model.

    Attributes
    ----------
    cells : ndarray of str, shape (n_rows, n_cols)
        The map characters.
    mdp : TabularMDP
        States are the non-wall cells in row-major order; goals are terminal.
    features : ndarray, shape (n_states, n_actions, n_features)
        One-hot terrain of the cell, then ``step_length``.
    feature_names : tuple of str
        ``"terrain:<name>"`` for each terrain class, then ``"step_length"``.
    terrain : ndarray of int, shape (n_states,)
        Terrain class index of each state (into ``terrain_names``).
    terrain_names : tuple of str
    terrain_chars : tuple of str
        The map character of each terrain class.
    connectivity : int
        4 or 8.
    slip : float
    actions : tuple of (int, int)
        ``(d_row, d_col)`` of each action.
    action_names : tuple of str
    state_index : ndarray of int, shape (n_rows, n_cols)
        State of each cell, ``-1`` at walls.
    state_cells : ndarray of int, shape (n_states, 2)
        ``(row, col)`` of each state.
    name : str or None

    Notes
    -----
    A grid world is immutable: its arrays are read-only, in pickles and deep copies too.
    """

    cells: np.ndarray
    mdp: TabularMDP
    features: np.ndarray
    feature_names: tuple[str, ...]
    terrain: np.ndarray
    terrain_names: tuple[str, ...]
    terrain_chars: tuple[str, ...]
    connectivity: int
    slip: float
    actions: tuple[tuple[int, int], ...]
    action_names: tuple[str, ...]
    state_index: np.ndarray
    state_cells: np.ndarray
    cut_corners: bool = False
    name: str | None = None

    # ------------------------------------------------------------ constructors
    @classmethod
    def from_text(
        cls,
        text: str,
        *,
        connectivity: int = 4,
        slip: float = 0.0,
        cut_corners: bool = False,
        terrain_names: Mapping[str, str] | None = None,
        name: str | None = None,
    ) -> GridWorld:
        """Build a grid world from a text map (legend in the module docstring).

        Parameters
        ----------
        text : str
            Rows of equal length; surrounding blank lines and common indentation are ignored.
        connectivity : {4, 8}, default 4
        slip : float in [0, 1), default 0.0
            Probability that a move veers to one of its two neighbouring directions.
        cut_corners : bool, default False
            Allow diagonal moves past wall corners.
        terrain_names : mapping of str to str, optional
            Names of terrain letters, e.g. ``{"w": "water"}``; ``"."`` is ``"free"``.
        name : str, optional

        Examples
        --------
        >>> import maxent_grid as mg
        >>> grid = mg.GridWorld.from_text('''
        ...     S.#
        ...     .wG
        ... ''', terrain_names={"w": "water"})
        >>> grid.shape, grid.mdp.n_states
        ((2, 3), 5)
        >>> grid.feature_names
        ('terrain:free', 'terrain:water', 'step_length')
        >>> grid.state_of(1, 2), grid.cell_of(4)
        (4, (1, 2))
        """
        return cls.from_cells(
            _parse_text(text),
            connectivity=connectivity,
            slip=slip,
            cut_corners=cut_corners,
            terrain_names=terrain_names,
            name=name,
        )

    @classmethod
    def from_image(
        cls,
        path: str | Path,
        palette: Mapping[tuple[int, int, int], str] | None = None,
        *,
        connectivity: int = 4,
        slip: float = 0.0,
        cut_corners: bool = False,
        terrain_names: Mapping[str, str] | None = None,
        name: str | None = None,
    ) -> GridWorld:
        """Build a grid world from a PNG (or any image Pillow reads), one pixel per cell.

        Parameters
        ----------
        path : str or Path
        palette : mapping of (r, g, b) to a map character, optional
            Defaults to :data:`DEFAULT_PALETTE` (black wall, white free, green start, red
            goal, and terrain colours).  Every pixel's colour must be in the palette.
            Alpha is ignored (a fully transparent black pixel is a wall).  A 16-bit image
            (greyscale, or 16 bits per channel RGB / RGBA) is read as 8-bit: its values
            must be multiples of 257 (``v = 257 g`` is the 16-bit form of the 8-bit value
            ``g``), so no pixel is rounded into a palette colour it does not have; 16-bit
            greyscale with alpha is refused.  An animated image is read from its first
            frame.
        connectivity, slip, cut_corners, terrain_names, name
            As in :meth:`from_text`.

        Raises
        ------
        TypeError
            If ``path`` is not a str or path-like, or ``palette`` is not a mapping.
        ValueError
            If ``path`` is not a readable image, a palette entry is not an ``(r, g, b)``
            triple of integers in 0..255 mapped to one map character, a pixel's colour is
            not in the palette (the message names the first such pixel in reading order
            and every colour missing from the palette), or a 16-bit value is not a multiple
            of 257.
        """
        try:
            from PIL import Image
        except ImportError as error:  # pragma: no cover - pillow ships with matplotlib
            raise ImportError("GridWorld.from_image needs Pillow: pip install pillow") from error
        from ._io import check_input_path

        # a str or path-like with no null byte, whose name the file system can look up
        path, kind = check_input_path(path)
        if kind != "file":
            raise ValueError(f"path {str(path)!r} is not a file.")
        table = _check_palette(palette)
        wide = None
        try:
            with Image.open(path) as image:
                mode = image.mode
                if not mode.startswith("I"):
                    wide = _wide_rawmode(image)
                if mode.startswith("I"):
                    grey = np.asarray(image, dtype=np.int64)
                else:
                    rgb = np.asarray(image.convert("RGB"), dtype=np.int64)
        except (OSError, ValueError) as error:
            raise ValueError(f"path {str(path)!r} is not a readable image: {error}") from None
        if mode == "F":
            raise ValueError(
                f"path {str(path)!r} is a floating-point image; save the map as an 8-bit PNG."
            )
        if mode.startswith("I"):
            rgb = _rgb_from_wide_grey(grey, str(path))
        elif wide is not None:
            _check_wide_colour(path, rgb, wide)
        cells = _cells_from_rgb(rgb, table)
        return cls.from_cells(
            cells,
            connectivity=connectivity,
            slip=slip,
            cut_corners=cut_corners,
            terrain_names=terrain_names,
            name=name or path.stem,
        )

    @classmethod
    def from_cells(
        cls,
        cells: Any,
        *,
        connectivity: int = 4,
        slip: float = 0.0,
        cut_corners: bool = False,
        terrain_names: Mapping[str, str] | None = None,
        name: str | None = None,
    ) -> GridWorld:
        """Build a grid world from a 2-D array of map characters (see :meth:`from_text`).

        Every cell holds exactly one character of the legend; a longer string is an error,
        not truncated.
        """
        cells = np.asarray(cells)
        if cells.ndim != 2 or cells.size == 0:
            raise ValueError(f"cells has shape {cells.shape}, expected a non-empty 2-D array.")
        cells = cells.astype(str)
        connectivity = scalar_of(connectivity)  # a 0-d integer array is its integer
        if not (
            isinstance(connectivity, numbers.Integral)
            and not isinstance(connectivity, bool)
            and connectivity in (4, 8)
        ):
            raise ValueError(f"connectivity == {connectivity!r}, must be 4 or 8 (an integer).")
        connectivity = int(connectivity)
        cut_corners = check_flag(cut_corners, "cut_corners")  # True/False, or 0/1
        name = check_name(name, "name")
        slip = float(check_scalar(slip, "slip", min_value=0.0, max_value=1.0, include_max=False))
        unknown = ~np.isin(cells, list(_LEGEND))
        if unknown.any():
            row, col = (int(i) for i in np.argwhere(unknown)[0])
            raise ValueError(
                MSG_UNKNOWN_CHARACTER.format(char=str(cells[row, col]), row=row, col=col) + "."
            )
        names = dict(DEFAULT_TERRAIN_NAMES)
        if terrain_names is not None:
            if not isinstance(terrain_names, Mapping):
                raise TypeError(
                    "terrain_names must be a mapping of terrain characters to names, got "
                    f"{type(terrain_names).__name__}."
                )
            for char, label in terrain_names.items():
                if char != FREE and char not in TERRAIN_LETTERS:
                    raise ValueError(
                        f"terrain_names key {char!r} is not a terrain character ('.' or a letter "
                        "other than S and G)."
                    )
                if not isinstance(label, str) or not label:
                    raise TypeError(
                        f"terrain_names[{char!r}] must be a non-empty string, got {label!r}."
                    )
                names[char] = label

        free = cells != WALL
        if not free.any():
            raise ValueError("the map has no free cell; every cell is a wall.")
        n_rows, n_cols = cells.shape
        state_index = np.full(cells.shape, -1, dtype=np.int64)
        state_cells = np.argwhere(free)
        n_states = state_cells.shape[0]
        state_index[free] = np.arange(n_states)
        rows, cols = state_cells[:, 0], state_cells[:, 1]

        moves = ACTIONS_4 if connectivity == 4 else ACTIONS_8
        n_actions = len(moves)
        padded = np.zeros((n_rows + 2, n_cols + 2), dtype=bool)
        padded[1:-1, 1:-1] = free

        def is_free(r: np.ndarray, c: np.ndarray) -> np.ndarray:
            return padded[r + 1, c + 1]

        dest = np.empty((n_states, n_actions), dtype=np.int64)
        for a, (dr, dc) in enumerate(moves):
            ok = is_free(rows + dr, cols + dc)
            if dr and dc and not cut_corners:
                ok &= is_free(rows + dr, cols) & is_free(rows, cols + dc)
            target = state_index[
                np.clip(rows + dr, 0, n_rows - 1), np.clip(cols + dc, 0, n_cols - 1)
            ]
            dest[:, a] = np.where(ok, target, np.arange(n_states))
        chars = cells[free]
        goal = chars == GOAL
        # A goal is absorbing: every action stays (a terminal state takes no action, so
        # nothing reads these rows; as self-loops they match Gymnasium's toy-text tables).
        dest[goal] = np.flatnonzero(goal)[:, None]

        if slip == 0.0:
            successors = dest[:, :, None]
            probabilities = np.ones((n_states, n_actions, 1))
        else:
            left = np.roll(dest, 1, axis=1)  # action a - 1
            right = np.roll(dest, -1, axis=1)  # action a + 1
            successors = np.stack([dest, left, right], axis=2)
            probabilities = np.broadcast_to(
                np.array([1.0 - slip, slip / 2, slip / 2]), successors.shape
            )

        start = chars == START
        if start.any():
            initial = start / start.sum()
        elif (~goal).any():
            initial = (~goal) / (~goal).sum()
        else:
            raise ValueError("the map has only goal cells; it needs a start or a free cell.")
        mdp = TabularMDP(successors, probabilities, initial, goal)

        terrain_char_of_state = np.where(np.isin(chars, [START, GOAL]), FREE, chars)
        terrain_chars = tuple(
            sorted(set(terrain_char_of_state.tolist()), key=lambda c: (c != FREE, c))
        )
        lookup = {c: i for i, c in enumerate(terrain_chars)}
        terrain = np.array([lookup[c] for c in terrain_char_of_state], dtype=np.int64)
        terrain_label = tuple(names.get(c, c) for c in terrain_chars)
        for i, label in enumerate(terrain_label):
            if label in terrain_label[:i]:
                first = terrain_chars[terrain_label.index(label)]
                raise ValueError(
                    f"terrain_names: the terrain characters {first!r} and {terrain_chars[i]!r} "
                    f"of the map are both named {label!r}; each terrain class needs its own "
                    "name (its feature is 'terrain:<name>')."
                )
        n_terrain = len(terrain_chars)
        lengths = np.array([np.hypot(dr, dc) for dr, dc in moves])
        features = np.zeros((n_states, n_actions, n_terrain + 1))
        features[np.arange(n_states), :, terrain] = 1.0
        features[:, :, -1] = lengths[None, :]
        return cls(
            cells=readonly(cells.copy()),
            mdp=mdp,
            features=readonly(features),
            feature_names=tuple(f"terrain:{label}" for label in terrain_label) + ("step_length",),
            terrain=readonly(terrain),
            terrain_names=terrain_label,
            terrain_chars=terrain_chars,
            connectivity=connectivity,
            slip=slip,
            actions=moves,
            action_names=ACTION_NAMES_4 if connectivity == 4 else ACTION_NAMES_8,
            state_index=readonly(state_index),
            state_cells=readonly(state_cells.astype(np.int64)),
            cut_corners=bool(cut_corners),
            name=name,
        )

    # ------------------------------------------------------------------ sizes
    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)`` of the map."""
        return (int(self.cells.shape[0]), int(self.cells.shape[1]))

    @property
    def n_states(self) -> int:
        return self.mdp.n_states

    @property
    def n_actions(self) -> int:
        return self.mdp.n_actions

    @property
    def walls(self) -> np.ndarray:
        """Boolean mask of wall cells, shape ``(n_rows, n_cols)``."""
        return self.cells == WALL

    @property
    def start_states(self) -> np.ndarray:
        """States marked ``S`` (may be empty)."""
        return np.flatnonzero(self.cells[self.cells != WALL] == START)

    @property
    def goal_states(self) -> np.ndarray:
        """States marked ``G`` (the terminal states)."""
        return np.flatnonzero(self.mdp.terminal)

    @property
    def text(self) -> str:
        """The map as text (the inverse of :meth:`from_text`)."""
        return "\n".join("".join(row) for row in self.cells.tolist())

    # ------------------------------------------------------------ conversions
    def state_of(self, row: Any, col: Any) -> Any:
        """The state of cell ``(row, col)``; arrays are converted elementwise.

        Raises ``TypeError`` for non-integer ``row`` / ``col`` and ``ValueError`` for arrays
        that do not broadcast together, or a cell off the map or on a wall.
        """
        r = np.asarray(row)
        c = np.asarray(col)
        if not (np.issubdtype(r.dtype, np.integer) and np.issubdtype(c.dtype, np.integer)):
            raise TypeError(f"row and col must be integers, got {row!r}, {col!r}.")
        try:
            np.broadcast_shapes(r.shape, c.shape)
        except ValueError:
            raise ValueError(
                f"row has shape {r.shape} and col has shape {c.shape}, which do not broadcast "
                "together; give one row per col (or a scalar for either)."
            ) from None
        n_rows, n_cols = self.shape
        outside = (r < 0) | (r >= n_rows) | (c < 0) | (c >= n_cols)
        if np.any(outside):
            bad = np.broadcast_to(outside, np.broadcast(r, c).shape)
            i = np.argwhere(bad)[0] if bad.ndim else ()
            rr, cc = (
                np.broadcast_to(r, bad.shape)[tuple(i)],
                np.broadcast_to(c, bad.shape)[tuple(i)],
            )
            raise ValueError(f"cell ({int(rr)}, {int(cc)}) is off the {n_rows}x{n_cols} grid.")
        states = self.state_index[r, c]
        if np.any(states < 0):
            bad = np.broadcast_to(states < 0, states.shape)
            i = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
            rr, cc = np.broadcast_to(r, bad.shape)[i], np.broadcast_to(c, bad.shape)[i]
            raise ValueError(f"cell ({int(rr)}, {int(cc)}) is a wall, not a state.")
        return int(states) if states.ndim == 0 else states

    def cell_of(self, state: Any) -> Any:
        """``(row, col)`` of a state; an array of states gives an array of shape ``(..., 2)``."""
        s = np.asarray(state)
        if not np.issubdtype(s.dtype, np.integer):
            raise TypeError(f"state must be an integer, got {state!r}.")
        if np.any((s < 0) | (s >= self.n_states)):
            raise ValueError(f"state {state!r} is out of range 0..{self.n_states - 1}.")
        cells = self.state_cells[s]
        return (int(cells[0]), int(cells[1])) if s.ndim == 0 else cells

    def to_grid(self, values: Any, fill: float = np.nan) -> np.ndarray:
        """Scatter a per-state array ``(n_states, ...)`` onto the map ``(n_rows, n_cols, ...)``.

        Parameters
        ----------
        values : array_like, shape (n_states, ...)
        fill : float, default NaN
            The value of wall cells (NaN plots as blank): a real number (NaN and
            ``+-inf`` allowed), not a string, a bool or a number beyond float64.

        Returns
        -------
        ndarray, shape (n_rows, n_cols, ...), float64

        Raises
        ------
        TypeError
            If ``fill`` is not a real number, or ``values`` is not numeric.
        ValueError
            If ``values`` has the wrong shape, or ``fill`` is too large for float64.
        """
        fill = _check_fill(fill)
        array = as_float_array(values, "values")
        if array.ndim < 1 or array.shape[0] != self.n_states:
            raise ValueError(
                f"values has shape {array.shape}, expected ({self.n_states}, ...) (one per state)."
            )
        out = np.full(self.shape + array.shape[1:], fill, dtype=np.float64)
        out[self.state_cells[:, 0], self.state_cells[:, 1]] = array
        return out

    def cost(self, weights: Any) -> np.ndarray:
        """Linear cost ``features @ weights``, shape ``(n_states, n_actions)``.

        Parameters
        ----------
        weights : array_like of shape (n_features,), or mapping of feature name to weight
            A mapping may name terrain classes by feature name (``"terrain:water"``) or by
            terrain name (``"water"``), not both for one feature (a ``ValueError``); unnamed
            features get weight 0.

        Examples
        --------
        >>> import maxent_grid as mg
        >>> grid = mg.GridWorld.from_text("S.wG")
        >>> grid.cost({"water": 5.0, "step_length": 1.0})[:, 0]
        array([1., 1., 6., 1.])
        """
        if isinstance(weights, Mapping):
            vector = np.zeros(len(self.feature_names))
            named_by: dict[str, Any] = {}
            for key, value in weights.items():
                full = key if key in self.feature_names else f"terrain:{key}"
                if full not in self.feature_names:
                    raise ValueError(
                        f"weights names {key!r}, which is not a feature of this map; the "
                        f"features are {list(self.feature_names)}."
                    )
                if full in named_by:
                    raise ValueError(
                        f"weights names the feature {full!r} twice, as {named_by[full]!r} and "
                        f"{key!r}; give each feature one weight."
                    )
                named_by[full] = key
                vector[self.feature_names.index(full)] = _weight(value, key)
        else:
            _refuse_booleans(weights, "weights", "a weight is a number (one per feature)")
            vector = as_float_array(weights, "weights")
            if vector.shape != (len(self.feature_names),):
                raise ValueError(
                    f"weights has shape {vector.shape}, expected ({len(self.feature_names)},) "
                    f"(one per feature: {list(self.feature_names)})."
                )
            if not np.isfinite(vector).all():
                raise ValueError("weights must be finite.")
        return linear_cost(self.features, vector)

    def to_image(
        self, path: str | Path, palette: Mapping[tuple[int, int, int], str] | None = None
    ) -> None:
        """Write the map as a PNG, one pixel per cell (the inverse of :meth:`from_image`).

        Parameters
        ----------
        path : str or Path
            A ``.png`` file in an existing, writable directory.
        palette : mapping of (r, g, b) to a map character, optional
            Defaults to :data:`DEFAULT_PALETTE`; checked as :meth:`from_image` checks it
            (``(r, g, b)`` triples of integers in 0..255, each mapped to one map character),
            and it must have a colour for every character of the map.  A character with
            several colours is drawn in the last one.

        Raises
        ------
        TypeError
            If ``palette`` is not a mapping.
        ValueError
            If a palette entry is malformed, a map character has no colour, or ``path``
            cannot be written.  Everything is checked before writing; the file is written to
            a temporary name and renamed, so a failure leaves no (partial) file.
        """
        from PIL import Image

        colour_of = {char: colour for colour, char in _check_palette(palette).items()}
        missing = sorted(set(np.unique(self.cells).tolist()) - set(colour_of))
        if missing:
            raise ValueError(f"palette has no colour for map character(s) {missing}.")
        rgb = np.zeros(self.shape + (3,), dtype=np.uint8)
        for char, colour in colour_of.items():
            rgb[self.cells == char] = colour
        import io

        from ._io import check_output_path, write_bytes_atomic

        path = check_output_path(path, ("png",))
        buffer = io.BytesIO()
        Image.fromarray(rgb, mode="RGB").save(buffer, format="PNG")
        write_bytes_atomic(path, buffer.getvalue())

    @classmethod
    def from_physics(cls, map: Any, **settings: Any) -> GridWorld:
        """A grid whose transitions are estimated from a pymunk puck simulation.

        ``map`` is a GridWorld, a built-in map name, a text map or cells.
        See :func:`maxent_grid.physics.from_physics` (needs ``pip install pymunk``; cached
        models load with :func:`maxent_grid.physics.load_physics_map` without it).
        """
        from .maps import list_maps, load_map
        from .physics import from_physics

        if isinstance(map, str) and map in {info.name for info in list_maps()}:
            map = load_map(map)
        return from_physics(map, **settings)

    def to_gymnasium(self, cost: Any = None, **options: Any) -> Any:
        """This grid as a Gymnasium environment; see :func:`maxent_grid.interop.to_gymnasium`."""
        from .interop import to_gymnasium

        return to_gymnasium(self, cost, **options)

    def with_options(self, **options: Any) -> GridWorld:
        """Rebuild the same map with other options (``connectivity``, ``slip``, ...)."""
        from .maps import _check_map_options

        _check_map_options("with_options", options)
        kwargs = dict(
            connectivity=self.connectivity,
            slip=self.slip,
            cut_corners=self.cut_corners,
            terrain_names=dict(zip(self.terrain_chars, self.terrain_names, strict=True)),
            name=self.name,
        )
        kwargs.update(options)
        return GridWorld.from_cells(self.cells, **kwargs)

    def __repr__(self) -> str:
        return (
            f"GridWorld(name={self.name!r}, shape={self.shape}, n_states={self.n_states}, "
            f"connectivity={self.connectivity}, slip={self.slip}, "
            f"terrain={list(self.terrain_names)})"
        )


def _check_fill(fill: Any) -> float:
    """``fill`` of :meth:`GridWorld.to_grid` as a float64 (NaN and +-inf allowed)."""
    if (
        isinstance(fill, bool | np.bool_)
        or not isinstance(fill, numbers.Real)
        or isinstance(fill, np.ndarray)
    ):
        raise TypeError(
            f"fill must be a real number (NaN by default), got {type(fill).__name__} ({fill!r})."
        )
    what = beyond_float64(fill)
    if what is not None:
        raise ValueError(f"fill is {what}, too large for float64 (beyond +-1.8e308).")
    return float(fill)


def _rgb_from_wide_grey(grey: np.ndarray, where: str) -> np.ndarray:
    """An ``(H, W, 3)`` 8-bit RGB array from 16-bit (or wider integer) grey values."""
    exact = (grey >= 0) & (grey <= 65535) & (grey % 257 == 0)
    if not exact.all():
        row, col = (int(i) for i in np.argwhere(~exact)[0])
        raise ValueError(
            f"path {where!r} is a 16-bit greyscale image whose pixel (row {row}, col {col}) "
            f"has value {int(grey[row, col])}, which is no 8-bit grey (a multiple of 257); "
            "palette colours are 8-bit, so save the map as an 8-bit PNG."
        )
    return np.repeat((grey // 257)[..., None], 3, axis=-1)


def _check_palette(palette: Any) -> dict[tuple[int, int, int], str]:
    """The validated palette (``None``: :data:`DEFAULT_PALETTE`), keys as tuples of ints.

    Shared by :meth:`GridWorld.from_image` and :meth:`GridWorld.to_image`, so that a palette
    one of them refuses is refused by the other, with the same message.
    """
    if palette is None:
        palette = DEFAULT_PALETTE
    elif not isinstance(palette, Mapping):
        raise TypeError(
            "palette must be a mapping of (r, g, b) colours to map characters, got "
            f"{type(palette).__name__}."
        )
    table: dict[tuple[int, int, int], str] = {}
    for colour, char in palette.items():
        if (
            isinstance(colour, str)
            or not isinstance(colour, Sequence)
            or len(colour) != 3
            or not all(
                isinstance(v, numbers.Integral) and not isinstance(v, bool) and 0 <= v <= 255
                for v in colour
            )
        ):
            raise ValueError(
                f"palette key {colour!r} must be an (r, g, b) triple of integers in 0..255."
            )
        if not isinstance(char, str) or len(char) != 1 or char not in _LEGEND:
            raise ValueError(
                f"palette maps {tuple(colour)} to {char!r}; each colour must map to one map "
                "character (see the legend of GridWorld.from_text)."
            )
        table[(int(colour[0]), int(colour[1]), int(colour[2]))] = char
    return table


def _wide_rawmode(image: Any) -> str | None:
    """The raw mode of an image Pillow decodes to 8 bits from 16 bits per channel
    (``"RGB;16B"`` for a 16-bit RGB PNG), or ``None`` for any other image.  Read from the
    not yet loaded image's tiles."""
    for tile in getattr(image, "tile", None) or ():
        args = tile[3] if len(tile) > 3 else None
        rawmode = args if isinstance(args, str) else (args[0] if args else None)
        if isinstance(rawmode, str) and ";16" in rawmode:
            return rawmode
    return None


def _low_bytes(path: Path) -> np.ndarray | None:
    """The low bytes of the RGB channels of a 16-bit-per-channel image, ``(H, W, 3)``.

    Pillow keeps the high byte of each 16-bit value.  Decoding the same data with the raw
    mode of the opposite byte order (``RGB;16L`` for ``RGB;16B`` data) keeps the other
    byte.  ``None`` when that is not possible (a raw mode without such a twin, e.g. 16-bit
    grey with alpha).
    """
    from PIL import Image

    try:
        with Image.open(path) as image:
            swapped = []
            for tile in image.tile:
                items = list(tile)
                rawmode = items[3]
                if not isinstance(rawmode, str) or not rawmode.endswith((";16B", ";16L")):
                    return None
                items[3] = rawmode[:-1] + ("L" if rawmode.endswith("B") else "B")
                make = getattr(type(tile), "_make", None)
                swapped.append(make(items) if make is not None else tuple(items))
            image.tile = swapped
            return np.asarray(image.convert("RGB"), dtype=np.int64)
    except (OSError, ValueError):
        return None


def _check_wide_colour(path: Path, high: np.ndarray, rawmode: str) -> None:
    """Raise unless every RGB value of a 16-bit-per-channel image is a multiple of 257.

    ``high`` holds the high bytes (what Pillow returns); a 16-bit value ``v = 256 h + l`` is
    the exact 16-bit form of an 8-bit value iff ``v = 257 h``, that is ``l == h``.
    """
    low = _low_bytes(path)
    if low is None or low.shape != high.shape:
        raise ValueError(
            f"path {str(path)!r} is an image with 16 bits per channel (raw mode {rawmode!r}), "
            "which Pillow reads only as 8 bits; palette colours are 8-bit, so save the map as "
            "an 8-bit PNG."
        )
    bad = (low != high).any(axis=-1)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        value = tuple(int(v) for v in 256 * high[row, col] + low[row, col])
        raise ValueError(
            f"path {str(path)!r} is an image with 16 bits per channel whose pixel (row {row}, "
            f"col {col}) has colour {value}, which is no 8-bit colour (each channel a multiple "
            "of 257); palette colours are 8-bit, so save the map as an 8-bit PNG."
        )


def _cells_from_rgb(rgb: np.ndarray, table: Mapping[tuple[int, int, int], str]) -> np.ndarray:
    """Map characters of an ``(H, W, 3)`` 8-bit image under a checked palette ``table``."""
    keys = (rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2]
    by_key = {(r << 16) | (g << 8) | b: char for (r, g, b), char in table.items()}
    unique, inverse = np.unique(keys, return_inverse=True)
    unknown = np.array([value not in by_key for value in unique.tolist()], dtype=bool)
    if unknown.any():
        # the first bad pixel in reading order, and every colour that is not in the palette
        bad = unknown[inverse.reshape(keys.shape)]
        row, col = (int(i) for i in np.argwhere(bad)[0])
        colours = [(v >> 16, (v >> 8) & 255, v & 255) for v in unique[unknown].tolist()]
        value = int(keys[row, col])
        colour = (value >> 16, (value >> 8) & 255, value & 255)
        others = [c for c in colours if c != colour]
        also = (
            f"; also not in it: {others[:5]}{' ...' if len(others) > 5 else ''}" if others else ""
        )
        raise ValueError(
            f"pixel ({row}, {col}) has colour {colour}, which is not in the palette "
            f"(known colours: {sorted(table)}){also}."
        )
    chars = [by_key[value] for value in unique.tolist()]
    return np.array(chars, dtype="<U1")[inverse.reshape(keys.shape)]


#: Peak memory of :func:`make_random_map` per cell (measured: 300-500 bytes, the MDP's
#: successor and probability tables most of it), for its check before allocating.
RANDOM_MAP_BYTES_PER_CELL = 400


def make_random_map(
    shape: tuple[int, int],
    rng: Any,
    *,
    wall_density: float = 0.2,
    terrain: Sequence[str] = ("g", "w"),
    terrain_density: float = 0.3,
    smoothness: float = 2.0,
    connectivity: int = 4,
    slip: float = 0.0,
    name: str | None = None,
) -> GridWorld:
    """A random map with one start and one goal joined by a 4-connected free path.

    Walls and terrain are blobs of smoothed noise (``smoothness`` is the blob radius in
    cells).  Start and goal are placed far apart; if the walls separate them, a random
    staircase path between them is carved free, so a start-goal path always exists.

    Parameters
    ----------
    shape : (int, int)
        ``(n_rows, n_cols)``, each ``>= 2``.
    rng : int or numpy.random.Generator
    wall_density : float in [0, 0.9], default 0.2
        Fraction of cells that are walls (before the path is carved).
    terrain : sequence of str, default ("g", "w")
        Terrain letters to scatter (a string such as ``"gw"`` is its letters; empty for
        none).
    terrain_density : float in [0, 1], default 0.3
        Fraction of free cells covered by terrain.
    smoothness : float >= 0, default 2.0
        Standard deviation, in cells, of the Gaussian blur that makes the blobs (0: no
        blur).  Along each axis it is capped at the map's length on that axis: a blob as
        large as the map is as smooth as noise gets on a wrapped map (a larger blur only
        flattens it further), and the cap keeps the work proportional to the map's size.
    connectivity, slip, name
        As in :meth:`GridWorld.from_text`.

    Raises
    ------
    ValueError
        For a ``shape`` that is not two integers >= 2 or whose map cannot fit in memory
        (about :data:`RANDOM_MAP_BYTES_PER_CELL` bytes a cell, checked before anything is
        allocated), and for densities, ``smoothness`` or terrain letters out of range.
    TypeError
        For arguments of the wrong type (``rng``, ``terrain``, ``name``, ...).

    Examples
    --------
    >>> import maxent_grid as mg
    >>> grid = mg.make_random_map((12, 16), rng=0)
    >>> grid.shape, len(grid.start_states), len(grid.goal_states)
    ((12, 16), 1, 1)
    """
    if isinstance(shape, np.ndarray) and shape.ndim == 1:
        shape = tuple(shape.tolist())
    if (
        not isinstance(shape, Sequence)
        or len(shape) != 2
        or not all(isinstance(n, int | np.integer) and n >= 2 for n in shape)
    ):
        raise ValueError(f"shape == {shape!r}, must be (n_rows, n_cols): two integers >= 2.")
    name = check_name(name, "name")
    generator = check_rng(rng)
    wall_density = float(check_scalar(wall_density, "wall_density", min_value=0.0, max_value=0.9))
    terrain_density = float(
        check_scalar(terrain_density, "terrain_density", min_value=0.0, max_value=1.0)
    )
    smoothness = float(check_scalar(smoothness, "smoothness", min_value=0.0))
    if isinstance(terrain, np.ndarray) and terrain.ndim == 1:
        terrain = terrain.tolist()
    if isinstance(terrain, set | frozenset) and len(terrain) <= 1:
        terrain = tuple(terrain)  # one letter: no order to lose
    if isinstance(terrain, bytes | bytearray) or not isinstance(terrain, Sequence):
        hint = (
            " (a set has no fixed order, and the map of a seed depends on the order: give "
            "a tuple or a sorted list)"
            if isinstance(terrain, set | frozenset)
            else ""
        )
        raise TypeError(
            "terrain must be a sequence of terrain letters (e.g. ('g', 'w') or 'gw'), got "
            f"{type(terrain).__name__}{hint}."
        )
    terrain = tuple(terrain)
    for char in terrain:
        if not isinstance(char, str):
            raise TypeError(
                f"terrain must hold terrain letters (str), got {type(char).__name__} ({char!r})."
            )
        if char not in TERRAIN_LETTERS:
            raise ValueError(f"terrain letter {char!r} must be a letter other than S and G.")
    n_rows, n_cols = int(shape[0]), int(shape[1])
    n_bytes = n_rows * n_cols * RANDOM_MAP_BYTES_PER_CELL
    what = (
        f"a {n_rows} x {n_cols} map's noise, cells and MDP (about "
        f"{RANDOM_MAP_BYTES_PER_CELL} bytes a cell)"
    )
    check_memory(n_bytes, "shape", (n_rows, n_cols), what)
    try:
        return _random_map(
            n_rows, n_cols, generator, wall_density, terrain, terrain_density, smoothness,
            connectivity, slip, name,
        )  # fmt: skip
    except MemoryError:
        raise memory_error(n_bytes, "shape", (n_rows, n_cols), what) from None


def _random_map(
    n_rows: int,
    n_cols: int,
    generator: np.random.Generator,
    wall_density: float,
    terrain: tuple[str, ...],
    terrain_density: float,
    smoothness: float,
    connectivity: Any,
    slip: Any,
    name: str | None,
) -> GridWorld:
    """The body of :func:`make_random_map`, on checked arguments."""
    from scipy import ndimage

    # The blur's standard deviation, capped at the map's length along each axis.
    sigma = (min(smoothness, float(n_rows)), min(smoothness, float(n_cols)))

    def blobs() -> np.ndarray:
        noise = generator.standard_normal((n_rows, n_cols))
        return ndimage.gaussian_filter(noise, sigma, mode="wrap") if smoothness else noise

    cells = np.full((n_rows, n_cols), FREE, dtype="<U1")
    if wall_density > 0:
        field = blobs()
        cells[field >= np.quantile(field, 1 - wall_density)] = WALL
    free = cells != WALL
    if terrain and terrain_density > 0:
        field = blobs()
        covered = (
            free & (field >= np.quantile(field[free], 1 - terrain_density)) if free.any() else free
        )
        kinds = blobs()
        edges = np.quantile(kinds, np.linspace(0, 1, len(terrain) + 1)[1:-1])
        which = np.digitize(kinds, edges)
        cells[covered] = np.array(list(terrain), dtype="<U1")[which[covered]]

    # Start near the top-left corner, goal near the bottom-right one.
    start = (
        int(generator.integers(0, max(1, n_rows // 4))),
        int(generator.integers(0, max(1, n_cols // 4))),
    )
    goal = (
        int(n_rows - 1 - generator.integers(0, max(1, n_rows // 4))),
        int(n_cols - 1 - generator.integers(0, max(1, n_cols // 4))),
    )
    for r, c in (start, goal):
        if cells[r, c] == WALL:
            cells[r, c] = FREE
    labels, _ = ndimage.label(cells != WALL)  # 4-connected components
    if labels[start] != labels[goal]:
        r, c = start
        steps = ["r"] * (goal[0] - start[0]) + ["c"] * (goal[1] - start[1])
        generator.shuffle(steps)
        for step in steps:
            if step == "r":
                r += 1
            else:
                c += 1
            if cells[r, c] == WALL:
                cells[r, c] = FREE
    cells[start] = START
    cells[goal] = GOAL
    return GridWorld.from_cells(cells, connectivity=connectivity, slip=slip, name=name)
