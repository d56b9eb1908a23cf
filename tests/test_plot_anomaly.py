"""Tests of maxent_grid.plot_anomaly: what each plot draws, where, and that it renders.

Every plot function returns the Axes it drew into (a new Figure-backed Axes with
``ax=None``, never pyplot), draws the data it is given in documented artists (bar heights,
segment coordinates, colour arrays, texts), renders with Agg without a warning, and rejects
bad input with an error that names the argument.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

import maxent_grid as mg
from maxent_grid import anomaly as an
from maxent_grid import plot_anomaly as pa

GRID = mg.GridWorld.from_text(
    """
    S....
    .ww..
    .ww..
    ....G
    """,
    terrain_names={"w": "water"},
)
COST = GRID.cost({"water": 4.0, "step_length": 1.0})
HORIZON = 10
TERMINAL_COST = np.where(GRID.mdp.terminal, 0.0, 10.0)
KWARGS = dict(horizon=HORIZON, temperature=0.5, terminal_cost=TERMINAL_COST)


def path(cells):
    states = [GRID.state_of(r, c) for r, c in cells]
    return mg.Trajectory(states, mg.infer_actions(GRID.mdp, states))


DRY = path([(0, 0), (0, 1), (0, 2), (0, 3), (0, 4), (1, 4), (2, 4), (3, 4)])
WET = path([(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (3, 2), (3, 3), (3, 4)])


def render(ax):
    canvas = FigureCanvasAgg(ax.figure)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())


def new_ax():
    return Figure().add_subplot()


# ------------------------------------------------------------------------------ scores
def test_scores_are_ranked_most_anomalous_first():
    scores = np.array([-2.0, -9.0, -np.inf, -3.0, -1.0])
    labels = np.array([False, True, True, False, False])
    ax = pa.plot_anomaly_scores(scores, is_anomaly=labels, offset=-5.0)
    assert isinstance(ax, Axes) and isinstance(ax.figure, Figure)
    bars = list(ax.containers[0])
    assert [b.get_gid() for b in bars] == ["demo 2", "demo 1", "demo 3", "demo 0", "demo 4"]
    heights = [b.get_height() for b in bars]
    assert heights[1:] == [-9.0, -3.0, -2.0, -1.0]
    assert heights[0] < -9.0 and bars[0].get_hatch() == "//"  # -inf reaches the bottom
    assert heights[0] >= ax.get_ylim()[0]
    anomaly = mcolors.to_rgba(pa.ANOMALY_COLOR)
    normal = mcolors.to_rgba(pa.NORMAL_COLOR)
    assert [b.get_facecolor() for b in bars] == [anomaly, anomaly, normal, normal, normal]
    threshold = [line for line in ax.lines if line.get_linestyle() == "--"]
    assert len(threshold) == 1 and threshold[0].get_ydata()[0] == -5.0
    labels_in_legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels_in_legend == ["normal", "anomaly", "threshold", "-inf"]
    render(ax)


def test_scores_plot_draws_into_a_given_axes_and_without_labels():
    ax = new_ax()
    out = pa.plot_anomaly_scores(
        an.anomaly_scores(GRID.mdp, COST, [DRY, WET, DRY], **KWARGS), ax=ax
    )
    assert out is ax
    assert len(ax.containers[0]) == 3
    assert ax.get_legend() is None
    render(ax)


# ------------------------------------------------------------------------------ surprise
def test_surprise_is_drawn_along_the_path():
    surprise = an.step_surprise(GRID.mdp, COST, WET, **KWARGS)
    ax = pa.plot_step_surprise(GRID, WET, surprise)
    lines = [c for c in ax.collections if isinstance(c, LineCollection)]
    assert len(lines) == 1 and lines[0].get_label() == "surprise"
    segments = lines[0].get_segments()
    assert len(segments) == len(WET)
    cells = GRID.state_cells[WET.states]
    for t, segment in enumerate(segments):
        np.testing.assert_array_equal(segment, [cells[t, ::-1], cells[t + 1, ::-1]])
    np.testing.assert_allclose(lines[0].get_array(), surprise)
    assert lines[0].norm.vmin == 0.0 and lines[0].norm.vmax == pytest.approx(surprise.max())
    # the faded map is drawn underneath, and a colorbar beside
    assert ax.images[0].get_alpha() == pa.MAP_ALPHA
    assert len(ax.figure.axes) == 2
    render(ax)


def test_surprise_clips_inf_to_the_top_of_the_scale_and_accepts_an_axes():
    surprise = np.array([0.5, np.inf, 0.0, 1.0, 2.0, 0.1, 0.2])
    ax = new_ax()
    out = pa.plot_step_surprise(GRID, WET, surprise, ax=ax, vmax=3.0, colorbar=False)
    assert out is ax
    shown = ax.collections[0].get_array()
    assert shown[1] == 3.0 and np.isfinite(shown).all()
    assert len(ax.figure.axes) == 1
    render(ax)


# ---------------------------------------------------------------------- axis deviations
def test_axis_deviations_plot_shows_z_and_flags():
    back = path([(0, 0), (0, 1), (0, 2), (0, 1), (0, 2), (0, 3), (0, 4), (1, 4)])
    dev = an.axis_deviations(GRID, COST, [DRY, back], **KWARGS)
    ax = pa.plot_axis_deviations(dev, trajectory=1, k=3.0)
    z = dev.for_trajectory(1)
    row, col = ax.lines[0], ax.lines[1]
    assert (row.get_label(), col.get_label()) == ("row", "col")
    limit = ax.get_ylim()[1]
    np.testing.assert_allclose(col.get_ydata(), np.clip(z[:, 1], -limit, limit))
    assert ax.get_yscale() == "symlog"
    circles = [c for c in ax.collections if c.get_label() == ">= 3 sigma"]
    assert len(circles) == 1
    assert len(circles[0].get_offsets()) == int((np.abs(z) >= 3.0).sum()) > 0
    render(ax)
    with pytest.raises(ValueError, match="trajectory == 2"):
        pa.plot_axis_deviations(dev, trajectory=2)


# ------------------------------------------------------------------------ diagnostics
def test_diagnostics_bars_name_the_significant_features():
    diag = an.gradient_diagnostics(
        GRID.mdp,
        COST,
        GRID.features,
        [WET, DRY] * 6,
        feature_names=GRID.feature_names,
        **KWARGS,
    )
    ax = pa.plot_gradient_diagnostics(diag, distribution=True)
    container = ax.containers[-1]
    bars = list(container)
    np.testing.assert_allclose([b.get_width() for b in bars], diag.mean)
    ticks = [t.get_text() for t in ax.get_yticklabels()]
    assert ticks == [
        f"{n} *" if s else n for n, s in zip(diag.feature_names, diag.significant, strict=True)
    ]
    assert any(t.endswith("*") for t in ticks)
    colours = [mcolors.to_hex(b.get_facecolor()) for b in bars]
    assert colours == [pa.ANOMALY_COLOR if s else pa.NORMAL_COLOR for s in diag.significant]
    # error bars: +- t_crit * se around each mean, t on N - 1 degrees of freedom as the test
    error = container.errorbar
    assert error is not None
    segments = error.lines[2][0].get_segments()
    from scipy import stats

    critical = stats.t.isf(diag.alpha / (2 * len(diag.mean)), len(diag.differences) - 1)
    for k, segment in enumerate(segments):
        np.testing.assert_allclose(
            sorted(segment[:, 0]),
            [
                diag.mean[k] - critical * diag.standard_error[k],
                diag.mean[k] + critical * diag.standard_error[k],
            ],
        )
    # a significant feature's error bar does not cross 0
    for k in np.flatnonzero(diag.significant):
        low, high = sorted(segments[k][:, 0])
        assert low > 0 or high < 0
    assert len(ax.collections) >= len(diag.mean)  # the per-demonstration dots
    render(ax)


def _error_bar_crosses_zero(ax):
    """Per bar of ``ax.containers[-1]``: does its error bar contain 0 (ends included)?"""
    segments = ax.containers[-1].errorbar.lines[2][0].get_segments()
    return [bool(min(seg[:, 0]) <= 0.0 <= max(seg[:, 0])) for seg in segments]


SMALL = mg.GridWorld.from_text("S..\n.w.\n..G", terrain_names={"w": "water"})
SMALL_WET = mg.Trajectory([0, 1, 4, 5, 8], [1, 2, 1, 2])
SMALL_DRY = mg.Trajectory([0, 3, 6, 7, 8], [2, 2, 1, 1])


@pytest.mark.parametrize("alpha", [0.05, 0.2])
@pytest.mark.parametrize(
    ("n_wet", "n_dry"), [(1, 1), (2, 1), (3, 1), (4, 1), (3, 2), (6, 2), (9, 3), (20, 4), (5, 5)]
)
def test_a_bar_is_significant_exactly_when_its_error_bar_misses_zero(n_wet, n_dry, alpha):
    """The bars used the normal critical value and the test Student's t: with 3 wet and 1
    dry path (N = 4) the water bar missed 0 although p = 0.079 was not significant."""
    diag = an.gradient_diagnostics(
        SMALL.mdp,
        SMALL.cost({"water": 1.0, "step_length": 1.0}),
        SMALL.features,
        [SMALL_WET] * n_wet + [SMALL_DRY] * n_dry,
        horizon=4,
        alpha=alpha,
        feature_names=SMALL.feature_names,
    )
    ax = pa.plot_gradient_diagnostics(diag)
    crosses = _error_bar_crosses_zero(ax)
    assert crosses == [not s for s in diag.significant]
    np.testing.assert_allclose([b.get_width() for b in ax.containers[-1]], diag.mean, atol=1e-12)
    assert f"t with {n_wet + n_dry - 1} dof" in ax.get_xlabel()


def _diagnostics(mean, standard_error, z, significant, n=5):
    d = len(mean)
    return an.GradientDiagnostics(
        differences=np.zeros((n, d)),
        mean=np.asarray(mean, dtype=float),
        standard_error=np.asarray(standard_error, dtype=float),
        z=np.asarray(z, dtype=float),
        p_value=np.where(significant, 0.0, 1.0),
        significant=np.asarray(significant),
        feature_names=tuple(f"f{k}" for k in range(d)),
        alpha=0.05,
        method="exact",
        temperature=1.0,
    )


def test_the_promise_holds_where_the_test_rounds_the_error_to_zero_and_at_the_boundary():
    """A gap the test rounded to 0 (z == 0) must not show a bar beside 0, a gap with no
    error (z == inf) no error bar across 0, and |z| == critical no contradiction."""
    critical = _diagnostics([0.0] * 5, [1.0] * 5, [0.0] * 5, [False] * 5).critical_value
    above = np.nextafter(critical, np.inf)
    diag = _diagnostics(
        mean=[3e-16, 2e-9, critical, -above, 0.0],
        standard_error=[1e-17, 1.5e-9, 1.0, 1.0, 0.0],
        z=[0.0, np.inf, critical, -above, 0.0],
        significant=[False, True, True, False, False],
    )
    ax = pa.plot_gradient_diagnostics(diag)
    assert _error_bar_crosses_zero(ax) == [not s for s in diag.significant]
    assert ax.containers[-1][0].get_width() == 0.0  # the gap the test rounded to 0


# --------------------------------------------------------------------------- forecast
def test_forecast_map_shows_visits_goals_and_posteriors():
    goals = [GRID.state_of(3, 4), GRID.state_of(0, 4), GRID.state_of(3, 0)]
    prefix = mg.Trajectory(DRY.states[:3], DRY.actions[:2])
    fc = an.forecast_visitation(GRID.mdp, COST, prefix, goals, horizon=HORIZON, temperature=0.5)
    ax = pa.plot_forecast(GRID, fc, prefix=prefix, log=True)
    data = ax.images[0].get_array()
    expected = GRID.to_grid(fc.future_visits)
    visited = np.isfinite(expected) & (expected > 0)
    np.testing.assert_allclose(data[visited], expected[visited])
    assert type(ax.images[0].norm).__name__ == "LogNorm"
    assert [t.get_text() for t in ax.texts] == [f"p={p:.2f}" for p in fc.posterior]
    positions = [t.xy for t in ax.texts]
    assert positions == [tuple(GRID.state_cells[g][::-1]) for g in goals]
    prefix_lines = [line for line in ax.lines if mcolors.to_hex(line.get_color()) == "#ffffff"]
    assert len(prefix_lines) == 1
    np.testing.assert_array_equal(prefix_lines[0].get_xdata(), GRID.state_cells[prefix.states, 1])
    assert ax.get_title() == f"forecast after 2 of {HORIZON} steps"
    render(ax)


def test_forecast_plot_checks_the_grid_matches():
    other = mg.GridWorld.from_text("S..\n..G")
    fc = an.forecast_visitation(
        other.mdp, other.cost({"step_length": 1.0}), mg.Trajectory([0], []), [5], horizon=4
    )
    with pytest.raises(ValueError, match="forecast has 6 states, but the grid has"):
        pa.plot_forecast(GRID, fc)
    ax = pa.plot_forecast(other, fc, ax=new_ax())
    assert isinstance(ax, Axes)


# -------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: pa.plot_anomaly_scores([]), ValueError, "scores has shape"),
        (lambda: pa.plot_anomaly_scores([np.nan]), ValueError, "NaN"),
        (
            lambda: pa.plot_anomaly_scores([1.0], is_anomaly=[True, False]),
            ValueError,
            "is_anomaly has shape",
        ),
        (lambda: pa.plot_anomaly_scores([1.0], offset=np.nan), ValueError, "offset == nan"),
        (
            lambda: pa.plot_step_surprise(GRID.mdp, WET, np.zeros(7)),
            TypeError,
            "grid must be a GridWorld",
        ),
        (
            lambda: pa.plot_step_surprise(GRID, [WET], np.zeros(7)),
            TypeError,
            "trajectory must be a Trajectory",
        ),
        (
            lambda: pa.plot_step_surprise(GRID, WET, np.zeros(3)),
            ValueError,
            r"surprise has shape \(3,\), expected \(7,\)",
        ),
        (lambda: pa.plot_step_surprise(GRID, WET, -np.ones(7)), ValueError, "non-negative"),
        (
            lambda: pa.plot_step_surprise(GRID, WET, np.ones(7, dtype=bool)),
            TypeError,
            "^surprise must hold numbers, got booleans",
        ),
        (
            lambda: pa.plot_step_surprise(GRID, WET, [True] + [0.5] * 6),
            TypeError,
            "^surprise must hold numbers, got booleans",
        ),
        (lambda: pa.plot_axis_deviations("dev"), TypeError, "deviations must be a"),
        (lambda: pa.plot_gradient_diagnostics(None), TypeError, "diagnostics must be a"),
        (lambda: pa.plot_forecast(GRID, None), TypeError, "forecast must be a GoalForecast"),
        (
            lambda: pa.plot_anomaly_scores([-1.0, -2.0], is_anomaly=["no", "no"]),
            ValueError,
            r"is_anomaly must be a boolean mask \(or 0/1 values\), got 'no'",
        ),
        (
            lambda: pa.plot_anomaly_scores([-1.0, -2.0], is_anomaly=[2, 0]),
            ValueError,
            r"is_anomaly must be a boolean mask \(or 0/1 values\), got 2",
        ),
        (
            lambda: pa.plot_anomaly_scores([-1.0, -2.0], is_anomaly=[np.nan, 0.0]),
            ValueError,
            r"is_anomaly must be a boolean mask \(or 0/1 values\), got nan",
        ),
        (
            lambda: pa.plot_anomaly_scores([True, False]),
            TypeError,
            "scores must hold numbers, got booleans",
        ),
        (
            lambda: pa.plot_step_surprise(GRID, WET, np.zeros(7), colorbar="no"),
            TypeError,
            "colorbar must be True or False, got 'no'",
        ),
        (
            lambda: pa.plot_gradient_diagnostics(
                an.gradient_diagnostics(GRID.mdp, COST, GRID.features, [WET, DRY], **KWARGS),
                distribution="False",
            ),
            TypeError,
            "distribution must be True or False, got 'False'",
        ),
        (
            lambda: pa.plot_forecast(
                GRID,
                an.forecast_visitation(
                    GRID.mdp, COST, mg.Trajectory([0], []), [GRID.state_of(3, 4)], horizon=HORIZON
                ),
                log=2,
            ),
            TypeError,
            "log must be True or False, got 2",
        ),
    ],
)
def test_bad_input_names_the_argument(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_no_pyplot_and_no_matplotlib_on_import():
    code = (
        "import sys\n"
        "import maxent_grid, maxent_grid.anomaly\n"
        "assert 'matplotlib' not in sys.modules\n"
        "import maxent_grid.plot_anomaly as pa\n"
        "ax = pa.plot_anomaly_scores([-1.0, -2.0])\n"
        "print('matplotlib.pyplot' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_step_surprise_plot_rejects_an_impossible_path():
    """A path jumping across the map used to be drawn without complaint."""
    far = GRID.state_of(3, 4)
    with pytest.raises(ValueError, match="trajectory"):
        pa.plot_step_surprise(GRID, mg.Trajectory([0, far], [1]), np.zeros(1))


def test_forecast_prefix_has_a_dark_edge():
    """A white line alone vanished over cells with no predicted visits (white)."""
    prefix = mg.Trajectory([0, 1, 2], [1, 1])
    goals = [GRID.state_of(3, 4), GRID.state_of(0, 4)]
    fc = an.forecast_visitation(GRID.mdp, COST, prefix, goals, horizon=HORIZON)
    ax = pa.plot_forecast(GRID, fc, prefix=prefix)
    edged = [line for line in ax.lines if line.get_path_effects()]
    assert edged and all(line.get_color() == "white" for line in edged)


@pytest.mark.parametrize(
    "labels", [[False, True, False], [0, 1, 0], [0.0, 1.0, 0.0], np.array([0, 1, 0], np.int8)]
)
def test_anomaly_labels_as_anomaly_roc_auc_takes_them(labels):
    """Labels were cast with astype(bool): "no", 2 and NaN drew anomalies."""
    ax = pa.plot_anomaly_scores([-2.0, -9.0, -3.0], is_anomaly=labels)
    colours = {bar.get_gid(): mcolors.to_hex(bar.get_facecolor()) for bar in ax.containers[0]}
    assert colours == {
        "demo 0": pa.NORMAL_COLOR,
        "demo 1": pa.ANOMALY_COLOR,
        "demo 2": pa.NORMAL_COLOR,
    }


def test_the_threshold_line_is_always_inside_the_plot():
    """With positive scores below it, the dashed line was drawn outside the y-limits."""
    ax = pa.plot_anomaly_scores([2.0, 9.0, 3.0], offset=12.0)
    low, high = ax.get_ylim()
    line = [line for line in ax.lines if line.get_linestyle() == "--"][0]
    assert low < line.get_ydata()[0] == 12.0 < high
