"""`simulate`: one entry point from parameters to events, streaming chunk by chunk.

The run is resolved first into a `Plan` (plain arrays and static options: everything a results
file must hold to repeat the run, `_plan.py`), then executed by `execute_plan` (`_chunk_loop.py`):
one lane per device (`_integration/_lanes.py`) integrates its slice of the members chunk after
chunk with the compiled `advance`, ahead of a host loop that checks each chunk and detects its
events, so event detection overlaps integration and memory does not grow with the number of steps.
"""

from __future__ import annotations

import os

from .._events import EventOptions
from .._integration import Integrator
from .._model import CarlsonLangerParams, Chain, Params, Potential
from ._chunk_loop import execute_plan
from ._plan import make_plan
from ._run import Run


def simulate(
    params: Params | CarlsonLangerParams | None = None,
    chain: Chain | None = None,
    *,
    steps: int | None = None,
    cycles: float | None = None,
    burn_steps: int | None = None,
    burn_cycles: float | None = None,
    seed: int | None = 0,
    realizations: int | None = None,
    potential: Potential | None = None,
    integrator: Integrator | None = None,
    events: EventOptions | None = None,
    save_positions: bool = False,
    progress: bool = False,
    throw: bool = True,
    checkpoint: str | os.PathLike | None = None,
    checkpoint_every: float = 600.0,
) -> Run:
    """Integrate a chain (or a batch of chains) and detect its slip events, streaming.

    **Arguments:**

    - `params`: `jaxslip.Params` (default: the paper's standard set); batched fields run every
      parameter set, each with the same `realizations` potentials (common random numbers).
      The parameters' type selects the model: `jaxslip.CarlsonLangerParams` runs the
      Carlson-Langer chain (velocity-weakening friction, stuck blocks exactly at rest; its
      `cycles` are plate travel, its `steps` rows of the event lattice, its default burn-in 20
      plate units, its default chain 50 blocks from `RandomOffsets(0.002)`; see
      `jaxslip.CarlsonLangerParams` and `_simulation/_carlson_langer_plan.py`).
    - `chain`: `jaxslip.Chain` (N, boundary, initial configuration); default N=50, free, uniform.
    - `steps` or `cycles`: length of the collected part (a cycle is 1/v, 5000 steps at the
      default dt); `burn_steps` or `burn_cycles`: discarded before it (default 100 cycles).
    - `seed`: draws the potential(s) R_l ~ U(0, 1) and random initial offsets.
    - `realizations`: number of independent potentials (default 1, or the potential's rows).
    - `potential`: an explicit `jaxslip.Potential` instead of drawing one.
    - `integrator`: `jaxslip.Integrator` (solver, controller, dt, precision, ...).
    - `events`: `jaxslip.EventOptions` (threshold factor c, connectivity).
    - `save_positions`: keep x_i at every sample (one member only; memory grows with steps).
    - `progress`: show a progress bar. `throw`: raise `SimulationError` on failure (else the
      returned `Run` has a non-"ok" `status` and the events found before the failure).
    - `checkpoint`: a file for the state of a long run, saved every `checkpoint_every` seconds
      (0: after every chunk); the same call after a kill resumes from it and gives the same
      result. It is deleted when the run ends; one of another run is refused.

    **Returns:** a `jaxslip.Run`.

    **Example:**

    ```python
    import jaxslip
    run = jaxslip.simulate(steps=20_000, burn_steps=5_000, realizations=4, seed=1)
    print(len(run.events), run.summary())
    ```
    """
    plan = make_plan(
        params,
        chain,
        steps=steps,
        cycles=cycles,
        burn_steps=burn_steps,
        burn_cycles=burn_cycles,
        seed=seed,
        realizations=realizations,
        potential=potential,
        integrator=integrator,
        events=events,
    )
    return execute_plan(
        plan,
        save_positions=save_positions,
        progress=progress,
        throw=throw,
        checkpoint=checkpoint,
        checkpoint_every=checkpoint_every,
    )
