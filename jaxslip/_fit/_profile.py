r"""The loss along each fitted parameter: does the data determine it, and is its error right?

For each fitted parameter p, the chi^2 of the fit (the weights of its covariance, held fixed) is
measured on a grid of p around the fit, in one batched run per ensemble from the fit's final
state (common random numbers: every grid point sees the same potentials and starts):

- *slice*: the other model parameters at the fit;
- *profile*: the others moved along the fit's conditional direction,
  `theta_o = theta_o_hat + (Cov_op / Cov_pp) (theta_p - theta_p_hat)` (in ln theta), which is
  where they would re-fit to if the loss were quadratic. Along it, `Delta chi^2 = (d / s_p)^2`
  with `s_p` the marginal standard error, so the profile checks the curvature error directly.

The magnitude offset, when free, is re-fitted exactly at every grid point (it costs no
simulation); its own profile moves c on a grid centred on its best value on the profile's runs
(the slice needs no run of its own).

From the profile (the slice where the covariance is not finite) a parabola gives
`profile_stderr`, beside the curvature's. A profile whose `Delta chi^2` stays below 1 over the
whole grid, or whose curvature is within two standard deviations of zero (the model's own
sampling noise, by a bootstrap over realizations paired across the grid), is *flat*: the data do
not determine that parameter over that range, at this budget.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from .._gradients import parameter_sets
from ._comparison import OFFSET_NAME, FreeOffset
from ._curve_statistic import EventGroups
from ._evaluation import covariance_weights, evaluate, fit_offset, shared_offset_bounds
from ._result import FitResult
from ._targets import BTarget, CurveTarget

_WIDEST = 1.0  # ln-theta half-width at most (a factor e either way)
_MISMATCH = 2.0


@dataclasses.dataclass(frozen=True)
class ParameterProfile:
    """The chi^2 along one parameter.

    **Fields:** `name`, `fitted`; `centre` (the grid's middle: the fit, or for the offset its
    best value on the profile's runs); `grid` (the parameter's values); `slice`, `profile`
    (Delta chi^2 at each grid value; `profile` None where the covariance is not finite) and
    `slice_error`, `profile_error` (their standard deviations from the model's sampling noise: a
    bootstrap over realizations, paired across the grid, the offset held at each point's best);
    `stderr` (the fit's curvature error), `profile_stderr` (from the parabola through the
    profile); `flat` (Delta chi^2 stays below 1, or its curvature is within 2 standard
    deviations of 0).
    """

    name: str
    fitted: float
    centre: float
    grid: np.ndarray
    slice: np.ndarray
    slice_error: np.ndarray
    profile: np.ndarray | None
    profile_error: np.ndarray | None
    stderr: float
    profile_stderr: float
    flat: bool

    def as_dict(self) -> dict:
        return {
            "name": self.name,
            "fitted": self.fitted,
            "centre": self.centre,
            "grid": self.grid.tolist(),
            "slice": self.slice.tolist(),
            "slice_error": self.slice_error.tolist(),
            "profile": None if self.profile is None else self.profile.tolist(),
            "profile_error": None if self.profile_error is None else self.profile_error.tolist(),
            "stderr": self.stderr,
            "profile_stderr": self.profile_stderr,
            "flat": self.flat,
        }


@dataclasses.dataclass(frozen=True)
class FitProfile:
    """The profiles of every fitted parameter (`jaxslip.profile_fit`).

    **Fields:** `profiles` (one `ParameterProfile` per parameter); `chi2` (at the fit, on the
    profile's own runs); `warnings` (plain words); `wall_time`.
    """

    profiles: tuple[ParameterProfile, ...]
    chi2: float
    warnings: tuple[str, ...]
    wall_time: float

    def __getitem__(self, name: str) -> ParameterProfile:
        return next(p for p in self.profiles if p.name == name)

    def as_dict(self) -> dict:
        from ._result import _finite_or_none

        return _finite_or_none(
            {
                "chi2": self.chi2,
                "warnings": list(self.warnings),
                "wall_time": self.wall_time,
                "parameters": [p.as_dict() for p in self.profiles],
            }
        )


def _covariance(result: FitResult) -> np.ndarray:
    """The covariance in the fit's coordinates (ln theta, then the offset)."""
    scale = np.array([1.0 if n == OFFSET_NAME else result.params[n] for n in result.names])
    se = np.array([result.stderr[n] for n in result.names]) / scale
    with np.errstate(invalid="ignore"):
        cov = np.asarray(result.correlations, float) * np.outer(se, se)
    cov[~np.isfinite(cov)] = np.inf
    return cov


def _curvature(t: np.ndarray, delta: np.ndarray) -> float:
    """q of the least-squares fit `Delta chi^2 = a + b t + q t^2`."""
    ok = np.isfinite(delta)
    return float(np.polyfit(t[ok], delta[ok], 2)[0]) if ok.sum() >= 3 else math.nan


def _parabola_stderr(t: np.ndarray, delta: np.ndarray) -> float:
    """s = 1 / sqrt(q) of `_curvature` (inf if not convex)."""
    q = _curvature(t, delta)
    return 1.0 / math.sqrt(q) if q > 0 else (math.nan if math.isnan(q) else math.inf)


def profile_fit(
    result: FitResult,
    *,
    points: int = 7,
    span: float = 3.0,
    cycles: float | None = None,
    n_bootstrap: int = 100,
    seed: int = 0,
) -> FitProfile:
    r"""The chi^2 along each fitted parameter (module docstring).

    **Arguments:**

    - `result`: a `jaxslip.FitResult` (its `ensembles` are the fit's, at their final state).
    - `points`: grid points per parameter (odd, >= 3; the fit itself is the middle one).
    - `span`: half-width of the grid in standard errors (at most a factor e in theta; +/- 30 %
      where the error is not finite; +/- 1 in magnitude for an offset without an error).
    - `cycles`: collected cycles per run (default: the ensembles'). The model's own noise in
      chi^2 falls with it: for Delta chi^2 = 1 to be resolved, the runs need many more events
      than the curves hold.
    - `n_bootstrap`, `seed`: the paired bootstrap of the error bars.

    **Returns:** a `FitProfile`; `jaxslip.plot_fit_profile` draws it.

    **Example:**

    ```python
    profile = jaxslip.profile_fit(result)
    figure = jaxslip.plot_fit_profile(profile)
    ```
    """
    start_time = time.perf_counter()
    if not isinstance(result, FitResult) or not result.ensembles:
        raise ValueError("profile_fit needs the FitResult of jaxslip.fit (with its ensembles)")
    if not (isinstance(points, int) and points >= 3 and points % 2 == 1):
        raise ValueError(f"points={points!r} must be an odd integer >= 3 (e.g. 7)")
    if not (math.isfinite(span) and span > 0):
        raise ValueError(f"span={span} must be a positive number of standard errors")
    names = result.names
    model = tuple(n for n in names if n != OFFSET_NAME)
    free = OFFSET_NAME in names
    targets = tuple(t.target for t in result.targets)
    z_hat = np.log([result.params[n] for n in model])
    c_hat = result.params.get(OFFSET_NAME)
    cov = _covariance(result)
    lo = np.log([result.bounds[n][0] for n in model])
    hi = np.log([result.bounds[n][1] for n in model])
    unit = np.linspace(-1.0, 1.0, points)

    sets = [z_hat]  # parameter sets to run (ln theta); set 0 is the fit
    plan = []  # per parameter: (name, grid t, slice set indices or None, profile set indices)
    for p, name in enumerate(names):
        se = math.sqrt(cov[p, p]) if np.isfinite(cov[p, p]) else math.inf
        if name == OFFSET_NAME:
            t = unit * (span * se if math.isfinite(se) else 1.0)
        else:
            t = unit * (min(span * se, _WIDEST) if math.isfinite(se) else math.log(1.3))
        slice_sets, ridge_sets = None, None
        if name != OFFSET_NAME:
            slice_sets = []
            for x in t:
                z = z_hat.copy()
                z[p] += x
                slice_sets.append(len(sets))
                sets.append(np.clip(z, lo, hi))
        if np.all(np.isfinite(cov[p])) and model:
            # The conditional direction in ln theta (1 along p itself; offset last in `names`).
            direction = cov[: len(model), p] / cov[p, p]
            ridge_sets = []
            for x in t:
                ridge_sets.append(len(sets))
                sets.append(np.clip(z_hat + x * direction, lo, hi))
        plan.append((name, t, slice_sets, ridge_sets))

    ensembles, members = [], []  # the distinct ensembles, with the targets of each
    for i, ensemble in enumerate(result.ensembles):
        for g, known in enumerate(ensembles):
            if known is ensemble:
                members[g].append(i)
                break
        else:
            ensembles.append(ensemble)
            members.append([i])
    thetas = np.exp(np.asarray(sets)) if model else np.zeros((len(sets), 0))
    found: list[dict[int, EventGroups]] = [{} for _ in sets]  # target index -> its events
    for ensemble, indices in zip(ensembles, members):
        if cycles is not None:
            ensemble = ensemble.with_lengths(cycles=cycles)
        run = ensemble.run(parameter_sets(ensemble, model, thetas))
        for s in range(len(sets)):
            groups = EventGroups.of_run(run, ensemble, s)
            for i in indices:
                found[s][i] = groups
    groups_of = [[events[i] for i in range(len(targets))] for events in found]

    bounds = shared_offset_bounds(targets)
    at_fit = [evaluate(t, groups_of[0][i], c_hat) for i, t in enumerate(targets)]
    weights = covariance_weights(targets, at_fit, len(names))
    realizations = result.ensembles[0].realizations
    picks = np.random.default_rng(seed).integers(0, realizations, (n_bootstrap, realizations))
    resample = np.stack([np.bincount(p, minlength=realizations) for p in picks]).astype(float)

    def chi2(s, offset=None):
        """chi^2 of set s (the offset re-fitted unless given) and its paired bootstrap
        replicates over realizations (the same resamples for every set)."""
        if free and offset is None:
            offset = fit_offset(targets, groups_of[s], bounds, c_hat, weights)
        total, replicates = 0.0, np.zeros(n_bootstrap)
        for i, t in enumerate(targets):
            groups = groups_of[s][i]
            if not isinstance(t, (CurveTarget, BTarget)):
                total += evaluate(t, groups, offset).chi2(t)
                continue
            if isinstance(t, CurveTarget):
                c = t.magnitude_offset
                if isinstance(c, FreeOffset):
                    assert offset is not None  # given, or fitted above (a free offset: `free`)
                    c = offset
                statistic = t.statistic_at(c)
            else:
                statistic = t.statistic
            rows = [groups.mu[r, groups.weights[r] > 0] for r in range(realizations)]
            summaries = statistic.group_summaries(rows, groups.cycles)
            y = np.asarray(t.log_density) if isinstance(t, CurveTarget) else t.b
            value = statistic.finalize_many(summaries.sum(axis=0)[None]).reshape(1, -1)
            boot = statistic.finalize_many(resample @ summaries).reshape(n_bootstrap, -1)
            total += float(np.sum((value - y) ** 2 * weights[i]))
            replicates += np.sum((boot - y) ** 2 * weights[i], axis=1)
        return total, replicates

    def relative(values):
        """Delta chi^2 and its paired-bootstrap replicates, against the centre."""
        chi2s, boots = zip(*values)
        return np.asarray(chi2s) - chi2_hat, np.asarray(boots) - boot_hat

    # The offset re-fitted on the profile's own runs, as at every point; its own grid is centred
    # there (the fit's c came from another run of the same ensembles).
    c_centre = fit_offset(targets, groups_of[0], bounds, c_hat, weights) if free else None
    chi2_hat, boot_hat = chi2(0, c_centre)
    profiles, warnings = [], []
    for p, (name, t, slice_sets, ridge_sets) in enumerate(plan):
        if name == OFFSET_NAME:
            assert c_centre is not None and c_hat is not None  # the offset is fitted: `free`
            grid = c_centre + t
            sliced = relative([chi2(0, c) for c in grid])
            ridge = (
                None
                if ridge_sets is None
                else relative([chi2(s, c) for s, c in zip(ridge_sets, grid)])
            )
            fitted = c_hat
        else:
            fitted = result.params[name]
            grid = fitted * np.exp(t)
            sliced = relative([chi2(s) for s in slice_sets])
            ridge = None if ridge_sets is None else relative([chi2(s) for s in ridge_sets])
        along, along_boot = sliced if ridge is None else ridge
        scale = 1.0 if name == OFFSET_NAME else fitted
        profile_se = scale * _parabola_stderr(t, along)
        curvature = _curvature(t, along)
        spread = np.nanstd([_curvature(t, b) for b in along_boot.T], ddof=1)
        flat = bool(np.nanmax(along) < 1.0 or not curvature > 2 * spread)
        stderr = result.stderr[name]
        if flat:
            warnings.append(
                f"the profile of {name} is flat: over {name} = {grid[0]:.4g} .. "
                f"{grid[-1]:.4g} the loss does not rise by more than its own noise "
                f"(curvature {curvature:.3g} +/- {spread:.2g}); the data do not "
                f"determine {name} there"
            )
        elif (
            math.isfinite(stderr)
            and math.isfinite(profile_se)
            and stderr > 0
            and not 1 / _MISMATCH <= profile_se / stderr <= _MISMATCH
        ):
            warnings.append(
                f"the curvature error of {name} (+/- {stderr:.2g}) and its profile "
                f"(+/- {profile_se:.2g}) differ by more than a factor {_MISMATCH:g}: "
                "the loss is not quadratic there, or the gradient estimate is noisy"
                + (
                    "; a profile narrower than the curvature error can also come "
                    "from errors correlated between a curve's points (the model's "
                    "own, each realization's potential moving many points at once), "
                    "which the curvature error counts and the profile, on fixed "
                    "potentials with each point weighed alone, does not"
                    if profile_se < stderr
                    else ""
                )
            )
        profiles.append(
            ParameterProfile(
                name=name,
                fitted=float(fitted),
                centre=float(grid[len(grid) // 2]),
                grid=np.asarray(grid),
                slice=sliced[0],
                slice_error=_spread(sliced[1]),
                profile=None if ridge is None else ridge[0],
                profile_error=None if ridge is None else _spread(ridge[1]),
                stderr=float(stderr),
                profile_stderr=float(profile_se),
                flat=flat,
            )
        )
    return FitProfile(
        profiles=tuple(profiles),
        chi2=float(chi2_hat),
        warnings=tuple(warnings),
        wall_time=time.perf_counter() - start_time,
    )


def _spread(replicates: np.ndarray) -> np.ndarray:
    """Standard deviation over the bootstrap replicates (rows: grid points)."""
    return np.std(replicates, axis=1, ddof=1)
