r"""One ensemble per fixed setting, and one statistic per ensemble.

Targets measured at different settings (two damping levels, say) are different simulations that
share the fitted parameters: each setting has its own `Ensemble`, burnt in at those settings.
`prepare_ensembles` draws every one from the same seed, so all settings run on the *same*
potentials (the lab measured both on one surface): common random numbers across the settings as
well as within each, so what differs between two curves' models is the settings, not the draw.
Targets with equal settings share one ensemble, and the fit runs each ensemble once per step for
all its targets (`StackedStatistic`: their statistics side by side; `FitEnsembles`: the distinct
ensembles of a fit, each warm-started from its last run).
"""

from __future__ import annotations

import itertools

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._events import EventOptions
from .._gradients import AbstractStatistic, Ensemble, parameter_sets
from .._integration import Integrator
from .._model import Chain, Params, Potential
from ._comparison import FreeOffset
from ._curve_statistic import EventGroups
from ._targets import AbstractTarget, CurveTarget, describe_settings, settings_of


class StackedStatistic(AbstractStatistic):
    """Several statistics of the same events, their values flattened and concatenated."""

    parts: tuple[AbstractStatistic, ...]
    sizes: tuple[int, ...] = eqx.field(static=True)  # summaries per part
    widths: tuple[int, ...] = eqx.field(static=True)  # values per part

    def summaries(self, mu, weights, cycles):
        return jnp.concatenate(
            [jnp.atleast_1d(p.summaries(mu, weights, cycles)) for p in self.parts]
        )

    def finalize(self, totals):
        out, start = [], 0
        for part, size in zip(self.parts, self.sizes):
            out.append(jnp.atleast_1d(part.finalize(totals[start : start + size])).reshape(-1))
            start += size
        return jnp.concatenate(out)

    def split(self, values: np.ndarray) -> list[np.ndarray]:
        """Per part, the rows of a leading axis of length sum(widths)."""
        bounds = np.cumsum((0,) + self.widths)
        return [values[a:b] for a, b in itertools.pairwise(bounds)]

    @property
    def label(self):
        return " + ".join(p.label for p in self.parts)


def stack(parts) -> StackedStatistic:
    parts = tuple(parts)
    mu, weights = jnp.zeros(1), jnp.ones(1)
    totals = [jnp.atleast_1d(p.summaries(mu, weights, 1.0)) for p in parts]
    sizes = tuple(int(t.size) for t in totals)
    widths = tuple(int(jnp.atleast_1d(p.finalize(t)).size) for p, t in zip(parts, totals))
    return StackedStatistic(parts=parts, sizes=sizes, widths=widths)


def prepare_ensembles(
    targets,
    params: Params | None = None,
    chain: Chain | None = None,
    *,
    realizations: int = 8,
    burn_cycles: float = 20.0,
    relax_cycles: float = 1.0,
    cycles: float = 3.0,
    seed: int = 0,
    potential: Potential | None = None,
    integrator: Integrator | None = None,
    events: EventOptions | None = None,
    horizon_cycles: float = 1000.0,
    progress: bool = False,
) -> tuple[Ensemble, ...]:
    """One `Ensemble` per target, burnt in at the target's settings on top of `params`; targets
    with equal settings share one, and all are drawn from `seed` (the same potentials).

    **Arguments:** `targets` (one or a list); `params`: the base parameters (the fit's start);
    the rest as for `jaxslip.Ensemble.prepare`.

    **Returns:** a tuple of ensembles in the order of `targets`.

    **Example:**

    ```python
    import jaxslip
    low = jaxslip.CurveTarget(mu=[-4.0, -3.0], log_density=[-1.0, -1.5], settings={"gamma": 3.0})
    high = jaxslip.CurveTarget(mu=[-4.0, -3.0], log_density=[-1.2, -1.9], settings={"gamma": 5.0})
    ensembles = jaxslip.prepare_ensembles([low, high], chain=jaxslip.Chain(n_blocks=16),
                                          realizations=4, burn_cycles=2, cycles=1)
    ```
    """
    targets = as_targets(targets)
    params = Params.standard() if params is None else params
    made: dict = {}
    out = []
    for target in targets:
        settings = settings_of(target)
        if settings not in made:
            values = params.as_dict()
            values.update(dict(settings))
            made[settings] = Ensemble.prepare(
                Params(**values),
                chain,
                realizations=realizations,
                burn_cycles=burn_cycles,
                relax_cycles=relax_cycles,
                cycles=cycles,
                seed=seed,
                potential=potential,
                integrator=integrator,
                events=events,
                horizon_cycles=horizon_cycles,
                progress=progress,
            )
        out.append(made[settings])
    return tuple(out)


def as_targets(targets) -> tuple[AbstractTarget, ...]:
    targets = (targets,) if isinstance(targets, AbstractTarget) else tuple(targets)
    if not targets:
        raise ValueError("give at least one target")
    for t in targets:
        if not isinstance(t, AbstractTarget):
            raise TypeError(f"a target must be jaxslip.BTarget or jaxslip.CurveTarget, got {t!r}")
    return targets


def match_ensembles(targets, ensembles, names) -> tuple[Ensemble, ...]:
    """One ensemble per target (a single ensemble serves every target), each prepared at its
    target's settings; settings must not name a fitted parameter."""
    if isinstance(ensembles, Ensemble):
        ensembles = (ensembles,) * len(targets)
    ensembles = tuple(ensembles)
    if len(ensembles) != len(targets):
        raise ValueError(
            f"give one ensemble, or one per target: {len(targets)} targets, "
            f"{len(ensembles)} ensembles"
        )
    for i, (target, ensemble) in enumerate(zip(targets, ensembles)):
        if not isinstance(ensemble, Ensemble):
            raise TypeError(f"ensemble {i + 1} must be a jaxslip.Ensemble, got {ensemble!r}")
        for name, value in settings_of(target):
            if name in names:
                raise ValueError(
                    f"target {i + 1} ({target.label}) sets {name}={value:g}, which "
                    "the fit also fits; a target's settings must be parameters the "
                    "fit holds fixed"
                )
            base = float(np.asarray(getattr(ensemble.params, name)))
            if not np.isclose(base, value, rtol=1e-9, atol=0):
                raise ValueError(
                    f"target {i + 1} is at {describe_settings(((name, value),))} but its "
                    f"ensemble was prepared at {name}={base:g}; prepare one ensemble per setting "
                    "with jaxslip.prepare_ensembles(targets, ...)"
                )
    first = ensembles[0]
    for ensemble in ensembles[1:]:
        if ensemble.realizations != first.realizations:
            raise ValueError("every ensemble of a fit must hold the same number of realizations")
    return ensembles


class FitEnsembles:
    """The distinct ensembles of a fit, each with the targets it serves (`members[g]`: the indices
    of ensemble g's targets), each warm-started from the end of its last run."""

    def __init__(self, targets, ensembles):
        self.targets = targets
        self.ensembles, self.members = [], []
        for i, ensemble in enumerate(ensembles):
            for g, known in enumerate(self.ensembles):
                if known is ensemble:
                    self.members[g].append(i)
                    break
            else:
                self.ensembles.append(ensemble)
                self.members.append([i])

    def statistic(self, g: int, offset) -> StackedStatistic:
        """Ensemble g's targets' statistics side by side (free offsets at `offset`)."""
        parts = []
        for i in self.members[g]:
            target = self.targets[i]
            if isinstance(target, CurveTarget):
                c = target.magnitude_offset
                parts.append(target.statistic_at(offset if isinstance(c, FreeOffset) else c))
            else:
                parts.append(target.statistic)
        return stack(parts)

    def warm_start(self, g: int, snapshot) -> None:
        """Ensemble g starts its next run from `snapshot`."""
        self.ensembles[g] = self.ensembles[g].with_snapshot(snapshot)

    def run(self, names, theta, cycles: float | None = None) -> list[EventGroups]:
        """One run per ensemble at theta (warm-starting each from its end; `cycles` collected,
        default the ensemble's); the events of each target."""
        groups_of: dict[int, EventGroups] = {}  # target index -> its events
        for g, ensemble in enumerate(self.ensembles):
            sized = ensemble if cycles is None else ensemble.with_lengths(cycles=cycles)
            run = sized.run(parameter_sets(ensemble, names, np.asarray(theta)[None]))
            self.warm_start(g, run.snapshot_of(0))
            events = EventGroups.of_run(run, ensemble)
            for i in self.members[g]:
                groups_of[i] = events
        return [groups_of[i] for i in range(len(self.targets))]

    def per_target(self) -> tuple[Ensemble, ...]:
        """The ensembles as they stand now, one per target."""
        return tuple(self.ensembles[self.group_of(i)] for i in range(len(self.targets)))

    def group_of(self, i: int) -> int:
        return next(g for g, members in enumerate(self.members) if i in members)
