"""Gradients of event statistics: ensembles restarted from steady-state snapshots (common random
numbers, `_ensemble.py`, `_ensemble_run.py`), the statistics an ensemble is differentiated
through (`_ensemble_statistics.py`, built on the smooth versions of P(mu) and b in
`_smooth_statistics.py`), the estimators (`_estimators/`), with the differentiable window
integration the pathwise ones use (`_window.py`) and their diagnostics (`_tails.py`,
`_pathwise_growth.py`, `_gradient_check.py`, the Lyapunov exponents of the chain in
`_lyapunov.py`), and `differentiable_statistic`, a statistic as a JAX function with an estimator
for its derivative (`_differentiable_statistic.py`).
"""

from ._differentiable_statistic import (
    default_estimator as default_estimator,
    differentiable_statistic as differentiable_statistic,
)
from ._ensemble import Ensemble as Ensemble
from ._ensemble_run import EnsembleRun as EnsembleRun, Snapshot as Snapshot
from ._ensemble_statistics import (
    AbstractStatistic as AbstractStatistic,
    EventRate as EventRate,
    LeastSquaresB as LeastSquaresB,
    MaximumLikelihoodB as MaximumLikelihoodB,
    SmoothedLogDensity as SmoothedLogDensity,
)
from ._estimators import (
    AbstractGradientEstimator as AbstractGradientEstimator,
    CentralDifferences as CentralDifferences,
    FiniteDifferences as FiniteDifferences,
    GradientEstimate as GradientEstimate,
    PathwiseForward as PathwiseForward,
    PathwiseReverse as PathwiseReverse,
    Smoothed as Smoothed,
    check_names as check_names,
    estimate_value as estimate_value,
    parameter_sets as parameter_sets,
    resolve_theta as resolve_theta,
)
from ._gradient_check import (
    GradientCheck as GradientCheck,
    compare_to_reference as compare_to_reference,
)
from ._lyapunov import (
    LyapunovExponents as LyapunovExponents,
    lyapunov_exponents as lyapunov_exponents,
)
from ._pathwise_growth import PathwiseGrowth as PathwiseGrowth, pathwise_growth as pathwise_growth
from ._tails import tail_diagnostics as tail_diagnostics
from ._window import DIFFERENTIABLE as DIFFERENTIABLE
