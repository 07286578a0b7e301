r"""An exponential made of plain arithmetic, so that XLA:CPU vectorizes it with the force.

XLA:CPU lowers `jnp.exp` inside the fused kernel of one Runge-Kutta stage to code that runs at
3-8 ns per element here (the stage kernel's other ~40 operations together cost ~3 ns), and the
well force needs two exponentials per block and stage: measured in `benchmarks/HISTORY.md`
("Throughput"), `jnp.exp` was three quarters of the step time. `exp` below is the textbook
construction out of multiplies, adds, a floor and an integer shift, all of which XLA vectorizes
inside the same fusion:

$$e^x = 2^n e^r, \qquad n = \mathrm{round}(x / \ln 2), \qquad
  r = x - n \ln 2 \in [-\tfrac{\ln 2}{2}, \tfrac{\ln 2}{2}],$$

with `r` formed in two pieces (Cody-Waite: `ln 2 = hi + lo`, `n hi` exact), `e^r` by its Taylor
polynomial (degree 12 in float64, truncation below 1.7e-16 relative; degree 7 in float32, below
5.3e-9) evaluated by Estrin's scheme (depth 4 instead of Horner's 12: the stage kernel is
latency-bound at small batches), and `2^n` written directly into the exponent bits.

`2^n` is built without converting `n` to an integer: `n + (1.5 \cdot 2^{52} + 1023)` is exact
(an integer below `2^53`), and the low bits of its mantissa are `1023 + n`, so shifting its bit
pattern left by 52 leaves exactly the biased exponent `(1023 + n) << 52`, the same bits as
`(int(n) + 1023) << 52` (float32: `1.5 \cdot 2^{23} + 127`, shifted by 23). A float-to-int64
conversion has no vector instruction below AVX-512: XLA:CPU emitted it as one scalar conversion
per element and lane (8 per block and stage on AVX2), with saturation checks; the shift is one
vector instruction on SSE2 and AVX2 alike (issue 31). The clamp is written as two selects (an
argument outside the range is replaced by the bound), which XLA lowers to a compare and a
blend each; `jnp.clip`'s NaN-propagating maximum and minimum cost a third instruction each. Both
give the same values as before, bit for bit (NaN stays NaN).

Accuracy (tested in `tests/test_fastexp.py` against NumPy over the whole range the force uses):
a few units in the last place. Arguments below the smallest normal number's logarithm are
clamped (the result is then ~1e-308 rather than 0, resp. ~1e-38 in float32: harmless in a force
that multiplies it by a distance of order 1). The derivative is defined as `exp(x)` itself
(`jax.custom_jvp`), not the derivative of the polynomial, so gradients are as exact as values.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# (lowest argument, highest argument, ln2 hi, ln2 lo, exponent bias, mantissa bits, degree)
_FORMATS = {
    jnp.dtype(jnp.float64): (
        -708.0,
        709.0,
        6.93147180369123816490e-01,
        1.90821492927058770002e-10,
        1023,
        52,
        12,
    ),
    jnp.dtype(jnp.float32): (-87.0, 88.0, 0.693359375, -2.12194440e-4, 127, 23, 7),
}
_INT = {jnp.dtype(jnp.float64): jnp.int64, jnp.dtype(jnp.float32): jnp.int32}


def _estrin(r, coefficients):
    """sum_j c_j r^j by Estrin's scheme (pairs, then pairs of pairs, ...)."""
    terms = list(coefficients)
    power = r
    while len(terms) > 1:
        paired = [terms[i] + terms[i + 1] * power for i in range(0, len(terms) - 1, 2)]
        if len(terms) % 2:
            paired.append(terms[-1])
        terms, power = paired, power * power
    return terms[0]


@jax.custom_jvp
def exp(x: jax.Array) -> jax.Array:
    """`e^x` for a floating array (float32 or float64), elementwise; see the module docstring."""
    dtype = jnp.dtype(x.dtype)
    if dtype not in _FORMATS:
        return jnp.exp(x)
    lowest, highest, ln2_hi, ln2_lo, _, _, degree = _FORMATS[dtype]
    x = jnp.where(x < lowest, lowest, x)
    x = jnp.where(x > highest, highest, x)
    n = jnp.floor(x * (1 / math.log(2)) + 0.5)
    r = (x - n * ln2_hi) - n * ln2_lo
    poly = _estrin(r, [1 / math.factorial(j) for j in range(degree + 1)])
    return poly * _two_to_the(n)


def _two_to_the(n: jax.Array) -> jax.Array:
    """`2^n` for floats `n` holding integers of the normal range (float64: -1022..1023), with
    no float-to-integer conversion: `n + (1.5 2^p + bias)` is exact (p the mantissa bits), its
    low mantissa bits are `bias + n`, and shifting its bit pattern left by p leaves exactly the
    biased exponent `(bias + n) << p` (module docstring)."""
    dtype = jnp.dtype(n.dtype)
    _, _, _, _, bias, mantissa, _ = _FORMATS[dtype]
    integer = _INT[dtype]
    shifted = n + (1.5 * 2.0**mantissa + bias)
    bits = jax.lax.shift_left(
        jax.lax.bitcast_convert_type(shifted, integer), jnp.asarray(mantissa, integer)
    )
    return jax.lax.bitcast_convert_type(bits, dtype)


@exp.defjvp
def _exp_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    y = exp(x)
    return y, y * dx
