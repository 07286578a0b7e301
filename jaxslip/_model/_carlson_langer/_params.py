r"""Parameters of the Carlson-Langer chain (dimensionless; Carlson & Langer 1989, Carlson, Langer,
Shaw & Tang 1991)."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.core
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._laws import AbstractFrictionLaw, Law1991

NAMES = ("l", "alpha", "sigma", "nu")  # the array fields, in order (for the scans)
CARLSON_LANGER_NAMES = NAMES
_MEANING = {
    "l": "the ratio of the coupling to the plate spring (l^2 is the coupling)",
    "alpha": "the velocity-weakening rate of the friction",
    "sigma": "the drop from static to dynamic friction",
    "nu": "the plate speed",
}


def _leaf(value) -> Float[Array, "..."]:
    return jnp.asarray(value, dtype=float)


class CarlsonLangerParams(eqx.Module):
    r"""Parameters of the Carlson-Langer (Burridge-Knopoff) chain, one array leaf each.

    $$U_j'' = l^2 (U_{j+1} - 2 U_j + U_{j-1}) + (P - U_j) - \phi(2 \alpha U_j'), \qquad
      P' = \nu,$$

    with free ends `U_0 = U_1`, `U_{N+1} = U_N` (or a ring), `U_j` the displacement of block j
    from its equilibrium and `P` the plate. A block is stuck (exactly at rest) while its spring
    force `f_j = l^2 (U_{j+1} - 2 U_j + U_{j-1}) + (P - U_j)` stays in the law's static range.
    Passing these parameters to `jaxslip.simulate` selects this model.

    Each array field is a scalar or a 1-D array of one value per member of a batch (as for
    `jaxslip.Params`).

    **Arguments:**

    - `l`: the coupling; `l >= 0` (the literature: 6, 8, 12 for the 1991 law, 10 for 1989).
    - `alpha`: the velocity weakening, `alpha >= 0` (1991: 3 or 1; 1989: 1 to 4).
    - `sigma`: the friction drop of the 1991 law, `0 < sigma < 1` (0.01); unused by the 1989 law.
    - `nu`: the plate speed, `nu >= 0`; `nu = 0` is the limit nu -> 0: the plate is frozen during
      events and moved, between them, exactly until the next block reaches its threshold. The
      1989 law needs `nu > 0`.
    - `law`: `jaxslip.Law1991()` (default) or `jaxslip.Law1989()` (static).

    **Example:**

    ```python
    import jaxslip
    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=0.01, nu=0.0)
    run = jaxslip.simulate(params, jaxslip.Chain(n_blocks=100), cycles=5, burn_cycles=1)
    ```
    """

    l: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=6.0)
    alpha: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=3.0)
    sigma: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=0.01)
    nu: Float[Array, "*batch"] = eqx.field(converter=_leaf, default=0.0)
    law: AbstractFrictionLaw = eqx.field(static=True, default=Law1991())

    def __check_init__(self):
        if not isinstance(self.law, AbstractFrictionLaw):
            raise ValueError(
                f"law={self.law!r} is not a friction law; use jaxslip.Law1991() or "
                "jaxslip.Law1989()"
            )
        sizes = set()
        for name in NAMES:
            value = getattr(self, name)
            if value.ndim > 1:
                raise ValueError(
                    f"{name} has shape {value.shape}; pass a scalar or a 1-D array "
                    "with one value per batch member"
                )
            if value.ndim == 1:
                sizes.add(value.shape[0])
            if isinstance(value, jax.core.Tracer):
                continue
            arr = np.asarray(value)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"{name}={arr} ({_MEANING[name]}) must be finite")
            if name == "sigma" and np.any((arr <= 0) | (arr >= 1)):
                raise ValueError(
                    f"sigma={arr} ({_MEANING[name]}) must be inside (0, 1); the "
                    "literature uses sigma=0.01"
                )
            if name != "sigma" and np.any(arr < 0):
                raise ValueError(f"{name}={arr} ({_MEANING[name]}) must be non-negative")
        nu = self.nu
        if (
            self.law.needs_plate_speed
            and not isinstance(nu, jax.core.Tracer)
            and np.any(np.asarray(nu) <= 0)
        ):
            raise ValueError(
                f"the {self.law.name} law needs a moving plate, nu > 0 (a block "
                "starting at f = 1 has zero acceleration); the literature uses "
                "nu=0.01 or 0.001"
            )
        sizes.discard(1)
        if len(sizes) > 1:
            raise ValueError(
                f"batched parameters have different lengths {sorted(sizes)}; give "
                "every batched field the same length (or use "
                "jaxslip.CarlsonLangerParams.grid)"
            )

    @property
    def batch_size(self) -> int | None:
        """Length of the batch, or None when every field is a scalar."""
        sizes = [getattr(self, n).shape[0] for n in NAMES if getattr(self, n).ndim == 1]
        return max(sizes) if sizes else None

    def broadcast(self, size: int) -> CarlsonLangerParams:
        """The same parameters with every array field of shape (size,)."""
        return CarlsonLangerParams(
            **{n: jnp.broadcast_to(getattr(self, n), (size,)) for n in NAMES}, law=self.law
        )

    def member(self, index: int) -> CarlsonLangerParams:
        """Parameters of batch member `index` (scalars pass through)."""
        return CarlsonLangerParams(
            **{
                n: (getattr(self, n)[index] if getattr(self, n).ndim else getattr(self, n))
                for n in NAMES
            },
            law=self.law,
        )

    def as_dict(self) -> dict[str, float | list[float] | str]:
        """Plain Python values (the law by name), for results files."""
        out: dict = {}
        for n in NAMES:
            arr = np.asarray(getattr(self, n))
            out[n] = float(arr) if arr.ndim == 0 else arr.tolist()
        out["law"] = self.law.name
        return out

    @property
    def frozen_plate(self) -> bool:
        """Whether the run takes the limit nu -> 0 (every member at nu = 0; a batch may not
        mix nu = 0 with nu > 0)."""
        nu = np.asarray(self.nu)
        if np.any(nu == 0) and np.any(nu > 0):
            raise ValueError(
                f"nu={nu.tolist()} mixes the limit nu -> 0 with a moving plate; run them separately"
            )
        return bool(np.all(nu == 0))

    def highest_frequency(self) -> float:
        """`sqrt(4 l^2 + 1)`: the highest angular frequency of any set of slipping blocks (the
        chain's stiffness `l^2 L + 1` has eigenvalues below `4 l^2 + 1`), maximized over the
        batch."""
        return math.sqrt(4.0 * float(np.max(np.asarray(self.l))) ** 2 + 1.0)

    def default_dt(self) -> float:
        """0.02, or less where `omega dt` would exceed 0.35 for the single-block frequency
        `omega = sqrt(2 l^2 + 1)` (l > 12.3): the step of the literature's runs, accurate to
        about 1e-6 in a single-block slip at l = 6 (benchmarks/carlson_langer/carlson_langer_reference.py)."""
        omega = math.sqrt(2.0 * float(np.max(np.asarray(self.l))) ** 2 + 1.0)
        return min(0.02, 0.35 / omega)

    @classmethod
    def grid(
        cls, base: CarlsonLangerParams | None = None, **axes: ArrayLike
    ) -> tuple[CarlsonLangerParams, dict]:
        """Product grid over the named parameters (last axis fastest), flattened to one batch
        axis, as `jaxslip.Params.grid`. Returns `(params, coords)`."""
        base = cls() if base is None else base
        unknown = set(axes) - set(NAMES)
        if unknown:
            raise ValueError(f"unknown parameter(s) {sorted(unknown)}; choose from {NAMES}")
        values = [np.atleast_1d(np.asarray(axes[n], dtype=float)) for n in axes]
        mesh = np.meshgrid(*values, indexing="ij") if values else []
        coords = {n: m.ravel() for n, m in zip(axes, mesh)}
        fields = {n: getattr(base, n) for n in NAMES}
        fields.update({n: jnp.asarray(c) for n, c in coords.items()})
        return cls(**fields, law=base.law), coords
