"""Statistics of event magnitudes: P(mu), the b value, the crossover mu_0 and the slope b'.

Host-side NumPy/SciPy: the simulator hands over one magnitude `mu = ln M` per event (paper Eq. 10)
and everything here works on those floats.

Conventions used throughout (docs/conventions.md, "Events" and "b"):

- **Natural-log b.** Every b here is the slope of `ln P = a - b mu` for the *natural-log* magnitude
  `mu = ln M`. Seismology's b for `log10` of the moment (moment magnitude `M_w = (2/3) log10 M + c`)
  is `1.5 x` this b.
- **b' sign.** The large-event slope uses the same form, `ln P = a' - b' mu`: `b' > 0` means P falls
  with mu, `b' < 0` means it rises.
- **Normalization.** `P_j = count_j / (n_total * bin_width)` with `n_total` = *all* events handed
  in, also those outside the bins shown (paper Sec. III).
- **Errors.** Events are correlated in time (they cluster within loading cycles, and through the
  wells under the chain for about N cycles), so honest standard errors come from a bootstrap over
  independent *groups*: realizations, or time blocks of at least N cycles
  (`bootstrap_groups_from_time`, `bootstrap_groups`). Without groups the bootstrap resamples single
  events and says so: that underestimates the error. A resample is a weighted sum of per-group
  histograms and window sums (`_bootstrap.py`), so all resamples cost one matrix product.
- **Honesty.** No error is ever 0: one the bootstrap cannot give is nan, with the reason. Too few
  events (< 100 per slope) or independent groups (< 5), a mu_0 at the end of its search range or
  with two distant modes: each fit's `warnings` say so in plain words (`_warnings.py`).

Where each lives: input checks `_checks.py`, P(mu) `_distribution.py`, the bootstrap
`_bootstrap.py`, b by least squares `_least_squares.py` and by maximum likelihood
`_maximum_likelihood.py` (both return a `BFit`, `_b_fit.py`), mu_0 and b' `_crossover.py` (the
two-segment fit of many histograms at once `_hinge.py`, with Brent's bounded search in lockstep
`_minimize.py`), the warnings and their thresholds `_warnings.py`, all of them together
`_summary.py`, and the statistics of a `Run` (its bootstrap groups) `_run_statistics.py`.
"""

from ._b_fit import BFit as BFit
from ._bootstrap import bootstrap_groups_from_time as bootstrap_groups_from_time
from ._crossover import CrossoverFit as CrossoverFit, fit_crossover as fit_crossover
from ._distribution import (
    MagnitudeDistribution as MagnitudeDistribution,
    magnitude_distribution as magnitude_distribution,
)
from ._least_squares import fit_b_least_squares as fit_b_least_squares
from ._maximum_likelihood import fit_b_maximum_likelihood as fit_b_maximum_likelihood
from ._run_statistics import bootstrap_groups as bootstrap_groups, summarize_run as summarize_run
from ._summary import (
    AUTOMATIC_WINDOW_END as AUTOMATIC_WINDOW_END,
    EventSummary as EventSummary,
    summarize as summarize,
)
from ._warnings import (
    MIN_EVENTS as MIN_EVENTS,
    MIN_GROUPS as MIN_GROUPS,
    StatisticsWarning as StatisticsWarning,
    format_error as format_error,
)
