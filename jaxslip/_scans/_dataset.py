"""A scan's results as a labelled `xarray.Dataset`, stored as netCDF-4 (h5netcdf engine).

**Layout.** One dimension per scanned parameter (a grid: `k`, `gamma`, ...; a list of parameter
sets: `point`, with each scanned parameter as a coordinate along it), plus `realization` for the
per-realization counts and `event` for the events, when kept.

- Per point: `n_events`, `n_small` (mu < mu_0), `n_large` (mu > 0), `n_groups` (independent
  bootstrap groups), `fraction_positive`, `mu_max`, `b_least_squares` and `b_maximum_likelihood`
  with `_stderr`, `mu_0`, `b_prime` (with `_stderr`), the b window `window_lo`/`window_hi`,
  `status`, `message`, and the regime flags `small_events_vanish`, `instability_lost` (criteria
  in their attributes).
- Honest errors, per point: an error is never 0. Each `*_stderr` has a `*_stderr_flag` (int8, CF
  `flag_values`/`flag_meanings`: bootstrap, analytic, no_spread, at_edge, bimodal, no_bootstrap,
  not_fitted) that says what it is or why it is nan. The warnings `b_too_few_events`,
  `b_too_few_groups`, `mu_0_too_few_events`, `mu_0_too_few_groups`, `mu_0_at_edge`,
  `mu_0_bimodal` (bool), the two most populated modes of a bimodal mu_0 `mu_0_modes` and their
  shares `mu_0_mode_shares` (dimension `mu_0_mode`, nan when mu_0 has one mode), and `warnings`,
  the plain-words text.
- Per point and realization: `n_events_realization`.
- Per event (`keep_events=True`): `event_mu`, `event_moment`, `event_step_start`,
  `event_duration`, `event_first_block`, `event_last_block`, `event_n_blocks`, `event_n_points`,
  `event_realization`, `event_point` (C-order point index) and `event_<name>` for each scanned
  setting, so `ds.event_mu.where(ds.event_k == 250, drop=True)` selects with xarray alone.
- Attributes: `settings` (JSON of every setting: base parameters, grid, chain, integrator, run
  length, seed, realizations, statistics options), `config_hash`, `seed`, `realizations`,
  `versions` (JSON), `regimes` (JSON of the criteria), `conventions`, and `run_info` (JSON: wall
  time, devices, executor, tasks resumed; the only attribute that differs between equal scans).

The file is written atomically and opens with `xarray.open_dataset(path)` without jaxslip.
"""

from __future__ import annotations

import json
import math
import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._atomic import remove_temporaries, replacing
from ._options import ScanRegimes
from ._point_statistics import STDERR_FLAG_MEANINGS
from ._points import ScanPoints
from ._tasks import (
    COUNTS,
    EVENT_FIELDS,
    N_MODES,
    PAPER_MU_0,
    STATISTICS,
    STDERR_FLAGS,
    WARNING_FLAGS,
)

if TYPE_CHECKING:  # xarray is imported where a dataset is made: `import jaxslip` skips it
    import xarray as xr

FORMAT = "jaxslip.scan"
FORMAT_VERSION = 2  # 2: errors never 0 (nan + *_stderr_flag), warnings, mu_0 modes, n_groups
ENGINE = "h5netcdf"

_DESCRIPTIONS = {
    "n_events": "events found, all realizations together",
    "n_small": f"events with mu < mu_0 (mu < {PAPER_MU_0:g}, the paper's mu_0, where no mu_0 "
    "could be fitted or it is not determined: at the edge of its range, or bimodal)",
    "n_large": "events with mu > 0",
    "n_groups": "independent groups of the bootstrap: the realizations when there are >= 5, else "
    "realizations x time blocks of >= N loading cycles",
    "fraction_positive": "fraction of the events with mu > 0",
    "mu_max": "largest magnitude mu = ln M",
    "b_least_squares": "b of ln P = a - b mu, least squares on the log histogram (natural-log "
    "magnitude; seismic log10 b = 1.5 x this)",
    "b_least_squares_stderr": "standard error of b_least_squares (bootstrap over realizations or "
    "time blocks); never 0: nan where there is none, "
    "b_least_squares_stderr_flag says why",
    "b_maximum_likelihood": "b by maximum likelihood for an exponential truncated to the window "
    "(natural-log magnitude)",
    "b_maximum_likelihood_stderr": "standard error of b_maximum_likelihood (bootstrap); never 0: "
    "nan where there is none, the _flag says why",
    "mu_0": "crossover magnitude from the small- to the large-event slope (two-segment fit); "
    "not determined where mu_0_at_edge, one of two modes where mu_0_bimodal",
    "mu_0_stderr": "standard error of mu_0 (bootstrap); nan where mu_0 sits at the edge of its "
    "search range, is bimodal or never moves (mu_0_stderr_flag says which)",
    "b_prime": "rough large-event slope b' of ln P = a' - b' mu",
    "b_prime_stderr": "standard error of b_prime (bootstrap); never 0: nan where there is none",
    "b_least_squares_stderr_flag": "what b_least_squares_stderr is, or why it is nan",
    "b_maximum_likelihood_stderr_flag": "what b_maximum_likelihood_stderr is, or why it is nan",
    "mu_0_stderr_flag": "what mu_0_stderr is, or why it is nan",
    "b_prime_stderr_flag": "what b_prime_stderr is, or why it is nan",
    "b_too_few_events": "fewer than 100 events in the b window: b and its error mean little",
    "b_too_few_groups": "fewer than 5 independent groups hold the b window's events: its error "
    "is a rough guess",
    "mu_0_too_few_events": "a segment of the two-segment fit holds fewer than 100 events",
    "mu_0_too_few_groups": "fewer than 5 independent groups hold the crossover fit's events",
    "mu_0_at_edge": "mu_0 sits at an end of its search range: not determined",
    "mu_0_bimodal": "mu_0's bootstrap distribution has two or more distant modes (gap > 3 bin "
    "widths, >= 15% of the resamples each): see mu_0_modes",
    "mu_0_modes": "the two most populated distant modes of mu_0's bootstrap distribution (median "
    "of each), nan where it has one mode",
    "mu_0_mode_shares": "share of the bootstrap resamples in each of mu_0_modes",
    "warnings": "why a statistic of the point should not be trusted as stored, in plain words",
    "window_lo": "lower end of the b window",
    "window_hi": "upper end of the b window",
    "status": "ok, or why the point's run stopped (unstable, left_potential, solver_failed)",
    "message": "what went wrong, if status is not ok",
    "n_events_realization": "events found in each realization",
}
CONVENTIONS = (
    "mu = ln M (natural log of the moment); every b is the natural-log b (seismic "
    "log10 b = 1.5 x this); step_start and duration in integration steps from the end "
    "of burn-in; realization r of every point uses the same potential when N and the "
    "run length agree (common random numbers)"
)


def versions() -> dict[str, str]:
    out = {}
    for package in (
        "jaxslip",
        "jax",
        "jaxlib",
        "diffrax",
        "equinox",
        "numpy",
        "xarray",
        "h5netcdf",
    ):
        try:
            out[package] = version(package)
        except PackageNotFoundError:
            out[package] = "unknown"
    return out


def _coords(points: ScanPoints) -> dict:
    if points.is_grid:
        return {name: (name, np.asarray(points.axes[name])) for name in points.dims}
    coords = {"point": ("point", np.arange(points.size))}
    for name, values in points.values.items():
        coords[name] = ("point", np.asarray(values))
    return coords


def _per_point(results: dict[int, dict], n_points: int, name: str, dtype, fill):
    out = np.full(n_points, fill, dtype=dtype)
    for result in results.values():
        out[np.asarray(result["points"])] = np.asarray(result[name])
    return out


def regime_flags(ds: xr.Dataset, regimes: ScanRegimes) -> tuple[xr.DataArray, xr.DataArray]:
    """(small_events_vanish, instability_lost) of every point (False where the run failed)."""
    ok = ds.status == "ok"
    vanish = (ds.n_small < regimes.min_small_events) | ~np.isfinite(ds.b_maximum_likelihood)
    lost = ds.n_large <= regimes.max_large_fraction * ds.n_events
    vanish = (vanish & ok).assign_attrs(
        long_name="the small-event part vanishes (paper Sec. IV C, Fig. 8)",
        criterion=f"fewer than {regimes.min_small_events} events with mu < mu_0, or no "
        "measurable maximum-likelihood b",
    )
    lost = (lost & ok).assign_attrs(
        long_name="instability is lost: no large events (paper Sec. IV C, Fig. 7)",
        criterion=f"at most a fraction {regimes.max_large_fraction:g} of the events has mu > 0",
    )
    return vanish, lost


def build_dataset(
    points: ScanPoints,
    results: dict[int, dict],
    settings: dict,
    config_hash: str,
    realizations: int,
    keep_events: bool,
    regimes: ScanRegimes,
    run_info: dict,
) -> xr.Dataset:
    """Assemble the finished tasks' results (any order) into the scan's dataset."""
    import xarray as xr

    n = points.size
    dims = points.dims
    data = {}
    for name in COUNTS:
        data[name] = _per_point(results, n, name, np.int64, -1)
    for name in STATISTICS:
        data[name] = _per_point(results, n, name, float, math.nan)
    for name in STDERR_FLAGS:
        data[name] = _per_point(results, n, name, np.int8, STDERR_FLAG_MEANINGS.index("not_fitted"))
    for name in WARNING_FLAGS:
        data[name] = _per_point(results, n, name, bool, False)
    data["status"] = _per_point(results, n, "status", object, "missing").astype(str)
    data["message"] = _per_point(results, n, "message", object, "").astype(str)
    data["warnings"] = _per_point(results, n, "warnings", object, "").astype(str)
    variables: dict[str, tuple[Any, np.ndarray, dict[str, Any]]] = {
        name: (dims, value.reshape(points.shape), {"long_name": _DESCRIPTIONS[name]})
        for name, value in data.items()
    }
    for name in STDERR_FLAGS:
        variables[name][2].update(
            flag_values=np.arange(len(STDERR_FLAG_MEANINGS), dtype=np.int8),
            flag_meanings=" ".join(STDERR_FLAG_MEANINGS),
        )
        variables[name.removesuffix("_flag")][2]["ancillary_variables"] = name
    for name in ("mu_0_modes", "mu_0_mode_shares"):
        modes = np.full((n, N_MODES), math.nan)
        for result in results.values():
            modes[np.asarray(result["points"])] = result[name]
        variables[name] = (
            (*dims, "mu_0_mode"),
            modes.reshape(*points.shape, N_MODES),
            {"long_name": _DESCRIPTIONS[name]},
        )
    per_realization = np.full((n, realizations), -1, np.int64)
    for result in results.values():
        per_realization[np.asarray(result["points"])] = result["n_events_realization"]
    variables["n_events_realization"] = (
        (*dims, "realization"),
        per_realization.reshape(*points.shape, realizations),
        {"long_name": _DESCRIPTIONS["n_events_realization"]},
    )
    coords = _coords(points)
    coords["realization"] = ("realization", np.arange(realizations))
    coords["mu_0_mode"] = ("mu_0_mode", np.arange(N_MODES))
    if keep_events:
        variables.update(_event_variables(points, results))
    attrs = {
        "title": "jaxslip parameter scan",
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "settings": json.dumps(settings, sort_keys=True, allow_nan=False),
        "config_hash": config_hash,
        "seed": int(settings["seed"]),
        "realizations": int(realizations),
        "scanned": json.dumps(list(points.values)),
        "versions": json.dumps(versions(), sort_keys=True),
        "conventions": CONVENTIONS,
        "run_info": json.dumps(run_info, sort_keys=True),
    }
    return with_regimes(xr.Dataset(variables, coords=coords, attrs=attrs), regimes)


def with_regimes(ds: xr.Dataset, regimes: ScanRegimes) -> xr.Dataset:
    """The dataset with its regime flags (and their criteria) set from `regimes`."""
    vanish, lost = regime_flags(ds, regimes)
    ds = ds.assign(small_events_vanish=vanish, instability_lost=lost)
    ds.attrs["regimes"] = json.dumps(
        {
            "min_small_events": regimes.min_small_events,
            "max_large_fraction": regimes.max_large_fraction,
        }
    )
    return ds


def _event_variables(points: ScanPoints, results: dict[int, dict]) -> dict:
    order = sorted(results.values(), key=lambda r: int(np.asarray(r["points"])[0]))
    pieces: dict[str, list[np.ndarray]] = {name: [] for name in (*EVENT_FIELDS, "realization")}
    point_of_event = []
    for result in order:
        for index, events in zip(np.asarray(result["points"]), result["events"]):
            for name, parts in pieces.items():
                parts.append(np.asarray(events[name]))
            point_of_event.append(np.full(len(events["moment"]), index, np.int64))
    columns = {
        name: (
            np.concatenate(parts) if parts else np.zeros(0, float if name == "moment" else np.int64)
        )
        for name, parts in pieces.items()
    }
    event_point = np.concatenate(point_of_event) if point_of_event else np.zeros(0, np.int64)
    if event_point.size:  # points in C order, events of a point in the order found
        keep = np.argsort(event_point, kind="stable")
        event_point = event_point[keep]
        columns = {name: value[keep] for name, value in columns.items()}
    variables: dict[str, tuple] = {
        f"event_{name}": ("event", value) for name, value in columns.items()
    }
    with np.errstate(divide="ignore"):
        variables["event_mu"] = (
            "event",
            np.log(columns["moment"]),
            {"long_name": "magnitude mu = ln M"},
        )
    variables["event_point"] = (
        "event",
        event_point,
        {"long_name": "C-order index of the scan point"},
    )
    for name, values in points.values.items():
        variables[f"event_{name}"] = ("event", np.asarray(values)[event_point])
    return variables


def write_dataset(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write the dataset to netCDF-4 (h5netcdf), atomically."""
    path = Path(path)
    remove_temporaries(path.parent, path.name)
    with replacing(path) as temporary:
        ds.to_netcdf(temporary, engine=ENGINE)
    return path


def read_dataset(path: str | os.PathLike) -> xr.Dataset:
    """Load a scan file into memory (and close it)."""
    import xarray as xr

    with xr.open_dataset(path, engine=ENGINE) as ds:
        return ds.load()


def config_hash_of(path: str | os.PathLike) -> str | None:
    """The `config_hash` of an existing scan file, or None if it is missing or unreadable."""
    import xarray as xr

    try:
        with xr.open_dataset(path, engine=ENGINE) as ds:
            if ds.attrs.get("format") != FORMAT:
                return None
            return str(ds.attrs.get("config_hash"))
    except Exception:  # noqa: BLE001 - any unreadable file is simply not a finished scan
        return None
