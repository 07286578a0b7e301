r"""A ln P(mu) curve made from event magnitudes the way a lab makes one: in its own magnitude
unit, above its detection limit, normalized by the events it saw.

Given magnitudes mu_e (one array, or one per realization), a shift c (the lab's unit:
`mu_lab = mu + c`) and a detection limit L (in the lab's unit):

1. keep the events with `mu_e + c >= L`; bin them with edges `L + k w`;
2. keep the bins from the first up to the last with at least `min_count` events (a sparse bin in
   between stays, if it has any event);
3. `P_j = n_j / (N w)` with N the events inside the kept bins' range (a lab divides by the events
   it saw; this is `jaxslip.ObservedEvents()`'s default range) -- or, without a detection limit,
   N = every event (`jaxslip.AllEvents()`, the paper's);
4. sigma of ln P_j: Poisson, `sigma_j^2 = 1 / n_j`, for one array. For several realizations,
   `sigma_j^2 = a / n_j + tau^2`, fitted (non-negative least squares) to the delta-method
   variances `var_j` of ln P_j over the realizations: events cluster in time (a > 1) and each
   realization's potential has its own density (tau^2, the same relative scatter in every bin),
   so counts scatter more than Poisson's; the two-parameter model smooths the per-bin estimates,
   which with few realizations are noisy.
"""

from __future__ import annotations

import math

import numpy as np

from ._comparison import AllEvents, FreeOffset, ObservedEvents
from ._targets import CurveTarget


def lab_curve(
    mu,
    *,
    shift: float = 0.0,
    detection_limit: float | None = None,
    bin_width: float = 0.25,
    min_count: int = 10,
    magnitude_offset: float | FreeOffset = 0.0,
    settings: dict | None = None,
    name: str = "",
) -> CurveTarget:
    r"""A `CurveTarget` binned from magnitudes as a lab would (module docstring).

    **Arguments:**

    - `mu`: magnitudes ln M (model units): one array, or a list of arrays (one per realization:
      the errors then include the scatter between realizations).
    - `shift`: c, added to every magnitude (the lab's unit).
    - `detection_limit`: L in the shifted units (None: keep all, normalize by all events).
    - `bin_width`: w; `min_count`: the fewest events a bin at either end of the curve holds.
    - `magnitude_offset`, `settings`, `name`: of the returned target (e.g. `jaxslip.FreeOffset()`
      to fit the shift back).

    **Returns:** a `jaxslip.CurveTarget` normalized like the curve (`ObservedEvents()` with a
    detection limit, else `AllEvents()`).

    **Example:**

    ```python
    import numpy as np, jaxslip
    mu = np.random.default_rng(0).exponential(1 / 0.3, 5000) - 7.0
    target = jaxslip.lab_curve(mu, shift=2.0, detection_limit=-3.0,
                               magnitude_offset=jaxslip.FreeOffset())
    ```
    """
    several = isinstance(mu, (list, tuple)) and len(mu) > 0 and np.ndim(mu[0]) == 1
    groups = [np.asarray(g, float) for g in mu] if several else [np.asarray(mu, float)]
    if not all(np.all(np.isfinite(g)) for g in groups):
        raise ValueError("the magnitudes must be finite")
    if not (math.isfinite(bin_width) and bin_width > 0):
        raise ValueError(f"bin_width={bin_width} must be positive")
    if not (isinstance(min_count, int) and min_count >= 1):
        raise ValueError(f"min_count={min_count!r} must be a positive integer")
    shifted = [g + shift for g in groups]
    every = np.concatenate(shifted)
    if every.size == 0:
        raise ValueError("no events to bin")
    origin = (
        detection_limit
        if detection_limit is not None
        else math.floor(every.min() / bin_width) * bin_width
    )
    top = every.max()
    n_bins = max(1, math.ceil((top - origin) / bin_width + 1e-12))
    edges = origin + bin_width * np.arange(n_bins + 1)
    counts = np.stack([np.histogram(g[g >= origin], bins=edges)[0] for g in shifted])  # (R, B)
    total = counts.sum(axis=0)
    dense = np.flatnonzero(total >= min_count)
    if dense.size < 2:
        raise ValueError(
            f"fewer than two bins hold {min_count} events above the detection "
            "limit; use more events, wider bins or a lower min_count"
        )
    kept = np.arange(dense[0], dense[-1] + 1)
    kept = kept[total[kept] > 0]
    if detection_limit is None:
        per_group_n = np.array([g.size for g in shifted], float)
        normalization = AllEvents()
    else:
        lo, hi = edges[dense[0]], edges[dense[-1] + 1]
        per_group_n = np.array([np.sum((g >= lo) & (g < hi)) for g in shifted], float)
        normalization = ObservedEvents()
    n_total = per_group_n.sum()
    centers = edges[kept] + 0.5 * bin_width
    log_p = np.log(total[kept] / (n_total * bin_width))
    r = len(groups)
    sigma = np.sqrt(1.0 / total[kept])
    if r >= 2:  # the scatter between realizations (delta method), smoothed by a/n + tau^2
        from scipy.optimize import nnls

        relative = counts[:, kept] / total[kept] - (per_group_n / n_total)[:, None]
        variance = np.sum((relative - relative.mean(axis=0)) ** 2, axis=0) * r / (r - 1)
        design = np.column_stack([1.0 / total[kept], np.ones(kept.size)])
        expected = 1.0 / total[kept]
        for _ in range(3):  # weighted by the model's variance (var_j scatters in proportion)
            (a, tau2), _ = nnls(design / expected[:, None], variance / expected)
            if not a + tau2 > 0:
                break
            expected = a / total[kept] + tau2
            sigma = np.sqrt(expected)
    return CurveTarget(
        mu=centers,
        log_density=log_p,
        sigma=sigma,
        bin_width=bin_width,
        magnitude_offset=magnitude_offset,
        normalization=normalization,
        settings=settings,
        name=name,
    )
