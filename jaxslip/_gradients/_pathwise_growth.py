r"""How the pathwise gradient grows with the window length (a diagnostic run on request).

In a chaotic system the tangent of the state grows like `exp(lambda t)`. `pathwise_growth` runs
`PathwiseForward` at several window lengths over the same stretch of an ensemble's run, and follows
the state tangent `|| dy / d ln theta ||` along the longest windows; the fitted rate lambda (per
loading cycle) says how long a window can be before the derivative of the smooth part is swamped
by an exponential growth. (This chain is not chaotic: its Lyapunov exponents, which
`jaxslip.lyapunov_exponents` computes, are all negative, and the parameter tangent followed here
comes in bursts during the slips, docs/gradients.md.) (The other two diagnostics live with the estimators:
`_tails.tail_diagnostics` for heavy tails of per-window terms, and each estimator's
`diagnostics["paired_correlation"]`, the correlation over realizations of the per-realization
statistic at two parameter sets sharing a potential and a start: `1 / (1 - rho)` is the variance
reduction the common random numbers buy for a difference.)
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._estimators._base import parameter_sets, resolve_theta
from ._estimators._pathwise import PathwiseForward
from ._window import params_with, state_tangent_norms


@dataclasses.dataclass(frozen=True)
class PathwiseGrowth:
    """The pathwise gradient against the window length.

    **Fields:**

    - `window_cycles`: the window lengths (loading cycles).
    - `gradient`, `stderr`: pathwise d statistic / d ln theta at each length, (lengths, P).
    - `window_norm`: root mean square over windows of the norm of one window's term (relative
      units; most short windows hold no event of the statistic's window, so a median is 0).
    - `tangent_time`, `tangent_median`, `tangent_max`: the state tangent norm
      `|| dy / d ln theta ||` along the longest windows (median and max over windows).
    - `growth_rate`: lambda of `tangent ~ exp(lambda t)`, per loading cycle, the least-squares
      slope of the log of the median over the longest window (negative: the tangent decays, as it
      does while blocks sit in their wells; the growth happens in bursts during slips).
    - `names`.
    """

    window_cycles: np.ndarray
    gradient: np.ndarray
    stderr: np.ndarray
    window_norm: np.ndarray
    tangent_time: np.ndarray
    tangent_median: np.ndarray
    tangent_max: np.ndarray
    growth_rate: float
    names: tuple[str, ...]


def pathwise_growth(
    statistic,
    ensemble,
    names=("s1", "s2", "k", "gamma"),
    *,
    window_cycles=(0.05, 0.1, 0.25, 0.5, 1.0),
    n_tangent_windows: int = 8,
    progress: bool = False,
) -> PathwiseGrowth:
    """Run `PathwiseForward` at each window length and follow the state tangent along the longest.

    The ensemble's collected length is set to the longest window (rounded to whole windows of every
    length), so every length sees the same stretch of the run.

    **Arguments:** `statistic`, `ensemble`, `names` as for the estimators; `window_cycles`: the
    lengths; `n_tangent_windows`: windows whose state tangent is followed (from realization 0 on).

    **Returns:** a `PathwiseGrowth`.
    """
    lengths = np.sort(np.asarray(window_cycles, float))
    longest = float(lengths[-1])
    ensemble = ensemble.with_lengths(cycles=longest)
    gradients, errors, norms = [], [], []
    for length in lengths:
        est = PathwiseForward(window_cycles=float(length)).estimate(
            statistic, ensemble, names, progress=progress
        )
        g, s = est.relative()
        gradients.append(np.asarray(g).reshape(-1, len(names))[0])
        errors.append(np.asarray(s).reshape(-1, len(names))[0])
        per_window = est.diagnostics["per_window"].reshape(est.diagnostics["n_windows"], -1)
        norms.append(float(np.sqrt(np.mean(np.sum(per_window**2, axis=1)))))
    # State tangent along windows as long as the longest, started at the run's first states.
    theta0 = resolve_theta(ensemble, names, None)
    window = ensemble.steps
    run = ensemble.run(parameter_sets(ensemble, names, theta0[None]), window_steps=window)
    n = min(n_tangent_windows, ensemble.realizations)
    starts = run.window_starts[0, :n, 0]
    steps0 = np.full(n, run.start_step + run.relax_steps)
    m = ensemble.plan.integrator.sample_every
    base_params = params_with(ensemble.params, names, theta0)
    tangent = state_tangent_norms(
        ensemble.plan, base_params, names, ensemble.plan.depths[:n], starts, steps0, window // m
    )
    time = (np.arange(1, window // m + 1) * m) / ensemble.cycle_steps
    median = np.median(tangent, axis=0)
    positive = median > 0
    rate = (
        float(np.polyfit(time[positive], np.log(median[positive]), 1)[0])
        if positive.sum() >= 2
        else math.nan
    )
    thin = max(1, time.size // 200)
    return PathwiseGrowth(
        window_cycles=lengths,
        gradient=np.asarray(gradients),
        stderr=np.asarray(errors),
        window_norm=np.asarray(norms),
        tangent_time=time[::thin],
        tangent_median=median[::thin],
        tangent_max=tangent.max(axis=0)[::thin],
        growth_rate=rate,
        names=tuple(names),
    )
