"""Honest statistics: when a fit holds too few events or independent groups for its value or its
error to mean anything, a `StatisticsWarning` says so in plain words, and an error bar is never
printed as exactly zero.

The thresholds, and why:

- `MIN_EVENTS = 100` events per fitted slope (the b window; each segment of the two-segment fit).
  The maximum-likelihood b of an exponential truncated to a window of t = b (hi - lo) has the
  relative standard error `1 / (t sqrt(n q(t)))`, `q(t) = 1/t^2 - 1/(4 sinh^2(t/2))`: at least
  `1 / sqrt(n)` (the untruncated limit), 10% at n = 100, and 35% at the standard set's t ~ 1
  (b ~ 0.22 over 4.6 units of mu). Below 100 events the error bar is a large part of b, the
  estimate is visibly skewed (its bias is of order b / n) and the asymptotic error itself is off.
- `MIN_GROUPS = 5` independent groups (realizations, or time blocks) behind a bootstrap error.
  With G groups the bootstrap standard deviation is biased low by `sqrt((G - 1) / G)` (30% at
  G = 2) and has a relative error of about `1 / sqrt(2 (G - 1))` (70% at G = 2, 35% at G = 5);
  G = 2 allows only 3 distinct resamples (AA, AB, BB), G = 5 allows 126.
- Two distant modes of mu_0: the sorted resampled values split where consecutive ones are more
  than `MODE_GAP_BINS = 3` bin widths apart (the breakpoint's own quantization is one bin width:
  it often sits on a bin centre), and at least two of the parts hold `MODE_MIN_SHARE = 15%` of
  the resamples each. A unimodal spread of s has gaps of about s / 10 in its central 70% with 200
  resamples, so a gap of 3 bin widths needs a spread wider than the whole fit range.
- `MAX_FAILED_SHARE = 10%`: when more resamples than that could not be fitted, the error
  describes only those that could.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

MIN_EVENTS = 100
MIN_GROUPS = 5
MODE_GAP_BINS = 3.0
MODE_MIN_SHARE = 0.15
MAX_FAILED_SHARE = 0.1

Statistic = Literal["b_maximum_likelihood", "b_least_squares", "mu_0", "b_prime"]
WarningKind = Literal[
    "few_events", "few_groups", "no_groups", "no_spread", "at_edge", "bimodal", "failed_resamples"
]
LABELS: dict[str, str] = {
    "b_maximum_likelihood": "b (maximum likelihood)",
    "b_least_squares": "b (least squares)",
    "mu_0": "mu_0",
    "b_prime": "b'",
}


@dataclasses.dataclass(frozen=True)
class StatisticsWarning:
    """A reason not to trust a statistic (or its error) as printed, in plain words.

    **Fields:**

    - `statistic`: `"b_maximum_likelihood"`, `"b_least_squares"`, `"mu_0"` or `"b_prime"` (the
      names of the scan dataset's variables).
    - `kind`: `"few_events"` (fewer than `MIN_EVENTS` in the fit), `"few_groups"` (fewer than
      `MIN_GROUPS` independent groups hold its events), `"no_groups"` (no groups: errors treat
      correlated events as independent), `"no_spread"` (every bootstrap resample gave the same
      value: no error bar), `"at_edge"` (mu_0 at an end of its search range: not determined),
      `"bimodal"` (mu_0's bootstrap distribution has distant modes), `"failed_resamples"`.
    - `message`: the plain-words text, without the statistic's name.
    """

    statistic: Statistic
    kind: WarningKind
    message: str

    def __str__(self) -> str:
        return f"{LABELS[self.statistic]}: {self.message}"


def _count_warnings(
    statistic: Statistic,
    n_events: int,
    what: str,
    n_groups_used: int | None,
    grouped: bool,
    n_failed: int,
    n_bootstrap: int,
) -> list[StatisticsWarning]:
    """The warnings every fit shares: too few events, too few groups, dropped resamples."""
    out = []
    if n_events < MIN_EVENTS:
        out.append(
            StatisticsWarning(
                statistic,
                "few_events",
                (
                    f"only {n_events} events in {what}; at least {MIN_EVENTS} are needed for the value "
                    "and its error to mean anything"
                ),
            )
        )
    if not grouped:
        out.append(
            StatisticsWarning(
                statistic,
                "no_groups",
                (
                    "no independent groups were given, so the error treats the events as independent; "
                    "they are not (they cluster in time), and the error is too small"
                ),
            )
        )
    elif n_groups_used is not None and n_groups_used < MIN_GROUPS:
        out.append(
            StatisticsWarning(
                statistic,
                "few_groups",
                (
                    f"only {n_groups_used} independent group(s) (realizations or long time blocks) hold "
                    f"the events of the fit; with fewer than {MIN_GROUPS} the error bar is a rough guess "
                    "(run more realizations)"
                ),
            )
        )
    if n_bootstrap and n_failed > MAX_FAILED_SHARE * n_bootstrap:
        out.append(
            StatisticsWarning(
                statistic,
                "failed_resamples",
                (
                    f"{n_failed} of {n_bootstrap} bootstrap resamples could not be fitted; the error "
                    "describes only those that could"
                ),
            )
        )
    return out


def _no_spread_warning(statistic: Statistic) -> StatisticsWarning:
    return StatisticsWarning(
        statistic,
        "no_spread",
        (
            "every bootstrap resample gave the same value (the groups that move it are too few: "
            "typically one group holds all the events of the fit), so its error is not available"
        ),
    )


# The smallest error printed with 3 decimals; smaller ones get 2 significant digits.
_THREE_DECIMALS_FROM = 0.0005


def format_error(stderr: float, decimals: int = 3) -> str:
    """An error bar as text: never "0.000" (2 significant digits where 3 decimals would round it
    to zero), "n/a" where it is nan."""
    if not (math.isfinite(stderr) and stderr > 0):
        return "n/a"
    if stderr >= _THREE_DECIMALS_FROM * 10 ** (3 - decimals):
        return f"{stderr:.{decimals}f}"
    return f"{stderr:.2g}"
