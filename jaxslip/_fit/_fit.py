r"""`jaxslip.fit`: fitting model parameters to one or several targets (b values, ln P(mu) curves)
with any optax optimizer or the default Gauss-Newton steps.

A fit runs in stages, each in its own module of `_stages/` and each handing one object to the
next: the arguments checked (`prepare` -> `FitProblem`), the start and the checks of the targets
against the model there (`start` -> `Start`), the optimizer loop over z = ln theta (`optimize` ->
`FitPath`), the averaged iterates and the final run there (`final_run` -> `FinalRun`), the errors
(`fit_errors` -> `FitErrors`) and the report (`report` -> `FitResult`). The ensembles of the fit
(`FitEnsembles`, `_ensembles.py`) are warm-started from run to run throughout.

**Result.** The fitted parameters are the average of the iterates over the last `average_last`
fraction of the steps (in z); a final run per ensemble at that average, as long as the averaged
steps together, gives the model's curves, the offset and the model's sampling variance. Standard
errors and correlations come from the curvature of the loss (`_uncertainty.py`), beside the
spread of the averaged iterates.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import optax

from .._gradients import AbstractGradientEstimator
from ._ensembles import FitEnsembles
from ._gauss_newton import GaussNewton
from ._result import FitResult
from ._stages import DEFAULT_BOUNDS, final_run, fit_errors, optimize, prepare, report, start

__all__ = ["DEFAULT_BOUNDS", "fit"]


def fit(
    targets,
    ensembles,
    names=("k", "gamma"),
    init: dict | None = None,
    *,
    optimizer: optax.GradientTransformation | GaussNewton | None = None,
    estimator: AbstractGradientEstimator | None = None,
    steps: int = 30,
    bounds: dict | None = None,
    average_last: float = 0.5,
    final_cycles: float | None = None,
    seed: int = 0,
    progress: bool = True,
    callback=None,
) -> FitResult:
    r"""Fit the named parameters so that the ensembles' statistics match the targets.

    **Arguments:**

    - `targets`: a target or a list of them: `jaxslip.BTarget(b=...)`, `jaxslip.CurveTarget(...)`
      (`load_target_curve`), each with its fixed `settings`. The loss is the sum of their chi^2.
    - `ensembles`: one `jaxslip.Ensemble` (for targets without settings), or one per target,
      prepared at its settings (`jaxslip.prepare_ensembles`), best at `init`.
    - `names`: the model parameters to fit, shared by every target (others stay at each
      ensemble's base values). May be empty when a curve's offset is free: then only the offset
      is fitted, at the ensembles' parameters, from one run each.
    - `init`: starting values `{name: value}` (default: the first ensemble's base parameters).
    - `optimizer`: `jaxslip.GaussNewton()` (the default: damped Gauss-Newton steps on a median
      of the recent Jacobians, `_gauss_newton.py`), or any optax optimizer acting on
      z = ln theta (`optax.adam(0.05)`: steps of about 5 % of theta whatever the gradient).
    - `estimator`: the gradient estimator (default: the validated one, `jaxslip.Smoothed()`;
      `jaxslip.CentralDifferences()` runs 2 P + 1 parameter sets per step instead, the centre
      being the step's own run: docs/gradients.md, "Over five seeds").
    - `steps`: optimizer steps (each one gradient estimate per ensemble).
    - `bounds`: `{name: (lo, hi)}` (default `DEFAULT_BOUNDS`: physical and RK4-stable).
    - `average_last`: fraction of the last steps whose iterates are averaged into the result.
    - `final_cycles`: collected cycles of the final run at the averaged parameters (its events
      give the fitted curves, the offset and the model's sampling variance in the errors);
      default: as many as the averaged steps saw together.
    - `seed`: the estimator's randomness (step i uses seed + i).
    - `progress`: a progress bar with the loss and the parameters.
    - `callback`: called as `callback(step, theta_dict, loss, estimate)` after every step
      (`estimate`: the `GradientEstimate`, a list of them with several ensembles).

    **Returns:** a `FitResult`.

    **Example:**

    ```python
    import jaxslip
    ensemble = jaxslip.Ensemble.prepare(jaxslip.Params(k=250.0, gamma=3.0),
                                        jaxslip.Chain(n_blocks=16), realizations=4,
                                        burn_cycles=2, relax_cycles=0.5, cycles=1)
    result = jaxslip.fit(jaxslip.BTarget(b=0.3), ensemble, names=("gamma",), steps=5)
    print(result.params, result.stderr)
    ```
    """
    start_time = time.perf_counter()
    problem = prepare(
        targets,
        ensembles,
        names,
        init,
        optimizer=optimizer,
        estimator=estimator,
        steps=steps,
        bounds=bounds,
        average_last=average_last,
        final_cycles=final_cycles,
    )
    fit_ensembles = FitEnsembles(problem.targets, problem.ensembles)
    beginning = start(problem, fit_ensembles)
    path = optimize(
        problem, fit_ensembles, beginning, seed=seed, progress=progress, callback=callback
    )
    final = final_run(problem, fit_ensembles, path)
    errors = fit_errors(problem, path, final)
    return report(
        problem, fit_ensembles, path, final, errors, wall_time=time.perf_counter() - start_time
    )
