"""A scan's results as a labelled `xarray.Dataset`, stored as netCDF-4 (h5netcdf engine).

**Layout.** One dimension per scanned parameter (a grid: `k`, `gamma`, ...; a list of parameter
sets: `point`, with each scanned parameter as a coordinate along it), plus `realization` for the
per-realization counts and `event` for the events, when kept.

- Per point: `n_events`, `n_small` (mu < mu_0), `n_large` (mu > 0), `fraction_positive`,
  `mu_max`, `b_least_squares` and `b_maximum_likelihood` with `_stderr`, `mu_0`, `b_prime` (with
  `_stderr`), the b window `window_lo`/`window_hi`, `status`, `message`, and the regime flags
  `small_events_vanish`, `instability_lost` (criteria in their attributes).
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

from typing import TYPE_CHECKING

import json
import math
import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import numpy as np

from .._atomic import remove_temporaries, replacing
from ._options import ScanRegimes
from ._points import ScanPoints
from ._tasks import COUNTS, EVENT_FIELDS, PAPER_MU_0, STATISTICS

if TYPE_CHECKING:  # xarray is imported where a dataset is made: `import jaxslip` skips it
    import xarray as xr

FORMAT = "jaxslip.scan"
FORMAT_VERSION = 1
ENGINE = "h5netcdf"

_DESCRIPTIONS = {
    "n_events": "events found, all realizations together",
    "n_small": f"events with mu < mu_0 (mu < {PAPER_MU_0:g}, the paper's mu_0, where no mu_0 "
               "could be fitted)",
    "n_large": "events with mu > 0",
    "fraction_positive": "fraction of the events with mu > 0",
    "mu_max": "largest magnitude mu = ln M",
    "b_least_squares": "b of ln P = a - b mu, least squares on the log histogram (natural-log "
                       "magnitude; seismic log10 b = 1.5 x this)",
    "b_least_squares_stderr": "standard error of b_least_squares (bootstrap over realizations or "
                              "time blocks)",
    "b_maximum_likelihood": "b by maximum likelihood for an exponential truncated to the window "
                            "(natural-log magnitude)",
    "b_maximum_likelihood_stderr": "standard error of b_maximum_likelihood (bootstrap)",
    "mu_0": "crossover magnitude from the small- to the large-event slope",
    "mu_0_stderr": "standard error of mu_0 (bootstrap)",
    "b_prime": "rough large-event slope b' of ln P = a' - b' mu",
    "b_prime_stderr": "standard error of b_prime (bootstrap)",
    "window_lo": "lower end of the b window",
    "window_hi": "upper end of the b window",
    "status": "ok, or why the point's run stopped (unstable, left_potential, solver_failed)",
    "message": "what went wrong, if status is not ok",
    "n_events_realization": "events found in each realization",
}
CONVENTIONS = ("mu = ln M (natural log of the moment); every b is the natural-log b (seismic "
               "log10 b = 1.5 x this); step_start and duration in integration steps from the end "
               "of burn-in; realization r of every point uses the same potential when N and the "
               "run length agree (common random numbers)")


def versions() -> dict[str, str]:
    out = {}
    for package in ("jaxslip", "jax", "jaxlib", "diffrax", "equinox", "numpy", "xarray",
                    "h5netcdf"):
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
                  "measurable maximum-likelihood b")
    lost = (lost & ok).assign_attrs(
        long_name="instability is lost: no large events (paper Sec. IV C, Fig. 7)",
        criterion=f"at most a fraction {regimes.max_large_fraction:g} of the events has mu > 0")
    return vanish, lost


def build_dataset(points: ScanPoints, results: dict[int, dict], settings: dict,
                  config_hash: str, realizations: int, keep_events: bool,
                  regimes: ScanRegimes, run_info: dict) -> xr.Dataset:
    """Assemble the finished tasks' results (any order) into the scan's dataset."""
    import xarray as xr

    n = points.size
    dims = points.dims
    data = {}
    for name in COUNTS:
        data[name] = _per_point(results, n, name, np.int64, -1)
    for name in STATISTICS:
        data[name] = _per_point(results, n, name, float, math.nan)
    data["status"] = _per_point(results, n, "status", object, "missing").astype(str)
    data["message"] = _per_point(results, n, "message", object, "").astype(str)
    variables = {name: (dims, value.reshape(points.shape),
                        {"long_name": _DESCRIPTIONS[name]}) for name, value in data.items()}
    per_realization = np.full((n, realizations), -1, np.int64)
    for result in results.values():
        per_realization[np.asarray(result["points"])] = result["n_events_realization"]
    variables["n_events_realization"] = (
        (*dims, "realization"), per_realization.reshape(*points.shape, realizations),
        {"long_name": _DESCRIPTIONS["n_events_realization"]})
    coords = _coords(points)
    coords["realization"] = ("realization", np.arange(realizations))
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
    ds.attrs["regimes"] = json.dumps({"min_small_events": regimes.min_small_events,
                                      "max_large_fraction": regimes.max_large_fraction})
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
    columns = {name: (np.concatenate(parts) if parts else
                      np.zeros(0, float if name == "moment" else np.int64))
               for name, parts in pieces.items()}
    event_point = np.concatenate(point_of_event) if point_of_event else np.zeros(0, np.int64)
    if event_point.size:  # points in C order, events of a point in the order found
        keep = np.argsort(event_point, kind="stable")
        event_point = event_point[keep]
        columns = {name: value[keep] for name, value in columns.items()}
    variables = {f"event_{name}": ("event", value) for name, value in columns.items()}
    with np.errstate(divide="ignore"):
        variables["event_mu"] = ("event", np.log(columns["moment"]),
                                 {"long_name": "magnitude mu = ln M"})
    variables["event_point"] = ("event", event_point,
                                {"long_name": "C-order index of the scan point"})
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
