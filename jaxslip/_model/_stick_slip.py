r"""What a stick-slip chain must provide to be stepped by `jaxslip/_integration/_stick_slip/`:
the spring force that loads every block, the acceleration and friction power of slipping blocks,
how fast a stuck block's force grows, and the friction law that says when a block sticks and
starts (`_carlson_langer/_laws.py`).

A block is stuck (`mode == 0`, exactly at rest) or slips forward or backward (`mode = +1, -1`).
The plate `P` enters the force linearly with unit weight (`f = g(U) + P`): the limit nu -> 0
moves the plate between events by exactly the gap of the most loaded block.
"""

from __future__ import annotations

import abc

import equinox as eqx
from jaxtyping import Array


class AbstractStickSlipField(eqx.Module):
    """The piecewise-smooth equations of motion of ONE chain (see the module docstring).

    **Fields:** `periodic` (block N neighbours block 1; the event lattice needs it), `law` (an
    `AbstractFrictionLaw`: `gap`, `gap_sign`, `start_direction`, `mode_at_rest`, `ftol`).
    """

    periodic: eqx.AbstractVar[bool]
    law: eqx.AbstractVar[object]

    @abc.abstractmethod
    def force(self, u, plate, params) -> Array:
        """The force `f_j` of the springs and the plate on every block (before friction)."""

    @abc.abstractmethod
    def friction(self, v, mode, params) -> Array:
        """The slipping friction magnitude `phi` of every block (any value where stuck)."""

    @abc.abstractmethod
    def acceleration(self, u, v, plate, mode, params) -> tuple[Array, Array]:
        """`(U'', friction power)` of every block, both exactly zero where stuck."""

    @abc.abstractmethod
    def force_rate(self, v, params) -> Array:
        """`df_j/dt` of the stuck blocks, from the velocities (zero on stuck blocks)."""

    # The nearest-neighbour form, which the active-set stepping (`_integration/_stick_slip/
    # _active.py`) uses to step a few blocks of a long chain: the same quantities from the
    # differences to the left and right neighbours (`x_{j-1} - x_j`, `x_{j+1} - x_j`, zero
    # beyond a free end), computed by the caller.

    @abc.abstractmethod
    def coupled_force(self, left, right, u, plate, params) -> Array:
        """`force` from the neighbour differences of the displacements."""

    @abc.abstractmethod
    def acceleration_at(self, f, v, mode, params) -> tuple[Array, Array]:
        """`acceleration` given the force `f`."""

    @abc.abstractmethod
    def coupled_force_rate(self, left, right, params) -> Array:
        """`force_rate` from the neighbour differences of the velocities."""
