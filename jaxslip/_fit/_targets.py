r"""What a fit aims at: a b value, or a measured ln P(mu) curve.

A target is a typed option that names the ensemble statistic to compute and the loss that compares
it with the target:

- `BTarget(b, window, sigma)`: the maximum-likelihood b on `window`;
  loss `((b(theta) - b_target) / sigma)^2` (sigma = 1 if not given).
- `CurveTarget(mu, log_density, sigma, bin_width)`: the kernel-smoothed ln P at the target's mu;
  loss `mean_j ((ln P(mu_j; theta) - lnP_j) / sigma_j)^2`.

`load_target_curve` reads a CSV with a header row and columns `mu`, `lnP` and optionally `sigma`
(other columns are ignored); `write_target_curve` writes one.
"""

from __future__ import annotations

import abc
import csv
import math
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._gradients import AbstractStatistic, MaximumLikelihoodB, SmoothedLogDensity


def _floats(values) -> tuple[float, ...]:
    return tuple(float(x) for x in np.atleast_1d(np.asarray(values, float)))


class AbstractTarget(eqx.Module):
    """A fit target: the statistic to compute and the loss against the target values."""

    @property
    @abc.abstractmethod
    def statistic(self) -> AbstractStatistic:
        """The ensemble statistic the loss compares."""

    @abc.abstractmethod
    def loss(self, value):
        """Scalar loss of the statistic's value (a JAX function)."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description."""


class BTarget(AbstractTarget):
    """Fit to a b value (maximum likelihood on `window`, natural-log magnitude).

    **Arguments:** `b`; `window` (default (-5.5, -1.0)); `sigma` (the target's uncertainty; the loss
    is in its units, default 1).
    """

    b: float = eqx.field(static=True)
    window: tuple[float, float] = eqx.field(static=True, default=(-5.5, -1.0))
    sigma: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        if not math.isfinite(self.b):
            raise ValueError(f"the target b={self.b} must be finite")
        if self.sigma is not None and not self.sigma > 0:
            raise ValueError(f"sigma={self.sigma} must be positive")
        MaximumLikelihoodB(window=self.window)  # validates the window

    @property
    def statistic(self):
        return MaximumLikelihoodB(window=self.window)

    def loss(self, value):
        scale = 1.0 if self.sigma is None else self.sigma
        return ((value - self.b) / scale) ** 2

    @property
    def label(self):
        return f"b = {self.b:g} on mu in [{self.window[0]:g}, {self.window[1]:g}]"


class CurveTarget(AbstractTarget):
    """Fit to a ln P(mu) curve (the paper's normalization: events per unit mu over all events).

    **Arguments:** `mu`, `log_density` (ln P at each mu), optional `sigma` (per point, default 1),
    `bin_width` (width of the model's smoothed bins around each mu, default 0.25), `bandwidth`
    (kernel width, default bin_width / 2).
    """

    mu: tuple[float, ...] = eqx.field(static=True, converter=_floats)
    log_density: tuple[float, ...] = eqx.field(static=True, converter=_floats)
    sigma: tuple[float, ...] | None = eqx.field(
        static=True, default=None, converter=lambda s: None if s is None else _floats(s))
    bin_width: float = eqx.field(static=True, default=0.25)
    bandwidth: float | None = eqx.field(static=True, default=None)

    def __check_init__(self):
        n = len(self.mu)
        if n < 2 or len(self.log_density) != n:
            raise ValueError(f"a target curve needs >= 2 points with one lnP per mu; got {n} mu "
                             f"and {len(self.log_density)} lnP values")
        if not (np.all(np.isfinite(self.mu)) and np.all(np.isfinite(self.log_density))):
            raise ValueError("the target curve holds non-finite mu or lnP (drop empty bins)")
        if self.sigma is not None and (len(self.sigma) != n or not np.all(np.asarray(self.sigma)
                                                                         > 0)):
            raise ValueError("sigma must give one positive value per point of the curve")

    @property
    def statistic(self):
        return SmoothedLogDensity(points=self.mu, bin_width=self.bin_width,
                                  bandwidth=self.bandwidth)

    def loss(self, value):
        sigma = 1.0 if self.sigma is None else jnp.asarray(self.sigma)
        return jnp.mean(((value - jnp.asarray(self.log_density)) / sigma) ** 2)

    @property
    def label(self):
        return (f"ln P(mu) at {len(self.mu)} points, mu in [{min(self.mu):g}, "
                f"{max(self.mu):g}]")


def load_target_curve(path, *, bin_width: float = 0.25,
                      bandwidth: float | None = None) -> CurveTarget:
    """Read a target curve from a CSV file with columns `mu`, `lnP` and optionally `sigma`.

    **Example:** a file `curve.csv` holding

    ```
    mu,lnP,sigma
    -5.25,-1.5,0.1
    -4.75,-1.6,0.1
    ```
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"target curve {path}: no such file")
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        header = [h.strip() for h in (reader.fieldnames or [])]
        if "mu" not in header or "lnP" not in header:
            raise ValueError(f"target curve {path} needs a header with columns mu and lnP (and "
                             f"optionally sigma); found {header}")
        rows = [{k.strip(): v for k, v in row.items() if k is not None} for row in reader]
    try:
        mu = [float(r["mu"]) for r in rows]
        log_p = [float(r["lnP"]) for r in rows]
        sigma = [float(r["sigma"]) for r in rows] if "sigma" in header else None
    except (TypeError, ValueError) as error:
        raise ValueError(f"target curve {path}: every mu, lnP (and sigma) must be a number "
                         f"({error})") from None
    return CurveTarget(mu=mu, log_density=log_p, sigma=sigma, bin_width=bin_width,
                       bandwidth=bandwidth)


def write_target_curve(path, mu, log_density, sigma=None) -> Path:
    """Write a target curve CSV (columns mu, lnP and, if given, sigma)."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["mu", "lnP"] + (["sigma"] if sigma is not None else []))
        for i, (m, lp) in enumerate(zip(np.asarray(mu, float), np.asarray(log_density, float))):
            writer.writerow([repr(float(m)), repr(float(lp))]
                            + ([repr(float(np.asarray(sigma)[i]))] if sigma is not None else []))
    return path
