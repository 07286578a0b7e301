"""The two readings of a Carlson-Langer run's events, compared on one set (docs/models.md, "The
Carlson-Langer reading of events (item 3)").

    python -m benchmarks.carlson_langer.carlson_langer_readings [--realizations 8] [--burn 5] [--cycles 5]

One 1989-law set (l = 10, alpha = 2.5, nu = 0.01, N = 100, dt = 0.02, seed 1), run twice:

1. with `EventOptions(reading="carlson-langer")`: the run's events are the Carlson-Langer reading
   (a block that starts beside a slipping one joins its event), and the same run keeps the
   lattice reading of the same trajectory (`Run.diagnostics["lattice_*"]`), so the two readings
   are compared on the same slip, event for event;
2. with the default lattice reading (the lattice path, compiled apart: its trajectory is the same
   until rounding differences grow, so its events are an independent sample of the same
   statistics).

For each reading: the number of events, those of negative moment (backward slip), and the
maximum-likelihood b of an exponential truncated to the window mu_1 + 4.5 .. mu_1 + 9.5 (mu_1 the
most populated bin of 0.25 of the lattice reading: the rule of `carlson_langer_measurements.py`
for the 1989 law), with its error from 200 bootstrap resamples of the realizations (independent
chains) and the analytic one; least squares beside it. For the pair of readings of one trajectory:
how many events are the same (start, duration, blocks, points, moment to 1e-9), and the difference
of their b with a paired bootstrap (the same resampled realizations in both readings).
"""

from __future__ import annotations

import argparse
import math
import time
import warnings

import numpy as np

import jaxslip
from jaxslip._simulation._carlson_langer_readings import lattice_reading

BIN = 0.25
OFFSETS = (4.5, 9.5)


def _mode(mu):
    mu = mu[np.isfinite(mu)]
    edges = np.arange(math.floor(mu.min() / BIN), math.ceil(mu.max() / BIN) + 2) * BIN
    counts, edges = np.histogram(mu, bins=edges)
    k = int(np.argmax(counts))
    return 0.5 * (edges[k] + edges[k + 1])


def _fits(mu, member, window):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ml = jaxslip.fit_b_maximum_likelihood(mu, window=window, groups=member, n_bootstrap=200)
        ls = jaxslip.fit_b_least_squares(
            mu, window=window, bin_width=BIN, groups=member, n_bootstrap=200
        )
    return ml, ls


def _paired_difference(a, b, window, n_groups, n_resamples=200, seed=0):
    """b(Carlson-Langer) - b(lattice) and its standard deviation over resamples of the
    realizations, the same resample for both readings. `a`, `b`: (mu, member)."""

    def b_of(mu):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return float(jaxslip.fit_b_maximum_likelihood(mu, window=window, n_bootstrap=0).b)

    def pick(reading, groups):
        mu, member = reading
        return np.concatenate([mu[member == g] for g in groups])

    rng = np.random.default_rng(seed)
    full = b_of(a[0]) - b_of(b[0])
    diffs = []
    for _ in range(n_resamples):
        groups = rng.integers(0, n_groups, n_groups)
        diffs.append(b_of(pick(a, groups)) - b_of(pick(b, groups)))
    return full, float(np.std(diffs, ddof=1))


def _keys(events, member, start):
    return {
        (int(m), int(s), int(d), int(f), int(l), int(p)): float(x)
        for m, s, d, f, l, p, x in zip(
            member,
            start,
            events.duration,
            events.first_block,
            events.last_block,
            events.n_points,
            events.moment,
        )
    }


def _same_events(a, b):
    """Events of `a` also in `b` (cells, and moment to 1e-9). a, b: (events, member, plate)."""
    ka, kb = (_keys(e, m, np.rint(p / 2e-4).astype(np.int64)) for e, m, p in (a, b))
    return sum(1 for k, x in ka.items() if k in kb and abs(kb[k] / x - 1) < 1e-9)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realizations", type=int, default=8)
    parser.add_argument("--burn", type=float, default=5.0, help="burn-in plate travel")
    parser.add_argument("--cycles", type=float, default=5.0, help="collected plate travel")
    args = parser.parse_args(argv)
    params = jaxslip.CarlsonLangerParams(l=10.0, alpha=2.5, nu=0.01, law=jaxslip.Law1989())
    chain = jaxslip.Chain(n_blocks=100, initial=jaxslip.RandomOffsets(0.002))
    runs = {}
    for reading in ("carlson-langer", "lattice"):
        start = time.perf_counter()
        runs[reading] = jaxslip.simulate(
            params,
            chain,
            cycles=args.cycles,
            burn_cycles=args.burn,
            realizations=args.realizations,
            seed=1,
            integrator=jaxslip.Integrator(dt=0.02),
            events=jaxslip.EventOptions(reading=reading),
        )
        print(
            f"run with reading={reading}: {time.perf_counter() - start:.1f} s wall "
            "(compilation included)",
            flush=True,
        )
    run = runs["carlson-langer"]
    d = run.diagnostics
    lattice, lattice_member = lattice_reading(d)
    readings = {
        "Carlson-Langer reading": (run.events, run.member),
        "lattice reading, same trajectory": (lattice, lattice_member),
        "lattice reading, lattice-path run": (runs["lattice"].events, runs["lattice"].member),
    }
    mu_1 = _mode(lattice.mu)
    window = (mu_1 + OFFSETS[0], mu_1 + OFFSETS[1])
    rows, plate = int(np.sum(d["rows"])), float(np.mean(d["plate_travel"]))
    print(
        f"\n1989 law, l = 10, alpha = 2.5, nu = 0.01, N = 100, dt = 0.02, seed 1: "
        f"{args.realizations} realizations of {args.burn:g} + {plate:.3f} (mean) plate units; "
        f"{rows} rows, {int(np.sum(d['onsets']))} onsets and {int(np.sum(d['stops']))} stops "
        f"({(np.sum(d['onsets']) + np.sum(d['stops'])) / rows:.2f} transitions per row)"
    )
    print(
        f"window mu_1 + 4.5 .. mu_1 + 9.5 = [{window[0]:.2f}, {window[1]:.2f}) "
        f"(mu_1 = {mu_1:.3f}, of the lattice reading of the same trajectory)\n"
    )
    print(
        "| reading | events | moment < 0 | in window | b ML +- bootstrap (analytic) | "
        "b LS +- bootstrap |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for name, (events, member) in readings.items():
        ml, ls = _fits(events.mu, member, window)
        print(
            f"| {name} | {len(events)} | {int(np.sum(events.moment < 0))} | {ml.n_used} | "
            f"{ml.b:.3f} +- {ml.stderr_bootstrap:.3f} ({ml.stderr_analytic:.3f}) | "
            f"{ls.b:.3f} +- {ls.stderr_bootstrap:.3f} |"
        )
    budget = [
        abs(e.moment.sum() / d["block_travel"].sum() - 1) for e, _ in list(readings.values())[:2]
    ]
    same = _same_events(
        (run.events, run.member, d["event_plate"]),
        (lattice, lattice_member, d["lattice_event_plate"]),
    )
    diff, spread = _paired_difference(
        (run.events.mu, run.member), (lattice.mu, lattice_member), window, args.realizations
    )
    other = runs["lattice"]
    identical = np.array_equal(other.member, lattice_member) and all(
        np.array_equal(getattr(other.events, f), getattr(lattice, f))
        for f in ("moment", "step_start", "duration", "first_block", "last_block", "n_points")
    )
    print(
        f"\nsame trajectory: {same} of {len(run.events)} Carlson-Langer events are lattice "
        f"events too (cells and moment to 1e-9); the other {len(run.events) - same} "
        f"Carlson-Langer events and {len(lattice) - same} lattice events are the same slip "
        f"read differently; b(CL) - b(lattice) = {diff:+.4f} +- {spread:.4f} (paired "
        f"bootstrap over realizations); moment budget |sum M / sum travel - 1| = "
        f"{budget[0]:.1e} (CL), {budget[1]:.1e} (lattice)"
    )
    print(
        f"the lattice-path run's events equal the lattice reading of the Carlson-Langer run, "
        f"bit for bit: {identical}"
    )


if __name__ == "__main__":
    main()
