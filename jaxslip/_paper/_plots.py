r"""The paper's figures: block displacements (Fig. 2a), equal-time contours of the cumulative
displacement (Fig. 2b, 6), block velocities in position and time (Fig. 3, 7c), magnitudes against
time (Fig. 4, 7b) and ln P(mu) comparisons (Fig. 5, 7a, 8, 9, 10).

Each function draws one figure (or into `ax`) and returns the matplotlib `Figure`. Trajectories
come as `positions` of shape (samples, N): absolute x_i at every step, as kept by
`jaxslip.simulate(..., save_positions=True)`; `dt` is the step between rows. Times are in the
model's time unit (m = 1) and, on a second axis, in loading cycles v t.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .._events import Events
from .._plotting import LOG_P_LABEL, MU_LABEL, _axes, _pyplot, plot_event_times
from .._statistics import fit_b_maximum_likelihood, magnitude_distribution
from ._curve import shape
from ._magnitude_statistics import WINDOW_END

# The paper's markers: filled circles, open circles, stars (Fig. 5, 9, 10), then more.
MARKERS = (("o", True), ("o", False), ("*", True), ("s", False), ("^", True), ("D", False))
_NAMES = {"s1": "s_1", "s2": "s_2", "k": "k", "d": "d", "v": "v", "gamma": r"\gamma"}


def format_params(params: Mapping[str, float], keys: Sequence[str] | None = None) -> str:
    r"""`$s_1$=60, $s_2$=20, ...` for a dict of parameters (all, or `keys` in that order)."""
    keys = [k for k in (keys or _NAMES) if k in params]
    return ", ".join(f"${_NAMES.get(k, k)}$={float(params[k]):g}" for k in keys)


def _positions(positions) -> np.ndarray:
    x = np.asarray(positions, float)
    if x.ndim != 2 or x.shape[0] < 2:
        raise ValueError(f"positions must be (samples >= 2, N) absolute x_i, got shape {x.shape}")
    return x


def _check_step(dt, v=None):
    for name, value in (("dt", dt), ("v", v)):
        if value is not None and not (math.isfinite(float(value)) and float(value) > 0):
            raise ValueError(f"{name}={value} must be a positive number")


def _cycles_axis(ax, v: float):
    """A top axis in loading cycles v t for a bottom axis in time t."""
    top = ax.secondary_xaxis("top", functions=(lambda t: v * t, lambda c: c / v))
    top.set_xlabel(r"loading cycles $v t$", fontsize="small")
    return top


def _block_range(n_blocks: int, blocks) -> np.ndarray:
    if blocks is None:
        return np.arange(n_blocks)
    index = np.asarray(blocks, int)
    if index.ndim != 1 or index.size == 0 or index.min() < 0 or index.max() >= n_blocks:
        raise ValueError(f"blocks must be 0-based indices in 0..{n_blocks - 1}, got {blocks!r}")
    return index


def plot_block_displacements(
    positions,
    *,
    dt: float,
    v: float,
    blocks=None,
    t0: float = 0.0,
    ax=None,
    title: str | None = None,
):
    r"""Displacements `x_i(t)` of chosen blocks against time (paper Fig. 2a).

    One line per block; the equilibrium spacing 1 keeps the lines apart, so sticking shows as flat
    stretches and slips as steps.

    **Arguments:**

    - `positions`: (samples, N) absolute `x_i` at steps of `dt` (`Run.positions`).
    - `dt`: time between rows; `v`: pulling speed (for the cycles axis).
    - `blocks`: 0-based indices of the blocks to draw (default all).
    - `t0`: time of the first row. `ax`, `title`: as usual.

    **Returns:** the `Figure`.
    """
    x = _positions(positions)
    _check_step(dt, v)
    index = _block_range(x.shape[1], blocks)
    t = t0 + dt * np.arange(x.shape[0])
    figure, ax = _axes(ax, (6.4, 5.2))
    colors = _pyplot().cm.viridis(np.linspace(0, 0.9, index.size))
    for color, i in zip(colors, index):
        ax.plot(t, x[:, i], color=color, linewidth=0.9)
    ax.set_xlabel(r"time $t$ (model units; one cycle $1/v$ = %.3g)" % (1.0 / v))
    ax.set_ylabel(r"block position $x_i(t)$ (lattice spacings)")
    ax.set_xlim(t[0], t[-1])
    _cycles_axis(ax, v)
    ax.text(
        0.01,
        0.99,
        f"blocks i = {index[0] + 1}..{index[-1] + 1}",
        transform=ax.transAxes,
        va="top",
        fontsize="small",
    )
    if title:
        ax.set_title(title, fontsize="medium")
    return figure


def cumulative_displacement(positions, *, dt: float, v: float, t0: float = 0.0) -> np.ndarray:
    r"""`x̂_i(t) = v t + x_i(t)` (paper Eq. 11), measured from each block's first position:
    `v (t - t0) + x_i(t) - x_i(t0)`."""
    x = _positions(positions)
    t = dt * np.arange(x.shape[0])
    return v * t[:, None] + x - x[:1]


def plot_cumulative_displacement(
    positions,
    *,
    dt: float,
    v: float,
    every: int | None = None,
    blocks=None,
    ax=None,
    title: str | None = None,
):
    r"""Equal-time contour map of the cumulative displacement x̂_i(t) = v t + x_i(t) (Fig. 2b, 6).

    One line per sampled time t_j (every `every` rows): x̂_i(t_j) against the block i. Where the
    chain sticks, successive lines are a constant `v (every dt)` apart (dense, dark); where it
    slips they separate (white).

    **Arguments:**

    - `positions`: (samples, N) absolute `x_i` at steps of `dt`.
    - `dt`, `v`: time step and pulling speed.
    - `every`: rows between lines (default: 100 lines over the record).
    - `blocks`: 0-based indices of the blocks to draw (default all).
    - `ax`, `title`: as usual.

    **Returns:** the `Figure`.
    """
    x = _positions(positions)
    _check_step(dt, v)
    index = _block_range(x.shape[1], blocks)
    every = max(1, x.shape[0] // 100) if every is None else int(every)
    if every < 1:
        raise ValueError(f"every={every} must be a positive number of rows")
    hat = cumulative_displacement(x, dt=dt, v=v)[::every][:, index]
    figure, ax = _axes(ax, (6.4, 5.2))
    ax.plot(index + 1, hat.T, color="black", linewidth=0.5)
    ax.set_xlabel(r"block $i$ (position along the chain)")
    ax.set_ylabel(r"cumulative displacement $\hat x_i(t) = v t + x_i(t)$ (from $t_0$)")
    ax.set_xlim(index[0] + 1, index[-1] + 1)
    ax.text(
        0.01,
        0.99,
        f"one line every {every * dt:.3g} time units ({every} steps); {hat.shape[0]} lines",
        transform=ax.transAxes,
        va="top",
        fontsize="small",
        bbox={"facecolor": "white", "alpha": 0.8, "linewidth": 0},
    )
    if title:
        ax.set_title(title, fontsize="medium")
    return figure


def block_velocities(positions, *, dt: float) -> np.ndarray:
    """Velocities `(x_i(t_{n+1}) - x_i(t_n)) / dt`, shape (samples - 1, N)."""
    return np.diff(_positions(positions), axis=0) / dt


def plot_velocity_map(
    positions,
    *,
    dt: float,
    v: float,
    t0: float = 0.0,
    floor: float = 0.1,
    ax=None,
    title: str | None = None,
):
    r"""Block velocities `x_i'(t) / v` as a function of position i and time t (Fig. 3, 7c).

    Colour is log10 of the velocity in units of the pulling speed, clipped below at `floor` v
    (sticking blocks barely move; their velocity is noise around zero).

    **Arguments:**

    - `positions`: (samples, N) absolute `x_i` at steps of `dt`.
    - `dt`, `v`: time step and pulling speed; `t0`: time of the first row.
    - `floor`: lowest velocity shown, in units of v.
    - `ax`, `title`: as usual.

    **Returns:** the `Figure`.
    """
    x = _positions(positions)
    _check_step(dt, v)
    ratio = block_velocities(x, dt=dt) / v
    shown = np.log10(np.clip(ratio, floor, None))
    t = t0 + dt * np.arange(x.shape[0])
    figure, ax = _axes(ax, (7.2, 4.6))
    mesh = ax.pcolormesh(
        t,
        np.arange(x.shape[1] + 1) + 0.5,
        shown.T,
        cmap="magma",
        shading="flat",
        rasterized=True,
        vmin=np.log10(floor),
        vmax=max(2.0, float(shown.max())),
    )
    bar = figure.colorbar(mesh, ax=ax)
    bar.set_label(rf"$\log_{{10}}(\dot x_i / v)$ (clipped at {floor:g})")
    ax.set_xlabel(r"time $t$ (model units)")
    ax.set_ylabel(r"block $i$")
    _cycles_axis(ax, v)
    ax.text(
        0.01,
        0.02,
        f"max velocity {ratio.max():.3g} v",
        transform=ax.transAxes,
        fontsize="small",
        color="white",
    )
    if title:
        ax.set_title(title, fontsize="medium")
    return figure


def plot_magnitude_time(
    events: Events,
    *,
    cycle_steps: float,
    cycles: tuple[float, float] | None = None,
    ax=None,
    title: str | None = None,
):
    r"""Magnitude mu of each event against its start time in loading cycles (Fig. 4, 7b).

    **Arguments:**

    - `events`: `jaxslip.Events` of one realization (`Run.events_of(member)`).
    - `cycle_steps`: steps per loading cycle 1/v (`1 / (v dt)`).
    - `cycles`: `(first, last)` window in cycles (default: all).
    - `ax`, `title`: as usual.

    **Returns:** the `Figure`.
    """
    if cycles is not None:
        start = np.asarray(events.step_start, float) / float(cycle_steps)
        events = events.select((start >= cycles[0]) & (start < cycles[1]))
    figure = plot_event_times(events, cycle_steps=cycle_steps, ax=ax, title=title)
    axis = figure.axes[0] if ax is None else ax
    axis.set_xlabel(r"time $v t$ (loading cycles $1/v$, from the end of burn-in)")
    axis.set_ylabel(r"magnitude $\mu = \ln M$ ($M = \sum \Delta x$, lattice spacings)")
    if cycles is not None:
        axis.set_xlim(*cycles)
    return figure


def _fit_lines(mu: np.ndarray):
    """The report's b fit (ML from the small-event mode to -1) and mu_0
    (`_magnitude_statistics.py`)."""
    s = shape(mu)
    line = None
    if math.isfinite(s.mode) and s.mode < WINDOW_END - 1.0:
        fit = fit_b_maximum_likelihood(mu, (s.mode, WINDOW_END), n_bootstrap=0)
        line = fit if math.isfinite(fit.b) else None
    return line, s.mu_0


def plot_distribution_comparison(
    curves: Mapping[str, np.ndarray],
    *,
    bin_width: float = 0.25,
    fit: bool = True,
    markers: Sequence[tuple[str, bool]] | None = None,
    ax=None,
    title: str | None = None,
):
    r"""ln P(mu) of several runs on one axes (Fig. 5a, 5b, 7a, 8, 9, 10).

    P is normalized per curve by all its events (paper Sec. III). With `fit`, each curve gets its
    small-event line `ln P = a - b mu` (maximum likelihood from the most populated small-event bin
    to mu = -1) and its crossover mu_0, the minimum of ln P below the large-event peak (tick at the
    bottom), as in the reproduction report.

    **Arguments:**

    - `curves`: label -> 1-D array of magnitudes mu (e.g. `{"s1=30": mu_30, ...}`).
    - `bin_width`: histogram bin width.
    - `fit`: draw the b lines and mu_0 ticks.
    - `markers`: (marker, filled) per curve (default: the paper's filled circles, open circles,
      stars, ...).
    - `ax`, `title`: as usual.

    **Returns:** the `Figure`.
    """
    markers = list(MARKERS if markers is None else markers)
    if len(markers) < len(curves):
        raise ValueError(f"{len(curves)} curves but only {len(markers)} markers")
    figure, ax = _axes(ax, (6.6, 4.8))
    colors = _pyplot().rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, mu), (marker, filled), color in zip(curves.items(), markers, colors):
        mu = np.asarray(mu, float)
        dist = magnitude_distribution(mu, bin_width=bin_width)
        keep = dist.counts > 0
        text = f"{label} ({mu.size} events)"
        if fit and mu.size:
            line, crossover = _fit_lines(mu)
            if line is not None:
                xs = np.linspace(*line.window, 20)
                ax.plot(xs, line.intercept - line.b * xs, color=color, linewidth=1.2, alpha=0.8)
                text += f", b = {line.b:.2f}"
            if math.isfinite(crossover):
                ax.axvline(crossover, ymax=0.06, color=color, linewidth=2)
        ax.plot(
            dist.centers[keep],
            dist.log_density[keep],
            marker,
            color=color,
            markerfacecolor=color if filled else "none",
            markersize=6 if marker == "*" else 4,
            linestyle="-",
            linewidth=0.4,
            label=text,
        )
    ax.set_xlabel(MU_LABEL + r" ($M = \sum \Delta x$ in lattice spacings)")
    ax.set_ylabel(LOG_P_LABEL + f" (events per unit $\\mu$ / all events; bins of {bin_width:g})")
    ax.grid(True, alpha=0.3)
    ax.legend(
        fontsize="small",
        title=("lines: ML fit ln P = a - b mu; ticks: mu_0" if fit else None),
        title_fontsize="x-small",
    )
    if title:
        ax.set_title(title, fontsize="medium")
    return figure
