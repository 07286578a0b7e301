"""The comparison the paper asks for (issue 17, item 5): the random-potential chain and the
Carlson-Langer chain side by side, against the rubber-sheet experiment (Vallette and Gollub
1993), whose b for small events *falls* as dissipation rises.

`compare_models(out)` runs (or reuses from `out/data`) one ensemble per model, several
dissipations each: the random potential at the standard set with gamma varied (the viscous
damping, its only dissipation), the Carlson-Langer chain (1991 law, l = 6, sigma = 0.01,
nu -> 0) with alpha varied. The paper reads alpha as the dissipation of the earthquake models: b
about 0.95 with a crossover "for large dissipation" and a single scaling with b'' about 0.35 "for
small enough dissipation" are Carlson et al.'s alpha = 3 and alpha = 1 runs; this module follows
that reading (in the friction law itself a larger alpha weakens the friction faster). It draws
`out/figures/model_comparison.png` (ln P(mu) of both models on the same axes; b against gamma;
b against alpha; the experiment's direction beside each) and writes `out/MODEL_COMPARISON.md`.

Statistics, each model in its own convention (as its literature measures b): the random
potential by maximum likelihood in the reproduction's window (the small-event mode to mu = -1,
`_magnitude_statistics.b_value`), the Carlson-Langer chain by least squares in its default
window above the single-block spike (`Run.summary`); the other estimator beside each. Intervals:
95%, bootstrap over realizations; the change of b between the lowest and the highest dissipation
has the quadrature interval of `Value.__sub__` (independent runs). A model "behaves like the
experiment" when that interval lies below 0, "the opposite" when above, else "undecided".
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._integration import Integrator
from .._io import load_run, save_run
from .._model import CarlsonLangerParams, Chain, Law1991, RandomOffsets
from .._plotting import _pyplot, save_figure
from .._simulation import simulate
from .._statistics import magnitude_distribution
from ._curve import Curve, Value, from_stderr
from ._jobs import Job, is_stored, run_job
from ._magnitude_statistics import b_value


@dataclasses.dataclass(frozen=True)
class CarlsonLangerJob:
    """The Carlson-Langer ensemble of the comparison: one `simulate` call, alpha batched."""

    name: str
    alphas: tuple[float, ...]
    n_blocks: int
    realizations: int
    travel: float  # plate travel collected
    burn_travel: float
    l: float = 6.0
    sigma: float = 0.01
    dt: float = 0.02
    seed: int = 1

    def spec(self) -> dict:
        out = dataclasses.asdict(self)
        out["alphas"] = list(self.alphas)
        return out


def comparison_jobs(quick: bool = False) -> tuple[Job, CarlsonLangerJob]:
    """(random-potential job, Carlson-Langer job) of the comparison; `quick`: a few cycles."""
    if quick:
        gammas, rp = (3.0, 5.0), {"realizations": 4, "cycles": 5.0, "burn_cycles": 5.0}
        cl = CarlsonLangerJob("compare_cl_quick", (1.0, 3.0), 64, 4, 3.0, 2.0)
    else:
        gammas, rp = (
            (2.0, 3.0, 4.0, 5.0),
            {"realizations": 8, "cycles": 100.0, "burn_cycles": 100.0},
        )
        cl = CarlsonLangerJob("compare_cl", (1.0, 2.0, 3.0), 256, 4, 20.0, 10.0)
    job = Job(
        name="compare_rp_quick" if quick else "compare_rp",
        labels=tuple(f"gamma_{g:g}" for g in gammas),
        param_sets=tuple({"gamma": g} for g in gammas),
        **rp,
    )
    return job, cl


def _run_carlson_langer(job: CarlsonLangerJob, data: Path, rerun: bool, progress: bool):
    path, sidecar = data / f"{job.name}.npz", data / f"{job.name}.json"
    if not rerun and path.is_file() and sidecar.is_file():
        try:
            if json.loads(sidecar.read_text()).get("spec") == job.spec():
                return load_run(path), False
        except (OSError, json.JSONDecodeError):
            pass
    data.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    params = CarlsonLangerParams(
        l=job.l, alpha=np.asarray(job.alphas, float), sigma=job.sigma, nu=0.0, law=Law1991()
    )
    run = simulate(
        params,
        Chain(n_blocks=job.n_blocks, initial=RandomOffsets(0.002)),
        cycles=job.travel,
        burn_cycles=job.burn_travel,
        realizations=job.realizations,
        seed=job.seed,
        integrator=Integrator(dt=job.dt),
        progress=progress,
    )
    save_run(run, path)
    sidecar.write_text(
        json.dumps({"spec": job.spec(), "wall_time": time.perf_counter() - start}, indent=1)
    )
    return load_run(path), True


@dataclasses.dataclass(frozen=True)
class ModelPoint:
    """One dissipation of one model: its magnitudes and b by both estimators."""

    model: str  # "random potential" or "Carlson-Langer"
    dissipation: float  # gamma or alpha
    mu: np.ndarray
    b: Value  # the model's own convention (see the module docstring)
    b_other: Value  # the other estimator
    n_events: int
    note: str = ""


def _random_potential_point(curve: Curve, gamma: float, note: str = "") -> ModelPoint:
    return ModelPoint(
        "random potential",
        gamma,
        curve.mu,
        b_value(curve),
        b_value(curve, method="least_squares"),
        int(curve.mu.size),
        note,
    )


def _carlson_langer_points(saved, alphas) -> list[ModelPoint]:
    points = []
    for j, alpha in enumerate(alphas):
        summary = saved.summary(param_index=j)
        mu = saved.events.mu[saved.param_index == j]
        points.append(
            ModelPoint(
                "Carlson-Langer",
                float(alpha),
                mu,
                from_stderr(summary.least_squares.b, summary.least_squares.stderr),
                from_stderr(summary.maximum_likelihood.b, summary.maximum_likelihood.stderr),
                int(mu.size),
            )
        )
    return points


def _stored_points(reproduction: Path) -> list[ModelPoint]:
    """The paper-scale random-potential runs of a reproduction's data folder that vary gamma
    alone: the standard set (fig5a, gamma = 3) and gamma = 7 (fig7_8), where stored."""
    points = []
    for name, label, gamma in (("fig5a", "standard", 3.0), ("fig7_8", "gamma7", 7.0)):
        path, sidecar = reproduction / f"{name}.npz", reproduction / f"{name}.json"
        if not (path.is_file() and sidecar.is_file()):
            continue
        labels = json.loads(sidecar.read_text())["spec"]["labels"]
        if label not in labels:
            continue
        curve = Curve.from_saved(load_run(path), labels.index(label), label)
        points.append(_random_potential_point(curve, gamma, f"stored {name} ({label})"))
    return points


def _trend(points: list[ModelPoint]) -> tuple[Value, str]:
    """The change of b from the lowest to the highest dissipation, and the verdict."""
    ordered = sorted((p for p in points if math.isfinite(p.b.value)), key=lambda p: p.dissipation)
    if len(ordered) < 2:
        return Value(math.nan), "undecided (fewer than two dissipations with a b)"
    change = ordered[-1].b - ordered[0].b
    if not math.isfinite(change.lo):
        return change, "undecided (the change of b has no interval)"
    if change.hi < 0:
        return change, "like the experiment (b falls as dissipation rises)"
    if change.lo > 0:
        return change, "the opposite of the experiment (b rises with dissipation)"
    return change, "undecided (the interval of the change of b contains 0)"


def _figure(rp, cl, stored, path: Path) -> Path:
    plt = _pyplot()
    figure, (ax_p, ax_g, ax_a) = plt.subplots(1, 3, figsize=(15, 4.6))
    for points, style, symbol in ((rp, "-", "gamma"), (cl, "--", "alpha")):
        for p in points:
            dist = magnitude_distribution(p.mu, bin_width=0.25)
            keep = np.isfinite(dist.log_density)
            ax_p.plot(
                dist.centers[keep],
                dist.log_density[keep],
                style,
                lw=1.2,
                label=f"{p.model}, {symbol} = {p.dissipation:g}",
            )
    ax_p.set_xlabel("mu = ln M (each model's own displacement unit)")
    ax_p.set_ylabel("ln P(mu)")
    ax_p.set_title("P(mu) of both models")
    ax_p.legend(fontsize=7)
    for ax, points, symbol, title in (
        (ax_g, rp + stored, "gamma", "random potential: b, ML"),
        (ax_a, cl, "alpha", "Carlson-Langer: b, least squares"),
    ):
        labelled = set()
        for p in points:
            err = [[p.b.value - p.b.lo], [p.b.hi - p.b.value]] if math.isfinite(p.b.lo) else None
            kind = "stored paper-scale run" if p.note else "this comparison"
            ax.errorbar(
                [p.dissipation],
                [p.b.value],
                yerr=err,
                fmt="s" if p.note else "o",
                mfc="none" if p.note else None,
                color="C0" if not p.note else "C2",
                capsize=3,
                label=None if kind in labelled else kind,
            )
            labelled.add(kind)
        ax.legend(fontsize=7, loc="upper left")
        ax.set_xlabel(f"{symbol} (dissipation)")
        ax.set_ylabel("b")
        ax.set_title(title)
        ax.annotate(
            "experiment: b falls as\ndissipation rises",
            xy=(0.95, 0.12),
            xytext=(0.45, 0.55),
            xycoords="axes fraction",
            fontsize=8,
            color="0.4",
            arrowprops={"arrowstyle": "->", "color": "0.4"},
        )
    figure.tight_layout()
    return save_figure(figure, path)


def _table(points: list[ModelPoint], symbol: str) -> list[str]:
    lines = [
        f"| {symbol} | events | b (own convention) | b (other estimator) | run |",
        "| --- | --- | --- | --- | --- |",
    ]
    for p in sorted(points, key=lambda p: (p.note, p.dissipation)):
        lines.append(
            f"| {p.dissipation:g} | {p.n_events} | {p.b.format()} | "
            f"{p.b_other.format()} | {p.note or 'this comparison'} |"
        )
    return lines


def _report(rp, cl, stored, rp_job: Job, cl_job: CarlsonLangerJob, figure: Path, out: Path) -> str:
    (rp_change, rp_verdict), (cl_change, cl_verdict) = _trend(rp), _trend(cl)
    lines = [
        "# Two models against the rubber-sheet experiment",
        "",
        (
            "Generated by `jaxslip compare-models` (see `jaxslip/_paper/_models.py` for the "
            "conventions)."
        ),
        "",
        (
            f"Runs: random potential at the standard set with gamma varied, N = "
            f"{rp_job.n_blocks}, {rp_job.realizations} realizations x {rp_job.cycles:g} cycles "
            f"after {rp_job.burn_cycles:g}; Carlson-Langer chain, 1991 law, l = {cl_job.l:g}, "
            f"sigma = {cl_job.sigma:g}, nu -> 0, N = {cl_job.n_blocks}, {cl_job.realizations} "
            f"realizations x {cl_job.travel:g} plate units after {cl_job.burn_travel:g}, "
            f"dt = {cl_job.dt:g}. Intervals are 95%, bootstrap over realizations."
        ),
        "",
        f"![model comparison]({figure.relative_to(out).as_posix()})",
        "",
        (
            "## Random potential (b by maximum likelihood, window from the small-event mode "
            "to mu = -1)"
        ),
        "",
        *_table(rp + stored, "gamma"),
        "",
        "## Carlson-Langer chain (b by least squares, window mu_1 + 1.5 .. mu_1 + 6.5)",
        "",
        *_table(cl, "alpha"),
        "",
        "## Verdict",
        "",
    ]
    rp_lo, rp_hi = min(p.dissipation for p in rp), max(p.dissipation for p in rp)
    cl_lo, cl_hi = min(p.dissipation for p in cl), max(p.dissipation for p in cl)
    stored_text = ""
    if len(stored) >= 2:
        change = stored[-1].b - stored[0].b
        stored_text = (
            f" The stored paper-scale runs give {change.format()} from gamma = "
            f"{stored[0].dissipation:g} to {stored[-1].dissipation:g}."
        )
    paragraph = (
        f"In the rubber-sheet experiment b falls as dissipation rises. In the random-potential "
        f"chain, b changes by {rp_change.format()} from gamma = {rp_lo:g} to {rp_hi:g}: "
        f"{rp_verdict}.{stored_text} In the Carlson-Langer chain (alpha read as the dissipation, "
        f"as the paper reads the earthquake models), b changes by {cl_change.format()} from "
        f"alpha = {cl_lo:g} to {cl_hi:g}: {cl_verdict}. "
    )
    like = [
        name
        for name, verdict in (
            ("the random-potential chain", rp_verdict),
            ("the Carlson-Langer chain", cl_verdict),
        )
        if verdict.startswith("like")
    ]
    undecided = [v for v in (rp_verdict, cl_verdict) if v.startswith("undecided")]
    if like:
        paragraph += f"So {' and '.join(like)} behave(s) like the experiment in this respect."
    elif not undecided:
        paragraph += (
            "So neither model behaves like the experiment: in both, b rises with dissipation."
        )
    else:
        paragraph += (
            "So neither model shows the experiment's direction at these run lengths; "
            "where the verdict is 'undecided' the intervals are too wide to tell."
        )
    return "\n".join(lines + [paragraph, ""])


def compare_models(
    out: str | Path,
    *,
    quick: bool = False,
    reproduction: str | Path | None = None,
    rerun: bool = False,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> Path:
    """Compare the two models against the rubber-sheet experiment (see the module docstring).

    **Arguments:**

    - `out`: folder for `data/` (the runs, reused when stored), `figures/model_comparison.png`
      and `MODEL_COMPARISON.md`.
    - `quick`: a few cycles per run (about a minute; for CI). The full comparison took 3 min
      (random potential) and 49 min (Carlson-Langer chain) on 2 shared cores at load 5-8.
    - `reproduction`: a reproduction's data folder (`jaxslip reproduce --out DIR` writes
      `DIR/data`): its paper-scale random-potential runs at gamma = 3 and 7 are added.
    - `rerun`: simulate again even where results are stored.

    **Returns:** the path of the report.
    """
    out = Path(out)
    data = out / "data"
    rp_job, cl_job = comparison_jobs(quick)
    if rerun or not is_stored(data, rp_job):
        gammas = ", ".join(f"{p['gamma']:g}" for p in rp_job.param_sets)
        log(
            f"random potential: gamma = {gammas}; {rp_job.realizations} realizations x "
            f"{rp_job.cycles:g} cycles"
        )
        run_job(rp_job, data, progress=progress)
    saved = load_run(data / f"{rp_job.name}.npz")
    rp = [
        _random_potential_point(Curve.from_saved(saved, j, label), p["gamma"])
        for j, (label, p) in enumerate(zip(rp_job.labels, rp_job.param_sets))
    ]
    log(
        f"Carlson-Langer: alpha = {', '.join(f'{a:g}' for a in cl_job.alphas)}; "
        f"{cl_job.realizations} realizations x {cl_job.travel:g} plate units"
    )
    cl_saved, _ = _run_carlson_langer(cl_job, data, rerun, progress)
    cl = _carlson_langer_points(cl_saved, cl_job.alphas)
    stored = [] if reproduction is None else _stored_points(Path(reproduction))
    (out / "figures").mkdir(parents=True, exist_ok=True)
    figure = _figure(rp, cl, stored, out / "figures" / "model_comparison.png")
    report = out / "MODEL_COMPARISON.md"
    report.write_text(_report(rp, cl, stored, rp_job, cl_job, figure, out))
    return report
