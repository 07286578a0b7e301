"""The chain: number of blocks, boundary condition, initial configuration."""

from __future__ import annotations

import equinox as eqx

from ._boundary import AbstractBoundary, Free
from ._initial import AbstractInitialCondition, Uniform


class Chain(eqx.Module):
    """Shape-defining description of the chain (static: changing it recompiles).

    **Arguments:**

    - `n_blocks`: N, the number of blocks (at least 2; the paper uses 50).
    - `boundary`: `jaxslip.Free()` (default: free ends at natural length),
      `jaxslip.FreeLiteral()` (Eq. 5 read literally, x_0 = x_1) or `jaxslip.Periodic()`.
    - `initial`: `jaxslip.Uniform()` (default), `jaxslip.RandomOffsets(delta)` or
      `jaxslip.Given(positions)`.
    """

    n_blocks: int = eqx.field(static=True, default=50)
    boundary: AbstractBoundary = Free()
    initial: AbstractInitialCondition = Uniform()

    def __check_init__(self):
        if isinstance(self.n_blocks, bool) or not isinstance(self.n_blocks, int):
            raise ValueError(f"n_blocks={self.n_blocks!r} must be an integer (e.g. 50)")
        if self.n_blocks < 2:
            raise ValueError(f"N={self.n_blocks} blocks is too few; a chain needs N >= 2")
        if not isinstance(self.boundary, AbstractBoundary):
            raise ValueError(
                f"boundary={self.boundary!r} is not a boundary; use jaxslip.Free(), "
                "jaxslip.FreeLiteral() or jaxslip.Periodic()"
            )
        if not isinstance(self.initial, AbstractInitialCondition):
            raise ValueError(
                f"initial={self.initial!r} is not an initial condition; use jaxslip.Uniform(), "
                "jaxslip.RandomOffsets(delta) or jaxslip.Given(positions)"
            )
