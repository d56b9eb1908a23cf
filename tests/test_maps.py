"""Built-in maps and ``load_map``: every shipped map loads, has the documented size, a start,
a goal and a free path between them; ``load_map`` also reads text and PNG files and rejects
unknown names with a message listing the built-in ones.
"""

from __future__ import annotations

import json
from importlib import resources

import numpy as np
import pytest
from scipy import ndimage

import maxent_grid as mg

BUILT_IN = [info.name for info in mg.list_maps()]

#: (n_rows, n_cols) of each shipped map, read off the files.
EXPECTED_SHAPES = {
    "classroom": (7, 7),
    "four-rooms": (13, 13),
    "cliff": (4, 12),
    "campus": (19, 32),
    "terrain-64": (64, 64),
    "terrain-512": (512, 512),
}


@pytest.fixture(scope="module")
def loaded() -> dict[str, mg.GridWorld]:
    """Each built-in map, loaded once for the whole module (terrain-512 takes ~0.3 s)."""
    return {name: mg.load_map(name) for name in BUILT_IN}


def test_list_maps_matches_the_index_and_every_file_ships():
    index = json.loads(
        resources.files("maxent_grid.assets").joinpath("maps/index.json").read_text("utf-8")
    )
    infos = mg.list_maps()
    assert [info.name for info in infos] == list(index)
    assert set(BUILT_IN) == set(EXPECTED_SHAPES)
    for info in infos:
        assert isinstance(info, mg.MapInfo)
        assert info.description
        assert resources.files("maxent_grid.assets").joinpath("maps", info.file).is_file()
    assert mg.DEFAULT_MAP in BUILT_IN


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_built_in_map_loads_with_its_size_name_start_and_goal(loaded, name):
    grid = loaded[name]
    assert isinstance(grid, mg.GridWorld)
    assert grid.name == name
    assert grid.shape == EXPECTED_SHAPES[name]
    assert len(grid.start_states) == 1
    assert len(grid.goal_states) == 1
    assert grid.mdp.initial.sum() == pytest.approx(1.0)
    assert np.isfinite(grid.features).all()


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_built_in_map_joins_start_and_goal(loaded, name):
    grid = loaded[name]
    labels, _ = ndimage.label(~grid.walls)  # 4-connected components of free cells
    start = grid.cell_of(int(grid.start_states[0]))
    goal = grid.cell_of(int(grid.goal_states[0]))
    assert labels[start] == labels[goal] != 0


@pytest.mark.parametrize("name", BUILT_IN)
def test_built_in_terrain_names_come_from_the_index(loaded, name):
    info = {i.name: i for i in mg.list_maps()}[name]
    grid = loaded[name]
    for char, label in info.terrain_names.items():
        if char in grid.terrain_chars:
            assert grid.terrain_names[grid.terrain_chars.index(char)] == label
            assert f"terrain:{label}" in grid.feature_names


def test_known_map_contents(loaded):
    classroom = loaded["classroom"]
    assert classroom.n_states == 21
    assert classroom.feature_names == ("terrain:free", "terrain:water", "step_length")
    cliff = loaded["cliff"]
    assert "terrain:cliff" in cliff.feature_names
    assert cliff.cell_of(int(cliff.start_states[0])) == (3, 0)
    assert cliff.cell_of(int(cliff.goal_states[0])) == (3, 11)
    assert loaded["terrain-512"].n_states == 230686


def test_load_map_defaults_to_the_default_map():
    assert mg.load_map().name == mg.DEFAULT_MAP


def test_load_map_passes_options_to_the_grid():
    grid = mg.load_map("classroom", connectivity=8, slip=0.1, terrain_names={"w": "pond"})
    assert (grid.connectivity, grid.slip) == (8, 0.1)
    assert "terrain:pond" in grid.feature_names
    png = mg.load_map("terrain-64", slip=0.2)
    assert png.slip == 0.2 and png.name == "terrain-64"


@pytest.mark.parametrize("as_str", [False, True])
def test_load_map_reads_a_text_file(tmp_path, as_str):
    path = tmp_path / "my-map.txt"
    path.write_text("S..#\n.w.G\n", encoding="utf-8")
    grid = mg.load_map(str(path) if as_str else path, slip=0.25)
    assert grid.text == "S..#\n.w.G"
    assert grid.name == "my-map"
    assert grid.slip == 0.25


def test_load_map_reads_a_png_file(tmp_path):
    original = mg.GridWorld.from_text("S.w\n#gG")
    path = tmp_path / "picture.PNG"  # the suffix test is case-insensitive
    original.to_image(path)
    grid = mg.load_map(path)
    np.testing.assert_array_equal(grid.cells, original.cells)
    assert grid.name == "picture"


def test_load_map_rejects_an_unknown_name_listing_the_built_in_names():
    with pytest.raises(ValueError, match="unknown map 'atlantis'") as info:
        mg.load_map("atlantis")
    for name in BUILT_IN:
        assert name in str(info.value)


def test_load_map_rejects_non_utf8_text_and_non_path_specs(tmp_path):
    path = tmp_path / "binary.txt"
    path.write_bytes(b"\xff\xfe\x00S")
    with pytest.raises(ValueError, match="not a UTF-8 text map"):
        mg.load_map(path)
    with pytest.raises(TypeError, match="map must be a name or a path"):
        mg.load_map(42)


def test_load_map_reports_an_unknown_character_in_a_text_file(tmp_path):
    path = tmp_path / "typo.txt"
    path.write_text("S.\n.?\n.G", encoding="utf-8")
    with pytest.raises(ValueError, match=r"unknown map character .*'\?'.* at row 1, column 1"):
        mg.load_map(path)


@pytest.mark.parametrize("spec", ["classroom", "terrain-64"])
def test_load_map_takes_name_and_terrain_names_for_built_in_maps_too(spec):
    """load_map(<built-in>, name=...) raised "got multiple values for keyword argument
    'name'" and terrain_names=None "'NoneType' object is not a mapping", although both work
    for a file path and for GridWorld.from_text."""
    default = mg.load_map(spec)
    assert default.name == spec
    named = mg.load_map(spec, name="my-map")
    assert named.name == "my-map"
    np.testing.assert_array_equal(named.cells, default.cells)
    kept = mg.load_map(spec, terrain_names=None)
    assert kept.feature_names == default.feature_names and kept.name == spec
    with pytest.raises(TypeError, match="terrain_names must be a mapping .* got int"):
        mg.load_map(spec, terrain_names=5)


def test_load_map_terrain_names_add_to_the_built_in_ones():
    grid = mg.load_map("campus", terrain_names={"w": "lake"})
    assert {"terrain:road", "terrain:grass", "terrain:lake"} <= set(grid.feature_names)
    assert "terrain:water" not in grid.feature_names


def test_an_unknown_map_option_names_the_function_called():
    """``load_map`` and ``with_options`` passed every keyword on, so the TypeError named
    ``GridWorld.from_text`` or ``from_cells``; now it names them and lists the options
    (``palette`` only for a PNG map, built-in or not)."""
    listed = "the map options are connectivity, slip, cut_corners, terrain_names, name"
    with pytest.raises(TypeError, match=rf"^load_map\(\) got an unexpected .* 'foo'; {listed}\.$"):
        mg.load_map("classroom", foo=1)
    with pytest.raises(TypeError, match=r"^load_map\(\) got an unexpected .* 'palette'"):
        mg.load_map("classroom", palette={})
    with pytest.raises(TypeError, match=r"^with_options\(\) got an unexpected .* 'sleep'"):
        mg.load_map("classroom").with_options(sleep=0.1)
    with pytest.raises(TypeError, match=r"name, palette\.$"):
        mg.load_map("missing-file.png", colours={})
    assert mg.load_map("classroom", slip=0.2).with_options(connectivity=8).slip == 0.2
