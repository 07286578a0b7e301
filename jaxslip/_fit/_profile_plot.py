r"""Plot of a fit's loss profiles: Delta chi^2 along each fitted parameter (`_profile.py`) with
its error bars (the model's own sampling noise), the parabola the curvature error predicts and
the line Delta chi^2 = 1 (one standard deviation).

Matplotlib is imported only when a plot is drawn.
"""

from __future__ import annotations

import math

import numpy as np

from .._plotting import _pyplot
from ._comparison import OFFSET_NAME
from ._profile import FitProfile


def plot_fit_profile(profile: FitProfile, *, truth: dict | None = None,
                     title: str | None = None):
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
    figure, axes = plt.subplots(1, n, figsize=(4.4 * n, 3.8), layout="constrained",
                                squeeze=False)
    for ax, p in zip(axes[0], profile.profiles):
        label = "magnitude offset c" if p.name == OFFSET_NAME else p.name
        if p.profile is not None:
            ax.errorbar(p.grid, p.profile, yerr=p.profile_error, fmt="o-", color="C0",
                        capsize=2, label="profile (others re-fitted)")
        ax.errorbar(p.grid, p.slice, yerr=p.slice_error, fmt="s--", color="C1", markersize=4,
                    capsize=2, alpha=0.8, label="slice (others at the fit)")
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
        note = "flat: not determined" if p.flat else (
            f"profile: +/- {p.profile_stderr:.2g}" if math.isfinite(p.profile_stderr) else
            "profile not convex")
        ax.set_title(f"{label}: {note}", fontsize="medium")
        ax.set_xlabel(label)
        ax.set_ylabel(r"$\Delta\chi^2$")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small")
    figure.suptitle(title or f"loss profiles (chi2 at the fit {profile.chi2:.1f})",
                    fontsize="medium")
    return figure
