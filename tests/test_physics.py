"""Physics-derived tabular dynamics (pymunk puck rollouts) and their cache.

* Estimated rows are probability distributions (sum to 1) over real successor states.
* Reproducible bit for bit for a seed; any subset of states re-simulates identically.
* Agreement with the analytic slip model where the two should agree: on open floor with
  small continuous noise the estimate *equals* the deterministic model (``slip=0``), and
  with a discrete slip of 0.2 every entry is within 4.5 binomial standard errors of the
  analytic ``slip=0.2`` model (and exactly 0 where the analytic model is 0); unobstructed
  diagonal moves of an 8-connected grid agree too.
* The cached models in ``assets/physics`` load without pymunk and match a fresh simulation.
* pymunk is imported lazily, and its absence gives an ImportError saying how to install it.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import maxent_grid as mg
from maxent_grid.physics import (
    CACHED_MAPS,
    PhysicsSettings,
    cache_metadata,
    from_physics,
    load_physics_map,
    physics_transitions,
)

ROOM = mg.GridWorld.from_text(
    """
    .....
    .#...
    ....G
    ..#..
    """
)
SMALL_NOISE = dict(angle_noise=0.02, speed_noise=0.02)


def dense(grid: mg.GridWorld, estimate) -> np.ndarray:
    return mg.TabularMDP(
        estimate.successors, estimate.probabilities, grid.mdp.initial, grid.mdp.terminal
    ).to_dense()


def test_rows_sum_to_one_and_successors_are_states():
    est = physics_transitions(ROOM, rng=0, n_rollouts=16, angle_noise=0.3, speed_noise=0.3)
    live = ~ROOM.mdp.terminal
    np.testing.assert_allclose(est.probabilities.sum(axis=2)[live], 1.0, atol=1e-12)
    assert est.counts.sum(axis=2)[live].tolist() == [[16] * 4] * int(live.sum())
    assert est.successors.min() >= 0 and est.successors.max() < ROOM.n_states
    assert est.n_escaped == 0
    assert est.successors.shape[2] > 3  # large noise: pushes fall short and overshoot
    grid = from_physics(ROOM.text, rng=0, n_rollouts=16, angle_noise=0.3, speed_noise=0.3)
    assert isinstance(grid, mg.GridWorld) and grid.mdp.n_states == ROOM.n_states
    np.testing.assert_array_equal(grid.mdp.to_dense(), dense(ROOM, est))
    np.testing.assert_array_equal(grid.features, ROOM.features)
    np.testing.assert_array_equal(grid.mdp.terminal, ROOM.mdp.terminal)


def test_reproducible_bit_for_bit_and_by_subset():
    a = physics_transitions(ROOM, rng=7, n_rollouts=10, angle_noise=0.2, speed_noise=0.2)
    b = physics_transitions(ROOM, rng=7, n_rollouts=10, angle_noise=0.2, speed_noise=0.2)
    np.testing.assert_array_equal(a.successors, b.successors)
    assert a.probabilities.tobytes() == b.probabilities.tobytes()
    c = physics_transitions(ROOM, rng=8, n_rollouts=10, angle_noise=0.2, speed_noise=0.2)
    assert not np.array_equal(dense(ROOM, a), dense(ROOM, c))
    part = physics_transitions(
        ROOM, rng=7, states=[3, 9], n_rollouts=10, angle_noise=0.2, speed_noise=0.2
    )
    np.testing.assert_array_equal(dense(ROOM, part)[[3, 9]], dense(ROOM, a)[[3, 9]])
    gen = physics_transitions(ROOM, rng=np.random.default_rng(1), states=[0], n_rollouts=5)
    assert gen.seed >= 0


def test_rollouts_in_one_space_per_state_equal_fresh_spaces_bit_for_bit():
    """A state's rollouts share one space with its walls (the puck is removed after each);
    every final position equals that of a rollout in a fresh space, on an 8-connected
    random map with pushes in every direction at up to three cells' speed (corners, walls
    hit at angles, pucks sliding along walls)."""
    import pymunk

    from maxent_grid.physics import _Simulator, _wall_edges

    grid = mg.make_random_map((10, 10), rng=3, connectivity=8)
    sim = _Simulator(pymunk, PhysicsSettings())
    edges = _wall_edges(grid.cells != mg.grid.WALL)
    rng = np.random.default_rng(0)
    for r, c in grid.state_cells[rng.choice(grid.n_states, 12, replace=False)]:
        space = sim.walls(edges)
        for _ in range(25):
            angle, speed = rng.uniform(0, 2 * np.pi), rng.uniform(0, 3) * sim.speed_per_cell
            push = (c + 0.5, r + 0.5, speed * np.cos(angle), speed * np.sin(angle))
            assert sim.rollout_in(space, *push) == sim.rollout(edges, *push)


def test_the_estimate_equals_one_fresh_space_per_rollout(monkeypatch):
    """The whole estimate, with every rollout in a fresh space instead, has the same counts."""
    from maxent_grid.physics import _Simulator

    options = dict(rng=5, n_rollouts=12, angle_noise=0.4, speed_noise=0.4, slip=0.2)
    shared = physics_transitions(ROOM, **options)
    walls, rollout_in = _Simulator.walls, _Simulator.rollout_in

    def fresh_space_each_time(self, edges, *push):
        return rollout_in(self, walls(self, edges), *push)

    monkeypatch.setattr(_Simulator, "walls", lambda self, edges: edges)
    monkeypatch.setattr(_Simulator, "rollout_in", fresh_space_each_time)
    fresh = physics_transitions(ROOM, **options)
    np.testing.assert_array_equal(shared.successors, fresh.successors)
    np.testing.assert_array_equal(shared.counts, fresh.counts)


def test_agrees_exactly_with_the_deterministic_model_on_open_floor():
    est = physics_transitions(ROOM, rng=0, n_rollouts=20, **SMALL_NOISE)
    live = ~ROOM.mdp.terminal
    np.testing.assert_array_equal(dense(ROOM, est)[live], ROOM.mdp.to_dense()[live])


def test_agrees_with_the_analytic_slip_model_within_binomial_error():
    n, slip = 150, 0.2
    room = mg.GridWorld.from_text("....\n.#..\n....")
    est = physics_transitions(room, rng=1, n_rollouts=n, slip=slip, **SMALL_NOISE)
    got = dense(room, est)
    want = room.with_options(slip=slip).mdp.to_dense()
    assert np.all(got[want == 0] == 0)
    se = np.sqrt(want * (1 - want) / n)
    z = np.abs(got - want)[want > 0] / np.maximum(se[want > 0], 1e-12)
    assert z.max() < 4.5
    # And the aggregate: about 80% of pushes go where they aim.
    assert abs(got[want >= 0.8 - 1e-12].mean() - 0.8) < 0.03


def test_eight_connected_unobstructed_diagonals_agree():
    open_floor = mg.GridWorld.from_text("....\n....\n....\n....", connectivity=8)
    est = physics_transitions(open_floor, rng=0, n_rollouts=10, **SMALL_NOISE)
    got, want = dense(open_floor, est), open_floor.mdp.to_dense()
    interior = [
        open_floor.state_of(1, 1),
        open_floor.state_of(1, 2),
        open_floor.state_of(2, 1),
        open_floor.state_of(2, 2),
    ]
    np.testing.assert_array_equal(got[interior], want[interior])
    # At the border a blocked diagonal slides along the wall: physics differs from the grid.
    corner = open_floor.state_of(0, 0)
    up_right = 1
    assert want[corner, up_right, corner] == 1.0
    assert got[corner, up_right, open_floor.state_of(0, 1)] == 1.0


def test_walls_stop_the_puck():
    grid = mg.GridWorld.from_text("S#.")
    est = physics_transitions(grid, rng=0, n_rollouts=10, **SMALL_NOISE)
    right = 1
    assert dense(grid, est)[0, right, 0] == 1.0  # pushed into the wall: stays


def test_cached_models_load_without_pymunk_and_match_a_fresh_simulation():
    code = (
        "import sys, numpy as np\n"
        "from maxent_grid.physics import load_physics_map\n"
        "g = load_physics_map('classroom')\n"
        "assert 'pymunk' not in sys.modules\n"
        "print(g.n_states)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "21"
    for name in CACHED_MAPS:
        grid = load_physics_map(name)
        meta = cache_metadata(name)
        live = ~grid.mdp.terminal
        P = grid.mdp.to_dense()
        np.testing.assert_allclose(P.sum(axis=2)[live], 1.0, atol=1e-12)
        assert meta["n_escaped"] == 0
    grid = load_physics_map("classroom")
    meta = cache_metadata("classroom")
    settings = PhysicsSettings(**meta["settings"])
    states = [0, 12]
    fresh = physics_transitions(grid, rng=meta["seed"], settings=settings, states=states)
    got = dense(grid, fresh)[states]
    cached = grid.mdp.to_dense()[states]
    if meta["pymunk_version"] == fresh.pymunk_version:
        np.testing.assert_array_equal(got, cached)
    else:  # another pymunk build: allow a few rollouts to land differently
        assert np.abs(got - cached).max() <= 3 / settings.n_rollouts
    assert grid.slip == CACHED_MAPS["classroom"]["slip"]


def test_cache_is_small():
    from importlib import resources

    folder = resources.files("maxent_grid.assets").joinpath("physics")
    total = sum(len(f.read_bytes()) for f in folder.iterdir() if f.is_file())
    assert 0 < total < 1_000_000


def test_import_is_lazy_and_missing_pymunk_is_explained(monkeypatch):
    code = (
        "import sys\n"
        "import maxent_grid, maxent_grid.continuous, maxent_grid.physics\n"
        "import maxent_grid.continuous.pymunk_world, maxent_grid.continuous.lane\n"
        "assert 'pymunk' not in sys.modules, 'pymunk imported eagerly'\n"
        "assert 'matplotlib' not in sys.modules, 'matplotlib imported eagerly'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    monkeypatch.setitem(sys.modules, "pymunk", None)  # "not installed"
    with pytest.raises(ImportError, match="pip install pymunk"):
        physics_transitions(ROOM, n_rollouts=1)
    with pytest.raises(ImportError, match="pip install pymunk"):
        from_physics("S..")
    from maxent_grid.continuous.pymunk_world import PymunkCar

    with pytest.raises(ImportError, match="pip install pymunk"):
        PymunkCar()


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(slip=1.0), ValueError, r"slip == 1.0, must be < 1"),
        (dict(angle_noise=-0.1), ValueError, r"angle_noise == -0.1, must be >= 0"),
        (dict(n_rollouts=0), ValueError, r"n_rollouts == 0, must be >= 1"),
        (dict(n_rollouts=2.5), TypeError, r"n_rollouts must be an integer"),
        (dict(puck_radius=0.6), ValueError, r"puck_radius == 0.6, must be < 0.5"),
        (dict(rng=-3), ValueError, r"rng == -3, an int seed must be >= 0"),
        (dict(rng="x"), TypeError, r"rng must be an int seed"),
        (dict(states=[99]), ValueError, r"states must be state indices in 0..17"),
        # (probe 5: was "dt == 0.0167 is too coarse ... use dt < 0.003", unreachable advice)
        (dict(sim_time=1e-9), ValueError, r"sim_time == 1e-09 is shorter than one time step"),
    ],
)
def test_physics_rejects_bad_input(kwargs, error, match):
    with pytest.raises(error, match=match):
        physics_transitions(ROOM, **kwargs)


def test_bad_map_and_grid_arguments():
    with pytest.raises(TypeError, match="grid must be a GridWorld"):
        physics_transitions("S..")
    with pytest.raises(ValueError, match="unknown map character"):
        from_physics("S.?")
    with pytest.raises(ValueError, match="has no cached physics model"):
        load_physics_map("campus")


def test_cut_corners_and_options_a_gridworld_ignores_are_refused():
    """The puck never passes a wall corner diagonally, so a grid claiming cut_corners=True
    would be rebuilt (with_options) with dynamics the estimate does not have; terrain names
    and a name given with a GridWorld were silently dropped."""
    with pytest.raises(ValueError, match=r"cut_corners=True describes diagonal moves past"):
        from_physics(".....\n.#...\n.....", connectivity=8, cut_corners=True, n_rollouts=2)
    cutting = mg.GridWorld.from_text("....\n.#..", connectivity=8, cut_corners=True)
    with pytest.raises(ValueError, match=r"cut_corners=True describes"):
        from_physics(cutting, n_rollouts=2)
    with pytest.raises(ValueError, match=r"cut_corners=True describes"):
        from_physics("....\n.#..", connectivity=8, cut_corners=np.True_, n_rollouts=2)
    with pytest.raises(ValueError, match=r"^terrain_names and name apply to a text map"):
        from_physics(ROOM, terrain_names={".": "floor"}, name="x", n_rollouts=2)
    with pytest.raises(ValueError, match=r"^name applies to a text map or cells"):
        from_physics(ROOM, name="x", n_rollouts=2)


def test_a_diagonal_push_into_the_border_slides_along_it():
    """The documented difference from the analytic model with 8-connectivity: from the top
    row, up-right ends one cell to the right (the analytic model stays put); a straight push
    into the border stays put in both, and on open floor the diagonal lands where it aims."""
    grid = mg.GridWorld.from_text(".....\n.....\n.....", connectivity=8)
    est = from_physics(grid, n_rollouts=3, angle_noise=0.0, speed_noise=0.0, rng=0)
    up_right = next(a for a, move in enumerate(grid.actions) if tuple(move) == (-1, 1))
    up = next(a for a, move in enumerate(grid.actions) if tuple(move) == (-1, 0))
    P, analytic = est.mdp.to_dense(), grid.mdp.to_dense()
    top, middle = grid.state_of(0, 2), grid.state_of(1, 2)
    assert P[top, up_right, grid.state_of(0, 3)] == 1.0
    assert analytic[top, up_right, top] == 1.0
    assert P[top, up, top] == analytic[top, up, top] == 1.0
    assert P[middle, up_right, grid.state_of(0, 3)] == 1.0


def test_gridworld_from_physics_accepts_a_built_in_map_name():
    import maxent_grid as mg

    grid = mg.GridWorld.from_physics(
        "classroom", n_rollouts=4, angle_noise=0.0, speed_noise=0.0, rng=0
    )
    analytic = mg.load_map("classroom")
    assert grid.name == "classroom" and grid.n_states == analytic.n_states
    live = ~analytic.mdp.terminal  # terminal rows are ignored by every algorithm
    np.testing.assert_array_equal(grid.mdp.to_dense()[live], analytic.mdp.to_dense()[live])


def test_simulated_states_must_be_integer_and_non_terminal():
    goal = ROOM.goal_states[0]
    with pytest.raises(TypeError, match="states must hold integer state indices"):
        physics_transitions(ROOM, states=[0.7, 1.9])
    with pytest.raises(ValueError, match=rf"terminal state\(s\) \[{goal}\].*non-terminal"):
        physics_transitions(ROOM, states=[0, goal])


# ------------------------------------------------------------- time step and escapes

#: The probe's map: state 0 is S, state 1 the cell beyond the wall.
BEYOND_A_WALL = "S#..G"
COARSE = dict(n_rollouts=50, angle_noise=0.0, speed_noise=0.5, rng=0)


def test_a_time_step_too_coarse_for_the_puck_is_refused():
    """With dt=0.5 the puck tunnelled through the wall: P(S -> the cell beyond it) was 0.08,
    and from_physics returned that model without a word."""
    grid = mg.GridWorld.from_text(BEYOND_A_WALL)
    message = r"dt == 0\.5 is too coarse for puck_radius == 0\.25: the fastest push .* use dt <"
    with pytest.raises(ValueError, match=message):
        physics_transitions(grid, dt=0.5, **COARSE)
    with pytest.raises(ValueError, match=message):
        from_physics(BEYOND_A_WALL, dt=0.5, **COARSE)
    with pytest.raises(ValueError, match=r"dt == 1\.0 is too coarse"):
        from_physics(BEYOND_A_WALL, dt=1.0, **COARSE)
    with pytest.raises(ValueError, match=r"dt == 0\.5 is too coarse for puck_radius == 0\.4"):
        from_physics(BEYOND_A_WALL, dt=0.5, puck_radius=0.4, **COARSE)


def test_the_suggested_time_step_keeps_the_puck_out_of_walls():
    grid = mg.GridWorld.from_text(BEYOND_A_WALL)
    with pytest.raises(ValueError, match="use dt <") as info:
        physics_transitions(grid, dt=0.1, **COARSE)
    limit = float(str(info.value).split("use dt < ")[1].split(" ")[0])
    # the calibrated speed depends on dt a little: step below the suggestion until accepted
    dt = 0.99 * limit
    while True:
        try:
            estimate = physics_transitions(grid, dt=dt, **COARSE)
            break
        except ValueError:
            dt *= 0.9
    assert estimate.n_escaped == 0
    P = dense(grid, estimate)
    assert P[0, :, 1:].max() == 0.0  # S never reaches the cells beyond the wall
    grid = from_physics(BEYOND_A_WALL, dt=dt, **COARSE)
    assert grid.mdp.to_dense()[0, :, 1:].max() == 0.0


def test_from_physics_refuses_an_estimate_with_escaped_rollouts(monkeypatch):
    """from_physics ignored n_escaped; with the time-step check switched off, the old
    tunnelling comes back and from_physics now refuses the estimate."""
    import maxent_grid.physics as physics

    monkeypatch.setattr(physics, "_check_time_step", lambda *args, **kwargs: None)
    grid = mg.GridWorld.from_text(BEYOND_A_WALL)
    estimate = physics_transitions(grid, dt=0.5, **COARSE)
    assert estimate.n_escaped > 0  # still reported by the estimator
    with pytest.raises(
        ValueError,
        match=rf"{estimate.n_escaped} of 600 rollouts ended outside the free cells .* "
        r"lower dt \(now 0\.5\)",
    ):
        from_physics(BEYOND_A_WALL, dt=0.5, **COARSE)


def test_the_cache_names_a_missing_directory(tmp_path):
    """It raised FileNotFoundError on the temporary file ``x.npz.tmp``."""
    import maxent_grid.physics as physics

    target = tmp_path / "nodir" / "x.npz"
    with pytest.raises(ValueError, match=r"^path == .*x\.npz': the directory .*nodir' does not"):
        physics.write_physics_cache("classroom", target)
    assert list(tmp_path.iterdir()) == []


def test_the_cache_refuses_escaped_rollouts(monkeypatch, tmp_path):
    import json

    import maxent_grid.physics as physics

    monkeypatch.setattr(physics, "_check_time_step", lambda *args, **kwargs: None)
    spec = dict(CACHED_MAPS["classroom"], n_rollouts=5, speed_noise=0.5, dt=0.5)
    monkeypatch.setitem(CACHED_MAPS, "classroom", spec)
    target = tmp_path / "classroom.npz"
    with pytest.raises(ValueError, match="rollouts ended outside the free cells"):
        physics.write_physics_cache("classroom", target)
    assert list(tmp_path.iterdir()) == []

    # a cache file that records escapes is refused on loading
    with np.load(physics._physics_dir().joinpath("classroom.npz")) as data:
        arrays = {key: data[key] for key in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["n_escaped"] = 3
    arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    np.savez_compressed(target, **arrays)
    monkeypatch.setattr(physics, "_physics_dir", lambda: tmp_path)
    with pytest.raises(ValueError, match=r"records 3 rollouts that ended outside the free"):
        load_physics_map("classroom")


def test_cached_settings_pass_the_time_step_check_in_both_connectivities():
    for connectivity in (4, 8):
        grid = mg.load_map("classroom", connectivity=connectivity)
        settings = {k: v for k, v in CACHED_MAPS["classroom"].items() if k != "connectivity"}
        seed = settings.pop("seed")
        estimate = physics_transitions(grid, rng=seed, states=[0], **settings)
        assert estimate.n_escaped == 0


def test_physics_transitions_stay_read_only_when_pickled_or_copied():
    import copy
    import pickle

    estimate = physics_transitions(ROOM, rng=0, n_rollouts=2, states=[0, 1])
    for twin in (pickle.loads(pickle.dumps(estimate)), copy.deepcopy(estimate)):
        for name in ("successors", "probabilities", "counts", "states"):
            np.testing.assert_array_equal(getattr(twin, name), getattr(estimate, name))
            assert not getattr(twin, name).flags.writeable, name
        with pytest.raises(ValueError, match="read-only"):
            twin.probabilities[0, 0, 0] = 0.5
        assert twin.settings == estimate.settings and twin.n_escaped == estimate.n_escaped
