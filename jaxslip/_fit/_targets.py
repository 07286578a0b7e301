r"""What a fit aims at: a b value, or a measured ln P(mu) curve, each at its own fixed settings.

A target is a typed option that names the ensemble statistic to compute and its chi^2 against the
target values:

- `BTarget(b, window, sigma)`: the maximum-likelihood b on `window`;
  `chi2 = (b(theta) - b_target)^2 / sigma^2` (sigma = 1 if not given).
- `CurveTarget(mu, log_density, sigma, ...)`: the kernel-smoothed ln P at the curve's mu,
  `chi2 = sum_j (ln P(mu_j; theta, c) - lnP_j)^2 / sigma_j^2` (sigma = 1 if not given), with the
  magnitude offset c and the normalization of `_comparison.py`.

The fit adds the model's own sampling variance v_j to sigma_j^2 (`target_chi2`), and sums the
chi^2 of all its targets. `settings` are model parameters the target was measured at (a damping
level, say): the fit keeps them fixed for that target, and shares the fitted ones among all.

**Files.** `load_target_curve` reads a CSV with a header row and the columns `mu`, `lnP` and
optionally `sigma` (names case-insensitive, other columns ignored, lines starting with `#`
skipped); `write_target_curve` writes one. Every problem is refused with one line that names the
file, the line and what to do: a missing file or column, an empty cell, a value that is not a
number or not finite (NaN, inf: drop empty bins), a sigma that is zero or negative, mu not
strictly increasing (unsorted or repeated).
"""

from __future__ import annotations

import abc
import csv
import math
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._gradients import AbstractStatistic, MaximumLikelihoodB
from .._model import PARAMETER_NAMES
from ._comparison import AbstractNormalization, AllEvents, FreeOffset
from ._curve_statistic import CurveStatistic


def _floats(values) -> tuple[float, ...]:
    return tuple(float(x) for x in np.atleast_1d(np.asarray(values, float)))


def _settings(values) -> tuple[tuple[str, float], ...]:
    """A target's fixed settings, as sorted (name, value) pairs (hashable, static)."""
    if values is None:
        return ()
    items = values.items() if isinstance(values, dict) else values
    out = {}
    for name, value in items:
        if name not in PARAMETER_NAMES:
            raise ValueError(
                f"setting {name!r} is not a model parameter; choose from "
                f"{', '.join(PARAMETER_NAMES)}"
            )
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"setting {name}={value!r} must be a number") from None
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"setting {name}={value} must be a finite non-negative number")
        out[name] = value
    return tuple(sorted(out.items()))


def describe_settings(settings) -> str:
    return ",".join(f"{n}={v:g}" for n, v in settings)


class AbstractTarget(eqx.Module):
    """A fit target: the statistic to compute and the loss against the target values."""

    @property
    @abc.abstractmethod
    def statistic(self) -> AbstractStatistic:
        """The ensemble statistic the loss compares."""

    @abc.abstractmethod
    def loss(self, value):
        """Scalar loss of the statistic's value (a JAX function): a chi^2, so that a change of 1
        is one standard deviation (the fit's errors read it so)."""

    @property
    @abc.abstractmethod
    def label(self) -> str:
        """A short description."""


class BTarget(AbstractTarget):
    """Fit to a b value (maximum likelihood on `window`, natural-log magnitude).

    **Arguments:** `b`; `window` (default (-5.5, -1.0)); `sigma` (the target's uncertainty; the loss
    is in its units, default 1); `settings` (fixed model parameters of this target, e.g.
    `{"gamma": 5.0}`).
    """

    b: float = eqx.field(static=True)
    window: tuple[float, float] = eqx.field(static=True, default=(-5.5, -1.0))
    sigma: float | None = eqx.field(static=True, default=None)
    settings: tuple[tuple[str, float], ...] = eqx.field(
        static=True, default=(), converter=_settings
    )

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
        at = f" at {describe_settings(self.settings)}" if self.settings else ""
        return f"b = {self.b:g} on mu in [{self.window[0]:g}, {self.window[1]:g}]{at}"


CORRELATIONS = ("as-model", "independent")  # of a curve's errors between its points
BINNINGS = ("histogram", "smoothed")  # how a curve was binned (CurveTarget.binning)
_KERNEL_OF_BINNING = {"histogram": 1 / 32, "smoothed": 1 / 2}  # kernel width / bin width


class CurveTarget(AbstractTarget):
    r"""Fit to a ln P(mu) curve: measured (in a lab's magnitude unit, above its detection limit)
    or made by jaxslip.

    **Arguments:**

    - `mu`, `log_density`: the curve (ln P at each mu); mu strictly increasing, all finite (drop
      empty bins).
    - `sigma`: per point, positive (default: none given; the loss is then in units of ln P and the
      errors come from the scatter of the residuals).
    - `bin_width`: width of the curve's bins, and of the model's around each mu (default 0.25).
    - `binning`: how the curve was binned, which sets the width h of the kernel on the model's
      bin edges: `"histogram"` (default: hard bins, as a lab counts them, and as
      `jaxslip.lab_curve` makes them): h = bin_width / 32; `"smoothed"` (jaxslip's own
      `jaxslip.SmoothedLogDensity`): h = bin_width / 2. A wider kernel than the curve's biases
      the fit where the events' density is sharp on the scale of h (docs/fits.md, "Lab curves": 0.03
      in the offset). The offset's slope, for its error, comes from a kernel >= bin_width / 2.
    - `bandwidth`: the kernel width h itself, overriding `binning`'s.
    - `magnitude_offset`: c in `mu_target = mu_model + c`: a number (default 0) or
      `jaxslip.FreeOffset()` to fit it.
    - `normalization`: `jaxslip.AllEvents()` (default, the paper's) or `jaxslip.ObservedEvents()`
      (by the model's events inside the curve's range after the offset).
    - `settings`: fixed model parameters this curve was measured at, e.g. `{"gamma": 3.0}`.
    - `name`: a label for reports (the file name, say).
    - `correlation`: how the errors of the curve's points are correlated, for the fit's standard
      errors (the fit itself weighs every point by its own sigma either way):
      `"as-model"` (default) assumes the correlation between points that the model's own
      realizations show at the fit (each realization's potential shifts and tilts many points
      of a curve at once, and a curve made from a few realizations shares that); `"independent"`
      takes one independent sigma per point. A curve of one sigma per point cannot say which is
      right. Between independent 16-realization ensembles at the same parameters, independent
      errors understated the spread of the fitted offsets by 1.3-1.5x, and the curve's own
      correlation brought the error up to it (docs/fits.md, "Lab curves").

    **Example:**

    ```python
    import jaxslip
    target = jaxslip.CurveTarget(mu=[-1.0, -0.5, 0.0, 0.5], log_density=[-1.1, -1.3, -1.6, -2.0],
                                 sigma=0.1, magnitude_offset=jaxslip.FreeOffset(),
                                 normalization=jaxslip.ObservedEvents(), settings={"gamma": 5.0})
    ```
    """

    mu: tuple[float, ...] = eqx.field(static=True, converter=_floats)
    log_density: tuple[float, ...] = eqx.field(static=True, converter=_floats)
    sigma: tuple[float, ...] | None = eqx.field(
        static=True, default=None, converter=lambda s: None if s is None else _floats(s)
    )
    bin_width: float = eqx.field(static=True, default=0.25)
    bandwidth: float | None = eqx.field(static=True, default=None)
    binning: str = eqx.field(static=True, default="histogram")
    magnitude_offset: float | FreeOffset = eqx.field(
        static=True, default=0.0, converter=lambda c: c if isinstance(c, FreeOffset) else float(c)
    )
    normalization: AbstractNormalization = eqx.field(static=True, default=AllEvents())
    settings: tuple[tuple[str, float], ...] = eqx.field(
        static=True, default=(), converter=_settings
    )
    name: str = eqx.field(static=True, default="")
    correlation: str = eqx.field(static=True, default="as-model")

    def __check_init__(self):
        n = len(self.mu)
        for field, allowed in (("binning", BINNINGS), ("correlation", CORRELATIONS)):
            if getattr(self, field) not in allowed:
                raise ValueError(
                    f"{field}={getattr(self, field)!r}: use one of "
                    f"{', '.join(repr(a) for a in allowed)}"
                )
        if n < 2 or len(self.log_density) != n:
            raise ValueError(
                f"a target curve needs >= 2 points with one lnP per mu; got {n} mu "
                f"and {len(self.log_density)} lnP values"
            )
        for label, values in (("mu", self.mu), ("lnP", self.log_density)):
            bad = [i for i, x in enumerate(values) if not math.isfinite(x)]
            if bad:
                raise ValueError(
                    f"the target curve's {label} at point {bad[0] + 1} is "
                    f"{values[bad[0]]} (not finite); drop empty bins"
                )
        steps = np.diff(self.mu)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0))
            kind = "repeats" if steps[i] == 0 else "is below"
            raise ValueError(
                f"the target curve's mu must increase strictly: point {i + 2} "
                f"(mu={self.mu[i + 1]:g}) {kind} point {i + 1} (mu={self.mu[i]:g}); "
                "sort the points and merge repeated magnitudes"
            )
        if self.sigma is not None:
            sigma = self.sigma * n if len(self.sigma) == 1 else self.sigma
            if len(sigma) != n:
                raise ValueError(
                    f"sigma must give one value per point of the curve ({n}), got {len(self.sigma)}"
                )
            bad = [i for i, s in enumerate(sigma) if not (math.isfinite(s) and s > 0)]
            if bad:
                raise ValueError(
                    f"sigma at point {bad[0] + 1} is {sigma[bad[0]]}: every sigma "
                    "must be a positive finite number"
                )
        if not (math.isfinite(self.bin_width) and self.bin_width > 0):
            raise ValueError(f"bin_width={self.bin_width} must be positive, e.g. 0.25")
        if self.bandwidth is not None and not (
            math.isfinite(self.bandwidth) and self.bandwidth > 0
        ):
            raise ValueError(f"bandwidth={self.bandwidth} must be positive")
        if not isinstance(self.magnitude_offset, FreeOffset) and not math.isfinite(
            self.magnitude_offset
        ):
            raise ValueError(
                f"magnitude_offset={self.magnitude_offset} must be a finite number "
                "or jaxslip.FreeOffset()"
            )
        if not isinstance(self.normalization, AbstractNormalization):
            raise TypeError(
                f"normalization must be jaxslip.AllEvents() or "
                f"jaxslip.ObservedEvents(), got {self.normalization!r}"
            )

    @property
    def sigmas(self) -> np.ndarray | None:
        """sigma per point (a single given value broadcast), or None."""
        if self.sigma is None:
            return None
        return np.broadcast_to(np.asarray(self.sigma, float), (len(self.mu),)).copy()

    @property
    def free_offset(self) -> bool:
        return isinstance(self.magnitude_offset, FreeOffset)

    @property
    def kernel_width(self) -> float:
        """h of the model's bins: `bandwidth`, or the width `binning` calls for."""
        if self.bandwidth is not None:
            return float(self.bandwidth)
        return _KERNEL_OF_BINNING[self.binning] * self.bin_width

    def statistic_at(self, offset: float) -> CurveStatistic:
        """The model's ln P at the curve's mu for magnitudes shifted by `offset`."""
        return CurveStatistic(
            points=self.mu,
            bin_width=self.bin_width,
            bandwidth=self.kernel_width,
            observed=self.normalization.range_for(self.mu, self.bin_width),
            offset=offset,
        )

    @property
    def statistic(self):
        c = self.magnitude_offset
        return self.statistic_at(0.0 if isinstance(c, FreeOffset) else c)

    def loss(self, value):
        return self.chi2(value, 0.0)

    def chi2(self, value, model_variance):
        """`sum_j (value_j - lnP_j)^2 / (sigma_j^2 + model_variance_j)` (sigma = 1 if not
        given: then the model's variance is left out, the loss is in units of ln P)."""
        residual = jnp.asarray(value) - jnp.asarray(self.log_density)
        if self.sigma is None:
            return jnp.sum(residual**2)
        variance = jnp.asarray(self.sigmas) ** 2 + jnp.asarray(model_variance)
        return jnp.sum(residual**2 / variance)

    @property
    def label(self):
        parts = [
            self.name or f"ln P(mu) at {len(self.mu)} points",
            f"mu in [{min(self.mu):g}, {max(self.mu):g}]",
        ]
        if self.settings:
            parts.append(f"at {describe_settings(self.settings)}")
        return ", ".join(parts)


def target_chi2(target: AbstractTarget, value, model_variance):
    """A target's chi^2 with the model's sampling variance added to the target's (a JAX function
    of `value`); a target without a `chi2` (a user's own) is read as `target.loss(value)`."""
    if isinstance(target, CurveTarget):
        return target.chi2(value, model_variance)
    if isinstance(target, BTarget) and target.sigma is not None:
        return (jnp.asarray(value) - target.b) ** 2 / (target.sigma**2 + model_variance)
    return target.loss(value)


def settings_of(target: AbstractTarget) -> tuple[tuple[str, float], ...]:
    """A target's fixed settings (none for a user's own target class without them)."""
    return getattr(target, "settings", ())


def offset_of(target: AbstractTarget):
    """A target's magnitude offset: a number, `FreeOffset`, or None (not a curve)."""
    return target.magnitude_offset if isinstance(target, CurveTarget) else None


# ------------------------------------------------------------------------------------------------
# Files

_COLUMNS = ("mu", "lnP", "sigma")


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, dict]]]:
    with path.open(newline="") as handle:
        lines = [
            (number, line)
            for number, line in enumerate(handle, start=1)
            if line.strip() and not line.lstrip().startswith("#")
        ]
    if not lines:
        raise ValueError(
            f"target curve {path} is empty: it needs a header row with columns mu "
            "and lnP (and optionally sigma) and one row per point"
        )
    reader = csv.reader([line for _, line in lines])
    header = [h.strip() for h in next(reader)]
    rows = []
    for (number, _), cells in zip(lines[1:], reader):
        rows.append((number, dict(zip(header, (c.strip() for c in cells)))))
    return header, rows


def load_target_curve(
    path,
    *,
    bin_width: float = 0.25,
    bandwidth: float | None = None,
    binning: str = "histogram",
    magnitude_offset: float | FreeOffset = 0.0,
    normalization: AbstractNormalization | None = None,
    settings: dict | None = None,
    correlation: str = "as-model",
) -> CurveTarget:
    """Read a target curve from a CSV file with columns `mu`, `lnP` and optionally `sigma`.

    **Arguments:** `path`; the other arguments are those of `jaxslip.CurveTarget` (the curve's
    `name` is the file name).

    **Returns:** a `jaxslip.CurveTarget`.

    **Example:** a file `curve.csv` holding

    ```
    # rubber sheet, damping level 1
    mu,lnP,sigma
    -5.25,-1.5,0.1
    -4.75,-1.6,0.1
    ```

    read with `jaxslip.load_target_curve("curve.csv", magnitude_offset=jaxslip.FreeOffset())`.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"target curve {path}: no such file")
    header, rows = _read_rows(path)
    lower = {h.lower(): h for h in header}
    if "mu" not in lower or "lnp" not in lower:
        raise ValueError(
            f"target curve {path} needs a header with columns mu and lnP (and "
            f"optionally sigma); found {header}"
        )
    columns = [c for c in _COLUMNS if c.lower() in lower]
    values = {c: [] for c in columns}
    for number, row in rows:
        for column in columns:
            text = row.get(lower[column.lower()], "")
            if text in ("", None):
                raise ValueError(f"target curve {path}, line {number}: no {column} value")
            try:
                value = float(text)
            except ValueError:
                raise ValueError(
                    f"target curve {path}, line {number}: {column}={text!r} is not a number"
                ) from None
            if not math.isfinite(value):
                hint = "drop empty bins" if column == "lnP" else "give a finite number"
                raise ValueError(f"target curve {path}, line {number}: {column} is {text} ({hint})")
            if column == "sigma" and value <= 0:
                raise ValueError(
                    f"target curve {path}, line {number}: sigma={text} must be "
                    "positive (an uncertainty of ln P)"
                )
            values[column].append(value)
    lines = [number for number, _ in rows]
    mu = np.asarray(values["mu"])
    if mu.size < 2:
        raise ValueError(f"target curve {path} holds {mu.size} point(s); a fit needs >= 2")
    steps = np.diff(mu)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        kind = "repeats" if steps[i] == 0 else "is below"
        raise ValueError(
            f"target curve {path}, line {lines[i + 1]}: mu={mu[i + 1]:g} {kind} the "
            f"mu={mu[i]:g} of line {lines[i]}; the rows must be sorted by mu, each "
            "magnitude once"
        )
    return CurveTarget(
        mu=mu,
        log_density=values["lnP"],
        sigma=values.get("sigma"),
        bin_width=bin_width,
        bandwidth=bandwidth,
        binning=binning,
        magnitude_offset=magnitude_offset,
        normalization=AllEvents() if normalization is None else normalization,
        settings=settings,
        name=path.name,
        correlation=correlation,
    )


def write_target_curve(path, mu, log_density, sigma=None, *, comments=()) -> Path:
    """Write a target curve CSV (columns mu, lnP and, if given, sigma), after `comments` (one
    `# ` line each; a line `bin_width: W` is read back by `curve_bin_width`)."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        for line in comments:
            handle.write(f"# {line}\n")
        writer = csv.writer(handle)
        writer.writerow(["mu", "lnP"] + (["sigma"] if sigma is not None else []))
        for i, (m, lp) in enumerate(zip(np.asarray(mu, float), np.asarray(log_density, float))):
            writer.writerow(
                [repr(float(m)), repr(float(lp))]
                + ([repr(float(np.asarray(sigma)[i]))] if sigma is not None else [])
            )
    return path


def curve_bin_width(path) -> float | None:
    """The bin width a curve file records in a comment line `# bin_width: W` (as `jaxslip
    catalog` writes it), or None."""
    try:
        with Path(path).open() as handle:
            for line in handle:
                text = line.strip()
                if text.startswith("#") and text[1:].strip().startswith("bin_width:"):
                    return float(text[1:].strip()[len("bin_width:") :])
    except (OSError, ValueError):
        return None
    return None
