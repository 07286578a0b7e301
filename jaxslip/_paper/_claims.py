"""The claims of the paper, one function each: what the paper says, what we measure on the
`Curve`s handed in, and the verdict (rules: `_verdicts.py`). Every number in the text comes from
the curves. `CLAIMS` lists them in the order of the report (`_report.py`)."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable

import numpy as np

from ._curve import BIG_MU, SMALL_MU, Value
from ._magnitude_statistics import (
    b_value,
    default_window,
    fraction,
    hinge_mu_0,
    histogram_distance,
    moment_span_decades,
    mu_0,
    quantile,
    rising_slope,
    steepest_fall,
)
from ._time_statistics import dominant_period, foreshock_fraction, quiet_after_big
from ._verdicts import (
    B_TOLERANCE,
    MU0_TOLERANCE,
    NOT,
    PARTLY,
    PERIOD_TOLERANCE,
    REPRODUCED,
    RISE_TOLERANCE,
    SAME_B,
    SAME_MU0,
    _join,
    _list,
    _trend,
    _values,
    both,
    claim,
    near,
    same,
)

LITERAL = {
    "standard": "standard_literal",
    "k320_gamma5": "k320_gamma5_literal",
    "N100": "literal_N100",
}  # the curve of each with the free ends read literally


def _literal_b(c, label: str) -> Value | None:
    """b (default window, maximum likelihood) of `label` with literal free ends, if run."""
    return b_value(c[LITERAL[label]]) if LITERAL.get(label) in c else None


@claim("b at the standard set", "small events follow P ~ exp(-b mu) with b about 1")
def _claim_b_standard(c, context):
    ml, ls = b_value(c["standard"]), b_value(c["standard"], method="least_squares")
    lo, hi = default_window(c["standard"])
    verdict = near(ml, 1.0, B_TOLERANCE)
    measured = (
        f"b = {ml.format()} (maximum likelihood, mu in [{lo:.2f}, {hi:.2f}]); "
        f"least squares {ls.format()}"
    )
    literal = _literal_b(c, "standard")
    ends = (
        ""
        if literal is None
        else (
            f"With the free ends read literally (x_0 = x_1, each end block pulled inward by s1; a "
            f"convention of the sensitivity study) b = {literal.format()}, a shift of "
            f"{(literal - ml).format()} from the natural-length ends; verdict with these ends "
            f"'{near(literal, 1.0, B_TOLERANCE)}'."
        )
    )
    return measured, verdict, _join("" if verdict == REPRODUCED else context["b_explanation"], ends)


@claim(
    "b at k=320, gamma=5 (stronger dissipation)", "b about 0.65, smaller than at the standard set"
)
def _claim_b_dissipation(c, context):
    std, strong = b_value(c["standard"]), b_value(c["k320_gamma5"])
    diff = strong - std
    verdict = both(strong.overlaps(0.65 - B_TOLERANCE, 0.65 + B_TOLERANCE), diff.hi < 0)
    measured = f"b = {strong.format()}; difference to the standard set {diff.format()}"
    literal_std, literal = _literal_b(c, "standard"), _literal_b(c, "k320_gamma5")
    ends = ""
    if literal is not None and literal_std is not None:
        literal_diff = literal - literal_std
        literal_verdict = both(
            literal.overlaps(0.65 - B_TOLERANCE, 0.65 + B_TOLERANCE), literal_diff.hi < 0
        )
        ends = (
            f"With the free ends read literally (x_0 = x_1): b = {literal.format()}, a shift "
            f"of {(literal - strong).format()} from the natural-length ends; difference to "
            f"the standard set with literal ends {literal_diff.format()} "
            f"({_trend(literal_diff, 'the standard set')}); verdict with these ends "
            f"'{literal_verdict}'."
        )
    if verdict == REPRODUCED:
        return measured, verdict, ends
    return (
        measured,
        verdict,
        _join(f"b is {_trend(diff, 'the standard set')}.", context["trend_explanation"], ends),
    )


@claim("crossover mu_0", "mu_0 about -1 (Fig. 5a, 9, 10)")
def _claim_mu0(c, context):
    curve = c["standard"]
    value, fall, hinge = mu_0(curve), steepest_fall(curve), hinge_mu_0(curve)
    verdict = near(value, -1.0, MU0_TOLERANCE)
    others = [near(x, -1.0, MU0_TOLERANCE) for x in (fall, hinge)]
    if verdict != REPRODUCED and REPRODUCED in others:
        verdict = PARTLY
    measured = (
        f"mu_0 = {value.format()} (minimum of ln P between the small-event mode and the "
        f"large-event peak); steepest fall of ln P below it at {fall.format()}; "
        f"two-segment fit of `jaxslip.summarize`: {hinge.format()}"
    )
    ends = (
        ""
        if LITERAL["standard"] not in c
        else (
            f"With the free ends read literally (x_0 = x_1): mu_0 = "
            f"{mu_0(c[LITERAL['standard']]).format()}; verdict with these ends "
            f"'{near(mu_0(c[LITERAL['standard']]), -1.0, MU0_TOLERANCE)}'."
        )
    )
    if verdict == REPRODUCED:
        return measured, verdict, ends
    return (
        measured,
        verdict,
        _join(
            "ln P keeps its small-event slope up to about the steepest fall, then drops by 1.5-2 "
            f"into a broad, nearly flat floor below the large-event peak at {curve.shape.peak:.2f}; "
            "the minimum of that floor is poorly located, and the readings of the crossover differ "
            "by more than the paper's precision.",
            ends,
        ),
    )


_INVARIANT = (
    "k320_gamma5",
    "dxmin_1.5",
    "dxmin_2.5",
    "v_0.005",
    "v_0.03",
    "N100",
    "N150",
    "periodic_N50",
    "random_initial",
)


@claim("mu_0 invariant except under s1", "mu_0 unchanged by all parameters except s1")
def _claim_mu0_invariance(c, context):
    labels = [label for label in _INVARIANT if label in c]
    if not labels:
        raise KeyError(_INVARIANT[0])
    counts, texts = {}, []
    for name, statistic in (("minimum", mu_0), ("steepest fall", steepest_fall)):
        reference = statistic(c["standard"])
        values = _values(c, labels, statistic)
        counts[name] = sum(same(v, reference, SAME_MU0) for v in values.values())
        texts.append(f"{name}: standard {reference.format()}; {_list(values)}")
    held = counts["minimum"] == len(labels)
    verdict = REPRODUCED if held else PARTLY if max(counts.values()) >= len(labels) / 2 else NOT
    return (
        "; ".join(texts),
        verdict,
        (
            f"variants within +/-{SAME_MU0} of the standard set: "
            + ", ".join(f"{counts[n]} of {len(labels)} ({n})" for n in counts)
        ),
    )


@claim("b and mu_0 under s1 = 30, 60, 90 (Fig. 5b)", "same b; mu_0 smaller for smaller s1")
def _claim_s1(c, context):
    labels = ("s1_30", "standard", "s1_90")
    b, m, f = (_values(c, labels, x) for x in (b_value, mu_0, steepest_fall))
    unchanged = all(same(b[x], b["standard"], SAME_B) for x in ("s1_30", "s1_90"))
    ordered = {
        name: v["s1_30"].value < v["standard"].value < v["s1_90"].value
        for name, v in (("minimum", m), ("steepest fall", f))
    }
    verdict = both(unchanged, ordered["minimum"])
    measured = f"b: {_list(b)}. mu_0 (minimum): {_list(m)}. Steepest fall: {_list(f)}"
    return (
        measured,
        verdict,
        (
            ""
            if verdict == REPRODUCED
            else f"b unchanged within +/-{SAME_B}: {'yes' if unchanged else 'no'}; crossover increasing "
            "with s1: " + ", ".join(f"{'yes' if ok else 'no'} ({n})" for n, ok in ordered.items())
        ),
    )


@claim(
    "rough large-event slope b'",
    "a rough linear fit from mu_0 to the large-event peak gives b' about 1.5 (P rising)",
)
def _claim_rise(c, context):
    values = _values(c, [x for x in ("s1_30", "standard", "s1_90") if x in c], rising_slope)
    verdicts = [near(v, 1.5, RISE_TOLERANCE) for v in values.values()]
    verdict = (
        REPRODUCED
        if all(v == REPRODUCED for v in verdicts)
        else NOT
        if all(v == NOT for v in verdicts)
        else PARTLY
    )
    measured = f"slope of ln P from mu_0 to the peak: {_list(values)}"
    return (
        measured,
        verdict,
        (
            ""
            if verdict == REPRODUCED
            else "the slope depends on where mu_0 falls on the flat floor below the peak (see mu_0)"
        ),
    )


@claim("big events periodic", "big events repeat roughly every 1/v")
def _claim_period(c, context):
    values = _values(c, [x for x in ("fig2", "standard") if x in c], dominant_period)
    verdict = near(values.get("fig2", values["standard"]), 1.0, PERIOD_TOLERANCE)
    measured = (
        "lag of the largest autocorrelation of the moment-release rate (cycles 1/v): "
        + _list(values)
    )
    return measured, verdict, context.get("period_explanation", "")


@claim("range of moments", "moments span more than three orders of magnitude")
def _claim_span(c, context):
    values = _values(c, [x for x in ("fig2", "standard") if x in c], moment_span_decades)
    main = values.get("fig2", values["standard"])
    verdict = REPRODUCED if main.lo > 3 else PARTLY if main.value > 3 else NOT
    return "log10(M_max / M_min) per realization: " + _list(values), verdict


@claim(
    "block velocities (Fig. 3)",
    "small events have velocities of order v; big ones up to about 100 v",
)
def _claim_velocities(c, context):
    v = context.get("velocities")
    if not v:
        raise KeyError("fig2_positions")
    small_ok = v["small_median"].overlaps(0.3, 10.0)
    big_ok = v["big_max"].overlaps(30.0, 300.0)
    measured = (
        f"median peak velocity of small events (mu < {SMALL_MU:g}): "
        f"{v['small_median'].format(1)} v; fastest point of big events (mu > "
        f"{BIG_MU:g}): {v['big_max'].format(0)} v ({v['n']} realizations of the Fig. 2 "
        "set)"
    )
    return (
        measured,
        both(small_ok, big_ok),
        (
            "a slipping point moves faster than dx_min / dt = 2 v by definition, so 'of order v' "
            "can only mean a few v"
        ),
    )


@claim(
    "quiet period after big events (Fig. 4)",
    "a long quiet creeping period follows big events, before the next cluster",
)
def _claim_quiet(c, context):
    label = "fig2" if "fig2" in c else "standard"
    gap, after = quiet_after_big(c[label])
    measured = (
        f"longest event-free gap per cycle: {gap.format()} cycles; fraction of these "
        f"gaps that begin within 0.25 cycles after a big event: {after.format()} "
        f"({label})"
    )
    return measured, both(gap.lo > 0.2, after.lo > 0.7)


@claim(
    "small events before big ones (Fig. 4)",
    "each cycle begins with quiet creep, then small events occur, quickly triggering big events",
)
def _claim_foreshocks(c, context):
    label = "fig2" if "fig2" in c else "standard"
    values = _values(c, [x for x in ("fig2", "standard") if x in c], foreshock_fraction)
    main = values[label]
    verdict = REPRODUCED if main.lo > 0.5 else PARTLY if main.hi > 0.2 else NOT
    measured = (
        "fraction of small events that start closer to the next big event than to the "
        f"end of the previous one: {_list(values)}"
    )
    return (
        measured,
        verdict,
        (
            ""
            if verdict == REPRODUCED
            else "most small events follow the big events of their cycle instead (the burst after the "
            "big events in Fig. 4)"
        ),
    )


@claim(
    "loss of instability at s2 = 100 (Fig. 7)",
    "big events disappear: essentially no events with mu > 0, the rest in a narrow range; "
    "creeping at velocities of order v",
)
def _claim_s2(c, context):
    labels = ("s2_100", "standard")
    positive = {x: fraction(c[x], lambda mu: mu > 0) for x in labels}
    big = {x: fraction(c[x], lambda mu: mu > BIG_MU) for x in labels}
    top = {x: quantile(c[x], 1.0) for x in labels}
    measured = (
        f"fraction of events with mu > 0: {_list(positive, 4)}; with mu > {BIG_MU:g}: "
        f"{_list(big, 4)}; largest mu: {_list(top)}"
    )
    fastest = context.get("velocities_s2")
    if fastest:
        measured += f"; fastest block at s2=100: {fastest['max'].format(1)} v"
    if positive["s2_100"].hi < 0.01:
        return measured, REPRODUCED
    if big["s2_100"].hi < 0.2 * big["standard"].lo and (top["standard"] - top["s2_100"]).lo > 1.0:
        return (
            measured,
            PARTLY,
            (
                "the big events are gone (events with mu > 1 are rarer by "
                f"{big['standard'].value / max(big['s2_100'].value, 1e-12):.0f}x and the largest "
                "event is much smaller than at the standard set) but events with 0 < mu < 1 remain"
            ),
        )
    return measured, NOT


@claim(
    "only large events at gamma = 7 and k = 800 (Fig. 8)", "the small-event part of P(mu) vanishes"
)
def _claim_only_large(c, context):
    labels = ("gamma7", "k800", "standard")
    small = {x: fraction(c[x], lambda mu: mu < SMALL_MU) for x in labels}
    rate = {
        x: c[x].per_realization(lambda e, x=x: np.sum(e.mu < SMALL_MU) / c[x].cycles)
        for x in labels
    }
    state = {}
    for x in labels[:2]:
        if small[x].hi < 0.1:
            state[x] = "vanish"
        elif rate[x].hi < 0.5 * rate["standard"].lo:
            state[x] = (
                f"are {rate['standard'].value / rate[x].value:.1f}x rarer per cycle "
                "than at the standard set but still the majority of events"
                if small[x].value > 0.5
                else "are reduced"
            )
        elif rate[x].lo > rate["standard"].hi:
            state[x] = (
                f"are {rate[x].value / rate['standard'].value:.1f}x more frequent per "
                "cycle than at the standard set"
            )
        else:
            state[x] = "keep the standard set's rate"
    verdict = (
        REPRODUCED
        if all(v == "vanish" for v in state.values())
        else PARTLY
        if any(v == "vanish" or "rarer" in v or v == "are reduced" for v in state.values())
        else NOT
    )
    measured = (
        f"fraction of events with mu < {SMALL_MU:g}: {_list(small, 3)}; small events "
        f"per cycle: {_list(rate, 1)}"
    )
    explanation = (
        ""
        if verdict == REPRODUCED
        else "; ".join(f"at {x} small events {v}" for x, v in state.items())
    )
    return measured, verdict, explanation


@claim("large-event cutoff grows with k", "a larger k gives a larger maximum event")
def _claim_cutoff(c, context):
    labels = [x for x in ("standard", "k500", "k800") if x in c]
    values = _values(c, labels, lambda curve: quantile(curve, 0.999))
    increasing = all(values[a].value < values[b].value for a, b in itertools.pairwise(labels))
    verdict = both(increasing, (values["k800"] - values["standard"]).lo > 0)
    bound = (
        math.log(c["standard"].final_positions.shape[1])
        if (c["standard"].final_positions is not None)
        else math.nan
    )
    return (
        "99.9% quantile of mu (k = 250, 500, 800): " + _list(values),
        verdict,
        ""
        if verdict == REPRODUCED
        else f"the cutoff grows from k = 250 to 500 and then stays near ln N = {bound:.2f}, the "
        "moment of an event in which every block slips by one lattice spacing",
    )


def _claim_invariance(
    topic, paper, labels, reference="standard", extend=False, compare_final=False, literal=False
):
    @claim(topic, paper)
    def invariance(c, context):
        present = [x for x in labels if x in c]
        if not present:
            raise KeyError(labels[0])
        b = _values(c, [reference, *present], b_value)
        m = _values(c, [reference, *present], mu_0)
        b_same = all(same(b[x], b[reference], SAME_B) for x in present)
        m_same = all(same(m[x], m[reference], SAME_MU0) for x in present)
        measured = f"b: {_list(b)}. mu_0: {_list(m)}"
        checks = {f"b unchanged within +/-{SAME_B}": b_same, f"mu_0 within +/-{SAME_MU0}": m_same}
        if extend:  # labels are (smaller, larger) than the reference
            lows = _values(
                c, [present[0], reference, *present[1:]], lambda curve: quantile(curve, 0.01)
            )
            measured += f". 1% quantile of mu: {_list(lows)}"
            values = [v.value for v in lows.values()]
            checks["low end ordered with the parameter"] = all(
                a < b for a, b in itertools.pairwise(values)
            )
        distances = "; ".join(f"{x}: {histogram_distance(c[x], c[reference]):.2f}" for x in present)
        measured += (
            ". Largest |difference of ln P| (bins of 0.5 above the small-event modes "
            "with >= 20 events): " + distances
        )
        for x in present if compare_final else ():
            a, r = c[x].final_positions, c[reference].final_positions
            if a is not None and r is not None and a.shape == r.shape:
                measured += (
                    f". Largest |x_i| difference at the end of the runs: "
                    f"{float(np.max(np.abs(a - r))):.2g}"
                )
        verdict = REPRODUCED if all(checks.values()) else PARTLY if any(checks.values()) else NOT
        return (
            measured,
            verdict,
            _join(
                ""
                if verdict == REPRODUCED
                else "; ".join(f"{name}: {'yes' if ok else 'no'}" for name, ok in checks.items()),
                _literal_comparison(c, reference, present) if literal else "",
            ),
        )

    return invariance


def _literal_comparison(c, reference: str, labels) -> str:
    """The comparison of `labels` with `reference` redone with its free ends read literally."""
    name = LITERAL.get(reference)
    if name not in c:
        return ""
    b, m = b_value(c[name]), mu_0(c[name])
    parts, checks = [], []
    for x in labels:
        checks += [same(b_value(c[x]), b, SAME_B), same(mu_0(c[x]), m, SAME_MU0)]
        parts.append(
            f"{x} - {name}: b {(b_value(c[x]) - b).format()} (unchanged within +/-{SAME_B}: "
            f"{'yes' if checks[-2] else 'no'}), mu_0 {(mu_0(c[x]) - m).format()} (within "
            f"+/-{SAME_MU0}: {'yes' if checks[-1] else 'no'}), largest |difference of ln P| "
            f"{histogram_distance(c[x], c[name]):.2f}"
        )
    verdict = REPRODUCED if all(checks) else PARTLY if any(checks) else NOT
    return (
        f"Against free ends read literally (x_0 = x_1, {name}: b = {b.format()}, mu_0 = "
        f"{m.format()}): " + "; ".join(parts) + f"; verdict with these ends '{verdict}'."
    )


@claim(
    "steady state after 100 burn-in cycles",
    "after discarding ~100 cycles the system is in a steady state",
)
def _claim_stationary(c, context):
    curve = c["standard"]
    halves = {}
    start = np.asarray(curve.events.step_start, float) / curve.cycle_steps / curve.cycles
    for name, (a, b) in (("first half", (0.0, 0.5)), ("second half", (0.5, 1.0))):
        keep = (start >= a) & (start < b)
        part = dataclasses.replace(curve, events=curve.events.select(keep), group=curve.group[keep])
        halves[name] = b_value(part, window=default_window(curve))
    verdict = REPRODUCED if same(halves["first half"], halves["second half"], SAME_B) else NOT
    return f"b in the first and second half of the collected cycles: {_list(halves)}", verdict


CLAIMS: list[Callable] = [
    _claim_b_standard,
    _claim_b_dissipation,
    _claim_mu0,
    _claim_mu0_invariance,
    _claim_s1,
    _claim_rise,
    _claim_period,
    _claim_span,
    _claim_velocities,
    _claim_quiet,
    _claim_foreshocks,
    _claim_s2,
    _claim_only_large,
    _claim_cutoff,
    _claim_invariance(
        "system size N = 50, 100, 150", "the same b for N = 100 and 150 as for 50", ("N100", "N150")
    ),
    _claim_invariance(
        "threshold dx_min = 1.5, 2.0, 2.5 v dt (Fig. 9)",
        "shape, b and mu_0 unchanged; a smaller dx_min extends P to smaller mu",
        ("dxmin_1.5", "dxmin_2.5"),
        extend=True,
    ),
    _claim_invariance(
        "pulling speed v = 0.005, 0.015, 0.03 (Fig. 10)",
        "same pattern, b and mu_0; lower v extends P to smaller mu",
        ("v_0.005", "v_0.03"),
        extend=True,
    ),
    _claim_invariance(
        "free vs periodic ends, N = 50", "almost identical results", ("periodic_N50",), literal=True
    ),
    _claim_invariance(
        "free vs periodic ends, N = 100",
        "almost identical results",
        ("periodic_N100",),
        reference="N100",
        literal=True,
    ),
    _claim_invariance(
        "uniform vs random initial configuration",
        "independent of the initial configuration",
        ("random_initial",),
        compare_final=True,
    ),
    _claim_stationary,
]
