"""The package's shape: its public API, and an architecture that holds (docs/architecture.md).

- The public API is a literal list, taken from the tree before the restructuring into
  subpackages: every name stays importable from `jaxslip`, and no name appears by accident.
"""

import importlib
import types

import jaxslip

# `sorted(n for n in dir(jaxslip) if not n.startswith("_"))` before the restructuring (no
# submodule among them). `PackageNotFoundError` came in with `__version__`'s import and stays.
PUBLIC_API = [
    "AbstractBoundary", "AbstractGradientEstimator", "AbstractInitialCondition",
    "AbstractStatistic", "AbstractTarget", "BFit", "BTarget", "Chain", "CheckpointError",
    "CpuWorkers", "CrossoverFit", "CurveTarget", "Ensemble", "EnsembleEventDetector",
    "EnsembleRun", "EventDetector", "EventOptions", "EventRate", "EventSummary", "Events",
    "FiniteDifferences", "FitResult", "Free", "Given", "GradientCheck", "GradientEstimate",
    "Integrator", "Job", "LeastSquaresB", "MagnitudeDistribution", "MaximumLikelihoodB",
    "OnUnstableDt", "PackageNotFoundError", "Params", "PathwiseForward", "PathwiseGrowth",
    "PathwiseReverse", "Periodic", "Plan", "Potential", "RK4", "RandomOffsets", "Run", "SavedRun",
    "ScanBatching", "ScanConfigurationError", "ScanRegimes", "ScanStatistics", "SimulationError",
    "Smoothed", "SmoothedLogDensity", "Snapshot", "SymplecticEuler", "Uniform",
    "UnstableStepWarning", "VelocityVerlet", "bootstrap_groups", "bootstrap_groups_from_time",
    "compare_to_reference", "default_estimator", "detect_events", "differentiable_statistic",
    "estimate_value", "fit", "fit_b_least_squares", "fit_b_maximum_likelihood", "fit_crossover",
    "label_points", "load_run", "load_target_curve", "magnitude_distribution", "make_plan",
    "paper_jobs", "pathwise_growth", "plot_block_displacements", "plot_cumulative_displacement",
    "plot_distribution_comparison", "plot_event_times", "plot_fit", "plot_magnitude_distribution",
    "plot_magnitude_time", "plot_scan", "plot_velocity_map", "predict_stable_dt", "replay",
    "reproduce", "save_run", "scan", "simulate", "summarize", "tail_diagnostics",
    "truncation_bound", "wells_per_side", "write_target_curve",
]


def test_public_api_is_unchanged():
    public = sorted(name for name in dir(jaxslip) if not name.startswith("_")
                    and not isinstance(getattr(jaxslip, name), types.ModuleType))
    assert public == PUBLIC_API
    assert not hasattr(jaxslip, "__all__")  # dir() is the API: nothing hides behind __all__
    for name in PUBLIC_API:
        namespace = {}
        exec(f"from jaxslip import {name}", namespace)
        assert namespace[name] is getattr(importlib.import_module("jaxslip"), name)
