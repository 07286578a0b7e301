"""Fits of the model to targets: b values and ln P(mu) curves, measured (an unknown magnitude
unit, a detection limit, several settings) or made by jaxslip.

- `_comparison.py`: the magnitude offset (`FreeOffset`) and the normalization (`AllEvents`,
  `ObservedEvents`) of a curve's comparison with the model;
- `_curve_statistic.py`: the model's ln P at a curve's magnitudes for any offset, on fixed events;
- `_targets.py`: the targets (`BTarget`, `CurveTarget`) and curve files; `_lab_curve.py`: a curve
  binned from magnitudes as a lab bins it (its unit, its detection limit);
- `_ensembles.py`: one ensemble per fixed setting (`prepare_ensembles`);
- `_offset.py`: the best offset on fixed events; `_evaluation.py`: targets against events;
- `_fit.py`: the fit, its stages in order (`_stages/`: prepare, start, the optimizer loop with
  `_gauss_newton.py`'s steps or an optax optimizer, the final run, the errors, the report);
  `_uncertainty.py`, `_result.py`: its errors and result;
- `_profile.py`: the loss along each parameter; `_plot.py`: the plots;
- `_carlson_langer/`: the Carlson-Langer chain's fits (black-box finite differences).
"""

from ._carlson_langer import (
    CARLSON_LANGER_BOUNDS as CARLSON_LANGER_BOUNDS,
    fit_carlson_langer as fit_carlson_langer,
)
from ._comparison import (
    AbstractNormalization as AbstractNormalization,
    AllEvents as AllEvents,
    FreeOffset as FreeOffset,
    ObservedEvents as ObservedEvents,
)
from ._ensembles import prepare_ensembles as prepare_ensembles
from ._fit import fit as fit
from ._gauss_newton import GaussNewton as GaussNewton
from ._lab_curve import lab_curve as lab_curve
from ._plot import plot_fit as plot_fit, plot_fit_profile as plot_fit_profile
from ._profile import FitProfile as FitProfile, profile_fit as profile_fit
from ._result import FitResult as FitResult, TargetFit as TargetFit
from ._targets import (
    AbstractTarget as AbstractTarget,
    BTarget as BTarget,
    CurveTarget as CurveTarget,
    load_target_curve as load_target_curve,
    write_target_curve as write_target_curve,
)
