"""Solvers: classical RK4 on diffrax's Butcher-tableau machinery, the step functions the
integrator scans, and the linear-stability prediction of the largest stable step.

Any diffrax solver can be used. With a constant step an explicit Runge-Kutta solver (a
`diffrax.AbstractERK`: Heun, Midpoint, Ralston, Bosh3, Tsit5, Dopri5, Dopri8, `jaxslip.RK4`) is
stepped by `tableau_step`, which unrolls the solver's own tableau: the same arithmetic as
`solver.step`, without the stage loop, error estimate and dense output that a constant step does not
use (measured 1.5-2x faster, benchmarks/HISTORY.md). Every other solver (Euler, implicit Kvaerno,
...) is stepped through `solver.step` itself.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.flatten_util
import jax.numpy as jnp
import numpy as np

_rk4_tableau = diffrax.ButcherTableau(
    c=np.array([0.5, 0.5, 1.0]),
    b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
    b_error=np.zeros(4),
    a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
)


class RK4(diffrax.AbstractERK):
    """The classical 4th-order Runge-Kutta method (the paper's "standard Runge-Kutta procedure").

    It has no embedded error estimate (`b_error` is zero): use it with a constant step only.
    """

    tableau: ClassVar[diffrax.ButcherTableau] = _rk4_tableau
    interpolation_cls: ClassVar[Callable] = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

    def order(self, terms):
        del terms
        return 4


def explicit_tableau(solver) -> diffrax.ButcherTableau | None:
    """The explicit tableau of this solver that a constant-step run can unroll, or None."""
    if isinstance(solver, diffrax.AbstractERK):
        tableau = solver.tableau
        if isinstance(tableau, diffrax.ButcherTableau) and not tableau.implicit:
            return tableau
    return None


def has_tableau_fast_path(solver) -> bool:
    """Whether a constant-step run can unroll this solver's explicit tableau."""
    return explicit_tableau(solver) is not None


def tableau_step(tableau: diffrax.ButcherTableau, field, tau, y, args, h):
    """One explicit Runge-Kutta step with the stages unrolled (tableau coefficients are static)."""
    stages = [field(tau, y, args)]
    for c, a_row in zip(tableau.c, tableau.a_lower):
        z = jax.tree.map(
            lambda y0, *ks, a_row=a_row: (
                y0 + h * sum(float(a) * k for a, k in zip(a_row, ks) if a != 0)
            ),
            y,
            *stages,
        )
        stages.append(field(tau + float(c) * h, z, args))
    return jax.tree.map(
        lambda y0, *ks: y0 + h * sum(float(b) * k for b, k in zip(tableau.b_sol, ks) if b != 0),
        y,
        *stages,
    )


def is_sequential(tableau: diffrax.ButcherTableau) -> bool:
    """Whether every stage of an explicit tableau uses only the previous stage's derivative
    (`a_ij = 0` but for `j = i - 1`: the classical RK4, the midpoint rule, Heun, Ralston), so
    that `sequential_step` can step it with one derivative in flight."""
    return all(
        np.all(np.asarray(row)[:-1] == 0) and np.asarray(row)[-1] != 0 for row in tableau.a_lower
    )


def sequential_step(tableau: diffrax.ButcherTableau, field, tau, u, w, args, h):
    """`tableau_step` for a chain's second-order system `u' = w, w' = a(tau, u, w)` with `u`
    and `w` kept apart, u at every stage point with its ghost rows, and the stages in a loop
    (`is_sequential` tableaus, and boundaries whose `ghost_rows_apply`).

    The arithmetic is `tableau_step`'s on the stacked state `[u, w]`, term by term: stage i is
    evaluated at `z_i = y + h (a_i k_{i-1})` (the u-part of a stage's derivative is the w of
    its stage point), and the step is `y + h (((b_1 k_1 + b_2 k_2) + ...) + b_s k_s)`, summed
    in the same order; only where XLA fuses a multiply with an add may differ (the last bits:
    measured in `docs/performance.md`). Returns `(u, w)` one step later.

    Why this form (issue 31, `docs/performance.md`). XLA:CPU compiles each stage into one
    loop over blocks and chains, and LLVM vectorizes it over chains, or leaves it scalar where
    its cost model says so. It did at 128 bits (SSE, no masked loads) wherever the loop
    branches: on the stack index of the stacked state's derivative (w, or the acceleration),
    and at the chain's ends in the Laplacian's shifted slices, whose loads at the end rows
    are conditional. Here a stage reads u as a loop-carried array with its ghost rows
    (`AbstractBoundary.with_ghost_rows`, built by a small loop of its own), so its Laplacian is
    three unconditional slices, and each loop iteration evaluates one acceleration from the
    carried stage point. (With u and w apart but the stages unrolled, XLA fused every later
    stage into both outputs of the step, 9 accelerations per step instead of 4: a stage's
    acceleration has several consumers and no operation that XLA counts as expensive.)
    """
    dtype = u.dtype
    stages = tableau.num_stages
    # Row i: (a_i, b_{i-1}, c_i, b_i, a_{i+1}): stage i's point is z_w,i = w + h (a_i k_w,i-1)
    # and z_u,i = u + h (a_i z_w,i-1), its time tau + c_i h, the weights of the previous
    # stage's acceleration and of this stage's u-derivative z_w,i, and the coefficient of the
    # next point (a_0 = c_0 = 0 and b_{-1} = 0: the first stage is at y itself; a_s = 0).
    a = np.zeros(stages + 1)
    a[1:stages] = [float(np.asarray(row)[-1]) for row in tableau.a_lower]
    b = np.zeros(stages + 1)
    b[1 : stages + 1] = [float(x) for x in tableau.b_sol]  # b[i + 1] = b_i
    c = np.zeros(stages)
    c[1:] = [float(x) for x in tableau.c]
    rows = np.stack([a[:stages], b[:stages], c, b[1:], a[1:]], axis=1)
    table = jnp.asarray(np.concatenate([rows, np.zeros((1, 5))]), dtype)
    ghosts = field.boundary.with_ghost_rows

    def stage(i, carry):
        # What a stage computes from the carry, so that its acceleration has one consumer,
        # the carry (a second one in the same iteration gets the whole acceleration fused
        # into it: computed twice). The coefficients travel in the carry as scalars.
        z_u, k_w, sum_u, sum_w, (a_i, b_before, c_i, b_i, a_next) = carry
        z_w = w + h * (a_i * k_w)
        sum_w = sum_w + b_before * k_w
        sum_u = sum_u + b_i * z_w  # k_u,i = z_w,i
        k_w = field.acceleration_with_ghost_rows(tau + c_i * h, z_u, z_w, args)
        return ghosts(u + h * (a_next * z_w)), k_w, sum_u, sum_w, tuple(table[i + 1])

    zero_u, zero_w = jnp.zeros_like(u), jnp.zeros_like(w)
    _, k_w, sum_u, sum_w, _ = jax.lax.fori_loop(
        0, stages, stage, (ghosts(u), zero_w, zero_u, zero_w, tuple(table[0]))
    )
    sum_w = sum_w + float(tableau.b_sol[-1]) * k_w
    return u + h * sum_u, w + h * sum_w


def uses_constant_step(controller) -> bool:
    return isinstance(controller, diffrax.ConstantStepSize)


def _is_number(x) -> bool:
    try:
        float(x)
    except (TypeError, ValueError):
        return False
    return True


def check_controller(solver, controller) -> None:
    """Refuse combinations that would silently misbehave."""
    if not isinstance(solver, diffrax.AbstractSolver):
        raise ValueError(
            f"solver={solver!r} is not a diffrax solver; pass e.g. jaxslip.RK4() or diffrax.Tsit5()"
        )
    if not isinstance(controller, diffrax.AbstractStepSizeController):
        raise ValueError(
            f"stepsize_controller={controller!r} is not a diffrax step-size controller; pass "
            "diffrax.ConstantStepSize() or diffrax.PIDController(rtol=..., atol=...)"
        )
    if uses_constant_step(controller):
        root_finder = getattr(solver, "root_finder", None)
        if root_finder is not None and not (
            _is_number(getattr(root_finder, "rtol", 0))
            and _is_number(getattr(root_finder, "atol", 0))
        ):
            # diffrax takes an implicit solver's Newton tolerances from an adaptive controller;
            # with a constant step nothing supplies them and the first step fails obscurely.
            raise ValueError(
                f"{type(solver).__name__} with a constant step needs tolerances for its "
                f"nonlinear solve; pass e.g. {type(solver).__name__}(root_finder="
                "diffrax.VeryChord(rtol=1e-8, atol=1e-8))"
            )
        return
    tableau = getattr(solver, "tableau", None)
    if tableau is None or not np.any(np.asarray(tableau.b_error) != 0):
        raise ValueError(
            f"{type(solver).__name__} has no embedded error estimate, so it cannot drive an "
            f"adaptive controller; use diffrax.ConstantStepSize() or an adaptive solver such as "
            "diffrax.Tsit5() or diffrax.Dopri5()"
        )


# ---------------------------------------------------------------------------------------------
# Linear stability: the step's amplification on the damped oscillator u'' = -omega^2 u - gamma u'.


def _stability_function(tableau: diffrax.ButcherTableau) -> Callable[[np.ndarray], np.ndarray]:
    """R(z) = 1 + z b^T (I - z A)^{-1} 1, a polynomial for an explicit tableau (A nilpotent):
    R(z) = 1 + sum_j (b^T A^{j-1} 1) z^j."""
    s = tableau.num_stages
    a = np.zeros((s, s))
    for i, row in enumerate(tableau.a_lower, start=1):
        a[i, : len(row)] = row
    b = np.asarray(tableau.b_sol, float)
    coefficients = [1.0]
    power = np.ones(s)
    for _ in range(s):
        coefficients.append(float(b @ power))
        power = a @ power
    poly = np.polynomial.Polynomial(coefficients)
    return lambda z: poly(np.asarray(z, complex))


def _eigenvalues(omegas: np.ndarray, gamma: float) -> np.ndarray:
    """The eigenvalues of x'' + gamma x' + omega^2 x = 0 for each omega (both roots)."""
    with np.errstate(over="ignore", invalid="ignore"):
        half = np.float64(gamma) / 2
        disc = np.sqrt(half**2 - omegas.astype(complex) ** 2)
        roots = np.concatenate([-half + disc, -half - disc])
    if np.all(np.isfinite(roots)):
        return roots
    # (gamma / 2)^2 or omega^2 overflowed (a damping or stiffness near 1e154): the same roots
    # from the equation scaled by s = max(gamma / 2, omega), the small root from the product of
    # the two (omega^2), which the difference -gamma/2 + disc would lose to cancellation
    scale = max(abs(float(half)), float(np.max(omegas)))
    h, w = float(half) / scale, omegas.astype(complex) / scale
    disc = np.sqrt(h**2 - w**2)
    big = -h - disc
    small = np.where(big != 0, w**2 / np.where(big != 0, big, 1.0), -h + disc)
    return scale * np.concatenate([small, big])


def _generic_radius(solver) -> Callable[[float, np.ndarray, float], float]:
    """Spectral radius of one `solver.step` on the linear test system y = [x, x'] (any diffrax
    solver).

    A solver that carries state from step to step (the FSAL derivative of Runge-Kutta methods, the
    carried acceleration of `VelocityVerlet`) iterates the joint map of (y, state), so its
    floating-point state leaves join y in the matrix. For a consistent FSAL state (a function of
    y) the joint map has the same nonzero eigenvalues as the map on y alone.
    """

    def field(t, y, a):
        del t
        return jnp.stack([y[1], -(a[0] ** 2) * y[0] - a[1] * y[1]])

    term = diffrax.ODETerm(field)

    def pieces(h, omega, gamma):
        args = (omega, gamma)
        zero = jnp.zeros((), h.dtype)
        y0 = jnp.zeros(2, h.dtype)
        state = solver.init(term, zero, h, y0, args)
        dynamic, static = eqx.partition(state, eqx.is_inexact_array)
        flat, unravel = jax.flatten_util.ravel_pytree((y0, dynamic))

        def step(z):
            y, dyn = unravel(z)
            y1, _, _, state1, _ = solver.step(
                term, zero, h, y, args, eqx.combine(dyn, static), False
            )
            dyn1, _ = eqx.partition(state1, eqx.is_inexact_array)
            return jax.flatten_util.ravel_pytree((y1, dyn1))[0]

        # The map is linear: its columns are the images of the unit vectors.
        return jax.vmap(step)(jnp.eye(flat.size, dtype=flat.dtype)).T

    @jax.jit
    def matrices(h, omegas, gamma):
        return jax.vmap(lambda om: pieces(h, om, gamma))(omegas)

    def radius(h, omegas, gamma):
        mats = np.asarray(
            matrices(jnp.asarray(h, float), jnp.asarray(omegas, float), jnp.asarray(gamma, float))
        )
        if not np.all(np.isfinite(mats)):
            return math.inf
        return float(np.max(np.abs(np.linalg.eigvals(mats))))

    return radius


_GENERIC_RADII: dict = {}


def amplification_radius(solver) -> Callable[[float, np.ndarray, float], float]:
    """`radius(h, omegas, gamma)`: largest |eigenvalue| of the one-step map over the modes."""
    if has_tableau_fast_path(solver):
        r = _stability_function(solver.tableau)
        return lambda h, om, g: float(np.max(np.abs(r(h * _eigenvalues(om, g)))))
    if isinstance(solver, diffrax.Euler):
        return lambda h, om, g: float(np.max(np.abs(1 + h * _eigenvalues(om, g))))
    # Kept per solver: each one compiles a small function, and every `simulate` asks again.
    try:
        if solver not in _GENERIC_RADII:
            _GENERIC_RADII[solver] = _generic_radius(solver)
        return _GENERIC_RADII[solver]
    except TypeError:  # an unhashable solver
        return _generic_radius(solver)


def predict_stable_dt(solver, omega_max: float, gamma: float, *, n_modes: int = 65) -> float:
    """Largest constant step for which every linear mode with angular frequency in
    [0, omega_max] and damping gamma is stable, |amplification| <= 1 (bisection).

    Returns `math.inf` if no instability is found up to `dt = 1e4 / omega_max` (A-stable methods).
    """
    radius = amplification_radius(solver)
    omegas = np.linspace(0.0, omega_max, n_modes)
    tol = 1e-9

    def stable(h):
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is an instability
            return radius(h, omegas, gamma) <= 1 + tol

    lo, hi = 0.0, 0.01 / omega_max
    while stable(hi):
        lo, hi = hi, 2 * hi
        if hi > 1e4 / omega_max:
            return math.inf
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        if hi - lo < 1e-10 * hi:
            break
    return lo
