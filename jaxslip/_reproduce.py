"""Reproduction of the paper: the runs behind every figure and claim, stored, then used.

`reproduce(out)` runs the `Job`s of `paper_jobs()` (skipping those whose results are already
stored with the same specification), then draws the figures (`_plot_paper`) and writes the report
(`_paper_claims`) from the stored runs only. Layout of `out`:

- `data/<job>.npz` (`jaxslip.save_run` files; one per realization for jobs that keep positions,
  `data/<job>_r<j>.npz`) and `data/<job>.json` (the job's specification and wall time);
- `figures/fig<n>.png`;
- the report, `REPRODUCTION.md` (or the `report=` path).

Paper scale (`quick=False`): every distribution curve has 8 independent realizations of 250
loading cycles after the paper's 100 burn-in cycles (2000 collected cycles per curve, as the
paper's ~2200 of one run), or, for N = 100 and 150, as many events from fewer cycles. `quick=True`
keeps every job but shortens it to a few cycles (for CI and the notebook).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ._events import EventOptions
from ._integration import Integrator
from ._io import load_run, save_run
from ._model import PRESETS, Chain, Free, Params, Periodic, RandomOffsets, Uniform
from ._simulation import simulate

STANDARD = PRESETS["standard"]
FIG2 = PRESETS["fig2"]


@dataclasses.dataclass(frozen=True)
class Job:
    """One `simulate` call of the reproduction (one or several parameter sets, same realizations).

    - `name`: file stem in `data/`; `labels`: one curve name per parameter set.
    - `param_sets`: one dict of parameter overrides (on the standard set) per curve.
    - `n_blocks`, `boundary` ("free"/"periodic"), `initial` ("uniform"/"random"),
      `threshold_factor`, `connectivity`, `dt` (None: 0.0002/v): as in the paper's variants.
    - `realizations`, `cycles`, `burn_cycles`, `seed`: run length and randomness.
    - `positions`: keep x_i(t) at every step (then one single-realization run per seed
      `seed + j`, stored as `<name>_r<j>.npz`).
    - `sample_every`: steps per row of the event lattice (threshold `c v dt sample_every`).
    """

    name: str
    labels: tuple[str, ...]
    param_sets: tuple[dict, ...]
    realizations: int
    cycles: float
    burn_cycles: float
    n_blocks: int = 50
    boundary: str = "free"
    initial: str = "uniform"
    threshold_factor: float = 2.0
    connectivity: int = 4
    dt: float | None = None
    seed: int = 1
    positions: bool = False
    sample_every: int = 1

    def spec(self) -> dict:
        out = dataclasses.asdict(self)
        if self.sample_every == 1:  # specs written before the field existed stay valid
            del out["sample_every"]
        out["labels"], out["param_sets"] = list(self.labels), [dict(p) for p in self.param_sets]
        return out

    def params(self) -> Params:
        sets = [{**STANDARD, **p} for p in self.param_sets]
        if len(sets) == 1:
            return Params(**sets[0])
        return Params(**{n: np.array([s[n] for s in sets], float) for n in STANDARD})

    def chain(self) -> Chain:
        boundary = {"free": Free(), "periodic": Periodic()}[self.boundary]
        initial = {"uniform": Uniform(), "random": RandomOffsets(0.1)}[self.initial]
        return Chain(n_blocks=self.n_blocks, boundary=boundary, initial=initial)

    def files(self, data: Path) -> list[Path]:
        if self.positions:
            return [data / f"{self.name}_r{j}.npz" for j in range(self.realizations)]
        return [data / f"{self.name}.npz"]


def paper_jobs(quick: bool = False) -> list[Job]:
    """The runs of the reproduction, most important first.

    Full scale: 8 realizations x 250 cycles after 100 burn-in cycles per curve; runs that keep
    positions: a few cycles each. `quick`: 2 realizations x 2 cycles after 2 burn-in cycles.
    """
    r, c, b = (2, 2.0, 2.0) if quick else (8, 250.0, 100.0)
    pos_r, pos_c, pos_b = (2, 1.0, 2.0) if quick else (8, 4.0, 100.0)

    def curves(name, labels, sets, **kw):
        kw.setdefault("cycles", c)
        return Job(name, tuple(labels), tuple(sets), realizations=r, burn_cycles=b, **kw)

    def positions(name, label, overrides, realizations=pos_r):
        return Job(name, (label,), (overrides,), realizations=realizations, cycles=pos_c,
                   burn_cycles=pos_b, positions=True, seed=101)

    fig2 = {n: FIG2[n] for n in ("s1", "k", "gamma")}
    return [
        curves("fig5a", ("standard", "k320_gamma5"), ({}, {"k": 320.0, "gamma": 5.0})),
        positions("fig2_positions", "fig2", fig2),
        curves("fig5b", ("s1_30", "s1_90"), ({"s1": 30.0}, {"s1": 90.0})),
        curves("fig7_8", ("s2_100", "gamma7", "k800", "k500"),
               ({"s2": 100.0}, {"gamma": 7.0}, {"k": 800.0}, {"k": 500.0})),
        positions("fig6_positions", "k320_gamma5", {"k": 320.0, "gamma": 5.0}, 1),
        positions("fig7_positions", "s2_100", {"s2": 100.0}, 1),
        curves("fig9_c1.5", ("dxmin_1.5",), ({},), threshold_factor=1.5),
        curves("fig9_c2.5", ("dxmin_2.5",), ({},), threshold_factor=2.5),
        curves("fig10_v0.005", ("v_0.005",), ({"v": 0.005},)),
        curves("fig10_v0.03", ("v_0.03",), ({"v": 0.03},)),
        curves("fig2_stats", ("fig2",), (fig2,)),
        curves("sens_dt0.015", ("standard_dt0.015", "k320_gamma5_dt0.015"),
               ({}, {"k": 320.0, "gamma": 5.0}), dt=0.015),
        curves("sens_conn8", ("standard_conn8", "k320_gamma5_conn8"),
               ({}, {"k": 320.0, "gamma": 5.0}), connectivity=8),
        # N = 100, 150: as many events as 2000 cycles of N = 50 (events grow ~ N)
        curves("size_n100", ("N100",), ({},), n_blocks=100, cycles=c / 2),
        curves("size_n150", ("N150",), ({},), n_blocks=150, cycles=round(c / 3)),
        curves("periodic_n50", ("periodic_N50",), ({},), boundary="periodic"),
        curves("periodic_n100", ("periodic_N100",), ({},), boundary="periodic", n_blocks=100,
               cycles=c / 2),
        curves("random_initial", ("random_initial",), ({},), initial="random"),
        # the event lattice sampled every 10 or 67 steps ("one time unit in the figure is 67
        # time steps"), threshold 2 v (sampling interval)
        curves("sens_sample10", ("standard_sample10", "k320_gamma5_sample10"),
               ({}, {"k": 320.0, "gamma": 5.0}), sample_every=10),
        curves("sens_sample67", ("standard_sample67", "k320_gamma5_sample67"),
               ({}, {"k": 320.0, "gamma": 5.0}), sample_every=67),
    ]


def _stored_spec(data: Path, job: Job) -> dict | None:
    sidecar = data / f"{job.name}.json"
    if not sidecar.is_file() or not all(f.is_file() for f in job.files(data)):
        return None
    try:
        return json.loads(sidecar.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_stored(data: Path, job: Job) -> bool:
    """Whether `data` holds the results of exactly this job."""
    stored = _stored_spec(data, job)
    return stored is not None and stored.get("spec") == job.spec()


def run_job(job: Job, data: Path, *, progress: bool = False) -> float:
    """Simulate `job` and store its results in `data`; returns the wall time in seconds."""
    data.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    events = EventOptions(threshold_factor=job.threshold_factor, connectivity=job.connectivity)
    common = {"chain": job.chain(), "cycles": job.cycles, "burn_cycles": job.burn_cycles,
              "integrator": Integrator(dt=job.dt, sample_every=job.sample_every),
              "events": events, "progress": progress}
    if job.positions:
        for j, path in enumerate(job.files(data)):
            run = simulate(job.params(), seed=job.seed + j, realizations=1, save_positions=True,
                           **common)
            save_run(run, path)
    else:
        run = simulate(job.params(), seed=job.seed, realizations=job.realizations, **common)
        save_run(run, job.files(data)[0])
    wall = time.perf_counter() - start
    (data / f"{job.name}.json").write_text(
        json.dumps({"spec": job.spec(), "wall_time": wall}, indent=1))
    return wall


def run_jobs(out: str | Path, *, quick: bool = False, rerun: bool = False,
             only: Callable[[Job], bool] | None = None, progress: bool = True,
             log: Callable[[str], None] = print) -> dict[str, float]:
    """Run every job of `paper_jobs(quick)` not yet stored in `out/data`; returns the wall time
    of each job (stored ones: the time they took when they ran)."""
    data = Path(out) / "data"
    jobs = [j for j in paper_jobs(quick) if only is None or only(j)]
    walls = {}
    for index, job in enumerate(jobs, 1):
        if not rerun and is_stored(data, job):
            walls[job.name] = float(_stored_spec(data, job).get("wall_time", float("nan")))
            log(f"[{index}/{len(jobs)}] {job.name}: stored ({walls[job.name]:.0f} s when run)")
            continue
        log(f"[{index}/{len(jobs)}] {job.name}: {', '.join(job.labels)}; {job.realizations} "
            f"realization(s) x {job.cycles:g} cycles after {job.burn_cycles:g}, N={job.n_blocks}")
        walls[job.name] = run_job(job, data, progress=progress)
        log(f"[{index}/{len(jobs)}] {job.name}: done in {walls[job.name]:.0f} s")
    return walls


def load_job(out: str | Path, job: Job):
    """The stored `SavedRun`s of a job (one per file)."""
    return [load_run(path) for path in job.files(Path(out) / "data")]


# ---------------------------------------------------------------------------------------------
# Figures


def _jobs_by_name(quick: bool) -> dict[str, Job]:
    return {job.name: job for job in paper_jobs(quick)}


class Stored:
    """The stored runs of a reproduction, by curve label (loaded once each)."""

    def __init__(self, out: str | Path, quick: bool):
        self.out = Path(out)
        self.jobs = _jobs_by_name(quick)
        self._runs: dict[str, list] = {}

    def runs(self, job: str) -> list:
        if job not in self._runs:
            self._runs[job] = load_job(self.out, self.jobs[job])
        return self._runs[job]

    def curve_job(self, label: str) -> tuple[Job, int]:
        for job in self.jobs.values():
            if label in job.labels and not job.positions:
                return job, job.labels.index(label)
        raise KeyError(f"no curve {label!r} in the reproduction's jobs")

    def events(self, label: str):
        """(events, member, saved run) of the curve `label`."""
        job, index = self.curve_job(label)
        saved = self.runs(job.name)[0]
        keep = saved.param_index == index
        return saved.events.select(keep), saved.member[keep], saved

    def mu(self, label: str) -> np.ndarray:
        return self.events(label)[0].mu


def _title(params: dict, extra: str = "") -> str:
    from ._plot_paper import format_params

    text = format_params(params, ("s1", "s2", "k", "d", "v", "gamma"))
    return text + (f"\n{extra}" if extra else "")


def _params_of(job: Job, index: int = 0) -> dict:
    return {**STANDARD, **job.param_sets[index]}


def _run_note(job: Job) -> str:
    return (f"N={job.n_blocks}, {job.realizations} realization(s) x {job.cycles:g} cycles "
            f"after {job.burn_cycles:g}; dt=0.0002/v, dx_min={job.threshold_factor:g} v dt")


FIGURES = {
    "fig2a": "block displacements x_i(t), Fig. 2 set",
    "fig2b": "equal-time contours of the cumulative displacement, Fig. 2 set",
    "fig3": "block velocities in position and time, Fig. 2 set",
    "fig4": "magnitudes against time, Fig. 2 set",
    "fig5a": "ln P(mu): standard set vs k=320, gamma=5",
    "fig5b": "ln P(mu): s1 = 30, 60, 90",
    "fig6": "cumulative displacement, k=320, gamma=5",
    "fig7a": "ln P(mu) at s2 = 100",
    "fig7b": "magnitudes against time at s2 = 100",
    "fig7c": "block velocities at s2 = 100",
    "fig8": "ln P(mu): gamma = 7 and k = 800",
    "fig9": "ln P(mu): dx_min = 1.5, 2.0, 2.5 v dt",
    "fig10": "ln P(mu): v = 0.005, 0.015, 0.03",
}


def draw_figures(out: str | Path, *, quick: bool = False, stored: Stored | None = None,
                 log: Callable[[str], None] = print) -> dict[str, Path]:
    """Draw every figure of `FIGURES` from the stored runs into `out/figures`."""
    from . import _plot_paper as paper
    from ._plotting import save_figure

    stored = Stored(out, quick) if stored is None else stored
    folder = Path(out) / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    jobs = stored.jobs
    written = {}

    def save(name, figure):
        written[name] = save_figure(figure, folder / f"{name}.png")
        log(f"figure {name}: {written[name]}")

    def positions(job_name):
        saved = stored.runs(job_name)[0]
        return saved.positions, float(saved.meta["dt"]), float(saved.meta["params"]["v"])

    def window(x, dt, v, n_cycles):
        return x[: round(n_cycles / (v * dt)) + 1]

    x, dt, v = positions("fig2_positions")
    fig2 = _params_of(jobs["fig2_positions"])
    span = 2.0 if not quick else 1.0
    shown = (f"{span:g} cycle(s) after {jobs['fig2_positions'].burn_cycles:g} burn-in cycles, "
             "realization 0")
    save("fig2a", paper.plot_block_displacements(
        window(x, dt, v, span), dt=dt, v=v, blocks=range(10, 30),
        title="Fig. 2(a) " + _title(fig2, f"blocks 11-30 of N=50; {shown}")))
    save("fig2b", paper.plot_cumulative_displacement(
        window(x, dt, v, span), dt=dt, v=v,
        title="Fig. 2(b) " + _title(fig2, f"all 50 blocks; {shown}")))
    save("fig3", paper.plot_velocity_map(
        window(x, dt, v, span), dt=dt, v=v, title="Fig. 3 " + _title(fig2, shown)))
    events, member, saved = stored.events("fig2")
    first = events.select(member == 0)
    save("fig4", paper.plot_magnitude_time(
        first, cycle_steps=saved.cycle_steps, cycles=(0.0, min(6.0, jobs["fig2_stats"].cycles)),
        title="Fig. 4 " + _title(fig2, "realization 0 of the Fig. 2 set's statistics run, "
                                       "first 6 cycles after burn-in")))

    def compare(name, labels, legend, title):
        curves = {text: stored.mu(label) for label, text in zip(labels, legend)}
        save(name, paper.plot_distribution_comparison(curves, title=title))

    std = _run_note(jobs["fig5a"])
    compare("fig5a", ("standard", "k320_gamma5"),
            ("standard ($k$=250, $\\gamma$=3)", "$k$=320, $\\gamma$=5"),
            "Fig. 5(a) " + _title(STANDARD, std))
    compare("fig5b", ("s1_30", "standard", "s1_90"),
            ("$s_1$=30", "$s_1$=60 (standard)", "$s_1$=90"),
            "Fig. 5(b) standard set, $s_1$ varied\n" + std)
    x, dt, v = positions("fig6_positions")
    save("fig6", paper.plot_cumulative_displacement(
        window(x, dt, v, span), dt=dt, v=v,
        title="Fig. 6 " + _title(_params_of(jobs["fig6_positions"]), f"all 50 blocks; {shown}")))
    compare("fig7a", ("s2_100",), ("$s_2$=100",),
            "Fig. 7(a) " + _title(_params_of(jobs["fig7_8"], 0), std))
    events, member, saved = stored.events("s2_100")
    save("fig7b", paper.plot_magnitude_time(
        events.select(member == 0), cycle_steps=saved.cycle_steps,
        cycles=(0.0, min(6.0, jobs["fig7_8"].cycles)),
        title="Fig. 7(b) " + _title(_params_of(jobs["fig7_8"], 0),
                                    "realization 0, first 6 cycles after burn-in")))
    x, dt, v = positions("fig7_positions")
    save("fig7c", paper.plot_velocity_map(
        window(x, dt, v, span), dt=dt, v=v,
        title="Fig. 7(c) " + _title(_params_of(jobs["fig7_positions"]), shown)))
    compare("fig8", ("gamma7", "k800"), ("(a) $\\gamma$=7", "(b) $k$=800"),
            "Fig. 8 standard set except as marked\n" + std)
    compare("fig9", ("dxmin_1.5", "standard", "dxmin_2.5"),
            ("$\\Delta x_{min}$=1.5 v dt", "2.0 v dt", "2.5 v dt"),
            "Fig. 9 standard set, threshold varied\n" + std.replace(", dx_min=2 v dt", ""))
    compare("fig10", ("v_0.03", "standard", "v_0.005"),
            ("$v$=0.03", "$v$=0.015 (standard)", "$v$=0.005"),
            "Fig. 10 standard set, pulling speed varied\n"
            + std.replace("dt=0.0002/v", "dt=0.0002/v (per v)"))
    return written


# ---------------------------------------------------------------------------------------------
# Report


def build_curves(stored: Stored) -> dict:
    """`Curve` of every stored distribution curve, by label (missing runs are left out)."""
    from ._paper_claims import Curve

    data = stored.out / "data"
    curves = {}
    for job in stored.jobs.values():
        if job.positions or not is_stored(data, job):
            continue
        saved = stored.runs(job.name)[0]
        for index, label in enumerate(job.labels):
            curves[label] = Curve.from_saved(saved, index, label, _run_note(job))
    return curves


def velocity_data(stored: Stored, job_name: str):
    """`velocity_claims` of a positions job, or None when it is not stored."""
    from ._paper_claims import velocity_claims

    job = stored.jobs[job_name]
    if not is_stored(stored.out / "data", job):
        return None
    return velocity_claims(
        (saved.positions, float(saved.meta["dt"]), float(saved.meta["params"]["v"]),
         float(saved.meta["threshold_factor"])) for saved in stored.runs(job_name))


def runs_table(stored: Stored) -> tuple[str, float]:
    """Markdown table of the jobs (stored or missing) and their total wall time."""
    data = stored.out / "data"
    lines = [("| job | curves | N | ends | initial | realizations x cycles (burn-in) | dt | "
             "dx_min | connectivity | events | wall time |"),
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    total = 0.0
    for job in stored.jobs.values():
        stored_spec = _stored_spec(data, job) if is_stored(data, job) else None
        if stored_spec is None:
            events, wall = "missing", "not run"
        else:
            events = str(sum(len(run.events) for run in stored.runs(job.name)))
            total += float(stored_spec.get("wall_time", 0.0))
            wall = f"{float(stored_spec.get('wall_time', float('nan'))):.0f} s"
        kept = " (positions kept)" if job.positions else ""
        dt = "0.0002/v" if job.dt is None else f"{job.dt:g}"
        threshold = f"{job.threshold_factor:g} v dt"
        if job.sample_every > 1:
            dt += f", lattice every {job.sample_every} steps"
            threshold = f"{job.threshold_factor:g} v ({job.sample_every} dt)"
        lines.append(
            f"| {job.name} | {', '.join(job.labels)} | {job.n_blocks} | {job.boundary} | "
            f"{job.initial} | {job.realizations} x {job.cycles:g} ({job.burn_cycles:g}){kept} | "
            f"{dt} | {threshold} | {job.connectivity} | {events} | {wall} |")
    return "\n".join(lines), total


def _method_text(jobs: dict[str, Job]) -> str:
    """How the runs were made, from the job specifications."""
    base, positions = jobs["fig5a"], jobs["fig2_positions"]
    n100, n150 = jobs["size_n100"], jobs["size_n150"]
    return (
        f"How the runs were made: N = {base.n_blocks} free blocks at rest at x_i = i unless "
        "stated; RK4 with the paper's step dt = 0.0002/v (5000 steps per loading cycle 1/v, "
        f"DESIGN.md's reading of the paper); dx_min = {base.threshold_factor:g} v dt on the "
        f"lattice of single steps; {base.connectivity}-connected clusters. Each distribution "
        f"curve is {base.realizations} independent realizations of the potential (seed "
        f"{base.seed}, shared by the curves of equal length, so curves are compared on the same "
        f"potentials) of {base.cycles:g} cycles after {base.burn_cycles:g} burn-in cycles: "
        f"{base.realizations * base.cycles:g} collected cycles per curve (the paper: about 2200 "
        f"of one run); N = 100 and 150 collect {n100.cycles:g} and {n150.cycles:g} cycles per "
        "realization, for about as many events. The runs that keep positions (Fig. 2, 3, 6, "
        f"7c and the velocity claims) are further realizations (seeds from {positions.seed}) "
        f"with {positions.burn_cycles:g} burn-in cycles.\n\n"
        "Left out: Fig. 1 (the schematic of the model). The paper gives no axis ranges or "
        "numbers for its curves, so shapes are compared through the statistics of the table, "
        "not by overlaying its plots.")


def write_report(out: str | Path, *, quick: bool = False, report: str | Path | None = None,
                 stored: Stored | None = None, figures: dict | None = None,
                 log: Callable[[str], None] = print) -> Path:
    """Measure every claim from the stored runs and write the Markdown report."""
    from importlib.metadata import PackageNotFoundError, version

    from . import _paper_report as rep
    from . import _paper_sensitivity as sens

    stored = Stored(out, quick) if stored is None else stored
    path = Path(report) if report is not None else stored.out / "REPRODUCTION.md"
    log("report: measuring curves")
    curves = build_curves(stored)
    result = sens.sensitivity(curves)
    context = {"velocities": velocity_data(stored, "fig2_positions"),
               "velocities_s2": velocity_data(stored, "fig7_positions"),
               "trend_explanation": sens.trend_explanation(result)}
    if "standard" in curves:
        context["b_explanation"] = sens.b_explanation(result, curves["standard"])
    rows = rep.claim_rows(curves, context)
    table, total = runs_table(stored)
    missing = [job.name for job in stored.jobs.values() if not is_stored(stored.out / "data", job)]
    figures = figures or {}
    try:
        package = version("jaxslip")
    except PackageNotFoundError:  # source tree without installation
        package = "unknown"
    scale = "quick mode: a few cycles per curve, NOT paper scale" if quick else "paper scale"
    header = [
        "# Reproduction of \"Model of spatiotemporal dynamics of stick-slip motion\"", "",
        (f"Generated by `jaxslip reproduce` ({scale}) from the runs stored in "
        f"`{stored.out / 'data'}`; jaxslip {package}. Every number below is computed from those "
        "runs."), "",
    ]
    if missing:
        header += [(f"**Partial report**: {len(missing)} run(s) missing ({', '.join(missing)}); "
                   "their claims are marked 'not measured'."), ""]
    figure_lines = ["## Figures", "",
                    ("Each figure is drawn by one function of `jaxslip._plot_paper` from the "
                     "stored runs (`draw_figures` in `jaxslip._reproduce`); parameters are in "
                     "each title."), ""]
    for name, text in FIGURES.items():
        if name in figures:
            relative = Path(os.path.relpath(figures[name], path.parent)).as_posix()
            figure_lines += [f"**{name}**: {text} ([{relative}]({relative}))", "",
                             f"![{name}: {text}]({relative})", ""]
        else:
            figure_lines += [f"**{name}**: {text} (not drawn: runs missing)", ""]
    summary = [row.topic for row in rows if row.verdict in (rep.NOT, rep.PARTLY)]
    notes = [
        "## Summary", "",
        f"{len(rows)} claims; not or only partly reproduced: " + "; ".join(summary) + ".", "",
        _method_text(stored.jobs), "",
    ]
    body = [
        *header, *notes, rep.render_claims(rows), rep.CONVENTIONS_TEXT, sens.render(result),
        *figure_lines,
        "## Runs", "",
        (f"Total simulation wall time {total / 60:.1f} min on this machine "
        f"({os.cpu_count()} CPU cores, shared). RK4, float64, chunked streaming event detection "
        "(`jaxslip.simulate`)."), "", table, "",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(body))
    log(f"report: {path}")
    return path


def reproduce(out: str | Path, *, quick: bool = False, report: str | Path | None = None,
              rerun: bool = False, simulate_missing: bool = True, progress: bool = True,
              log: Callable[[str], None] = print) -> Path:
    """Run (or reuse) every job, draw every figure and write the report; returns its path.

    **Arguments:**

    - `out`: folder for `data/`, `figures/` and (by default) `REPRODUCTION.md`.
    - `quick`: a few cycles per curve (minutes) instead of paper scale.
    - `report`: where to write the report (default `out/REPRODUCTION.md`).
    - `rerun`: simulate again even where results are stored.
    - `simulate_missing`: `False` writes figures and a (partial) report from what is stored.
    - `progress`: progress bars of the runs; `log`: where the progress lines go.

    **Example:**

    ```python
    from jaxslip._reproduce import reproduce
    reproduce("reproduction-quick", quick=True)
    ```
    """
    start = time.perf_counter()
    if simulate_missing:
        run_jobs(out, quick=quick, rerun=rerun, progress=progress, log=log)
    stored = Stored(out, quick)
    figures = {}
    data = stored.out / "data"
    if all(is_stored(data, job) for job in stored.jobs.values()):
        figures = draw_figures(out, quick=quick, stored=stored, log=log)
    else:
        log("figures: skipped, some runs are missing")
    path = write_report(out, quick=quick, report=report, stored=stored, figures=figures, log=log)
    log(f"done in {time.perf_counter() - start:.0f} s")
    return path


if __name__ == "__main__":  # background runs: python -m jaxslip._reproduce OUT [--quick]
    import sys

    run_jobs(sys.argv[1], quick="--quick" in sys.argv[2:])
