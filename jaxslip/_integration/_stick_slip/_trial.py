r"""One RK4 trial of the slipping blocks over a span `h`, and the event functions whose zeros are
the transitions.

A *trial* integrates the slipping blocks from the state at the start of a sub-step; stuck blocks
are held exactly at rest (their acceleration is zero, and their positions are selected, not
updated, so they stay bitwise unchanged). The friction power `phi d U'` and, with `nu > 0`, the
plate power `nu sum_j (P - U_j)` are integrated with the same RK4 stages (the energy budget).

Event functions (one per block; a block's transition is a zero crossing of its function):

- slipping: `g = d U'` (its velocity in its slip direction), `g' = d f - phi(2 alpha d U')`;
- stuck: `g = gap(f)` (the law's distance to threshold), `g' = gap'(f) df/dt`.

A slipping block started at rest (`fresh`) crosses only once `g < 0` strictly; every other
crosses at `g <= 0`.
"""

from __future__ import annotations

import jax.numpy as jnp


def rk4_trial(field, params, u, v, mode, plate0, h, frozen: bool = False):
    """Classical RK4 of the slipping blocks from `(u, v)` over `h` (the plate moves at `nu`;
    `frozen`, static: it does not, and no plate work is integrated).

    **Returns:** `(u1, v1, dissipation, work)`: the state at the end (stuck blocks bitwise
    unchanged, velocity exactly 0) and the friction dissipation and plate work over the trial
    (each summed over blocks once, from the four stages' weighted powers).
    """
    nu = params.nu
    slipping = mode != 0
    h2 = 0.5 * h
    plate_mid = plate0 + nu * h2
    plate1 = plate0 + nu * h

    def stage(us, vs, plate):
        return field.acceleration(us, vs, plate, mode, params)

    a1, p1 = stage(u, v, plate0)
    ust2 = jnp.where(slipping, u + h2 * v, u)
    vst2 = v + h2 * a1
    a2, p2 = stage(ust2, vst2, plate_mid)
    ust3 = jnp.where(slipping, u + h2 * vst2, u)
    vst3 = v + h2 * a2
    a3, p3 = stage(ust3, vst3, plate_mid)
    ust4 = jnp.where(slipping, u + h * vst3, u)
    vst4 = v + h * a3
    a4, p4 = stage(ust4, vst4, plate1)
    h6 = h / 6.0
    u1 = jnp.where(slipping, u + h6 * (((v + 2.0 * vst2) + 2.0 * vst3) + vst4), u)
    v1 = v + h6 * (((a1 + 2.0 * a2) + 2.0 * a3) + a4)
    dissipation = h6 * jnp.sum(p1 + 2.0 * p2 + 2.0 * p3 + p4)
    if frozen:
        work = jnp.zeros_like(dissipation)
    else:
        work = (
            h6
            * nu
            * jnp.sum(
                (plate0 - u) + 2.0 * (plate_mid - ust2) + 2.0 * (plate_mid - ust3) + (plate1 - ust4)
            )
        )
    return u1, v1, dissipation, work


def event_functions(field, params, u, v, mode, plate, f=None):
    """`(g, g')` of every block at a state (see the module docstring); `f`: the spring force
    there, if already computed."""
    law = field.law
    f = field.force(u, plate, params) if f is None else f
    d = mode.astype(v.dtype)
    slipping = mode != 0
    g = jnp.where(slipping, d * v, law.gap(f))
    gp = jnp.where(
        slipping,
        d * f - field.friction(v, mode, params),
        law.gap_sign(f) * field.force_rate(v, params),
    )
    return g, gp


def crossed(g, fresh):
    """Which event functions have crossed: `g < 0`, or `g == 0` except for fresh blocks."""
    return (g < 0) | ((g == 0) & ~fresh)
