r"""Checking a gradient estimate against the finite-difference reference.

An estimate *passes* for a parameter when it agrees with the reference within the noise of both
(`|z| < 3` with `z = (g - g_ref) / sqrt(se^2 + se_ref^2)`, the two computed from independent
ensembles), has the reference's sign, and has a magnitude ratio `g / g_ref` within [0.5, 2].
Sign and ratio are only defined where the reference is distinguishable from zero: when
`|g_ref| < 2 se_ref` the check is *inconclusive* (reported, never counted as a pass).

Over several independent estimates, `calibration` checks the z-scores two-sided: errors that are
too wide give too few large z (a small sum of z^2), errors that are too small too many.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._estimators._base import GradientEstimate

Z_LIMIT = 3.0
RATIO_RANGE = (0.5, 2.0)
SIGNIFICANT = 2.0


@dataclasses.dataclass(frozen=True)
class GradientCheck:
    """One parameter's comparison of an estimate with the reference (relative units,
    d S / d ln theta).

    **Fields:** `name`; `estimate`, `stderr`; `reference`, `reference_stderr`; `z`; `sign_agrees`;
    `ratio`; `verdict`: "pass", "fail" or "inconclusive"; `reason` (why it failed or is
    inconclusive).
    """

    name: str
    estimate: float
    stderr: float
    reference: float
    reference_stderr: float
    z: float
    sign_agrees: bool
    ratio: float
    verdict: str
    reason: str


def compare_to_reference(
    estimate: GradientEstimate, reference: GradientEstimate
) -> list[GradientCheck]:
    """Per-parameter checks of a scalar statistic's gradient estimate against the reference.

    **Arguments:** two `GradientEstimate`s of the same statistic and parameters, at the same theta
    (from independent ensembles for an honest z).

    **Returns:** a list of `GradientCheck`, one per parameter.
    """
    if estimate.names != reference.names:
        raise ValueError(
            f"the estimates differentiate different parameters: {estimate.names} "
            f"and {reference.names}"
        )
    if not np.allclose(estimate.theta, reference.theta, rtol=1e-9):
        raise ValueError(
            f"the estimates are at different points: {estimate.theta} and {reference.theta}"
        )
    if np.ndim(estimate.gradient) != 1:
        raise ValueError("compare_to_reference checks scalar statistics (gradient of shape (P,))")
    g, se = estimate.relative()
    r, rse = reference.relative()
    checks = []
    for i, name in enumerate(estimate.names):
        denom = math.hypot(float(se[i]), float(rse[i]))
        z = (float(g[i]) - float(r[i])) / denom if denom > 0 else math.inf
        sign = bool(np.sign(g[i]) == np.sign(r[i]))
        ratio = float(g[i] / r[i]) if r[i] != 0 else math.inf
        reasons = []
        if not abs(z) < Z_LIMIT:
            reasons.append(f"|z| = {abs(z):.1f} >= {Z_LIMIT:g}")
        if not abs(r[i]) >= SIGNIFICANT * rse[i]:
            verdict = "inconclusive"
            reasons.append(
                f"reference {float(r[i]):.3g} +/- {float(rse[i]):.2g} is not distinguishable from 0"
            )
            if abs(z) >= Z_LIMIT:
                verdict = "fail"
        else:
            if not sign:
                reasons.append("sign differs")
            if not RATIO_RANGE[0] <= ratio <= RATIO_RANGE[1]:
                reasons.append(
                    f"ratio {ratio:.2f} outside [{RATIO_RANGE[0]:g}, {RATIO_RANGE[1]:g}]"
                )
            verdict = "pass" if not reasons else "fail"
        checks.append(
            GradientCheck(
                name,
                float(g[i]),
                float(se[i]),
                float(r[i]),
                float(rse[i]),
                z,
                sign,
                ratio,
                verdict,
                "; ".join(reasons),
            )
        )
    return checks


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Whether reported standard errors match the scatter they describe, from z-scores that
    should be N(0, 1) if they do.

    **Fields:** `n` (finite z-scores); `rms` (root mean square z: 1 when the errors are right,
    below when they are too wide, above when too small); `chi2` (sum z^2) and `probability` (its
    two-sided probability under chi^2 with n degrees of freedom: small when the errors are too
    wide *or* too small); `inside_1`, `inside_2` (fractions with |z| < 1 and < 2, against 0.683
    and 0.954 for N(0, 1)).
    """

    n: int
    rms: float
    chi2: float
    probability: float
    inside_1: float
    inside_2: float


def calibration(z, dof: int | None = None) -> Calibration:
    """The two-sided calibration check of z-scores (see `Calibration`).

    $$\\chi^2 = \\sum_i z_i^2, \\qquad p = 2 \\min\\big(F_\\nu(\\chi^2),\\, 1 - F_\\nu(\\chi^2)\\big)$$

    with F_nu the chi^2 distribution function with nu degrees of freedom: `dof`, default the
    number of finite z (residuals from a fitted mean have fewer; `rms` is then sqrt(chi^2 / nu)).
    """
    from scipy.stats import chi2 as chi2_distribution

    z = np.asarray(z, float).reshape(-1)
    z = z[np.isfinite(z)]
    n = int(z.size)
    if n == 0:
        return Calibration(0, math.nan, math.nan, math.nan, math.nan, math.nan)
    total = float(np.sum(z**2))
    nu = n if dof is None else int(dof)
    lower, upper = float(chi2_distribution.cdf(total, nu)), float(chi2_distribution.sf(total, nu))
    return Calibration(
        n=n,
        rms=math.sqrt(total / nu),
        chi2=total,
        probability=min(1.0, 2.0 * min(lower, upper)),
        inside_1=float(np.mean(np.abs(z) < 1.0)),
        inside_2=float(np.mean(np.abs(z) < 2.0)),
    )
