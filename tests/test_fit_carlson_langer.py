"""`jaxslip.fit_carlson_langer` on a curve the Carlson-Langer chain made at a known alpha (its own
initial states, a magnitude offset and a detection limit as a lab would have them); and what it
refuses.

The first version of the fit ran every step on the same initial states and stopped short: from
alpha = 2.4 it gave 2.29 +/- 0.088 (3.3 errors from the truth 2.0). On one set of initial states
the loss is a rugged function of alpha (the chaotic chain decorrelates between alphas a tenth
apart: chi^2 16 at 2.4 between 25 at 2.3 and 135 at 2.6 on the fit's 4 x 10 ensemble), so the
fit sat in a local minimum of one sample of the loss. The fit now draws new initial states at
every step and pools the last 4 steps' events (`benchmarks/fits/carlson_langer_recovery.py`,
docs/catalog-study.md).
"""

import pytest

import jaxslip

CHAIN = jaxslip.Chain(n_blocks=16, initial=jaxslip.RandomOffsets(0.002))


# 3.4 CPU-minutes (205 s of CPU on the shared 2-core Zen 3 VM: the truth 8 x 40 plate units at
# N = 16, 8 steps of 3 x 4 runs of 10 plate units, a final run of 16 x 10)
@pytest.mark.slow
def test_alpha_is_recovered_within_its_errors():
    truth = jaxslip.CarlsonLangerParams(alpha=2.0)
    run = jaxslip.simulate(truth, CHAIN, cycles=40, burn_cycles=5, realizations=8, seed=100)
    groups = [run.mu[run.member == r] for r in range(8)]
    # the lab's unit: mu_lab = mu_model + 1; it sees the events above -5 (lab units)
    target = jaxslip.lab_curve(
        groups,
        shift=1.0,
        detection_limit=-5.0,
        bin_width=0.5,
        magnitude_offset=jaxslip.FreeOffset(),
    )
    result = jaxslip.fit_carlson_langer(
        target,
        names=("alpha",),
        init=jaxslip.CarlsonLangerParams(alpha=2.4),
        chain=CHAIN,
        realizations=4,
        cycles=10,
        burn_cycles=5,
        steps=8,
        seed=0,
        progress=False,
    )
    alpha, error = result.params["alpha"], result.total_stderr["alpha"]
    # Within 2 of its reported errors (a right fit fails this 5 % of the time; measured here:
    # 2.029 +/- 0.095, z = 0.30), and the error small enough that the start, 0.4 away, would fail
    # the same check: a fit that stays put or reports a huge error cannot pass.
    assert abs(alpha - 2.0) < 2 * error, (alpha, error)
    assert error < 0.2, error
    offset = result.params["magnitude_offset"]
    offset_error = result.total_stderr["magnitude_offset"]
    # the lab's offset, 1.0 (measured: 1.014 +/- 0.040)
    assert abs(offset - 1.0) < 2 * offset_error, (offset, offset_error)
    # the chain at its fitted alpha describes its own curve (measured: chi^2 20.0 for 16, p 0.22)
    assert result.dof == len(target.mu) - 2
    assert result.chi2_probability > 0.001, (result.chi2, result.dof)


def test_bad_requests_are_refused():
    target = jaxslip.CurveTarget(mu=[-6.0, -5.0, -4.0], log_density=[-1.0, -2.0, -3.0])
    with pytest.raises(ValueError, match="choose from alpha, sigma, l"):
        jaxslip.fit_carlson_langer(target, names=("k",))
    with pytest.raises(TypeError, match="fits curves"):
        jaxslip.fit_carlson_langer(jaxslip.BTarget(b=0.5), names=("alpha",))
    with pytest.raises(ValueError, match="0 < lo < hi"):
        jaxslip.fit_carlson_langer(target, names=("alpha",), bounds={"alpha": (2.0, 1.0)})


def test_cli_refuses_a_parameter_of_the_other_model(tmp_path, capsys):
    from jaxslip._cli import main

    curve = jaxslip.write_target_curve(tmp_path / "c.csv", [-6.0, -5.0, -4.0], [-1.0, -2.0, -3.0])
    argv = ["fit", "--target", str(curve), "--model", "carlson-langer", "--params", "k"]
    assert main([*argv, "--out", str(tmp_path / "f.json")]) == 2
    err = capsys.readouterr().err
    assert "with --model carlson-langer: choose from l, alpha, sigma" in err
    assert err.count("\n") == 1
