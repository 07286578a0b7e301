"""The verdict rules of the reproduction report, and the helpers the claims are written with.

Verdict rules (stated in the report too): a claimed value is *reproduced* when our 95% interval
meets the paper's value +/- a tolerance (b: 0.15, mu_0: 0.5, b': 0.5, period: 0.1 cycles), *partly*
when it meets twice that tolerance (or when one of two parts of a claim holds), *not* otherwise.
"Unchanged" means the 95% interval of the difference meets +/- 0.1 for b and +/- 0.5 for mu_0 (the
paper quotes b to 0.05-0.1 and mu_0 to about 0.5).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

from ._curve import Value

B_TOLERANCE, MU0_TOLERANCE, RISE_TOLERANCE, PERIOD_TOLERANCE = 0.15, 0.5, 0.5, 0.1
SAME_B, SAME_MU0 = 0.1, 0.5
REPRODUCED, PARTLY, NOT, MISSING = "reproduced", "partly", "not", "not measured"


@dataclasses.dataclass(frozen=True)
class Row:
    topic: str
    paper: str
    measured: str
    verdict: str
    explanation: str = ""


def near(value: Value, target: float, tolerance: float) -> str:
    if not math.isfinite(value.value):
        return NOT
    if value.overlaps(target - tolerance, target + tolerance):
        return REPRODUCED
    if value.overlaps(target - 2 * tolerance, target + 2 * tolerance):
        return PARTLY
    return NOT


def both(first: bool, second: bool) -> str:
    return REPRODUCED if first and second else PARTLY if first or second else NOT


def same(a: Value, b: Value, tolerance: float) -> bool:
    return (a - b).overlaps(-tolerance, tolerance)


def claim(topic: str, paper: str):
    """Mark a claim function with its topic and the paper's statement (for missing runs)."""

    def mark(function):
        function.topic, function.paper = topic, paper
        return function

    return mark


def _values(curves, labels, statistic) -> dict[str, Value]:
    return {label: statistic(curves[label]) for label in labels}


def _list(values: Mapping[str, Value], digits: int = 2) -> str:
    return "; ".join(f"{label}: {value.format(digits)}" for label, value in values.items())


def _join(*texts: str) -> str:
    """The non-empty texts, joined by spaces."""
    return " ".join(t for t in texts if t)


def _trend(diff: Value, reference: str) -> str:
    """A difference of b to `reference` in words, against the paper's trend (b falling)."""
    if diff.lo > 0:
        return f"higher than at {reference}, the opposite of the paper's trend"
    if diff.hi < 0:
        return f"lower than at {reference}, as in the paper"
    return f"not distinguishable from {reference}'s"
