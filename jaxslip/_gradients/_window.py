r"""Differentiable integration of short windows of a run, for pathwise gradients.

A *window* is `n_samples` sampling intervals of one chain started from a recorded state (a point
of a steady-state run, see `Ensemble.run(window_steps=...)`). Its start state is held fixed: it
does not depend on the parameters, so the derivative of anything computed from the window is the
response of the window alone.

- `window_displacements` integrates a batch of windows with the core's compiled `advance` and
  returns the per-sample displacements `dx` (the primal pass whose slip points are then labelled).
- `WindowScan.summaries` integrates one window again as a pure function of the parameters and
  accumulates, sample by sample, the moment of every labelled cluster (a segment sum with the labels
  held fixed), then the statistic's additive summaries of the complete events. Nothing of size
  (samples x blocks) is kept, so forward mode (`jax.jacfwd`, one tangent per parameter) needs the
  memory of the state only.
- With `checkpoint_every=c` the scan over samples is split into chunks of c samples under
  `jax.checkpoint`: reverse mode (`jax.grad`) then stores one state per chunk and recomputes the
  inside of a chunk during the backward pass (memory ~ n/c + c states instead of n).
- `over_windows` vmaps a per-window function over a batch and splits the batch over the CPU
  devices (`jax.shard_map`), like the core's `advance`.

Only constant steps of an explicit Runge-Kutta solver (`jaxslip.RK4`, `diffrax.Tsit5`, ...) are
supported: the step is the solver's own unrolled tableau (`_solvers.tableau_step`).
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec
from jaxtyping import Array, Float, Int

from .._integration import (
    Carry,
    Stepping,
    advance,
    device_mesh,
    explicit_tableau,
    has_tableau_fast_path,
    tableau_step,
    uses_constant_step,
)
from .._model import ChainField, Frame, Params
from .._simulation import Plan

DIFFERENTIABLE = ("s1", "s2", "k", "gamma", "d")
_FIELDS = ("s1", "s2", "k", "d", "v", "gamma")


def check_differentiable_plan(plan: Plan) -> None:
    """Refuse integrators the window integrator cannot differentiate."""
    integ = plan.integrator
    if not (uses_constant_step(integ.stepsize_controller) and has_tableau_fast_path(integ.solver)):
        raise ValueError(
            "pathwise gradients integrate windows with a constant step of an explicit Runge-Kutta "
            f"solver; this ensemble uses {type(integ.solver).__name__} with "
            f"{type(integ.stepsize_controller).__name__}. Use jaxslip.Integrator() (RK4, constant "
            "step) or another estimator"
        )


def params_with(base: Params, names: tuple[str, ...], values) -> Params:
    """`base` (one set) with the named fields replaced by `values[i]` (possibly traced)."""
    fields = {n: getattr(base, n) for n in _FIELDS}
    for i, name in enumerate(names):
        fields[name] = values[i]
    return Params(**fields)


def window_geometry(plan: Plan, v: float, steps0) -> tuple[np.ndarray, np.ndarray]:
    """`(base, frac)` of the frames of windows starting at integration steps `steps0`: the array
    index of the site each block sits on (site number minus the plan's first stored site) and the
    fractional part of the driver's offset, exactly as the core's `_simulation.frame_at`."""
    drive = v * (np.asarray(steps0, np.float64) * plan.dt)
    shift = np.floor(drive)
    base = (
        np.arange(1, plan.chain.n_blocks + 1)[None, :]
        + shift[:, None].astype(np.int64)
        - getattr(plan, "first_site", 0)
    )
    return base.astype(np.int32), drive - shift


def _devices_for(n: int) -> int:
    count = jax.local_device_count()
    return count if count > 1 and n % count == 0 else 1


def over_windows(fn, n_windows: int):
    """`fn` of one window, vmapped over the leading axis of every argument and split over the CPU
    devices when the batch divides evenly."""
    batched = jax.vmap(fn)
    n_devices = _devices_for(n_windows)
    if n_devices == 1:
        return batched

    def sharded(*args):
        spec = PartitionSpec("batch")
        return jax.shard_map(
            batched,
            mesh=device_mesh(n_devices),
            in_specs=(spec,) * len(args),
            out_specs=spec,
            check_vma=False,
        )(*args)

    return sharded


def window_displacements(
    plan: Plan, params: Params, depths, starts, steps0, n_samples: int
) -> np.ndarray:
    """Per-sample displacements `dx` (windows, n_samples, N) of a batch of windows (primal only).

    **Arguments:** `plan` (the ensemble's); `params` (one set); `depths` (windows, L); `starts`
    (windows, 2, N) states `(u, w)`; `steps0` integration step of each start; `n_samples`.
    """
    integ = plan.integrator
    dtype = jnp.dtype(integ.dtype)
    field = ChainField(plan.chain.boundary, plan.wells_per_side)
    stepping = Stepping(
        integ.solver, integ.stepsize_controller, plan.dt, integ.sample_every, integ.max_steps
    )
    starts = np.asarray(starts, float)
    v = float(np.asarray(params.v))
    base, frac = window_geometry(plan, v, steps0)
    n = starts.shape[0]
    frame = Frame(
        params=jax.tree.map(lambda a: jnp.full(n, a, dtype), params),
        depths=jnp.asarray(depths, dtype),
        base=jnp.asarray(base),
        frac=jnp.asarray(frac, dtype),
    )
    carry = Carry(jnp.asarray(starts[:, 0], dtype), jnp.asarray(starts[:, 1], dtype))
    out = advance(field, stepping, carry, frame, n_samples, True, _devices_for(n))
    us = np.asarray(out.u_samples, float)
    dx = np.diff(np.concatenate([starts[:, 0][:, None], us], axis=1), axis=1)
    return dx + v * plan.dt * integ.sample_every


class WindowScan(eqx.Module):
    """One window as a pure function of the parameters (static configuration only)."""

    field: ChainField
    tableau: diffrax.ButcherTableau = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    sample_every: int = eqx.field(static=True)
    n_clusters: int = eqx.field(static=True)
    checkpoint_every: int | None = eqx.field(static=True)

    @classmethod
    def of(cls, plan: Plan, n_clusters: int, checkpoint_every: int | None = None) -> WindowScan:
        check_differentiable_plan(plan)
        tableau = explicit_tableau(plan.integrator.solver)
        assert tableau is not None  # check_differentiable_plan
        # jnp.exp in the AD passes: jax.jacfwd through the arithmetic exponential ran 1.8x
        # slower (benchmarks/fits/gradient_cost.py); values differ from the primal pass's by a few
        # ulp, like any two compilations (labels come from the primal pass).
        return cls(
            ChainField(plan.chain.boundary, plan.wells_per_side, arithmetic_exp=False),
            tableau,
            plan.dt,
            plan.integrator.sample_every,
            n_clusters,
            checkpoint_every,
        )

    def _sample_fn(self, frame: Frame, h):
        m = self.sample_every
        shift = frame.params.v * h * m

        def sample(carry, xs):
            y, moments = carry
            n, row = xs

            def one(j, y):
                tau = (n * m + j).astype(h.dtype) * h
                return tableau_step(self.tableau, self.field, tau, y, frame, h)

            y1 = jax.lax.fori_loop(0, m, one, y) if m > 1 else one(0, y)
            return (y1, moments.at[row].add(y1[0] - y[0] + shift)), None

        return sample

    def moments(
        self, y0: Float[Array, "2 blocks"], frame: Frame, labels: Int[Array, "samples blocks"]
    ) -> Float[Array, " clusters+1"]:
        """Moment of every label 0..n_clusters (label 0 collects the non-slipping points)."""
        h = jnp.asarray(self.dt, y0.dtype)
        sample = self._sample_fn(frame, h)
        n_samples = labels.shape[0]
        init = (y0, jnp.zeros(self.n_clusters + 1, y0.dtype))
        index = jnp.arange(n_samples)
        c = self.checkpoint_every
        if c is None or c >= n_samples:
            (_, moments), _ = jax.lax.scan(sample, init, (index, labels))
            return moments
        n_chunks = -(-n_samples // c)
        pad = n_chunks * c - n_samples
        # Padded samples step on past the window and add to label 0 only, which is discarded.
        index = jnp.concatenate([index, n_samples + jnp.arange(pad)]).reshape(n_chunks, c)
        rows = jnp.concatenate([labels, jnp.zeros((pad, labels.shape[1]), labels.dtype)])
        rows = rows.reshape(n_chunks, c, labels.shape[1])

        @jax.checkpoint
        def chunk(carry, xs):
            return jax.lax.scan(sample, carry, xs)[0], None

        (_, moments), _ = jax.lax.scan(chunk, init, (index, rows))
        return moments

    def summaries(
        self, statistic, params: Params, depths, base, frac, y0, labels, complete, cycles
    ) -> Float[Array, " k"]:
        """The statistic's summaries of the window's complete events (`complete[e]` = 1 for
        label e + 1 inside the window, 0 for cut events and padding)."""
        frame = Frame(params=params, depths=depths, base=base, frac=frac)
        moments = self.moments(y0, frame, labels)[1:]
        mu = jnp.log(jnp.where(complete > 0, moments, 1.0))
        return statistic.summaries(mu, complete, cycles)


def state_tangent_norms(
    plan: Plan, params: Params, names: tuple[str, ...], depths, starts, steps0, n_samples: int
) -> np.ndarray:
    r"""`|| d y(t_n) / d ln theta ||` along each window (y = (u, w), tangents of the named
    parameters in relative units, zero at the window start), shape (windows, n_samples).

    Chaos would show as exponential growth of this norm with the window length (for the
    exponents themselves see `jaxslip.lyapunov_exponents`)."""
    check_differentiable_plan(plan)
    dtype = jnp.dtype(plan.integrator.dtype)
    base, frac = window_geometry(plan, float(np.asarray(params.v)), steps0)
    scan = WindowScan.of(plan, 0)
    theta0 = jnp.asarray([float(np.asarray(getattr(params, n))) for n in names], dtype)
    args = (
        jnp.asarray(depths, dtype),
        jnp.asarray(base),
        jnp.asarray(frac, dtype),
        jnp.asarray(starts, dtype),
    )
    return np.asarray(_state_tangent_norms(scan, params, names, theta0, n_samples, *args))


@eqx.filter_jit
def _state_tangent_norms(scan, params, names, theta0, n_samples, depths, base, frac, starts):
    h = jnp.asarray(scan.dt, starts.dtype)
    m = scan.sample_every

    def one(depth, b, fr, y0):
        def trajectory(log_theta):
            frame = Frame(
                params=params_with(params, names, theta0 * jnp.exp(log_theta)),
                depths=depth,
                base=b,
                frac=fr,
            )

            def sample(y, n):
                def step(j, y):
                    tau = (n * m + j).astype(h.dtype) * h
                    return tableau_step(scan.tableau, scan.field, tau, y, frame, h)

                y = jax.lax.fori_loop(0, m, step, y) if m > 1 else step(0, y)
                return y, y

            return jax.lax.scan(sample, y0, jnp.arange(n_samples))[1]

        tangents = jax.jacfwd(trajectory)(jnp.zeros(len(names), h.dtype))  # (n, 2, N, P)
        return jnp.sqrt(jnp.sum(tangents**2, axis=(1, 2, 3)))

    return over_windows(one, starts.shape[0])(depths, base, frac, starts)
