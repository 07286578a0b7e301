"""The model's reach (`jaxslip.ModelReach`) and the fit's diagnosis (`jaxslip.describe_fit`),
checked on histograms and fits whose answer is known: exponential magnitudes of a known b, a
two-branch density with a known crossover, residuals of a known shape, a parameter at its bound;
and `jaxslip fit` refusing a catalog's curve that the shipped scan says the model cannot reach,
before any step."""

import math

import numpy as np
import pytest

import jaxslip
from jaxslip._catalogs._reach import _branch, curve_slope, window_slopes
from jaxslip._catalogs._reach_scan import SCANNED, histogram_edges
from jaxslip._cli import main


def _reach_of(b_values, realizations=4, n=20000, seed=0):
    """A ModelReach whose points hold exponential magnitudes above -8 with the given b."""
    rng = np.random.default_rng(seed)
    edges = histogram_edges()
    counts = np.zeros((len(b_values), realizations, edges.size - 1), np.int64)
    for i, b in enumerate(b_values):
        for r in range(realizations):
            mu = -8.0 + rng.exponential(1 / b, n)
            counts[i, r] = np.histogram(mu, bins=edges)[0]
    params = {name: np.full(len(b_values), 1.0 + i) for i, name in enumerate(SCANNED)}
    params["k"] = np.arange(1.0, len(b_values) + 1.0)
    return jaxslip.ModelReach(
        counts=counts,
        edges=edges,
        params=params,
        boundary=np.array(["free"] * len(b_values)),
        status=np.array(["ok"] * len(b_values)),
        meta={"N": 50, "realizations": realizations, "cycles": 1.0},
    )


def test_reach_recovers_known_exponents_with_honest_errors():
    reach = _reach_of([0.3, 0.6])
    found = reach.b_range(width=3.0)
    # every window of a pure exponential has its b, but the highest (lowest) of about 50 noisy
    # windows sits about 2 errors above (below) it: the reach is the range of the estimates,
    # widened by their noise (conservative for the refusal). 4 errors bound that.
    assert 0.6 - 2 * found.highest_stderr < found.highest < 0.6 + 4 * found.highest_stderr
    assert 0.3 - 4 * found.lowest_stderr < found.lowest < 0.3 + 2 * found.lowest_stderr
    assert found.highest_at["k"] == 2.0 and found.lowest_at["k"] == 1.0
    # the error of a window's b from 500-3000 events: 2-8 % of b (its Poisson error, the floor
    # under the rough bootstrap over 4 realizations)
    assert 0.01 < found.highest_stderr < 0.06
    assert found.outside(1.0, 0.02) == "above"
    assert found.outside(0.5, 0.02) is None
    assert found.outside(0.1, 0.02) == "below"
    # a box that excludes the steep point leaves only the shallow one (its highest window is
    # again the truth plus the noise of the most extreme of many windows)
    shallow = reach.b_range(width=3.0, box={"k": (0.5, 1.5)})
    assert shallow.points == 1 and shallow.highest < 0.3 + 4 * shallow.highest_stderr < 0.6


def test_branch_ends_at_the_crossover():
    # density falling as exp(-0.4 mu) from -6, then a peak of large events at 2.5
    centres = 0.5 * (histogram_edges()[1:] + histogram_edges()[:-1])
    rng = np.random.default_rng(1)
    small = -6.0 + rng.exponential(1 / 0.4, 50000)
    small = small[small < 3.0]
    large = rng.normal(2.5, 0.1, 3000)
    pooled = np.histogram(np.concatenate([small, large]), bins=histogram_edges())[0]
    mode, mu0 = _branch(pooled, centres)
    assert -6.3 < mode < -5.5
    # the minimum of density between the branch (falling) and the peak (rising from ~2.2)
    assert 1.0 < mu0 < 2.3
    starts, b, _ = window_slopes(pooled, centres, 4.0)
    assert starts.max() + 4.0 <= mu0 + 0.1  # every window inside the branch
    assert np.median(b) == pytest.approx(0.4, abs=0.05)


def test_curve_slope_is_the_weighted_line():
    mu = np.array([0.0, 0.5, 1.0, 1.5, 2.0])
    y = 1.0 - 0.8 * mu
    b, se, width = curve_slope(mu, y, np.full(5, 0.1))
    assert b == pytest.approx(0.8) and width == pytest.approx(2.5)
    # the textbook error of a slope: sigma / sqrt(sum (x - mean)^2)
    assert se == pytest.approx(0.1 / math.sqrt(np.sum((mu - mu.mean()) ** 2)))


class _Fit:
    """A FitResult-like object with one curve target (what describe_fit reads)."""

    def __init__(self, model, target, offset=0.0, mu_events=None, params=None, bounds=None):
        self.targets = (
            jaxslip.TargetFit(
                target=target,
                settings={},
                offset=offset,
                fitted_value=np.asarray(model),
                fitted_value_stderr=np.zeros(len(model)),
                initial_value=np.asarray(model),
                fitted_mu=np.zeros(0) if mu_events is None else mu_events,
                chi2=0.0,
                n_points=len(model),
                points_inside=len(model),
            ),
        )
        self.params = params or {}
        self.bounds = bounds or {}


def test_describe_fit_sees_a_bend_and_a_bound():
    mu = np.linspace(0.0, 5.0, 21)
    line = -0.9 * mu
    target = jaxslip.CurveTarget(mu=mu, log_density=line, sigma=np.full(21, 0.05), name="cat")
    # the model bends up at both ends (a parabola through the line's middle), 10 sigma deep
    model = line + 0.5 * ((mu - 2.5) / 2.5) ** 2 - 0.17
    lines = jaxslip.describe_fit(
        _Fit(
            model,
            target,
            params={"k": 2000.0, "gamma": 3.0},
            bounds={"k": (10, 2000), "gamma": (0.2, 20)},
        )
    )
    text = " ".join(lines)
    assert "bends up" in text and "change sign" in text
    assert (
        "k = 2000 sits at the upper bound" in text and "gamma" not in text.split("bound")[0][-40:]
    )
    # residuals that are noise alone: no bend, no runs, no bound
    rng = np.random.default_rng(3)
    quiet = jaxslip.describe_fit(
        _Fit(line + rng.normal(0, 0.05, 21), target, params={"k": 300.0}, bounds={"k": (10, 2000)})
    )
    assert len(quiet) == 1 and quiet[0].startswith("cat: largest residual")


def test_describe_fit_finds_the_large_event_peak_inside_the_window():
    mu = np.linspace(0.0, 5.0, 11)
    target = jaxslip.CurveTarget(mu=mu, log_density=-mu, sigma=np.full(11, 0.1), name="cat")
    rng = np.random.default_rng(4)
    events = np.concatenate([-6.0 + rng.exponential(2.5, 20000), rng.normal(2.7, 0.05, 2000)])
    events = events[events < 3.2]
    lines = jaxslip.describe_fit(_Fit(-mu, target, offset=1.0, mu_events=events))
    peak = [line for line in lines if "system-spanning" in line]
    # the model's peak at 2.7, moved by the offset 1.0: at 3.7, inside [-0.25, 5.25]
    assert peak and "inside its window" in peak[0]
    assert float(peak[0].split("mu = ")[1].split(" ")[0]) == pytest.approx(3.7, abs=0.1)


def test_fit_refuses_a_curve_out_of_reach_before_any_step(tmp_path, capsys):
    # a catalog curve with b_mu = 3 (b = 4.5 at c = 1.5): beyond any b of the shipped scan
    mu = 30.0 + 0.345 * np.arange(10)
    path = jaxslip.write_target_curve(
        tmp_path / "steep.csv",
        mu,
        -3.0 * (mu - 30.0),
        np.full(10, 0.05),
        comments=["bin_width: 0.345"],
    )
    argv = [
        "fit",
        "--target",
        str(path),
        "--magnitude-offset",
        "free",
        "--normalized-over",
        "observed",
        "--params",
        "k,gamma",
        "--out",
        str(tmp_path / "fit.json"),
        "--quiet",
    ]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert (
        "reach:" in captured.out and "the model's b_mu over a window of width 3.45" in captured.out
    )
    err = captured.err
    assert err.startswith("jaxslip: error:") and "lies above what the model reaches" in err
    assert "no step was spent" in err and "--force" in err and err.count("\n") == 1
    assert not (tmp_path / "fit.json").exists()


def test_fit_at_another_chain_length_shows_the_reach_without_refusing(
    tmp_path, capsys, monkeypatch
):
    # The same curve, far above the reach of the shipped scan (N = 50), fitted at N = 8: the
    # reach of one length does not bound another's, so it is printed with a note and the fit
    # goes on to its first runs (stopped there: nothing is simulated here).
    import jaxslip._fit

    class FirstRuns(Exception):
        pass

    def first_runs(*args, **kwargs):
        raise FirstRuns

    monkeypatch.setattr(jaxslip._fit, "prepare_ensembles", first_runs)
    mu = 30.0 + 0.345 * np.arange(10)
    path = jaxslip.write_target_curve(
        tmp_path / "steep.csv", mu, -3.0 * (mu - 30.0), np.full(10, 0.05),
        comments=["bin_width: 0.345"],
    )  # fmt: skip
    argv = ["fit", "--target", str(path), "--magnitude-offset", "free", "--normalized-over",
            "observed", "--params", "k,gamma", "--N", "8", "--out", str(tmp_path / "fit.json")]  # fmt: skip
    with pytest.raises(FirstRuns):
        main(argv)
    out = capsys.readouterr().out
    assert "the scan is at N = 50, the fit at N = 8" in out and "not checked" in out
    assert "the target's b would lie above it" in out
