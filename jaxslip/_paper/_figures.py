"""The paper's figures, drawn from the stored runs of the reproduction (`draw_figures`) with the
figure functions of `_plots.py`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from .._plotting import save_figure
from . import _plots as paper
from ._jobs import STANDARD, Job, Stored, _run_note
from ._plots import format_params


def _title(params: dict, extra: str = "") -> str:
    text = format_params(params, ("s1", "s2", "k", "d", "v", "gamma"))
    return text + (f"\n{extra}" if extra else "")


def _params_of(job: Job, index: int = 0) -> dict:
    return {**STANDARD, **job.param_sets[index]}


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


def draw_figures(
    out: str | Path,
    *,
    quick: bool = False,
    stored: Stored | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Path]:
    """Draw every figure of `FIGURES` from the stored runs into `out/figures`."""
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
    shown = (
        f"{span:g} cycle(s) after {jobs['fig2_positions'].burn_cycles:g} burn-in cycles, "
        "realization 0"
    )
    save(
        "fig2a",
        paper.plot_block_displacements(
            window(x, dt, v, span),
            dt=dt,
            v=v,
            blocks=range(10, 30),
            title="Fig. 2(a) " + _title(fig2, f"blocks 11-30 of N=50; {shown}"),
        ),
    )
    save(
        "fig2b",
        paper.plot_cumulative_displacement(
            window(x, dt, v, span),
            dt=dt,
            v=v,
            title="Fig. 2(b) " + _title(fig2, f"all 50 blocks; {shown}"),
        ),
    )
    save(
        "fig3",
        paper.plot_velocity_map(
            window(x, dt, v, span), dt=dt, v=v, title="Fig. 3 " + _title(fig2, shown)
        ),
    )
    events, member, saved = stored.events("fig2")
    first = events.select(member == 0)
    save(
        "fig4",
        paper.plot_magnitude_time(
            first,
            cycle_steps=saved.cycle_steps,
            cycles=(0.0, min(6.0, jobs["fig2_stats"].cycles)),
            title="Fig. 4 "
            + _title(
                fig2,
                "realization 0 of the Fig. 2 set's statistics run, first 6 cycles after burn-in",
            ),
        ),
    )

    def compare(name, labels, legend, title):
        curves = {text: stored.mu(label) for label, text in zip(labels, legend)}
        save(name, paper.plot_distribution_comparison(curves, title=title))

    std = _run_note(jobs["fig5a"])
    compare(
        "fig5a",
        ("standard", "k320_gamma5"),
        ("standard ($k$=250, $\\gamma$=3)", "$k$=320, $\\gamma$=5"),
        "Fig. 5(a) " + _title(STANDARD, std),
    )
    compare(
        "fig5b",
        ("s1_30", "standard", "s1_90"),
        ("$s_1$=30", "$s_1$=60 (standard)", "$s_1$=90"),
        "Fig. 5(b) standard set, $s_1$ varied\n" + std,
    )
    x, dt, v = positions("fig6_positions")
    save(
        "fig6",
        paper.plot_cumulative_displacement(
            window(x, dt, v, span),
            dt=dt,
            v=v,
            title="Fig. 6 " + _title(_params_of(jobs["fig6_positions"]), f"all 50 blocks; {shown}"),
        ),
    )
    compare(
        "fig7a",
        ("s2_100",),
        ("$s_2$=100",),
        "Fig. 7(a) " + _title(_params_of(jobs["fig7_8"], 0), std),
    )
    events, member, saved = stored.events("s2_100")
    save(
        "fig7b",
        paper.plot_magnitude_time(
            events.select(member == 0),
            cycle_steps=saved.cycle_steps,
            cycles=(0.0, min(6.0, jobs["fig7_8"].cycles)),
            title="Fig. 7(b) "
            + _title(_params_of(jobs["fig7_8"], 0), "realization 0, first 6 cycles after burn-in"),
        ),
    )
    x, dt, v = positions("fig7_positions")
    save(
        "fig7c",
        paper.plot_velocity_map(
            window(x, dt, v, span),
            dt=dt,
            v=v,
            title="Fig. 7(c) " + _title(_params_of(jobs["fig7_positions"]), shown),
        ),
    )
    compare(
        "fig8",
        ("gamma7", "k800"),
        ("(a) $\\gamma$=7", "(b) $k$=800"),
        "Fig. 8 standard set except as marked\n" + std,
    )
    compare(
        "fig9",
        ("dxmin_1.5", "standard", "dxmin_2.5"),
        ("$\\Delta x_{min}$=1.5 v dt", "2.0 v dt", "2.5 v dt"),
        "Fig. 9 standard set, threshold varied\n" + std.replace(", dx_min=2 v dt", ""),
    )
    compare(
        "fig10",
        ("v_0.03", "standard", "v_0.005"),
        ("$v$=0.03", "$v$=0.015 (standard)", "$v$=0.005"),
        "Fig. 10 standard set, pulling speed varied\n"
        + std.replace("dt=0.0002/v", "dt=0.0002/v (per v)"),
    )
    return written
