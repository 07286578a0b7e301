"""Brent's bounded minimization of many 1-D functions at once (the breakpoint polish of the
two-segment fits of all bootstrap resamples)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from jaxtyping import Float

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN_MEAN = 0.5 * (3.0 - math.sqrt(5.0))

# Brent's state, one entry per problem (SciPy's names): the bracket (a, b), the best point xf, the
# second and third best nfc and fulc, their function values fx, fnfc, ffulc, the step before last e
# and the last step rat. A step is a function of it (`_brent_step`), not the body of the loop: a
# type checker then infers its arrays once, not around the loop (pyright spent minutes on the
# loop's interdependent NumPy expressions, seconds on the function).
_State = tuple[np.ndarray, ...]


def _bounded_minimum(
    func: Callable[[np.ndarray], np.ndarray],
    lower: Float[np.ndarray, " problems"],
    upper: Float[np.ndarray, " problems"],
    xatol: float,
    max_evaluations: int = 500,
) -> tuple[np.ndarray, np.ndarray]:
    """Minima of `func` on `[lower_i, upper_i]`, one problem per element, in lockstep.

    The same steps as `scipy.optimize.minimize_scalar(method="bounded")` (Brent's method: golden
    sections and parabolic steps, convergence when the bracket is within `xatol` plus a relative
    `sqrt(eps)`), taken for all problems at once: `func` maps an array of points, one per problem,
    to their values. A problem that has converged keeps its state while the others go on, so each
    gives what SciPy gives it alone for the same function values.

    **Returns:** `(x, f(x))`, arrays with one entry per problem.
    """
    a = np.array(lower, float)
    b = np.array(upper, float)
    fulc = a + _GOLDEN_MEAN * (b - a)
    nfc, xf = fulc.copy(), fulc.copy()
    fx = np.asarray(func(xf), float).copy()
    state: _State = (
        a,
        b,
        xf,
        nfc,
        fulc,
        fx,
        fx.copy(),
        fx.copy(),
        np.zeros_like(a),
        np.zeros_like(a),
    )
    evaluations = 1
    active = _unconverged(state, xatol)
    while active.any():
        state = _brent_step(func, xatol, state, active)
        evaluations += 1
        if evaluations >= max_evaluations:
            break
        active = active & _unconverged(state, xatol)
    return state[2], state[5]


def _unconverged(state: _State, xatol: float) -> np.ndarray:
    a, b, xf = state[:3]
    tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
    return np.abs(xf - 0.5 * (a + b)) > (2.0 * tol1 - 0.5 * (b - a))


def _brent_step(
    func: Callable[[np.ndarray], np.ndarray], xatol: float, state: _State, active: np.ndarray
) -> _State:
    """One step of Brent's method for the `active` problems (the others keep their state)."""
    a, b, xf, nfc, fulc, fx, fnfc, ffulc, e, rat = state
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    with np.errstate(divide="ignore", invalid="ignore"):
        parabolic = np.abs(e) > tol1
        r = (xf - nfc) * (fx - ffulc)
        q = (xf - fulc) * (fx - fnfc)
        p = (xf - fulc) * q - (xf - nfc) * r
        q = 2.0 * (q - r)
        p = np.where(q > 0.0, -p, p)
        q = np.abs(q)
        accept = (
            parabolic & (np.abs(p) < np.abs(0.5 * q * e)) & (p > q * (a - xf)) & (p < q * (b - xf))
        )
        step = (p + 0.0) / q
        trial = xf + step
        near_edge = ((trial - a) < tol2) | ((b - trial) < tol2)
        toward = np.sign(xm - xf) + ((xm - xf) == 0)
        step = np.where(near_edge, tol1 * toward, step)
    golden_e = np.where(xf >= xm, a - xf, b - xf)
    new_e = np.where(accept, rat, golden_e)  # a parabolic step keeps the last step in e
    new_rat = np.where(accept, step, _GOLDEN_MEAN * golden_e)
    sign = np.sign(new_rat) + (new_rat == 0)
    x = xf + sign * np.maximum(np.abs(new_rat), tol1)
    fu = np.asarray(func(x), float)

    better = fu <= fx
    # Where the new point is better, it becomes xf and the bracket closes on the old xf.
    a_new = np.where(better, np.where(x >= xf, xf, a), np.where(x < xf, x, a))
    b_new = np.where(better, np.where(x >= xf, b, xf), np.where(x < xf, b, x))
    second = ~better & ((fu <= fnfc) | (nfc == xf))
    third = ~better & ~second & ((fu <= ffulc) | (fulc == xf) | (fulc == nfc))
    fulc_new = np.where(better | second, nfc, np.where(third, x, fulc))
    ffulc_new = np.where(better | second, fnfc, np.where(third, fu, ffulc))
    nfc_new = np.where(better, xf, np.where(second, x, nfc))
    fnfc_new = np.where(better, fx, np.where(second, fu, fnfc))
    xf_new = np.where(better, x, xf)
    fx_new = np.where(better, fu, fx)
    new = (a_new, b_new, xf_new, nfc_new, fulc_new, fx_new, fnfc_new, ffulc_new, new_e, new_rat)
    return tuple(np.where(active, n, old) for n, old in zip(new, state))
