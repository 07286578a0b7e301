"""P(mu): the magnitude distribution, normalized as in the paper."""

from __future__ import annotations

import dataclasses

import numpy as np
from jaxtyping import Float, Int

from ._checks import _check_bin_width, _check_interval, _check_mu


@dataclasses.dataclass(frozen=True, eq=False)
class MagnitudeDistribution:
    """The event magnitude distribution P(mu) of paper Sec. III.

    `P_j = counts_j / (n_total * bin_width)`: events per unit mu, divided by the number of *all*
    events, so `sum(density * bin_width)` is the fraction of events that fall inside the bins (1
    when the bins cover every event). Bins are half-open, `[edges[j], edges[j + 1])`, with edges on
    integer multiples of `bin_width`, so histograms of different runs share bins.

    **Fields:**

    - `centers`, `edges`, `counts`: the bins (`len(edges) == len(centers) + 1`).
    - `density`: P(mu) per bin.
    - `log_density`: ln P, **-inf** where a bin is empty.
    - `n_total`: number of events used for the normalization (all events handed in).
    - `bin_width`: the bin width in mu.
    """

    centers: Float[np.ndarray, " bins"]
    edges: Float[np.ndarray, " bins+1"]
    counts: Int[np.ndarray, " bins"]
    density: Float[np.ndarray, " bins"]
    log_density: Float[np.ndarray, " bins"]
    n_total: int
    bin_width: float

    @property
    def n_in_range(self) -> int:
        """Number of events inside the bins."""
        return int(self.counts.sum())


# Float noise in mu / bin_width (e.g. -1.1 / 0.1 = -11.000000000000002) must not move a value
# that sits on an edge into the bin below it.
_EDGE_SNAP = 1e-9


def _bin_index(x, bin_width: float) -> np.ndarray:
    quotient = np.asarray(x, dtype=float) / bin_width
    nearest = np.round(quotient)
    on_edge = np.abs(quotient - nearest) <= _EDGE_SNAP * np.maximum(1.0, np.abs(quotient))
    return np.floor(np.where(on_edge, nearest, quotient)).astype(np.int64)


_MAX_BINS = 10_000_000


def _bins(mu: np.ndarray, bin_width: float) -> tuple[np.ndarray, np.ndarray]:
    """The bins `magnitude_distribution(mu)` uses: each event's bin (0 = the lowest) and the bin
    centres, the same floats as its `centers` (so every subset of the events, a bootstrap resample
    for one, is histogrammed on these bins exactly as on its own)."""
    index = _bin_index(mu, bin_width)
    first = int(index.min()) if index.size else 0
    stop = int(index.max()) + 1 if index.size else 0
    if stop - first > _MAX_BINS:
        raise ValueError(f"{stop - first} bins of width {bin_width}: choose a larger bin_width")
    edges = np.arange(first, stop + 1, dtype=np.int64) * bin_width
    return index - first, edges[:-1] + 0.5 * bin_width


def magnitude_distribution(
    mu, *, bin_width: float = 0.25, mu_range: tuple[float, float] | None = None
) -> MagnitudeDistribution:
    """Histogram of magnitudes normalized as in the paper: `P_j = count_j / (n_total * bin_width)`.

    **Arguments:**

    - `mu`: 1-D array of event magnitudes `ln M`, finite.
    - `bin_width`: bin width in mu; edges sit on integer multiples of it.
    - `mu_range`: `(lo, hi)` to restrict the bins to those overlapping `[lo, hi)` (widened outwards
      to the nearest multiples of `bin_width`). It does **not** change the normalization: `n_total`
      still counts every event. `None` covers all events.

    **Returns:**

    A `MagnitudeDistribution`; `log_density` is -inf in empty bins.

    **Example:**

    ```python
    import numpy as np
    import jaxslip._statistics as st

    mu = np.random.default_rng(0).exponential(1.0, 1000) - 3.0
    dist = st.magnitude_distribution(mu, bin_width=0.25, mu_range=(-3.0, -1.0))
    print(dist.centers[:2], np.sum(dist.density * dist.bin_width))  # [-2.875 -2.625], ~0.86
    ```
    """
    mu = _check_mu(mu)
    bin_width = _check_bin_width(bin_width)
    index = _bin_index(mu, bin_width)
    if mu_range is not None:
        lo, hi = _check_interval(mu_range, "mu_range")
        first, stop = int(_bin_index(lo, bin_width)), int(-_bin_index(-hi, bin_width))
    elif mu.size:
        first, stop = int(index.min()), int(index.max()) + 1
    else:
        first = stop = 0
    if stop - first > _MAX_BINS:
        raise ValueError(
            f"{stop - first} bins of width {bin_width}: "
            "choose a larger bin_width or a narrower mu_range"
        )
    inside = (index >= first) & (index < stop)
    counts = np.bincount(index[inside] - first, minlength=stop - first).astype(np.int64)
    edges = np.arange(first, stop + 1, dtype=np.int64) * bin_width
    n_total = int(mu.size)
    density = counts / (max(n_total, 1) * bin_width)
    with np.errstate(divide="ignore"):
        log_density = np.log(density)
    arrays = [edges[:-1] + 0.5 * bin_width, edges, counts, density, log_density]
    for array in arrays:
        array.setflags(write=False)
    return MagnitudeDistribution(*arrays, n_total=n_total, bin_width=bin_width)
