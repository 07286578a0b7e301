"""`BFit`, the result of either b estimator, and what both share: a fit of `ln P = a - b mu` with
its analytic and bootstrap errors (`_least_squares.py`, `_maximum_likelihood.py`)."""

from __future__ import annotations

import dataclasses
import math
import statistics
from collections.abc import Callable
from typing import Literal

import numpy as np

from ._bootstrap import _bootstrap
from ._checks import _FitError


@dataclasses.dataclass(frozen=True)
class BFit:
    """A fit of `ln P = a - b mu` for the natural-log magnitude mu (seismic log10 b = 1.5 x this b).

    **Fields:**

    - `b`: the slope (natural-log magnitude); nan if the fit failed (see `notes`).
    - `stderr`: the error to quote: the bootstrap one when `groups` had >= 2 groups, else
      `stderr_analytic`.
    - `stderr_analytic`: regression standard error (least squares) or inverse observed Fisher
      information (maximum likelihood). Both treat events as independent.
    - `stderr_bootstrap`: standard deviation over bootstrap resamples (of groups, or of single
      events when no groups were given; nan when the bootstrap was off or impossible).
    - `intercept`: a in `ln P = a - b mu`, with P normalized by all events handed in.
    - `window`: `(lo, hi)` in mu.
    - `n_used`: events inside the window (least squares: inside the bins used).
    - `n_bins`: histogram bins used (least squares), `None` for maximum likelihood.
    - `method`: `"least_squares"` or `"maximum_likelihood"`.
    - `n_groups`: bootstrap groups (`None`: no groups given).
    - `n_bootstrap_ok`, `n_bootstrap_failed`: resamples used and dropped.
    - `notes`: how the errors were obtained, and why a fit failed.
    """

    b: float
    stderr: float
    stderr_analytic: float
    stderr_bootstrap: float
    intercept: float
    window: tuple[float, float]
    n_used: int
    n_bins: int | None
    method: Literal["least_squares", "maximum_likelihood"]
    n_groups: int | None
    n_bootstrap_ok: int
    n_bootstrap_failed: int
    notes: str

    def confidence_interval(self, level: float = 0.95) -> tuple[float, float]:
        """Normal-approximation interval `b -/+ z stderr` at confidence `level` in (0, 1)."""
        if not 0 < level < 1:
            raise ValueError(f"level={level!r} must lie in (0, 1), e.g. 0.95")
        half = statistics.NormalDist().inv_cdf(0.5 + 0.5 * level) * self.stderr
        return self.b - half, self.b + half


@dataclasses.dataclass(frozen=True)
class _Line:
    b: float
    intercept: float
    stderr: float
    n_used: int
    n_bins: int | None


def _failed_b_fit(
    method: Literal["least_squares", "maximum_likelihood"],
    window: tuple[float, float],
    n_groups: int | None,
    reason: str,
) -> BFit:
    return BFit(
        b=np.nan, stderr=np.nan, stderr_analytic=np.nan, stderr_bootstrap=np.nan, intercept=np.nan,
        window=window, n_used=0, n_bins=None, method=method, n_groups=n_groups,
        n_bootstrap_ok=0, n_bootstrap_failed=0, notes=f"fit failed: {reason}",
    )  # fmt: skip


def _fit_b(
    line: Callable[[np.ndarray], _Line],
    mu: np.ndarray,
    window: tuple[float, float],
    groups: np.ndarray | None,
    n_bootstrap: int,
    seed: int,
    method: Literal["least_squares", "maximum_likelihood"],
) -> BFit:
    try:
        fit = line(mu)
    except _FitError as error:
        n_groups = None if groups is None else int(np.unique(groups).size)
        return _failed_b_fit(method, window, n_groups, str(error))

    def slope(sample: np.ndarray) -> np.ndarray:
        try:
            return np.array([line(sample).b])
        except _FitError:
            return np.array([np.nan])

    boot = _bootstrap(slope, mu, groups, n_bootstrap, seed, 1)
    stderr_bootstrap = float(boot.stderr[0])
    use_bootstrap = groups is not None and math.isfinite(stderr_bootstrap)
    notes = boot.notes + (
        "; stderr is the bootstrap one" if use_bootstrap else "; stderr is the analytic one"
    )
    return BFit(
        b=fit.b,
        stderr=stderr_bootstrap if use_bootstrap else fit.stderr,
        stderr_analytic=fit.stderr,
        stderr_bootstrap=stderr_bootstrap,
        intercept=fit.intercept,
        window=window,
        n_used=fit.n_used,
        n_bins=fit.n_bins,
        method=method,
        n_groups=boot.n_groups,
        n_bootstrap_ok=boot.n_ok,
        n_bootstrap_failed=boot.n_failed,
        notes=notes,
    )
