r"""How a measured curve is compared with the model: the unit of its magnitudes and its
normalization.

A lab measures moments in its own unit, so its magnitudes are the model's shifted by an unknown
constant,

$$\mu_{\rm lab} = \mu_{\rm model} + c ,$$

and it sees only the events above its detection limit, so it normalizes P(mu) by the events it
saw, not by every event the model makes. Both are properties of the *comparison*, not of the
simulation: changing c or the normalization changes no trajectory, only the statistic of the same
events.

- The offset c of a `CurveTarget` is a number (known: 0 for a curve jaxslip made) or
  `FreeOffset()`: fitted with the model's parameters. A free offset costs no simulation: the fit
  minimizes the loss over c exactly on the events of every run (a grid search and a bounded
  1-D refinement), and its derivatives are analytic in the kernel-smoothed ln P.
- The normalization is `AllEvents()` (the paper's: events per unit mu over all the model's events)
  or `ObservedEvents()`: over the model's events inside the curve's magnitude range after the
  offset (`[mu_1 - w/2, mu_n + w/2]` in the curve's units, w the bin width), or inside a range the
  lab gives (`ObservedEvents(mu_range=(lo, hi))`, hi may be `math.inf`).
"""

from __future__ import annotations

import abc
import math

import equinox as eqx

OFFSET_NAME = "magnitude_offset"  # the offset's name among a fit's parameters


def _pair_or_none(value):
    if value is None:
        return None
    try:
        lo, hi = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"expected a pair (lo, hi) of numbers, got {value!r}") from None
    return lo, hi


class FreeOffset(eqx.Module):
    r"""The magnitude offset c (`mu_target = mu_model + c`) as a fitted parameter.

    The fit reports it as `params["magnitude_offset"]` with its standard error, and every target
    with a `FreeOffset` shares the one offset (one lab, one unit).

    **Arguments:**

    - `bounds`: optional `(lo, hi)` for c, in magnitude units (natural log of the moment's unit
      ratio); default: every offset at which the curve overlaps the model's events.

    **Example:**

    ```python
    import jaxslip
    target = jaxslip.CurveTarget(mu=[-1.0, -0.5, 0.0], log_density=[-1.2, -1.4, -1.7],
                                 magnitude_offset=jaxslip.FreeOffset(bounds=(0.0, 10.0)))
    ```
    """

    bounds: tuple[float, float] | None = eqx.field(
        static=True, default=None, converter=_pair_or_none
    )

    def __check_init__(self):
        if self.bounds is not None:
            lo, hi = self.bounds
            if math.isnan(lo) or math.isnan(hi) or not lo < hi:
                raise ValueError(
                    f"FreeOffset bounds {self.bounds} must satisfy lo < hi (infinite ends allowed)"
                )

    def __str__(self):
        return (
            "free" if self.bounds is None else f"free in [{self.bounds[0]:g}, {self.bounds[1]:g}]"
        )


class AbstractNormalization(eqx.Module):
    """Which of the model's events P(mu) is normalized by (see the module docstring)."""

    @abc.abstractmethod
    def range_for(self, points, bin_width: float) -> tuple[float, float] | None:
        """The range of target magnitudes whose events normalize P, or None for all events."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description."""


class AllEvents(AbstractNormalization):
    """The paper's normalization: events per unit mu over *all* the model's events (a curve that
    jaxslip made, or a measured one normalized by every event, seen or not)."""

    def range_for(self, points, bin_width):
        return None

    @property
    def label(self):
        return "all events"


class ObservedEvents(AbstractNormalization):
    r"""Normalize the model's P by its events inside the curve's magnitude range, after the offset:
    what a lab does when it divides by the events it saw.

    The model's count there is the kernel mass of its events in the range (as its binned counts),
    so it is smooth in the offset.

    **Arguments:**

    - `mu_range`: `(lo, hi)` in the curve's units (hi may be `math.inf`: every event above the
      detection limit lo); default: the curve's bins, `[mu_1 - w/2, mu_n + w/2]`.
    """

    mu_range: tuple[float, float] | None = eqx.field(
        static=True, default=None, converter=_pair_or_none
    )

    def __check_init__(self):
        if self.mu_range is not None:
            lo, hi = self.mu_range
            if not (math.isfinite(lo) and not math.isnan(hi) and lo < hi):
                raise ValueError(
                    f"ObservedEvents mu_range {self.mu_range} must be (lo, hi) with "
                    "lo finite and lo < hi (hi may be inf)"
                )

    def range_for(self, points, bin_width):
        if self.mu_range is not None:
            return self.mu_range
        return (min(points) - 0.5 * bin_width, max(points) + 0.5 * bin_width)

    @property
    def label(self):
        if self.mu_range is None:
            return "observed events (the curve's range)"
        return f"observed events (mu in [{self.mu_range[0]:g}, {self.mu_range[1]:g}])"
