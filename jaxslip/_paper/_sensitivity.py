"""Sensitivity of b and mu_0 to the conventions the paper leaves open.

Conventions: the time step (0.0002/v, the project's reading (docs/conventions.md), or 0.015, the reading of "one time unit
in the figure is 67 time steps"), 4- or 8-connectivity of the event lattice, the sampling interval
of the event lattice (every step, or every 10 or 67 steps), the reading of the free ends (the
missing neighbour of an end block one spacing away, `jaxslip.Free()`, or Eq. 5 read literally,
x_0 = x_1 and x_{N+1} = x_N, `jaxslip.FreeLiteral()`, which pulls each end block inward by s1),
the fit window, the bin width of the least-squares fit, least squares or maximum likelihood. Each
convention is applied to the standard set and to k=320, gamma=5, so that both the paper's values
(b about 1 and 0.65) and its trend (b smaller at stronger dissipation) can be checked.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from ._curve import Curve, Value
from ._magnitude_statistics import (
    b_value,
    default_window,
    hinge_mu_0,
    local_slopes,
    mu_0,
    quantization,
    steepest_fall,
)

DEFAULT_CONVENTION = "dt = 0.0002/v, 4-connectivity (default)"
LITERAL_ENDS = "free ends read literally (x_0 = x_1)"
# convention -> (standard-set curve, k=320 gamma=5 curve)
RUN_CONVENTIONS = {
    DEFAULT_CONVENTION: ("standard", "k320_gamma5"),
    "dt = 0.015": ("standard_dt0.015", "k320_gamma5_dt0.015"),
    "8-connectivity": ("standard_conn8", "k320_gamma5_conn8"),
    "event lattice every 10 steps": ("standard_sample10", "k320_gamma5_sample10"),
    "event lattice every 67 steps": ("standard_sample67", "k320_gamma5_sample67"),
    LITERAL_ENDS: ("standard_literal", "k320_gamma5_literal"),
}
WINDOWS = {
    "mode to -1 (default)": None,
    "[-6.5, -1]": (-6.5, -1.0),
    "[-5.5, -1]": (-5.5, -1.0),
    "[-5.4, -0.4]": (-5.4, -0.4),
    "[-5.5, -3]": (-5.5, -3.0),
    "[-4, -1]": (-4.0, -1.0),
    "[-3, -1]": (-3.0, -1.0),
    "[-2, 0]": (-2.0, 0.0),
}
ESTIMATORS = {
    "ML": ("maximum_likelihood", 0.25),
    "LS, bins 0.1": ("least_squares", 0.1),
    "LS, bins 0.25": ("least_squares", 0.25),
    "LS, bins 0.5": ("least_squares", 0.5),
}
LOCAL_CENTERS = tuple(np.arange(-6.0, 0.01, 0.5))
DEFAULT_WINDOW, DEFAULT_ESTIMATOR = "mode to -1 (default)", "ML"
PAPER_B = (1.0, 0.65)
TOLERANCE = 0.15


@dataclasses.dataclass(frozen=True)
class Entry:
    convention: str
    window: str
    estimator: str
    b_standard: Value
    b_dissipative: Value

    @property
    def difference(self) -> Value:
        return self.b_dissipative - self.b_standard

    @property
    def matches_paper(self) -> bool:
        """Both b values within the tolerance of the paper's, and b smaller at k=320, gamma=5."""
        return (
            self.b_standard.overlaps(PAPER_B[0] - TOLERANCE, PAPER_B[0] + TOLERANCE)
            and self.b_dissipative.overlaps(PAPER_B[1] - TOLERANCE, PAPER_B[1] + TOLERANCE)
            and self.difference.hi < 0
        )

    @property
    def trend_as_paper(self) -> bool:
        return self.difference.hi < 0


@dataclasses.dataclass(frozen=True)
class Sensitivity:
    entries: list[Entry]
    mu_0: dict[str, tuple[Value, ...]]  # convention -> (min, fall, hinge) x (std, diss)
    local: dict[str, list[Value]]  # curve label -> local slopes at LOCAL_CENTERS
    quantization: dict[str, dict]
    windows: dict[str, tuple[float, float]]  # convention -> default window of the standard set
    smallest: dict[str, float]  # convention -> smallest mu of the standard set

    @property
    def matching(self) -> list[Entry]:
        return [e for e in self.entries if e.matches_paper]


def _window(curve: Curve, window):
    """The window, or None when it starts more than half a unit below the small-event mode (in
    the comb of the smallest clusters and the region thinned by the threshold)."""
    if window is None:
        return default_window(curve)
    mode = curve.shape.mode
    return window if math.isfinite(mode) and window[0] >= mode - 0.5 else None


def sensitivity(curves: Mapping[str, Curve]) -> Sensitivity:
    """Every combination of run convention x window x estimator whose curves are present."""
    entries, mu0, windows, smallest = [], {}, {}, {}
    for convention, (std_label, diss_label) in RUN_CONVENTIONS.items():
        if std_label not in curves or diss_label not in curves:
            continue
        std, diss = curves[std_label], curves[diss_label]
        windows[convention] = default_window(std)
        smallest[convention] = float(std.mu.min()) if std.mu.size else math.nan
        mu0[convention] = tuple(
            f(curve) for f in (mu_0, steepest_fall, hinge_mu_0) for curve in (std, diss)
        )
        for window_name, window in WINDOWS.items():
            for estimator, (method, bins) in ESTIMATORS.items():
                values = [
                    Value(math.nan)
                    if _window(curve, window) is None
                    else b_value(
                        curve, window=_window(curve, window), method=method, bin_width=bins
                    )
                    for curve in (std, diss)
                ]
                entries.append(Entry(convention, window_name, estimator, *values))
    local = {
        label: local_slopes(curves[label], LOCAL_CENTERS)
        for label in ("standard", "k320_gamma5")
        if label in curves
    }
    quant = {label: quantization(curves[label]) for label in ("standard",) if label in curves}
    return Sensitivity(entries, mu0, local, quant, windows, smallest)


def b_explanation(result: Sensitivity, curve: Curve) -> str:
    """Why b at the standard set is not about 1, from the measurements."""
    parts = []
    if "standard" in result.local:
        slopes = result.local["standard"]
        start = result.quantization.get("standard", {}).get("mode", -6.0) + 0.5
        usable = [
            (c, s)
            for c, s in zip(LOCAL_CENTERS, slopes)
            if start <= c <= -1.5 and math.isfinite(s.value)
        ]
        low = min(usable, key=lambda x: x[1].value)
        high = max(usable, key=lambda x: x[1].value)
        steep = [f"{c:.1f}" for c, s in zip(LOCAL_CENTERS, slopes) if s.value >= 0.85]
        parts.append(
            f"ln P is not a straight line below mu_0: the local slope (ML over unit windows) "
            f"runs from {low[1].value:.2f} (at mu = {low[0]:.1f}) to {high[1].value:.2f} (at "
            f"{high[0]:.1f}) between mu = {start:.1f} and -1.5, and reaches 0.85 or more only "
            f"at window centres {', '.join(steep) if steep else 'none'} (the steep fall just "
            "below the large-event floor)."
        )
    if "standard" in result.quantization:
        q = result.quantization["standard"]
        parts.append(
            f"Below the mode ({q['mode']:.2f}) P is incomplete and discrete: single lattice "
            f"points (mu between {q['mu_min']:.2f} = ln(2 v dt) and {q['mu_max_single_point']:.2f})"
            f" are {100 * q['fraction_single_point']:.1f}% of the events and clusters of at most 3 "
            f"points {100 * q['fraction_le_3_points']:.1f}%, so fits start at the mode."
        )
    if result.entries:
        values = [e.b_standard.value for e in result.entries if math.isfinite(e.b_standard.value)]
        near_one = [
            e
            for e in result.entries
            if e.b_standard.overlaps(PAPER_B[0] - TOLERANCE, PAPER_B[0] + TOLERANCE)
        ]
        text = (
            f"Over {len(result.entries)} combinations of time step, connectivity, event "
            f"lattice, reading of the free ends, window and estimator b at the standard set "
            f"ranges from {min(values):.2f} to {max(values):.2f}"
        )
        if near_one:
            text += f"; it is near 1 only for the windows {sorted({e.window for e in near_one})}"
        parts.append(text + " (see the sensitivity study).")
    return " ".join(parts)


def default_fit(result: Sensitivity, convention: str) -> Entry | None:
    """The entry of a run convention with the default window and maximum likelihood."""
    return next(
        (
            e
            for e in result.entries
            if e.convention == convention
            and e.window == DEFAULT_WINDOW
            and e.estimator == DEFAULT_ESTIMATOR
        ),
        None,
    )


def convention_shifts(result: Sensitivity) -> list[tuple[str, Entry, Value, Value]]:
    """Per run convention with both curves: its default fit and the shift of b from the
    default convention's at each set, `(convention, entry, shift standard, shift k=320)`."""
    reference = default_fit(result, DEFAULT_CONVENTION)
    if reference is None:
        return []
    out = []
    for convention in dict.fromkeys(e.convention for e in result.entries):
        entry = default_fit(result, convention)
        if entry is not None:
            out.append(
                (
                    convention,
                    entry,
                    entry.b_standard - reference.b_standard,
                    entry.b_dissipative - reference.b_dissipative,
                )
            )
    return out


def literal_ends_text(result: Sensitivity) -> str:
    """What reading the free ends literally changes in b (default window and estimator), or ""
    when its runs are missing."""
    literal, reference = default_fit(result, LITERAL_ENDS), default_fit(result, DEFAULT_CONVENTION)
    if literal is None or reference is None:
        return ""
    shift_std = literal.b_standard - reference.b_standard
    shift_diss = literal.b_dissipative - reference.b_dissipative
    trend = (
        "higher at k=320, gamma=5"
        if literal.difference.lo > 0
        else "lower at k=320, gamma=5, as in the paper"
        if literal.difference.hi < 0
        else "not distinguishable between the two sets"
    )
    near_paper = literal.b_standard.overlaps(PAPER_B[0] - TOLERANCE, PAPER_B[0] + TOLERANCE)
    text = (
        f"With the free ends read literally (Eq. 5 with x_0 = x_1 and x_{{N+1}} = x_N, "
        f"`jaxslip.FreeLiteral()`: each end block pulled inward by s1) b is "
        f"{literal.b_standard.format()} at the standard set and "
        f"{literal.b_dissipative.format()} at k=320, gamma=5 (shifts "
        f"{shift_std.format()} and {shift_diss.format()} from the natural-length ends); b "
        f"stays {trend} (difference {literal.difference.format()}) and "
        f"{'comes within' if near_paper else 'stays outside'} {TOLERANCE} of the paper's 1 "
        "at the standard set."
    )
    entries = [
        e
        for e in result.entries
        if e.convention == LITERAL_ENDS and math.isfinite(e.difference.value)
    ]
    falling = [e for e in entries if e.trend_as_paper]
    if falling:
        b_std = [e.b_standard.value for e in falling]
        b_diss = [e.b_dissipative.value for e in falling]
        text += (
            f" Across windows and estimators b is significantly smaller at k=320, gamma=5 in "
            f"{len(falling)} of {len(entries)} combinations of window and estimator "
            f"(windows {', '.join(dict.fromkeys(e.window for e in falling))}), with b from "
            f"{min(b_std):.2f} to {max(b_std):.2f} at the standard set and from "
            f"{min(b_diss):.2f} to {max(b_diss):.2f} at k=320, gamma=5 (the paper: 1 and "
            "0.65)."
        )
    if LITERAL_ENDS in result.mu_0 and DEFAULT_CONVENTION in result.mu_0:
        moved, default = result.mu_0[LITERAL_ENDS], result.mu_0[DEFAULT_CONVENTION]
        text += (
            f" The crossover mu_0 (minimum of ln P) moves from {default[0].format()} to "
            f"{moved[0].format()} at the standard set and from {default[1].format()} to "
            f"{moved[1].format()} at k=320, gamma=5."
        )
    return text


def trend_explanation(result: Sensitivity) -> str:
    entries = [e for e in result.entries if math.isfinite(e.difference.value)]
    if not entries:
        return ""
    significant = [e for e in entries if e.trend_as_paper]
    negative = [e for e in entries if e.difference.value < 0]
    text = (
        f"Of {len(entries)} combinations of conventions with both fits, "
        f"{len(significant)} give b significantly smaller at k=320, gamma=5 than at the "
        f"standard set (95% interval of the difference below 0)"
    )
    if significant:
        text += f" ({'; '.join(f'{e.convention}, {e.window}, {e.estimator}' for e in significant)})"
    return text + (
        f"; {len(negative)} have a negative difference at all, and "
        f"{sum(e.difference.lo > 0 for e in entries)} a significantly positive one."
    )


def render(result: Sensitivity) -> str:
    """Markdown section of the sensitivity study."""
    lines = ["## Sensitivity study: b and mu_0 under the conventions the paper leaves open", ""]
    if not result.entries:
        return "\n".join(lines + ["Not measured: the sensitivity runs are missing.", ""])
    lines += [
        "b (natural log) at the standard set and at k=320, gamma=5, with 95% intervals over "
        "realizations, and their difference (the paper: 1 and 0.65, difference -0.35). "
        "ML = maximum likelihood for an exponential truncated to the window; LS = least squares "
        "on ln P of the histogram. The default window runs from the small-event mode to "
        "mu = -1 ("
        + "; ".join(f"{k}: [{w[0]:.2f}, {w[1]:.2f}]" for k, w in result.windows.items())
        + "). n/a: the window "
        "starts more than 0.5 below the curve's small-event mode (where P is a comb of the "
        "smallest clusters and thinned by the threshold), or the curve has no small-event "
        "range below mu = -2. Smallest event at the standard set (ln of the threshold on the "
        "event lattice): " + "; ".join(f"{k}: {v:.2f}" for k, v in result.smallest.items()) + ".",
        "",
    ]
    shifts = convention_shifts(result)
    if shifts:
        lines += [
            "### The run conventions side by side",
            "",
            (
                f"b by {DEFAULT_ESTIMATOR} over each curve's default window (mode to -1), and "
                f"its shift from the default convention ({DEFAULT_CONVENTION}) at each set: "
                "how much each reading of the runs moves b (the tables below vary the window "
                "and the estimator too). The intervals of shifts and differences are "
                "quadrature sums, conservative: the runs share their potentials."
            ),
            "",
            (
                "| convention | b standard | b k=320, gamma=5 | difference | shift of b, "
                "standard | shift of b, k=320 gamma=5 |"
            ),
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for convention, e, shift_std, shift_diss in shifts:
            shift = (
                "(reference) | (reference)"
                if convention == DEFAULT_CONVENTION
                else f"{shift_std.format()} | {shift_diss.format()}"
            )
            lines.append(
                f"| {convention} | {e.b_standard.format()} | "
                f"{e.b_dissipative.format()} | {e.difference.format()} | {shift} |"
            )
        literal = literal_ends_text(result)
        lines += ["", *([literal, ""] if literal else [])]
    for convention in dict.fromkeys(e.convention for e in result.entries):
        lines += [
            f"### {convention}",
            "",
            "| window | estimator | b standard | b k=320, gamma=5 | difference |",
            "| --- | --- | --- | --- | --- |",
        ]
        for e in result.entries:
            if e.convention == convention:
                lines.append(
                    f"| {e.window} | {e.estimator} | {e.b_standard.format()} | "
                    f"{e.b_dissipative.format()} | {e.difference.format()} |"
                )
        lines.append("")
    lines += [
        "### mu_0 under each convention",
        "",
        (
            "Three readings of the crossover: the minimum of ln P below the large-event peak "
            "(the report's mu_0), the steepest fall of ln P between the small-event mode and "
            "that minimum, and the two-segment fit of `jaxslip.summarize`."
        ),
        "",
        (
            "| convention | minimum, standard | minimum, k=320 gamma=5 | steepest fall, "
            "standard | steepest fall, k=320 gamma=5 | two-segment, standard | two-segment, "
            "k=320 gamma=5 |"
        ),
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for convention, values in result.mu_0.items():
        lines.append(f"| {convention} | " + " | ".join(v.format() for v in values) + " |")
    lines.append("")
    if result.local:
        lines += [
            "### Local slope of ln P",
            "",
            (
                "ML slope over [c - 0.5, c + 0.5] at window centre c: where P(mu) is steep "
                "and where it is flat."
            ),
            "",
            "| c | " + " | ".join(result.local) + " |",
            "| --- |" + " --- |" * len(result.local),
        ]
        for index, center in enumerate(LOCAL_CENTERS):
            lines.append(
                f"| {center:.1f} | "
                + " | ".join(values[index].format() for values in result.local.values())
                + " |"
            )
        lines.append("")
    matching = result.matching
    lines += ["### Conclusion", ""]
    if matching:
        lines.append(
            "These conventions reproduce both of the paper's b values and its trend: "
            + "; ".join(f"{e.convention}, window {e.window}, {e.estimator}" for e in matching)
            + "."
        )
    else:
        best = min(
            result.entries,
            key=lambda e: (
                abs(e.b_standard.value - PAPER_B[0]) + abs(e.b_dissipative.value - PAPER_B[1])
            ),
        )
        lines.append(
            "No combination reproduces the paper's b values (about 1 and 0.65 within "
            f"{TOLERANCE}) together with its trend. The closest, {best.convention}, window "
            f"{best.window}, {best.estimator}, gives {best.b_standard.format()} and "
            f"{best.b_dissipative.format()}. " + trend_explanation(result)
        )
    lines.append("")
    return "\n".join(lines)
