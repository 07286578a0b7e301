r"""Lyapunov exponents of the chain in steady state: the QR (Benettin) method on jaxslip's own step.

K tangent vectors of the state y = (u, w) (2N numbers) are carried through every step of the
solver with `jax.linearize` of the step itself (`_integration.tableau_step` on `ChainField`: the
tangent map of the discrete step, not of a separately written Jacobian), and every
`orthonormalize_every` steps they are made orthonormal again by a QR decomposition,
$Q_j R_j = \Xi_j$. The logs of the diagonal of R are the growth of the K leading directions over
that interval, and the running estimates

$$\lambda_i(T) = \frac{1}{T} \sum_{j \le T / \Delta t} \ln |(R_j)_{ii}|$$

converge to the K leading Lyapunov exponents (Benettin, Galgani, Giorgilli and Strelcyn 1980).

Two exact facts check a computation. The damping is the same constant gamma for every block, so
the Jacobian of the vector field has trace $-N\gamma$ everywhere and the sum of all 2N exponents
is $-N\gamma$. More: with $\xi = e^{-\gamma t / 2} \eta$ the tangent equation
$\xi'' = DF(x(t))\,\xi - \gamma \xi'$ becomes $\eta'' = (DF + \gamma^2/4)\,\eta$, a linear
Hamiltonian flow (DF is the symmetric Hessian of the potential energy), whose exponents come in
pairs $\pm\nu_i$. So the spectrum is symmetric about $-\gamma/2$ (the pairing rule of
conformally symplectic flows, Dressler 1988), $\lambda_i + \lambda_{2N+1-i} = -\gamma$, and
$\lambda_1 \ge -\gamma/2$: a positive exponent needs the slips to stretch $\eta$ faster than
$\gamma/2$ on average. While every block sits in a well (all modes underdamped) every exponent is
$-\gamma/2$.
"""

from __future__ import annotations

import dataclasses
import math

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._integration import explicit_tableau, tableau_step
from .._model import ChainField, Frame, Params, flung_below
from .._simulation import Plan, SimulationError, site_range
from ._ensemble import Ensemble
from ._window import check_differentiable_plan, over_windows, window_geometry


@dataclasses.dataclass(frozen=True)
class LyapunovExponents:
    """The leading Lyapunov exponents of each realization of an ensemble, with their history.

    **Fields:**

    - `exponents`: (realizations, K) estimates at the end of the run, per unit time, in
      decreasing order.
    - `log_growth`: (realizations, intervals, K) $\\ln |R_{ii}|$ of every re-orthonormalization.
    - `slip_speed`: (realizations, intervals) the largest block speed $x_i' = w_i + v$ over each
      interval (the events: a stuck chain creeps at about v).
    - `interval_time`: time between re-orthonormalizations (`orthonormalize_every` steps of dt).
    - `cycle_time`: one loading cycle, 1 / v, in the same time units.
    - `gamma`: the damping (the spectrum is symmetric about -gamma / 2, see the module).
    """

    exponents: np.ndarray
    log_growth: np.ndarray
    slip_speed: np.ndarray
    interval_time: float
    cycle_time: float
    gamma: float

    @property
    def time(self) -> np.ndarray:
        """End of every interval, in loading cycles from the end of the transient."""
        n = self.log_growth.shape[1]
        return np.arange(1, n + 1) * self.interval_time / self.cycle_time

    @property
    def running(self) -> np.ndarray:
        """(realizations, intervals, K) running estimates per unit time (their convergence)."""
        n = self.log_growth.shape[1]
        return (
            np.cumsum(self.log_growth, axis=1)
            / (np.arange(1, n + 1) * self.interval_time)[None, :, None]
        )

    @property
    def per_cycle(self) -> np.ndarray:
        """`exponents` per loading cycle (e-foldings per 1 / v)."""
        return self.exponents * self.cycle_time

    @property
    def mean(self) -> np.ndarray:
        """(K,) mean over realizations, per unit time."""
        return self.exponents.mean(axis=0)

    @property
    def stderr(self) -> np.ndarray:
        """(K,) standard error of `mean` over realizations (nan with one realization)."""
        r = self.exponents.shape[0]
        if r < 2:
            return np.full(self.exponents.shape[1], math.nan)
        return self.exponents.std(axis=0, ddof=1) / math.sqrt(r)


def lyapunov_exponents(
    ensemble: Ensemble,
    n_exponents: int = 6,
    *,
    cycles: float = 10.0,
    transient_cycles: float = 1.0,
    orthonormalize_every: int = 50,
    seed: int = 0,
) -> LyapunovExponents:
    r"""The K leading Lyapunov exponents of every realization, from the ensemble's snapshot.

    The QR (Benettin) method on the solver's own step (module docstring):
    $\lambda_i = \lim_T \frac{1}{T} \sum_j \ln |(R_j)_{ii}|$, with K tangent vectors of the
    2N-dimensional state propagated by `jax.linearize` of each step and re-orthonormalized every
    `orthonormalize_every` steps. Run at the ensemble's base parameters from its burnt-in
    snapshot (prepare the ensemble with the burn-in the question needs): `transient_cycles` to
    turn the tangent vectors towards the leading directions, then `cycles` measured.
    With constant damping gamma, the 2N exponents sum to $-N\gamma$ and pair as
    $\lambda_i + \lambda_{2N+1-i} = -\gamma$: every exponent is negative unless the leading ones
    rise above $-\gamma/2$ by more than $\gamma/2$.

    **Arguments:**

    - `ensemble`: a `jaxslip.Ensemble` (constant step of an explicit Runge-Kutta solver).
    - `n_exponents`: K, from 1 to 2N (2N gives the whole spectrum).
    - `cycles`: length of the measured run in loading cycles (1 / v).
    - `transient_cycles`: cycles run first and not counted, in which the random initial tangent
      vectors turn towards the leading directions (an initial vector with little weight on the
      leading direction would bias the estimate by its log over T).
    - `orthonormalize_every`: steps between QR decompositions (short enough that the K
      directions stay numerically independent: growth ratios far below 1e16 over an interval).
    - `seed`: draws the initial orthonormal tangent vectors.

    **Returns:** a `LyapunovExponents` (exponents per unit time, their running estimates).

    **Example:**

    ```python
    import jaxslip
    ensemble = jaxslip.Ensemble.prepare(chain=jaxslip.Chain(n_blocks=8), realizations=2,
                                        burn_cycles=1, cycles=1)
    result = jaxslip.lyapunov_exponents(ensemble, 4, cycles=1, transient_cycles=0.5)
    print(result.mean, result.stderr)  # per unit time; result.per_cycle per loading cycle
    ```
    """
    plan = ensemble.plan
    check_differentiable_plan(plan)
    n_blocks = plan.chain.n_blocks
    if isinstance(n_exponents, bool) or int(n_exponents) != n_exponents:
        raise ValueError(f"n_exponents={n_exponents!r} must be a whole number from 1 to 2N")
    n_exponents = int(n_exponents)
    if not 1 <= n_exponents <= 2 * n_blocks:
        raise ValueError(
            f"n_exponents={n_exponents} must be from 1 to 2N = {2 * n_blocks} (the state of "
            f"{n_blocks} blocks has {2 * n_blocks} dimensions)"
        )
    if isinstance(orthonormalize_every, bool) or int(orthonormalize_every) != orthonormalize_every:
        raise ValueError(f"orthonormalize_every={orthonormalize_every!r} must be a whole number")
    every = int(orthonormalize_every)
    if every < 1:
        raise ValueError(f"orthonormalize_every={every} must be at least 1 step")
    if not (math.isfinite(cycles) and cycles > 0):
        raise ValueError(f"cycles={cycles} must be a positive number of loading cycles")
    if not (math.isfinite(transient_cycles) and transient_cycles >= 0):
        raise ValueError(
            f"transient_cycles={transient_cycles} must be a non-negative number of loading cycles"
        )
    n_intervals = max(1, round(cycles * ensemble.cycle_steps / every))
    n_transient = round(transient_cycles * ensemble.cycle_steps / every)
    rng = np.random.default_rng(seed)
    start = rng.standard_normal((ensemble.realizations, 2 * n_blocks, n_exponents))
    directions = np.linalg.qr(start)[0]  # (R, 2N, K), orthonormal columns
    directions = np.moveaxis(directions, 2, 1).reshape(
        ensemble.realizations, n_exponents, 2, n_blocks
    )
    y0 = np.stack([ensemble.snapshot.u, ensemble.snapshot.w], axis=1)
    out = tangent_run(
        plan,
        ensemble.params,
        plan.depths,
        y0,
        directions,
        n_transient + n_intervals,
        every,
        step0=ensemble.snapshot.step,
    )
    log_growth = out.log_growth[:, n_transient:]
    time = n_intervals * every * plan.dt
    v = float(np.asarray(ensemble.params.v))
    return LyapunovExponents(
        exponents=log_growth.sum(axis=1) / time,
        log_growth=log_growth,
        slip_speed=out.slip_speed[:, n_transient:],
        interval_time=every * plan.dt,
        cycle_time=1.0 / v,
        gamma=float(np.asarray(ensemble.params.gamma)),
    )


@dataclasses.dataclass(frozen=True)
class TangentRun:
    """What `tangent_run` returns (NumPy): `log_growth` (R, intervals, K), `slip_speed`
    (R, intervals), `states` (R, intervals, 2, N) at the end of every interval or None."""

    log_growth: np.ndarray
    slip_speed: np.ndarray
    states: np.ndarray | None


def tangent_run(
    plan: Plan,
    params: Params,
    depths,
    y0,
    directions,
    n_intervals: int,
    every: int,
    *,
    step0: int,
    states: bool = False,
) -> TangentRun:
    """Integrate the states `y0` (M, 2, N) over the potentials `depths` (M, L) at `params` (one
    set) with the tangent vectors `directions` (M, K, 2, N), from integration step `step0`, for
    `n_intervals` intervals of `every` steps, QR-orthonormalizing the tangents after each interval
    (`plan`: the ensemble's). `states=True` also returns the state at every interval's end."""
    check_differentiable_plan(plan)
    dtype = jnp.dtype(plan.integrator.dtype)
    v = float(np.asarray(params.v))
    steps = step0 + every * np.arange(n_intervals)
    base, frac = window_geometry(plan, v, steps)
    field = ChainField(plan.chain.boundary, plan.wells_per_side, arithmetic_exp=False)
    tableau = explicit_tableau(plan.integrator.solver)
    assert tableau is not None  # check_differentiable_plan
    stepper = _Stepper(field, tableau, plan.dt, every, states)
    growth, speed, ends, u_lo, u_hi = _tangent_run(
        stepper,
        params,
        jnp.asarray(depths, dtype),
        jnp.asarray(base),
        jnp.asarray(frac, dtype),
        jnp.asarray(y0, dtype),
        jnp.asarray(directions, dtype),
    )
    growth = np.asarray(growth)
    if not np.isfinite(growth).all():
        raise SimulationError(
            "a tangent vector became infinite or nan: use a smaller orthonormalize_every"
        )
    u_lo, u_hi = np.asarray(u_lo, float), np.asarray(u_hi, float)
    lo, hi = site_range(plan, params.broadcast(len(y0)), u_lo, u_hi, step0, n_intervals * every)
    if (flung_below(lo, plan.wells_per_side) | (hi > plan.depths.shape[1] - 1)).any():
        raise SimulationError(
            f"a block reached site {int(hi.max())} outside the potential's sites "
            f"0..{plan.depths.shape[1] - 1}; prepare the ensemble with a larger horizon_cycles"
        )
    return TangentRun(growth, np.asarray(speed), np.asarray(ends) if states else None)


class _Stepper(eqx.Module):
    field: ChainField
    tableau: diffrax.ButcherTableau = eqx.field(static=True)
    dt: float = eqx.field(static=True)
    every: int = eqx.field(static=True)
    keep_states: bool = eqx.field(static=True)


@eqx.filter_jit
def _tangent_run(stepper, params, depths, base, frac, y0, directions):
    h = jnp.asarray(stepper.dt, y0.dtype)
    n_exponents = directions.shape[1]

    def one(depth, y_start, tangents):
        def interval(carry, xs):
            y, q, u_lo, u_hi = carry
            b, fr = xs
            frame = Frame(params=params, depths=depth, base=b, frac=fr)

            def step(j, state):
                y, q, speed = state
                tau = j.astype(h.dtype) * h
                y1, linear = jax.linearize(lambda z: _tableau_step(stepper, tau, z, frame, h), y)
                speed = jnp.maximum(speed, jnp.max(jnp.abs(y1[1] + params.v)))
                return y1, jax.vmap(linear)(q), speed

            y, q, speed = jax.lax.fori_loop(0, stepper.every, step, (y, q, jnp.zeros((), y.dtype)))
            # The drive moves the frame by v * every * dt; u stays continuous (absolute offsets).
            flat = q.reshape(n_exponents, -1).T  # (2N, K)
            q_new, r = jnp.linalg.qr(flat)
            growth = jnp.log(jnp.abs(jnp.diagonal(r)))
            q = q_new.T.reshape(q.shape)
            carry = (y, q, jnp.minimum(u_lo, y[0]), jnp.maximum(u_hi, y[0]))
            return carry, (growth, speed, y if stepper.keep_states else jnp.zeros(()))

        init = (y_start, tangents, y_start[0], y_start[0])
        (_, _, u_lo, u_hi), (growth, speed, ends) = jax.lax.scan(interval, init, (base, frac))
        return growth, speed, ends, u_lo, u_hi

    return over_windows(one, y0.shape[0])(depths, y0, directions)


def _tableau_step(stepper, tau, y, frame, h):
    return tableau_step(stepper.tableau, stepper.field, tau, y, frame, h)
