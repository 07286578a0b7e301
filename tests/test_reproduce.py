"""The reproduction: paper figure functions draw what they are given, the report's numbers come
from the runs, and `jaxslip reproduce --quick` writes every figure and the report."""

import math

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

import jaxslip  # noqa: E402
from jaxslip._events import Events  # noqa: E402
from jaxslip._paper import _plots as paper  # noqa: E402
from jaxslip._paper import _report as report  # noqa: E402
from jaxslip._paper._curve import Curve, shape  # noqa: E402
from jaxslip._paper._magnitude_statistics import b_value, mu_0  # noqa: E402
from jaxslip._paper._time_statistics import quiet_after_big  # noqa: E402


@pytest.fixture(scope="module")
def small_run():
    """12 blocks, 2 cycles of the Fig. 2 set with positions kept."""
    return jaxslip.simulate(
        jaxslip.Params.fig2(),
        jaxslip.Chain(n_blocks=12),
        cycles=2.0,
        burn_cycles=2.0,
        seed=3,
        save_positions=True,
    )


def _close(figure):
    import matplotlib.pyplot as plt

    plt.close(figure)


def test_block_displacements_draw_one_line_per_block(small_run):
    x, dt, v = small_run.positions, small_run.plan.dt, 0.015
    figure = paper.plot_block_displacements(x, dt=dt, v=v, blocks=[2, 3, 4, 5])
    ax = figure.axes[0]
    lines = ax.get_lines()
    assert len(lines) == 4
    np.testing.assert_allclose(lines[0].get_xdata(), dt * np.arange(x.shape[0]))
    np.testing.assert_allclose(lines[1].get_ydata(), x[:, 3])
    assert ax.get_xlim() == pytest.approx((0.0, dt * (x.shape[0] - 1)))
    assert "x_i(t)" in ax.get_ylabel() and "time" in ax.get_xlabel()
    _close(figure)


def test_cumulative_displacement_lines_and_values(small_run):
    x, dt, v = small_run.positions, small_run.plan.dt, 0.015
    figure = paper.plot_cumulative_displacement(x, dt=dt, v=v, every=500)
    lines = figure.axes[0].get_lines()
    assert len(lines) == len(range(0, x.shape[0], 500))
    np.testing.assert_allclose(lines[0].get_ydata(), 0.0)  # measured from the first row
    expected = v * 500 * dt + x[500] - x[0]
    np.testing.assert_allclose(lines[1].get_ydata(), expected)
    np.testing.assert_allclose(lines[1].get_xdata(), np.arange(1, 13))
    assert "hat x" in figure.axes[0].get_ylabel()
    _close(figure)


def test_velocity_map_shows_clipped_velocities(small_run):
    x, dt, v = small_run.positions, small_run.plan.dt, 0.015
    figure = paper.plot_velocity_map(x, dt=dt, v=v, floor=0.1)
    mesh = figure.axes[0].collections[0]
    values = np.asarray(mesh.get_array()).reshape(x.shape[1], x.shape[0] - 1)
    expected = np.log10(np.clip(np.diff(x, axis=0) / dt / v, 0.1, None)).T
    np.testing.assert_allclose(values, expected)
    assert values.min() >= -1.0
    assert "block" in figure.axes[0].get_ylabel()
    _close(figure)


def test_magnitude_time_window(small_run):
    events = small_run.events
    figure = paper.plot_magnitude_time(events, cycle_steps=5000, cycles=(0.0, 1.0))
    ax = figure.axes[0]
    points = ax.get_lines()[0]
    inside = events.step_start / 5000 < 1.0
    np.testing.assert_allclose(np.sort(points.get_ydata()), np.sort(events.mu[inside]))
    assert ax.get_xlim() == (0.0, 1.0)
    assert "mu" in ax.get_ylabel()
    _close(figure)


def test_distribution_comparison_plots_ln_p_of_each_curve(rng):
    curves = {"a": rng.exponential(1.0, 3000) - 6.0, "b": rng.exponential(0.5, 2000) - 6.0}
    figure = paper.plot_distribution_comparison(curves, bin_width=0.5, fit=False)
    lines = figure.axes[0].get_lines()
    assert len(lines) == 2
    dist = jaxslip.magnitude_distribution(curves["b"], bin_width=0.5)
    keep = dist.counts > 0
    np.testing.assert_allclose(lines[1].get_xdata(), dist.centers[keep])
    np.testing.assert_allclose(lines[1].get_ydata(), dist.log_density[keep])
    assert lines[0].get_markerfacecolor() != "none" and lines[1].get_markerfacecolor() == "none"
    _close(figure)


# ---------------------------------------------------------------------------------------------
# Report numbers from synthetic runs


def _synthetic_curve(rng, b, label="standard", realizations=6, cycles=40, per_cycle=60):
    """Small events with P ~ exp(-b mu) above mu = -6.5 and a large-event peak near 2.5, each
    cycle starting with small events and ending with a big one followed by a quiet gap."""
    events, groups = [], []
    cycle = 5000
    for g in range(realizations):
        for c in range(cycles):
            mu = -6.5 + rng.exponential(1.0 / b, per_cycle)
            mu = mu[mu < -0.5]
            start = c * cycle + np.sort(rng.integers(0, cycle // 2, mu.size))
            mu = np.append(mu, rng.normal(2.5, 0.15))
            start = np.append(start, c * cycle + cycle // 2 + 100)
            events.append((mu, start))
            groups.append(np.full(mu.size, g))
    mu = np.concatenate([e[0] for e in events])
    start = np.concatenate([e[1] for e in events])
    order = np.lexsort((start, np.concatenate(groups)))
    n = mu.size
    ev = Events(
        moment=np.exp(mu[order]),
        step_start=start[order],
        duration=np.full(n, 5),
        first_block=np.zeros(n),
        last_block=np.zeros(n),
        n_blocks=np.ones(n),
        n_points=np.full(n, 4),
    )
    return Curve(
        label=label,
        events=ev,
        group=np.concatenate(groups)[order],
        n_groups=realizations,
        cycle_steps=cycle,
        cycles=cycles,
        params={},
    )


# Measured over 1000 seeds (python -m benchmarks.accuracy.monte_carlo_rates --only synthetic_b):
# the bootstrap over 6 realizations understates b's error (12.5 % of the 95 % intervals miss
# b = 1, and some intervals are 7 of their own errors off), so b is checked against its measured
# spread over seeds instead: sd 0.023, all 1000 within 0.077 of 1, so 0.08 (3.5 sd: about 5e-4
# of the seeds fail), and b = 0.9 fails; the interval only for being informative (widths up to
# 0.19 over the seeds).
B_TOLERANCE = 0.08
WIDTH_BOUND = 0.25


def test_b_and_shape_recover_synthetic_values(rng):
    curve = _synthetic_curve(rng, b=1.0)
    value = b_value(curve)
    assert abs(value.value - 1.0) < B_TOLERANCE and 0 < value.hi - value.lo < WIDTH_BOUND
    s = shape(curve.mu)
    # The peak: the bin of the large events' N(2.5, 0.15) (2.375 or 2.625, half a bin off 2.5);
    # mu_0: inside the construction's empty gap between the small events' cut at -0.5 and the
    # peak's lower end (2.5 - 3 x 0.15): measured -0.125 in every one of 1000 seeds.
    assert s.peak == pytest.approx(2.5, abs=0.13) and -0.5 < s.mu_0 < 2.05
    gap, after = quiet_after_big(curve)
    # Each cycle's longest gap runs from the end of its big event (step 2605 of 5000) to the
    # next cycle's first small event: at least 0.479 cycles, 0.483..0.486 over 1000 seeds.
    assert 0.479 <= gap.value < 0.49
    assert after.value == pytest.approx(39 / 40)  # the last cycle has no event after its big one


def test_report_rows_follow_the_runs(rng):
    steep = report.claim_rows({"standard": _synthetic_curve(rng, b=1.0)})
    flat = report.claim_rows({"standard": _synthetic_curve(rng, b=0.4)})
    first_steep, first_flat = steep[0], flat[0]
    assert first_steep.topic == "b at the standard set"
    assert first_steep.verdict == report.REPRODUCED and first_flat.verdict == report.NOT
    b_steep = float(first_steep.measured.split("b = ")[1].split()[0])
    b_flat = float(first_flat.measured.split("b = ")[1].split()[0])
    assert b_steep == pytest.approx(1.0, abs=0.1) and b_flat == pytest.approx(0.4, abs=0.1)
    # claims whose runs are absent are marked, not invented
    by_topic = {row.topic: row for row in steep}
    assert by_topic["b at k=320, gamma=5 (stronger dissipation)"].verdict == report.MISSING
    assert by_topic["big events periodic"].verdict == report.REPRODUCED
    assert "1.00" in by_topic["big events periodic"].measured
    text = report.render_claims(steep)
    assert f"{b_steep:.2f}" in text and "not measured" in text


def test_trend_claim_compares_the_two_curves(rng):
    curves = {
        "standard": _synthetic_curve(rng, b=1.0),
        "k320_gamma5": _synthetic_curve(rng, b=0.65, label="k320_gamma5"),
    }
    row = report.claim_rows(curves)[1]
    assert row.verdict == report.REPRODUCED
    curves["k320_gamma5"] = _synthetic_curve(rng, b=1.4, label="k320_gamma5")
    row = report.claim_rows(curves)[1]
    assert row.verdict == report.NOT and "opposite" in row.explanation
    assert math.isfinite(mu_0(curves["standard"]).value)


# ---------------------------------------------------------------------------------------------
# End to end


def test_reproduce_quick_writes_figures_and_report(tmp_path, capsys, monkeypatch):
    import jaxslip._paper._jobs as jobs_module
    from jaxslip._cli import main
    from jaxslip._paper._figures import FIGURES
    from jaxslip._paper._jobs import paper_jobs

    out = tmp_path / "repro"
    assert (
        main(
            [
                "reproduce",
                "--out",
                str(out),
                "--quick",
                "--quiet",
                "--report",
                str(tmp_path / "REPORT.md"),
            ]
        )
        == 0
    )
    for name in FIGURES:
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
    text = (tmp_path / "REPORT.md").read_text()
    assert "quick mode" in text and "**not measured**" not in text
    saved = jaxslip.load_run(out / "data" / "fig5a.npz")
    assert "| fig5a | standard, k320_gamma5 | 50 |" in text
    assert f"| {len(saved.events)} |" in text  # the runs table counts the stored events
    assert text.count("\n| ") >= len(report.CLAIMS) + len(paper_jobs(True))
    # the literal reading of the free ends: its runs, its row of the sensitivity study, and what
    # it changes in the claims on b and mu_0 and on free against periodic ends
    assert "| sens_literal | standard_literal, k320_gamma5_literal | 50 | free-literal |" in text
    assert "### free ends read literally (x_0 = x_1)" in text
    assert "| free ends read literally (x_0 = x_1) | " in text  # the conventions side by side
    claims = text.split("## Claims")[1].split("## Conventions")[0]
    assert claims.count("With the free ends read literally") == 3
    assert claims.count("Against free ends read literally") == 2
    capsys.readouterr()
    # a second call reuses every stored run: it simulates nothing and says so for each job
    simulated = []
    monkeypatch.setattr(
        jobs_module, "run_job", lambda job, data, progress=False: simulated.append(job.name) or 0.0
    )
    assert main(["reproduce", "--out", str(out), "--quick", "--quiet"]) == 0
    err = capsys.readouterr().err
    names = [job.name for job in paper_jobs(True)]
    assert simulated == [] and err.count(": stored (") == len(names), err
    # --rerun simulates every job again, stored or not
    assert main(["reproduce", "--out", str(out), "--quick", "--quiet", "--rerun"]) == 0
    assert simulated == names and ": stored (" not in capsys.readouterr().err
    # --no-simulate does not even look
    assert main(["reproduce", "--out", str(out), "--quick", "--quiet", "--no-simulate"]) == 0
    assert "stored" not in capsys.readouterr().err and simulated == names


def test_reproduce_refuses_contradictory_flags(tmp_path, capsys):
    from jaxslip._cli import main

    assert main(["reproduce", "--out", str(tmp_path), "--rerun", "--no-simulate"]) == 2
    assert "contradict" in capsys.readouterr().err
