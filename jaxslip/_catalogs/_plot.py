"""The plot of a fit to curves: each curve against the model at the fit, and the residuals
z = (target - model) / error below it. Matplotlib is imported when a plot is drawn."""

from __future__ import annotations

import math

import numpy as np


def plot_curve_fit(result, *, title: str | None = None):
    """Both curves and the residuals of every curve target of a `jaxslip.FitResult`.

    **Returns:** the matplotlib figure (two rows per curve: ln P, residual z).
    """
    from .._plotting import LOG_P_LABEL, _pyplot

    plt = _pyplot()
    curves = [t for t in result.targets if hasattr(t.target, "log_density")]
    fig, axes = plt.subplots(
        2,
        len(curves),
        figsize=(6.0 * len(curves), 6.0),
        squeeze=False,
        sharex="col",
        gridspec_kw={"height_ratios": [3, 1.4]},
    )
    for column, target_fit in enumerate(curves):
        target = target_fit.target
        mu = np.asarray(target.mu, float)
        y = np.asarray(target.log_density, float)
        sigma = np.asarray(target.sigmas, float) if target.sigma is not None else np.zeros_like(y)
        model = np.asarray(target_fit.fitted_value, float)
        se = np.nan_to_num(np.asarray(target_fit.fitted_value_stderr, float))
        top, bottom = axes[0, column], axes[1, column]
        top.errorbar(mu, y, yerr=sigma, fmt="o", ms=4, color="k", label="target (catalog)")
        top.plot(mu, model, "-", color="C3", label="model at the fit")
        top.fill_between(mu, model - se, model + se, color="C3", alpha=0.25, lw=0)
        top.set_ylabel(LOG_P_LABEL)
        params = ", ".join(
            f"{'c' if n == 'magnitude_offset' else n} = {v:.4g}" for n, v in result.params.items()
        )
        chi2 = (
            f"chi2 {result.chi2:.1f} / {result.dof} (p = {result.chi2_probability:.2g})"
            if result.dof > 0 and math.isfinite(result.chi2_probability)
            else ""
        )
        top.set_title(title or f"{target.name or 'curve'}: {params}\n{chi2}", fontsize=9)
        top.legend(fontsize=8)
        total = np.sqrt(sigma**2 + se**2)
        z = np.where(total > 0, (y - model) / np.where(total > 0, total, 1.0), np.nan)
        bottom.axhline(0.0, color="0.5", lw=0.8)
        bottom.axhspan(-1, 1, color="0.9")
        bottom.plot(mu, z, "o-", ms=4, color="k")
        bottom.set_ylabel("z = (target - model) / error")
        bottom.set_xlabel("mu = ln M (the target's units)")
    fig.tight_layout()
    return fig
