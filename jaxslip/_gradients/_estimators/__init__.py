"""Gradient estimators of ensemble statistics: the interface and the shared helpers (`_base.py`),
finite differences with common random numbers (`_finite_differences.py`: the reference, and
`CentralDifferences`, its three-point case), the pathwise (autodiff) estimators over windows of a
run (`_pathwise.py`) and the Gaussian-smoothed one (`_smoothed.py`). Which is valid where:
docs/gradients.md."""

from ._base import (
    AbstractGradientEstimator as AbstractGradientEstimator,
    GradientEstimate as GradientEstimate,
    check_names as check_names,
    estimate_value as estimate_value,
    parameter_sets as parameter_sets,
    resolve_theta as resolve_theta,
)
from ._finite_differences import (
    CentralDifferences as CentralDifferences,
    FiniteDifferences as FiniteDifferences,
)
from ._pathwise import PathwiseForward as PathwiseForward, PathwiseReverse as PathwiseReverse
from ._smoothed import Smoothed as Smoothed
