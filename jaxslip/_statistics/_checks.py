"""Input checks of the statistics: malformed input raises here, at the public boundary, never deep
inside a fit; data that cannot support a fit raise `_FitError`, turned into nan and notes."""

from __future__ import annotations

import math

import numpy as np
from jaxtyping import Float


def _check_mu(mu) -> Float[np.ndarray, " events"]:
    values = np.asarray(mu, dtype=float)
    if values.ndim != 1:
        raise ValueError(f"mu must be a 1-D array of magnitudes, got shape {values.shape}")
    bad = ~np.isfinite(values)
    if bad.any():
        raise ValueError(
            f"mu has {int(bad.sum())} non-finite value(s); magnitudes are ln(moment) of detected "
            "events and must be finite: drop or fix those events first"
        )
    return values


def _check_interval(interval, name: str, *, finite: bool = True) -> tuple[float, float]:
    try:
        lo, hi = (float(value) for value in interval)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi) of numbers, got {interval!r}") from None
    if (
        math.isnan(lo)
        or math.isnan(hi)
        or (finite and not (math.isfinite(lo) and math.isfinite(hi)))
    ):
        raise ValueError(f"{name}=({lo}, {hi}) must hold finite numbers")
    if not lo < hi:
        raise ValueError(f"{name}=({lo}, {hi}) needs lo < hi")
    return lo, hi


def _check_bin_width(bin_width) -> float:
    width = float(bin_width)
    if not (math.isfinite(width) and width > 0):
        raise ValueError(f"bin_width={bin_width!r} must be a finite number > 0 (e.g. 0.25)")
    return width


def _check_groups(groups, n_events: int) -> np.ndarray | None:
    if groups is None:
        return None
    labels = np.asarray(groups)
    if labels.ndim != 1 or labels.shape[0] != n_events:
        raise ValueError(
            f"groups must give one label per event: expected shape ({n_events},), "
            f"got {labels.shape}"
        )
    if labels.dtype.kind == "f" and not np.isfinite(labels).all():
        raise ValueError("groups holds non-finite labels; use integer ids (realization or block)")
    return labels


def _check_count(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or int(value) != value or value < minimum:
        raise ValueError(f"{name}={value!r} must be an integer >= {minimum}")
    return int(value)


class _FitError(Exception):
    """A fit the data cannot support; caught at the public boundary and turned into nan + notes."""
