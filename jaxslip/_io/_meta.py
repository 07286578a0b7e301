"""What a results file's metadata must hold, checked once when the file is read (`load_run`).

Every field that reading, summarizing, plotting or replaying a file uses is listed here with the
JSON type it must have, so that a hand-edited or damaged `meta` is refused in one line that names
the field ("meta field 'N' is a string, expected a whole number >= 1"), before any work starts,
instead of surfacing later as a KeyError, a TypeError or a NumPy error. Values the model
constructors check themselves (a negative spring constant, an unknown solver name) are left to
them: `SavedRun.plan()` turns their ValueError into one line too.
"""

from __future__ import annotations

import math
from collections.abc import Callable


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(value) -> bool:
    return _is_number(value) and math.isfinite(value)


def _positive(value) -> bool:
    return _number(value) and value > 0


def _non_negative(value) -> bool:
    return _number(value) and value >= 0


def _count(value) -> bool:
    return _is_whole(value) and value >= 0


def _at_least_one(value) -> bool:
    return _is_whole(value) and value >= 1


def _text(value) -> bool:
    return isinstance(value, str)


def _flag(value) -> bool:
    return isinstance(value, bool)


def _mapping(value) -> bool:
    return isinstance(value, dict)


def _number_or_list(value) -> bool:
    if isinstance(value, list):
        return len(value) >= 1 and all(_number(v) for v in value)
    return _number(value)


def _numbers(value) -> bool:
    return isinstance(value, dict) and all(_number_or_list(v) for v in value.values())


def _number_lists(value) -> bool:
    return isinstance(value, list) and len(value) >= 1 and all(_numbers(v) for v in value)


def _optional(check: Callable) -> Callable:
    def optional(value) -> bool:
        return value is None or check(value)

    optional.__name__ = check.__name__
    optional.allows_null = True
    return optional


_WHAT = {
    "_positive": "a finite number > 0",
    "_non_negative": "a finite number >= 0",
    "_number": "a finite number",
    "_count": "a whole number >= 0",
    "_at_least_one": "a whole number >= 1",
    "_text": "a string",
    "_flag": "true or false",
    "_mapping": "an object",
    "_numbers": "an object of finite numbers (or lists of them)",
    "_number_lists": "a non-empty list of objects of finite numbers",
}

# Fields every model's file holds (`_save._shared_meta` and both models' parts).
_SHARED = {
    "params": _numbers,
    "param_sets": _number_lists,
    "n_param_sets": _at_least_one,
    "N": _at_least_one,
    "boundary": _text,
    "initial": _mapping,
    "seed": _optional(_count),
    "realizations": _at_least_one,
    "dt": _positive,
    "chunk_samples": _optional(_at_least_one),
    "check_stability": _flag,
    "connectivity": _count,
    "threshold_factor": _number,
    "steps": _count,
    "burn_steps": _count,
    "cycle_steps": _positive,
    "cycles": _non_negative,
    "burn_cycles": _non_negative,
    "stable_dt": _optional(_positive),
    "status": _text,
    "message": _text,
    "wall_time": _non_negative,
}
_MODEL_FIELDS = {
    "random-potential": {
        "solver": _text,
        "controller": _mapping,
        "sample_every": _at_least_one,
        "precision": _text,
        "potential_tolerance": _positive,
        "max_steps": _at_least_one,
        "wells_per_side": _at_least_one,
    },
    "carlson-langer": {
        "law": _text,
        "burn_travel": _non_negative,
        "burn_rows": _count,
        "collect_travel": _non_negative,
        "collect_rows": _count,
    },
}
_JSON_TYPES = {
    bool: "true or false",
    int: "a whole number",
    float: "a number",
    str: "a string",
    list: "a list",
    dict: "an object",
    type(None): "null",
}


def meta_problem(meta: dict, model: str) -> str | None:
    """What is wrong with the metadata of a results file of `model`, in a few words naming the
    field, or None when every field the file's readers use is there with a usable value."""
    fields = {**_SHARED, **_MODEL_FIELDS[model]}
    missing = [name for name in fields if name not in meta]
    if missing:
        return f"meta lacks the field(s) {', '.join(repr(name) for name in missing)}"
    for name, check in fields.items():
        value = meta[name]
        if not check(value):
            got = _JSON_TYPES.get(type(value), type(value).__name__)
            shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
            expected = _WHAT[check.__name__] + (" or null" if hasattr(check, "allows_null") else "")
            return f"meta field {name!r} is {got} ({shown}), expected {expected}"
    if len(meta["param_sets"]) != meta["n_param_sets"]:
        return (
            f"meta lists {len(meta['param_sets'])} parameter set(s) in 'param_sets' but "
            f"'n_param_sets' is {meta['n_param_sets']}"
        )
    return None
