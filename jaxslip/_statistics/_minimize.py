"""Brent's bounded minimization of many 1-D functions at once (the breakpoint polish of the
two-segment fits of all bootstrap resamples)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from jaxtyping import Float

_SQRT_EPS = math.sqrt(2.2e-16)
_GOLDEN_MEAN = 0.5 * (3.0 - math.sqrt(5.0))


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
    rat = np.zeros_like(a)
    e = np.zeros_like(a)
    fx = np.asarray(func(xf), float).copy()
    ffulc, fnfc = fx.copy(), fx.copy()
    xm = 0.5 * (a + b)
    tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
    tol2 = 2.0 * tol1
    evaluations = 1
    active = np.abs(xf - xm) > (tol2 - 0.5 * (b - a))
    while active.any():
        with np.errstate(divide="ignore", invalid="ignore"):
            parabolic = np.abs(e) > tol1
            r = (xf - nfc) * (fx - ffulc)
            q = (xf - fulc) * (fx - fnfc)
            p = (xf - fulc) * q - (xf - nfc) * r
            q = 2.0 * (q - r)
            p = np.where(q > 0.0, -p, p)
            q = np.abs(q)
            accept = (
                parabolic
                & (np.abs(p) < np.abs(0.5 * q * e))
                & (p > q * (a - xf))
                & (p < q * (b - xf))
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
        evaluations += 1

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

        def keep(new, old, active=active):
            return np.where(active, new, old)

        a, b = keep(a_new, a), keep(b_new, b)
        fulc, ffulc = keep(fulc_new, fulc), keep(ffulc_new, ffulc)
        nfc, fnfc = keep(nfc_new, nfc), keep(fnfc_new, fnfc)
        xf, fx = keep(xf_new, xf), keep(fx_new, fx)
        e, rat = keep(new_e, e), keep(new_rat, rat)
        xm = 0.5 * (a + b)
        tol1 = _SQRT_EPS * np.abs(xf) + xatol / 3.0
        tol2 = 2.0 * tol1
        if evaluations >= max_evaluations:
            break
        active = active & (np.abs(xf - xm) > (tol2 - 0.5 * (b - a)))
    return xf, fx
