"""Plots: labelled axes, and the plotted points are the events' data (not just "it draws")."""

import types

import matplotlib
import matplotlib.image
import numpy as np
import pytest

import jaxslip
from jaxslip import _plotting


@pytest.fixture
def events(rng):
    """Synthetic events: mu exponential above -5 (b = 1), starts spread over 4 cycles."""
    n = 600
    mu = rng.exponential(1.0, n) - 5.0
    return jaxslip.Events(
        moment=np.exp(mu),
        step_start=np.sort(rng.integers(0, 20_000, n)),
        duration=np.ones(n),
        first_block=np.zeros(n),
        last_block=np.zeros(n),
        n_blocks=np.ones(n),
        n_points=np.ones(n),
    )


def point_lines(ax):
    return [line for line in ax.get_lines() if line.get_marker() == "o"]


def test_magnitude_distribution_points_are_ln_p(events):
    figure = jaxslip.plot_magnitude_distribution(events, bin_width=0.5)
    ax = figure.axes[0]
    assert ax.get_xlabel() == r"$\mu = \ln M$"
    assert ax.get_ylabel() == r"$\ln P(\mu)$"
    (points,) = point_lines(ax)
    x, y = points.get_xdata(), points.get_ydata()
    dist = jaxslip.magnitude_distribution(events.mu, bin_width=0.5)
    filled = dist.counts > 0
    np.testing.assert_allclose(x, dist.centers[filled])
    np.testing.assert_allclose(y, np.log(dist.counts[filled] / (len(events) * 0.5)))
    # The points cover the events' mu range, to within half a bin.
    assert abs(x.min() - events.mu.min()) <= 0.25 and abs(x.max() - events.mu.max()) <= 0.25
    assert "600 events" in points.get_label()


def test_magnitude_distribution_accepts_an_array_and_draws_into_ax(events):
    plt = _plotting._pyplot()
    figure, (left, right) = plt.subplots(1, 2)
    returned = jaxslip.plot_magnitude_distribution(events.mu, ax=right, label="run A")
    assert returned is figure
    assert len(left.get_lines()) == 0 and point_lines(right)[0].get_label() == "run A"
    plt.close(figure)


def test_fitted_line_spans_the_window_with_slope_minus_b(events):
    fit = jaxslip.fit_b_maximum_likelihood(events.mu, (-5.0, -2.0), n_bootstrap=0)
    figure = jaxslip.plot_magnitude_distribution(events, fit=fit)
    (line,) = [ln for ln in figure.axes[0].get_lines() if ln.get_marker() != "o"]
    x, y = line.get_xdata(), line.get_ydata()
    assert (x.min(), x.max()) == (-5.0, -2.0)
    np.testing.assert_allclose(np.diff(y) / np.diff(x), -fit.b)
    np.testing.assert_allclose(y, fit.intercept - fit.b * x)
    assert f"b = {fit.b:.2f}" in line.get_label()


def test_summary_draws_both_estimators_and_mu_0(events):
    summary = jaxslip.summarize(events.mu, window=(-5.0, -2.5), n_bootstrap=0)
    figure = jaxslip.plot_magnitude_distribution(events, fit=summary, title="k=250, gamma=3")
    ax = figure.axes[0]
    labels = [line.get_label() for line in ax.get_lines()]
    assert any(label.startswith("maximum likelihood: b =") for label in labels)
    assert any(label.startswith("least squares: b =") for label in labels)
    assert ax.get_title() == "k=250, gamma=3"
    assert "natural-log" in ax.get_legend().get_title().get_text()
    with pytest.raises(ValueError, match="EventSummary"):
        jaxslip.plot_magnitude_distribution(events, fit=1.0)


def test_event_times_are_cycles_and_mu(events):
    figure = jaxslip.plot_event_times(events, cycle_steps=5000)
    ax = figure.axes[0]
    assert "loading cycles" in ax.get_xlabel() and r"$\mu = \ln M$" in ax.get_ylabel()
    (points,) = point_lines(ax)
    np.testing.assert_allclose(points.get_xdata(), events.step_start / 5000)
    np.testing.assert_allclose(points.get_ydata(), events.mu)
    low, high = ax.get_ylim()
    assert low < events.mu.min() and high > events.mu.max()
    with pytest.raises(ValueError, match="cycle_steps"):
        jaxslip.plot_event_times(events, cycle_steps=0)
    with pytest.raises(ValueError, match="member"):
        jaxslip.plot_event_times(events, cycle_steps=5000, member=0)


def test_event_times_by_realization(events):
    member = np.arange(len(events)) % 2
    run = types.SimpleNamespace(events=events, member=member, param_index=np.zeros_like(member))
    figure = jaxslip.plot_event_times(run, cycle_steps=5000)
    lines = point_lines(figure.axes[0])
    assert [line.get_label() for line in lines] == ["realization 0", "realization 1"]
    np.testing.assert_allclose(lines[1].get_ydata(), events.mu[member == 1])
    one = jaxslip.plot_event_times(run, cycle_steps=5000, member=1)
    np.testing.assert_allclose(point_lines(one.axes[0])[0].get_ydata(), events.mu[member == 1])


def test_png_at_dpi_120(events, tmp_path):
    figure = jaxslip.plot_event_times(events, cycle_steps=5000)
    width, height = figure.get_size_inches()
    path = _plotting.save_figure(figure, tmp_path / "events.png")
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (round(height * 120), round(width * 120))


def test_legend_never_shows_a_zero_error_and_mu_0_only_where_determined(events):
    import dataclasses

    fit = jaxslip.fit_b_maximum_likelihood(events.mu, (-5.0, -2.0), n_bootstrap=0)

    def label_of(f):
        figure = jaxslip.plot_magnitude_distribution(events, fit=f)
        (line,) = [ln for ln in figure.axes[0].get_lines() if ln.get_marker() != "o"]
        return line.get_label()

    # An error that two decimals would round to 0.00 keeps its digits; none says so in words.
    assert label_of(dataclasses.replace(fit, stderr=0.0041)).endswith("$\\pm$ 0.0041")
    assert label_of(dataclasses.replace(fit, stderr=float("nan"))).endswith("(no error bar)")
    assert "0.00" not in label_of(dataclasses.replace(fit, stderr=0.0))

    summary = jaxslip.summarize(events.mu, window=(-5.0, -2.5), n_bootstrap=0)

    def has_mu_0(s):
        figure = jaxslip.plot_magnitude_distribution(events, fit=s)
        return any(ln.get_label().startswith("$\\mu_0$") for ln in figure.axes[0].get_lines())

    cross = dataclasses.replace(summary.crossover, mu_0=-3.0, at_edge=False, modes=())
    assert has_mu_0(dataclasses.replace(summary, crossover=cross))
    assert not has_mu_0(
        dataclasses.replace(summary, crossover=dataclasses.replace(cross, at_edge=True))
    )
    assert not has_mu_0(
        dataclasses.replace(
            summary, crossover=dataclasses.replace(cross, modes=((-3.0, 0.6), (1.0, 0.4)))
        )
    )
