r"""Ensemble statistics as functions that `jax.grad` understands: custom JVP rules that run the
chosen gradient estimator.

`differentiable_statistic(statistic, ensemble, estimator, names)` returns `f(theta, seed=0)`:

- called plainly, it runs the ensemble once at theta and returns the statistic (pooled over the
  realizations);
- under `jax.grad`, `jax.value_and_grad`, `jax.jacfwd` or `jax.jvp`, its `jax.custom_jvp` rule calls
  `estimator.estimate(...)` once and returns the estimate's value with the tangent
  `gradient @ dtheta`. The rule is linear in the tangent, so reverse mode follows by transposition
  and a loss built on top (`(f(theta) - target)**2`, a sum over a curve) is differentiated by JAX as
  usual. A fitting loop is then a plain optax loop.

The simulations run on the host (event detection is NumPy), so `f` must be called outside
`jax.jit`. `seed` is not differentiated: pass a new one per optimizer step for fresh directions.
`on_estimate(estimate)` is called with every `GradientEstimate` (its errors and diagnostics).

The default estimator is the one that passed the validation (docs/gradients.md): `Smoothed()`.
`CentralDifferences()` gives the same record over five seeds at 2 P + 1 parameter sets instead
of 41 (docs/gradients.md, "Over five seeds").
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.core
import jax.numpy as jnp
import numpy as np

from ._ensemble import Ensemble
from ._ensemble_statistics import AbstractStatistic
from ._estimators._base import (
    AbstractGradientEstimator,
    GradientEstimate,
    check_names,
    estimate_value,
)
from ._estimators._smoothed import Smoothed


def default_estimator() -> AbstractGradientEstimator:
    """The library's default gradient estimator: `Smoothed()`, the one that passes the
    validation (docs/gradients.md; `CentralDifferences()` passes it over five seeds as often, at
    2 P + 1 parameter sets instead of 41, but missed one derivative of six on the first seed)."""
    return Smoothed()


def _concrete(theta, names) -> np.ndarray:
    leaves = [theta[n] for n in names] if isinstance(theta, dict) else [theta]
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        raise ValueError(
            "an ensemble statistic runs simulations on the host and cannot be traced by jax.jit "
            "or vmap; call it (and jax.grad of it) outside jit"
        )
    if isinstance(theta, dict):
        return np.array([float(np.asarray(theta[n])) for n in names])
    return np.asarray(theta, float).reshape(len(names))


def _eagerly(fn, *args, **kwargs):
    """Run `fn` outside the caller's JAX trace. A custom JVP rule is called inside the trace of
    `jax.grad` / `jax.jacfwd`, where even `jnp` calls on concrete arrays are staged out; JAX's trace
    state is per thread, so a worker thread runs the simulations eagerly."""
    with ThreadPoolExecutor(max_workers=1) as worker:
        return worker.submit(fn, *args, **kwargs).result()


def _tangent_vector(tangent, names):
    if isinstance(tangent, dict):
        return jnp.stack([jnp.asarray(tangent[n], float) for n in names])
    return jnp.asarray(tangent, float).reshape(len(names))


def differentiable_statistic(
    statistic: AbstractStatistic,
    ensemble: Ensemble,
    estimator: AbstractGradientEstimator | None = None,
    names=("s1", "s2", "k", "gamma"),
    *,
    on_estimate: Callable[[GradientEstimate], None] | None = None,
    progress: bool = False,
):
    r"""`theta -> statistic of the ensemble at theta`, differentiable by `jax.grad` through the
    estimator (module docstring).

    **Arguments:**

    - `statistic`: e.g. `jaxslip.MaximumLikelihoodB()`.
    - `ensemble`: a `jaxslip.Ensemble` (the realizations and the snapshot every run starts from).
    - `estimator`: default `jaxslip.Smoothed()`; `jaxslip.CentralDifferences()` costs 2 P + 1
      parameter sets (docs/gradients.md: which is valid where).
    - `names`: the parameters theta holds.
    - `on_estimate`: called with each `GradientEstimate` (errors, diagnostics, final snapshot).
    - `progress`: progress bars of the runs.

    **Returns:** `f(theta, seed=0)` with theta a dict `{name: value}` (or a 1-D array in `names`
    order); the result has the statistic's shape (a scalar for b).

    **Example:**

    ```python
    import jax, jaxslip
    ensemble = jaxslip.Ensemble.prepare(chain=jaxslip.Chain(n_blocks=16), realizations=4,
                                        burn_cycles=2, relax_cycles=0.5, cycles=1)
    b = jaxslip.differentiable_statistic(jaxslip.MaximumLikelihoodB(), ensemble,
                                         names=("k", "gamma"))
    value, grad = jax.value_and_grad(b)({"k": 250.0, "gamma": 3.0})
    ```
    """
    estimator = default_estimator() if estimator is None else estimator
    if not isinstance(estimator, AbstractGradientEstimator):
        raise TypeError(
            f"estimator must be a jaxslip gradient estimator (Smoothed(), CentralDifferences(), "
            f"FiniteDifferences(), PathwiseForward(), ...), got {estimator!r}"
        )
    if not isinstance(statistic, AbstractStatistic):
        raise TypeError(
            f"statistic must be a jaxslip statistic (MaximumLikelihoodB(), ...), got {statistic!r}"
        )
    names = check_names(names)

    @functools.partial(jax.custom_jvp, nondiff_argnums=(1,))
    def f(theta, seed=0):
        value, _, _ = _eagerly(
            estimate_value, statistic, ensemble, names, _concrete(theta, names), seed=seed
        )
        return jnp.asarray(value, float)

    @f.defjvp
    def f_jvp(seed, primals, tangents):
        (theta,), (tangent,) = primals, tangents
        estimate = _eagerly(
            estimator.estimate,
            statistic,
            ensemble,
            names,
            _concrete(theta, names),
            seed=seed,
            progress=progress,
        )
        if on_estimate is not None:
            on_estimate(estimate)
        gradient = jnp.asarray(estimate.gradient, float)
        return jnp.asarray(estimate.value, float), gradient @ _tangent_vector(tangent, names)

    def statistic_at(theta, seed: int = 0):
        return f(theta, int(seed))

    statistic_at.__doc__ = f"{statistic.label} of the ensemble at theta ({', '.join(names)})"
    return statistic_at
