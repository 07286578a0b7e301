r"""A catalog's own statistics (its rounding step, completeness, b in both conventions) and its
ln P(mu) curve, ready for `jaxslip fit --target`.

`catalog_statistics` detects the rounding step $\Delta$, finds Mc (`_completeness.py`) with its
bootstrap error, and estimates b above it (`_b_value.py`):

$$b = \frac{\log_{10} e}{\bar m - (M_c - \Delta/2)}, \qquad b_\mu = b / c,$$

with Shi and Bolt's standard error. `catalog_curve` bins the events above Mc with
`jaxslip.lab_curve`: bins of a whole number of rounding steps, starting at $M_c - \Delta/2$ (the
detection limit), normalized by the events observed, Poisson sigma.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .._fit import FreeOffset, lab_curve
from ._b_value import aki_utsu_beta
from ._completeness import AbstractCompleteness, MaximumCurvature, bootstrap_completeness
from ._read import Catalog
from ._rounding import check_bin_width, rounding_step

MIN_CURVE_EVENTS = 50  # above Mc: fewer make a curve of two or three noisy bins, nothing to fit
UNROUNDED_BIN = 0.1  # magnitude units: the bins of an unrounded catalog's maximum curvature


@dataclasses.dataclass(frozen=True)
class CatalogStatistics:
    """A catalog's completeness and b (module docstring); `as_dict()` is `jaxslip catalog
    --json`'s content.

    **Fields:**

    - `kind`, `magnitude_scale`: the column's kind and c (b = c b_mu).
    - `rounding_step`: on the column's axis (0: unrounded); `bin_width`: of the curve and of Mc's
      bins, on the same axis.
    - `completeness`: Mc on the column's axis; `completeness_stderr`: its bootstrap standard
      deviation (nan when Mc was given); `completeness_mu`: Mc - step/2 in mu = ln M (the curve's
      detection limit); `completeness_magnitude`: Mc as the magnitude m = (log10 M - 9.1)/c;
      `completeness_method`: in words; `completeness_reached`: False where the method fell back.
    - `b`, `b_stderr`: seismology's log10 b (of the magnitude with scale c); `b_mu`,
      `b_mu_stderr`: jaxslip's natural-log b; `beta`: the exponent on the column's axis.
    - `n_events`: events read; `n_above`: events at or above Mc; `n_missing`, `n_filtered`.
    - `mc_bootstrap`: resamples of the Mc bootstrap.
    """

    kind: str
    magnitude_scale: float
    rounding_step: float
    bin_width: float
    completeness: float
    completeness_stderr: float
    completeness_mu: float
    completeness_magnitude: float
    completeness_method: str
    completeness_reached: bool
    b: float
    b_stderr: float
    b_mu: float
    b_mu_stderr: float
    beta: float
    n_events: int
    n_above: int
    n_missing: int
    n_filtered: int
    mc_bootstrap: int

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def format(self) -> str:
        """The statistics in plain words (what `jaxslip catalog` prints)."""
        unit = {"magnitude": "", "log-moment": " (log10 M)", "moment": " (ln M)"}[self.kind]
        if not math.isfinite(self.completeness_stderr):
            mc_error = " (given)"
        elif self.completeness_stderr == 0:
            mc_error = (
                f" (every one of {self.mc_bootstrap} bootstrap resamples gave this Mc: its "
                f"error is below one bin, {self.bin_width:g}, not zero)"
            )
        else:
            mc_error = (
                f" +/- {self.completeness_stderr:.2g} (bootstrap, {self.mc_bootstrap} resamples)"
            )
        lines = [
            f"rounding step: {self.rounding_step:g}{unit}"
            if self.rounding_step > 0
            else "rounding step: none detected (unrounded values)",
            f"completeness Mc = {self.completeness:.4g}{unit}{mc_error}, by "
            f"{self.completeness_method}; the curve starts at mu = ln M = "
            f"{self.completeness_mu:.4g} (Mc - step/2)",
        ]
        if not self.completeness_reached:
            lines.append(
                "warning: no candidate Mc reached the goodness-of-fit level; Mc is the "
                "maximum curvature's (+0.2), as Wiemer and Wyss (2000) advise"
            )
        lines += [
            f"events: {self.n_events} read, {self.n_above} at or above Mc",
            f"b = {self.b:.3f} +/- {self.b_stderr:.3f} (log10, Aki-Utsu with the binned-magnitude "
            f"correction, Shi-Bolt error; magnitude scale c = {self.magnitude_scale:g})",
            f"b_mu = b / c = {self.b_mu:.3f} +/- {self.b_mu_stderr:.3f} (natural log, jaxslip's "
            "b of ln P = a - b_mu mu)",
        ]
        if self.kind == "magnitude":
            lines.append(
                f"note: mu = ln 10 (c m + 9.1) with c = {self.magnitude_scale:g} (Hanks-Kanamori "
                "for moment magnitudes); local magnitudes scale with the moment differently: "
                "set --magnitude-scale to yours"
            )
        return "\n".join(lines)


def default_bin_width(catalog: Catalog, step: float) -> float:
    """The rounding step, or 0.1 magnitude units for unrounded values (on the column's axis)."""
    return step if step > 0 else UNROUNDED_BIN * catalog.kind.x_per_magnitude


def catalog_statistics(
    catalog: Catalog,
    *,
    completeness: AbstractCompleteness | float | None = None,
    bin_width: float | None = None,
    bootstrap: int = 200,
    seed: int = 0,
) -> CatalogStatistics:
    r"""The catalog's rounding step, completeness Mc (with its bootstrap error) and b above Mc
    (Aki-Utsu with the binned-magnitude correction, Shi-Bolt error), module docstring.

    **Arguments:**

    - `catalog`: a `jaxslip.Catalog` (`jaxslip.read_catalog`).
    - `completeness`: a method (`jaxslip.MaximumCurvature()`, the default, or
      `jaxslip.GoodnessOfFit(0.9)`), or Mc itself on the column's axis.
    - `bin_width`: of Mc's bins and the curve, on the column's axis (default: the rounding step,
      or 0.1 magnitude units for unrounded values); a whole number of rounding steps.
    - `bootstrap`: resamples for Mc's error; `seed`: their seed.

    **Returns:** a `jaxslip.CatalogStatistics`.

    **Example:**

    ```python
    import jaxslip
    catalog = jaxslip.Catalog.from_values([2.0, 2.1, 2.0, 2.4, 2.2, 2.0, 3.1, 2.5, 2.1, 2.3])
    print(jaxslip.catalog_statistics(catalog, completeness=2.0).format())
    ```
    """
    kind = catalog.kind
    step = rounding_step(catalog.x) if kind.name != "moment" else 0.0
    width = default_bin_width(catalog, step) if bin_width is None else float(bin_width)
    check_bin_width(width, step)
    method = MaximumCurvature() if completeness is None else completeness
    x = catalog.x
    if isinstance(method, AbstractCompleteness):
        mc, reached = method.estimate(x, width, kind.x_per_magnitude)
        if step > 0:  # on the lattice (the correction is a whole number of steps, or nearly)
            mc = round(mc / step) * step
        if not (isinstance(bootstrap, int) and bootstrap >= 2):
            raise ValueError(f"bootstrap={bootstrap!r} must be an integer >= 2")
        resampled = bootstrap_completeness(method, x, width, kind.x_per_magnitude, bootstrap, seed)
        if step > 0:
            resampled = np.round(resampled / step) * step
        mc_se = float(np.std(resampled, ddof=1))
        if mc_se < 1e-9 * width:  # every resample on one lattice value: float noise only
            mc_se = 0.0
        description = method.description
    else:
        mc, reached, mc_se, bootstrap = float(method), True, math.nan, 0
        if not math.isfinite(mc):
            raise ValueError(f"completeness {mc} must be a finite value or a method")
        description = "given"
    beta, beta_se, n_above = aki_utsu_beta(x, mc, step)
    mu_per_x = kind.mu_per_x
    b_mu, b_mu_se = beta / mu_per_x, beta_se / mu_per_x
    lower = mc - step / 2
    return CatalogStatistics(
        kind=kind.name,
        magnitude_scale=float(kind.scale),
        rounding_step=float(step),
        bin_width=float(width),
        completeness=float(mc),
        completeness_stderr=mc_se,
        completeness_mu=float(kind.mu(lower)),
        completeness_magnitude=float(_magnitude(kind, mc)),
        completeness_method=description,
        completeness_reached=bool(reached),
        b=float(kind.scale * b_mu),
        b_stderr=float(kind.scale * b_mu_se),
        b_mu=float(b_mu),
        b_mu_stderr=float(b_mu_se),
        beta=float(beta),
        n_events=catalog.n_events,
        n_above=int(n_above),
        n_missing=catalog.n_missing,
        n_filtered=catalog.n_filtered,
        mc_bootstrap=int(bootstrap),
    )


def _magnitude(kind, x) -> float:
    """The magnitude m = (log10 M - 9.1) / c of an axis value."""
    return (kind.mu(x) / math.log(10.0) - 9.1) / kind.scale


def catalog_curve(
    catalog: Catalog,
    statistics: CatalogStatistics | None = None,
    *,
    min_count: int = 10,
    min_events: int = MIN_CURVE_EVENTS,
    upper: float | None = None,
    name: str = "",
):
    r"""The catalog's ln P(mu) above its completeness, as `jaxslip.lab_curve` bins it (module
    docstring): a `jaxslip.CurveTarget` with a free magnitude offset and the observed
    normalization, mu = ln M.

    **Arguments:**

    - `catalog`; `statistics`: its `jaxslip.CatalogStatistics` (default: computed with the
      defaults of `jaxslip.catalog_statistics`).
    - `min_count`: the fewest events of the curve's first and last bins (`lab_curve`'s).
    - `min_events`: the fewest events above Mc a curve is made of (refused below, with the count).
    - `upper`: the largest size kept (on the column's axis; default: every event): a narrower
      window, for a model whose power-law stretch is shorter than the catalog's.
    - `name`: the curve's name.

    **Returns:** a `jaxslip.CurveTarget` (`magnitude_offset=jaxslip.FreeOffset()`,
    `normalization=jaxslip.ObservedEvents()`, `bin_width` in mu units).

    **Example:**

    ```python
    import numpy as np, jaxslip
    m = np.round(np.random.default_rng(0).exponential(np.log10(np.e), 3000) + 2.0, 1)
    curve = jaxslip.catalog_curve(jaxslip.Catalog.from_values(m))
    ```
    """
    statistics = catalog_statistics(catalog) if statistics is None else statistics
    if statistics.n_above < min_events:
        raise ValueError(
            f"{statistics.n_above} events lie at or above the completeness "
            f"{statistics.completeness:.4g}; a curve to fit needs at least {min_events}: use a "
            "lower --completeness or a larger catalog"
        )
    kind = catalog.kind
    lower = statistics.completeness - statistics.rounding_step / 2
    above = catalog.x[catalog.x >= lower]
    if upper is not None:
        if not upper > statistics.completeness:
            raise ValueError(
                f"the upper cut {upper:g} must lie above the completeness "
                f"{statistics.completeness:.4g}"
            )
        above = above[above < upper + statistics.rounding_step / 2]
        if above.size < min_events:
            raise ValueError(
                f"{above.size} events lie between the completeness "
                f"{statistics.completeness:.4g} and the upper cut {upper:g}; a curve to fit "
                f"needs at least {min_events}: raise the upper cut"
            )
    # bins on the column's axis mapped to mu (linear): edges lower + k w, w in mu units
    mu_width = statistics.bin_width * kind.mu_per_x
    span = float(above.max() - lower) if above.size else 0.0
    if span < 2 * statistics.bin_width:
        raise ValueError(
            f"bins of bin_width = {statistics.bin_width:g} leave fewer than two bins between the "
            f"completeness {statistics.completeness:.4g} and the largest event (a span of "
            f"{span:.4g} on the column's axis): use narrower bins"
        )
    return lab_curve(
        kind.mu(above),
        detection_limit=float(kind.mu(lower)),
        bin_width=float(mu_width),
        min_count=min_count,
        magnitude_offset=FreeOffset(),
        name=name,
    )
