"""Stepping of stick-slip chains (the Carlson-Langer chain, or any `AbstractStickSlipField`):
piecewise-smooth RK4 with every transition (a slipping block's velocity zero, a stuck block's
force reaching threshold) located inside the step, so the event moments keep fourth order; a
batch of chains advances by one trial each per iteration (`_iteration.py`), rows of the event
lattice come out as the shared slip summary (`_chunk.py`), and, for the Carlson-Langer reading of
events, the onsets and stops themselves (`_transitions.py`). A long chain with a frozen plate
is stepped on its active set (`_active.py`, `_active_chunk.py`): the same rows, at a cost per trial
of the few blocks that can move."""

from ._active_chunk import (
    FIRST_CAPACITY as FIRST_CAPACITY,
    MIN_BLOCKS as ACTIVE_MIN_BLOCKS,  # noqa: F401 (re-exported)
    advance_active as advance_active,
    advance_active_growing as advance_active_growing,
)
from ._chunk import (
    ITERATIONS_PER_ROW as ITERATIONS_PER_ROW,
    StickSlipChunk as StickSlipChunk,
    advance_stick_slip as advance_stick_slip,
)
from ._iteration import TOLERANCE as TOLERANCE
from ._state import (
    BURN as BURN,
    COLLECT as COLLECT,
    COUNT_NAMES as COUNT_NAMES,
    DONE as DONE,
    Bracket as Bracket,
    StickSlipCarry as StickSlipCarry,
    StickSlipState as StickSlipState,
    Targets as Targets,
)
from ._transitions import (
    LEFT_SLIPS as LEFT_SLIPS,
    ONSET as ONSET,
    RIGHT_SLIPS as RIGHT_SLIPS,
    STOP as STOP,
    Transitions as Transitions,
)
from ._trial import event_functions as event_functions, rk4_trial as rk4_trial
