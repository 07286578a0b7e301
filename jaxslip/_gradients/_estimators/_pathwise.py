r"""Pathwise gradients: automatic differentiation through windows of the solve, labels held fixed.

The ensemble is run at theta, and the state is recorded every `window_cycles` loading cycles. Each
window is then integrated again from its recorded start (held fixed) as a JAX function of theta;
its slip points keep the cluster labels of the primal run, so every complete event's moment
`M_e = sum dx` is a smooth function of theta and so are the statistic's summaries. By the chain rule

$$\frac{dS}{d\theta} = \sum_{\rm windows\ w} \nabla F\!\left(\textstyle\sum_v s_v\right)
    \frac{d s_w}{d\theta},$$

with F the statistic's `finalize` and s_w a window's summaries: one term per window, whose spread
over realizations gives the standard error.

What this derivative leaves out is exactly what makes event statistics hard to differentiate:
points crossing the slip threshold, clusters merging or splitting, events moving in or out of the
fit window, and the change of the steady state itself (the window starts do not move). It is the
derivative of the *smooth part* only (docs/conventions.md, "Gradients of a chaotic system"); the validation report
(docs/gradients.md) says where it agrees with the finite-difference reference and where it fails.
Long windows do not help either, and not because of chaos: every Lyapunov exponent of the
chain is negative (at the standard set the largest is -1.3 per unit time, -89 per loading cycle;
`jaxslip.lyapunov_exponents`), so the tangent forgets a window's start within a fraction of a
cycle, and the derivative of the trajectory is already the derivative of any smooth function of it
(docs/gradients.md, "Why the pathwise gradient fails").

Two final classes share the pipeline: `PathwiseForward` (one tangent per parameter with
`jax.jacfwd`, memory of the state only) and `PathwiseReverse` (`jax.grad` per output, with
`jax.checkpoint` every `checkpoint_every` samples).
"""

from __future__ import annotations

import abc
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..._events import label_points
from .._ensemble import Ensemble
from .._ensemble_statistics import AbstractStatistic
from .._tails import tail_diagnostics
from .._window import (
    WindowScan,
    check_differentiable_plan,
    over_windows,
    params_with,
    window_displacements,
    window_geometry,
)
from ._base import (
    AbstractGradientEstimator,
    GradientEstimate,
    bootstrap_picks,
    check_names,
    count_events,
    nan_std,
    parameter_sets,
    resampled_totals,
    resolve_theta,
    set_summaries,
)


def _complete_clusters(labels: np.ndarray, n_clusters: int) -> np.ndarray:
    """1.0 for clusters 1..n that touch neither the first nor the last sample of the window."""
    cut = np.zeros(n_clusters + 1, bool)
    cut[labels[0]] = True
    cut[labels[-1]] = True
    return (~cut[1:]).astype(float)


def _round_up(n: int, multiple: int) -> int:
    return max(multiple, -(-n // multiple) * multiple)


class AbstractPathwise(AbstractGradientEstimator):
    """Pathwise gradient over windows started from steady-state states (module docstring).

    **Diagnostics:** `window_steps`, `n_windows`, `window_value` (the statistic of the windows'
    complete events, which the chain rule differentiates), `cut_fraction` (events dropped because
    they cross a window edge), `per_window` (each window's term, relative units), `tails`
    (heavy-tail measures of those terms per parameter, see `tail_diagnostics`).
    """

    window_cycles: eqx.AbstractVar[float]
    windows_per_realization: eqx.AbstractVar[int | None]
    batch_windows: eqx.AbstractVar[int]

    def __check_init__(self):
        if not self.window_cycles > 0:
            raise ValueError(f"window_cycles={self.window_cycles} must be positive (e.g. 0.25)")
        if self.windows_per_realization is not None and self.windows_per_realization < 1:
            raise ValueError("windows_per_realization must be None (all) or >= 1")
        if self.batch_windows < 1:
            raise ValueError(f"batch_windows={self.batch_windows} must be >= 1")

    @property
    @abc.abstractmethod
    def checkpoint_samples(self) -> int | None:
        """Samples per `jax.checkpoint` chunk of the tangent pass (None: no checkpoints)."""

    @abc.abstractmethod
    def _window_terms(
        self, scan_of, statistic, base_params, names, theta0, batch, jac_finalize, cycles
    ) -> np.ndarray:
        """d/dtheta of `jac_finalize @ s_w` for each window of `batch`: (windows, *out, P)."""

    def estimate(
        self,
        statistic: AbstractStatistic,
        ensemble: Ensemble,
        names=("s1", "s2", "k", "gamma"),
        theta=None,
        *,
        seed=0,
        progress=False,
    ):
        start = time.perf_counter()
        plan = ensemble.plan
        check_differentiable_plan(plan)
        names = check_names(names)
        theta0 = resolve_theta(ensemble, names, theta)
        window = round(self.window_cycles * ensemble.cycle_steps)
        m = plan.integrator.sample_every
        window = max(m, window - window % m)
        n_windows = max(1, ensemble.steps // window)
        run = ensemble.run(
            parameter_sets(ensemble, names, theta0[None]),
            steps=n_windows * window,
            window_steps=window,
            progress=progress,
        )
        summaries = set_summaries(statistic, run, ensemble.cycle_steps)
        value = statistic.finalize_many(summaries.sum(axis=1))[0]
        picks = bootstrap_picks(np.random.default_rng(seed), 200, ensemble.realizations)
        value_se = nan_std(statistic.finalize_many(resampled_totals(summaries, picks))[:, 0])

        # The windows: every (realization, window index), or an evenly spaced subset of them.
        use = np.arange(n_windows)
        if self.windows_per_realization is not None and self.windows_per_realization < n_windows:
            use = np.unique(
                np.linspace(0, n_windows - 1, self.windows_per_realization).round().astype(int)
            )
        r_of = np.repeat(np.arange(ensemble.realizations), use.size)
        j_of = np.tile(use, ensemble.realizations)
        assert run.window_starts is not None  # the run was given window_steps
        starts = run.window_starts[0][r_of, j_of]  # (W, 2, N)
        steps0 = run.start_step + run.relax_steps + j_of * window
        depths = plan.depths[r_of]
        base_params = params_with(ensemble.params, names, jnp.asarray(theta0))
        n_samples = window // m
        threshold = (
            plan.event_options.threshold_factor * float(np.asarray(ensemble.params.v)) * plan.dt * m
        )

        # Primal pass: label each window's slip points, keep the complete events' summaries.
        labels, complete, window_mu = [], [], []
        n_cut = n_all = 0
        for first in range(0, r_of.size, self.batch_windows):
            sl = slice(first, first + self.batch_windows)
            dx = window_displacements(
                plan, base_params, depths[sl], starts[sl], steps0[sl], n_samples
            )
            for d in dx:
                lab, n = label_points(
                    d > threshold,
                    connectivity=plan.event_options.connectivity,
                    periodic=plan.chain.boundary.periodic,
                )
                keep = _complete_clusters(lab, n)
                moments = np.bincount(lab.ravel(), weights=d.ravel(), minlength=n + 1)[1:]
                window_mu.append(np.log(moments[keep > 0]))
                labels.append(lab.astype(np.int32))
                complete.append(keep)
                n_cut += int(n - keep.sum())
                n_all += n
        cycles = n_samples * m / ensemble.cycle_steps
        totals = statistic.group_summaries(window_mu, cycles).sum(axis=0)
        window_value, jac_finalize = statistic.finalize_with_jacobian(totals)

        # Tangent pass, in batches of a fixed shape (padding windows carry no events).
        width = _round_up(max(len(c) for c in complete), 16)
        base, frac = window_geometry(plan, float(np.asarray(ensemble.params.v)), steps0)
        terms = []
        for first in range(0, r_of.size, self.batch_windows):
            idx = np.arange(first, min(first + self.batch_windows, r_of.size))
            pad = np.concatenate([idx, np.full(self.batch_windows - idx.size, idx[-1])])
            lab = np.stack([labels[i] for i in pad])
            comp = np.zeros((pad.size, width))
            for row, i in enumerate(pad):
                if row < idx.size:
                    comp[row, : len(complete[i])] = complete[i]
            batch = (depths[pad], base[pad], frac[pad], starts[pad], lab, comp)
            out = self._window_terms(
                lambda k: WindowScan.of(plan, k, self.checkpoint_samples),
                statistic,
                base_params,
                names,
                theta0,
                batch,
                jac_finalize,
                cycles,
            )
            terms.append(out[: idx.size])
        terms = np.concatenate(terms)  # (W, *out, P)
        gradient = terms.sum(axis=0)
        per_realization = np.stack(
            [terms[r_of == r].sum(axis=0) for r in range(ensemble.realizations)]
        )
        stderr = np.sqrt(ensemble.realizations) * per_realization.std(axis=0, ddof=1)
        relative_terms = terms * theta0
        diagnostics = {
            "window_steps": window,
            "n_windows": int(r_of.size),
            "window_value": window_value,
            "cut_fraction": n_cut / max(n_all, 1),
            "per_window": relative_terms,
            "tails": {
                name: tail_diagnostics(relative_terms[..., p].reshape(r_of.size, -1).sum(axis=1))
                for p, name in enumerate(names)
            },
        }
        # primal chain-steps: the run at theta, the labelling pass and the tangent pass's primal
        member_steps = run.realizations * (run.relax_steps + run.steps) + 2 * r_of.size * window
        return GradientEstimate(
            names=names,
            theta=theta0,
            value=value,
            value_stderr=value_se,
            gradient=gradient,
            stderr=stderr,
            estimator=self.description,
            diagnostics=diagnostics,
            n_events=count_events(run, 0),
            member_steps=int(member_steps),
            wall_time=time.perf_counter() - start,
            snapshot=run.snapshot_of(0),
            run=run,
        )


class PathwiseForward(AbstractPathwise):
    r"""Pathwise gradient by forward mode: `jax.jacfwd` over the parameters through each window
    (one tangent per parameter; the memory of the state only).

    **Arguments:**

    - `window_cycles`: window length in loading cycles (default 0.25). Longer windows cut fewer
      events at their edges; the tangent does not grow with the length (every Lyapunov exponent
      is negative), so a window edge in the quiet part of the cycle changes nothing.
    - `windows_per_realization`: use only this many (evenly spaced) windows of each realization's
      collected part (default: all).
    - `batch_windows`: windows integrated together (memory).
    """

    window_cycles: float = eqx.field(static=True, default=0.25)
    windows_per_realization: int | None = eqx.field(static=True, default=None)
    batch_windows: int = eqx.field(static=True, default=32)

    @property
    def checkpoint_samples(self):
        return None

    @property
    def description(self):
        return (
            f"pathwise, forward mode ({self.window_cycles:g}-cycle windows from steady-state "
            "states, labels held fixed)"
        )

    def _window_terms(
        self, scan_of, statistic, base_params, names, theta0, batch, jac_finalize, cycles
    ):
        scan = scan_of(batch[5].shape[1])
        ds = _forward_terms(
            scan,
            statistic,
            base_params,
            names,
            jnp.asarray(theta0),
            jnp.asarray(cycles),
            *(jnp.asarray(a) for a in batch),
        )  # (W, k, P)
        return np.einsum("...k,wkp->w...p", jac_finalize, np.asarray(ds))


class PathwiseReverse(AbstractPathwise):
    r"""Pathwise gradient by reverse mode: `jax.grad` of each output through each window, with
    `jax.checkpoint` every `checkpoint_every` samples (memory ~ samples / checkpoint_every +
    checkpoint_every states per window instead of all samples).

    **Arguments:** `window_cycles`, `windows_per_realization`, `batch_windows` as for
    `PathwiseForward`; `checkpoint_every`: samples per checkpointed chunk (default 250).
    """

    window_cycles: float = eqx.field(static=True, default=0.25)
    windows_per_realization: int | None = eqx.field(static=True, default=None)
    batch_windows: int = eqx.field(static=True, default=32)
    checkpoint_every: int = eqx.field(static=True, default=250)

    @property
    def description(self):
        return (
            f"pathwise, reverse mode with checkpoints every {self.checkpoint_every} samples "
            f"({self.window_cycles:g}-cycle windows, labels held fixed)"
        )

    @property
    def checkpoint_samples(self):
        return self.checkpoint_every

    def _window_terms(
        self, scan_of, statistic, base_params, names, theta0, batch, jac_finalize, cycles
    ):
        scan = scan_of(batch[5].shape[1])
        out_shape = jac_finalize.shape[:-1]
        cotangents = jac_finalize.reshape(-1, jac_finalize.shape[-1])  # (O, k)
        grads = _reverse_terms(
            scan,
            statistic,
            base_params,
            names,
            jnp.asarray(theta0),
            jnp.asarray(cycles),
            jnp.asarray(cotangents),
            *(jnp.asarray(a) for a in batch),
        )  # (W, O, P)
        grads = np.asarray(grads)
        return grads.reshape((grads.shape[0],) + out_shape + (grads.shape[-1],))


def _one_window(scan, statistic, base_params, names, cycles):
    def summaries(theta, depth, base, frac, y0, labels, complete):
        params = params_with(base_params, names, theta)
        return scan.summaries(statistic, params, depth, base, frac, y0, labels, complete, cycles)

    return summaries


@eqx.filter_jit
def _forward_terms(
    scan,
    statistic,
    base_params,
    names,
    theta0,
    cycles,
    depths,
    base,
    frac,
    starts,
    labels,
    complete,
):
    summaries = _one_window(scan, statistic, base_params, names, cycles)

    def one(depth, b, fr, y0, lab, comp):
        return jax.jacfwd(summaries)(theta0, depth, b, fr, y0, lab, comp)  # (k, P)

    return over_windows(one, starts.shape[0])(depths, base, frac, starts, labels, complete)


@eqx.filter_jit
def _reverse_terms(
    scan,
    statistic,
    base_params,
    names,
    theta0,
    cycles,
    cotangents,
    depths,
    base,
    frac,
    starts,
    labels,
    complete,
):
    summaries = _one_window(scan, statistic, base_params, names, cycles)

    def one(depth, b, fr, y0, lab, comp):
        _, pullback = jax.vjp(lambda th: summaries(th, depth, b, fr, y0, lab, comp), theta0)
        return jax.vmap(lambda c: pullback(c)[0])(cotangents)  # (O, P)

    return over_windows(one, starts.shape[0])(depths, base, frac, starts, labels, complete)
