"""GridWorld: the text legend, state numbering, actions, slip model, features and map I/O.

What this file proves:

* ``from_text`` reads the legend (``#`` wall, ``.`` free, ``S`` start, ``G`` goal, letters
  terrain), numbers the non-wall cells in row-major order, and ``state_of`` / ``cell_of`` /
  ``to_grid`` convert between cells and states (with clear errors for walls and off-grid
  cells);
* the action order is the documented clockwise order, moves into walls or off the grid stay
  put, and diagonal moves cannot cut a wall corner unless ``cut_corners=True``;
* the transitions of random maps equal an independent reference built here cell by cell,
  for 4- and 8-connectivity, with and without slip; with ``connectivity=4, slip=2/3`` they
  equal FrozenLake's slippery dynamics;
* goals are terminal, the initial distribution is uniform over the ``S`` cells (or over the
  non-goal cells), features are one-hot terrain plus ``step_length``, and ``cost()`` takes a
  dict or an array of weights;
* ``text``, ``with_options`` and ``to_image`` / ``from_image`` round-trip, ``from_image``
  names an unknown pixel, and a failed ``to_image`` leaves no file;
* ``make_random_map`` is reproducible, has exactly one start and one goal, and always joins
  them by a 4-connected free path (checked by an independent BFS).
"""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest
from PIL import Image

import maxent_grid as mg
from maxent_grid.grid import ACTION_NAMES_4, ACTION_NAMES_8, DEFAULT_PALETTE

LEGEND_MAP = """
    S.#w
    .g#.
    w..G
"""

# ------------------------------------------------------------------ reference model


def reference_move(cells: np.ndarray, row: int, col: int, move, cut_corners: bool):
    """The cell reached by ``move`` from ``(row, col)``, written independently of grid.py."""
    n_rows, n_cols = cells.shape
    d_row, d_col = move

    def free(r: int, c: int) -> bool:
        return 0 <= r < n_rows and 0 <= c < n_cols and cells[r, c] != "#"

    r, c = row + d_row, col + d_col
    if not free(r, c):
        return row, col
    if (
        d_row
        and d_col
        and not cut_corners
        and not (free(row + d_row, col) and free(row, col + d_col))
    ):
        return row, col
    return r, c


def reference_dense(cells: np.ndarray, connectivity: int, slip: float, cut_corners: bool):
    """Dense ``P[s, a, s']`` of the documented slip model, with goal rows zeroed."""
    moves = mg.ACTIONS_4 if connectivity == 4 else mg.ACTIONS_8
    n_moves = len(moves)
    free_cells = [
        (r, c) for r in range(cells.shape[0]) for c in range(cells.shape[1]) if cells[r, c] != "#"
    ]
    index = {cell: s for s, cell in enumerate(free_cells)}
    P = np.zeros((len(free_cells), n_moves, len(free_cells)))
    for s, (r, c) in enumerate(free_cells):
        if cells[r, c] == "G":
            continue
        for a in range(n_moves):
            outcomes = [
                (a, 1.0 - slip),
                ((a - 1) % n_moves, slip / 2),
                ((a + 1) % n_moves, slip / 2),
            ]
            for b, p in outcomes:
                P[s, a, index[reference_move(cells, r, c, moves[b], cut_corners)]] += p
    return P


def live_dense(grid: mg.GridWorld) -> np.ndarray:
    dense = grid.mdp.to_dense()
    dense[grid.mdp.terminal] = 0.0
    return dense


def bfs_reachable(cells: np.ndarray, start: tuple[int, int]) -> set[tuple[int, int]]:
    """Cells reachable from ``start`` by 4-connected moves over non-wall cells."""
    n_rows, n_cols = cells.shape
    seen = {start}
    queue = deque([start])
    while queue:
        r, c = queue.popleft()
        for dr, dc in ((-1, 0), (0, 1), (1, 0), (0, -1)):
            nxt = (r + dr, c + dc)
            if (
                0 <= nxt[0] < n_rows
                and 0 <= nxt[1] < n_cols
                and cells[nxt] != "#"
                and nxt not in seen
            ):
                seen.add(nxt)
                queue.append(nxt)
    return seen


@pytest.fixture
def legend_grid() -> mg.GridWorld:
    return mg.GridWorld.from_text(LEGEND_MAP, terrain_names={"w": "water", "g": "grass"})


def open_grid(size: int = 5, **options) -> mg.GridWorld:
    return mg.GridWorld.from_text("\n".join(["." * size] * size), **options)


# ------------------------------------------------------------------------- legend


def test_legend_walls_starts_goals_and_terrain(legend_grid):
    grid = legend_grid
    assert grid.shape == (3, 4)
    assert grid.n_states == 10
    np.testing.assert_array_equal(grid.walls, [[0, 0, 1, 0], [0, 0, 1, 0], [0, 0, 0, 0]])
    assert grid.start_states.tolist() == [grid.state_of(0, 0)]
    assert grid.goal_states.tolist() == [grid.state_of(2, 3)]
    assert grid.terrain_chars == (".", "g", "w")  # free first, then the letters sorted
    assert grid.terrain_names == ("free", "grass", "water")
    assert grid.feature_names == ("terrain:free", "terrain:grass", "terrain:water", "step_length")
    # S and G cells are free floor; letters are their terrain.
    terrain_of = {grid.cell_of(s): grid.terrain_names[grid.terrain[s]] for s in range(10)}
    assert terrain_of[(0, 0)] == "free"
    assert terrain_of[(2, 3)] == "free"
    assert terrain_of[(0, 3)] == "water"
    assert terrain_of[(1, 1)] == "grass"
    assert terrain_of[(2, 0)] == "water"


def test_unnamed_terrain_letters_use_default_names_or_the_letter_itself():
    grid = mg.GridWorld.from_text("Sw\nxG")
    assert grid.terrain_names == ("free", "water", "x")
    assert grid.feature_names[-1] == "step_length"


def test_terrain_names_can_rename_free_floor():
    grid = mg.GridWorld.from_text("S.G", terrain_names={".": "floor"})
    assert grid.feature_names == ("terrain:floor", "step_length")


def test_text_map_ignores_indentation_and_surrounding_blank_lines():
    grid = mg.GridWorld.from_text("\n\n      S.\n      .G   \n\n")
    assert grid.text == "S.\n.G"


# ------------------------------------------------------------------ states and cells


def test_states_are_non_wall_cells_in_row_major_order(legend_grid):
    grid = legend_grid
    expected = [(r, c) for r in range(3) for c in range(4) if LEGEND_MAP.split()[r][c] != "#"]
    assert [tuple(cell) for cell in grid.state_cells.tolist()] == expected
    assert (grid.state_index[grid.walls] == -1).all()
    assert grid.state_index[~grid.walls].tolist() == list(range(grid.n_states))


def test_state_of_and_cell_of_round_trip(legend_grid):
    grid = legend_grid
    for s in range(grid.n_states):
        row, col = grid.cell_of(s)
        assert isinstance(row, int) and isinstance(col, int)
        assert grid.state_of(row, col) == s
    states = np.arange(grid.n_states)
    cells = grid.cell_of(states)
    assert cells.shape == (grid.n_states, 2)
    np.testing.assert_array_equal(grid.state_of(cells[:, 0], cells[:, 1]), states)
    assert grid.state_of(np.int64(2), np.int32(3)) == grid.n_states - 1


@pytest.mark.parametrize(
    ("row", "col", "match"),
    [
        (0, 2, r"cell \(0, 2\) is a wall"),
        (1, 2, r"cell \(1, 2\) is a wall"),
        (-1, 0, r"cell \(-1, 0\) is off the 3x4 grid"),
        (3, 0, r"cell \(3, 0\) is off the 3x4 grid"),
        (0, 4, r"cell \(0, 4\) is off the 3x4 grid"),
        ([0, 0], [1, 2], r"cell \(0, 2\) is a wall"),
        ([0, 5], [1, 1], r"cell \(5, 1\) is off"),
    ],
)
def test_state_of_rejects_walls_and_off_grid_cells(legend_grid, row, col, match):
    with pytest.raises(ValueError, match=match):
        legend_grid.state_of(row, col)


@pytest.mark.parametrize("state", [-1, 10, [0, 10]])
def test_cell_of_rejects_out_of_range_states(legend_grid, state):
    with pytest.raises(ValueError, match=r"out of range 0\.\.9"):
        legend_grid.cell_of(state)


def test_cell_and_state_conversions_reject_non_integers(legend_grid):
    with pytest.raises(TypeError, match="integer"):
        legend_grid.state_of(0.0, 1)
    with pytest.raises(TypeError, match="integer"):
        legend_grid.cell_of(1.5)


def test_to_grid_puts_nan_at_walls(legend_grid):
    grid = legend_grid
    values = np.arange(grid.n_states, dtype=float)
    image = grid.to_grid(values)
    assert image.shape == grid.shape
    assert np.isnan(image[grid.walls]).all()
    np.testing.assert_array_equal(image[~grid.walls], values)
    for s in range(grid.n_states):
        assert image[grid.cell_of(s)] == s


def test_to_grid_keeps_trailing_axes_and_custom_fill(legend_grid):
    grid = legend_grid
    per_action = np.ones((grid.n_states, grid.n_actions))
    image = grid.to_grid(per_action, fill=-1.0)
    assert image.shape == (*grid.shape, grid.n_actions)
    assert (image[grid.walls] == -1.0).all()
    with pytest.raises(ValueError, match=r"values has shape \(9,\)"):
        grid.to_grid(np.zeros(9))


# ------------------------------------------------------------------------- features


@pytest.mark.parametrize("connectivity", [4, 8])
def test_features_are_one_hot_terrain_then_step_length(legend_grid, connectivity):
    grid = legend_grid.with_options(connectivity=connectivity)
    n_terrain = len(grid.terrain_names)
    assert grid.features.shape == (grid.n_states, connectivity, n_terrain + 1)
    assert grid.features.dtype == np.float64
    one_hot = grid.features[:, :, :n_terrain]
    assert set(np.unique(one_hot).tolist()) == {0.0, 1.0}
    np.testing.assert_array_equal(one_hot.sum(axis=2), 1.0)
    np.testing.assert_array_equal(
        one_hot.argmax(axis=2), np.repeat(grid.terrain[:, None], connectivity, 1)
    )
    expected_length = [np.hypot(dr, dc) for dr, dc in grid.actions]
    np.testing.assert_allclose(
        grid.features[:, :, -1], np.broadcast_to(expected_length, (grid.n_states, connectivity))
    )
    if connectivity == 8:
        np.testing.assert_allclose(grid.features[0, :, -1], [1, np.sqrt(2)] * 4)
    else:
        np.testing.assert_array_equal(grid.features[0, :, -1], [1.0] * 4)
    assert not grid.features.flags.writeable


# -------------------------------------------------------------------------- actions


def test_action_order_is_clockwise_from_up():
    assert mg.ACTIONS_4 == ((-1, 0), (0, 1), (1, 0), (0, -1))
    assert ACTION_NAMES_4 == ("up", "right", "down", "left")
    assert mg.ACTIONS_8 == ((-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1))
    assert ACTION_NAMES_8 == (
        "up",
        "up-right",
        "right",
        "down-right",
        "down",
        "down-left",
        "left",
        "up-left",
    )
    assert open_grid(3).actions == mg.ACTIONS_4
    assert open_grid(3, connectivity=8).action_names == ACTION_NAMES_8


@pytest.mark.parametrize("connectivity", [4, 8])
def test_each_action_moves_by_its_offset_from_the_centre(connectivity):
    grid = open_grid(3, connectivity=connectivity)
    centre = grid.state_of(1, 1)
    for a, (dr, dc) in enumerate(grid.actions):
        assert grid.mdp.transition_probability(centre, a, grid.state_of(1 + dr, 1 + dc)) == 1.0


def test_moves_off_the_grid_or_into_walls_stay_put():
    grid = mg.GridWorld.from_text("""
        .#.
        ...
    """)
    top_left = grid.state_of(0, 0)
    up, right, down, left = range(4)
    for action in (up, left, right):  # off the top, off the left, into the wall
        assert grid.mdp.transition_probability(top_left, action, top_left) == 1.0
    assert grid.mdp.transition_probability(top_left, down, grid.state_of(1, 0)) == 1.0
    below_wall = grid.state_of(1, 1)
    assert grid.mdp.transition_probability(below_wall, up, below_wall) == 1.0


def test_diagonal_moves_cannot_cut_wall_corners_by_default():
    #  #.
    #  ..   from (1, 0), up-right to (0, 1) passes the wall corner at (0, 0)
    text = "#.\n.."
    up_right, up_left = 1, 7
    blocked = mg.GridWorld.from_text(text, connectivity=8)
    here, there = blocked.state_of(1, 0), blocked.state_of(0, 1)
    assert blocked.mdp.transition_probability(here, up_right, here) == 1.0
    allowed = mg.GridWorld.from_text(text, connectivity=8, cut_corners=True)
    assert allowed.cut_corners
    assert allowed.mdp.transition_probability(here, up_right, there) == 1.0
    # A diagonal into the wall itself is blocked either way.
    corner = allowed.state_of(1, 1)
    assert allowed.mdp.transition_probability(corner, up_left, corner) == 1.0


def test_diagonal_moves_between_free_cells_are_allowed():
    grid = open_grid(3, connectivity=8)
    down_left = 5
    assert (
        grid.mdp.transition_probability(grid.state_of(0, 2), down_left, grid.state_of(1, 1)) == 1.0
    )


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("slip", [0.0, 0.3])
@pytest.mark.parametrize("cut_corners", [False, True])
def test_transitions_match_an_independent_reference_on_random_maps(
    seed, connectivity, slip, cut_corners
):
    grid = mg.make_random_map(
        (7, 9), rng=seed, wall_density=0.35, connectivity=connectivity, slip=slip
    ).with_options(cut_corners=cut_corners)
    expected = reference_dense(np.asarray(grid.cells), connectivity, slip, cut_corners)
    np.testing.assert_allclose(live_dense(grid), expected, rtol=0, atol=1e-15)
    live = ~grid.mdp.terminal
    np.testing.assert_allclose(grid.mdp.to_dense()[live].sum(axis=2), 1.0, rtol=0, atol=1e-12)
    assert grid.mdp.is_deterministic == (slip == 0.0)


# ----------------------------------------------------------------------- slip model


@pytest.mark.parametrize("slip", [0.1, 0.5, 0.9])
def test_slip_moves_sideways_with_half_the_slip_each_way_4_connected(slip):
    grid = open_grid(5, slip=slip)
    centre = grid.state_of(2, 2)
    row = grid.mdp.to_dense()[centre, 0]  # intend "up"
    assert row[grid.state_of(1, 2)] == pytest.approx(1 - slip)
    assert row[grid.state_of(2, 3)] == pytest.approx(slip / 2)  # right
    assert row[grid.state_of(2, 1)] == pytest.approx(slip / 2)  # left
    assert row[grid.state_of(3, 2)] == 0.0  # never backwards
    assert row.sum() == pytest.approx(1.0)


def test_slip_veers_45_degrees_with_8_connectivity():
    slip = 0.4
    grid = open_grid(5, connectivity=8, slip=slip)
    centre = grid.state_of(2, 2)
    up_right = grid.mdp.to_dense()[centre, 1]
    assert up_right[grid.state_of(1, 3)] == pytest.approx(1 - slip)
    assert up_right[grid.state_of(1, 2)] == pytest.approx(slip / 2)  # up
    assert up_right[grid.state_of(2, 3)] == pytest.approx(slip / 2)  # right
    up = grid.mdp.to_dense()[centre, 0]
    assert up[grid.state_of(1, 1)] == pytest.approx(slip / 2)  # up-left
    assert up[grid.state_of(1, 3)] == pytest.approx(slip / 2)  # up-right


def test_blocked_slip_moves_stay_put_and_obey_the_corner_rule():
    slip = 0.4
    right = 2
    corridor = mg.GridWorld.from_text("S..", slip=slip)
    row = corridor.mdp.to_dense()[0, 1]  # intend "right": both sideways slips are off-grid
    np.testing.assert_allclose(row, [slip, 1 - slip, 0.0])

    text = "#..\n..."
    blocked = mg.GridWorld.from_text(text, connectivity=8, slip=slip)
    here = blocked.state_of(1, 0)
    row = blocked.mdp.to_dense()[here, right]  # slips: up-right (corner-cut), down-right (off)
    assert row[here] == pytest.approx(slip)
    assert row[blocked.state_of(1, 1)] == pytest.approx(1 - slip)
    cutting = blocked.with_options(cut_corners=True)
    row = cutting.mdp.to_dense()[here, right]
    assert row[here] == pytest.approx(slip / 2)
    assert row[cutting.state_of(0, 1)] == pytest.approx(slip / 2)


FROZEN_LAKE_4X4 = ["SFFF", "FHFH", "FFFH", "HFFG"]


def frozen_lake_dense(desc: list[str]) -> np.ndarray:
    """FrozenLake's slippery ``P`` in *our* action order, as gymnasium's toy_text builds it.

    FrozenLake's actions are left, down, right, up; a slippery move goes to
    ``(a - 1) % 4``, ``a`` and ``(a + 1) % 4`` with probability 1/3 each; holes and the goal
    are absorbing.
    """
    n_rows, n_cols = len(desc), len(desc[0])
    left, down, right, up = range(4)
    ours_to_theirs = {0: up, 1: right, 2: down, 3: left}

    def inc(row, col, a):
        if a == left:
            col = max(col - 1, 0)
        elif a == down:
            row = min(row + 1, n_rows - 1)
        elif a == right:
            col = min(col + 1, n_cols - 1)
        elif a == up:
            row = max(row - 1, 0)
        return row, col

    P = np.zeros((n_rows * n_cols, 4, n_rows * n_cols))
    for row in range(n_rows):
        for col in range(n_cols):
            s = row * n_cols + col
            if desc[row][col] in "GH":
                continue
            for ours, theirs in ours_to_theirs.items():
                for b in ((theirs - 1) % 4, theirs, (theirs + 1) % 4):
                    r, c = inc(row, col, b)
                    P[s, ours, r * n_cols + c] += 1 / 3
    return P


def test_connectivity_4_slip_two_thirds_is_frozen_lake():
    text = "\n".join(line.replace("F", ".").replace("H", "G") for line in FROZEN_LAKE_4X4)
    grid = mg.GridWorld.from_text(text, slip=2 / 3)
    np.testing.assert_allclose(live_dense(grid), frozen_lake_dense(FROZEN_LAKE_4X4), atol=1e-15)
    holes_and_goal = [i for i, ch in enumerate("".join(FROZEN_LAKE_4X4)) if ch in "GH"]
    assert grid.goal_states.tolist() == holes_and_goal

    # By hand, from the start cell (state 0, top-left corner of the lake):
    dense = grid.mdp.to_dense()
    up, right, down, left = range(4)
    third = 1 / 3
    np.testing.assert_allclose(dense[0, down, [0, 1, 4]], [third, third, third])  # left|down|right
    np.testing.assert_allclose(dense[0, up, [0, 1]], [2 * third, third])  # up, left stay; right
    np.testing.assert_allclose(dense[0, left, [0, 4]], [2 * third, third])  # left, up stay; down
    # From state 6 (row 1, col 2), "right" slips up to 2 or down to 10, else goes to 7.
    np.testing.assert_allclose(dense[6, right, [2, 7, 10]], [third, third, third])


# ------------------------------------------------------------------ terminal, initial


def test_goals_are_terminal(legend_grid):
    assert legend_grid.mdp.terminal.tolist() == [
        ch == "G" for ch in legend_grid.cells[~legend_grid.walls].tolist()
    ]
    grid = mg.GridWorld.from_text("G.S.G")
    assert grid.goal_states.tolist() == [0, 4]


def test_initial_is_uniform_over_start_cells():
    grid = mg.GridWorld.from_text("S.S\n.#G\nS..")
    starts = [grid.state_of(0, 0), grid.state_of(0, 2), grid.state_of(2, 0)]
    expected = np.zeros(grid.n_states)
    expected[starts] = 1 / 3
    np.testing.assert_allclose(grid.mdp.initial, expected)
    assert grid.start_states.tolist() == starts


def test_initial_is_uniform_over_non_goal_cells_without_a_start():
    grid = mg.GridWorld.from_text("..#\nw.G")
    expected = np.full(grid.n_states, 1 / 4)
    expected[grid.state_of(1, 2)] = 0.0
    np.testing.assert_allclose(grid.mdp.initial, expected)
    assert grid.start_states.size == 0


def test_a_map_of_only_goals_or_only_walls_is_rejected():
    with pytest.raises(ValueError, match="only goal cells"):
        mg.GridWorld.from_text("G#G")
    with pytest.raises(ValueError, match="no free cell"):
        mg.GridWorld.from_text("##")


# ---------------------------------------------------------------------------- cost


def test_cost_from_dict_by_terrain_name_or_feature_name(legend_grid):
    grid = legend_grid
    by_terrain = grid.cost({"water": 5.0, "step_length": 1.0})
    by_feature = grid.cost({"terrain:water": 5.0, "step_length": 1.0})
    np.testing.assert_array_equal(by_terrain, by_feature)
    assert by_terrain.shape == (grid.n_states, grid.n_actions)
    water = grid.terrain == grid.terrain_names.index("water")
    np.testing.assert_array_equal(by_terrain[water], 6.0)
    np.testing.assert_array_equal(by_terrain[~water], 1.0)


def test_cost_from_array_weights_is_features_dot_weights(legend_grid):
    grid = legend_grid.with_options(connectivity=8)
    weights = np.array([0.5, 2.0, 7.0, 1.0])
    cost = grid.cost(weights)
    np.testing.assert_allclose(cost, np.einsum("saf,f->sa", grid.features, weights))
    np.testing.assert_array_equal(grid.cost(weights.tolist()), cost)
    free_state = grid.state_of(0, 1)
    np.testing.assert_allclose(cost[free_state], 0.5 + np.array([1, np.sqrt(2)] * 4))


def test_cost_rejects_unknown_feature_names_and_wrong_shapes(legend_grid):
    with pytest.raises(ValueError, match="'lava'.*not a feature"):
        legend_grid.cost({"lava": 1.0})
    with pytest.raises(ValueError, match=r"weights has shape \(3,\), expected \(4,\)"):
        legend_grid.cost([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="weights must be finite"):
        legend_grid.cost([1.0, np.nan, 0.0, 0.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_cost_rejects_non_finite_dict_weights_instead_of_returning_nan(legend_grid, bad):
    """A mapping of weights must be checked like an array: NaN (or inf * 0) must not leak."""
    with pytest.raises(ValueError, match="weights"):
        legend_grid.cost({"water": bad})


def test_cost_that_overflows_is_an_error_not_forbidden(legend_grid):
    """Finite weights whose cost overflows used to give +inf ("forbidden") silently."""
    with pytest.raises(ValueError, match=r"weights too large: the cost features @ weights"):
        legend_grid.cost({"step_length": 1e308, "water": 1e308})
    with pytest.raises(ValueError, match="weights too large"):
        legend_grid.cost(np.full(len(legend_grid.feature_names), -1e301))


# --------------------------------------------------------------- text, options, images


@pytest.mark.parametrize("text", [LEGEND_MAP, "S.G", "#####\n#S.w#\n#gG.#\n#####", "G\n.\nS"])
def test_text_round_trip(text):
    grid = mg.GridWorld.from_text(text)
    again = mg.GridWorld.from_text(grid.text)
    np.testing.assert_array_equal(again.cells, grid.cells)
    np.testing.assert_array_equal(again.mdp.to_dense(), grid.mdp.to_dense())
    assert again.text == grid.text


def test_with_options_rebuilds_the_same_map_with_new_options(legend_grid):
    slippery = legend_grid.with_options(slip=0.2, connectivity=8, cut_corners=True, name="x")
    assert (slippery.slip, slippery.connectivity, slippery.cut_corners) == (0.2, 8, True)
    assert slippery.name == "x"
    np.testing.assert_array_equal(slippery.cells, legend_grid.cells)
    assert slippery.terrain_names == legend_grid.terrain_names  # custom names survive
    assert slippery.n_actions == 8
    # The original is untouched.
    assert (legend_grid.slip, legend_grid.connectivity, legend_grid.n_actions) == (0.0, 4, 4)
    back = slippery.with_options(slip=0.0, connectivity=4, cut_corners=False)
    np.testing.assert_array_equal(back.mdp.to_dense(), legend_grid.mdp.to_dense())


def test_image_round_trip(tmp_path):
    grid = mg.GridWorld.from_text("""
        S..w.#
        .g#fr.
        s.m#iG
    """)
    path = tmp_path / "round.png"
    grid.to_image(path)
    assert path.is_file()
    assert not (tmp_path / "round.png.tmp").exists()
    with Image.open(path) as image:
        assert image.size == (6, 3)  # (width, height): one pixel per cell
        assert image.mode == "RGB"
    again = mg.GridWorld.from_image(path)
    np.testing.assert_array_equal(again.cells, grid.cells)
    np.testing.assert_array_equal(again.mdp.to_dense(), grid.mdp.to_dense())
    assert again.terrain_names == grid.terrain_names
    assert again.name == "round"

    named = mg.GridWorld.from_image(str(path), terrain_names={"w": "lake"}, slip=0.1, name="n")
    assert "terrain:lake" in named.feature_names and named.slip == 0.1 and named.name == "n"


def test_image_round_trip_with_a_custom_palette(tmp_path):
    palette = {(0, 0, 0): "#", (9, 9, 9): ".", (1, 1, 1): "S", (2, 2, 2): "G", (3, 3, 3): "x"}
    grid = mg.GridWorld.from_text("S.x\n#.G")
    path = tmp_path / "custom.png"
    grid.to_image(path, palette=palette)
    np.testing.assert_array_equal(mg.GridWorld.from_image(path, palette).cells, grid.cells)


def test_to_image_without_a_colour_for_a_character_raises_and_writes_nothing(tmp_path):
    grid = mg.GridWorld.from_text("S.x\n..G")
    path = tmp_path / "bad.png"
    with pytest.raises(ValueError, match=r"palette has no colour for map character\(s\) \['x'\]"):
        grid.to_image(path)
    assert list(tmp_path.iterdir()) == []


def test_from_image_with_an_unknown_colour_names_the_pixel(tmp_path):
    rgb = np.full((2, 3, 3), 255, dtype=np.uint8)
    rgb[0, 0] = DEFAULT_PALETTE_INVERSE["S"]
    rgb[1, 2] = (1, 2, 3)
    path = tmp_path / "unknown.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    with pytest.raises(
        ValueError, match=r"pixel \(1, 2\) has colour \(1, 2, 3\).*not in the palette"
    ):
        mg.GridWorld.from_image(path)


def test_from_image_reads_16_bit_grey_exactly_or_refuses(tmp_path):
    """Pillow's convert("RGB") clips 16-bit grey at 255: every non-black pixel became white
    (free floor), so a 16-bit map lost its terrain without a word."""
    path = tmp_path / "grey16.png"
    Image.fromarray(np.array([[0, 150 * 257, 65535]], dtype=np.uint16)).save(path)
    with Image.open(path) as image:
        assert image.mode.startswith("I")
    grid = mg.GridWorld.from_image(path)  # black wall, grey 150 rock, white free
    assert grid.cells.tolist() == [["#", "r", "."]]
    Image.fromarray(np.array([[0, 150 * 257 + 1, 65535]], dtype=np.uint16)).save(path)
    with pytest.raises(ValueError, match=r"16-bit .*\(row 0, col 1\) has value 38551"):
        mg.GridWorld.from_image(path)
    tiff = tmp_path / "float.tiff"
    Image.fromarray(np.array([[0.0, 1.0]], dtype=np.float32)).save(tiff)
    with pytest.raises(ValueError, match="floating-point image"):
        mg.GridWorld.from_image(tiff)


@pytest.mark.parametrize(
    ("entry", "match"),
    [
        ({(1, 2, 3): "wall"}, r"maps \(1, 2, 3\) to 'wall'; each colour must map to one map"),
        ({(0, 258, 3): "#"}, r"palette key \(0, 258, 3\) must be an \(r, g, b\) triple of"),
        ({(1.7, 2, 3): "#"}, r"palette key \(1\.7, 2, 3\) must be .*integers in 0\.\.255"),
        ({"red": "#"}, r"palette key 'red' must be an \(r, g, b\) triple"),
        ({(1, 2): "#"}, r"palette key \(1, 2\) must be an \(r, g, b\) triple"),
        ({(1, 2, 3): "?"}, r"maps \(1, 2, 3\) to '\?'; each colour must map to one map"),
    ],
)
def test_from_image_rejects_malformed_palettes(tmp_path, entry, match):
    """A colour is an integer triple in 0..255 and maps to one map character: "wall" must
    not silently become "w" (water), nor (0, 258, 3) alias (1, 2, 3)."""
    rgb = np.zeros((1, 2, 3), dtype=np.uint8)
    rgb[0, 0], rgb[0, 1] = (10, 10, 10), (1, 2, 3)
    path = tmp_path / "map.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    palette = {(10, 10, 10): "S", (1, 2, 3): "G"}
    assert mg.GridWorld.from_image(path, palette).cells.tolist() == [["S", "G"]]
    with pytest.raises(ValueError, match=match):
        mg.GridWorld.from_image(path, {**palette, **entry})


def test_from_image_palette_must_be_a_mapping(tmp_path):
    path = tmp_path / "map.png"
    Image.fromarray(np.zeros((1, 2, 3), dtype=np.uint8), mode="RGB").save(path)
    with pytest.raises(TypeError, match="palette must be a mapping of .* got list"):
        mg.GridWorld.from_image(path, [(0, 0, 0)])


def test_random_map_accepts_an_array_shape():
    grid = mg.make_random_map(np.array([6, 7]), rng=3)
    assert grid.shape == (6, 7)
    assert (grid.cells == mg.make_random_map((6, 7), rng=3).cells).all()
    with pytest.raises(ValueError, match=r"must be \(n_rows, n_cols\): two integers >= 2"):
        mg.make_random_map((6, 1), rng=3)


def test_from_image_rejects_missing_and_unreadable_files(tmp_path):
    with pytest.raises(ValueError, match="is not a file"):
        mg.GridWorld.from_image(tmp_path / "missing.png")
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png")
    with pytest.raises(ValueError, match="not a readable image"):
        mg.GridWorld.from_image(junk)


DEFAULT_PALETTE_INVERSE = {char: colour for colour, char in DEFAULT_PALETTE.items()}


# ----------------------------------------------------------------------- random maps


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_make_random_map_is_reproducible_for_a_seed(seed):
    first = mg.make_random_map((12, 16), rng=seed)
    second = mg.make_random_map((12, 16), rng=seed)
    third = mg.make_random_map((12, 16), rng=np.random.default_rng(seed))
    assert first.text == second.text == third.text


def test_make_random_map_differs_between_seeds():
    texts = {mg.make_random_map((12, 16), rng=seed).text for seed in range(10)}
    assert len(texts) == 10


@pytest.mark.parametrize("shape", [(2, 2), (2, 7), (5, 9), (12, 16), (20, 13)])
@pytest.mark.parametrize("wall_density", [0.0, 0.2, 0.4, 0.6])
def test_make_random_map_has_one_start_one_goal_and_a_free_path(shape, wall_density):
    for seed in range(40):
        grid = mg.make_random_map(shape, rng=seed, wall_density=wall_density)
        cells = np.asarray(grid.cells)
        assert grid.shape == shape
        starts = np.argwhere(cells == "S")
        goals = np.argwhere(cells == "G")
        assert len(starts) == 1 and len(goals) == 1, (seed, grid.text)
        start, goal = tuple(starts[0]), tuple(goals[0])
        assert goal in bfs_reachable(cells, start), f"seed {seed}:\n{grid.text}"
        assert grid.mdp.initial[grid.state_of(*start)] == 1.0
        assert grid.goal_states.tolist() == [grid.state_of(*goal)]


def test_make_random_map_passes_options_and_terrain_letters():
    grid = mg.make_random_map(
        (10, 10),
        rng=3,
        terrain=("f", "s"),
        terrain_density=0.5,
        smoothness=0.0,
        connectivity=8,
        slip=0.1,
        name="r",
    )
    assert set(np.unique(grid.cells).tolist()) <= {"#", ".", "S", "G", "f", "s"}
    assert (grid.connectivity, grid.slip, grid.name) == (8, 0.1, "r")


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        (dict(shape=(1, 5), rng=0), ValueError, "shape"),
        (dict(shape=(5,), rng=0), ValueError, "shape"),
        (dict(shape=(5, 5), rng=None), TypeError, "rng"),
        (dict(shape=(5, 5), rng=0, wall_density=0.95), ValueError, "wall_density"),
        (dict(shape=(5, 5), rng=0, terrain=("S",)), ValueError, "terrain letter 'S'"),
    ],
)
def test_make_random_map_validates_its_arguments(kwargs, error, match):
    with pytest.raises(error, match=match):
        mg.make_random_map(**kwargs)


@pytest.mark.parametrize(("connectivity", "slip"), [(4, 0.0), (8, 0.2)])
def test_goals_are_absorbing_self_loops(connectivity, slip):
    """Every action of a goal stays there (as in Gymnasium's toy-text tables), so the grid
    and its Gymnasium round trip have the same transition matrix, goal rows included."""
    grid = mg.GridWorld.from_text("S.G\n.#.\nG..", connectivity=connectivity, slip=slip)
    dense = grid.mdp.to_dense()
    for goal in grid.goal_states:
        np.testing.assert_array_equal(dense[goal, :, goal], 1.0)
    right = 1 if connectivity == 4 else 2
    here, goal = grid.state_of(0, 1), grid.state_of(0, 2)
    assert dense[here, right, goal] == pytest.approx(1.0 - slip)  # the others still move


# ------------------------------------------------------- pickles, palettes and messages


def _writeable_arrays(obj) -> list[str]:
    return [
        name
        for name, value in vars(obj).items()
        if isinstance(value, np.ndarray) and value.flags.writeable
    ]


def test_pickles_and_deep_copies_of_a_grid_stay_read_only():
    """A grid's arrays are read-only; an unpickled or deep-copied grid's were writeable,
    and writing into them silently changed cost() and state_of()."""
    import copy
    import pickle

    grid = mg.GridWorld.from_text("S.w\n..G", terrain_names={"w": "water"})
    cost = grid.cost({"step_length": 1.0, "water": 2.0})
    for twin in (pickle.loads(pickle.dumps(grid)), copy.deepcopy(grid)):
        assert _writeable_arrays(twin) == [] and _writeable_arrays(twin.mdp) == []
        for name in ("cells", "features", "terrain", "state_index", "state_cells"):
            np.testing.assert_array_equal(getattr(twin, name), getattr(grid, name))
        with pytest.raises(ValueError, match="read-only"):
            twin.features[0, 0, -1] = 100.0
        with pytest.raises(ValueError, match="read-only"):
            twin.state_index[0, 0] = 3
        np.testing.assert_array_equal(twin.cost({"step_length": 1.0, "water": 2.0}), cost)
        assert twin.state_of(0, 0) == 0 and twin.text == grid.text


@pytest.mark.parametrize(
    ("colour", "match"),
    [
        ((300, 0, 0), r"palette key \(300, 0, 0\) must be an \(r, g, b\) triple of integers"),
        ((-1, 0, 0), r"palette key \(-1, 0, 0\) must be an \(r, g, b\) triple of integers"),
        ("#dc0000", r"palette key '#dc0000' must be an \(r, g, b\) triple"),
        ((220.7, 0, 0), r"palette key \(220\.7, 0, 0\) must be .*integers in 0\.\.255"),
        ((True, 0, 0), r"palette key \(True, 0, 0\) must be .*integers in 0\.\.255"),
    ],
)
def test_to_image_checks_the_palette_as_from_image_does_and_writes_nothing(tmp_path, colour, match):
    """to_image raised OverflowError for 300 or -1, int()'s error for a hex string, and
    silently truncated 220.7 to 220 and wrote the file."""
    grid = mg.GridWorld.from_text("S.G")
    good = tmp_path / "good.png"
    base = {(0, 200, 0): "S", (255, 255, 255): ".", (220, 0, 0): "G"}
    grid.to_image(good, base)
    palette = {(0, 200, 0): "S", (255, 255, 255): ".", colour: "G"}
    path = tmp_path / "bad.png"
    with pytest.raises(ValueError, match=match):
        grid.to_image(path, palette)
    assert not path.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["good.png"]
    with pytest.raises(ValueError, match=match):
        mg.GridWorld.from_image(good, palette)


def test_to_image_palette_must_map_colours_to_map_characters(tmp_path):
    grid = mg.GridWorld.from_text("S.G")
    path = tmp_path / "bad.png"
    with pytest.raises(TypeError, match="palette must be a mapping of .* got list"):
        grid.to_image(path, [(0, 0, 0)])
    with pytest.raises(ValueError, match=r"maps \(1, 2, 3\) to 'goal'; each colour must map"):
        grid.to_image(path, {**DEFAULT_PALETTE, (1, 2, 3): "goal"})
    assert list(tmp_path.iterdir()) == []


def _write_png16(path, values: np.ndarray, colour_type: int) -> None:
    """A 16-bit-per-channel PNG written by hand (Pillow cannot write 16-bit colour):
    colour type 2 is RGB, 4 grey with alpha, 6 RGBA."""
    import struct
    import zlib

    height, width = values.shape[:2]
    raw = b"".join(b"\x00" + values[r].astype(">u2").tobytes() for r in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        crc = zlib.crc32(kind + data) & 0xFFFFFFFF
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)

    header = struct.pack(">IIBBBBB", width, height, 16, colour_type, 0, 0, 0)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


def test_from_image_reads_16_bit_colour_exactly_or_refuses(tmp_path):
    """Pillow keeps the high byte of each 16-bit channel, so the 16-bit colour
    (0, 51203, 0) was read as (0, 200, 0), the start colour: 16-bit colour images are now
    read only when every channel is a multiple of 257 (as 16-bit grey is)."""
    exact = np.array([[[0, 200 * 257, 0], [65535] * 3, [220 * 257, 0, 0]]], dtype=np.uint16)
    path = tmp_path / "rgb16.png"
    _write_png16(path, exact, colour_type=2)
    with Image.open(path) as image:  # what Pillow makes of it
        assert image.mode == "RGB"
        assert np.asarray(image).tolist() == [[[0, 200, 0], [255, 255, 255], [220, 0, 0]]]
    assert mg.GridWorld.from_image(path).text == "S.G"
    alpha = np.concatenate([exact, np.full((1, 3, 1), 1234, np.uint16)], axis=2)
    _write_png16(path, alpha, colour_type=6)  # alpha is ignored, exact or not
    assert mg.GridWorld.from_image(path).text == "S.G"

    off = exact.copy()
    off[0, 0, 1] = 200 * 256 + 3  # 51203: high byte 200, but no 8-bit value
    _write_png16(path, off, colour_type=2)
    with pytest.raises(
        ValueError,
        match=r"16 bits per channel whose pixel \(row 0, col 0\) has colour \(0, 51203, 0\)",
    ):
        mg.GridWorld.from_image(path)
    off_alpha = np.concatenate([off, np.full((1, 3, 1), 65535, np.uint16)], axis=2)
    _write_png16(path, off_alpha, colour_type=6)
    with pytest.raises(ValueError, match=r"has colour \(0, 51203, 0\), which is no 8-bit"):
        mg.GridWorld.from_image(path)
    grey_alpha = np.array([[[200 * 257, 65535], [0, 65535]]], dtype=np.uint16)
    _write_png16(path, grey_alpha, colour_type=4)  # no way to read its low bytes: refused
    with pytest.raises(ValueError, match=r"16 bits per channel .*save the map as an 8-bit PNG"):
        mg.GridWorld.from_image(path)


def test_make_random_map_caps_the_blur_at_the_map_size():
    """smoothness=1e7 took 29 s on a 6x6 map and 1e9 raised MemoryError (a kernel of
    8e9 cells); the blur is now capped at the map's length along each axis."""
    capped = mg.make_random_map((6, 6), 0, smoothness=6.0)
    for smoothness in (1e7, 1e9, 1e300):
        assert mg.make_random_map((6, 6), 0, smoothness=smoothness).text == capped.text
    wide = mg.make_random_map((4, 9), 5, smoothness=9.0)  # rows capped at 4, columns at 9
    assert mg.make_random_map((4, 9), 5, smoothness=1e9).text == wide.text


def test_cost_refuses_two_names_for_one_feature():
    """{"water": 1, "terrain:water": 5} silently used the last weight."""
    grid = mg.GridWorld.from_text("S.wG", terrain_names={"w": "water"})
    for weights in ({"water": 1.0, "terrain:water": 5.0}, {"terrain:water": 5.0, "water": 1.0}):
        first, second = list(weights)
        with pytest.raises(
            ValueError,
            match=rf"weights names the feature 'terrain:water' twice, as '{first}' and "
            rf"'{second}'",
        ):
            grid.cost(weights)
    assert grid.cost({"water": 5.0})[2, 0] == grid.cost({"terrain:water": 5.0})[2, 0] == 5.0


@pytest.mark.parametrize("path", [None, 3, 2.5, b"map.png"])
def test_from_image_path_must_be_a_path(path):
    with pytest.raises(TypeError, match=r"path must be a str or a path-like object, got"):
        mg.GridWorld.from_image(path)


@pytest.mark.parametrize(
    ("terrain", "error", "match"),
    [
        (None, TypeError, r"terrain must be a sequence of terrain letters .* got NoneType"),
        (5, TypeError, r"terrain must be a sequence of terrain letters .* got int"),
        (b"gw", TypeError, r"terrain must be a sequence of terrain letters .* got bytes"),
        ([1, "w"], TypeError, r"terrain must hold terrain letters \(str\), got int \(1\)"),
        (["gw"], ValueError, r"terrain letter 'gw' must be a letter other than S and G"),
    ],
)
def test_make_random_map_names_a_bad_terrain(terrain, error, match):
    with pytest.raises(error, match=match):
        mg.make_random_map((4, 4), 0, terrain=terrain)


def test_make_random_map_takes_terrain_as_letters_in_any_sequence():
    expected = mg.make_random_map((8, 8), 2, terrain=("f", "s")).text
    for terrain in (["f", "s"], "fs", np.array(["f", "s"])):
        assert mg.make_random_map((8, 8), 2, terrain=terrain).text == expected
    assert set(mg.make_random_map((8, 8), 2, terrain=()).text) <= {"#", ".", "S", "G", "\n"}


def test_state_of_names_rows_and_cols_that_do_not_broadcast():
    grid = mg.GridWorld.from_text("S.#\n.wG")
    with pytest.raises(
        ValueError, match=r"row has shape \(2,\) and col has shape \(3,\), which do not broadcast"
    ):
        grid.state_of(np.array([0, 1]), np.array([0, 1, 0]))
    np.testing.assert_array_equal(grid.state_of(np.array([0, 1]), 1), [1, 3])


def test_make_random_map_terrain_as_a_set_of_one_letter_or_a_clear_refusal():
    one = mg.make_random_map((6, 6), 0, terrain={"w"})
    assert one.text == mg.make_random_map((6, 6), 0, terrain=("w",)).text
    with pytest.raises(TypeError, match=r"got set \(a set has no fixed order"):
        mg.make_random_map((6, 6), 0, terrain={"w", "g"})


def test_from_image_names_the_first_unknown_pixel_in_reading_order_and_every_colour(tmp_path):
    """The message named the first pixel of the numerically smallest unknown colour: with
    (9, 9, 9) at (1, 0) and (1, 2, 3) at (3, 4) it reported (3, 4), and only that colour."""
    rgb = np.full((4, 5, 3), 255, dtype=np.uint8)
    rgb[0, 0] = DEFAULT_PALETTE_INVERSE["S"]
    rgb[1, 0] = (9, 9, 9)
    rgb[3, 4] = (1, 2, 3)
    path = tmp_path / "two_unknown.png"
    Image.fromarray(rgb, mode="RGB").save(path)
    message = r"^pixel \(1, 0\) has colour \(9, 9, 9\), .*; also not in it: \[\(1, 2, 3\)\]\.$"
    with pytest.raises(ValueError, match=message):
        mg.GridWorld.from_image(path)
