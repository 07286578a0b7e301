"""Fits of the model to a target: the targets (a b value or an ln P(mu) curve, `_targets.py`),
the optax fit on ln(theta) with the validated gradient estimators (`_fit.py`) and its plot
(`_plot.py`)."""

from ._fit import FitResult as FitResult, fit as fit
from ._plot import plot_fit as plot_fit
from ._targets import (
    AbstractTarget as AbstractTarget,
    BTarget as BTarget,
    CurveTarget as CurveTarget,
    load_target_curve as load_target_curve,
    write_target_curve as write_target_curve,
)
