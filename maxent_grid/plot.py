"""Plots of grid worlds: maps, costs, visitation, policies, trajectories and learning curves.

This module imports matplotlib; ``import maxent_grid`` does not import it.  Figures are built
with :class:`matplotlib.figure.Figure` directly, never through :mod:`matplotlib.pyplot`, so no
global figure state is created and nothing stays alive after the last reference goes.  In a
notebook, show a result with ``ax.figure`` (or ``display(ax.figure)``).

Every ``plot_*`` function takes ``ax=None``: with an Axes it draws into it; with ``None`` it
makes a new Figure and Axes sized for the map (see :func:`new_axes`).  It returns the Axes,
except :func:`plot_small_multiples`, which returns the Figure it lays out.

Coordinates
-----------
A cell ``(row, col)`` is the unit square centred on ``x = col``, ``y = row``; row 0 is at the
top (the y axis is inverted, as in an image), so the map is drawn the way it reads as text.
Per-state arrays (states are the non-wall cells in row-major order) are scattered onto the map
with :meth:`GridWorld.to_grid <maxent_grid.GridWorld.to_grid>` and drawn with ``imshow``, one
image per layer, which stays fast on a 512x512 map.  Walls are drawn as their own dark layer.

Size and resolution
-------------------
Fonts are given in points, so a figure is legible both at notebook size (the default, about
8 inches wide at 100 dpi) and as a 4K PNG: ``save_figure(fig, "map.png", dpi=300)`` on a
12.8 x 7.2 inch figure (``new_axes(grid, figsize=(12.8, 7.2))``) gives 3840 x 2160 pixels.
:func:`save_figure` writes PNG, SVG or PDF atomically and byte-reproducibly.
"""

from __future__ import annotations

import io
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import colors as mcolors
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.image import AxesImage
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from ._io import check_output_path, write_bytes_atomic
from ._validation import (
    _refuse_booleans,
    as_float_array,
    check_flag,
    check_memory,
    check_name,
    check_scalar,
)
from .dp import SoftSolution
from .grid import DEFAULT_PALETTE, GridWorld
from .trajectories import _as_trajectory_list, check_trajectory

__all__ = [
    "new_axes",
    "save_figure",
    "figure_bytes",
    "plot_map",
    "plot_cost",
    "plot_visitation",
    "plot_visitation_difference",
    "plot_policy",
    "plot_trajectories",
    "plot_learning_curve",
    "plot_small_multiples",
    "SAVE_FORMATS",
]

#: Colour of wall cells in every plot.
WALL_COLOR = "#3c3c3c"
#: Colour behind the heatmaps: cells with no value (e.g. never visited) show it.
BACKGROUND_COLOR = "white"
#: Colour of cells whose cost is ``+inf`` (forbidden) in :func:`plot_cost`.
FORBIDDEN_COLOR = "#d6604d"
#: Marker styles of start and goal cells.
START_STYLE = {"marker": "o", "facecolor": "#00c800", "label": "start"}
GOAL_STYLE = {"marker": "*", "facecolor": "#dc0000", "label": "goal"}
#: Output formats of :func:`save_figure` and the metadata that keeps their bytes reproducible.
SAVE_FORMATS: dict[str, dict[str, None]] = {
    "png": {"Software": None},
    "svg": {"Date": None},
    "pdf": {"CreationDate": None},
}
#: Fixed salt of the ids in SVG output (``rcParams["svg.hashsalt"]``).
SVG_HASH_SALT = "maxent-grid"

#: Width in inches of the map area of a default figure (the larger side of the map).
MAP_INCHES = 6.0
#: Smallest side of the map area of a default figure, in inches.
MIN_MAP_INCHES = 2.0
#: Default resolution of new figures (notebook size).
DEFAULT_DPI = 100
#: Smallest resolution (dots per inch): below it FreeType cannot size the fonts of a PNG
#: (matplotlib's "FT_Set_Char_Size ... invalid ppem value").
MIN_DPI = 10
#: Largest side of a rendered image in pixels (``figsize * dpi``); a square image of that
#: size already needs a 16 GiB canvas.
MAX_PIXELS_PER_SIDE = 2**16
#: Largest magnitude of a value drawn on a linear scale (data, colour limits, thresholds):
#: beyond it matplotlib's colour bars, ticks and margins overflow float64.
MAX_PLOT_VALUE = 1e300
#: Largest value drawn on a logarithmic scale: its ticks reach decades beyond the data,
#: which overflow float64 for values much above this.
MAX_LOG_PLOT_VALUE = 1e200
#: Largest ``stride`` of :func:`plot_policy` (its arrow lengths are ``0.6 * stride``).
MAX_STRIDE = 2**31 - 1

MSG_NOT_A_GRID = "grid must be a GridWorld, got {type}."
MSG_PER_STATE = "{name} has shape {shape}, expected ({n_states},) (one value per state)."
MSG_NAN = "{name} contains NaN at state(s) {states}."
#: The hint of the TypeError for a boolean array of per-state values (a mask is no value).
MSG_BOOLEAN_VALUES = (
    "values per state are numbers, not a mask: give np.asarray({name}, dtype=float) if the "
    "0/1 values are meant"
)


# ----------------------------------------------------------------------------- helpers
def _check_grid(grid: Any) -> GridWorld:
    if not isinstance(grid, GridWorld):
        raise TypeError(MSG_NOT_A_GRID.format(type=type(grid).__name__))
    return grid


def _check_ax(ax: Any) -> None:
    """``ax`` is None (a new figure) or a matplotlib Axes to draw into."""
    if ax is not None and not isinstance(ax, Axes):
        raise TypeError(f"ax must be a matplotlib Axes or None, got {type(ax).__name__}.")


def _check_dpi(dpi: Any, name: str = "dpi") -> Any:
    """A resolution: a finite real ``>= MIN_DPI`` (returned as given)."""
    return check_scalar(dpi, name, min_value=MIN_DPI)


def _check_figsize(figsize: Any) -> tuple[float, float]:
    """``(width, height)`` in inches, each a finite real > 0."""
    if isinstance(figsize, np.ndarray):
        figsize = figsize.tolist() if figsize.ndim == 1 else figsize
    if isinstance(figsize, str | bytes) or not isinstance(figsize, Sequence):
        raise TypeError(
            f"figsize must be a (width, height) pair of inches, got {type(figsize).__name__} "
            f"({figsize!r})."
        )
    if len(figsize) != 2:
        raise ValueError(
            f"figsize has {len(figsize)} entries, expected 2: (width, height) in inches."
        )
    width, height = (
        float(check_scalar(value, f"figsize[{i}]", min_value=0.0, include_min=False))
        for i, value in enumerate(figsize)
    )
    return (width, height)


def _pixels(value: float) -> str:
    return f"{value:.0f}" if value < 1e9 else f"{value:.3g}"


def _check_pixels(
    width: float,
    height: float,
    dpi: float,
    name: str,
    value: Any,
    hint: str,
    what: str = "",
    raster: bool = True,
) -> None:
    """Refuse an image beyond :data:`MAX_PIXELS_PER_SIDE` a side, or beyond memory, and
    (``raster``: a PNG, or a new figure) one below a pixel a side (an empty image).

    ``name == value`` is the argument that asks for it (``what`` replaces that subject in
    the message where given); ``hint`` ends the message.
    """
    with np.errstate(over="ignore"):
        px_width, px_height = float(width) * float(dpi), float(height) * float(dpi)
    if raster and min(px_width, px_height) < 1:
        raise ValueError(
            f"{what or f'{name} == {value!r}'} is too small: the {width:g} x {height:g} inch "
            f"figure at {float(dpi):g} dpi would be {px_width:.3g} x {px_height:.3g} pixels; "
            "figsize * dpi must be at least 1 pixel a side."
        )
    if not max(px_width, px_height) <= MAX_PIXELS_PER_SIDE:
        raise ValueError(
            f"{what or f'{name} == {value!r}'} is too large: the {width:g} x {height:g} inch "
            f"figure at {float(dpi):g} dpi would be {_pixels(px_width)} x "
            f"{_pixels(px_height)} pixels; figsize * dpi must stay within "
            f"{MAX_PIXELS_PER_SIDE} pixels a side{hint}."
        )
    n_bytes = 4 * math.ceil(px_width) * math.ceil(px_height)  # an RGBA canvas
    check_memory(n_bytes, name, value, "the image's RGBA canvas", hint)


def _check_positive(value: Any, name: str) -> float:
    """A finite real > 0 (line widths, sizes)."""
    return float(check_scalar(value, name, min_value=0.0, include_min=False))


def _check_alpha(alpha: Any, name: str = "alpha") -> float:
    """An opacity: a finite real in [0, 1]."""
    return float(check_scalar(alpha, name, min_value=0.0, max_value=1.0))


def _check_cmap(cmap: Any, name: str = "cmap") -> Any:
    """A colormap: ``None`` (matplotlib's default), a registered name or a Colormap."""
    if cmap is None or isinstance(cmap, mcolors.Colormap):
        return cmap
    if not isinstance(cmap, str):
        raise TypeError(
            f"{name} must be a colormap name or a matplotlib Colormap, got "
            f"{type(cmap).__name__} ({cmap!r})."
        )
    if cmap not in matplotlib.colormaps:
        raise ValueError(
            f"{name} == {cmap!r} is not a matplotlib colormap name (e.g. 'viridis', "
            "'cividis', 'magma_r'; matplotlib.colormaps lists them)."
        )
    return cmap


def _check_color(color: Any, name: str = "color") -> Any:
    """A single matplotlib colour (a name, hex string, or RGB(A) tuple)."""
    if not mcolors.is_color_like(color):
        raise ValueError(
            f"{name} == {color!r} is not a matplotlib colour (a name such as 'tab:red', a hex "
            "string such as '#1f77b4', or an RGB(A) tuple of numbers in [0, 1])."
        )
    return color


def _check_magnitude(values: np.ndarray, name: str, log: bool = False) -> None:
    """Finite ``values`` within what a scale can draw: ``+-MAX_PLOT_VALUE`` (linear), at
    most ``MAX_LOG_PLOT_VALUE`` (logarithmic); infinite entries are the caller's to check."""
    limit = MAX_LOG_PLOT_VALUE if log else MAX_PLOT_VALUE
    with np.errstate(invalid="ignore"):
        huge = np.isfinite(values) & (np.abs(values) > limit)
    if huge.any():
        index = int(np.flatnonzero(huge.ravel())[0])
        where = ", ".join(map(str, np.unravel_index(index, values.shape)))
        scale = f"be at most {limit:g} on a log scale" if log else f"lie within +-{limit:g}"
        raise ValueError(
            f"{name}[{where}] == {float(values.ravel()[index])!r} is too large to plot: values "
            f"must {scale} (matplotlib's colour bars and ticks overflow beyond)."
        )


def _check_limit(value: Any, name: str, log: bool = False, **bounds: Any) -> float:
    """A colour or axis limit: a finite real within :func:`_check_magnitude`'s range."""
    limit = MAX_LOG_PLOT_VALUE if log else MAX_PLOT_VALUE
    value = float(check_scalar(value, name, **bounds))
    if abs(value) > limit:
        scale = f"<= {limit:g} on a log scale" if log else f"within +-{limit:g}"
        raise ValueError(
            f"{name} == {value!r} is too large to plot: must be {scale} (matplotlib's colour "
            "bars and ticks overflow beyond)."
        )
    return value


def _per_state(values: Any, grid: GridWorld, name: str) -> np.ndarray:
    """A finite-or-infinite float array of shape ``(n_states,)``; NaN raises, and so do
    booleans (a ``TypeError``: numpy would draw a mask as visits 0 and 1)."""
    if hasattr(values, "states") and not isinstance(values, np.ndarray):
        values = values.states  # Visitation / ExpectedVisitation
    _refuse_booleans(values, name, MSG_BOOLEAN_VALUES.format(name=name))
    array = as_float_array(values, name)
    if array.shape != (grid.n_states,):
        raise ValueError(MSG_PER_STATE.format(name=name, shape=array.shape, n_states=grid.n_states))
    if np.isnan(array).any():
        bad = np.flatnonzero(np.isnan(array))[:5].tolist()
        raise ValueError(MSG_NAN.format(name=name, states=bad))
    return array


def _check_visits(values: np.ndarray) -> None:
    """Visitation is finite and non-negative (a rounding error of ``-1e-12`` of the largest
    value is let through, and drawn as unvisited)."""
    if not np.isfinite(values).all():
        bad = np.flatnonzero(~np.isfinite(values))[:5].tolist()
        raise ValueError(f"visits is infinite at state(s) {bad}; visitation must be finite.")
    floor = -1e-12 * max(1.0, float(np.abs(values).max(initial=0.0)))
    if (values < floor).any():
        bad = np.flatnonzero(values < floor)[:5].tolist()
        raise ValueError(
            f"visits is negative at state(s) {bad}; visitation is non-negative (for signed "
            "values use plot_visitation_difference or plot_cost)."
        )


def _extent(grid: GridWorld) -> tuple[float, float, float, float]:
    n_rows, n_cols = grid.shape
    return (-0.5, n_cols - 0.5, n_rows - 0.5, -0.5)


def _map_figsize(grid: GridWorld | None, extra: tuple[float, float]) -> tuple[float, float]:
    """Map area of ``MAP_INCHES`` on its longer side, plus room for labels and colorbar."""
    if grid is None:
        width, height = MAP_INCHES, MAP_INCHES * 0.75
    else:
        n_rows, n_cols = grid.shape
        if n_cols >= n_rows:
            width, height = MAP_INCHES, max(MIN_MAP_INCHES, MAP_INCHES * n_rows / n_cols)
        else:
            width, height = max(MIN_MAP_INCHES, MAP_INCHES * n_cols / n_rows), MAP_INCHES
    return (round(width + extra[0], 2), round(height + extra[1], 2))


def new_axes(
    grid: GridWorld | None = None,
    *,
    figsize: tuple[float, float] | None = None,
    dpi: float = DEFAULT_DPI,
) -> Axes:
    """A new Figure (compressed layout, no pyplot) with one Axes, sized for ``grid``.

    Parameters
    ----------
    grid : GridWorld, optional
        The map to be drawn; the default size fits its aspect ratio with room for a colorbar.
    figsize : (float, float), optional
        Width and height in inches, each > 0; overrides the map-based size.
    dpi : float, default 100
        Resolution, at least :data:`MIN_DPI` (10); the pixel size of a saved PNG is
        ``figsize * dpi`` unless :func:`save_figure` is given another ``dpi``, and must stay
        within :data:`MAX_PIXELS_PER_SIDE` (65536) a side.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.figure`` is the new :class:`~matplotlib.figure.Figure`.
    """
    if grid is not None:
        grid = _check_grid(grid)
    dpi = _check_dpi(dpi)
    if figsize is None:
        figsize = _map_figsize(grid, extra=(2.0, 1.4))
        _check_pixels(*figsize, dpi, "dpi", dpi, "; use a smaller dpi")
    else:
        figsize = _check_figsize(figsize)
        _check_pixels(*figsize, dpi, "figsize", figsize, "; use a smaller figsize or dpi")
    figure = Figure(figsize=figsize, dpi=dpi, layout="compressed")
    return figure.add_subplot()


#: Axes of at most this many cells get a tick on every cell.
SMALL_AXIS_CELLS = 10


def _setup_map_axes(ax: Axes, grid: GridWorld, *, ticks: bool = True) -> None:
    """Equal aspect, the map's extent with row 0 on top, integer ticks, column ticks on top."""
    left, right, bottom, top = _extent(grid)
    ax.set_xlim(left, right)
    ax.set_ylim(bottom, top)
    ax.set_aspect("equal")
    if ticks:
        n_rows, n_cols = grid.shape
        for axis, n in ((ax.xaxis, n_cols), (ax.yaxis, n_rows)):
            if n <= SMALL_AXIS_CELLS:  # every cell (a locator puts ticks at -0.4 .. 0.4)
                axis.set_ticks(range(n))
            else:
                axis.set_major_locator(MaxNLocator(integer=True, nbins="auto"))
        ax.xaxis.tick_top()
        ax.xaxis.set_label_position("top")
        ax.set_xlabel("column")
        ax.set_ylabel("row")
    else:
        ax.set_xticks([])
        ax.set_yticks([])


def _draw_walls(ax: Axes, grid: GridWorld, color: str = WALL_COLOR) -> AxesImage | None:
    walls = grid.walls
    if not walls.any():
        return None
    layer = np.ma.masked_array(np.ones(grid.shape), mask=~walls)
    return ax.imshow(
        layer,
        cmap=mcolors.ListedColormap([color]),
        vmin=0.0,
        vmax=1.0,
        extent=_extent(grid),
        origin="upper",
        interpolation="nearest",
        label="walls",
    )


def _state_list(states: Any, grid: GridWorld, name: str) -> np.ndarray:
    array = np.atleast_1d(np.asarray(states))
    if array.size == 0:
        return np.zeros(0, dtype=np.int64)
    if array.ndim != 1 or not np.issubdtype(array.dtype, np.integer):
        raise TypeError(f"{name} must be a sequence of integer states, got {states!r}.")
    if (array < 0).any() or (array >= grid.n_states).any():
        raise ValueError(f"{name} == {array.tolist()}, states must lie in 0..{grid.n_states - 1}.")
    return array.astype(np.int64)


def _mark_endpoints(ax: Axes, grid: GridWorld, starts: Any = None, goals: Any = None) -> list:
    """Scatter start and goal markers (outlined, readable on any colour); returns handles."""
    handles = []
    outline = [patheffects.withStroke(linewidth=2.5, foreground="white")]
    for states, style, name in (
        (grid.start_states if starts is None else starts, START_STYLE, "starts"),
        (grid.goal_states if goals is None else goals, GOAL_STYLE, "goals"),
    ):
        states = _state_list(states, grid, name)
        if states.size == 0:
            continue
        cells = grid.state_cells[states]
        size = 150 if style["marker"] == "*" else 70
        handle = ax.scatter(
            cells[:, 1],
            cells[:, 0],
            s=size,
            marker=style["marker"],
            c=style["facecolor"],
            edgecolors="black",
            linewidths=1.0,
            zorder=4,
            label=style["label"],
        )
        handle.set_path_effects(outline)
        handles.append(handle)
    return handles


def _legend_below(ax: Axes, handles: list) -> None:
    if handles:
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.02),
            ncols=len(handles),
            frameon=False,
            fontsize="small",
            borderaxespad=0.2,
        )


def _heatmap(
    ax: Axes,
    grid: GridWorld,
    values: np.ndarray,
    mask: np.ndarray,
    *,
    norm: mcolors.Normalize,
    cmap: Any,
    label: str,
) -> AxesImage:
    """Draw per-state ``values`` with ``mask`` (per state) hidden; walls are NaN -> hidden."""
    data = grid.to_grid(np.where(mask, np.nan, values))
    image = ax.imshow(
        np.ma.masked_invalid(data),
        cmap=cmap,
        norm=norm,
        extent=_extent(grid),
        origin="upper",
        label=label,
    )
    ax.set_facecolor(BACKGROUND_COLOR)
    return image


def _visitation_norm(
    values: np.ndarray, log: bool, vmin: float | None, vmax: float | None
) -> mcolors.Normalize:
    """The colour scale: from the data where ``vmin``/``vmax`` are None (widened when the
    data are constant), exactly the caller's limits otherwise (checked, never replaced)."""
    given = {"vmin": vmin, "vmax": vmax}
    for name, value in given.items():
        if value is not None:
            given[name] = _check_limit(value, name)
    vmin, vmax = given["vmin"], given["vmax"]
    if vmin is not None and vmax is not None and vmin >= vmax:
        raise ValueError(f"vmin == {vmin!r} and vmax == {vmax!r}: vmin must be below vmax.")
    if log:
        for name, value in (("vmin", vmin), ("vmax", vmax)):
            if value is not None and value > MAX_LOG_PLOT_VALUE:
                _check_limit(value, name, log=True)
    positive = values[values > 0]
    top = float(positive.max()) if positive.size else 1.0
    if log:
        if vmin is not None and vmin <= 0:
            raise ValueError(f"vmin == {vmin!r}, must be > 0 with log=True.")
        if vmax is not None and vmax <= 0:
            raise ValueError(f"vmax == {vmax!r}, must be > 0 with log=True.")
        bottom = float(positive.min()) if positive.size else top / 10
        low = bottom if vmin is None else vmin
        high = top if vmax is None else vmax
    else:
        low = 0.0 if vmin is None else vmin
        high = top if vmax is None else vmax
    if low >= high:
        if vmin is not None and vmax is None:
            raise ValueError(
                f"vmin == {vmin!r} is not below the largest value {high!r}; give vmax too."
            )
        if vmax is not None and vmin is None:
            raise ValueError(
                f"vmax == {vmax!r} is not above the smallest value {low!r}; give vmin too."
            )
        # constant data and no limits given: widen the scale around it
        low, high = (high / 10, high) if log else (low, low + 1.0)
    return mcolors.LogNorm(vmin=low, vmax=high) if log else mcolors.Normalize(vmin=low, vmax=high)


# ------------------------------------------------------------------------------- maps
def _terrain_colours(grid: GridWorld) -> list[tuple[float, float, float]]:
    """An RGB colour per terrain class: the image palette's, else a tab10 colour."""
    by_char = {char: rgb for rgb, char in DEFAULT_PALETTE.items()}
    fallback = iter(matplotlib.colormaps["tab10"].colors)
    colours = []
    for char in grid.terrain_chars:
        if char in by_char:
            colours.append(tuple(v / 255 for v in by_char[char]))
        else:
            colours.append(tuple(next(fallback)))
    return colours


def plot_map(grid: GridWorld, ax: Axes | None = None, *, legend: bool = True) -> Axes:
    """Draw the map: walls, terrain classes in colour (with a legend), starts and goals.

    Parameters
    ----------
    grid : GridWorld
    ax : matplotlib.axes.Axes, optional
        Draw into this Axes; by default a new Figure sized for the map.
    legend : bool, default True
        Add a legend of the terrain classes, walls, start and goal markers.

    Returns
    -------
    matplotlib.axes.Axes

    Notes
    -----
    Terrain colours are those of image maps (:data:`maxent_grid.grid.DEFAULT_PALETTE`:
    white free floor, blue water, green grass, ...); a terrain letter the palette lacks gets
    a ``tab10`` colour.  The map is one RGB ``imshow`` layer (``ax.images[0]``).

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_map
    >>> ax = plot_map(mg.load_map("classroom"))
    >>> ax.images[0].get_array().shape
    (7, 7, 3)
    """
    grid = _check_grid(grid)
    legend = check_flag(legend, "legend")
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid)
    colours = np.array(_terrain_colours(grid))
    wall_rgb = np.array(mcolors.to_rgb(WALL_COLOR))
    rgb = np.empty(grid.shape + (3,))
    rgb[...] = wall_rgb
    rgb[grid.state_cells[:, 0], grid.state_cells[:, 1]] = colours[grid.terrain]
    ax.imshow(
        rgb,
        extent=_extent(grid),
        origin="upper",
        interpolation="nearest",
        interpolation_stage="rgba",
        label="map",
    )
    _setup_map_axes(ax, grid)
    markers = _mark_endpoints(ax, grid)
    if legend:
        handles = [
            Patch(facecolor=colour, edgecolor="0.5", linewidth=0.5, label=name)
            for colour, name in zip(colours, grid.terrain_names, strict=True)
        ]
        if grid.walls.any():
            handles.append(Patch(facecolor=WALL_COLOR, label="wall"))
        ax.legend(
            handles=handles + markers,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            frameon=False,
            fontsize="small",
        )
    name = grid.name or "map"
    ax.set_title(f"{name} ({grid.shape[0]}x{grid.shape[1]})")
    return ax


def plot_cost(
    grid: GridWorld,
    cost: Any,
    ax: Axes | None = None,
    *,
    reduce: str = "min",
    cmap: Any = "cividis",
    label: str | None = None,
) -> Axes:
    """Draw a per-state cost map.

    Parameters
    ----------
    grid : GridWorld
    cost : array_like, shape (n_states,) or (n_states, n_actions)
        ``c(s)`` or ``c(s, a)``, e.g. ``grid.cost(weights)``; ``+inf`` marks "forbidden".
    ax : matplotlib.axes.Axes, optional
    reduce : {"min", "mean"}, default "min"
        How an ``(n_states, n_actions)`` cost becomes one number per cell: ``"min"`` is the
        cheapest action in the cell (on a grid with ``step_length`` cost, the price of a
        straight step), ``"mean"`` the average over actions (``+inf`` if any action is
        forbidden).  Ignored for a state cost.
    cmap : str or Colormap, default "cividis"
    label : str, optional
        Colorbar label; defaults to ``"cost"`` or ``"cost (min over actions)"``.

    Finite costs must lie within ``+-MAX_PLOT_VALUE`` (``1e300``): a colour bar of larger
    ones overflows.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.images[0]`` holds ``grid.to_grid(per_state_cost)`` with non-finite cells masked;
        cells whose cost is ``+inf`` are drawn in :data:`FORBIDDEN_COLOR` and listed in a
        legend.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_cost
    >>> grid = mg.load_map("classroom")
    >>> ax = plot_cost(grid, grid.cost({"water": 5.0, "step_length": 1.0}))
    >>> ax.images[0].norm.vmax
    6.0
    """
    grid = _check_grid(grid)
    cmap = _check_cmap(cmap)
    label = check_name(label, "label")
    _refuse_booleans(cost, "cost")  # as check_cost: a mask is not a cost
    array = as_float_array(cost, "cost")
    if array.shape == (grid.n_states, grid.n_actions):
        if not isinstance(reduce, str):
            raise TypeError(
                f"reduce must be 'min' or 'mean', got {type(reduce).__name__} ({reduce!r})."
            )
        if reduce not in ("min", "mean"):
            raise ValueError(f"reduce == {reduce!r}, must be 'min' or 'mean'.")
        if np.isnan(array).any():
            raise ValueError("cost contains NaN.")
        if np.isneginf(array).any():
            raise ValueError("cost contains -inf; costs must be > -inf.")
        _check_magnitude(array, "cost")  # before the mean, which would overflow
        per_state = array.min(axis=1) if reduce == "min" else array.mean(axis=1)
        default_label = f"cost ({reduce} over actions)"
    elif array.shape == (grid.n_states,):
        per_state = array
        default_label = "cost"
    else:
        raise ValueError(
            f"cost has shape {array.shape}, expected ({grid.n_states},) or "
            f"({grid.n_states}, {grid.n_actions})."
        )
    if np.isnan(per_state).any():
        raise ValueError("cost contains NaN.")
    if np.isneginf(per_state).any():
        raise ValueError("cost contains -inf; costs must be > -inf.")
    _check_magnitude(per_state, "cost")
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid)
    finite = np.isfinite(per_state)
    shown = per_state[finite]
    low, high = (float(shown.min()), float(shown.max())) if shown.size else (0.0, 1.0)
    if low == high:
        low, high = low - 0.5, high + 0.5
    image = _heatmap(
        ax,
        grid,
        per_state,
        ~finite,
        norm=mcolors.Normalize(vmin=low, vmax=high),
        cmap=cmap,
        label="cost",
    )
    _draw_walls(ax, grid)
    handles = []
    if not finite.all():
        layer = np.ma.masked_invalid(grid.to_grid(np.where(finite, np.nan, 1.0)))
        ax.imshow(
            layer,
            cmap=mcolors.ListedColormap([FORBIDDEN_COLOR]),
            vmin=0.0,
            vmax=1.0,
            extent=_extent(grid),
            origin="upper",
            interpolation="nearest",
            label="forbidden",
        )
        handles.append(Patch(facecolor=FORBIDDEN_COLOR, label="forbidden (+inf)"))
    _setup_map_axes(ax, grid)
    handles += _mark_endpoints(ax, grid)
    ax.figure.colorbar(image, ax=ax, label=label or default_label)
    _legend_below(ax, handles)
    return ax


# -------------------------------------------------------------------------- visitation
def plot_visitation(
    grid: GridWorld,
    visits: Any,
    ax: Axes | None = None,
    log: bool = False,
    *,
    vmin: float | None = None,
    vmax: float | None = None,
    cmap: Any = "viridis",
    label: str = "expected visits",
    starts: Any = None,
    goals: Any = None,
    mark_endpoints: bool = True,
    colorbar: bool = True,
) -> Axes:
    """Heatmap of a per-state array, e.g. expected visits, with walls, start and goal.

    Parameters
    ----------
    grid : GridWorld
    visits : array_like, shape (n_states,)
        Non-negative values per state, e.g. ``expected_visitation(...).states`` or one row
        ``D_t`` of ``forward_visitation(...).states``; an object with a 1-D ``states``
        attribute is read for it.  Cells with a value ``<= 0`` (never visited) are masked
        and show the background.  NaN, ``inf`` and negative values are a ``ValueError``, a
        boolean array (a mask) a ``TypeError``.
    ax : matplotlib.axes.Axes, optional
    log : bool, default False
        Logarithmic colour scale (:class:`~matplotlib.colors.LogNorm`), which shows the
        tails of a soft distribution.
    vmin, vmax : float, optional
        Colour limits, finite with ``vmin < vmax``; default ``0`` (or the smallest positive
        value with ``log``) and the largest value.  Give them to share a scale between
        plots.  Values and limits must lie within ``+-MAX_PLOT_VALUE`` (``1e300``), at most
        ``MAX_LOG_PLOT_VALUE`` (``1e200``) with ``log``: beyond, the colour bar overflows.
    cmap : str or Colormap, default "viridis"
    label : str, default "expected visits"
        Colorbar label.
    starts, goals : sequence of int, optional
        States to mark; default the map's ``S`` and ``G`` cells.
    mark_endpoints : bool, default True
        Draw start and goal markers (with a legend below the map).
    colorbar : bool, default True

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.images[0]`` holds ``grid.to_grid(visits)`` masked at walls and unvisited cells.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_visitation
    >>> grid = mg.load_map("classroom")
    >>> ev = mg.expected_visitation(grid.mdp, grid.cost({"step_length": 1.0}), horizon=12)
    >>> ax = plot_visitation(grid, ev.states, log=True)
    >>> type(ax.images[0].norm).__name__
    'LogNorm'
    """
    grid = _check_grid(grid)
    values = _per_state(visits, grid, "visits")
    _check_visits(values)
    log = check_flag(log, "log")
    mark_endpoints = check_flag(mark_endpoints, "mark_endpoints")
    colorbar = check_flag(colorbar, "colorbar")
    cmap = _check_cmap(cmap)
    _check_magnitude(values, "visits", log=log)
    norm = _visitation_norm(values, log, vmin, vmax)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid)
    image = _heatmap(ax, grid, values, ~(values > 0), norm=norm, cmap=cmap, label="visitation")
    _draw_walls(ax, grid)
    _setup_map_axes(ax, grid)
    if mark_endpoints:
        _legend_below(ax, _mark_endpoints(ax, grid, starts, goals))
    if colorbar:
        ax.figure.colorbar(image, ax=ax, label=label)
    return ax


def plot_visitation_difference(
    grid: GridWorld,
    demo_visits: Any,
    model_visits: Any,
    ax: Axes | None = None,
    *,
    cmap: Any = "RdBu_r",
    label: str = "demo - model visits",
    limit: float | None = None,
) -> Axes:
    """Map of ``demo_visits - model_visits`` on a diverging scale centred at 0.

    Red cells are visited more by the demonstrations than by the model, blue cells less:
    the per-cell picture of the moment gap that the MaxEnt gradient closes.

    Parameters
    ----------
    grid : GridWorld
    demo_visits, model_visits : array_like, shape (n_states,)
        E.g. empirical visit counts per demonstration and ``expected_visitation(...).states``.
    ax : matplotlib.axes.Axes, optional
    cmap : str or Colormap, default "RdBu_r"
    label : str, default "demo - model visits"
    limit : float, optional
        Symmetric colour limit ``L`` (the scale runs from ``-L`` to ``L``), in
        ``(0, MAX_PLOT_VALUE]``; default the largest absolute difference.  The visits must
        lie within ``+-MAX_PLOT_VALUE`` (``1e300``).

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.images[0]`` holds ``grid.to_grid(demo_visits - model_visits)``; its norm is a
        :class:`~matplotlib.colors.TwoSlopeNorm` with ``vcenter=0`` and
        ``vmin == -vmax``.
    """
    grid = _check_grid(grid)
    cmap = _check_cmap(cmap)
    demo = _per_state(demo_visits, grid, "demo_visits")
    model = _per_state(model_visits, grid, "model_visits")
    if not (np.isfinite(demo).all() and np.isfinite(model).all()):
        raise ValueError("demo_visits and model_visits must be finite.")
    _check_magnitude(demo, "demo_visits")
    _check_magnitude(model, "model_visits")
    difference = demo - model
    if limit is None:
        limit = float(np.abs(difference).max())
        if limit == 0.0:
            limit = 1.0
    else:
        limit = _check_limit(limit, "limit", min_value=0.0, include_min=False)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid)
    norm = mcolors.TwoSlopeNorm(vcenter=0.0, vmin=-limit, vmax=limit)
    mask = np.zeros(grid.n_states, dtype=bool)
    image = _heatmap(ax, grid, difference, mask, norm=norm, cmap=cmap, label="difference")
    _draw_walls(ax, grid)
    _setup_map_axes(ax, grid)
    _legend_below(ax, _mark_endpoints(ax, grid))
    ax.figure.colorbar(image, ax=ax, label=label)
    return ax


# --------------------------------------------------------------------------- policies
def plot_policy(
    grid: GridWorld,
    policy: Any,
    ax: Axes | None = None,
    *,
    t: int = 0,
    stride: int = 1,
    color: Any = "black",
    edgecolor: Any = "white",
) -> Axes:
    """Arrows at cell centres pointing along each state's most probable action.

    Parameters
    ----------
    grid : GridWorld
    policy : array_like or SoftSolution
        ``(n_states, n_actions)``, or a time-varying ``(horizon, n_states, n_actions)`` of
        which step ``t`` is drawn; a :class:`~maxent_grid.SoftSolution` is read with
        ``policy_at(t)``.
    ax : matplotlib.axes.Axes, optional
        Draw on top of what is there (e.g. a :func:`plot_visitation`); by default a new
        Figure with the walls.
    t : int, default 0
        Time step of a time-varying policy.
    stride : int, default 1
        Draw only cells whose row and column are multiples of ``stride`` (for large maps):
        an integer in ``1..MAX_STRIDE`` (arrows are ``0.6 * stride`` long).
    color, edgecolor : colour, default black with a white edge
        ``edgecolor=None`` is matplotlib's default edge.

    Returns
    -------
    matplotlib.axes.Axes
        The arrows are one :class:`~matplotlib.quiver.Quiver` in ``ax.collections`` with
        ``U = d_col`` and ``V = -d_row`` of the argmax action (``grid.actions``) in screen
        orientation (``angles="uv"``: up on the page is row - 1).

    Notes
    -----
    Terminal states and states with an all-zero policy row (no allowed action) get no
    arrow.  Ties (e.g. at temperature 0) show the first maximising action in
    ``grid.actions`` order.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_policy
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=3,
    ...                               temperature=0.0)
    >>> quiver = plot_policy(grid, sol).collections[-1]
    >>> quiver.U.tolist(), quiver.V.tolist()
    ([1.0, 1.0], [0.0, 0.0])
    """
    grid = _check_grid(grid)
    t = int(check_scalar(t, "t", kind=(int, np.integer), min_value=0))
    stride = int(check_scalar(stride, "stride", kind=(int, np.integer), min_value=1))
    if stride > MAX_STRIDE:
        raise ValueError(
            f"stride == {stride}, must be at most {MAX_STRIDE} (any stride of at least the "
            "map's longer side draws the one arrow of cell (0, 0))."
        )
    color = _check_color(color, "color")
    edgecolor = None if edgecolor is None else _check_color(edgecolor, "edgecolor")
    if isinstance(policy, SoftSolution):
        if policy.horizon is not None and t >= policy.horizon:
            raise ValueError(f"t == {t}, must be < the policy's horizon {policy.horizon}.")
        policy = policy.policy_at(t)
    array = as_float_array(policy, "policy")
    shape = (grid.n_states, grid.n_actions)
    if array.ndim == 3 and array.shape[1:] == shape:
        if t >= array.shape[0]:
            raise ValueError(f"t == {t}, must be < the policy's horizon {array.shape[0]}.")
        array = array[t]
    elif array.shape != shape:
        raise ValueError(
            f"policy has shape {array.shape}, expected {shape} or (horizon, *{shape})."
        )
    if np.isnan(array).any():
        raise ValueError("policy contains NaN.")
    outside = ~np.isfinite(array) | (array < 0) | (array > 1 + 1e-9)
    if outside.any():
        s, a = (int(i) for i in np.argwhere(outside)[0])
        raise ValueError(
            f"policy[{s}, {a}] == {float(array[s, a])!r}: policy entries are probabilities "
            "in [0, 1]."
        )
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid, figsize=_map_figsize(grid, extra=(1.0, 1.4)))
        _draw_walls(ax, grid)
        ax.set_facecolor(BACKGROUND_COLOR)
    live = array.sum(axis=1) > 0
    live &= ~grid.mdp.terminal
    rows, cols = grid.state_cells[:, 0], grid.state_cells[:, 1]
    live &= (rows % stride == 0) & (cols % stride == 0)
    states = np.flatnonzero(live)
    best = np.argmax(array[states], axis=1)
    # Screen direction of each action: (d_col, -d_row), built from ints so 0 is never -0.0.
    screen = np.array([(d_col, -d_row) for d_row, d_col in grid.actions], dtype=np.float64)
    length = 0.6 * stride
    ax.quiver(
        cols[states],
        rows[states],
        screen[best, 0],
        screen[best, 1],
        angles="uv",
        pivot="middle",
        scale_units="x",
        scale=1.0 / length,
        units="x",
        width=0.09 * stride,
        headwidth=3.5,
        headlength=3.5,
        headaxislength=3.0,
        color=color,
        edgecolor=edgecolor,
        linewidth=0.5,
        zorder=3,
        label="policy",
    )
    _setup_map_axes(ax, grid)
    return ax


def plot_trajectories(
    grid: GridWorld,
    trajectories: Any,
    ax: Axes | None = None,
    *,
    color: Any = "tab:red",
    alpha: float | None = None,
    linewidth: float = 1.5,
) -> Axes:
    """Draw trajectories as polylines through the centres of the cells they visit.

    Parameters
    ----------
    grid : GridWorld
    trajectories : Trajectory or sequence of Trajectory
    ax : matplotlib.axes.Axes, optional
        Draw on top of what is there (e.g. a :func:`plot_map`); by default a new Figure with
        the walls, start and goal.
    color : colour, default "tab:red"
    alpha : float, optional
        Line opacity in ``[0, 1]``; default ``min(1, max(0.1, 3 / sqrt(n)))`` for ``n``
        trajectories, so overlapping paths build up density.
    linewidth : float, default 1.5
        Line width in points, a finite real > 0.

    Returns
    -------
    matplotlib.axes.Axes
        One :class:`~matplotlib.lines.Line2D` per trajectory in ``ax.lines``, with
        ``xdata = col`` and ``ydata = row`` of its states.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_trajectories
    >>> grid = mg.GridWorld.from_text("S.G")
    >>> ax = plot_trajectories(grid, [mg.Trajectory([0, 1, 2], [1, 1])])
    >>> ax.lines[0].get_xdata().tolist()
    [0, 1, 2]
    """
    grid = _check_grid(grid)
    items, _ = _as_trajectory_list(trajectories)
    for i, item in enumerate(items):
        if item.states.size and item.states.max() >= grid.n_states:
            raise ValueError(
                f"trajectories[{i}] visits state {int(item.states.max())}, but the grid has "
                f"{grid.n_states} states."
            )
        check_trajectory(grid.mdp, item, name=f"trajectories[{i}]")  # no jumps drawn
    color = _check_color(color, "color")
    linewidth = _check_positive(linewidth, "linewidth")
    if alpha is None:
        alpha = min(1.0, max(0.1, 3.0 / math.sqrt(len(items))))
    else:
        alpha = _check_alpha(alpha)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid, figsize=_map_figsize(grid, extra=(1.0, 1.4)))
        _draw_walls(ax, grid)
        ax.set_facecolor(BACKGROUND_COLOR)
        _legend_below(ax, _mark_endpoints(ax, grid))
    for item in items:
        cells = grid.state_cells[item.states]
        ax.plot(
            cells[:, 1],
            cells[:, 0],
            color=color,
            alpha=alpha,
            linewidth=linewidth,
            solid_capstyle="round",
            solid_joinstyle="round",
            zorder=3,
        )
    _setup_map_axes(ax, grid)
    return ax


# ------------------------------------------------------------------ learning curves
def _curve(values: Any, name: str) -> np.ndarray:
    """One curve of :func:`plot_learning_curve`: real numbers or ``+inf``, at least one of
    them finite; NaN and ``-inf`` raise (``+inf`` entries are drawn by leaving them out)."""
    if isinstance(values, str | bytes):
        raise TypeError(f"{name} must be a sequence of numbers, got a string.")
    _refuse_booleans(values, name, "a curve is a sequence of numbers")
    array = as_float_array(values, name)
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"{name} has shape {array.shape}, expected a non-empty 1-D sequence.")
    if np.isnan(array).any():
        raise ValueError(f"{name} contains NaN (first at index {int(np.argmax(np.isnan(array)))}).")
    if np.isneginf(array).any():
        raise ValueError(
            f"{name} contains -inf (first at index {int(np.argmax(np.isneginf(array)))}); a "
            "curve's values must be finite (or +inf, which is left out of the plot)."
        )
    if not np.isfinite(array).any():
        raise ValueError(f"{name} has no finite value to plot (all {array.size} entries are +inf).")
    _check_magnitude(array, name)
    return array


def plot_learning_curve(
    history: Any,
    ax: Axes | None = None,
    *,
    xlabel: str = "iteration",
    ylabel: str = "loss",
    log: bool = False,
) -> Axes:
    """Plot one or several curves against the iteration number.

    Parameters
    ----------
    history : sequence of float, or mapping of str to sequence of float
        One curve (e.g. the MaxEnt loss per iteration), or named curves (e.g.
        ``{"loss": [...], "gradient norm": [...]}``), drawn with a legend.  ``+inf`` entries
        are left out and the finite points on either side joined: they are legitimate in
        a loss history, e.g. :func:`~maxent_grid.continuous.fit_laplace`'s
        ``loss_history`` records ``inf`` at trial weights where the Laplace approximation
        does not exist.  NaN, ``-inf``, booleans and a curve with no finite value are
        refused (``ValueError``, ``TypeError`` for booleans).
    ax : matplotlib.axes.Axes, optional
    xlabel, ylabel : str
    log : bool, default False
        Logarithmic y axis.

    Finite values must lie within ``+-MAX_PLOT_VALUE`` (``1e300``), at most
    ``MAX_LOG_PLOT_VALUE`` (``1e200``) with ``log``: beyond, the axis overflows.

    Returns
    -------
    matplotlib.axes.Axes
        One line per curve in ``ax.lines``, ``xdata = 0, 1, ..., n - 1`` (the indices of
        the finite entries where a curve holds ``+inf``).

    Examples
    --------
    >>> from maxent_grid.plot import plot_learning_curve
    >>> ax = plot_learning_curve({"train": [3.0, 2.0, 1.5], "test": [3.1, 2.4, 2.2]})
    >>> [line.get_label() for line in ax.lines]
    ['train', 'test']
    """
    log = check_flag(log, "log")
    if isinstance(history, Mapping):
        if not history:
            raise ValueError("history is an empty mapping; need at least one curve.")
        curves = {str(key): _curve(value, f"history[{key!r}]") for key, value in history.items()}
    else:
        curves = {"_curve": _curve(history, "history")}
    if log:
        for name, values in curves.items():
            if (values[np.isfinite(values)] <= 0).any():
                where = "history" if name == "_curve" else f"history[{name!r}]"
                raise ValueError(
                    f"{where} has values <= 0, which a log scale cannot show; use log=False "
                    "(or plot the gap to the best value)."
                )
            _check_magnitude(values, "history" if name == "_curve" else f"history[{name!r}]", log)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(figsize=(6.0, 4.0))
    for name, values in curves.items():
        drawn = np.flatnonzero(np.isfinite(values))  # +inf entries are left out
        marker = "o" if drawn.size == 1 else None  # a line of one point would not show
        ax.plot(drawn, values[drawn], label=name, linewidth=1.8, marker=marker)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if log:
        ax.set_yscale("log")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(True, alpha=0.3)
    if isinstance(history, Mapping):
        ax.legend(frameon=False)
    return ax


# ------------------------------------------------------------------- small multiples
def plot_small_multiples(
    grid: GridWorld,
    arrays: Any,
    titles: Sequence[str] | None = None,
    *,
    ncols: int | None = None,
    log: bool = False,
    shared_scale: bool = True,
    cmap: Any = "viridis",
    label: str = "visits",
    suptitle: str | None = None,
    panel_inches: float = 2.6,
    dpi: float = DEFAULT_DPI,
) -> Figure:
    """A grid of visitation maps, e.g. ``D_t`` over time or visits at several temperatures.

    Parameters
    ----------
    grid : GridWorld
    arrays : array_like, shape (n_panels, n_states), or sequence of (n_states,) arrays
        E.g. ``forward_visitation(...).states[::5]``.
    titles : sequence of str, optional
        One per panel; default ``"0"``, ``"1"``, ...
    ncols : int, optional
        Panels per row; default about ``sqrt(n_panels)``, at most 6.
    log : bool, default False
        Logarithmic colour scale (:class:`~matplotlib.colors.LogNorm`).
    shared_scale : bool, default True
        One colour scale and one colorbar for all panels (so panels compare); otherwise a
        colorbar per panel.
    cmap : str or Colormap, default "viridis"
    label : str, default "visits"
        Colorbar label.
    suptitle : str, optional
        Figure title.
    panel_inches : float, default 2.6
        Size of the longer side of each panel, a finite real > 0.
    dpi : float, default 100
        Resolution, at least :data:`MIN_DPI` (10); the figure must stay within
        :data:`MAX_PIXELS_PER_SIDE` pixels a side (as :func:`new_axes`).

    Returns
    -------
    matplotlib.figure.Figure
        ``figure.axes[:n_panels]`` are the panels, each with its heatmap in ``images[0]``.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.plot import plot_small_multiples
    >>> grid = mg.load_map("classroom")
    >>> sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=8)
    >>> dist = mg.forward_visitation(grid.mdp, sol.policy).states
    >>> fig = plot_small_multiples(grid, dist[::2], [f"t = {t}" for t in range(0, 9, 2)])
    >>> [ax.get_title() for ax in fig.axes[:2]]
    ['t = 0', 't = 2']
    """
    grid = _check_grid(grid)
    log = check_flag(log, "log")
    shared_scale = check_flag(shared_scale, "shared_scale")
    cmap = _check_cmap(cmap)
    suptitle = check_name(suptitle, "suptitle")
    panel_inches = _check_positive(panel_inches, "panel_inches")
    dpi = _check_dpi(dpi)
    if isinstance(titles, str | bytes):
        raise TypeError(
            f"titles must be a sequence of str, one per panel, got a {type(titles).__name__} "
            f"({titles!r})."
        )
    if isinstance(arrays, np.ndarray) or not isinstance(arrays, Sequence):
        _refuse_booleans(arrays, "arrays", MSG_BOOLEAN_VALUES.format(name="arrays"))
        stack = as_float_array(arrays, "arrays")
        if stack.ndim == 1:
            stack = stack[None]
        panels = [_per_state(row, grid, f"arrays[{i}]") for i, row in enumerate(stack)]
    else:
        panels = [_per_state(row, grid, f"arrays[{i}]") for i, row in enumerate(arrays)]
    n_panels = len(panels)
    if n_panels == 0:
        raise ValueError("arrays is empty; need at least one panel.")
    for i, values in enumerate(panels):
        try:
            _check_visits(values)  # as plot_visitation: one inf broke every panel's scale
        except ValueError as error:
            raise ValueError(f"arrays[{i}]: {error}") from None
        _check_magnitude(values, f"arrays[{i}]", log=log)
    if titles is None:
        titles = [str(i) for i in range(n_panels)]
    titles = list(titles)
    if len(titles) != n_panels:
        raise ValueError(f"titles has {len(titles)} entries for {n_panels} panels.")
    if ncols is None:
        ncols = min(n_panels, 6, max(1, math.ceil(math.sqrt(n_panels))))
    ncols = int(check_scalar(ncols, "ncols", kind=(int, np.integer), min_value=1))
    ncols = min(ncols, n_panels)
    nrows = math.ceil(n_panels / ncols)
    n_rows, n_cols = grid.shape
    scale = panel_inches / max(n_rows, n_cols)
    width = ncols * max(1.2, n_cols * scale) + 1.2
    height = nrows * (max(1.2, n_rows * scale) + 0.35) + (0.4 if suptitle else 0.1)
    _check_pixels(
        width,
        height,
        dpi,
        "dpi",
        dpi,
        "; use a smaller panel_inches or dpi (or fewer panels)",
        what=f"panel_inches == {panel_inches!r} at dpi == {dpi!r}",
    )
    figure = Figure(figsize=(width, height), dpi=dpi, layout="compressed")
    axes = figure.subplots(nrows, ncols, squeeze=False).ravel()
    everything = np.concatenate(panels)
    shared = _visitation_norm(everything, log, None, None) if shared_scale else None
    images = []
    for ax, values, title in zip(axes, panels, titles, strict=False):
        norm = shared if shared is not None else _visitation_norm(values, log, None, None)
        image = _heatmap(ax, grid, values, ~(values > 0), norm=norm, cmap=cmap, label="visitation")
        _draw_walls(ax, grid)
        _setup_map_axes(ax, grid, ticks=False)
        ax.set_title(title, fontsize="medium")
        images.append(image)
        if shared is None:
            figure.colorbar(image, ax=ax, label=label, shrink=0.9)
    for ax in axes[n_panels:]:
        figure.delaxes(ax)
    if shared is not None:
        figure.colorbar(images[-1], ax=list(axes[:n_panels]), label=label, shrink=0.9)
    if suptitle:
        figure.suptitle(suptitle)
    return figure


# ---------------------------------------------------------------------------- saving
def save_figure(
    figure: Figure | Axes, path: str | os.PathLike[str], *, dpi: float | None = None
) -> Path:
    """Save a figure as PNG, SVG or PDF, atomically and byte-reproducibly.

    The same figure saved twice gives identical bytes (saving leaves the axes where they
    were; a figure with subfigures, from its second save on): the PNG carries no ``Software``
    entry, the SVG no date and fixed ids (``rcParams["svg.hashsalt"]``), the PDF no
    creation date.  The file is written to a temporary name in the same directory and
    renamed, so a failure leaves no partial file.

    Parameters
    ----------
    figure : Figure or Axes
        An Axes is saved with its figure.
    path : str or path-like
        Ending in ``.png``, ``.svg`` or ``.pdf`` (case-insensitive); its directory must exist.
    dpi : float, optional
        Resolution of a PNG (and of images embedded in SVG/PDF); default the figure's.  At
        least :data:`MIN_DPI` (10) for a PNG (any positive dpi for SVG and PDF, which size
        their fonts at 72 dpi), and the image (``figsize * dpi``) must stay within
        :data:`MAX_PIXELS_PER_SIDE` (65536) pixels a side and fit in memory.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        For an unsupported extension or a missing or read-only directory, or a ``dpi``
        outside its range (checked before rendering); for a figure matplotlib cannot draw
        (its ticks overflow, or a font is too small for the resolution).
    TypeError
        For a ``figure`` that is no Figure or Axes, or a ``dpi`` that is no real number.
    """
    figure = _as_figure(figure)
    path = check_output_path(path, SAVE_FORMATS)
    return write_bytes_atomic(path, figure_bytes(figure, path.suffix, dpi=dpi))


def _largest_dpi(figure: Figure) -> str:
    """The largest dpi at which ``figure`` fits :data:`MAX_PIXELS_PER_SIDE`, for messages."""
    side = float(max(figure.get_size_inches()))
    largest = MAX_PIXELS_PER_SIDE / side if side > 0 else math.inf
    return f"{math.floor(largest)}" if largest < 1e15 else f"{largest:.3g}"


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _as_figure(figure: Figure | Axes) -> Figure:
    """The Figure of a Figure or Axes (a ``TypeError`` for anything else)."""
    if isinstance(figure, Axes):
        figure = figure.figure
    if not isinstance(figure, Figure):
        raise TypeError(f"figure must be a matplotlib Figure or Axes, got {type(figure).__name__}.")
    return figure


def figure_bytes(figure: Figure | Axes, fmt: str, *, dpi: float | None = None) -> bytes:
    """The bytes :func:`save_figure` writes, for a format ``"png"``, ``"svg"`` or ``"pdf"``
    (a leading dot and any case are accepted), without writing a file.  ``dpi`` is checked
    as by :func:`save_figure`."""
    figure = _as_figure(figure)
    if not isinstance(fmt, str):
        raise TypeError(
            f"fmt must be a str ('png', 'svg' or 'pdf'), got {type(fmt).__name__} ({fmt!r})."
        )
    fmt = fmt.lower().lstrip(".")
    if fmt not in SAVE_FORMATS:
        raise ValueError(f"fmt == {fmt!r}, must be one of {sorted(SAVE_FORMATS)}.")
    width, height = (float(v) for v in figure.get_size_inches())
    if dpi is not None:
        if fmt == "png":
            dpi = _check_dpi(dpi)
        else:  # vector formats size their fonts at 72 dpi: any positive dpi will do
            dpi = check_scalar(dpi, "dpi", min_value=0.0, include_min=False)
        _check_pixels(
            width,
            height,
            dpi,
            "dpi",
            dpi,
            f"; use a dpi <= {_largest_dpi(figure)}",
            raster=fmt == "png",
        )
    else:
        own = float(figure.dpi)
        if fmt == "png" and own < MIN_DPI:  # vector formats size their fonts at 72 dpi
            raise ValueError(
                f"figure has dpi == {own:g}, below {MIN_DPI}, where fonts cannot be sized; "
                f"give dpi >= {MIN_DPI}."
            )
        _check_pixels(
            width,
            height,
            own,
            "figure",
            figure,
            f"; give a dpi <= {_largest_dpi(figure)}",
            what=f"figure at its dpi == {own:g}",
            raster=fmt == "png",
        )
    buffer = io.BytesIO()
    # The "compressed" layout starts from the axes' current positions, so every draw moved
    # them a little and a second save gave other bytes.  Saving leaves them as they were.
    positions = [
        (ax, ax.get_position(original=True).frozen(), ax.get_position().frozen())
        for ax in figure.axes
    ]
    try:
        with matplotlib.rc_context({"svg.hashsalt": SVG_HASH_SALT}), warnings.catch_warnings():
            # an overflow deep in matplotlib (log ticks many decades beyond the data on a
            # small axis) is an error naming the figure, not a warning and a broken image
            warnings.filterwarnings("error", "overflow encountered", RuntimeWarning)
            figure.savefig(
                buffer,
                format=fmt,
                dpi="figure" if dpi is None else dpi,
                metadata=SAVE_FORMATS[fmt],
            )
    except (RuntimeWarning, OverflowError, FloatingPointError) as error:
        raise ValueError(
            f"figure cannot be drawn: matplotlib overflowed ({error}); a log scale spanning "
            "very many decades on a small axis does this: give the figure more room, or "
            "limit the scale (vmin / vmax)."
        ) from None
    except RuntimeError as error:
        if "FT_" not in str(error):  # only FreeType's "invalid ppem": a font below a pixel
            raise
        raise ValueError(
            f"figure cannot be drawn at dpi == {dpi if dpi is not None else figure.dpi!r}: a "
            f"font is too small for that resolution ({_one_line(str(error))}); use a larger "
            "dpi or font size."
        ) from None
    finally:
        for ax, original, active in positions:
            ax._set_position(original, which="original")
            ax._set_position(active, which="active")
    return buffer.getvalue()
