"""Work-precision of the Carlson-Langer chain (issue 17, item 7): the time step against the error
of the event moments and of b.

    python -m benchmarks.carlson_langer.carlson_langer_work_precision [--N 64] [--travel 1.2]
        [--measurements DIR/measurements.json] [--json FILE]

Moments: one chain (1991 law, l = 6, alpha = 3, sigma = 0.01, nu -> 0) from the same small random
displacements, no burn-in, `--travel` plate units (the first onset comes after about 0.7), at dt =
0.04, 0.02, 0.01, 0.005, against dt = 0.0025. The events of a deterministic chain are the same
sequence at every step until the chaos separates them, so the first events are compared one to one:
those whose block spans agree with the reference's, up to the first disagreement; the error is the
largest relative error of their moments (and the median beside it). Cost: the wall time of the run
(after a short warm-up run at the same dt, so no compilation is timed) and its RK4 trials. The
observed order is log2 of the ratio of successive errors.

b: from the measurement sets of `carlson_langer_measurements.py` at dt = 0.01, 0.02 and 0.04
(`--measurements`): b (least squares, mean over realizations with its 95% t interval) and its
change from dt = 0.01, with the sets' CPU seconds. b is a statistic of a chaotic run: its error is
its sampling error unless dt moves it by more.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

import jaxslip

STEPS = (0.04, 0.02, 0.01, 0.005)
REFERENCE_DT = 0.0025


def _run(n_blocks, travel, dt):
    params = jaxslip.CarlsonLangerParams(l=6.0, alpha=3.0, sigma=0.01, nu=0.0)
    chain = jaxslip.Chain(n_blocks=n_blocks, initial=jaxslip.RandomOffsets(0.002))
    start = time.perf_counter()
    run = jaxslip.simulate(
        params,
        chain,
        cycles=travel,
        burn_cycles=0.0,
        seed=1,
        integrator=jaxslip.Integrator(dt=dt),
        progress=False,
    )
    return run, time.perf_counter() - start


def _matched(events, reference):
    """Number of leading events whose block spans agree with the reference's."""
    n = min(len(events), len(reference))
    same = (events.first_block[:n] == reference.first_block[:n]) & (
        events.last_block[:n] == reference.last_block[:n]
    )
    return int(n if same.all() else np.argmin(same))


def moments(n_blocks, travel) -> list[dict]:
    _run(n_blocks, 0.05, REFERENCE_DT)  # compile (each dt compiles its own program)
    reference, _ = _run(n_blocks, travel, REFERENCE_DT)
    ref = reference.events
    rows = []
    for dt in STEPS:
        _run(n_blocks, 0.05, dt)  # compile
        run, wall = _run(n_blocks, travel, dt)
        k = _matched(run.events, ref)
        error = np.abs(run.events.moment[:k] / ref.moment[:k] - 1.0)
        rows.append(
            {
                "dt": dt,
                "wall": wall,
                "trials": int(np.sum(run.diagnostics["trials"])),
                "events": len(run.events),
                "matched": k,
                "max_error": float(error.max()) if k else math.nan,
                "median_error": float(np.median(error)) if k else math.nan,
            }
        )
    for a, b in zip(rows, rows[1:]):
        b["order"] = (
            math.log2(a["max_error"] / b["max_error"])
            if a["max_error"] > 0 and b["max_error"] > 0
            else math.nan
        )
    return rows, len(ref)


def b_rows(path: Path) -> list[dict]:
    sets = json.loads(path.read_text())
    names = {0.01: "cl91_l6_a3_dt0.01", 0.02: "cl91_l6_a3", 0.04: "cl91_l6_a3_dt0.04"}
    rows = []
    for dt, name in names.items():
        if name in sets:
            r = sets[name]
            rows.append(
                {
                    "dt": dt,
                    "name": name,
                    "b": r["b_ls_interval"][0],
                    "half": r["b_ls_interval"][1],
                    "b_pooled": r["b_ls"],
                    "cpu_seconds": r.get("cpu_seconds", math.nan),
                    "collect_travel": r.get("collect_travel", math.nan),
                }
            )
    if rows and rows[0]["dt"] == 0.01:
        base = rows[0]
        for r in rows:
            r["change"] = r["b"] - base["b"]
            r["change_half"] = math.hypot(r["half"], base["half"])
    return rows


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--N", type=int, default=64)
    parser.add_argument("--travel", type=float, default=1.2)
    parser.add_argument("--measurements", default=None)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    rows, n_ref = moments(args.N, args.travel)
    print(
        f"moments: N = {args.N}, {args.travel:g} plate units, reference dt = {REFERENCE_DT} "
        f"({n_ref} events)"
    )
    print("| dt | wall s | RK4 trials | events | matched | max rel. error | median | order |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['dt']:g} | {r['wall']:.2f} | {r['trials']} | {r['events']} | "
            f"{r['matched']} | {r['max_error']:.2e} | {r['median_error']:.2e} | "
            f"{r.get('order', math.nan):.2f} |"
        )
    out = {"moments": rows, "reference_events": n_ref}
    if args.measurements:
        out["b"] = b_rows(Path(args.measurements))
        print("b (least squares, mean over realizations +- 95% t interval):")
        for r in out["b"]:
            change = f"{r['change']:+.3f} +- {r['change_half']:.3f}" if "change" in r else "n/a"
            print(
                f"  dt = {r['dt']:g}: b = {r['b']:.3f} +- {r['half']:.3f} (pooled "
                f"{r['b_pooled']:.3f}), change from dt = 0.01 {change}, "
                f"{r['cpu_seconds']:.0f} CPU s for {r['collect_travel']:g} plate units"
            )
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
