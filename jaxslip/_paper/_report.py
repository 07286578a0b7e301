"""The reproduction report: the table of claims (`claim_rows`, `render_claims`), the conventions
and verdict rules, the table of runs, and the Markdown file (`write_report`), every number
measured from the stored runs."""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path

from . import _sensitivity as sens
from ._claims import CLAIMS
from ._curve import BIG_MU, SMALL_MU, Curve
from ._figures import FIGURES
from ._jobs import Job, Stored, _run_note, _stored_spec, is_stored
from ._time_statistics import velocity_claims
from ._verdicts import (
    B_TOLERANCE,
    MISSING,
    MU0_TOLERANCE,
    NOT,
    PARTLY,
    PERIOD_TOLERANCE,
    REPRODUCED,
    RISE_TOLERANCE,
    SAME_B,
    SAME_MU0,
    Row,
)


def claim_rows(curves: Mapping[str, Curve], context: dict | None = None) -> list[Row]:
    """One `Row` per claim; a claim whose runs are missing gets the verdict "not measured".

    `context` may hold `velocities` and `velocities_s2` (from `velocity_claims`) and the
    explanation texts `b_explanation`, `trend_explanation` (from `sensitivity`)."""
    context = {"b_explanation": "", "trend_explanation": "", **(context or {})}
    rows = []
    for function in CLAIMS:
        try:
            measured, verdict, *explanation = function(curves, context)
        except KeyError as missing:
            rows.append(
                Row(
                    function.topic,
                    function.paper,
                    "",
                    MISSING,
                    f"the run of curve {missing} is not available",
                )
            )
            continue
        rows.append(
            Row(
                function.topic,
                function.paper,
                measured,
                verdict,
                explanation[0] if explanation else "",
            )
        )
    return rows


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_claims(rows: list[Row]) -> str:
    counts = {v: sum(r.verdict == v for r in rows) for v in (REPRODUCED, PARTLY, NOT, MISSING)}
    tally = (
        f"{counts[REPRODUCED]} reproduced, {counts[PARTLY]} partly, {counts[NOT]} not "
        f"reproduced, {counts[MISSING]} not measured. Intervals are 95% over independent "
        "realizations."
    )
    lines = [
        "## Claims",
        "",
        tally,
        "",
        "| # | claim | the paper | our measurement | verdict | explanation |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for number, row in enumerate(rows, 1):
        lines.append(
            f"| {number} | {_cell(row.topic)} | {_cell(row.paper)} | "
            f"{_cell(row.measured)} | **{row.verdict}** | {_cell(row.explanation)} |"
        )
    return "\n".join(lines + [""])


CONVENTIONS_TEXT = f"""## Conventions and verdict rules

- **b** is the natural-log slope of ln P = a - b mu (seismology's log10 b is 1.5 x this b), fitted
  by maximum likelihood for an exponential truncated to the window from the small-event mode to
  mu = -1, the paper's mu_0; least squares on the histogram is quoted beside it. The mode is the
  most populated bin (of 0.25) with mu < 0 above the comb of the smallest clusters (mu > min(mu) +
  ln 4: below, P(mu) is a comb of clusters of 1-4 lattice points and thinned by the threshold).
- **mu_0** is the minimum of ln P (counts in bins of 0.25, smoothed over 3 bins) between the
  small-event mode and the large-event peak (the most populated bin with mu > 0): where the
  paper's decreasing small-event part turns into its increasing large-event part. **b'** is the
  least-squares slope of ln P from mu_0 to that peak (the paper's "very rough linear fit from mu_0
  to the peak"), positive when P rises.
- **Intervals**: b, mu_0 and b' +/- 1.96 bootstrap standard errors, resampling whole
  realizations (200 resamples); per-realization statistics: mean +/- t(0.975, R - 1) standard
  errors over the R realizations. A difference of two curves gets the quadrature sum of their
  half-widths (conservative: the curves share their potentials). "(no spread)": every resample
  or realization gave the same value (a statistic on a grid: bins of 0.25, lags of whole cycles),
  so the spread is no error bar; "(no interval)": there is none (one realization, or a fit that
  gave no error).
- **Verdicts**: reproduced when our interval meets the paper's value +/- {B_TOLERANCE} (b),
  {MU0_TOLERANCE} (mu_0), {RISE_TOLERANCE} (b'), {PERIOD_TOLERANCE} cycles (period); partly within
  twice that, or when one of two parts of a claim holds; "unchanged" means the interval of the
  difference meets +/- {SAME_B} (b) or +/- {SAME_MU0} (mu_0). Big events: mu > {BIG_MU:g}; small
  events: mu < {SMALL_MU:g}.
"""


def build_curves(stored: Stored) -> dict:
    """`Curve` of every stored distribution curve, by label (missing runs are left out)."""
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
    job = stored.jobs[job_name]
    if not is_stored(stored.out / "data", job):
        return None
    return velocity_claims(
        (
            saved.positions,
            float(saved.meta["dt"]),
            float(saved.meta["params"]["v"]),
            float(saved.meta["threshold_factor"]),
        )
        for saved in stored.runs(job_name)
    )


def runs_table(stored: Stored) -> tuple[str, float]:
    """Markdown table of the jobs (stored or missing) and their total wall time."""
    data = stored.out / "data"
    lines = [
        (
            "| job | curves | N | ends | initial | realizations x cycles (burn-in) | dt | "
            "dx_min | connectivity | events | wall time |"
        ),
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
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
            f"{dt} | {threshold} | {job.connectivity} | {events} | {wall} |"
        )
    return "\n".join(lines), total


def _method_text(jobs: dict[str, Job]) -> str:
    """How the runs were made, from the job specifications."""
    base, positions = jobs["fig5a"], jobs["fig2_positions"]
    n100, n150 = jobs["size_n100"], jobs["size_n150"]
    return (
        f"How the runs were made: N = {base.n_blocks} blocks at rest at x_i = i with free ends "
        "unless stated, read at natural length (the missing neighbour of an end block one "
        "spacing away, x_0 = x_1 - 1 and x_{N+1} = x_N + 1, so the ends exert no force at rest; "
        "Eq. 5 read literally, x_0 = x_1, pulls each end block inward by s1 and is a convention "
        "of the sensitivity study, `free-literal` in the table of runs); RK4 with the paper's "
        "step dt = 0.0002/v (5000 steps per loading cycle 1/v, "
        f"the project's reading of the paper, docs/conventions.md); dx_min = {base.threshold_factor:g} v dt on the "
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
        "not by overlaying its plots."
    )


def write_report(
    out: str | Path,
    *,
    quick: bool = False,
    report: str | Path | None = None,
    stored: Stored | None = None,
    figures: dict | None = None,
    log: Callable[[str], None] = print,
) -> Path:
    """Measure every claim from the stored runs and write the Markdown report."""
    from importlib.metadata import PackageNotFoundError, version

    stored = Stored(out, quick) if stored is None else stored
    path = Path(report) if report is not None else stored.out / "REPRODUCTION.md"
    log("report: measuring curves")
    curves = build_curves(stored)
    result = sens.sensitivity(curves)
    context = {
        "velocities": velocity_data(stored, "fig2_positions"),
        "velocities_s2": velocity_data(stored, "fig7_positions"),
        "trend_explanation": sens.trend_explanation(result),
    }
    if "standard" in curves:
        context["b_explanation"] = sens.b_explanation(result, curves["standard"])
    rows = claim_rows(curves, context)
    table, total = runs_table(stored)
    missing = [job.name for job in stored.jobs.values() if not is_stored(stored.out / "data", job)]
    figures = figures or {}
    try:
        package = version("jaxslip")
    except PackageNotFoundError:  # source tree without installation
        package = "unknown"
    scale = "quick mode: a few cycles per curve, NOT paper scale" if quick else "paper scale"
    header = [
        '# Reproduction of "Model of spatiotemporal dynamics of stick-slip motion"',
        "",
        (
            f"Generated by `jaxslip reproduce` ({scale}) from the runs stored in "
            f"`{stored.out / 'data'}`; jaxslip {package}. Every number below is computed from those "
            "runs."
        ),
        "",
    ]
    if missing:
        header += [
            (
                f"**Partial report**: {len(missing)} run(s) missing ({', '.join(missing)}); "
                "their claims are marked 'not measured'."
            ),
            "",
        ]
    figure_lines = [
        "## Figures",
        "",
        (
            "Each figure is drawn by one function of `jaxslip._paper._plots` from the "
            "stored runs (`draw_figures` in `jaxslip._paper._figures`); parameters are "
            "in each title."
        ),
        "",
    ]
    for name, text in FIGURES.items():
        if name in figures:
            relative = Path(os.path.relpath(figures[name], path.parent)).as_posix()
            figure_lines += [
                f"**{name}**: {text} ([{relative}]({relative}))",
                "",
                f"![{name}: {text}]({relative})",
                "",
            ]
        else:
            figure_lines += [f"**{name}**: {text} (not drawn: runs missing)", ""]
    summary = [row.topic for row in rows if row.verdict in (NOT, PARTLY)]
    notes = [
        "## Summary",
        "",
        f"{len(rows)} claims; not or only partly reproduced: " + "; ".join(summary) + ".",
        "",
        _method_text(stored.jobs),
        "",
    ]
    body = [
        *header,
        *notes,
        render_claims(rows),
        CONVENTIONS_TEXT,
        sens.render(result),
        *figure_lines,
        "## Runs",
        "",
        (
            f"Total simulation wall time {total / 60:.1f} min on this machine "
            f"({os.cpu_count()} CPU cores, shared). RK4, float64, chunked streaming event detection "
            "(`jaxslip.simulate`)."
        ),
        "",
        table,
        "",
    ]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(body))
    log(f"report: {path}")
    return path
