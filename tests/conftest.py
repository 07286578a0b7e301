"""Test configuration: float64 and strict dtype promotion, once for the whole suite; two CPU
devices whatever the machine's core count (the device split and the padding of batches are
then tested everywhere, and tests that count devices or chains per device do not depend on the
machine), unless JAXSLIP_CPU_DEVICES says otherwise."""

import os

os.environ.setdefault("JAXSLIP_CPU_DEVICES", "2")  # before jaxslip starts JAX's backends

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import jaxslip  # noqa: E402, F401  (configures float64 and the CPU devices before JAX starts)

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "standard")


@pytest.fixture
def seed(request):
    """A seed for one test, printed on failure (set JAXSLIP_TEST_SEED to reproduce)."""
    value = int(os.environ.get("JAXSLIP_TEST_SEED", "1234"))
    request.node.user_properties.append(("seed", value))
    print(f"test seed = {value}")
    return value


@pytest.fixture
def rng(seed):
    return np.random.default_rng(seed)


def tree_allclose(a, b, *, rtol=None, atol=None):
    """Leaf-wise allclose with dtype-dependent default tolerances."""
    leaves_a, leaves_b = jax.tree.leaves(a), jax.tree.leaves(b)
    if len(leaves_a) != len(leaves_b):
        return False
    for x, y in zip(leaves_a, leaves_b):
        x, y = np.asarray(x), np.asarray(y)
        if x.shape != y.shape:
            return False
        eps = np.finfo(x.dtype).eps if np.issubdtype(x.dtype, np.floating) else 0.0
        r = 1e3 * eps if rtol is None else rtol
        t = 1e3 * eps if atol is None else atol
        if not np.allclose(x, y, rtol=r, atol=t):
            return False
    return True


def unregister_duration_listener(listener) -> None:
    """`jax.monitoring.unregister_event_duration_listener`, public from jax 0.8 on; before, the
    same function under a private name (the suite also runs with the lowest jax allowed)."""
    unregister = getattr(jax.monitoring, "unregister_event_duration_listener", None)
    if unregister is None:
        from jax._src import monitoring

        unregister = monitoring._unregister_event_duration_listener_by_callback
    unregister(listener)
