r"""Damped symplectic-type solvers for second-order systems written as first-order ones.

diffrax's `SemiImplicitEuler` splits the state into two terms, `x' = f(v)` and `v' = g(x)`, so
its acceleration cannot depend on the velocity: it cannot hold the chain's damping `-gamma x'`.
These solvers take the ordinary single `diffrax.ODETerm` of jaxslip's vector field instead. The
state is one array whose leading axis of size 2 holds positions and velocities, `y = [x, v]`, and
the vector field must be of the form `f(t, [x, v]) = [v, a(t, x, v)]`; only its second row, the
acceleration, is used.

- `SymplecticEuler`: $v_1 = v_0 + h\,a(t_0, x_0, v_0)$, $x_1 = x_0 + h\,v_1$. First order, one
  evaluation per step; symplectic when `a` does not depend on `v`.
- `VelocityVerlet`: the kick-drift-kick velocity Verlet with a predicted velocity in the
  velocity-dependent force (the "modified velocity Verlet" of dissipative particle dynamics):

  $$v_{1/2} = v_0 + \tfrac{h}{2} a_0, \quad x_1 = x_0 + h v_{1/2}, \quad
    a_1 = a(t_1, x_1, v_0 + h a_0), \quad v_1 = v_{1/2} + \tfrac{h}{2} a_1.$$

  Second order, one evaluation per step (the solver state carries `a_1` into the next step);
  symplectic and time-reversible when `a` does not depend on `v`.

Neither has an error estimate: use them with `diffrax.ConstantStepSize()`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float


def _acceleration(term, t, x, v, args):
    return term.vf(t, jnp.stack([x, v]), args)[1]


class SymplecticEuler(diffrax.AbstractSolver):
    """Semi-implicit (symplectic) Euler that keeps velocity-dependent forces such as damping.

    Kick with the acceleration at the old state, then drift with the new velocity. For
    `y = [x, v]` with `f(t, y) = [v, a(t, x, v)]` (jaxslip's vector field); constant steps only.

    **Example:**

    ```python
    import jaxslip
    integrator = jaxslip.Integrator(solver=jaxslip.SymplecticEuler(), dt=0.002)
    ```
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable] = diffrax.LocalLinearInterpolation

    def order(self, terms):
        del terms
        return 1

    def init(self, terms, t0, t1, y0, args):
        del terms, t0, t1, y0, args

    def step(self, terms, t0, t1, y0: Float[Array, "2 ..."], args, solver_state, made_jump):
        del solver_state, made_jump
        h = t1 - t0
        x0, v0 = y0[0], y0[1]
        v1 = v0 + h * _acceleration(terms, t0, x0, v0, args)
        x1 = x0 + h * v1
        y1 = jnp.stack([x1, v1])
        return y1, None, dict(y0=y0, y1=y1), None, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)


class VelocityVerlet(diffrax.AbstractSolver):
    """Velocity Verlet (kick-drift-kick) with a predicted velocity in the damping force.

    Second order with one vector-field evaluation per step: the acceleration at the end of a step
    is carried in the solver state and opens the next one. For `y = [x, v]` with
    `f(t, y) = [v, a(t, x, v)]`; constant steps only.

    **Example:**

    ```python
    import jaxslip
    run = jaxslip.simulate(steps=2000, burn_steps=0,
                           integrator=jaxslip.Integrator(solver=jaxslip.VelocityVerlet(),
                                                         dt=0.005))
    ```
    """

    term_structure: ClassVar = diffrax.AbstractTerm
    interpolation_cls: ClassVar[Callable] = diffrax.LocalLinearInterpolation

    def order(self, terms):
        del terms
        return 2

    def init(self, terms, t0, t1, y0, args):
        del t1
        return _acceleration(terms, t0, y0[0], y0[1], args)

    def step(self, terms, t0, t1, y0: Float[Array, "2 ..."], args, solver_state, made_jump):
        h = t1 - t0
        x0, v0 = y0[0], y0[1]
        if isinstance(made_jump, bool):  # jaxslip's own stepping loop passes a plain False
            a0 = _acceleration(terms, t0, x0, v0, args) if made_jump else solver_state
        else:
            a0 = jax.lax.cond(
                made_jump, lambda: _acceleration(terms, t0, x0, v0, args), lambda: solver_state
            )
        v_half = v0 + 0.5 * h * a0
        x1 = x0 + h * v_half
        a1 = _acceleration(terms, t1, x1, v0 + h * a0, args)
        v1 = v_half + 0.5 * h * a1
        y1 = jnp.stack([x1, v1])
        return y1, None, dict(y0=y0, y1=y1), a1, diffrax.RESULTS.successful

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)
