r"""Plots of a run: the magnitude distribution ln P(mu) (paper Fig. 5-10 style) and the events'
magnitudes against time (paper Fig. 4); and the helpers every plot of jaxslip shares (`_pyplot`,
`save_figure`, the axis labels), used by the plots each concept owns (`_fit/_plot.py`,
`_scans/_plot.py`, `_paper/_plots.py`). Matplotlib is imported only when a plot is drawn (so
`import jaxslip` stays light).

Every function returns the matplotlib `Figure` and draws into `ax` when one is given.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

from ._statistics import BFit, EventSummary, format_error, magnitude_distribution

DPI = 120
MU_LABEL = r"$\mu = \ln M$"
LOG_P_LABEL = r"$\ln P(\mu)$"
TIME_LABEL = r"time $v t$ (loading cycles)"


def _pyplot():
    """pyplot, on the Agg backend when there is no display and no backend was chosen."""
    import matplotlib

    headless = sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    )
    if headless and "matplotlib.pyplot" not in sys.modules and "MPLBACKEND" not in os.environ:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _axes(ax, figsize):
    if ax is not None:
        return ax.figure, ax
    figure, ax = _pyplot().subplots(figsize=figsize, layout="constrained")
    return figure, ax


def _mu_of(events_or_mu) -> np.ndarray:
    """mu from an `Events`, a `Run`/`SavedRun` (their `.mu`), or an array of magnitudes."""
    mu = getattr(events_or_mu, "mu", events_or_mu)
    mu = np.asarray(mu, float)
    if mu.ndim != 1:
        raise ValueError(f"expected events or a 1-D array of magnitudes mu, got shape {mu.shape}")
    return mu


def _fit_lines(fit) -> list[tuple[BFit, str]]:
    if fit is None:
        return []
    if isinstance(fit, EventSummary):
        return [
            (fit.maximum_likelihood, "maximum likelihood"),
            (fit.least_squares, "least squares"),
        ]
    if isinstance(fit, BFit):
        return [(fit, fit.method.replace("_", " "))]
    raise ValueError(
        f"fit must be a jaxslip.EventSummary or a jaxslip.BFit, got {type(fit).__name__}"
    )


def plot_magnitude_distribution(
    events_or_mu,
    *,
    bin_width: float = 0.25,
    fit=None,
    ax=None,
    label: str | None = None,
    title: str | None = None,
):
    r"""ln P(mu) against mu, one point per non-empty bin, with the fitted b line(s).

    P is normalized as in `jaxslip.magnitude_distribution` (events per unit mu over all events).

    **Arguments:**

    - `events_or_mu`: a `jaxslip.Events`, `Run` or saved run, or a 1-D array of mu.
    - `bin_width`: histogram bin width in mu.
    - `fit`: an `EventSummary` (draws the maximum-likelihood and least-squares lines over the b
      window, and mu_0) or a single `BFit`; `None` draws the points only.
    - `ax`: matplotlib axes to draw into (default: a new figure).
    - `label`: legend label of the points (default: the number of events).
    - `title`: axes title, e.g. the parameters.

    **Returns:** the matplotlib `Figure`.

    **Example:**

    ```python
    import jaxslip
    run = jaxslip.simulate(chain=jaxslip.Chain(n_blocks=16), cycles=20, burn_cycles=5)
    figure = jaxslip.plot_magnitude_distribution(run, fit=run.summary())
    figure.savefig("pmu.png", dpi=120)
    ```
    """
    mu = _mu_of(events_or_mu)
    lines = _fit_lines(fit)
    figure, ax = _axes(ax, (6.4, 4.6))
    dist = magnitude_distribution(mu, bin_width=bin_width)
    filled = dist.counts > 0
    ax.plot(
        dist.centers[filled],
        dist.log_density[filled],
        "o",
        markersize=4,
        label=label if label is not None else f"{mu.size} events, bins of {bin_width:g}",
    )
    for line, name in lines:
        if not (math.isfinite(line.b) and math.isfinite(line.intercept)):
            continue
        lo, hi = line.window
        x = np.linspace(lo, hi, 50)
        shown = format_error(line.stderr, decimals=2)
        error = f" $\\pm$ {shown}" if shown != "n/a" else " (no error bar)"
        ax.plot(
            x,
            line.intercept - line.b * x,
            "-" if "likelihood" in name else "--",
            linewidth=1.6,
            label=f"{name}: b = {line.b:.2f}{error}",
        )
    # The crossover is drawn only where it is determined: not at an end of its search range, not
    # split between two distant bootstrap modes (the summary's warnings say why).
    cross = fit.crossover if isinstance(fit, EventSummary) else None
    if cross is not None and math.isfinite(cross.mu_0) and not (cross.at_edge or cross.bimodal):
        ax.axvline(
            cross.mu_0,
            color="0.5",
            linestyle=":",
            linewidth=1.0,
            label=f"$\\mu_0$ = {cross.mu_0:.2f}",
        )
    ax.set_xlabel(MU_LABEL)
    ax.set_ylabel(LOG_P_LABEL)
    if title:
        ax.set_title(title, fontsize="medium")
    ax.grid(True, alpha=0.3)
    ax.legend(
        fontsize="small",
        title="b: natural-log magnitude" if lines else None,
        title_fontsize="small",
    )
    return figure


def plot_event_times(
    events, *, cycle_steps: float, ax=None, member: int | None = None, title: str | None = None
):
    r"""Magnitude mu of each event against its start time in loading cycles (paper Fig. 4).

    **Arguments:**

    - `events`: a `jaxslip.Events`, or a `Run` / saved run (then each batch member gets its own
      colour, or only `member` is drawn).
    - `cycle_steps`: integration steps per loading cycle 1/v (`1 / (v dt)`; 5000 by default; a
      saved run's `cycle_steps`).
    - `ax`: matplotlib axes to draw into (default: a new figure).
    - `member`: draw only this batch member (needs a `Run` or saved run).
    - `title`: axes title, e.g. the parameters.

    **Returns:** the matplotlib `Figure`.

    **Example:**

    ```python
    figure = jaxslip.plot_event_times(run.events, cycle_steps=5000)
    ```
    """
    cycle_steps = float(cycle_steps)
    if not (math.isfinite(cycle_steps) and cycle_steps > 0):
        raise ValueError(
            f"cycle_steps={cycle_steps} must be positive: the steps per loading cycle, 1 / (v dt)"
        )
    members = getattr(events, "member", None)
    found = getattr(events, "events", events)
    if member is not None:
        if members is None:
            raise ValueError("member= needs a jaxslip.Run or saved run (Events carry no member)")
        found, members = found.select(members == member), None
    time = np.asarray(found.step_start, float) / cycle_steps
    mu = np.asarray(found.mu, float)
    figure, ax = _axes(ax, (7.2, 4.2))
    groups = [(None, np.ones(mu.size, bool))]
    if members is not None and np.unique(members).size > 1:
        # one parameter set: members are the realizations
        one_set = not np.any(np.asarray(getattr(events, "param_index", members)) != 0)
        word = "realization" if one_set else "member"
        groups = [(f"{word} {int(m)}", members == m) for m in np.unique(members)]
    base = float(np.min(mu)) - 0.5 if mu.size else 0.0
    for name, keep in groups:
        points = ax.plot(time[keep], mu[keep], "o", markersize=2.5, label=name)[0]
        ax.vlines(time[keep], base, mu[keep], colors=points.get_color(), linewidth=0.4, alpha=0.35)
    if mu.size:
        ax.set_ylim(base, float(np.max(mu)) + 0.5)
    ax.set_xlabel(TIME_LABEL)
    ax.set_ylabel(f"magnitude {MU_LABEL}")
    ax.set_title(title if title else f"{mu.size} events", fontsize="medium")
    ax.grid(True, alpha=0.3)
    if len(groups) > 1 and len(groups) <= 10:
        ax.legend(fontsize="small", markerscale=2)
    return figure


def save_figure(figure, path: str | os.PathLike, *, dpi: int = DPI) -> Path:
    """Write a figure as PNG (dpi 120 by default) and release it; returns the path."""
    path = Path(path)
    figure.savefig(path, dpi=dpi)
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(figure)
    return path
