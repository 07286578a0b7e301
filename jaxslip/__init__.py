"""jaxslip: a differentiable, vectorized JAX simulator of stick-slip dynamics.

A chain of blocks pulled over a random potential (the model of "Model of spatiotemporal dynamics
of stick-slip motion"), integrated with diffrax, with streaming slip-event detection and the
statistics P(mu), b and mu_0.
"""

from ._jax_configuration import configure as _configure

_configure()

from importlib.metadata import PackageNotFoundError, version as _version  # noqa: E402

# The model: the chain, its ends and initial state, the parameters and the random potential.
from ._model import (  # noqa: E402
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
from ._events import EnsembleEventDetector as EnsembleEventDetector  # noqa: E402
from ._events import EventDetector as EventDetector, Events as Events  # noqa: E402
from ._events import detect_events as detect_events, label_points as label_points  # noqa: E402
from ._io import SavedRun as SavedRun, load_run as load_run, replay as replay  # noqa: E402
from ._io import save_run as save_run  # noqa: E402
from ._events import EventOptions as EventOptions
from ._integration import Integrator as Integrator
from ._plotting import plot_event_times as plot_event_times
from ._plotting import plot_magnitude_distribution as plot_magnitude_distribution
from ._simulation import Plan as Plan, Run as Run, SimulationError as SimulationError
from ._simulation import make_plan as make_plan, simulate as simulate
from ._integration import RK4 as RK4, predict_stable_dt as predict_stable_dt
from ._statistics import BFit as BFit, CrossoverFit as CrossoverFit  # noqa: E402
from ._statistics import EventSummary as EventSummary  # noqa: E402
from ._statistics import MagnitudeDistribution as MagnitudeDistribution  # noqa: E402
from ._statistics import bootstrap_groups_from_time as bootstrap_groups_from_time  # noqa: E402
from ._statistics import fit_b_least_squares as fit_b_least_squares  # noqa: E402
from ._statistics import fit_b_maximum_likelihood as fit_b_maximum_likelihood  # noqa: E402
from ._statistics import fit_crossover as fit_crossover  # noqa: E402
from ._statistics import magnitude_distribution as magnitude_distribution  # noqa: E402
from ._statistics import summarize as summarize  # noqa: E402
from ._statistics import bootstrap_groups as bootstrap_groups

try:
    __version__ = _version("jaxslip")
except PackageNotFoundError:  # running from a source tree without installation
    __version__ = "0+unknown"

from ._simulation import CheckpointError as CheckpointError
from ._scans import plot_scan as plot_scan
from ._scans import scan as scan
from ._scans import ScanBatching as ScanBatching
from ._scans import CpuWorkers as CpuWorkers
from ._scans import ScanRegimes as ScanRegimes
from ._scans import ScanStatistics as ScanStatistics
from ._scans import ScanConfigurationError as ScanConfigurationError
from ._integration import SymplecticEuler as SymplecticEuler
from ._integration import VelocityVerlet as VelocityVerlet
from ._integration import OnUnstableDt as OnUnstableDt
from ._integration import UnstableStepWarning as UnstableStepWarning
from ._paper import plot_block_displacements as plot_block_displacements
from ._paper import plot_cumulative_displacement as plot_cumulative_displacement
from ._paper import plot_distribution_comparison as plot_distribution_comparison
from ._paper import plot_magnitude_time as plot_magnitude_time
from ._paper import plot_velocity_map as plot_velocity_map
from ._paper import Job as Job, paper_jobs as paper_jobs, reproduce as reproduce
from ._gradients import Ensemble as Ensemble
from ._gradients import Snapshot as Snapshot
from ._gradients import EnsembleRun as EnsembleRun
from ._fit import fit as fit
from ._fit import FitResult as FitResult
from ._fit import plot_fit as plot_fit
from ._gradients import AbstractStatistic as AbstractStatistic
from ._gradients import EventRate as EventRate
from ._gradients import LeastSquaresB as LeastSquaresB
from ._gradients import MaximumLikelihoodB as MaximumLikelihoodB
from ._gradients import SmoothedLogDensity as SmoothedLogDensity
from ._gradients import AbstractGradientEstimator as AbstractGradientEstimator
from ._gradients import GradientEstimate as GradientEstimate
from ._gradients import FiniteDifferences as FiniteDifferences
from ._gradients import Smoothed as Smoothed
from ._gradients import PathwiseForward as PathwiseForward
from ._gradients import PathwiseReverse as PathwiseReverse
from ._gradients import default_estimator as default_estimator
from ._gradients import differentiable_statistic as differentiable_statistic
from ._gradients import GradientCheck as GradientCheck
from ._gradients import compare_to_reference as compare_to_reference
from ._gradients import tail_diagnostics as tail_diagnostics
from ._gradients import PathwiseGrowth as PathwiseGrowth
from ._gradients import pathwise_growth as pathwise_growth
from ._fit import AbstractTarget as AbstractTarget
from ._fit import BTarget as BTarget, CurveTarget as CurveTarget
from ._fit import load_target_curve as load_target_curve
from ._fit import write_target_curve as write_target_curve
from ._gradients import estimate_value as estimate_value
