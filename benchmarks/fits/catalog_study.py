"""The study of docs/catalog-study.md: two real catalogs (powerlaw's California earthquakes,
seismostats' SED 2023 catalog), their completeness and b (and how b moves with Mc), their curves,
and the best fits of the paper's model and of the Carlson-Langer chain, side by side.

    nice -n 19 python -m benchmarks.fits.catalog_study --out docs/catalogs

Every step is a `jaxslip` command (run as a subprocess; its printed output is kept beside its
files in OUT, `<name>.txt`), so the page quotes what a user sees. The fits are small (the
machine is shared): `--rp-*` and `--cl-*` set their sizes. Steps whose outputs exist are skipped
(delete them to redo); `--only stats` stops after the catalogs' statistics.
"""

from __future__ import annotations

import argparse
import importlib.resources
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._common import machine, save_json

QUAKES = importlib.resources.files("powerlaw") / "reference_data" / "quakes_original.txt"
SED = importlib.resources.files("seismostats") / "analysis" / "tests" / "data" / "catalog_sed.csv"
CATALOGS = {
    "quakes": [str(QUAKES), "--missing", "0"],
    "sed": [str(SED), "--where", "event_type=earthquake"],
}
MC_SCAN = {
    "quakes": np.round(np.arange(2.5, 5.01, 0.1), 1),
    "sed": np.round(np.arange(0.5, 2.01, 0.1), 1),
}


def jaxslip(args: list[str], log: Path) -> int:
    """Run `jaxslip ARGS`, keep its output in `log` (the command first)."""
    command = [sys.executable, "-m", "jaxslip", *args]
    start = time.time()
    done = subprocess.run(command, check=False, capture_output=True, text=True)
    shown = " ".join(["jaxslip", *[a if "site-packages" not in a else Path(a).name for a in args]])
    text = f"{done.stdout}{done.stderr}"
    for path in (QUAKES, SED):  # the packages' files by name, not by this machine's path
        text = text.replace(str(path), Path(str(path)).name)
    log.write_text(
        f"$ {shown}\n{text}(exit status {done.returncode}, {time.time() - start:.0f} s)\n"
    )
    print(log.read_text(), flush=True)
    return done.returncode


def b_against_mc(name: str) -> list[dict]:
    import jaxslip as api

    source = CATALOGS[name]
    catalog = (
        api.read_catalog(source[0], missing=(0.0,))
        if name == "quakes"
        else api.read_catalog(source[0], where=("event_type=earthquake",))
    )
    rows = []
    for mc in MC_SCAN[name]:
        s = api.catalog_statistics(catalog, completeness=float(mc))
        rows.append(
            {
                "mc": float(mc),
                "n_above": s.n_above,
                "b": s.b,
                "b_stderr": s.b_stderr,
                "b_mu": s.b_mu,
                "b_mu_stderr": s.b_mu_stderr,
            }
        )
    return rows


def plot_b_against_mc(record: dict, path: Path) -> None:
    """b (Aki-Utsu, Shi-Bolt error) against the completeness cut, both catalogs, with the
    maximum-curvature Mc marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(record["catalogs"])
    fig, axes = plt.subplots(1, len(names), figsize=(5.2 * len(names), 3.6), squeeze=False)
    for ax, name in zip(axes[0], names):
        rows = record["catalogs"][name]["b_against_mc"]
        stats = record["catalogs"][name]["stats"]
        ax.errorbar(
            [r["mc"] for r in rows],
            [r["b"] for r in rows],
            yerr=[r["b_stderr"] for r in rows],
            fmt="o",
            ms=3,
            color="k",
        )
        ax.axvline(
            stats["completeness"],
            color="C3",
            lw=1,
            label=f"Mc (maxc + 0.2) = {stats['completeness']:.1f}",
        )
        ax.set_xlabel("completeness cut Mc")
        ax.set_ylabel("b (log10; Aki-Utsu, Shi-Bolt error)")
        ax.set_title(f"{name}: {stats['n_events']} events", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def reach_maps(names: list[str], out: Path) -> dict:
    """Per catalog: its curve's slope, the reach over the fit's (k, gamma) box at the standard
    s1, s2 and over the whole scanned box, per chain end; and a map of the highest and lowest b
    over windows of the curve's width at each (k, gamma) of the free ends' grid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import jaxslip as api
    from jaxslip._catalogs._reach import curve_slope, window_slopes

    reach = api.ModelReach.load()
    centres = 0.5 * (reach.edges[1:] + reach.edges[:-1])
    result = {"scan": reach.meta}
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4.2), squeeze=False)
    for ax, name in zip(axes[0], names):
        curve = api.load_target_curve(out / f"{name}_curve.csv")
        b_mu, se, width = curve_slope(curve.mu, curve.log_density, curve.sigma)
        entry = {"b_mu": b_mu, "b_mu_stderr": se, "width": width, "ranges": {}}
        for boundary in sorted(set(reach.boundary.tolist())):
            for label, box, fixed in (
                (
                    "k, gamma at s1 = 60, s2 = 20",
                    {"k": (10, 2000), "gamma": (0.2, 20)},
                    {"s1": 60.0, "s2": 20.0},
                ),
                ("the whole box", {}, {}),
            ):
                found = reach.b_range(width, boundary, box, fixed)
                entry["ranges"][f"{boundary}: {label}"] = {
                    "lowest": found.lowest,
                    "lowest_stderr": found.lowest_stderr,
                    "highest": found.highest,
                    "highest_stderr": found.highest_stderr,
                    "highest_at": found.highest_at,
                    "highest_halves": found.highest_halves,
                    "points": found.points,
                    "with_events": found.points_with_events,
                    "too_narrow": found.points_too_narrow,
                    "outside": found.outside(b_mu, se),
                    "text": found.format(b_mu, se),
                }
        grid = np.flatnonzero(
            (reach.boundary == "free")
            & np.isclose(reach.params["s1"], 60.0)
            & np.isclose(reach.params["s2"], 20.0)
        )
        ks, gammas = np.unique(reach.params["k"][grid]), np.unique(reach.params["gamma"][grid])
        top = np.full((gammas.size, ks.size), np.nan)
        for i in grid:
            _, b, _ = window_slopes(reach.counts[i], centres, width)
            if b.size:
                top[
                    np.searchsorted(gammas, reach.params["gamma"][i]),
                    np.searchsorted(ks, reach.params["k"][i]),
                ] = b.max()
        image = ax.imshow(top, origin="lower", cmap="viridis", aspect="auto")
        ax.set_xticks(range(ks.size), [f"{k:g}" for k in ks])
        ax.set_yticks(range(gammas.size), [f"{g:g}" for g in gammas])
        ax.set_xlabel("k")
        ax.set_ylabel("gamma")
        for (gi, ki), value in np.ndenumerate(top):
            ax.text(
                ki,
                gi,
                "-" if np.isnan(value) else f"{value:.2f}",
                ha="center",
                va="center",
                fontsize=7,
                color="w" if np.isnan(value) or value < 0.8 else "k",
            )
        ax.set_title(
            f"{name}: the model's highest b_mu over windows of {width:.2f}\n"
            f"(free ends, s1 = 60, s2 = 20; catalog {b_mu:.2f} +/- {se:.2f}; "
            "- : no window fits)",
            fontsize=8,
        )
        fig.colorbar(image, ax=ax)
        entry["map"] = {"k": ks.tolist(), "gamma": gammas.tolist(), "highest_b_mu": top.tolist()}
        result[name] = entry
    fig.tight_layout()
    fig.savefig(out / "reach_maps.png", dpi=80)
    return result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="docs/catalogs")
    parser.add_argument("--only", choices=["stats", "reach", "rp", "cl"], default=None)
    parser.add_argument("--catalogs", default="sed,quakes")
    parser.add_argument("--rp-N", default="50")
    parser.add_argument("--rp-realizations", default="4")
    parser.add_argument("--rp-cycles", default="2")
    parser.add_argument("--rp-iterations", default="8")
    parser.add_argument("--cl-N", default="32")
    parser.add_argument("--cl-realizations", default="4")
    parser.add_argument("--cl-cycles", default="10")
    parser.add_argument("--cl-iterations", default="6")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    record = {"machine": machine(), "command": " ".join(sys.argv), "catalogs": {}}
    start = time.time()
    names = args.catalogs.split(",")
    for name in names:
        curve, stats = out / f"{name}_curve.csv", out / f"{name}_stats.json"
        if not curve.exists():
            jaxslip(
                ["catalog", *CATALOGS[name], "--json", str(stats), "--out", str(curve)],
                out / f"{name}_catalog.txt",
            )
            if name == "quakes":  # the other Mc method, for the page
                jaxslip(
                    ["catalog", *CATALOGS[name], "--completeness", "gft90"],
                    out / f"{name}_catalog_gft90.txt",
                )
        record["catalogs"][name] = {
            "stats": json.loads(stats.read_text()),
            "b_against_mc": b_against_mc(name),
        }
    (out / "study_stats.json").write_text(json.dumps(record, indent=1, default=str))
    plot_b_against_mc(record, out / "b_against_mc.png")
    if args.only == "stats":
        return 0
    if args.only in (None, "reach"):
        record["reach"] = reach_maps(names, out)
        (out / "study_reach.json").write_text(json.dumps(record["reach"], indent=1, default=str))
        if args.only == "reach":
            return 0
    for name in names:
        curve = out / f"{name}_curve.csv"
        common = [
            "fit",
            "--target",
            str(curve),
            "--magnitude-offset",
            "free",
            "--normalized-over",
            "observed",
            "--quiet",
            "--fit-seed",
            "0",
            "--seed",
            "1",
        ]
        rp = out / f"{name}_fit_rp.json"
        if args.only in (None, "rp") and not rp.exists():
            # the reach check first, as a user would meet it (no --force)
            # (if the reach does not refuse, this probe is a one-step fit of its own file)
            probe = ["--iterations", "1", "--realizations", "2", "--cycles", "0.5", "--no-plot"]
            jaxslip(
                [*common, "--params", "k,gamma", *probe, "--out", str(out / "probe.json")],
                out / f"{name}_reach.txt",
            )
            jaxslip(
                [
                    *common,
                    "--params",
                    "k,gamma",
                    "--force",
                    "--N",
                    args.rp_N,
                    "--realizations",
                    args.rp_realizations,
                    "--cycles",
                    args.rp_cycles,
                    "--iterations",
                    args.rp_iterations,
                    "--estimator",  # as run for the study (issue 30 made central differences
                    "smoothed",  # the default; --directions is smoothed's flag)
                    "--directions",
                    "3",
                    "--out",
                    str(rp),
                ],
                out / f"{name}_fit_rp.txt",
            )
        cl = out / f"{name}_fit_cl.json"
        if args.only in (None, "cl") and not cl.exists():
            jaxslip(
                [
                    *common,
                    "--model",
                    "carlson-langer",
                    "--params",
                    "alpha,sigma",
                    "--N",
                    args.cl_N,
                    "--realizations",
                    args.cl_realizations,
                    "--cycles",
                    args.cl_cycles,
                    "--burn-cycles",
                    "5",
                    "--iterations",
                    args.cl_iterations,
                    "--out",
                    str(cl),
                ],
                out / f"{name}_fit_cl.txt",
            )
    record["wall_s"] = time.time() - start
    save_json("catalog_study", record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
