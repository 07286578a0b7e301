"""jaxslip: a differentiable, vectorized JAX simulator of stick-slip dynamics.

A chain of blocks pulled over a random potential (the model of "Model of spatiotemporal dynamics
of stick-slip motion"), integrated with diffrax, with streaming slip-event detection and the
statistics P(mu), b and mu_0.

The public API, grouped by concept; each group comes from one subpackage (the folder tree is the
design, see docs/architecture.md).
"""

# ruff: noqa: E402 (the imports below must follow the JAX configuration)

# The global JAX configuration done at import (float64, CPU devices, whole compiled loops): it
# must run before anything starts JAX's backends, so before every other import of jaxslip.
from ._jax_configuration import configure as _configure

_configure()

# The model: the chain, its ends and initial state, the parameters and the random potential.
from ._model import (
    AbstractBoundary as AbstractBoundary,
    AbstractInitialCondition as AbstractInitialCondition,
    Chain as Chain,
    Free as Free,
    Given as Given,
    Params as Params,
    Periodic as Periodic,
    Potential as Potential,
    RandomOffsets as RandomOffsets,
    Uniform as Uniform,
    truncation_bound as truncation_bound,
    wells_per_side as wells_per_side,
)

# Integration: the options, the solvers and the stability limit of a constant step.
from ._integration import (
    RK4 as RK4,
    Integrator as Integrator,
    OnUnstableDt as OnUnstableDt,
    SymplecticEuler as SymplecticEuler,
    UnstableStepWarning as UnstableStepWarning,
    VelocityVerlet as VelocityVerlet,
    predict_stable_dt as predict_stable_dt,
)

# Events: slip events, their detection options and the streaming detectors.
from ._events import (
    EnsembleEventDetector as EnsembleEventDetector,
    EventDetector as EventDetector,
    EventOptions as EventOptions,
    Events as Events,
    detect_events as detect_events,
    label_points as label_points,
)

# Statistics of magnitudes: P(mu), b (least squares, maximum likelihood), mu_0 and b', errors.
from ._statistics import (
    BFit as BFit,
    CrossoverFit as CrossoverFit,
    EventSummary as EventSummary,
    MagnitudeDistribution as MagnitudeDistribution,
    bootstrap_groups as bootstrap_groups,
    bootstrap_groups_from_time as bootstrap_groups_from_time,
    fit_b_least_squares as fit_b_least_squares,
    fit_b_maximum_likelihood as fit_b_maximum_likelihood,
    fit_crossover as fit_crossover,
    magnitude_distribution as magnitude_distribution,
    summarize as summarize,
)

# Simulation: `simulate`, its resolved `Plan` and its `Run`, checkpoints of long runs.
from ._simulation import (
    CheckpointError as CheckpointError,
    Plan as Plan,
    Run as Run,
    SimulationError as SimulationError,
    make_plan as make_plan,
    simulate as simulate,
)

# Results files: save, load and replay a run.
from ._io import (
    SavedRun as SavedRun,
    load_run as load_run,
    replay as replay,
    save_run as save_run,
)

# Plots of a run.
from ._plotting import (
    plot_event_times as plot_event_times,
    plot_magnitude_distribution as plot_magnitude_distribution,
)

# Gradients: ensembles, differentiable statistics, estimators and their diagnostics.
from ._gradients import (
    AbstractGradientEstimator as AbstractGradientEstimator,
    AbstractStatistic as AbstractStatistic,
    Ensemble as Ensemble,
    EnsembleRun as EnsembleRun,
    EventRate as EventRate,
    FiniteDifferences as FiniteDifferences,
    GradientCheck as GradientCheck,
    GradientEstimate as GradientEstimate,
    LeastSquaresB as LeastSquaresB,
    MaximumLikelihoodB as MaximumLikelihoodB,
    PathwiseForward as PathwiseForward,
    PathwiseGrowth as PathwiseGrowth,
    PathwiseReverse as PathwiseReverse,
    Smoothed as Smoothed,
    SmoothedLogDensity as SmoothedLogDensity,
    Snapshot as Snapshot,
    compare_to_reference as compare_to_reference,
    default_estimator as default_estimator,
    differentiable_statistic as differentiable_statistic,
    estimate_value as estimate_value,
    pathwise_growth as pathwise_growth,
    tail_diagnostics as tail_diagnostics,
)

# Fits: targets, the optax fit and its plot.
from ._fit import (
    AbstractTarget as AbstractTarget,
    BTarget as BTarget,
    CurveTarget as CurveTarget,
    FitResult as FitResult,
    fit as fit,
    load_target_curve as load_target_curve,
    plot_fit as plot_fit,
    write_target_curve as write_target_curve,
)

# Parameter scans: the scan, its options, its workers and its phase diagram.
from ._scans import (
    CpuWorkers as CpuWorkers,
    ScanBatching as ScanBatching,
    ScanConfigurationError as ScanConfigurationError,
    ScanRegimes as ScanRegimes,
    ScanStatistics as ScanStatistics,
    plot_scan as plot_scan,
    scan as scan,
)

# The paper's reproduction: its runs, its figures and `reproduce`.
from ._paper import (
    Job as Job,
    paper_jobs as paper_jobs,
    plot_block_displacements as plot_block_displacements,
    plot_cumulative_displacement as plot_cumulative_displacement,
    plot_distribution_comparison as plot_distribution_comparison,
    plot_magnitude_time as plot_magnitude_time,
    plot_velocity_map as plot_velocity_map,
    reproduce as reproduce,
)

# The version, from the package metadata (`PackageNotFoundError` has been public since 0.1).
from importlib.metadata import PackageNotFoundError as PackageNotFoundError, version as _version

try:
    __version__ = _version("jaxslip")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"
