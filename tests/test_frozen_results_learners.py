"""Result objects of the learners, anomaly tools and continuous solvers stay frozen.

Every result class here is a frozen dataclass whose array fields are read-only.  These
tests prove the same holds after a pickle round trip and a deep copy (numpy gives back
writeable arrays otherwise), that values survive the round trip, and that the restored
object is still usable (a detector still scores, a cost function still evaluates).
"""

from __future__ import annotations

import copy
import dataclasses
import pickle
import warnings

import numpy as np
import pytest

import maxent_grid as mg
from maxent_grid import anomaly as an
from maxent_grid import continuous as mc
from maxent_grid import irl

HORIZON = 6


def _grid() -> mg.GridWorld:
    return mg.GridWorld.from_text("S..\n...\n..G")


def _demos(grid: mg.GridWorld, n: int = 8):
    cost = grid.cost({"step_length": 1.0})
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=HORIZON, temperature=1.0)
    return cost, mg.sample_trajectories(grid.mdp, sol, n, rng=0)


def _lqr():
    dt = 0.1
    dyn = mc.LinearDynamics([[1.0, dt], [0.0, 1.0]], [[0.0], [dt]])
    return dyn, mc.soft_lqr(
        dyn.A, dyn.B, np.eye(2), np.eye(1), horizon=5, temperature=1.0, Qf=np.eye(2)
    )


def _build(name: str):  # noqa: C901 (one branch per class)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # short fits: ConvergenceWarning
        return _build_quietly(name)


def _build_quietly(name: str):  # noqa: C901 (one branch per class)
    grid = _grid()
    phi = grid.features
    cost, demos = _demos(grid)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "LinearFit":
            return mg.fit_maxent_linear(grid.mdp, phi, demos, horizon=HORIZON, max_iter=5)
        if name == "FitHistory":
            return mg.fit_maxent_linear(grid.mdp, phi, demos, horizon=HORIZON, max_iter=5).history
        if name == "FunctionalFit":
            return mg.fit_maxent_learch(
                grid.mdp, phi, demos, horizon=HORIZON, n_rounds=3, regressor="linear"
            )
        if name == "BoostedCost":
            return mg.fit_maxent_learch(
                grid.mdp, phi, demos, horizon=HORIZON, n_rounds=3
            ).cost_function
        if name == "ParametricFit":
            return mg.fit_maxent_parametric(
                grid.mdp, phi, demos, horizon=HORIZON, model=irl.MLPCost(phi.shape[-1], (3,)),
                max_iter=3,
            )  # fmt: skip
        if name == "Problem":
            return irl.linear.make_problem(grid.mdp, phi, demos, horizon=HORIZON)
        if name == "LinearCost":
            return irl.LinearCost(phi.shape[-1])
        if name == "MLPCost":
            return irl.MLPCost(phi.shape[-1], (3,))
        if name == "MomentGap":
            vis = mg.expected_visitation(grid.mdp, cost, horizon=HORIZON)
            return irl.moment_gap(phi, demos, vis)
        if name == "GradientEstimate":
            return irl.gradient_estimate(phi, demos[:4], demos[4:])
        if name == "TemperatureSweep":
            return mg.temperature_sweep(
                grid, demos, [1.0, 0.0], horizon=HORIZON, held_out=demos, n_rounds=3
            )
        if name == "AnomalyScores":
            return an.score_demonstrations(grid.mdp, cost, demos, horizon=HORIZON)
        if name == "AnomalyDetector":
            return an.fit_anomaly_detector(grid.mdp, cost, demos, horizon=HORIZON)
        if name == "AxisDeviations":
            return an.axis_deviations(grid, cost, demos, horizon=HORIZON)
        if name == "GradientDiagnostics":
            return an.gradient_diagnostics(grid.mdp, cost, phi, demos, horizon=HORIZON)
        if name == "GoalForecast":
            prefix = mg.Trajectory(demos[0].states[:2], demos[0].actions[:1])
            return an.forecast_visitation(grid.mdp, cost, prefix, [8, 2], horizon=HORIZON)
    dyn, lqr = _lqr()
    x0 = np.array([1.0, 0.0])
    if name == "SoftLQRResult":
        return lqr
    if name == "GaussianMarginals":
        return lqr.marginals(x0)
    cost_c = mc.QuadraticCost(np.eye(2), np.eye(1), Qf=np.eye(2))
    sol = mc.ilqr(dyn, cost_c, x0, np.zeros((5, 1)))
    if name == "ILQRResult":
        return sol
    samples = mc.sample_laplace(dyn, sol, rng=0, n_samples=20)
    if name == "TrajectorySamples":
        return samples
    if name == "ControlDeviations":
        return mc.control_deviations(sol, samples.x, samples.u)
    if name == "ControlAnomalies":
        return mc.detect_control_anomalies(sol, samples.x, samples.u, axis=0, k=2.0)
    features = mc.WeightedCost(
        [
            mc.TrackingCost([1.0, 0.0], n_control=1, terminal_weight=[1.0, 0.0], name="pos"),
            mc.TrackingCost([0.0, 0.0], control_weight=[1.0], name="effort"),
        ]
    )
    if name in ("LaplaceFit", "LaplaceObjective"):
        fit = mc.fit_laplace(dyn, features, samples.x, samples.u, max_iter=3)
        return fit if name == "LaplaceFit" else fit.objective
    if name == "LaneProblem":
        return mc.make_lane_problem()
    if name == "LinearDynamics":
        return dyn
    if name == "QuadraticCost":
        return cost_c
    if name == "WeightedCost":
        return features
    raise AssertionError(name)


CLASSES = [
    "LinearFit", "FitHistory", "FunctionalFit", "BoostedCost", "ParametricFit", "MomentGap",
    "GradientEstimate", "TemperatureSweep", "AnomalyScores", "AnomalyDetector",
    "AxisDeviations", "GradientDiagnostics", "GoalForecast", "SoftLQRResult",
    "GaussianMarginals", "ILQRResult", "TrajectorySamples", "ControlDeviations",
    "ControlAnomalies", "LaplaceFit", "LaplaceObjective", "LaneProblem", "Problem",
    "LinearDynamics", "QuadraticCost", "WeightedCost",
]  # fmt: skip


#: Modules whose classes these tests cover (a Trajectory or a TabularMDP inside a result
#: is covered by the tests of its own module).
OWN_MODULES = ("maxent_grid.irl", "maxent_grid.anomaly", "maxent_grid.continuous")


def _frozen(value) -> bool:
    """A frozen dataclass instance of the modules covered here (the weak learners inside
    a BoostedCost are mutable estimators, like scikit-learn's, and are not looked into)."""
    return (
        dataclasses.is_dataclass(value)
        and not isinstance(value, type)
        and type(value).__dataclass_params__.frozen
        and type(value).__module__.startswith(OWN_MODULES)
    )


def _arrays(value, path="obj", depth=0):
    """Every ndarray reachable through dataclass fields, tuples, lists and dicts."""
    if depth > 4:
        return
    if isinstance(value, np.ndarray):
        yield path, value
    elif _frozen(value):
        for f in dataclasses.fields(value):
            yield from _arrays(getattr(value, f.name), f"{path}.{f.name}", depth + 1)
    elif isinstance(value, mc.Cost | mc.Dynamics):
        for key, item in vars(value).items():
            yield from _arrays(item, f"{path}.{key}", depth + 1)
    elif isinstance(value, tuple | list):
        for i, item in enumerate(value):
            yield from _arrays(item, f"{path}[{i}]", depth + 1)
    elif isinstance(value, dict):
        for key, item in value.items():
            yield from _arrays(item, f"{path}[{key!r}]", depth + 1)


@pytest.fixture(scope="module", params=CLASSES)
def result(request):
    obj = _build(request.param)
    assert type(obj).__name__ == request.param
    return obj


def test_arrays_are_read_only_when_constructed(result):
    arrays = list(_arrays(result))
    writeable = [path for path, a in arrays if a.flags.writeable]
    assert not writeable


@pytest.mark.parametrize(
    "round_trip",
    [lambda o: pickle.loads(pickle.dumps(o)), copy.deepcopy],
    ids=["pickle", "deepcopy"],
)
def test_round_trip_keeps_arrays_read_only_and_values(result, round_trip):
    restored = round_trip(result)
    before = dict(_arrays(result))
    after = dict(_arrays(restored))
    assert before.keys() == after.keys()
    for path, array in after.items():
        assert not array.flags.writeable, path
        np.testing.assert_array_equal(array, before[path], err_msg=path)
        if array.size:
            with pytest.raises(ValueError, match="read-only"):
                array.reshape(-1)[0] = 99.0
    if dataclasses.is_dataclass(result):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(restored, dataclasses.fields(result)[0].name, None)


def _pickled(obj):
    return pickle.loads(pickle.dumps(obj))


@pytest.mark.parametrize("round_trip", [_pickled, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_the_probe_write_into_a_restored_fit_is_refused(round_trip):
    fit = round_trip(_build("LinearFit"))
    with pytest.raises(ValueError, match="read-only"):
        fit.weights[0] = 99.0
    with pytest.raises(ValueError, match="read-only"):
        fit.history.loss[0] = 99.0


@pytest.mark.parametrize("round_trip", [_pickled, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_restored_objects_are_still_usable(round_trip):
    grid = _grid()
    _, demos = _demos(grid)
    detector = _build("AnomalyDetector")
    restored = round_trip(detector)
    np.testing.assert_array_equal(restored.score_samples(demos), detector.score_samples(demos))
    np.testing.assert_array_equal(restored.predict(demos), detector.predict(demos))
    # the detector's soft solution (its own field) is read-only too
    for name in ("values", "q_values", "policy"):
        assert not getattr(restored.solution, name).flags.writeable, name
    boosted = _build("BoostedCost")
    np.testing.assert_array_equal(round_trip(boosted)(grid.features), boosted(grid.features))
    lqr = _build("SoftLQRResult")
    x0 = np.array([1.0, 0.0])
    assert round_trip(lqr).log_partition(x0) == lqr.log_partition(x0)
    lane = _build("LaneProblem")
    again = round_trip(lane)
    x, u = np.zeros((3, 4)), np.zeros((3, 2))
    np.testing.assert_array_equal(again.cost.stage(x, u, 0), lane.cost.stage(x, u, 0))
    assert not again.cost.weights.flags.writeable
    assert not again.cost.terms[-1].normal.flags.writeable
    fit = _build("ParametricFit")
    np.testing.assert_array_equal(
        round_trip(fit).model.value(fit.params, grid.features.reshape(-1, 2)),
        fit.model.value(fit.params, grid.features.reshape(-1, 2)),
    )


def test_private_caches_are_dropped_but_fields_kept():
    fit = _build("MomentGap")
    object.__setattr__(fit, "_cache", np.zeros(3))
    restored = _pickled(fit)
    assert not hasattr(restored, "_cache")
    assert restored.max_abs == fit.max_abs and restored.l2 == fit.l2
