r"""What the paper's model can reach: the range of b that a fit of a catalog's curve could see
over the model's parameter box, from a scan kept with the package (`benchmarks/fits/
model_reach.py`, `data/model_reach.npz`) or one made on request (`ModelReach.compute`).

**The catalog's b, in its curve's sense.** A fit compares ln P over the catalog's window of width
$W = \mu_{\rm hi} - \mu_{\rm lo}$ (the curve's bins) with the model's, the offset c free: the
model's window slides. The slope the fit sees is that of the straight line through the curve:
$b_\mu$ of the weighted least-squares line through its points (`curve_slope`).

**The model's b over a window.** For every point of the scan and every position
$a$ of a window $[a, a + W]$ on the model's small-event branch (from the most populated bin to the
crossover $\mu_0$, the least populated bin between it and the peak of system-spanning events:
beyond $\mu_0$ the model's curve rises again, and no straight line follows it), the exponent of a
truncated exponential fitted by maximum likelihood to the model's events in the window,

$$\bar\mu - a = \frac{1}{b} - \frac{W}{e^{b W} - 1},$$

where the window holds at least `MIN_WINDOW_EVENTS` events. The reach is the range of these b
over the points of the box and the window positions; its error is the bootstrap spread (over the
scan's realizations) of b at the extreme point and position.
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import json
import math
from pathlib import Path

import numpy as np

from ._reach_scan import SCANNED, histogram_edges, scan_histograms

# pooled over the realizations: a window's b to about 5 % (Poisson); fewer would let the highest
# of many windows be mostly noise
MIN_WINDOW_EVENTS = 500
WINDOW_STEP = 0.1  # positions of a window, in mu
BOOTSTRAP = 200
SMOOTH = 0.5  # mu: the running mean of counts that finds the mode and mu_0


def _solve_b(mean: np.ndarray, width: float) -> np.ndarray:
    """b of the truncated exponential on [0, W] whose mean is `mean` (vectorized bisection on
    the decreasing mean; b < 0 for a rising density)."""
    lo = np.full(mean.shape, -60.0 / width)
    hi = np.full(mean.shape, 60.0 / width)

    def mean_of(b):
        small = np.abs(b * width) < 1e-6  # the series W/2 - b W^2/12 there
        safe = np.where(small, 1.0, b)
        exact = 1.0 / safe - width / np.expm1(safe * width)
        return np.where(small, width / 2 - b * width**2 / 12, exact)

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        larger = mean_of(mid) > mean
        lo = np.where(larger, mid, lo)
        hi = np.where(larger, hi, mid)
    return 0.5 * (lo + hi)


def _branch(pooled: np.ndarray, centres: np.ndarray) -> tuple[float, float]:
    """(mode, mu_0) of a pooled histogram: the most populated bin (of the counts' running mean
    over `SMOOTH`), and mu_0, the bin where the running mean is lowest before it rises again by
    more than half (the peak of system-spanning events), or the last occupied bin."""
    k = max(1, round(SMOOTH / (centres[1] - centres[0])))
    smooth = np.convolve(pooled, np.ones(k) / k, mode="same")
    mode = int(np.argmax(smooth))
    top = int(np.flatnonzero(pooled)[-1])
    running, mu0 = smooth[mode], mode
    for j in range(mode, top + 1):
        if smooth[j] < running:
            running, mu0 = smooth[j], j
        elif smooth[j] > 1.5 * running + 2:  # + 2: a rise of a few events is noise
            break
    return float(centres[mode]), float(centres[mu0])


def window_slopes(
    counts: np.ndarray, centres: np.ndarray, width: float, min_events: int = MIN_WINDOW_EVENTS
):
    """Per window position on the small-event branch of a pooled histogram: (start a, b,
    events); empty where the branch is narrower than the window."""
    pooled = counts.sum(axis=0) if counts.ndim == 2 else counts
    if pooled.sum() == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    mode, mu0 = _branch(pooled, centres)
    h = centres[1] - centres[0]
    starts = np.arange(mode - h / 2, mu0 + h / 2 - width + 1e-9, WINDOW_STEP)
    if starts.size == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0, int)
    lower = centres - h / 2
    inside = (lower[None, :] >= starts[:, None] - 1e-9) & (
        lower[None, :] + h <= starts[:, None] + width + 1e-9
    )
    n = inside @ pooled
    mean = (inside * (centres - starts[:, None])) @ pooled / np.maximum(n, 1)
    b = _solve_b(mean, width)
    keep = n >= min_events
    return starts[keep], b[keep], n[keep].astype(int)


@dataclasses.dataclass(frozen=True)
class ReachRange:
    """The range of the model's b_mu over a box and window (module docstring).

    **Fields:** `width` (the window, mu); `lowest`, `highest` (b_mu) with `lowest_stderr`,
    `highest_stderr` (bootstrap over realizations); `highest_at`, `lowest_at` (the point's
    parameters, its ends and the window start); `highest_halves`: b_mu over the lower and upper
    half of the highest window (unequal where the model's curve bends there); `points` (points used), `points_with_events`,
    `points_too_narrow` (whose small-event branch is narrower than the window); `boundary`;
    `where` (how the points were chosen, in words); `meta` (the scan's command, machine, seeds).
    """

    width: float
    lowest: float
    lowest_stderr: float
    lowest_at: dict
    highest: float
    highest_stderr: float
    highest_at: dict
    highest_halves: tuple
    points: int
    points_with_events: int
    points_too_narrow: int
    boundary: str
    where: str
    meta: dict

    @property
    def found(self) -> bool:
        return math.isfinite(self.highest)

    def outside(self, b_mu: float, stderr: float, z: float = 2.0) -> str | None:
        """ "above", "below" or None: whether `b_mu +/- stderr` lies outside the range by more
        than z combined errors."""
        if not self.found:
            return "above"  # nothing reached: no window of this width on any point
        if b_mu - self.highest > z * math.hypot(stderr, self.highest_stderr):
            return "above"
        if self.lowest - b_mu > z * math.hypot(stderr, self.lowest_stderr):
            return "below"
        return None

    def format(self, b_mu: float | None = None, stderr: float | None = None, c: float = 1.5):
        scan = (
            f"scan: N = {self.meta.get('N')}, {self.meta.get('realizations')} realizations x "
            f"{self.meta.get('cycles')} cycles per point"
        )
        if not self.found:
            text = (
                f"the model reaches no window of width {self.width:.3g} in mu on its small-event "
                f"branch at any of the {self.points} points ({self.where}; {self.boundary} ends; "
                f"{self.points_too_narrow} with a branch narrower than the window, "
                f"{self.points - self.points_with_events} without events; {scan})"
            )
        else:
            at = ", ".join(f"{n} = {self.highest_at[n]:.4g}" for n in SCANNED)
            lower, upper = self.highest_halves
            bent = (
                f" (b_mu {lower:.2f} over its lower half, {upper:.2f} over its upper half: the "
                "model's curve bends there, it is not one power law)"
                if math.isfinite(lower) and abs(upper - lower) > 0.25 * abs(self.highest)
                else ""
            )
            text = (
                f"the model's b_mu over a window of width {self.width:.3g} in mu reaches "
                f"{self.lowest:.3f} +/- {self.lowest_stderr:.3f} .. {self.highest:.3f} +/- "
                f"{self.highest_stderr:.3f} (b = {c * self.lowest:.2f} .. {c * self.highest:.2f} "
                f"with c = {c:g}) over {self.points_with_events} of {self.points} points "
                f"({self.where}; {self.boundary} ends; {scan}); the highest at {at}, "
                f"window mu = {self.highest_at['window_start']:.3g} + {self.width:.3g}{bent}"
            )
        if b_mu is not None:
            text += f"; the target's b_mu is {b_mu:.3f} +/- {stderr:.3f} (b = {c * b_mu:.2f})"
        return text


@dataclasses.dataclass(frozen=True)
class ModelReach:
    """The scan of the model's magnitudes over a box (module docstring): per point and
    realization a histogram of mu.

    **Fields:** `counts` (points, realizations, bins); `edges`; `params` (`{name: (points,)}` of
    s1, s2, k, gamma); `boundary`, `status` (per point); `meta`.

    **Example:**

    ```python
    import jaxslip
    reach = jaxslip.ModelReach.load()
    print(reach.b_range(width=3.8, boundary="free", fixed={"s1": 60.0, "s2": 20.0}).format())
    ```
    """

    counts: np.ndarray
    edges: np.ndarray
    params: dict
    boundary: np.ndarray
    status: np.ndarray
    meta: dict

    @classmethod
    def load(cls, path: str | Path | None = None) -> ModelReach:
        """The scan shipped with jaxslip (`benchmarks/fits/model_reach.py` made it), or one at
        `path`."""
        source = (
            importlib.resources.files("jaxslip._catalogs") / "data" / "model_reach.npz"
            if path is None
            else Path(path)
        )
        with source.open("rb") as handle, np.load(handle, allow_pickle=False) as data:
            return cls(
                counts=data["counts"].astype(np.int64),
                edges=data["edges"],
                params={n: data[n] for n in SCANNED},
                boundary=data["boundary"],
                status=data["status"],
                meta=json.loads(str(data["meta"])),
            )

    @classmethod
    def compute(
        cls,
        points: dict,
        boundary: str = "free",
        *,
        n_blocks: int = 50,
        realizations: int = 4,
        cycles: float = 8.0,
        burn_cycles: float = 10.0,
        seed: int = 1,
        progress=None,
    ) -> ModelReach:
        """A scan made on request at `points` (`{name: values}` of s1, s2, k, gamma)."""
        counts, _, status = scan_histograms(
            points,
            boundary,
            n_blocks=n_blocks,
            realizations=realizations,
            cycles=cycles,
            burn_cycles=burn_cycles,
            seed=seed,
            progress=progress,
        )
        n = len(status)
        meta = {
            "N": n_blocks,
            "realizations": realizations,
            "cycles": cycles,
            "burn_cycles": burn_cycles,
            "seed": seed,
            "command": "jaxslip.ModelReach.compute",
        }
        return cls(
            counts=counts,
            edges=histogram_edges(),
            params={k: np.asarray(points[k], float) for k in SCANNED},
            boundary=np.array([boundary] * n),
            status=np.array(status),
            meta=meta,
        )

    def select(self, boundary: str, box: dict | None = None, fixed: dict | None = None):
        """Indices of the points with these ends, inside `box` ({name: (lo, hi)}) and at the
        `fixed` values (where the scan has any; else every point, said in `where`)."""
        chosen = (self.boundary == boundary) & (self.status == "ok")
        words = []
        for name, (lo, hi) in (box or {}).items():
            if name in self.params:
                chosen &= (self.params[name] >= lo * (1 - 1e-9)) & (
                    self.params[name] <= hi * (1 + 1e-9)
                )
                words.append(f"{lo:g} <= {name} <= {hi:g}")
        for name, value in (fixed or {}).items():
            if name not in self.params:
                continue
            at = chosen & np.isclose(self.params[name], value, rtol=1e-9)
            if at.any():
                chosen = at
                words.append(f"{name} = {value:g}")
            else:
                words.append(f"{name} free ({value:g} was not scanned)")
        return np.flatnonzero(chosen), "; ".join(words) or "the whole scan"

    def b_range(
        self,
        width: float,
        boundary: str = "free",
        box: dict | None = None,
        fixed: dict | None = None,
        *,
        seed: int = 0,
    ) -> ReachRange:
        """The range of the model's b_mu over windows of `width` (mu) on the points selected
        by `select` (module docstring)."""
        indices, where = self.select(boundary, box, fixed)
        centres = 0.5 * (self.edges[1:] + self.edges[:-1])
        best: dict[str, tuple[float, int | None, float]] = {
            "hi": (-math.inf, None, math.nan),
            "lo": (math.inf, None, math.nan),
        }
        with_events = narrow = 0
        for i in indices:
            counts = self.counts[i]
            if counts.sum() == 0:
                continue
            with_events += 1
            starts, b, _ = window_slopes(counts, centres, width)
            if b.size == 0:
                narrow += 1
                continue
            j, k = int(np.argmax(b)), int(np.argmin(b))
            if b[j] > best["hi"][0]:
                best["hi"] = (float(b[j]), int(i), float(starts[j]))
            if b[k] < best["lo"][0]:
                best["lo"] = (float(b[k]), int(i), float(starts[k]))
        rng = np.random.default_rng(seed)

        def spread(i, start):
            if i is None:
                return math.nan
            counts = self.counts[i]
            r = counts.shape[0]
            values = []
            for _ in range(BOOTSTRAP):
                resample = counts[rng.integers(0, r, r)].sum(axis=0)
                one = _window_b(resample, centres, start, width)
                if math.isfinite(one):
                    values.append(one)
            boot = float(np.std(values, ddof=1)) if len(values) > 2 else math.nan
            # never below the window's own Poisson error (a bootstrap over a few realizations
            # can come out small by chance)
            return float(
                np.nanmax([boot, _poisson_error(counts.sum(axis=0), centres, start, width)])
            )

        def at(i, start):
            if i is None:
                return {}
            return {
                **{n: float(self.params[n][i]) for n in SCANNED},
                "boundary": str(self.boundary[i]),
                "window_start": start,
            }

        hi, lo = best["hi"], best["lo"]
        halves = (math.nan, math.nan)
        if hi[1] is not None:
            pooled = self.counts[hi[1]].sum(axis=0)
            halves = (
                _window_b(pooled, centres, hi[2], width / 2),
                _window_b(pooled, centres, hi[2] + width / 2, width / 2),
            )
        return ReachRange(
            width=float(width),
            lowest=lo[0] if lo[1] is not None else math.nan,
            lowest_stderr=spread(lo[1], lo[2]),
            lowest_at=at(lo[1], lo[2]),
            highest=hi[0] if hi[1] is not None else math.nan,
            highest_stderr=spread(hi[1], hi[2]),
            highest_at=at(hi[1], hi[2]),
            highest_halves=halves,
            points=int(indices.size),
            points_with_events=with_events,
            points_too_narrow=narrow,
            boundary=boundary,
            where=where,
            meta=self.meta,
        )


def _window_b(pooled, centres, start, width) -> float:
    h = centres[1] - centres[0]
    lower = centres - h / 2
    inside = (lower >= start - 1e-9) & (lower + h <= start + width + 1e-9)
    n = pooled[inside].sum()
    if n < 10:
        return math.nan
    mean = float(np.sum((centres[inside] - start) * pooled[inside]) / n)
    return float(_solve_b(np.array([mean]), width)[0])


def _poisson_error(pooled, centres, start, width) -> float:
    """1 / sqrt(n I(b)) of a window's maximum-likelihood b, I the Fisher information of one
    event of the truncated exponential on [0, W]: 1/b^2 - W^2 e^{bW} / (e^{bW} - 1)^2."""
    h = centres[1] - centres[0]
    lower = centres - h / 2
    inside = (lower >= start - 1e-9) & (lower + h <= start + width + 1e-9)
    n = float(pooled[inside].sum())
    b = _window_b(pooled, centres, start, width)
    if not (n > 0 and math.isfinite(b)):
        return math.nan
    x = b * width
    info = (
        width**2 / 12 if abs(x) < 1e-4 else 1 / b**2 - width**2 * math.exp(x) / math.expm1(x) ** 2
    )
    return 1.0 / math.sqrt(n * info) if info > 0 else math.nan


def curve_slope(mu, log_density, sigma) -> tuple[float, float, float]:
    """b_mu of the weighted least-squares line through a curve's points, its standard error
    (from the points' sigma), and the window's width (mu of the last point minus the first
    plus one bin, the bins taken as equal)."""
    mu, y = np.asarray(mu, float), np.asarray(log_density, float)
    sigma = np.ones_like(mu) if sigma is None else np.asarray(sigma, float)
    w = 1.0 / sigma**2
    mean_mu = np.sum(w * mu) / np.sum(w)
    sxx = np.sum(w * (mu - mean_mu) ** 2)
    slope = np.sum(w * (mu - mean_mu) * y) / sxx
    step = np.min(np.diff(np.sort(mu))) if mu.size > 1 else 0.0
    return float(-slope), float(1.0 / math.sqrt(sxx)), float(mu.max() - mu.min() + step)
