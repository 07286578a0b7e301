"""`jaxslip fit`'s targets from the command line: the curve and b specs with their settings, the
magnitude offset and the normalization, mapped to library objects (strings end here).

    --target PATH[@NAME=VALUE[,NAME=VALUE...]]      (repeatable: one curve per flag)
    --target-b B[@NAME=VALUE[,NAME=VALUE...]]       (repeatable)
    --magnitude-offset free|VALUE   --offset-bounds LO HI
    --normalized-over all|observed  --observed-range LO HI

A setting is a model parameter the curve was measured at (`low.csv@gamma=3`); the part after the
last `@` is read as settings when it holds `=`, so a path may itself contain `@`.
"""

from __future__ import annotations

import math

import jaxslip

from .._model import PARAMETER_NAMES
from ._common import _UsageError

NORMALIZATIONS = ("all", "observed")
# jaxslip.CurveTarget's `correlation` and `binning` values (`_fit/_targets.CORRELATIONS`,
# `BINNINGS`; not imported here, so that building the parser loads no JAX)
CORRELATIONS = ("as-model", "independent")
BINNINGS = ("histogram", "smoothed")


def split_spec(text: str, flag: str) -> tuple[str, dict]:
    """`PATH@gamma=3,k=250` -> ("PATH", {"gamma": 3.0, "k": 250.0})."""
    head, sep, tail = text.rpartition("@")
    if not sep or "=" not in tail:
        return text, {}
    settings = {}
    for item in filter(None, (part.strip() for part in tail.split(","))):
        if "=" not in item:
            raise _UsageError(
                f"{flag} {text!r}: write the settings as NAME=VALUE pairs after "
                "@, separated by commas, e.g. low.csv@gamma=3"
            )
        name, value = (s.strip() for s in item.split("=", 1))
        if name not in PARAMETER_NAMES:
            raise _UsageError(
                f"{flag} {text!r}: {name!r} is not a model parameter; choose from "
                f"{', '.join(PARAMETER_NAMES)}"
            )
        try:
            number = float(value)
        except ValueError:
            raise _UsageError(f"{flag} {text!r}: {item!r} does not hold a number") from None
        if not (math.isfinite(number) and number >= 0):
            raise _UsageError(
                f"{flag} {text!r}: {name}={value} must be a finite non-negative number"
            )
        if name in settings:
            raise _UsageError(f"{flag} {text!r}: {name} is set twice")
        settings[name] = number
    if not head:
        raise _UsageError(f"{flag} {text!r}: nothing before the @")
    return head, settings


def magnitude_offset(args):
    """`--magnitude-offset` (and `--offset-bounds`) as a number or `jaxslip.FreeOffset`."""
    text = str(args.magnitude_offset).strip()
    if text.lower() == "free":
        return jaxslip.FreeOffset(
            bounds=None if args.offset_bounds is None else tuple(args.offset_bounds)
        )
    if args.offset_bounds is not None:
        raise _UsageError("--offset-bounds applies to --magnitude-offset free only")
    try:
        value = float(text)
    except ValueError:
        raise _UsageError(
            f"--magnitude-offset {text!r}: write free or a number (mu_target = mu_model + offset)"
        ) from None
    if not math.isfinite(value):
        raise _UsageError(f"--magnitude-offset {text!r} must be finite")
    return value


def normalization(args):
    if args.normalized_over == "all":
        if args.observed_range is not None:
            raise _UsageError("--observed-range applies to --normalized-over observed only")
        return jaxslip.AllEvents()
    return jaxslip.ObservedEvents(
        mu_range=None if args.observed_range is None else tuple(args.observed_range)
    )


def _bin_width(args, path) -> float:
    """--bin-width, else the curve file's `# bin_width:` line (`jaxslip catalog`), else 0.25."""
    if args.bin_width is not None:
        return args.bin_width
    from .._fit._targets import curve_bin_width

    recorded = curve_bin_width(path)
    return 0.25 if recorded is None else recorded


def build_targets(args, fitted: tuple[str, ...]) -> list:
    """Every target of the command line, validated before any simulation runs."""
    targets = []
    if args.target:
        offset = magnitude_offset(args)
        norm = normalization(args)
        for spec in args.target:
            path, settings = split_spec(spec, "--target")
            targets.append(
                jaxslip.load_target_curve(
                    path,
                    bin_width=_bin_width(args, path),
                    binning=args.curve_binning,
                    magnitude_offset=offset,
                    normalization=norm,
                    settings=settings,
                    correlation=args.target_correlation,
                )
            )
    else:
        given = [
            flag
            for flag, used in (
                ("--magnitude-offset", str(args.magnitude_offset).strip() not in ("0", "0.0")),
                ("--offset-bounds", args.offset_bounds is not None),
                ("--normalized-over", args.normalized_over != "all"),
                ("--observed-range", args.observed_range is not None),
            )
            if used
        ]
        if given:
            raise _UsageError(f"{', '.join(given)} appl(ies) to curves (--target), not to b")
        for spec in args.target_b:
            text, settings = split_spec(spec, "--target-b")
            try:
                b = float(text)
            except ValueError:
                raise _UsageError(f"--target-b {spec!r}: {text!r} is not a number") from None
            targets.append(
                jaxslip.BTarget(
                    b=b, window=tuple(args.window), sigma=args.target_sigma, settings=settings
                )
            )
    for target in targets:
        clash = [n for n, _ in target.settings if n in fitted]
        if clash:
            raise _UsageError(
                f"{target.label}: {clash[0]} is fitted (--params) and set for this "
                "target (@...); a target's settings must be parameters the fit "
                "holds fixed"
            )
    return targets
