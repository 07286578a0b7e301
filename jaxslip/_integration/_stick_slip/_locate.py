r"""Locating the earliest transition inside a sub-step.

When a trial over `[0, h]` (offsets from the sub-step start) has crossed, the earliest crossing is
bracketed in `[a, b]`: no event function has crossed at `a`, some have at `b`. Each aim is the
root of the cubic Hermite interpolant of an event function (its values and exact time derivatives
at both ends of the bracket), a little past it, so that the next trial lands on the crossed side:
the bracket shrinks quadratically (4.4 trials per transition in the reference). The step is
committed to the crossed end `b` once it is within `tol` of the earliest root (`tol = 1e-13 dt`),
so transitions are located to the order of the method and the event moments keep RK4's order.

Only the `SHORTLIST` crossed functions with the earliest secant roots get a Hermite root: a
dense root of every block would cost more than the trial itself. A function left off can only
make an aim late; the trial there then shows it crossed, and the bracket shrinks to it.
"""

from __future__ import annotations

import jax.numpy as jnp

from ._trial import crossed

SHORTLIST = 4
_BISECTIONS = 48
_SLOW_AFTER = 8  # aims after which every other one bisects (a safeguard, as the reference)


def hermite_root(a, b, fa, fpa, fb, fpb):
    """A sign change of the cubic Hermite interpolant on `[a, b]` (`fa >= 0 >= fb`), by
    bisection to `2^-48` of the bracket (elementwise)."""
    span = b - a
    lo, hi = jnp.zeros_like(fa), jnp.ones_like(fa)
    for _ in range(_BISECTIONS):
        t = 0.5 * (lo + hi)
        t2 = t * t
        t3 = t2 * t
        p = (
            fa * (2 * t3 - 3 * t2 + 1)
            + span * fpa * (t3 - 2 * t2 + t)
            + fb * (-2 * t3 + 3 * t2)
            + span * fpb * (t3 - t2)
        )
        lo, hi = jnp.where(p > 0, t, lo), jnp.where(p > 0, hi, t)
    return a + span * hi


def earliest_root(bracket, fresh):
    """The earliest Hermite root among the shortlisted crossed event functions at `b`."""
    a, b = bracket.a, bracket.b
    hit = crossed(bracket.gb, fresh)
    fall = bracket.ga - bracket.gb
    secant = jnp.where(hit, a + (b - a) * bracket.ga / jnp.where(fall > 0, fall, 1.0), jnp.inf)
    picks = []
    blocks = jnp.arange(secant.shape[0])
    for _ in range(SHORTLIST):
        k = jnp.argmin(secant)
        picks.append((k, jnp.isfinite(secant[k])))
        secant = jnp.where(blocks == k, jnp.inf, secant)  # not a scatter, which vmap copies
    index = jnp.stack([k for k, _ in picks])
    valid = jnp.stack([ok for _, ok in picks])
    roots = hermite_root(
        a, b, bracket.ga[index], bracket.gpa[index], bracket.gb[index], bracket.gpb[index]
    )
    return jnp.min(jnp.where(valid, roots, jnp.inf))


def next_aim(bracket, best, tol):
    """`(converged, aim)`: whether `b` is within `tol` of the earliest root (or the bracket is
    that small, or 100 aims were spent: a locate failure), else the next trial's span."""
    a, b = bracket.a, bracket.b
    converged = (b - best <= tol) | (b - a <= tol)
    aims = bracket.aims + 1
    aim = best + 0.5 * tol
    middle = 0.5 * (a + b)
    aim = jnp.where((aim > a) & (aim < b), aim, middle)
    aim = jnp.where((aims > _SLOW_AFTER) & (aims % 2 == 0), middle, aim)
    return converged, bracket.aims >= 100, aim
