"""Tests of maxent_grid.plot: what is drawn, where, and with which scale."""

from __future__ import annotations

import subprocess
import sys

import matplotlib
import numpy as np
import pytest
from matplotlib import colors as mcolors
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.quiver import Quiver

import maxent_grid as mg
from maxent_grid import plot

CLASSROOM = mg.load_map("classroom")
FOUR_ROOMS = mg.load_map("four-rooms")


def image(ax, label):
    """The AxesImage with ``label`` (the plot module labels its layers)."""
    found = [im for im in ax.images if im.get_label() == label]
    assert len(found) == 1, [im.get_label() for im in ax.images]
    return found[0]


def quiver_of(ax) -> Quiver:
    found = [c for c in ax.collections if isinstance(c, Quiver)]
    assert len(found) == 1
    return found[0]


def visits_of(grid, horizon=None, temperature=1.0, **kwargs):
    horizon = horizon or 2 * sum(grid.shape)
    return mg.expected_visitation(
        grid.mdp,
        grid.cost({"step_length": 1.0}),
        horizon=horizon,
        temperature=temperature,
        **kwargs,
    ).states


def rendered_pixels(figure):
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())


def pixel_at(ax, pixels, row, col, offset=(0.0, 0.0)):
    """RGBA of the rendered pixel at the data point of cell (row, col) (+ offset in cells)."""
    x, y = ax.transData.transform((col + offset[1], row + offset[0]))
    height = pixels.shape[0]
    return pixels[int(height - y), int(x)]


# ------------------------------------------------------------------------ imports
def test_import_maxent_grid_does_not_import_matplotlib():
    code = "import maxent_grid, sys; assert 'matplotlib' not in sys.modules, 'imported'"
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_plot_module_does_not_import_pyplot():
    code = (
        "import sys, maxent_grid.plot as p, maxent_grid as mg\n"
        "g = mg.load_map('classroom')\n"
        "p.plot_visitation(g, g.mdp.initial); p.plot_map(g)\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_no_pyplot_figures_are_opened():
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    grid = CLASSROOM
    visits = visits_of(grid)
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=4)
    trajectories = mg.sample_trajectories(grid.mdp, sol, 3, rng=0)
    plot.plot_map(grid)
    plot.plot_cost(grid, grid.cost({"water": 2.0, "step_length": 1.0}))
    plot.plot_visitation(grid, visits, log=True)
    plot.plot_visitation_difference(grid, visits, grid.mdp.initial)
    plot.plot_policy(grid, sol)
    plot.plot_trajectories(grid, trajectories)
    plot.plot_learning_curve([3.0, 2.0, 1.0])
    plot.plot_small_multiples(grid, [visits, visits], ["a", "b"])
    assert plt.get_fignums() == before == []


def test_save_formats_match_io_formats():
    from maxent_grid._io import FIGURE_FORMATS

    assert tuple(plot.SAVE_FORMATS) == FIGURE_FORMATS


# -------------------------------------------------------------------- visitation
def test_visitation_image_is_the_masked_grid_of_values():
    grid = CLASSROOM
    visits = np.array(visits_of(grid))
    visits[3] = 0.0  # an unvisited cell is masked
    ax = plot.plot_visitation(grid, visits)
    data = image(ax, "visitation").get_array()
    assert isinstance(data, np.ma.MaskedArray)
    expected = grid.to_grid(visits)
    np.testing.assert_array_equal(data.mask, np.isnan(expected) | (expected == 0))
    np.testing.assert_array_equal(data.filled(np.nan)[~data.mask], expected[~data.mask])
    assert data.mask[tuple(grid.cell_of(3))]


def test_visitation_cells_at_their_row_col_with_row_zero_on_top():
    grid = FOUR_ROOMS
    ax = plot.plot_visitation(grid, visits_of(grid))
    n_rows, n_cols = grid.shape
    assert image(ax, "visitation").get_extent() == [-0.5, n_cols - 0.5, n_rows - 0.5, -0.5]
    assert ax.get_ylim() == (n_rows - 0.5, -0.5)  # inverted: row 0 at the top
    assert ax.get_xlim() == (-0.5, n_cols - 0.5)


def test_visitation_rendered_colours_match_cells():
    grid = CLASSROOM
    visits = visits_of(grid)
    ax = plot.plot_visitation(grid, visits, mark_endpoints=False)
    pixels = rendered_pixels(ax.figure)
    im = image(ax, "visitation")
    for state in range(grid.n_states):
        row, col = grid.cell_of(state)
        expected = np.array(im.cmap(im.norm(visits[state]), bytes=True))
        got = pixel_at(ax, pixels, row, col, offset=(0.25, 0.25))
        np.testing.assert_allclose(got, expected, atol=2)
    # A wall cell is drawn in the wall colour.
    wall = tuple(int(255 * v) for v in mcolors.to_rgb(plot.WALL_COLOR))
    np.testing.assert_allclose(pixel_at(ax, pixels, 0, 0)[:3], wall, atol=2)


def test_visitation_colour_limits_and_colorbar_label():
    grid = CLASSROOM
    visits = visits_of(grid)
    ax = plot.plot_visitation(grid, visits, label="visits per path")
    im = image(ax, "visitation")
    assert type(im.norm) is mcolors.Normalize
    assert im.norm.vmin == 0.0
    assert im.norm.vmax == pytest.approx(visits.max())
    assert im.colorbar is not None
    assert im.colorbar.ax.get_ylabel() == "visits per path"
    walls = image(ax, "walls").get_array()
    np.testing.assert_array_equal(~walls.mask, grid.walls)


def test_visitation_log_scale_uses_lognorm():
    grid = FOUR_ROOMS
    visits = visits_of(grid)
    ax = plot.plot_visitation(grid, visits, log=True)
    norm = image(ax, "visitation").norm
    assert isinstance(norm, mcolors.LogNorm)
    positive = visits[visits > 0]
    assert norm.vmin == pytest.approx(positive.min())
    assert norm.vmax == pytest.approx(positive.max())


def test_visitation_explicit_limits_and_given_axes():
    grid = CLASSROOM
    figure = Figure()
    ax = figure.add_subplot()
    out = plot.plot_visitation(grid, visits_of(grid), ax=ax, vmin=0.5, vmax=2.0)
    assert out is ax
    norm = image(ax, "visitation").norm
    assert (norm.vmin, norm.vmax) == (0.5, 2.0)


def test_visitation_marks_start_and_goal():
    grid = CLASSROOM
    ax = plot.plot_visitation(grid, visits_of(grid))
    markers = {c.get_label(): c.get_offsets() for c in ax.collections}
    row, col = grid.cell_of(int(grid.start_states[0]))
    np.testing.assert_array_equal(markers["start"], [[col, row]])
    row, col = grid.cell_of(int(grid.goal_states[0]))
    np.testing.assert_array_equal(markers["goal"], [[col, row]])
    ax = plot.plot_visitation(grid, visits_of(grid), starts=[4])
    markers = {c.get_label(): c.get_offsets() for c in ax.collections}
    np.testing.assert_array_equal(markers["start"], [grid.cell_of(4)[::-1]])


def test_visitation_accepts_expected_visitation_result():
    grid = CLASSROOM
    result = mg.expected_visitation(grid.mdp, grid.cost({"step_length": 1.0}), horizon=10)
    ax = plot.plot_visitation(grid, result)
    np.testing.assert_allclose(image(ax, "visitation").get_array().max(), result.states.max())


@pytest.mark.parametrize(
    ("visits", "match"),
    [
        (np.ones(3), r"visits has shape \(3,\), expected \(21,\)"),
        (np.full(21, np.nan), "visits contains NaN"),
    ],
)
def test_visitation_bad_input(visits, match):
    with pytest.raises(ValueError, match=match):
        plot.plot_visitation(CLASSROOM, visits)


@pytest.mark.parametrize(
    "visits",
    [
        np.ones(21, dtype=bool),
        [True] * 21,
        [1.0] * 20 + [True],  # one bool among numbers
        np.ma.masked_invalid(np.zeros(21, dtype=bool)),
    ],
)
def test_visitation_refuses_booleans(visits):
    """A mask was drawn as visits 0 and 1."""
    match = r"^visits holds booleans; values per state are numbers, not a mask"
    with pytest.raises(TypeError, match=match):
        plot.plot_visitation(CLASSROOM, visits)


def test_every_per_state_plot_refuses_booleans():
    mask = np.ones(CLASSROOM.n_states, dtype=bool)
    visits = visits_of(CLASSROOM)
    with pytest.raises(TypeError, match=r"^demo_visits holds booleans; values per state"):
        plot.plot_visitation_difference(CLASSROOM, mask, visits)
    with pytest.raises(TypeError, match=r"^model_visits holds booleans; values per state"):
        plot.plot_visitation_difference(CLASSROOM, visits, mask)
    with pytest.raises(TypeError, match=r"^arrays holds booleans; values per state"):
        plot.plot_small_multiples(CLASSROOM, np.stack([mask, mask]))
    with pytest.raises(TypeError, match=r"^arrays\[1\] holds booleans; values per state"):
        plot.plot_small_multiples(CLASSROOM, [visits, mask])
    with pytest.raises(TypeError, match=r"^cost holds booleans; a cost is a number"):
        plot.plot_cost(CLASSROOM, mask)


def test_grid_must_be_a_gridworld():
    with pytest.raises(TypeError, match="grid must be a GridWorld"):
        plot.plot_visitation(np.zeros((3, 3)), np.ones(9))


def test_visitation_difference_is_centred_at_zero():
    grid = FOUR_ROOMS
    model = visits_of(grid)
    demo = visits_of(grid, temperature=0.0)
    ax = plot.plot_visitation_difference(grid, demo, model)
    im = image(ax, "difference")
    assert isinstance(im.norm, mcolors.TwoSlopeNorm)
    assert im.norm.vcenter == 0.0
    limit = np.abs(demo - model).max()
    assert im.norm.vmin == pytest.approx(-limit)
    assert im.norm.vmax == pytest.approx(limit)
    assert im.norm(0.0) == pytest.approx(0.5)
    data = im.get_array()
    expected = grid.to_grid(demo - model)
    np.testing.assert_allclose(data.filled(np.nan), expected, equal_nan=True)
    assert im.colorbar.ax.get_ylabel() == "demo - model visits"


def test_visitation_difference_of_equal_arrays_has_a_valid_scale():
    grid = CLASSROOM
    visits = visits_of(grid)
    ax = plot.plot_visitation_difference(grid, visits, visits, limit=2.0)
    norm = image(ax, "difference").norm
    assert (norm.vmin, norm.vcenter, norm.vmax) == (-2.0, 0.0, 2.0)


# ------------------------------------------------------------------------ policies
@pytest.mark.parametrize("connectivity", [4, 8])
def test_policy_arrows_follow_the_argmax_action(connectivity):
    grid = FOUR_ROOMS.with_options(connectivity=connectivity)
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=30, temperature=0.5)
    ax = plot.plot_policy(grid, sol.policy[0])
    quiver = quiver_of(ax)
    live = np.flatnonzero(~grid.mdp.terminal & (sol.policy[0].sum(axis=1) > 0))
    assert quiver.N == live.size
    best = np.argmax(sol.policy[0][live], axis=1)
    moves = np.array(grid.actions)
    np.testing.assert_array_equal(quiver.X, grid.state_cells[live, 1])
    np.testing.assert_array_equal(quiver.Y, grid.state_cells[live, 0])
    np.testing.assert_array_equal(quiver.U, moves[best, 1])
    np.testing.assert_array_equal(quiver.V, -moves[best, 0])
    assert quiver.angles == "uv"  # screen directions: V > 0 is up on the page (row - 1)


def test_policy_time_varying_uses_t():
    grid = mg.GridWorld.from_text("S...G")
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=6, temperature=0.0)
    policy = np.array(sol.policy)
    policy[3, :, :] = 0.0
    policy[3, :4, 3] = 1.0  # at t = 3 every live state moves left
    quiver = quiver_of(plot.plot_policy(grid, policy, t=3))
    np.testing.assert_array_equal(quiver.U, [-1, -1, -1, -1])
    quiver = quiver_of(plot.plot_policy(grid, sol, t=0))
    np.testing.assert_array_equal(quiver.U, [1, 1, 1, 1])
    with pytest.raises(ValueError, match="t == 6"):
        plot.plot_policy(grid, policy, t=6)


def test_policy_skips_terminal_and_stride_thins_arrows():
    grid = FOUR_ROOMS
    uniform = np.full((grid.n_states, grid.n_actions), 1.0 / grid.n_actions)
    quiver = quiver_of(plot.plot_policy(grid, uniform))
    assert quiver.N == grid.n_states - len(grid.goal_states)
    quiver = quiver_of(plot.plot_policy(grid, uniform, stride=2))
    assert np.all(quiver.X % 2 == 0) and np.all(quiver.Y % 2 == 0)
    assert quiver.N < grid.n_states / 3


def test_policy_bad_shape():
    with pytest.raises(ValueError, match="policy has shape"):
        plot.plot_policy(CLASSROOM, np.ones((3, 4)))


# -------------------------------------------------------------------- trajectories
def test_trajectories_are_lines_through_cell_centres():
    grid = FOUR_ROOMS
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=40, temperature=1.0)
    trajectories = mg.sample_trajectories(grid.mdp, sol, 5, rng=1)
    ax = plot.plot_trajectories(grid, trajectories)
    assert len(ax.lines) == 5
    for line, trajectory in zip(ax.lines, trajectories, strict=True):
        cells = grid.state_cells[trajectory.states]
        np.testing.assert_array_equal(line.get_xdata(), cells[:, 1])
        np.testing.assert_array_equal(line.get_ydata(), cells[:, 0])


def test_trajectories_on_a_given_axes_and_single_trajectory():
    grid = mg.GridWorld.from_text("S.G")
    ax = plot.plot_map(grid)
    n_before = len(ax.lines)
    plot.plot_trajectories(grid, mg.Trajectory([0, 1, 2], [1, 1]), ax=ax, alpha=0.5)
    assert len(ax.lines) == n_before + 1
    assert ax.lines[-1].get_alpha() == 0.5


def test_trajectories_bad_input():
    with pytest.raises(ValueError, match="visits state 9"):
        plot.plot_trajectories(mg.GridWorld.from_text("S.G"), [mg.Trajectory([0, 9], [1])])
    with pytest.raises(TypeError, match="trajectories"):
        plot.plot_trajectories(CLASSROOM, "not a trajectory")


# --------------------------------------------------------------------------- maps
def test_map_colours_walls_terrain_start_and_goal():
    grid = CLASSROOM
    ax = plot.plot_map(grid)
    rgb = np.asarray(image(ax, "map").get_array())
    assert rgb.shape == grid.shape + (3,)

    def colours(mask):
        return np.unique(rgb[mask], axis=0)

    np.testing.assert_allclose(colours(grid.walls), [mcolors.to_rgb(plot.WALL_COLOR)])
    water = grid.cells == "w"
    np.testing.assert_allclose(colours(water), [np.array([40, 90, 200]) / 255])  # PNG palette
    free = np.isin(grid.cells, [".", "S", "G"])
    np.testing.assert_allclose(colours(free), [[1.0, 1.0, 1.0]])
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert legend == ["free", "water", "wall", "start", "goal"]


def test_map_with_unpalettised_terrain_letter():
    grid = mg.load_map("cliff")
    ax = plot.plot_map(grid)
    assert "cliff" in [text.get_text() for text in ax.get_legend().get_texts()]


# --------------------------------------------------------------------------- costs
def test_cost_min_and_mean_over_actions():
    grid = CLASSROOM.with_options(connectivity=8)
    cost = grid.cost({"water": 2.0, "step_length": 1.0})
    ax = plot.plot_cost(grid, cost)
    im = image(ax, "cost")
    np.testing.assert_allclose(im.get_array().filled(np.nan), grid.to_grid(cost.min(axis=1)))
    assert im.colorbar.ax.get_ylabel() == "cost (min over actions)"
    ax = plot.plot_cost(grid, cost, reduce="mean")
    im = image(ax, "cost")
    np.testing.assert_allclose(im.get_array().filled(np.nan), grid.to_grid(cost.mean(axis=1)))
    assert (im.norm.vmin, im.norm.vmax) == pytest.approx(
        (cost.mean(axis=1).min(), cost.mean(axis=1).max())
    )
    with pytest.raises(ValueError, match="reduce == 'max'"):
        plot.plot_cost(grid, cost, reduce="max")


def test_cost_state_cost_with_forbidden_cells():
    grid = CLASSROOM
    cost = np.ones(grid.n_states)
    cost[2] = np.inf
    ax = plot.plot_cost(grid, cost)
    assert image(ax, "cost").get_array().mask[grid.cell_of(2)]
    forbidden = image(ax, "forbidden").get_array()
    assert (~forbidden.mask).sum() == 1 and not forbidden.mask[grid.cell_of(2)]
    assert image(ax, "cost").colorbar.ax.get_ylabel() == "cost"
    with pytest.raises(ValueError, match="NaN"):
        plot.plot_cost(grid, np.full(grid.n_states, np.nan))


# ---------------------------------------------------------------- learning curves
def test_learning_curve_sequence_and_mapping():
    ax = plot.plot_learning_curve([3.0, 2.0, 1.5, 1.2])
    assert len(ax.lines) == 1
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [0, 1, 2, 3])
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), [3.0, 2.0, 1.5, 1.2])
    assert ax.get_legend() is None
    ax = plot.plot_learning_curve({"loss": [2.0, 1.0], "gap": [0.5, 0.1, 0.05]}, log=True)
    assert [line.get_label() for line in ax.lines] == ["loss", "gap"]
    assert [t.get_text() for t in ax.get_legend().get_texts()] == ["loss", "gap"]
    assert ax.get_yscale() == "log"


@pytest.mark.parametrize("history", [[], {}, "abc", [[1.0, 2.0]]])
def test_learning_curve_bad_input(history):
    with pytest.raises((ValueError, TypeError), match="history"):
        plot.plot_learning_curve(history)


# ---------------------------------------------------------------- small multiples
def test_small_multiples_share_one_scale():
    grid = CLASSROOM
    sol = mg.soft_value_iteration(grid.mdp, grid.cost({"step_length": 1.0}), horizon=8)
    dist = mg.forward_visitation(grid.mdp, sol.policy).states
    titles = [f"t = {t}" for t in range(0, 9, 2)]
    figure = plot.plot_small_multiples(grid, dist[::2], titles, ncols=3)
    assert isinstance(figure, Figure)
    panels = [ax for ax in figure.axes if ax.images]
    assert len(panels) == 5
    assert [ax.get_title() for ax in panels] == titles
    norms = {id(image(ax, "visitation").norm) for ax in panels}
    assert len(norms) == 1
    norm = image(panels[0], "visitation").norm
    assert norm.vmax == pytest.approx(dist[::2].max())
    for ax, row in zip(panels, dist[::2], strict=True):
        data = image(ax, "visitation").get_array()
        expected = grid.to_grid(row)
        np.testing.assert_array_equal(data.mask, np.isnan(expected) | (expected == 0))
    colorbars = [ax for ax in figure.axes if ax.get_ylabel() == "visits"]
    assert len(colorbars) == 1


def test_small_multiples_separate_scales_and_log():
    grid = CLASSROOM
    visits = visits_of(grid)
    figure = plot.plot_small_multiples(
        grid, [visits, 2 * visits], ["x", "2x"], shared_scale=False, log=True
    )
    panels = [ax for ax in figure.axes if ax.images]
    vmax = [image(ax, "visitation").norm.vmax for ax in panels]
    assert vmax == pytest.approx([visits.max(), 2 * visits.max()])
    assert all(isinstance(image(ax, "visitation").norm, mcolors.LogNorm) for ax in panels)
    with pytest.raises(ValueError, match="titles has 1 entries for 2 panels"):
        plot.plot_small_multiples(grid, [visits, visits], ["only one"])


# -------------------------------------------------------------------------- saving
@pytest.mark.parametrize("suffix", ["png", "svg", "pdf"])
def test_save_figure_is_reproducible_and_atomic(tmp_path, suffix):
    grid = CLASSROOM
    first, second = tmp_path / f"a.{suffix}", tmp_path / f"b.{suffix}"
    for path in (first, second):
        ax = plot.plot_visitation(grid, visits_of(grid), log=True)
        plot.plot_policy(grid, np.full((grid.n_states, 4), 0.25), ax=ax)
        assert plot.save_figure(ax, path) == path
    assert first.read_bytes() == second.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == [first.name, second.name]


@pytest.mark.parametrize("suffix", ["png", "svg"])
def test_the_same_figure_saved_again_gives_the_same_bytes(suffix):
    """The compressed layout moved the axes at every draw: the second save of one figure
    differed from the first (26617 pixels of a plot_visitation)."""
    visits = visits_of(CLASSROOM)
    figures = [
        plot.plot_visitation(CLASSROOM, visits).figure,
        plot.plot_map(CLASSROOM).figure,
        plot.plot_small_multiples(CLASSROOM, [visits, 2 * visits]),
    ]
    for figure in figures:
        saves = [plot.figure_bytes(figure, suffix) for _ in range(3)]
        assert saves[0] == saves[1] == saves[2]


def test_save_figure_png_pixel_size_and_dpi(tmp_path):
    from PIL import Image

    ax = plot.new_axes(CLASSROOM, figsize=(4.0, 3.0), dpi=50)
    plot.plot_map(CLASSROOM, ax=ax)
    plot.save_figure(ax.figure, tmp_path / "map.png")
    with Image.open(tmp_path / "map.png") as png:
        assert png.size == (200, 150)
    plot.save_figure(ax.figure, tmp_path / "map4k.png", dpi=960)
    with Image.open(tmp_path / "map4k.png") as png:
        assert png.size == (3840, 2880)


def test_save_figure_bad_paths(tmp_path):
    ax = plot.plot_learning_curve([1.0, 0.5])
    with pytest.raises(ValueError, match=r"unsupported extension '\.jpg'"):
        plot.save_figure(ax, tmp_path / "curve.jpg")
    with pytest.raises(ValueError, match="does not exist"):
        plot.save_figure(ax, tmp_path / "missing" / "curve.png")
    assert list(tmp_path.iterdir()) == []


def test_failed_save_leaves_no_file(tmp_path, monkeypatch):
    ax = plot.plot_learning_curve([1.0, 0.5])

    def boom(*args, **kwargs):
        raise RuntimeError("renderer failed")

    monkeypatch.setattr(ax.figure, "savefig", boom)
    with pytest.raises(RuntimeError):
        plot.save_figure(ax, tmp_path / "curve.png")
    assert list(tmp_path.iterdir()) == []


def test_large_map_renders_quickly(tmp_path):
    import time

    grid = mg.load_map("terrain-512")
    visits = np.random.default_rng(0).random(grid.n_states)
    start = time.perf_counter()
    ax = plot.plot_visitation(grid, visits, log=True)
    plot.save_figure(ax, tmp_path / "big.png")
    elapsed = time.perf_counter() - start
    assert len(ax.images) == 2  # data and walls: one image each, no per-cell patches
    assert elapsed < 10.0


def test_save_figure_leaves_rcparams_untouched(tmp_path):
    salt = matplotlib.rcParams["svg.hashsalt"]
    plot.save_figure(plot.plot_learning_curve([1.0, 0.5]), tmp_path / "curve.svg")
    assert matplotlib.rcParams["svg.hashsalt"] == salt


@pytest.mark.parametrize(
    ("visits", "match"),
    [
        ([1.0, -1.0, 0.0, 0.0], r"visits is negative at state\(s\) \[1\]"),
        ([1.0, np.inf, 0.0, 0.0], r"visits is infinite at state\(s\) \[1\]"),
    ],
)
def test_plot_visitation_rejects_negative_or_infinite_visits(visits, match):
    """Both used to be drawn blank, as if never visited."""
    grid = mg.GridWorld.from_text("S\n.\n.\nG")
    with pytest.raises(ValueError, match=match):
        plot.plot_visitation(grid, visits)
    ax = plot.plot_visitation(grid, [1.0, -1e-15, 0.0, 0.0])  # rounding passes
    assert np.ma.is_masked(image(ax, "visitation").get_array()[1, 0])


def test_a_map_one_cell_wide_gets_one_tick_per_cell():
    """A locator put ticks at -0.4, 0.0 and 0.4 on an axis one cell wide."""
    grid = mg.GridWorld.from_text("S\n.\n.\nG")
    ax = plot.plot_visitation(grid, np.ones(4))
    assert list(ax.get_xticks()) == [0] and list(ax.get_yticks()) == [0, 1, 2, 3]


def test_learning_curve_leaves_out_plus_inf_evaluations():
    """fit_laplace's loss_history records +inf at trial weights outside the Laplace domain:
    those points are left out and their neighbours joined (drawn as given, the line broke
    at every inf and a lone finite point between two of them vanished)."""
    ax = plot.plot_learning_curve({"loss": [5.0, np.inf, 4.0, np.inf, 3.0], "gap": [1.0, 0.5]})
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [0, 2, 4])
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), [5.0, 4.0, 3.0])
    np.testing.assert_array_equal(ax.lines[1].get_xdata(), [0, 1])
    ax = plot.plot_learning_curve([2.0, np.inf, 1.0], log=True)
    assert ax.get_yscale() == "log" and np.isfinite(ax.get_ylim()).all()
    plot.figure_bytes(ax, ".png")  # renders
    # a curve left with one point (or of one evaluation) is a marker: a line would not show
    ax = plot.plot_learning_curve({"loss": [np.inf, 2.0, np.inf], "one": [3.0], "two": [1, 2]})
    assert [line.get_marker() for line in ax.lines] == ["o", "o", "None"]
    np.testing.assert_array_equal(ax.lines[0].get_xdata(), [1])


@pytest.mark.parametrize(
    ("history", "error", "match"),
    [
        ([3.0, -np.inf, 1.0], ValueError, r"^history contains -inf \(first at index 1\); a"),
        ({"loss": [np.inf, np.inf]}, ValueError, r"^history\['loss'\] has no finite value"),
        ([np.inf], ValueError, r"^history has no finite value to plot \(all 1 entries"),
        ([True, False], TypeError, r"^history holds booleans; a curve is a sequence of numbers"),
        (np.ones(3, dtype=bool), TypeError, r"^history holds booleans"),
        ({"gap": [1.0, np.nan]}, ValueError, r"^history\['gap'\] contains NaN"),
    ],
)
def test_learning_curve_refuses_minus_inf_nan_booleans_and_all_inf(history, error, match):
    with pytest.raises(error, match=match):
        plot.plot_learning_curve(history)


def test_log_learning_curve_rejects_values_it_cannot_show():
    with pytest.raises(ValueError, match=r"history\['gap'\] has values <= 0, which a log"):
        plot.plot_learning_curve({"gap": [3.0, 1.0, -1.0]}, log=True)
    assert plot.plot_learning_curve([3.0, 1.0, 0.5], log=True).get_yscale() == "log"


def test_colour_limits_are_the_callers_or_an_error():
    """vmin=0.8, vmax=0.2 used to be drawn on 0.8..1.8, and NaN or inf limits broke it."""
    visits = visits_of(CLASSROOM)
    ax = plot.plot_visitation(CLASSROOM, visits, vmin=0.1, vmax=0.5)
    norm = image(ax, "visitation").norm
    assert (norm.vmin, norm.vmax) == (0.1, 0.5)
    for kwargs, match in [
        (dict(vmin=0.8, vmax=0.2), "vmin must be below vmax"),
        (dict(vmin=np.nan), "vmin == nan, must be finite"),
        (dict(vmax=np.inf), "vmax == inf, must be finite"),
        (dict(vmin=10 * visits.max()), "is not below the largest value"),
        (dict(vmax=-1.0, log=True), "vmax == -1.0, must be > 0 with log=True"),
    ]:
        with pytest.raises(ValueError, match=match):
            plot.plot_visitation(CLASSROOM, visits, **kwargs)


def test_small_multiples_check_their_panels_like_plot_visitation():
    visits = visits_of(CLASSROOM)
    bad = visits.copy()
    bad[3] = np.inf
    with pytest.raises(ValueError, match=r"arrays\[1\]: visits is infinite at state\(s\) \[3\]"):
        plot.plot_small_multiples(CLASSROOM, [visits, bad])
    with pytest.raises(ValueError, match=r"arrays\[0\]: visits is negative"):
        plot.plot_small_multiples(CLASSROOM, [-visits, visits])


def test_plots_reject_impossible_paths_bad_policies_nan_curves_and_non_axes():
    grid = mg.GridWorld.from_text("S..\n...\n..G")
    jump = mg.Trajectory([0, 1, 2, 3], [1, 1, 1])  # (0, 2) -> (1, 0) is no move
    with pytest.raises(ValueError, match=r"trajectories\[0\]: step 2 moves from state 2 to 3"):
        plot.plot_trajectories(grid, [jump])
    policy = np.full((grid.n_states, 4), 0.25)
    policy[0] = [-0.25, 0.5, 0.5, 0.25]
    with pytest.raises(ValueError, match=r"policy\[0, 0\] == -0\.25: policy entries are"):
        plot.plot_policy(grid, policy)
    with pytest.raises(ValueError, match=r"contains NaN \(first at index 1\)"):
        plot.plot_learning_curve([1.0, np.nan, 0.5])
    with pytest.raises(TypeError, match="ax must be a matplotlib Axes or None, got str"):
        plot.plot_map(grid, ax="x")
