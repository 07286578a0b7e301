"""jaxslip: a differentiable, vectorized JAX simulator of stick-slip dynamics.

A chain of blocks pulled over a random potential (the model of "Model of spatiotemporal dynamics
of stick-slip motion"), integrated with diffrax, with streaming slip-event detection and the
statistics P(mu), b and mu_0.

The public API, grouped by concept; each group comes from one subpackage (the folder tree is the
design, see docs/architecture.md). A name is imported from its subpackage when it is first used
(`jaxslip.scan` loads the scans, and what they need, on first access): `import jaxslip` itself
costs little more than `import jax` (benchmarks/HISTORY.md, "Time to a result").
"""

# The global JAX configuration done at import (float64, CPU devices, whole compiled loops, the
# compilation cache): it must run before anything starts JAX's backends, so before every other
# import of jaxslip.
from ._jax_configuration import configure as _configure

_configure()

from importlib import import_module as _import_module
from importlib.metadata import PackageNotFoundError, version as _version

# Subpackage -> the public names it defines.
_API: dict[str, tuple[str, ...]] = {
    # The model: the chain, its ends and initial state, the parameters and the random potential.
    "_model": (
        "AbstractBoundary",
        "AbstractInitialCondition",
        "Chain",
        "Free",
        "FreeLiteral",
        "Given",
        "Params",
        "Periodic",
        "Potential",
        "RandomOffsets",
        "Uniform",
        "truncation_bound",
        "wells_per_side",
        # the Carlson-Langer chain: its parameters and friction laws
        "AbstractFrictionLaw",
        "CarlsonLangerParams",
        "Law1989",
        "Law1991",
    ),
    # Integration: the options, the solvers and the stability limit of a constant step.
    "_integration": (
        "RK4",
        "Integrator",
        "OnUnstableDt",
        "SymplecticEuler",
        "UnstableStepWarning",
        "VelocityVerlet",
        "predict_stable_dt",
    ),
    # Events: slip events, their detection options and the streaming detectors.
    "_events": (
        "EnsembleEventDetector",
        "EventDetector",
        "EventOptions",
        "Events",
        "detect_events",
        "label_points",
    ),
    # Statistics of magnitudes: P(mu), b (least squares, maximum likelihood), mu_0 and b', errors.
    "_statistics": (
        "BFit",
        "CrossoverFit",
        "EventSummary",
        "MagnitudeDistribution",
        "bootstrap_groups",
        "bootstrap_groups_from_time",
        "fit_b_least_squares",
        "fit_b_maximum_likelihood",
        "fit_crossover",
        "magnitude_distribution",
        "summarize",
    ),
    # Simulation: `simulate`, its resolved `Plan` and its `Run`, checkpoints of long runs.
    "_simulation": (
        "CarlsonLangerPlan",
        "CheckpointError",
        "Plan",
        "Run",
        "SimulationError",
        "make_plan",
        "simulate",
    ),
    # Results files: save, load and replay a run.
    "_io": ("SavedRun", "load_run", "replay", "save_run"),
    # Plots of a run.
    "_plotting": ("plot_event_times", "plot_magnitude_distribution"),
    # Gradients: ensembles, differentiable statistics, estimators and their diagnostics.
    "_gradients": (
        "AbstractGradientEstimator",
        "AbstractStatistic",
        "CentralDifferences",
        "Ensemble",
        "EnsembleRun",
        "EventRate",
        "FiniteDifferences",
        "GradientCheck",
        "GradientEstimate",
        "LeastSquaresB",
        "LyapunovExponents",
        "MaximumLikelihoodB",
        "PathwiseForward",
        "PathwiseGrowth",
        "PathwiseReverse",
        "Smoothed",
        "SmoothedLogDensity",
        "Snapshot",
        "compare_to_reference",
        "default_estimator",
        "differentiable_statistic",
        "estimate_value",
        "lyapunov_exponents",
        "pathwise_growth",
        "tail_diagnostics",
    ),
    # Fits: targets (curves with their magnitude unit and normalization, b values), one ensemble
    # per setting, the fit (Gauss-Newton or optax), its loss profiles and plots.
    "_fit": (
        "AbstractNormalization",
        "AbstractTarget",
        "AllEvents",
        "BTarget",
        "CurveTarget",
        "FitProfile",
        "FitResult",
        "FreeOffset",
        "GaussNewton",
        "ObservedEvents",
        "TargetFit",
        "fit",
        "fit_carlson_langer",
        "lab_curve",
        "load_target_curve",
        "plot_fit",
        "plot_fit_profile",
        "prepare_ensembles",
        "profile_fit",
        "write_target_curve",
    ),
    # Measured catalogs: reading one, its completeness and b, its curve to fit, the model's reach.
    "_catalogs": (
        "AbstractCatalogKind",
        "AbstractCompleteness",
        "Catalog",
        "CatalogStatistics",
        "GoodnessOfFit",
        "LogMoments",
        "Magnitudes",
        "MaximumCurvature",
        "ModelReach",
        "Moments",
        "ReachRange",
        "catalog_curve",
        "catalog_statistics",
        "describe_fit",
        "read_catalog",
    ),
    # Parameter scans: the scan, its options, its workers and its phase diagram.
    "_scans": (
        "CpuWorkers",
        "ScanBatching",
        "ScanConfigurationError",
        "ScanRegimes",
        "ScanStatistics",
        "plot_scan",
        "scan",
    ),
    # The paper's reproduction: its runs, its figures and `reproduce`; the two models compared.
    "_paper": (
        "Job",
        "paper_jobs",
        "plot_block_displacements",
        "plot_cumulative_displacement",
        "plot_distribution_comparison",
        "plot_magnitude_time",
        "plot_velocity_map",
        "reproduce",
        "compare_models",
    ),
}
_HOME = {name: module for module, names in _API.items() for name in names}
# (computed from _API, which pyright cannot follow: tests/test_architecture.py checks the list)
__all__ = sorted([*_HOME, "PackageNotFoundError", "__version__"])  # noqa: PLE0605  # pyright: ignore[reportUnsupportedDunderAll]


def __getattr__(name: str):
    module = _HOME.get(name)
    if module is None:
        raise AttributeError(f"module 'jaxslip' has no attribute {name!r}")
    value = getattr(_import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # the next access is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))


# The version, from the package metadata (`PackageNotFoundError` has been public since 0.1).
try:
    __version__ = _version("jaxslip")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"
