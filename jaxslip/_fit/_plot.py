r"""Plots of a fit: every target against the fitted model and the loss history (`plot_fit`);
the loss profiles (`plot_fit_profile`).

Matplotlib is imported here (and in `_plotting.py`) only, and only when a plot is drawn.

- Curve targets, in the curve's own magnitude units: the target ln P(mu) with its sigma, the
  model's smoothed ln P at the initial and at the fitted parameters (with the fitted curve's
  sampling error), and the fitted run's histogram, shifted by the offset and normalized as the
  comparison is (all events, or those in the observed range).
- b targets: the estimated b at every step with its error, and the target line.
- Last panel: the loss (chi^2) at every step.

The loss profiles: Delta chi^2 along each fitted parameter (`_profile.py`) with its error bars
(the model's own sampling noise), the parabola the curvature error predicts and the line
Delta chi^2 = 1 (one standard deviation).
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from .._plotting import LOG_P_LABEL, MU_LABEL, _pyplot, save_figure
from .._statistics import magnitude_distribution
from ._comparison import OFFSET_NAME
from ._profile import FitProfile
from ._result import FitResult, TargetFit
from ._targets import CurveTarget, describe_settings


@runtime_checkable
class _WithB(Protocol):
    """A target with a b (`jaxslip.BTarget`, or any other with the attribute)."""

    b: float


def _describe(result: FitResult) -> str:
    parts = []
    for n, v in result.params.items():
        se = result.stderr[n]
        name = "c" if n == OFFSET_NAME else n
        parts.append(
            f"{name} = {v:.4g} +/- {se:.2g}"
            if math.isfinite(se)
            else f"{name} = {v:.4g} (undetermined)"
        )
    return ", ".join(parts)


def _draw_curve(ax, fit: TargetFit, result: FitResult, init_label: str):
    target = fit.target
    assert isinstance(target, CurveTarget)  # plot_fit draws the curve targets here
    mu = np.asarray(target.mu)
    offset = fit.offset or 0.0
    ax.errorbar(
        mu,
        target.log_density,
        yerr=target.sigmas,
        fmt="o",
        color="k",
        markersize=4,
        label="target",
        zorder=3,
    )
    ax.plot(mu, np.asarray(fit.initial_value), "--", color="0.5", label=init_label)
    value = np.asarray(fit.fitted_value)
    err = np.asarray(fit.fitted_value_stderr)
    ax.plot(mu, value, "-", color="C3", linewidth=1.8, label="model at fit")
    ax.fill_between(mu, value - err, value + err, color="C3", alpha=0.2)
    if fit.fitted_mu.size:
        shifted = np.asarray(fit.fitted_mu) + offset
        dist = magnitude_distribution(shifted, bin_width=target.bin_width)
        observed = target.normalization.range_for(target.mu, target.bin_width)
        shift = 0.0
        if observed is not None:  # normalize by the events in the observed range
            seen = np.sum((shifted >= observed[0]) & (shifted <= observed[1]))
            shift = math.log(shifted.size / seen) if seen else math.nan
        filled = dist.counts > 0
        ax.plot(
            dist.centers[filled],
            dist.log_density[filled] + shift,
            ".",
            color="C3",
            alpha=0.5,
            label=f"fitted run's histogram ({fit.fitted_mu.size} events)",
        )
    shown = np.concatenate([np.asarray(target.log_density), value])
    shown = shown[np.isfinite(shown)]
    if shown.size:  # the initial curve may lie far off: frame the target and the fit
        ax.set_ylim(shown.min() - 1.0, shown.max() + 0.5)
        ax.set_xlim(mu.min() - 1.0, mu.max() + 1.0)
    unit = "" if fit.offset in (None, 0.0) else f" (the curve's unit: model + {offset:.3g})"
    ax.set_xlabel(MU_LABEL + unit)
    ax.set_ylabel(LOG_P_LABEL + f" ({target.normalization.label})")


def _draw_b(ax, fit: TargetFit, index: int, result: FitResult):
    target = fit.target
    assert isinstance(target, _WithB)  # plot_fit draws the targets with a b here
    steps = np.arange(len(result.history))
    values = np.array([np.ravel(h["values"][index])[0] for h in result.history], float)
    errors = np.array([np.ravel(h["value_stderr"][index])[0] for h in result.history], float)
    ax.errorbar(steps, values, yerr=errors, fmt="o-", markersize=3, label="estimated b")
    ax.axhline(target.b, color="k", linestyle="--", label=f"target b = {target.b:g}")
    b_fit = float(np.ravel(fit.fitted_value)[0])
    ax.axhline(
        b_fit,
        color="C3",
        linestyle=":",
        label=f"b at fit = {b_fit:.3f} +/- {float(np.ravel(fit.fitted_value_stderr)[0]):.3f}",
    )
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("b (natural-log magnitude)")


def plot_fit(result: FitResult, *, title: str | None = None):
    """Every target against the fitted model, and the loss history (last panel).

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
    n = len(result.targets) + 1
    columns = min(n, 3)
    rows = math.ceil(n / columns)
    figure, axes = plt.subplots(
        rows, columns, figsize=(5.5 * columns, 4.4 * rows), layout="constrained", squeeze=False
    )
    axes = axes.ravel()
    init = ", ".join(f"{'c' if k == OFFSET_NAME else k} = {v:.4g}" for k, v in result.init.items())
    for index, (ax, fit) in enumerate(zip(axes, result.targets)):
        if isinstance(fit.target, CurveTarget):
            _draw_curve(ax, fit, result, "model at init" + (f": {init}" if init else ""))
        elif result.history and hasattr(fit.target, "b"):
            _draw_b(ax, fit, index, result)
        label = fit.target.label
        if fit.settings and describe_settings(tuple(fit.settings.items())) not in label:
            label += f" at {describe_settings(tuple(fit.settings.items()))}"
        ax.set_title(f"{label}\nchi2 = {fit.chi2:.1f} for {fit.n_points} points", fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small")
    ax = axes[len(result.targets)]
    losses = np.asarray(result.loss_history, float)
    ax.plot(np.arange(losses.size), losses, "o-", markersize=3)
    if losses.size and np.all(losses[np.isfinite(losses)] > 0):
        ax.set_yscale("log")
    ax.set_xlabel("optimizer step")
    ax.set_ylabel("loss (chi2)")
    ax.grid(True, alpha=0.3)
    ax.set_title("loss history", fontsize="medium")
    for extra in axes[n:]:
        extra.set_visible(False)
    figure.suptitle(title if title else f"fit: {_describe(result)}", fontsize="medium")
    return figure


__all__ = ["plot_fit", "save_figure"]


def plot_fit_profile(profile: FitProfile, *, truth: dict | None = None, title: str | None = None):
    """One panel per fitted parameter: Delta chi^2 along the profile and the slice, the
    curvature's parabola `((p - p_hat) / stderr)^2`, and Delta chi^2 = 1.

    **Arguments:** `profile`: a `jaxslip.FitProfile`; `truth`: optional `{name: value}` to mark
    (a synthetic test); `title`.

    **Returns:** the matplotlib `Figure`.

    **Example:**

    ```python
    figure = jaxslip.plot_fit_profile(jaxslip.profile_fit(result))
    ```
    """
    plt = _pyplot()
    n = len(profile.profiles)
    figure, axes = plt.subplots(1, n, figsize=(4.4 * n, 3.8), layout="constrained", squeeze=False)
    for ax, p in zip(axes[0], profile.profiles):
        label = "magnitude offset c" if p.name == OFFSET_NAME else p.name
        if p.profile is not None:
            ax.errorbar(
                p.grid,
                p.profile,
                yerr=p.profile_error,
                fmt="o-",
                color="C0",
                capsize=2,
                label="profile (others re-fitted)",
            )
        ax.errorbar(
            p.grid,
            p.slice,
            yerr=p.slice_error,
            fmt="s--",
            color="C1",
            markersize=4,
            capsize=2,
            alpha=0.8,
            label="slice (others at the fit)",
        )
        if math.isfinite(p.stderr) and p.stderr > 0:
            fine = np.linspace(p.grid[0], p.grid[-1], 200)
            if p.name == OFFSET_NAME:
                parabola = ((fine - p.centre) / p.stderr) ** 2
            else:  # the error is of theta; the profile is in ln theta
                parabola = (np.log(fine / p.centre) * p.fitted / p.stderr) ** 2
            ax.plot(fine, parabola, ":", color="k", label=f"curvature: +/- {p.stderr:.2g}")
        ax.axhline(1.0, color="0.5", linewidth=0.8)
        ax.axvline(p.fitted, color="C3", linewidth=0.8, label=f"fit {p.fitted:.4g}")
        if truth and p.name in truth:
            ax.axvline(truth[p.name], color="g", linestyle="--", label=f"truth {truth[p.name]:g}")
        note = (
            "flat: not determined"
            if p.flat
            else (
                f"profile: +/- {p.profile_stderr:.2g}"
                if math.isfinite(p.profile_stderr)
                else "profile not convex"
            )
        )
        ax.set_title(f"{label}: {note}", fontsize="medium")
        ax.set_xlabel(label)
        ax.set_ylabel(r"$\Delta\chi^2$")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small")
    figure.suptitle(
        title or f"loss profiles (chi2 at the fit {profile.chi2:.1f})", fontsize="medium"
    )
    return figure
