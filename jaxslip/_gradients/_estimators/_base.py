r"""Gradient estimators of ensemble event statistics: the abstract base and what they share.

Every estimator answers the same question -- the derivative of a statistic of an `Ensemble`'s
events (b, ln P(mu), a rate) with respect to some of s1, s2, k, gamma, d at a point theta -- and
returns a `GradientEstimate`: the value, the gradient, their standard errors and diagnostics.

The statistic is pooled over the realizations: `finalize(sum_r summaries_r)` (see
`_gradients/_ensemble_statistics.py`). Errors come from a bootstrap over realizations, *paired*
across the parameter sets of one estimate: each resample draws realizations once and re-pools every
parameter set with the same draw, so the common random numbers survive the resampling.

The concrete estimators live in one file each: `_finite_differences.py` (the reference: regression
finite differences), `_smoothed.py` (Gaussian smoothing, antithetic), `_pathwise.py` (autodiff
through windows of the solve, forward or reverse mode).
"""

from __future__ import annotations

import abc
import dataclasses
import math
import statistics

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..._model import Params
from .._ensemble import Ensemble
from .._ensemble_run import EnsembleRun, Snapshot
from .._ensemble_statistics import AbstractStatistic
from .._window import DIFFERENTIABLE


@dataclasses.dataclass(frozen=True, eq=False)
class GradientEstimate:
    """A gradient estimate of an ensemble statistic.

    **Fields:**

    - `names`: the parameters differentiated, in order; `theta`: their values.
    - `value`, `value_stderr`: the statistic at theta (pooled over realizations) and its bootstrap
      error; shape `out` (() for b).
    - `gradient`, `stderr`: d statistic / d theta, shape `out + (len(names),)`.
    - `estimator`: which estimator, with its settings.
    - `diagnostics`: estimator-specific checks (see each estimator).
    - `n_events`: events of the statistic's pool at theta (all events handed to it).
    - `member_steps`: chain-steps integrated, tangents of forward mode counted as extra chains.
    - `wall_time`: seconds.
    - `snapshot`: the state at theta at the end (a warm start for the next estimate), or None.
    - `run`: the `EnsembleRun` behind the estimate (the events of every parameter set; set 0 is
      theta itself), or None: a statistic of the same events at other settings (a fit's
      magnitude offset) needs no new simulation.
    """

    names: tuple[str, ...]
    theta: np.ndarray
    value: np.ndarray
    value_stderr: np.ndarray
    gradient: np.ndarray
    stderr: np.ndarray
    estimator: str
    diagnostics: dict
    n_events: int
    member_steps: int
    wall_time: float
    snapshot: Snapshot | None = None
    run: EnsembleRun | None = None

    def of(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """`(gradient, stderr)` with respect to one parameter."""
        i = self.names.index(name)
        return self.gradient[..., i], self.stderr[..., i]

    def confidence_interval(self, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
        """Normal-approximation interval `gradient -/+ z stderr` at confidence `level`."""
        if not 0 < level < 1:
            raise ValueError(f"level={level!r} must lie in (0, 1), e.g. 0.95")
        half = statistics.NormalDist().inv_cdf(0.5 + 0.5 * level) * self.stderr
        return self.gradient - half, self.gradient + half

    def relative(self) -> tuple[np.ndarray, np.ndarray]:
        """Gradient and error with respect to ln theta (`theta * d/dtheta`): comparable units."""
        return self.gradient * self.theta, self.stderr * np.abs(self.theta)

    def as_dict(self) -> dict:
        """Plain Python values (for JSON)."""

        def plain(x):
            return np.asarray(x, float).tolist()

        return {
            "names": list(self.names),
            "theta": plain(self.theta),
            "value": plain(self.value),
            "value_stderr": plain(self.value_stderr),
            "gradient": plain(self.gradient),
            "stderr": plain(self.stderr),
            "estimator": self.estimator,
            "n_events": int(self.n_events),
            "member_steps": int(self.member_steps),
            "wall_time": float(self.wall_time),
        }


class AbstractGradientEstimator(eqx.Module):
    """Estimates d statistic / d theta for an ensemble's events (see the module docstring)."""

    @abc.abstractmethod
    def estimate(
        self,
        statistic: AbstractStatistic,
        ensemble: Ensemble,
        names: tuple[str, ...] = ("s1", "s2", "k", "gamma"),
        theta: dict | None = None,
        *,
        seed: int = 0,
        progress: bool = False,
    ) -> GradientEstimate:
        """The gradient of `statistic` at `theta` (default: the ensemble's base parameters).

        **Arguments:**

        - `statistic`: e.g. `jaxslip.MaximumLikelihoodB(window=(-5.5, -1.0))`.
        - `ensemble`: the `jaxslip.Ensemble` (realizations, snapshot, run lengths).
        - `names`: the parameters to differentiate, a subset of s1, s2, k, gamma, d.
        - `theta`: `{name: value}` for those parameters (others: the ensemble's base values).
        - `seed`: randomness of the estimator itself (directions, bootstrap).
        - `progress`: show progress bars.
        """

    @property
    @abc.abstractmethod
    def description(self) -> str:
        """Name and settings, for reports."""


# ------------------------------------------------------------------------------------------------
# Shared helpers


def check_names(names) -> tuple[str, ...]:
    names = tuple(names)
    if not names:
        raise ValueError("name at least one parameter to differentiate, e.g. ('k', 'gamma')")
    bad = [n for n in names if n not in DIFFERENTIABLE]
    if bad or len(set(names)) != len(names):
        raise ValueError(
            f"cannot differentiate with respect to {bad or names}; choose distinct names from "
            f"{', '.join(DIFFERENTIABLE)} (v is fixed by the ensemble's snapshot)"
        )
    return names


def resolve_theta(ensemble: Ensemble, names: tuple[str, ...], theta) -> np.ndarray:
    """theta as a float array in `names` order (default: the ensemble's base parameters)."""
    base = ensemble.params
    if theta is None:
        return np.array([float(np.asarray(getattr(base, n))) for n in names])
    if isinstance(theta, dict):
        extra = set(theta) - set(names)
        if extra:
            raise ValueError(f"theta names {sorted(extra)} are not among {names}")
        return np.array([float(np.asarray(theta.get(n, getattr(base, n)))) for n in names])
    values = np.asarray(theta, float).reshape(-1)
    if values.size != len(names):
        raise ValueError(f"theta has {values.size} values for {len(names)} names {names}")
    return values


def parameter_sets(ensemble: Ensemble, names: tuple[str, ...], thetas: np.ndarray) -> Params:
    """A batched `Params` of the base parameters with the named fields set per row of `thetas`."""
    thetas = np.atleast_2d(np.asarray(thetas, float))
    if np.any(thetas < 0) or not np.all(np.isfinite(thetas)):
        raise ValueError(
            f"a perturbed parameter set left the physical range ({names} = "
            f"{thetas[np.any(thetas < 0, axis=1)][:1].tolist()}); use a smaller step or scale"
        )
    base = ensemble.params
    fields = {
        n: jnp.full(thetas.shape[0], float(np.asarray(getattr(base, n))))
        for n in ("s1", "s2", "k", "d", "v", "gamma")
    }
    for i, name in enumerate(names):
        fields[name] = jnp.asarray(thetas[:, i])
    return Params(**fields)


def set_summaries(statistic: AbstractStatistic, run: EnsembleRun, cycle_steps: float) -> np.ndarray:
    """Summaries of every (parameter set, realization) of a run, shape (sets, realizations, k)."""
    cycles = run.steps / cycle_steps
    order = np.argsort(run.member, kind="stable")
    mu_sorted = run.events.mu[order]
    bounds = np.searchsorted(run.member[order], np.arange(run.n_param_sets * run.realizations + 1))
    groups = [mu_sorted[bounds[i] : bounds[i + 1]] for i in range(len(bounds) - 1)]
    summaries = statistic.group_summaries(groups, cycles)
    return summaries.reshape(run.n_param_sets, run.realizations, -1)


def bootstrap_picks(rng: np.random.Generator, n_bootstrap: int, n: int) -> np.ndarray:
    """Resampling indices (n_bootstrap, n), with replacement."""
    return rng.integers(0, n, size=(n_bootstrap, n))


def resampled_totals(summaries: np.ndarray, picks: np.ndarray) -> np.ndarray:
    """Totals over resampled realizations: (B, sets, k) from summaries (sets, R, k)."""
    counts = np.stack([np.bincount(p, minlength=summaries.shape[1]) for p in picks])  # (B, R)
    return np.einsum("br,srk->bsk", counts.astype(float), summaries)


def nan_std(samples: np.ndarray, axis: int = 0) -> np.ndarray:
    """Standard deviation over finite samples (nan if fewer than 2)."""
    samples = np.asarray(samples, float)
    finite = np.isfinite(samples)
    count = finite.sum(axis=axis)
    filled = np.where(finite, samples, 0.0)
    mean = filled.sum(axis=axis) / np.maximum(count, 1)
    dev = np.where(finite, samples - np.expand_dims(mean, axis), 0.0)
    var = (dev**2).sum(axis=axis) / np.maximum(count - 1, 1)
    return np.where(count >= 2, np.sqrt(var), np.nan)


def paired_correlations(per_realization: np.ndarray, center: int, others) -> np.ndarray:
    """Correlation over realizations of the per-realization statistic of set `center` with each of
    `others` (scalar statistics; nan where undefined)."""
    x = per_realization[center]
    out = []
    for j in others:
        y = per_realization[j]
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.sum() < 3 or np.std(x[ok]) == 0 or np.std(y[ok]) == 0:
            out.append(math.nan)
        else:
            out.append(float(np.corrcoef(x[ok], y[ok])[0, 1]))
    return np.asarray(out)


def count_events(run: EnsembleRun, param_index: int) -> int:
    return int(np.sum(run.param_index == param_index))


def estimate_value(
    statistic: AbstractStatistic,
    ensemble: Ensemble,
    names: tuple[str, ...],
    theta,
    *,
    n_bootstrap: int = 200,
    seed: int = 0,
):
    """The statistic at theta alone (no gradient): `(value, stderr, run)`, one parameter set."""
    theta = resolve_theta(ensemble, names, theta)
    run = ensemble.run(parameter_sets(ensemble, names, theta[None]))
    summaries = set_summaries(statistic, run, ensemble.cycle_steps)
    value = statistic.finalize_many(summaries.sum(axis=1))[0]
    picks = bootstrap_picks(np.random.default_rng(seed), n_bootstrap, ensemble.realizations)
    stderr = nan_std(statistic.finalize_many(resampled_totals(summaries, picks))[:, 0])
    return value, stderr, run
