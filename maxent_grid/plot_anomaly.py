"""Plots of anomaly scores, per-step surprise, k-sigma tests, diagnostics and forecasts.

The pictures of chapter Sec. 7.4, drawn from the results of :mod:`maxent_grid.anomaly`:

* :func:`plot_anomaly_scores`: demonstrations ranked by score (most anomalous first), with
  the detector's threshold;
* :func:`plot_step_surprise`: one path on the map, each step coloured by its surprise
  ``-log pi_t(a_t|s_t)``;
* :func:`plot_axis_deviations`: the per-axis ``z`` of each step with the ``+-k`` sigma band;
* :func:`plot_gradient_diagnostics`: the per-feature moment gap with its error bar, the
  significant features highlighted (the chapter's "plots of the elements of these
  gradients");
* :func:`plot_forecast`: the predicted future visitation after a prefix, with each
  candidate goal's posterior probability.

This module imports matplotlib (``import maxent_grid`` does not).  Figures are
:class:`matplotlib.figure.Figure` objects, never :mod:`matplotlib.pyplot`; every function
takes ``ax=None`` (a new Figure) or an Axes to draw into, and returns the Axes.  Map plots
use the coordinates of :mod:`maxent_grid.plot`: cell ``(row, col)`` is centred on ``x = col,
y = row``, row 0 at the top.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import numpy as np
from matplotlib import colors as mcolors
from matplotlib import patheffects
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import MaxNLocator

from ._validation import as_float_array, check_flag, check_scalar
from .anomaly import (
    AxisDeviations,
    GoalForecast,
    GradientDiagnostics,
    _check_labels,
    _reject_booleans,
)
from .grid import GridWorld
from .plot import (
    BACKGROUND_COLOR,
    MAX_PLOT_VALUE,
    _check_ax,
    _check_cmap,
    _check_limit,
    _check_magnitude,
    _check_positive,
    _draw_walls,
    _map_figsize,
    _setup_map_axes,
    new_axes,
    plot_map,
    plot_trajectories,
    plot_visitation,
)
from .trajectories import Trajectory, check_trajectory

__all__ = [
    "plot_anomaly_scores",
    "plot_step_surprise",
    "plot_axis_deviations",
    "plot_gradient_diagnostics",
    "plot_forecast",
    "NORMAL_COLOR",
    "ANOMALY_COLOR",
]

#: Colour of normal demonstrations / non-significant features.
NORMAL_COLOR = "#4c72b0"
#: Colour of anomalies / significant features / flagged steps.
ANOMALY_COLOR = "#c44e52"
#: Opacity of the terrain layer under a path in :func:`plot_step_surprise`.
MAP_ALPHA = 0.35

MSG_NOT_A_GRID = "grid must be a GridWorld, got {type}."


def _check_grid(grid: Any) -> GridWorld:
    if not isinstance(grid, GridWorld):
        raise TypeError(MSG_NOT_A_GRID.format(type=type(grid).__name__))
    return grid


def _check_type(value: Any, kind: type, name: str) -> Any:
    if not isinstance(value, kind):
        raise TypeError(f"{name} must be a {kind.__name__}, got {type(value).__name__}.")
    return value


# ---------------------------------------------------------------------- ranked scores
def plot_anomaly_scores(
    scores: Any,
    ax: Axes | None = None,
    *,
    is_anomaly: Any = None,
    offset: float | None = None,
    label: str = "score (log-likelihood)",
) -> Axes:
    """Bar chart of the demonstrations ranked by score, most anomalous (lowest) first.

    Parameters
    ----------
    scores : array_like, shape (n,)
        Higher = more normal, e.g. :func:`~maxent_grid.anomaly.anomaly_scores`; ``-inf``
        (probability 0) is drawn as a bar to the bottom of the axes, hatched.  Finite
        scores (and ``offset``) must lie within ``+-1e300`` (the axis overflows beyond).
    ax : matplotlib.axes.Axes, optional
    is_anomaly : array_like of bool, shape (n,), optional
        Known labels (booleans, or the numbers 0 and 1, as
        :func:`~maxent_grid.anomaly.anomaly_roc_auc` takes): anomalies in
        :data:`ANOMALY_COLOR`, normal ones in :data:`NORMAL_COLOR`, with a legend.
    offset : float, optional
        The detector's threshold (``AnomalyDetector.offset``), drawn as a dashed line.
    label : str, default "score (log-likelihood)"
        y-axis label.

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.containers[0]`` holds one bar per demonstration in rank order; bar ``i`` has
        the ``gid`` ``"demo <index>"`` of the demonstration it shows.

    Examples
    --------
    >>> from maxent_grid.plot_anomaly import plot_anomaly_scores
    >>> ax = plot_anomaly_scores([-2.0, -9.0, -3.0], is_anomaly=[False, True, False],
    ...                          offset=-5.0)
    >>> [bar.get_gid() for bar in ax.containers[0]]
    ['demo 1', 'demo 2', 'demo 0']
    """
    _reject_booleans(scores, "scores")
    values = as_float_array(scores, "scores")
    if values.ndim != 1 or values.size == 0:
        raise ValueError(f"scores has shape {values.shape}, expected a non-empty 1-D array.")
    if np.isnan(values).any() or np.isposinf(values).any():
        raise ValueError("scores must not contain NaN or +inf.")
    _check_magnitude(values, "scores")
    labels = None if is_anomaly is None else _check_labels(is_anomaly, values.shape)
    if offset is not None:
        if isinstance(offset, numbers.Real) and offset == -math.inf:
            offset = None  # every score is above a threshold of -inf: nothing to draw
        else:
            offset = _check_limit(offset, "offset")
    _check_ax(ax)
    if ax is None:
        ax = new_axes(figsize=(7.0, 4.0))
    order = np.argsort(values, kind="stable")
    ranked = values[order]
    finite = ranked[np.isfinite(ranked)]
    low = float(finite.min()) if finite.size else -1.0
    high = float(finite.max()) if finite.size else 0.0
    span = max(high - low, 1.0)
    bottom = low - 0.15 * span
    heights = np.where(np.isfinite(ranked), ranked, bottom)
    if labels is None:
        colours = [NORMAL_COLOR] * ranked.size
    else:
        colours = [ANOMALY_COLOR if labels[i] else NORMAL_COLOR for i in order]
    bars = ax.bar(np.arange(ranked.size), heights, width=0.85, color=colours, linewidth=0)
    for bar, index, value in zip(bars, order, ranked, strict=True):
        bar.set_gid(f"demo {int(index)}")
        if not np.isfinite(value):
            bar.set_hatch("//")
            bar.set_edgecolor("white")
    ax.axhline(0.0, color="black", linewidth=0.6)
    handles = []
    if labels is not None:
        handles += [
            Patch(facecolor=NORMAL_COLOR, label="normal"),
            Patch(facecolor=ANOMALY_COLOR, label="anomaly"),
        ]
    if offset is not None:
        ax.axhline(offset, color="black", linestyle="--", linewidth=1.2, label="threshold")
        handles.append(Line2D([], [], color="black", linestyle="--", label="threshold"))
    if not np.isfinite(ranked).all():
        handles.append(Patch(facecolor="white", edgecolor="0.3", hatch="//", label="-inf"))
    reach = [bottom, max(high, 0.0)] + ([] if offset is None else [offset])  # the line too
    ax.set_ylim(min(reach), max(reach) + 0.05 * span)
    ax.set_xlim(-0.6, ranked.size - 0.4)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("rank (most anomalous first)")
    ax.set_ylabel(label)
    ax.grid(True, axis="y", alpha=0.3)
    if handles:
        ax.legend(handles=handles, frameon=False, fontsize="small", loc="lower right")
    return ax


# --------------------------------------------------------------- surprise along the path
def plot_step_surprise(
    grid: GridWorld,
    trajectory: Trajectory,
    surprise: Any,
    ax: Axes | None = None,
    *,
    cmap: Any = "magma_r",
    vmax: float | None = None,
    linewidth: float = 4.0,
    colorbar: bool = True,
) -> Axes:
    """Draw one path on the map with each step coloured by its surprise.

    Parameters
    ----------
    grid : GridWorld
    trajectory : Trajectory
    surprise : array_like, shape (len(trajectory),)
        Per-step surprise ``-log pi_t(a_t|s_t)`` from
        :func:`~maxent_grid.anomaly.step_surprise` (any non-negative per-step values work,
        e.g. ``abs(z)`` of :func:`~maxent_grid.anomaly.axis_deviations`).  ``inf`` is drawn
        at the top of the colour scale; finite values must be at most ``1e300``.  Booleans
        are refused (``TypeError``).
    ax : matplotlib.axes.Axes, optional
        Draw on top of what is there; by default a new Figure with the map (terrain faded,
        walls, start and goal).
    cmap : str or Colormap, default "magma_r"
        Light for unsurprising steps, dark for surprising ones.
    vmax : float, optional
        Top of the colour scale, in ``(0, 1e300]`` (default: the largest finite surprise).
    linewidth : float, default 4.0
        Line width in points, a finite real > 0.
    colorbar : bool, default True

    Returns
    -------
    matplotlib.axes.Axes
        A :class:`~matplotlib.collections.LineCollection` labelled ``"surprise"`` with one
        segment per step (from the centre of ``s_t`` to that of ``s_{t+1}``), and a scatter
        of the cells where each step starts, coloured alike (a move blocked by a wall has a
        zero-length segment but shows as its dot).

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import step_surprise
    >>> from maxent_grid.plot_anomaly import plot_step_surprise
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> cost = grid.cost({"water": 5.0, "step_length": 1.0})
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> ax = plot_step_surprise(grid, wet, step_surprise(grid.mdp, cost, wet, horizon=4))
    >>> [c.get_label() for c in ax.collections if c.get_label() == "surprise"]
    ['surprise']
    """
    grid = _check_grid(grid)
    _check_type(trajectory, Trajectory, "trajectory")
    if trajectory.states.size and trajectory.states.max() >= grid.n_states:
        raise ValueError(
            f"trajectory visits state {int(trajectory.states.max())}, but the grid has "
            f"{grid.n_states} states."
        )
    check_trajectory(grid.mdp, trajectory)  # every step possible on this grid
    _reject_booleans(surprise, "surprise")  # as scores: True is no surprise of 1 nat
    values = as_float_array(surprise, "surprise")
    if values.shape != (len(trajectory),):
        raise ValueError(
            f"surprise has shape {values.shape}, expected ({len(trajectory)},) (one per step)."
        )
    if np.isnan(values).any() or (values < 0).any():
        raise ValueError("surprise must be non-negative (no NaN).")
    _check_magnitude(values, "surprise")
    colorbar = check_flag(colorbar, "colorbar")
    cmap = _check_cmap(cmap)
    linewidth = _check_positive(linewidth, "linewidth")
    finite = values[np.isfinite(values)]
    top = float(finite.max()) if finite.size else 1.0
    if vmax is not None:
        top = _check_limit(vmax, "vmax", min_value=0.0, include_min=False)
    norm = mcolors.Normalize(vmin=0.0, vmax=max(top, 1e-12))
    shown = np.where(np.isfinite(values), values, top)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(grid, figsize=_map_figsize(grid, extra=(2.0, 1.4)))
        ax.set_facecolor(BACKGROUND_COLOR)
        plot_map(grid, ax=ax, legend=False)  # terrain, walls, start and goal markers
        ax.images[-1].set_alpha(MAP_ALPHA)
        _draw_walls(ax, grid)
        ax.set_title("")
    cells = grid.state_cells[trajectory.states][:, ::-1].astype(float)  # (x, y) = (col, row)
    segments = np.stack([cells[:-1], cells[1:]], axis=1)
    lines = LineCollection(
        segments,
        cmap=cmap,
        norm=norm,
        linewidths=linewidth,
        capstyle="round",
        joinstyle="round",
        zorder=3,
        label="surprise",
    )
    lines.set_array(shown)
    lines.set_path_effects([patheffects.withStroke(linewidth=linewidth + 1.5, foreground="0.3")])
    ax.add_collection(lines)
    if len(trajectory):
        ax.scatter(
            cells[:-1, 0],
            cells[:-1, 1],
            c=shown,
            cmap=cmap,
            norm=norm,
            s=28,
            edgecolors="0.3",
            linewidths=0.6,
            zorder=4,
            label="step start",
        )
    _setup_map_axes(ax, grid)
    if colorbar:
        ax.figure.colorbar(lines, ax=ax, label="surprise  -log pi(a|s)  [nats]")
    return ax


# ---------------------------------------------------------------- per-axis deviations
def plot_axis_deviations(
    deviations: AxisDeviations,
    ax: Axes | None = None,
    *,
    trajectory: int = 0,
    k: float = 3.0,
) -> Axes:
    """The per-axis ``z`` of one demonstration's steps, with the ``+-k`` sigma band.

    Parameters
    ----------
    deviations : AxisDeviations
        From :func:`~maxent_grid.anomaly.axis_deviations`.
    ax : matplotlib.axes.Axes, optional
    trajectory : int, default 0
        Which demonstration of ``deviations`` to draw, in ``0..n_trajectories - 1``.
    k : float, default 3.0
        Half-width of the shaded band, in ``(0, 1e300]``; steps outside it are circled in
        :data:`ANOMALY_COLOR`.

    Returns
    -------
    matplotlib.axes.Axes
        Two lines (``ax.lines[0]`` rows, ``ax.lines[1]`` columns) of ``z`` against ``t``;
        ``inf`` is clipped to the edge of the axes.  The y axis is symmetric-log (linear
        within ``+-k``), so one huge deviation does not flatten the others.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import axis_deviations
    >>> from maxent_grid.plot_anomaly import plot_axis_deviations
    >>> grid = mg.GridWorld.from_text("S..\\n...\\n..G")
    >>> back = mg.Trajectory([0, 1, 0, 3], [1, 3, 2])
    >>> dev = axis_deviations(grid, grid.cost({"step_length": 1.0}), back, horizon=8,
    ...                       temperature=0.2)
    >>> ax = plot_axis_deviations(dev, k=2.5)
    >>> [line.get_label() for line in ax.lines[:2]]
    ['row', 'col']
    """
    _check_type(deviations, AxisDeviations, "deviations")
    trajectory = int(check_scalar(trajectory, "trajectory", kind=int))
    if not 0 <= trajectory < deviations.n_trajectories:
        raise ValueError(
            f"trajectory == {trajectory!r}, must lie in 0..{deviations.n_trajectories - 1} "
            f"(deviations holds {deviations.n_trajectories} demonstration(s))."
        )
    z = deviations.for_trajectory(trajectory)
    k = _check_limit(k, "k", min_value=0.0, include_min=False)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(figsize=(7.0, 3.6))
    t = np.arange(z.shape[0])
    finite = z[np.isfinite(z)]
    limit = max(k * 1.5, float(np.abs(finite).max()) * 1.5 if finite.size else 0.0)
    limit = min(limit, 1.5 * MAX_PLOT_VALUE)  # a z near float64's largest: 1.5 z overflows
    shown = np.clip(z, -limit, limit)
    ax.axhspan(-k, k, color="0.9", zorder=0, label=f"+-{k:g} sigma")
    for axis, (name, style) in enumerate(zip(deviations.axis_names, ("o-", "s-"), strict=True)):
        ax.plot(t, shown[:, axis], style, label=name, markersize=4, linewidth=1.4)
    ax.axhline(0.0, color="0.5", linewidth=0.8, zorder=1)
    flagged = np.abs(z) >= k
    if flagged.any():
        steps, axes_ = np.nonzero(flagged)
        ax.scatter(
            steps,
            shown[steps, axes_],
            s=140,
            facecolors="none",
            edgecolors=ANOMALY_COLOR,
            linewidths=1.8,
            zorder=5,
            label=f">= {k:g} sigma",
        )
    ax.set_ylim(-limit, limit)
    # linear inside the band, logarithmic outside: a move the model deems (nearly) certain
    # gives a huge z, which must not flatten the rest
    ax.set_yscale("symlog", linthresh=k, linscale=1.5)
    ax.set_xlabel("step t")
    ax.set_ylabel("z  (sigmas from the model's move)")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.legend(
        frameon=False, fontsize="small", ncols=4, loc="upper center", bbox_to_anchor=(0.5, 1.15)
    )
    return ax


# -------------------------------------------------------------- gradient diagnostics
def plot_gradient_diagnostics(
    diagnostics: GradientDiagnostics,
    ax: Axes | None = None,
    *,
    distribution: bool = False,
) -> Axes:
    """Horizontal bars of the per-feature moment gap with error bars; significant in red.

    Parameters
    ----------
    diagnostics : GradientDiagnostics
        From :func:`~maxent_grid.anomaly.gradient_diagnostics`.
    ax : matplotlib.axes.Axes, optional
    distribution : bool, default False
        Also draw each demonstration's gap ``phi(demo) - phi(sample)`` as faint jittered
        dots behind the bars (the distribution whose mean the bar shows).

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.containers[-1]`` (a :class:`~matplotlib.container.BarContainer`) holds one bar
        per feature (``mean``), top to bottom in feature order; its ``errorbar`` spans
        ``+- critical_value * standard_error`` with
        :attr:`~maxent_grid.anomaly.GradientDiagnostics.critical_value` the
        Bonferroni-corrected Student's t critical value the significance test uses, so a
        bar is significant exactly when its error bar does not cross 0.  (Where the test
        treats the standard error as 0, ``z`` is 0 or ``+-inf``: the bar is drawn at 0,
        respectively without an error bar.)
        Significant features are coloured :data:`ANOMALY_COLOR` and their tick labels end
        with ``" *"``.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import gradient_diagnostics
    >>> from maxent_grid.plot_anomaly import plot_gradient_diagnostics
    >>> grid = mg.GridWorld.from_text('''
    ...     S..
    ...     .w.
    ...     ..G
    ... ''', terrain_names={"w": "water"})
    >>> wet = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
    >>> dry = mg.Trajectory([0, 3, 6, 7, 8], [2, 2, 1, 1])
    >>> diag = gradient_diagnostics(grid.mdp, grid.cost({"water": 5.0, "step_length": 1.0}),
    ...                             grid.features, [wet, dry] * 5, horizon=4,
    ...                             feature_names=grid.feature_names)
    >>> ax = plot_gradient_diagnostics(diag)
    >>> [tick.get_text() for tick in ax.get_yticklabels()]
    ['terrain:free *', 'terrain:water *', 'step_length']
    """
    _check_type(diagnostics, GradientDiagnostics, "diagnostics")
    distribution = check_flag(distribution, "distribution")
    d = len(diagnostics.feature_names)
    _check_ax(ax)
    if ax is None:
        ax = new_axes(figsize=(7.0, 1.2 + 0.45 * d))
    # The critical value of the test itself (Student's t on N - 1 degrees of freedom,
    # Bonferroni over the features), not the normal one: with few demonstrations the
    # normal bars were too short and missed 0 for features the test did not flag.
    critical = diagnostics.critical_value
    z = np.asarray(diagnostics.z)
    significant = np.asarray(diagnostics.significant, dtype=bool)
    # Where the test rounded the standard error to 0, draw what it decided on: a gap of 0
    # (z == 0) or a gap with no error (z == +-inf).  At |z| == critical, where rounding
    # could put the end of a bar on the other side of 0 from the test's verdict, move it
    # to 0 (not significant) or just short of 0 (significant).
    means = np.where(z == 0.0, 0.0, diagnostics.mean)
    half_widths = np.where(np.isinf(z), 0.0, critical * np.asarray(diagnostics.standard_error))
    gap = np.abs(means)
    half_widths = np.where(~significant & (half_widths < gap), gap, half_widths)
    half_widths = np.where(significant & (half_widths >= gap), np.nextafter(gap, 0.0), half_widths)
    y = np.arange(d)
    colours = [ANOMALY_COLOR if s else NORMAL_COLOR for s in significant]
    if distribution:
        rng = np.random.default_rng(0)  # fixed jitter: reproducible figures
        n = diagnostics.differences.shape[0]
        for k in range(d):
            ax.scatter(
                diagnostics.differences[:, k],
                k + rng.uniform(-0.3, 0.3, size=n),
                s=6,
                color=colours[k],
                alpha=min(0.5, max(0.05, 20.0 / n)),
                linewidths=0,
                zorder=1,
            )
    ax.barh(
        y,
        means,
        height=0.6,
        color=colours,
        xerr=half_widths,
        error_kw={"ecolor": "black", "capsize": 3, "linewidth": 1.0},
        zorder=2,
    )
    ax.axvline(0.0, color="black", linewidth=0.8)
    ax.set_yticks(y)
    ax.set_yticklabels(
        [
            f"{n} *" if s else n
            for n, s in zip(diagnostics.feature_names, diagnostics.significant, strict=True)
        ]
    )
    for tick, significant in zip(ax.get_yticklabels(), diagnostics.significant, strict=True):
        if significant:
            tick.set_color(ANOMALY_COLOR)
    ax.invert_yaxis()
    ax.set_xlabel(
        f"mean of phi(demo) - phi(sample)  (error bars: {critical:.2f} std err, "
        f"t with {diagnostics.degrees_of_freedom} dof, alpha={diagnostics.alpha:g} Bonferroni)"
    )
    ax.grid(True, axis="x", alpha=0.3)
    return ax


# ------------------------------------------------------------------------- forecasts
def plot_forecast(
    grid: GridWorld,
    forecast: GoalForecast,
    ax: Axes | None = None,
    *,
    prefix: Trajectory | None = None,
    log: bool = False,
    cmap: Any = "viridis",
) -> Axes:
    """The forecast map: predicted future visits after a prefix, goals with their posterior.

    Parameters
    ----------
    grid : GridWorld
    forecast : GoalForecast
        From :func:`~maxent_grid.anomaly.forecast_visitation` on ``grid.mdp``.
    ax : matplotlib.axes.Axes, optional
    prefix : Trajectory, optional
        The observed prefix, drawn as a white line with a dark edge, ending in a dot.
    log : bool, default False
        Logarithmic colour scale.
    cmap : str or Colormap, default "viridis"

    Returns
    -------
    matplotlib.axes.Axes
        ``ax.images[0]`` holds ``grid.to_grid(forecast.future_visits)``; each candidate goal
        is a star with a text label ``"p=0.83"`` (its posterior) in ``ax.texts``, in the
        order of ``forecast.goals``.

    Examples
    --------
    >>> import maxent_grid as mg
    >>> from maxent_grid.anomaly import forecast_visitation
    >>> from maxent_grid.plot_anomaly import plot_forecast
    >>> grid = mg.GridWorld.from_text('''
    ...     ...
    ...     .S.
    ...     ...
    ... ''')
    >>> prefix = mg.Trajectory([4, 5], [1])
    >>> fc = forecast_visitation(grid.mdp, grid.cost({"step_length": 1.0}), prefix,
    ...                          [0, 2, 8], horizon=4)
    >>> ax = plot_forecast(grid, fc, prefix=prefix)
    >>> [text.get_text() for text in ax.texts]
    ['p=0.10', 'p=0.45', 'p=0.45']
    """
    grid = _check_grid(grid)
    _check_type(forecast, GoalForecast, "forecast")
    if forecast.future_visits.shape != (grid.n_states,):
        raise ValueError(
            f"forecast has {forecast.future_visits.shape[0]} states, but the grid has "
            f"{grid.n_states} (was it computed on grid.mdp with forecast_visitation?)."
        )
    if prefix is not None:
        _check_type(prefix, Trajectory, "prefix")
        if prefix.states.size and prefix.states.max() >= grid.n_states:
            raise ValueError(
                f"prefix visits state {int(prefix.states.max())}, but the grid has "
                f"{grid.n_states} states."
            )
        check_trajectory(grid.mdp, prefix, name="prefix")  # every step possible on the grid
    log = check_flag(log, "log")
    start = [] if prefix is None else [int(prefix.states[0])]
    ax = plot_visitation(
        grid,
        forecast.future_visits,
        ax=ax,
        log=log,
        cmap=cmap,
        label="predicted future visits",
        starts=start,
        goals=forecast.goals,
    )
    if prefix is not None:
        n_lines = len(ax.lines)
        plot_trajectories(grid, [prefix], ax=ax, color="white", alpha=1.0, linewidth=2.5)
        for line in ax.lines[n_lines:]:  # a dark edge: visible where nothing is predicted
            line.set_path_effects([patheffects.withStroke(linewidth=4.5, foreground="black")])
        last = grid.state_cells[prefix.states[-1]]
        ax.scatter([last[1]], [last[0]], s=40, c="white", edgecolors="black", zorder=5, label="now")
    outline = [patheffects.withStroke(linewidth=2.5, foreground="white")]
    for goal, probability in zip(forecast.goals, forecast.posterior, strict=True):
        row, col = grid.state_cells[goal]
        text = ax.annotate(
            f"p={probability:.2f}",
            (col, row),
            xytext=(0, 9),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize="small",
            fontweight="bold",
            zorder=6,
        )
        text.set_path_effects(outline)
    ax.set_title(f"forecast after {forecast.prefix_length} of {forecast.horizon} steps")
    return ax
