r"""Friction laws of the Carlson-Langer chain: when a block is stuck, and the friction it feels
while it slips.

A block of the chain (`_dynamics.py`) is *stuck* (exactly at rest) while its spring force `f`
stays inside the law's static range, and *slips* with the velocity-weakening friction
`d phi(2 alpha d U')` in its slip direction `d = +1` (or `-1`, backward) otherwise:

- `Law1991()` (Carlson, Langer, Shaw & Tang 1991): stuck while `f < 1`, no backward slip;
  `phi(y) = (1 - sigma) / (1 + y / (1 - sigma))`.
- `Law1989()` (Carlson & Langer 1989): stuck while `-1 < f < 1`, slips either way;
  `phi(y) = 1 / (1 + y)`, so `phi(0+) = 1` equals the threshold (a block needs the moving plate,
  `nu > 0`, to start at all).

The law is a static, typed part of `jaxslip.CarlsonLangerParams`: changing it recompiles. Inside an
RK4 stage `phi` is evaluated at `y = 2 alpha d U'` without `|.|` and continued smoothly to small
`y < 0` (clamped at `y >= -(1 - sigma)/2`, resp. `-1/2`, far from any root), so that a trial step
that overshoots a velocity zero stays smooth and the zero is located to the order of the method
(the reference `benchmarks/carlson_langer/carlson_langer_reference.py` does the same).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp


class AbstractFrictionLaw(eqx.Module):
    """A stick-slip friction law of the Carlson-Langer chain (see the module docstring).

    **Class attributes:** `name` (as results files and the CLI spell it), `backward` (whether a
    block can slip backward), `needs_plate_speed` (refuses `nu = 0`), `ftol` (a stuck block
    starts at `f >= 1 - ftol`: ties by symmetry start together), `window_offsets` (the default
    window of the small-event fit of b, in mu above the single-block magnitude).
    """

    name: eqx.AbstractClassVar[str]
    backward: eqx.AbstractClassVar[bool]
    needs_plate_speed: eqx.AbstractClassVar[bool]
    ftol: eqx.AbstractClassVar[float]
    window_offsets: eqx.AbstractClassVar[tuple[float, float]]

    @abc.abstractmethod
    def friction(self, y, sigma):
        """`phi(y)` for `y = 2 alpha d U'`, continued smoothly to small negative `y`."""

    def gap(self, f):
        """The onset event function of a stuck block: `> 0` while it stays stuck, `<= 0` once
        it must start."""
        if self.backward:
            return 1.0 - jnp.abs(f)
        return (1.0 - self.ftol) - f

    def gap_sign(self, f):
        """`d gap / d f`: -1 (forward threshold), +1 for a block pushed towards `f = -1`."""
        if self.backward:
            return jnp.where(f >= 0, -1.0, 1.0)
        return -jnp.ones_like(f)

    def start_direction(self, f):
        """The slip direction (`+1` or `-1`, as the mode's dtype allows) of a block starting at
        force `f`."""
        if self.backward:
            return jnp.where(f > 0, 1, -1)
        return jnp.ones_like(f, dtype=jnp.int32)

    def mode_at_rest(self, f):
        """The mode of a block at rest with force `f`: 0 stuck, `+1`/`-1` slipping (a block
        whose velocity reaches zero there sticks, or slips on at once: a restart or reversal)."""
        if self.backward:
            return jnp.where(f >= 1.0, 1, jnp.where(f <= -1.0, -1, 0))
        return jnp.where(f >= 1.0 - self.ftol, 1, 0)


class Law1991(AbstractFrictionLaw):
    """Carlson, Langer, Shaw & Tang (1991): stuck while `f < 1` (static friction up to 1, no
    backward slip); slipping friction `phi(y) = (1 - sigma) / (1 + y / (1 - sigma))`.

    **Example:**

    ```python
    import jaxslip
    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=0.01, nu=0.0,
                                         law=jaxslip.Law1991())
    ```
    """

    name: ClassVar[str] = "1991"
    backward: ClassVar[bool] = False
    needs_plate_speed: ClassVar[bool] = False
    ftol: ClassVar[float] = 1e-12
    window_offsets: ClassVar[tuple[float, float]] = (1.5, 6.5)

    def friction(self, y, sigma):
        s1 = 1.0 - sigma
        y = jnp.maximum(y, -0.5 * s1)
        # s1 / (1 + y / s1) with one division (the divisions are most of a stage's cost)
        return (s1 * s1) / (s1 + y)


class Law1989(AbstractFrictionLaw):
    """Carlson & Langer (1989): stuck while `-1 < f < 1`; slipping friction
    `sgn(U') / (1 + 2 alpha |U'|)`, exact thresholds (a block starts at `|f| = 1` with zero
    acceleration and is set moving by the plate: needs `nu > 0`). `sigma` is not used.
    """

    name: ClassVar[str] = "1989"
    backward: ClassVar[bool] = True
    needs_plate_speed: ClassVar[bool] = True
    ftol: ClassVar[float] = 0.0
    window_offsets: ClassVar[tuple[float, float]] = (4.5, 9.5)

    def friction(self, y, sigma):
        del sigma
        y = jnp.maximum(y, -0.5)
        return 1.0 / (1.0 + y)


LAWS = {"1991": Law1991, "1989": Law1989}
