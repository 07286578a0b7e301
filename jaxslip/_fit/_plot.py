r"""Plot of a fit: the target against the fitted model, and the loss history.

Matplotlib is imported here (and in `_plotting.py`) only, and only when a plot is drawn.

- Curve targets: the target ln P(mu) (with its sigma), the model's smoothed ln P at the initial and
  at the fitted parameters (with the fitted curve's sampling error), and the fitted run's histogram.
- b targets: the estimated b at every step with its error, and the target line.
- Right panel: the loss at every step.
"""

from __future__ import annotations

import numpy as np

from .._plotting import LOG_P_LABEL, MU_LABEL, _pyplot, save_figure
from .._statistics import magnitude_distribution
from ._fit import FitResult
from ._targets import CurveTarget


def plot_fit(result: FitResult, *, title: str | None = None):
    """Target vs fitted model (left) and loss history (right).

    **Arguments:** `result`: a `jaxslip.FitResult`; `title`: figure title (default: the fitted
    parameters with their errors).

    **Returns:** the matplotlib `Figure`.

    **Example:**

    ```python
    figure = jaxslip.plot_fit(result)
    figure.savefig("fit.png", dpi=120)
    ```
    """
    plt = _pyplot()
    figure, (left, right) = plt.subplots(1, 2, figsize=(11.0, 4.4), layout="constrained")
    target = result.target
    fitted = ", ".join(f"{n} = {v:.4g} +/- {result.stderr[n]:.2g}"
                       for n, v in result.params.items())
    if isinstance(target, CurveTarget):
        mu = np.asarray(target.mu)
        order = np.argsort(mu)
        sigma = None if target.sigma is None else np.asarray(target.sigma)
        left.errorbar(mu, target.log_density, yerr=sigma, fmt="o", color="k", markersize=4,
                      label="target", zorder=3)
        left.plot(mu[order], np.asarray(result.initial_value)[order], "--", color="0.5",
                  label="model at init: " + ", ".join(f"{n} = {v:.4g}"
                                                      for n, v in result.init.items()))
        value = np.asarray(result.fitted_value)[order]
        err = np.asarray(result.fitted_value_stderr)[order]
        left.plot(mu[order], value, "-", color="C3", linewidth=1.8, label="model at fit")
        left.fill_between(mu[order], value - err, value + err, color="C3", alpha=0.2)
        if result.fitted_mu.size:
            dist = magnitude_distribution(result.fitted_mu, bin_width=target.bin_width)
            filled = dist.counts > 0
            left.plot(dist.centers[filled], dist.log_density[filled], ".", color="C3", alpha=0.5,
                      label=f"fitted run's histogram ({result.fitted_mu.size} events)")
        shown = np.concatenate([np.asarray(target.log_density), value])
        shown = shown[np.isfinite(shown)]
        if shown.size:  # the initial curve may lie far off: frame the target and the fit
            left.set_ylim(shown.min() - 1.0, shown.max() + 0.5)
        left.set_xlabel(MU_LABEL)
        left.set_ylabel(LOG_P_LABEL)
    else:
        steps = np.arange(len(result.history))
        values = np.array([h["value"] for h in result.history], float)
        errors = np.array([h["value_stderr"] for h in result.history], float)
        left.errorbar(steps, values, yerr=errors, fmt="o-", markersize=3, label="estimated b")
        left.axhline(target.b, color="k", linestyle="--", label=f"target b = {target.b:g}")
        left.axhline(float(result.fitted_value), color="C3", linestyle=":",
                     label=f"b at fit = {float(result.fitted_value):.3f} +/- "
                           f"{float(result.fitted_value_stderr):.3f}")
        left.set_xlabel("optimizer step")
        left.set_ylabel("b (natural-log magnitude)")
    left.grid(True, alpha=0.3)
    left.legend(fontsize="small")
    left.set_title(target.label, fontsize="medium")
    losses = np.asarray(result.loss_history, float)
    right.plot(np.arange(losses.size), losses, "o-", markersize=3)
    if np.all(losses[np.isfinite(losses)] > 0):
        right.set_yscale("log")
    right.set_xlabel("optimizer step")
    right.set_ylabel("loss")
    right.grid(True, alpha=0.3)
    right.set_title("loss history", fontsize="medium")
    figure.suptitle(title if title else f"fit: {fitted}", fontsize="medium")
    return figure


__all__ = ["plot_fit", "save_figure"]
