"""What happens when a constant step exceeds the predicted stability limit, before and during a run.

Before a run, `make_plan` predicts the largest stable constant step from the chain's highest
frequency (`predict_stable_dt`) and applies the integrator's `on_unstable_dt` policy: refuse
(raise `ValueError`, the default) or warn (`UnstableStepWarning`) and run anyway. During a run a
blow-up shows as a non-finite state or, when it grows slowly enough to stay finite for a chunk, as
blocks flung out of the potential while the step is above the limit; both give the run status
"unstable" (`classify_blow_up`).
"""

from __future__ import annotations

import enum
import math
import warnings


class OnUnstableDt(enum.Enum):
    """Policy for a constant `dt` above the predicted linear-stability limit.

    - `OnUnstableDt.REFUSE` (default): raise `ValueError` before the run, saying which step is
      stable.
    - `OnUnstableDt.WARN`: emit `jaxslip.UnstableStepWarning` and run anyway; a run that then blows
      up ends with status "unstable" (or raises `SimulationError` with `throw=True`).

    Linear stability is a prediction from the highest frequency of the linearized chain; a run can
    survive a slightly larger step while no block sits at the bottom of the deepest well. Use WARN
    to probe such steps (the stability map in benchmarks/ does).
    """

    REFUSE = "refuse"
    WARN = "warn"


class UnstableStepWarning(UserWarning):
    """A constant step above the predicted stability limit was allowed by `OnUnstableDt.WARN`."""


def apply_policy(
    policy: OnUnstableDt,
    dt: float,
    stable_dt: float,
    solver_label: str,
    omega_max: float,
    gamma: float,
    frequency_from: str = "",
) -> None:
    """Raise or warn, following `policy`, if `dt` exceeds `stable_dt`. `frequency_from` names
    the parameters that set `omega_max` (e.g. "s1=60, s2=20, k=250"), so that the message
    says which one to change."""
    if not dt > stable_dt:
        return
    source = f" from {frequency_from}" if frequency_from else ""
    what = (
        f"dt={dt:.4g} is above the stability limit {stable_dt:.4g} of {solver_label} for "
        f"these parameters (highest frequency {omega_max:.3g}{source}, gamma={gamma:g})"
    )
    if policy is OnUnstableDt.WARN:
        warnings.warn(
            f"{what}; running anyway (on_unstable_dt=OnUnstableDt.WARN): expect status 'unstable'",
            UnstableStepWarning,
            stacklevel=4,
        )
        return
    # a limit that is not a usable step (0, or below double precision's resolution of the run's
    # time): the parameters, not the step, are what to change
    smaller = (
        f"use dt <= {0.9 * stable_dt:.3g}"
        if stable_dt > 1e-12
        else f"no step is stable at gamma={gamma:g}: give a smaller gamma or a lower frequency"
    )
    raise ValueError(
        f"{what}; {smaller}, another solver, "
        "Integrator(on_unstable_dt=jaxslip.OnUnstableDt.WARN) to run with a warning, or "
        "Integrator(check_stability=False) to skip the check"
    )


def classify_blow_up(finite: bool, left_potential: bool, dt: float, stable_dt: float) -> bool:
    """Whether a failed chunk is a numerical blow-up rather than a physical excursion.

    A non-finite state always is. A chain that left the potential (whose length has a margin of
    several sites beyond any physical excursion) is one when the step exceeds the predicted limit:
    the linear instability grows by a bounded factor per step and can stay finite for a whole chunk.
    """
    if not finite:
        return True
    return left_potential and math.isfinite(stable_dt) and dt > stable_dt
