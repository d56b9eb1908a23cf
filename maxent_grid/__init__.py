"""maxent_grid: Maximum-Entropy inverse optimal control on grid worlds and tabular MDPs.

The core flow (chapter Sec. 7.2)::

    grid = mg.load_map("classroom")                      # or GridWorld.from_text(...)
    cost = grid.cost({"water": 5.0, "step_length": 1.0})  # features . weights
    sol = mg.soft_value_iteration(grid.mdp, cost, horizon=20)
    vis = mg.forward_visitation(grid.mdp, sol.policy)

``import maxent_grid`` imports neither matplotlib nor pymunk; plotting lives in
``maxent_grid.plot``.
"""

from .anomaly import (
    AnomalyDetector,
    AnomalyScores,
    AxisDeviations,
    GoalForecast,
    GradientDiagnostics,
    anomaly_roc_auc,
    anomaly_scores,
    axis_deviations,
    contamination_offset,
    fit_anomaly_detector,
    forecast_goals,
    forecast_visitation,
    gradient_diagnostics,
    score_demonstrations,
    step_surprise,
)
from .demos import (
    DemonstrationSet,
    infer_actions,
    list_example_demonstrations,
    load_demonstrations,
    load_example_demonstrations,
    save_demonstrations,
)
from .dp import (
    ExpectedVisitation,
    SoftSolution,
    Visitation,
    expected_visitation,
    forward_visitation,
    soft_value_iteration,
)
from .exceptions import ConvergenceWarning, StuckMassError
from .grid import ACTIONS_4, ACTIONS_8, GridWorld, make_random_map
from .interop import (
    ImportedMDP,
    TabularModel,
    from_gymnasium,
    from_tabular_model,
    register_gymnasium,
    to_tabular_model,
)
from .irl import (
    FunctionalFit,
    LinearFit,
    MLPCost,
    causal_nll_and_gradient,
    fit_max_margin,
    fit_maxent_kernel,
    fit_maxent_learch,
    fit_maxent_linear,
    fit_maxent_parametric,
    gradient_estimate,
    maxent_loss_and_gradient,
    mmd_rbf,
    moment_gap,
    temperature_sweep,
)
from .maps import DEFAULT_MAP, MapInfo, list_maps, load_map
from .mdp import TabularMDP
from .sampling import sample_from_cost, sample_trajectories, trajectory_log_likelihood
from .softmin import softmin, softmin_policy
from .trajectories import (
    Trajectory,
    check_trajectory,
    expected_feature_counts,
    feature_counts,
    trajectory_cost,
)

__version__ = "0.1.0"

__all__ = [
    "AnomalyDetector",
    "AnomalyScores",
    "AxisDeviations",
    "GoalForecast",
    "GradientDiagnostics",
    "anomaly_roc_auc",
    "anomaly_scores",
    "axis_deviations",
    "contamination_offset",
    "fit_anomaly_detector",
    "forecast_goals",
    "forecast_visitation",
    "gradient_diagnostics",
    "score_demonstrations",
    "step_surprise",
    "ACTIONS_4",
    "ACTIONS_8",
    "DEFAULT_MAP",
    "ConvergenceWarning",
    "StuckMassError",
    "ImportedMDP",
    "TabularModel",
    "from_gymnasium",
    "from_tabular_model",
    "register_gymnasium",
    "to_tabular_model",
    "DemonstrationSet",
    "FunctionalFit",
    "MLPCost",
    "fit_maxent_parametric",
    "gradient_estimate",
    "mmd_rbf",
    "moment_gap",
    "temperature_sweep",
    "LinearFit",
    "fit_max_margin",
    "fit_maxent_kernel",
    "fit_maxent_learch",
    "causal_nll_and_gradient",
    "fit_maxent_linear",
    "infer_actions",
    "list_example_demonstrations",
    "load_example_demonstrations",
    "load_demonstrations",
    "maxent_loss_and_gradient",
    "save_demonstrations",
    "ExpectedVisitation",
    "GridWorld",
    "MapInfo",
    "SoftSolution",
    "TabularMDP",
    "Trajectory",
    "Visitation",
    "check_trajectory",
    "expected_feature_counts",
    "expected_visitation",
    "feature_counts",
    "forward_visitation",
    "list_maps",
    "load_map",
    "make_random_map",
    "sample_from_cost",
    "sample_trajectories",
    "soft_value_iteration",
    "softmin",
    "softmin_policy",
    "trajectory_cost",
    "trajectory_log_likelihood",
]
