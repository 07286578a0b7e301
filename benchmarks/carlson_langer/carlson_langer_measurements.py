"""The Carlson-Langer measurements of docs/models.md (issue 17, item 4): b of the literature's sets from
jaxslip's runs, with intervals over realizations, and how dt and N move it.

    python -m benchmarks.carlson_langer.carlson_langer_measurements --out DIR [--only NAME ...] [--scale S]
        [--burn-scale B] [--table]

Every set runs `jaxslip.simulate` with `realizations` independent initial states, writes its
results file `DIR/<name>[_x<S>].npz` (so a set that is already there at that scale is not run
again) and appends its statistics to `DIR/measurements.json`. `--scale` multiplies every
collected plate travel (0.1 for a quick look), `--burn-scale` every burn-in travel (default 1);
both are recorded with the statistics, with the CPU time of the run. The statistics
(`fit_set`):

- b by least squares on ln P(mu) (bins of 0.25, the paper's and the literature's method), over
  the window of the reference (benchmarks/carlson_langer/carlson_langer_reference.py): from mu_1 + lo to
  mu_1 + hi, mu_1 the single-block magnitude (the most populated bin of the pooled events), with
  (lo, hi) = (1.5, 6.5) for the 1991 law at alpha = 3, (4.5, 9) at alpha = 1 and (4.5, 9.5) for the
  1989 law; and the maximum-likelihood b of an exponential truncated to the window beside it.
- Intervals over realizations, two ways: (1) the pooled fit +- 1.96 bootstrap standard errors,
  the R realizations (independent chains) resampled whole; (2) per realization the same fits,
  mean +- t_{0.975, R-1} s / sqrt(R). (2) is biased low for least squares where a realization's
  window holds few events (its empty bins are left out of the fit), so (1) is the one quoted.
  A realization whose window holds too few events for a fit gives no value in (2) (the interval
  is over the others, and says how many); with fewer than 2 values there is no interval (nan),
  never a zero one.
- The crossover mu_0: the least populated bin (bins of 0.5 here: with 0.25 the few events
  between the branches leave single-count bins that the minimum lands on) between the window's
  end and the large-event peak (the most populated bin above it), and the rising branch's
  least-squares slope of ln P over [mu_0, mu_0 + 2.75) (the reference's range).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
from pathlib import Path

import numpy as np
from scipy import stats

import jaxslip

L1991 = jaxslip.Law1991()
L1989 = jaxslip.Law1989()

# name: (law, l, alpha, nu, N, realizations, burn plate travel, collected plate travel, dt, window)
SETS = {
    "cl91_l6_a3": (L1991, 6.0, 3.0, 0.0, 256, 4, 20.0, 100.0, 0.02, (1.5, 6.5)),
    "cl91_l8_a3": (L1991, 8.0, 3.0, 0.0, 256, 4, 20.0, 100.0, 0.02, (1.5, 6.5)),
    "cl91_l12_a3": (L1991, 12.0, 3.0, 0.0, 256, 4, 20.0, 60.0, 0.02, (1.5, 6.5)),
    "cl91_l6_a1": (L1991, 6.0, 1.0, 0.0, 256, 4, 20.0, 40.0, 0.02, (4.5, 9.0)),
    "cl89_a2.5_nu0.01_N100": (L1989, 10.0, 2.5, 0.01, 100, 4, 10.0, 100.0, 0.02, (4.5, 9.5)),
    "cl89_a2.5_nu0.001_N100": (L1989, 10.0, 2.5, 0.001, 100, 4, 2.0, 10.0, 0.02, (4.5, 9.5)),
    "cl89_a2.5_nu0.001_N400": (L1989, 10.0, 2.5, 0.001, 400, 4, 2.0, 3.0, 0.02, (4.5, 9.5)),
    "cl89_a1_nu0.001_N100": (L1989, 10.0, 1.0, 0.001, 100, 4, 2.0, 10.0, 0.02, (4.5, 9.5)),
    "cl89_a4_nu0.01_N100": (L1989, 10.0, 4.0, 0.01, 100, 4, 10.0, 60.0, 0.02, (4.5, 9.5)),
    # how dt and N move b (1991 law, l = 6, alpha = 3)
    "cl91_l6_a3_dt0.01": (L1991, 6.0, 3.0, 0.0, 256, 4, 20.0, 50.0, 0.01, (1.5, 6.5)),
    "cl91_l6_a3_dt0.04": (L1991, 6.0, 3.0, 0.0, 256, 4, 20.0, 50.0, 0.04, (1.5, 6.5)),
    "cl91_l6_a3_N64": (L1991, 6.0, 3.0, 0.0, 64, 4, 20.0, 300.0, 0.02, (1.5, 6.5)),
    "cl91_l6_a3_N1000": (L1991, 6.0, 3.0, 0.0, 1000, 4, 20.0, 12.0, 0.02, (1.5, 6.5)),
}


def mode_magnitude(mu, bin_width=0.25):
    edges = np.arange(math.floor(mu.min() / bin_width), math.ceil(mu.max() / bin_width) + 2)
    counts, edges = np.histogram(mu, bins=edges * bin_width)
    k = int(np.argmax(counts))
    return 0.5 * (edges[k] + edges[k + 1])


def _interval(values):
    """(mean, half width of the 95% t interval, number of values) of the finite values."""
    values = np.asarray([v for v in values if np.isfinite(v)])
    if values.size < 2:
        return math.nan, math.nan, int(values.size)
    half = stats.t.ppf(0.975, values.size - 1) * values.std(ddof=1) / math.sqrt(values.size)
    return float(values.mean()), float(half), int(values.size)


def _fits(mu, window, bin_width=0.25):
    """(b least squares, b maximum likelihood, events in the window); nan where a fit fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ls = float(
                jaxslip.fit_b_least_squares(mu, window=window, bin_width=bin_width, n_bootstrap=0).b
            )
        except ValueError:
            ls = math.nan
        try:
            ml = jaxslip.fit_b_maximum_likelihood(mu, window=window, n_bootstrap=0)
            b_ml, n_used = float(ml.b), int(ml.n_used)
        except ValueError:
            b_ml, n_used = math.nan, int(np.sum((mu >= window[0]) & (mu < window[1])))
    return ls, b_ml, n_used


CROSSOVER_BIN = 0.5  # 0.25 is too sparse between the branches at these run lengths


def crossover(mu, window_end, bin_width=CROSSOVER_BIN):
    """(mu_0, slope of ln P over [mu_0, mu_0 + 2.75)) from the pooled magnitudes, or nans."""
    edges = (
        np.arange(math.floor(window_end / bin_width), math.ceil(mu.max() / bin_width) + 2)
        * bin_width
    )
    counts, edges = np.histogram(mu, bins=edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    if counts.size < 6 or counts.sum() < 50:
        return math.nan, math.nan
    peak = int(np.argmax(np.where(centres > window_end + 2.0, counts, -1)))
    if peak <= 1:
        return math.nan, math.nan
    low = int(np.argmin(np.where(counts[:peak] > 0, counts[:peak], np.inf)))
    mu_0 = float(centres[low])
    use = (centres >= mu_0) & (centres < mu_0 + 2.75) & (counts > 0)
    if use.sum() < 3:
        return mu_0, math.nan
    slope = np.polyfit(centres[use], np.log(counts[use] / (mu.size * bin_width)), 1)[0]
    return mu_0, float(slope)


def _bootstrap(mu, member, window, bin_width=0.25):
    """(b LS, its bootstrap standard error, b ML, its standard error) of the pooled events, the
    realizations resampled whole (200 resamples); nan where a fit fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = []
        for fit in (
            lambda: jaxslip.fit_b_least_squares(
                mu, window=window, bin_width=bin_width, groups=member, n_bootstrap=200
            ),
            lambda: jaxslip.fit_b_maximum_likelihood(
                mu, window=window, groups=member, n_bootstrap=200
            ),
        ):
            try:
                result = fit()
                out += [float(result.b), float(result.stderr)]
            except ValueError:
                out += [math.nan, math.nan]
    return out


def fit_set(saved, offsets, bin_width=0.25) -> dict:
    mu, member = saved.events.mu, saved.member
    mu_1 = mode_magnitude(mu, bin_width)
    window = (mu_1 + offsets[0], mu_1 + offsets[1])
    b_ls, b_ml, n_window = _fits(mu, window, bin_width)
    boot = _bootstrap(mu, member, window, bin_width)
    per = [_fits(mu[member == r], window, bin_width) for r in np.unique(member)]
    mu_0, slope = crossover(mu, window[1], CROSSOVER_BIN)
    d = saved.diagnostics
    budget = d["plate_work"] - d["dissipation"] - (d["energy_end"] - d["energy_start"])
    return {
        "events": int(mu.size),
        "mu_1": mu_1,
        "window": window,
        "events_in_window": n_window,
        "single_block_fraction": float(
            np.mean(saved.events.first_block == saved.events.last_block)
        ),
        "b_ls": b_ls,
        "b_ls_interval": _interval([p[0] for p in per]),
        "b_ml": b_ml,
        "b_ml_interval": _interval([p[1] for p in per]),
        "b_ls_per_realization": [p[0] for p in per],
        "b_ls_stderr_bootstrap": boot[1],
        "b_ml_stderr_bootstrap": boot[3],
        "mu_0": mu_0,
        "rising_slope": slope,
        "plate_travel": [float(x) for x in d["plate_travel"]],
        "energy_imbalance": float(np.max(np.abs(budget) / d["dissipation"])),
        "travel_ratio_range": [
            float(np.min(d["block_travel"] / d["plate_travel"][:, None])),
            float(np.max(d["block_travel"] / d["plate_travel"][:, None])),
        ],
        "rows": [int(x) for x in d["rows"]],
        "wall_time": float(saved.meta["wall_time"]),
    }


def run_set(name, out: Path, scale: float, burn_scale: float = 1.0) -> dict:
    law, l, alpha, nu, n, realizations, burn, collect, dt, offsets = SETS[name]
    burn *= burn_scale
    tag = "" if scale == 1 and burn_scale == 1 else f"_x{scale:g}_b{burn_scale:g}"
    path = out / f"{name}{tag}.npz"
    cpu_file = path.with_suffix(".cpu")
    if not path.exists():
        cpu = os.times()
        params = jaxslip.CarlsonLangerParams(l=l, alpha=alpha, nu=nu, law=law)
        chain = jaxslip.Chain(n_blocks=n, initial=jaxslip.RandomOffsets(0.002))
        start = time.perf_counter()
        run = jaxslip.simulate(
            params,
            chain,
            cycles=collect * scale,
            burn_cycles=burn,
            realizations=realizations,
            seed=1,
            integrator=jaxslip.Integrator(dt=dt),
        )
        jaxslip.save_run(run, path)
        now = os.times()
        cpu_file.write_text(f"{now.user + now.system - cpu.user - cpu.system:.1f}\n")
        print(
            f"{name}: {len(run.events)} events in {time.perf_counter() - start:.0f} s", flush=True
        )
    saved = jaxslip.load_run(path)
    result = {
        "name": name,
        "law": law.name,
        "l": l,
        "alpha": alpha,
        "nu": nu,
        "N": n,
        "realizations": realizations,
        "dt": dt,
        "burn_travel": burn,
        "collect_travel": collect * scale,
        "scale": scale,
        "burn_scale": burn_scale,
        "cpu_seconds": (float(cpu_file.read_text()) if cpu_file.exists() else math.nan),
        **fit_set(saved, offsets),
    }
    return result


# b of the numba reference (least squares, the same window rule, N = 1000 for the 1991 law; long
# runs: benchmarks/carlson_langer/carlson_langer_reference.py's docstring), for the table.
REFERENCE_B = {
    "cl91_l6_a3": "0.915",
    "cl91_l8_a3": "0.957",
    "cl91_l12_a3": "0.918",
    "cl91_l6_a1": "0.364 ([-3.5, 1))",
    "cl89_a2.5_nu0.01_N100": "0.915",
    "cl89_a2.5_nu0.001_N100": "1.04",
    "cl89_a2.5_nu0.001_N400": "1.02",
    "cl89_a1_nu0.001_N100": "0.24 ([-8, -3)), 0.31 ([-5, 1))",
    "cl89_a4_nu0.01_N100": "0.96",
}


def table(results: dict) -> str:
    """The measurements as a markdown table (`--table`)."""
    lines = [
        "| set | N | R | plate units (burn + collected) | events | in window | window | "
        "b LS pooled [95%] | b LS per realization [95%] | b ML [95%] | mu_0 | rising "
        "slope | numba reference b | CPU s |",
        "|" + " --- |" * 14,
    ]

    def interval(b, stderr):
        if not (math.isfinite(b) and math.isfinite(stderr)):
            return f"{b:.3f} (no interval)"
        return f"{b:.3f} [{b - 1.96 * stderr:.3f}, {b + 1.96 * stderr:.3f}]"

    for name, r in results.items():
        mean, half, k = r["b_ls_interval"]
        per = (
            f"{mean:.3f} [{mean - half:.3f}, {mean + half:.3f}] ({k} of {r['realizations']})"
            if math.isfinite(half)
            else "(no interval)"
        )
        lines.append(
            f"| {name} (law {r['law']}, l = {r['l']:g}, alpha = {r['alpha']:g}, nu = "
            f"{r['nu']:g}, dt = {r['dt']:g}) | {r['N']} | {r['realizations']} | "
            f"{r['burn_travel']:g} + {r['collect_travel']:g} | {r['events']} | "
            f"{r['events_in_window']} | [{r['window'][0]:.2f}, {r['window'][1]:.2f}) | "
            f"{interval(r['b_ls'], r['b_ls_stderr_bootstrap'])} | {per} | "
            f"{interval(r['b_ml'], r['b_ml_stderr_bootstrap'])} | {r['mu_0']:.2f} | "
            f"{r['rising_slope']:.2f} | {REFERENCE_B.get(name, '')} | {r['cpu_seconds']:.0f} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--only", nargs="*", default=None, choices=sorted(SETS))
    parser.add_argument(
        "--scale", type=float, default=1.0, help="multiplies every collected plate travel"
    )
    parser.add_argument(
        "--burn-scale", type=float, default=1.0, help="multiplies every burn-in plate travel"
    )
    parser.add_argument(
        "--table",
        action="store_true",
        help="print DIR/measurements.json as a markdown table and stop",
    )
    args = parser.parse_args()
    out = Path(args.out)
    if args.table:
        print(table(json.loads((out / "measurements.json").read_text())))
        return
    out.mkdir(parents=True, exist_ok=True)
    results_file = out / "measurements.json"
    results = json.loads(results_file.read_text()) if results_file.exists() else {}
    for name in args.only or SETS:
        results[name] = run_set(name, out, args.scale, args.burn_scale)
        results_file.write_text(json.dumps(results, indent=1))
        r = results[name]
        print(
            f"  b (LS) = {r['b_ls']:.3f} +- {1.96 * r['b_ls_stderr_bootstrap']:.3f}; per "
            f"realization {r['b_ls_interval'][0]:.3f} +- "
            f"{r['b_ls_interval'][1]:.3f} ({r['b_ls_interval'][2]} of {r['realizations']}); "
            f"b (ML) = {r['b_ml']:.3f}; mu_1 = {r['mu_1']:.2f}, "
            f"window {r['window'][0]:.2f} .. {r['window'][1]:.2f} ({r['events_in_window']} "
            f"events); mu_0 = {r['mu_0']:.2f}, rising slope {r['rising_slope']:.2f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
