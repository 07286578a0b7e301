"""Exact solutions of small Carlson-Langer chains (benchmarks/carlson_langer/carlson_langer_analytics.md), shared
by the tests of the numba reference (test_carlson_langer_reference.py) and of jaxslip's model
(test_carlson_langer*.py): a chain at rest with given spring forces, the piecewise modal solution
of an event of the linearized 1991 law (exact for alpha = 0), and RK4's slip tolerance."""

import functools
import importlib.util
import math
import pathlib

import numpy as np
from scipy.optimize import brentq


def _laplacian(n):
    lap = np.zeros((n, n))
    for j in range(n):
        for k in (j - 1, j + 1):
            if 0 <= k < n:
                lap[j, k] -= 1.0
                lap[j, j] += 1.0
    return lap


def _stiffness(n, l):
    return l * l * _laplacian(n) + np.eye(n)


def state_with_forces(forces, l):
    """Displacements at rest (plate at 0) whose spring forces are `forces`: f = -K U."""
    return -np.linalg.solve(_stiffness(len(forces), l), np.asarray(forces, float))


def exact_event(u0, l, alpha, sigma):
    """nu -> 0 event of the 1991 law with the friction linearized, phi = (1 - sigma) - 2 alpha V
    (exact for alpha = 0), free ends: on each stretch between transitions the slipping blocks obey
    U'' - 2 alpha U' + K_SS U = c, solved in the eigenmodes of K_SS; transitions (velocity zero
    of a slipping block, a stuck neighbour's force reaching 1) by a scan of 400 points per fastest
    half period and brentq. Independent of the RK4 code. Returns (moment, transitions)."""
    n = len(u0)
    K = _stiffness(n, l)
    U = np.array(u0, float)
    V = np.zeros(n)
    f = -K @ U
    P = 1.0 - f.max()
    slip = np.zeros(n, bool)
    slip[np.argmax(f)] = True
    log = []
    while slip.any():
        S, T = np.where(slip)[0], np.where(~slip)[0]
        w2, Q = np.linalg.eigh(K[np.ix_(S, S)])
        assert np.all(w2 > alpha**2)
        om = np.sqrt(w2 - alpha**2)
        qs = Q.T @ (-K[np.ix_(S, T)] @ U[T] + P - (1.0 - sigma)) / w2
        C = Q.T @ U[S] - qs
        D = (Q.T @ V[S] - alpha * C) / om
        nbr = [j for j in T if np.any(np.abs(S - j) == 1)]

        def solution(tau, qs=qs, C=C, D=D, om=om, Q=Q):
            e, co, si = np.exp(alpha * tau), np.cos(om * tau), np.sin(om * tau)
            return (
                Q @ (qs + e * (C * co + D * si)),
                Q @ (e * ((alpha * C + om * D) * co + (alpha * D - om * C) * si)),
            )

        def g(tau, S=S, nbr=nbr):
            us, vs = solution(tau)
            Ut = U.copy()
            Ut[S] = us
            return np.concatenate([vs, 1.0 - 1e-12 - (P - K @ Ut)[nbr]])

        h = math.pi / om.max() / 400
        g_prev, tau = g(1e-9), h
        while True:
            g_now = g(tau)
            crossed = np.where((g_prev > 0) & (g_now <= 0))[0]
            if len(crossed):
                roots = [
                    brentq(lambda x, i=i: g(x)[i], max(tau - h, 1e-9), tau, xtol=1e-15, rtol=1e-15)
                    for i in crossed
                ]
                break
            g_prev, tau = g_now, tau + h
            assert tau < 100.0
        first = min(roots)
        U[S], V[S] = solution(first)
        for which, root in zip(crossed, roots):
            if root > first + 1e-10:  # transitions within 1e-10 of the first are simultaneous
                continue
            if which < len(S):
                V[S[which]] = 0.0
                slip[S[which]] = False
                log.append(("stop", int(S[which])))
            else:
                slip[nbr[which - len(S)]] = True
                log.append(("start", int(nbr[which - len(S)])))
    return float((U - u0).sum()), log


def rk4_slip_tolerance(omega, dt):
    """Relative error bound of a slip ending at a velocity zero after ~ half a period: RK4 damps a
    mode of frequency omega by |R(i z)| = 1 - z^6/144 per step, z = omega dt, so over pi/omega
    the amplitude is off by pi z^5 / 144; a factor 2 of margin, plus the root tolerance."""
    z = omega * dt
    return 2.0 * math.pi * z**5 / 144.0 + 1e-11


REFERENCE_FILE = (
    pathlib.Path(__file__).parents[1]
    / "benchmarks"
    / "carlson_langer"
    / "carlson_langer_reference.py"
)


@functools.cache
def reference():
    """The numba reference (benchmarks/carlson_langer/carlson_langer_reference.py), loaded once per session (its
    engine compiles on first use, ~20 s)."""
    spec = importlib.util.spec_from_file_location("carlson_langer_reference", REFERENCE_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
