r"""What a catalog's column holds, and how it maps to jaxslip's magnitude mu = ln M.

A catalog column holds magnitudes, seismic moments or log10 moments. Every statistic here works
on the column's own axis x (the magnitude; log10 M; ln M for moments), on which the catalog was
rounded, and maps to mu linearly, `mu = mu_per_x x + intercept`:

- `Magnitudes(scale=c)`: x = m, $\mu = \ln 10\,(c\,m + 9.1)$ (Hanks and Kanamori 1979 for
  moment magnitudes, c = 1.5, M in N m; a local magnitude scales with the moment differently, so c
  is the user's choice and every output says which c was used);
- `LogMoments(scale=c)`: x = log10 M, $\mu = \ln 10\, x$;
- `Moments(scale=c)`: x = ln M = mu (the moments must be positive).

The scale c also converts jaxslip's natural-log b_mu (of ln P = a - b_mu mu) to seismology's
log10 b of the magnitude $m = (\log_{10} M - 9.1) / c$: $b = c\, b_\mu$.
"""

from __future__ import annotations

import abc
import math

import equinox as eqx
import numpy as np

LN10 = math.log(10.0)
HANKS_KANAMORI = 9.1  # log10 M0 = 1.5 Mw + 9.1 (M0 in N m)


class AbstractCatalogKind(eqx.Module):
    """What a catalog column holds (module docstring): its axis x and the map x -> mu."""

    scale: eqx.AbstractVar[float]

    @property
    @abc.abstractmethod
    def name(self) -> str:
        """The kind's name on the command line and in files."""

    @property
    @abc.abstractmethod
    def mu_per_x(self) -> float:
        """d mu / d x."""

    @abc.abstractmethod
    def axis(self, values: np.ndarray) -> np.ndarray:
        """The column's values on the axis x (checked: finite, and positive for moments)."""

    @abc.abstractmethod
    def mu(self, x) -> np.ndarray:
        """mu = ln M of axis values x."""

    @property
    def x_per_magnitude(self) -> float:
        """dx / dm for the magnitude m = (log10 M - 9.1) / c."""
        return self.scale * LN10 / self.mu_per_x

    def __check_init__(self):
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(
                f"magnitude scale c={self.scale} must be positive (1.5 for moment magnitudes)"
            )


class Magnitudes(AbstractCatalogKind):
    r"""A column of magnitudes m: $\mu = \ln 10\,(c\,m + 9.1)$.

    **Arguments:** `scale`: c, d log10 M / d m (1.5 for moment magnitudes, Hanks-Kanamori; local
    magnitudes scale differently: say which c you choose).

    **Example:** `jaxslip.read_catalog("events.csv", kind=jaxslip.Magnitudes(scale=1.0))`.
    """

    scale: float = 1.5

    @property
    def name(self) -> str:
        return "magnitude"

    @property
    def mu_per_x(self) -> float:
        return LN10 * self.scale

    def axis(self, values):
        return np.asarray(values, float)

    def mu(self, x):
        return LN10 * (self.scale * np.asarray(x, float) + HANKS_KANAMORI)


class LogMoments(AbstractCatalogKind):
    r"""A column of log10 moments x = log10 M: $\mu = \ln 10\, x$.

    **Arguments:** `scale`: c of the magnitude b is quoted for, $m = (x - 9.1) / c$ (1.5).

    **Example:** `jaxslip.read_catalog("events.csv", kind=jaxslip.LogMoments())`.
    """

    scale: float = 1.5

    @property
    def name(self) -> str:
        return "log-moment"

    @property
    def mu_per_x(self) -> float:
        return LN10

    def axis(self, values):
        return np.asarray(values, float)

    def mu(self, x):
        return LN10 * np.asarray(x, float)


class Moments(AbstractCatalogKind):
    r"""A column of moments M > 0 (any unit): x = mu = ln M.

    **Arguments:** `scale`: c of the magnitude b is quoted for, $m = (\log_{10} M - 9.1) / c$.

    **Example:** `jaxslip.read_catalog("ae.txt", column="amplitude", kind=jaxslip.Moments())`.
    """

    scale: float = 1.5

    @property
    def name(self) -> str:
        return "moment"

    @property
    def mu_per_x(self) -> float:
        return 1.0

    def axis(self, values):
        values = np.asarray(values, float)
        bad = int(np.sum(values <= 0))
        if bad:
            raise ValueError(
                f"{bad} of {values.size} moments are zero or negative (the smallest is "
                f"{values.min():g}); moments must be positive: drop those rows, or read the "
                "column as --kind magnitude or log-moment if it is not a moment"
            )
        return np.log(values)

    def mu(self, x):
        return np.asarray(x, float)


KINDS = {"magnitude": Magnitudes, "log-moment": LogMoments, "moment": Moments}
