"""The summary of a run's magnitudes: b by both estimators, mu_0 and b', with their errors and
the text the CLI prints (`EventSummary`, `summarize`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._b_fit import BFit, _failed_b_fit
from ._checks import _check_bin_width, _check_count, _check_groups, _check_interval, _check_mu
from ._crossover import CrossoverFit, fit_crossover
from ._distribution import magnitude_distribution
from ._least_squares import fit_b_least_squares
from ._maximum_likelihood import fit_b_maximum_likelihood


@dataclasses.dataclass(frozen=True)
class EventSummary:
    """The magnitude statistics of one run or ensemble; `str(summary)` is the CLI's text.

    **Fields:**

    - `n_events`, `mu_max`, `fraction_positive` (events with mu > 0).
    - `window`: the b window `(lo, hi)` used (nan, nan if none could be chosen).
    - `window_is_automatic`: whether `window` was chosen as lo = centre of the most populated bin,
      hi = -1 (the paper's mu_0; see `summarize`).
    - `least_squares`, `maximum_likelihood`: `BFit`s of the natural-log b.
    - `crossover`: the `CrossoverFit` (mu_0, b').
    - `bin_width`, `n_groups` (`None`: no groups given).
    - `notes`: why fields are nan, if any are.
    """

    n_events: int
    mu_max: float
    fraction_positive: float
    window: tuple[float, float]
    window_is_automatic: bool
    least_squares: BFit
    maximum_likelihood: BFit
    crossover: CrossoverFit
    bin_width: float
    n_groups: int | None
    notes: str

    def format(self) -> str:
        """A short multi-line, human-readable text."""
        ls, ml, cross = self.least_squares, self.maximum_likelihood, self.crossover
        if self.n_groups is not None and self.n_groups >= 2:
            errors = f"errors: bootstrap over {self.n_groups} groups"
        else:
            errors = (
                "errors: no independent groups, so analytic for b and bootstrap over single events "
                "for mu_0, b' (too small for correlated events)"
            )
        how = "automatic: most populated bin to -1" if self.window_is_automatic else "given"
        lines = [
            (
                f"{self.n_events} events; mu_max = {self.mu_max:.3g}; "
                f"fraction with mu > 0 = {self.fraction_positive:.3g}"
            ),
            (
                "b (natural-log magnitude; seismic log10 b = 1.5 x this) for mu in "
                f"[{self.window[0]:.3g}, {self.window[1]:.3g}] ({how}):"
            ),
            f"  maximum likelihood  b = {ml.b:.3f} +/- {ml.stderr:.3f}  ({ml.n_used} events)",
            (
                f"  least squares       b = {ls.b:.3f} +/- {ls.stderr:.3f}  "
                f"({ls.n_bins or 0} bins of {self.bin_width:g})"
            ),
            (
                f"crossover mu_0 = {cross.mu_0:.3f} +/- {cross.stderr_mu_0:.3f}; large-event slope "
                f"b' = {cross.b_prime:.3f} +/- {cross.stderr_b_prime:.3f} (ln P = a' - b' mu)"
            ),
            errors,
        ]
        if self.notes:
            lines.append(f"notes: {self.notes}")
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.format()


AUTOMATIC_WINDOW_END = -1.0


def summarize(
    mu,
    *,
    groups=None,
    window: tuple[float, float] | None = None,
    bin_width: float = 0.25,
    n_bootstrap: int = 200,
    seed: int = 0,
) -> EventSummary:
    """All magnitude statistics of a run: b by both estimators, mu_0 and b', with errors.

    The crossover fit runs from the most populated bin (below it the detection threshold thins the
    smallest events, so P(mu) is incomplete there) to the large-event peak (the most populated bin
    with mu > 0, when there is one): the paper fits b' "from mu_0 to the peak in the positive mu
    side". With `window=None` the b window is the paper's small-event range, from the most
    populated bin to `AUTOMATIC_WINDOW_END` = -1 (the paper's mu_0); it is fixed rather than taken
    from the fitted mu_0 because the two-segment fit is unstable where P(mu) is not two exponentials
    (measured at the standard set: the fitted mu_0 jumped between -3.9 and 1.9 across runs). The
    window is held fixed in the bootstrap, so its own uncertainty is not in the b errors. Data that
    cannot support a fit give nan fields and a `notes` string; only malformed input raises.

    **Arguments:**

    - `mu`: 1-D array of all event magnitudes.
    - `groups`: optional group label per event (realization or time block) for the bootstrap.
    - `window`: `(lo, hi)` for b, or `None` for the automatic window.
    - `bin_width`: histogram bin width.
    - `n_bootstrap`: number of bootstrap resamples per statistic (0 switches it off).
    - `seed`: seed of the bootstrap's `numpy.random.Generator`.

    **Returns:**

    An `EventSummary`; `print(summary)` gives a short text.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    rng = np.random.default_rng(0)  # b = 1 up to mu_0 = -1, then b' = 1.5, continuous at mu_0
    small = rng.exponential(1.0, 20000) - 4.0
    mu = np.concatenate([small[small < -1.0], rng.exponential(1 / 1.5, 660) - 1.0])
    print(st.summarize(mu, groups=rng.integers(0, 20, mu.size), n_bootstrap=20))
    ```
    """
    mu = _check_mu(mu)
    groups = _check_groups(groups, mu.size)
    bin_width = _check_bin_width(bin_width)
    n_bootstrap = _check_count(n_bootstrap, "n_bootstrap", 0)
    if window is not None:
        window = _check_interval(window, "window")
    n_groups = None if groups is None else int(np.unique(groups).size)
    common = {"groups": groups, "n_bootstrap": n_bootstrap, "seed": seed}
    notes = []

    if mu.size:
        dist = magnitude_distribution(mu, bin_width=bin_width)
        mode_center = float(dist.centers[np.argmax(dist.counts)])
        mu_max, fraction_positive = float(mu.max()), float(np.mean(mu > 0))
    else:
        mode_center, mu_max, fraction_positive = math.nan, math.nan, math.nan
        notes.append("no events")
    upper = math.inf
    if mu.size:
        positive = dist.centers > 0
        if positive.any() and dist.counts[positive].max() > 0:
            peak = float(dist.centers[positive][np.argmax(dist.counts[positive])])
            # A peak at (or below) the mode leaves nothing to fit between them: fit to the end.
            upper = peak if peak > mode_center else math.inf
    crossover = fit_crossover(
        mu, bin_width=bin_width, fit_range=(mode_center, upper) if mu.size else None, **common
    )
    if not math.isfinite(crossover.mu_0):
        notes.append(f"crossover: {crossover.notes}")

    if window is None and math.isfinite(mode_center) and mode_center < AUTOMATIC_WINDOW_END - 1:
        b_window = (mode_center, AUTOMATIC_WINDOW_END)
    elif window is None:
        b_window = None
        notes.append(
            f"the automatic b window runs from the most populated bin ({mode_center:.3g}) to "
            f"{AUTOMATIC_WINDOW_END}, which leaves less than one unit of mu; pass window=(lo, hi)"
        )
    else:
        b_window = window
    if b_window is None:
        no_window = ((math.nan, math.nan), n_groups, "no b window")
        least_squares = _failed_b_fit("least_squares", *no_window)
        maximum_likelihood = _failed_b_fit("maximum_likelihood", *no_window)
    else:
        least_squares = fit_b_least_squares(mu, b_window, bin_width=bin_width, **common)
        maximum_likelihood = fit_b_maximum_likelihood(mu, b_window, **common)
    results = {
        "b (least squares)": least_squares,
        "b (maximum likelihood)": maximum_likelihood,
        "crossover": crossover,
    }
    if b_window is not None:
        notes += [
            f"{label}: {fit.notes}"
            for label, fit in (("b (least squares)", least_squares),
                               ("b (maximum likelihood)", maximum_likelihood))
            if math.isnan(fit.b)
        ]  # fmt: skip
    dropped = [
        f"{label} {result.n_bootstrap_failed}/{n_bootstrap}"
        for label, result in results.items()
        if result.n_bootstrap_failed
    ]
    if dropped:
        notes.append("failed bootstrap resamples dropped: " + ", ".join(dropped))
    return EventSummary(
        n_events=int(mu.size),
        mu_max=mu_max,
        fraction_positive=fraction_positive,
        window=b_window if b_window is not None else (math.nan, math.nan),
        window_is_automatic=window is None,
        least_squares=least_squares,
        maximum_likelihood=maximum_likelihood,
        crossover=crossover,
        bin_width=bin_width,
        n_groups=n_groups,
        notes="; ".join(notes),
    )
