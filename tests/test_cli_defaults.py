"""Help that says what runs (issue 29, item 8): every default a subcommand's `--help` prints is
the value the command hands on to the library.

Each command runs with its defaults (and a few runs with one flag that makes another flag's default
matter, such as `--init random` for `--delta`), with the library call it makes replaced by a spy
that records its arguments and stops: nothing is integrated. For every flag whose help names a
default, a pattern captures the printed default from the help text and a getter reads what the
spy received, in the CLI's words (a boundary's name, a solver's name); the two must agree. The list
is whole: a flag whose help says "default" without an entry here fails, and so does an entry
whose pattern does not match its help. Cost: about 3 s (no compilation).
"""

from __future__ import annotations

import dataclasses
import functools
import re
from pathlib import Path

import jax
import numpy as np
import optax
import pytest
import xarray as xr

import jaxslip
import jaxslip._fit
import jaxslip._paper
import jaxslip._plotting
import jaxslip._statistics as st
from jaxslip._cli import (
    _catalog as catalog_command,
    _fit as fit_command,
    _run as run_command,
    _scan as scan_command,
)
from jaxslip._cli._main import _build_parser, main
from jaxslip._fit import GaussNewton
from jaxslip._gradients import Smoothed
from jaxslip._integration import solver_name
from jaxslip._io import boundary_name, initial_to_dict
from jaxslip._io._models import LAWS
from jaxslip._model import PRESETS
from jaxslip._scans._tasks import _default_members


class Stop(Exception):
    """Raised by a spy once it has recorded the call it replaces."""


@dataclasses.dataclass
class Call:
    args: tuple
    kwargs: dict


def _spy(record: list, name: str, stop: bool, returns):
    def spy(*args, **kwargs):
        record.append((name, Call(args, kwargs)))
        if stop:
            raise Stop
        return returns

    return spy


# Spies: (module, attribute, name in the record, stop there?, value returned if not stopping).
SIMULATE_SPIES = [(jaxslip, "simulate", "simulate", True, None)]
FIT_SPIES = [
    (jaxslip._fit, "prepare_ensembles", "prepare_ensembles", False, [None]),
    (jaxslip._fit, "fit", "fit", False, None),
    (jaxslip._fit, "profile_fit", "profile_fit", True, None),
    (fit_command, "_output_path", "out", False, Path("fit.json")),
    # the reach check of a free offset reads a scan kept with jaxslip: not what is tested here
    (fit_command, "check_reach", "check_reach", False, None),
]
FIT_ARGV = ["fit", "--params", "k", "--profile"]
# `jaxslip catalog` (issue 28): a catalog and its statistics stand in for the file's
CATALOG_STAND_IN = jaxslip.Catalog.from_values([1.0, 1.1, 1.0, 1.2, 1.5, 1.0, 1.1, 1.3])
CATALOG_SPIES = [
    (jaxslip, "read_catalog", "read_catalog", False, CATALOG_STAND_IN),
    (
        jaxslip,
        "catalog_statistics",
        "catalog_statistics",
        False,
        jaxslip.catalog_statistics(CATALOG_STAND_IN, completeness=1.0),
    ),
    (jaxslip, "catalog_curve", "catalog_curve", True, None),
    (catalog_command, "_output_path", "out", False, Path("curve.csv")),
]
CL_FIT_SPIES = [
    (jaxslip, "fit_carlson_langer", "fit_carlson_langer", True, None),
    (fit_command, "_output_path", "out", False, Path("fit.json")),
    # the reach check of a free offset reads a scan kept with jaxslip: not what is tested here
    (fit_command, "check_reach", "check_reach", False, None),
]
DRAWING = [
    (jaxslip._plotting, "plot_magnitude_distribution", "draw", False, None),
    (jaxslip._plotting, "save_figure", "save_figure", True, None),
]


class _SavedStandIn:
    """A results file for `summary` and `plot`, which call its `summary` (recorded) first."""

    def __init__(self, path: Path, record: list):
        self.path, self.record, self.cycle_steps = path, record, 5000
        one = {name: [1] for name in ("moment", "duration", "n_blocks", "n_points")}
        self.events = jaxslip.Events(**one, step_start=[0], first_block=[0], last_block=[0])
        self.meta = {"n_param_sets": 1, "N": 8, "param_sets": [{}], "realizations": 1, "cycles": 1}

    def summary(self, **kwargs):
        self.record.append(("summary", Call((), kwargs)))
        raise Stop


class _DrawnStandIn(_SavedStandIn):
    def summary(self, **kwargs):
        self.record.append(("summary", Call((), kwargs)))


def _invocations(tmp: Path):
    """(key, argv, spies, stand-in results file or None) of every recorded invocation."""
    curve = str(jaxslip.write_target_curve(tmp / "curve.csv", [-4.0, -3.0], [-1.0, -2.0]))
    scan_file = tmp / "grid.nc"
    xr.Dataset({"n_events": ("point", [1])}, attrs={"format": "jaxslip.scan"}).to_netcdf(
        scan_file, engine="h5netcdf"
    )
    return [
        ("run", ["run"], SIMULATE_SPIES + [(run_command, "_output_path", "out", False, Path("x"))]),
        ("run random", ["run", "--init", "random"], SIMULATE_SPIES),
        ("run atol", ["run", "--solver", "tsit5", "--atol", "1e-8"], SIMULATE_SPIES),
        ("run rtol", ["run", "--solver", "tsit5", "--rtol", "1e-5"], SIMULATE_SPIES),
        ("run cl", ["run", "--model", "carlson-langer"], SIMULATE_SPIES),
        ("scan", ["scan"], [(scan_command, "scan", "scan", True, None)]),
        (
            "scan cl",
            ["scan", "--model", "carlson-langer"],
            [(scan_command, "scan", "scan", True, None)],
        ),
        ("fit", [*FIT_ARGV, "--target", curve], FIT_SPIES),
        ("fit b", [*FIT_ARGV, "--target-b", "0.5"], FIT_SPIES),
        (
            "fit cl",
            ["fit", "--params", "alpha", "--target", curve, "--model", "carlson-langer"],
            CL_FIT_SPIES,
        ),
        ("catalog", ["catalog", "stand-in.csv", "--out", "curve.csv"], CATALOG_SPIES),
        ("fit random", [*FIT_ARGV, "--target-b", "0.5", "--initial-state", "random"], FIT_SPIES),
        (
            "fit atol",
            [*FIT_ARGV, "--target-b", "0.5", "--solver", "tsit5", "--atol", "1e-8"],
            FIT_SPIES,
        ),
        (
            "fit rtol",
            [*FIT_ARGV, "--target-b", "0.5", "--solver", "tsit5", "--rtol", "1e-5"],
            FIT_SPIES,
        ),
        (
            "fit free",
            [*FIT_ARGV, "--target", curve, "--magnitude-offset", "free"]
            + ["--normalized-over", "observed"],
            FIT_SPIES,
        ),
        (
            "fit adam",
            [*FIT_ARGV, "--target-b", "0.5", "--optimizer", "adam"],
            FIT_SPIES + [(optax, "adam", "adam", False, optax.sgd(0.1))],
        ),
        (
            "fit central",
            [*FIT_ARGV, "--target-b", "0.5", "--estimator", "central-differences"],
            FIT_SPIES,
        ),
        ("summary", ["summary", "stand-in.npz"], [], _SavedStandIn),
        ("plot", ["plot", "stand-in.npz"], DRAWING, _DrawnStandIn),
        (
            "plot-scan",
            ["plot-scan", str(scan_file), "--x", "k", "--y", "gamma"],
            [
                (scan_command, "plot_scan", "plot_scan", False, None),
                (scan_command, "save_figure", "save_figure", True, None),
            ],
        ),
        # --no-simulate: no run, a report of what is stored (nothing) at the default path
        (
            "reproduce",
            ["reproduce", "--out", str(tmp / "paper"), "--no-simulate", "--quiet"],
            [(jaxslip._paper._reproduce, "write_report", "write_report", True, None)],
        ),
    ]


@pytest.fixture(scope="module")
def handed_on(tmp_path_factory):
    """{key: [(name, Call)]}: what each invocation handed to the library."""
    tmp = tmp_path_factory.mktemp("defaults")
    patch = pytest.MonkeyPatch()
    records = {}
    try:
        for key, argv, spies, *stand_in in _invocations(tmp):
            patch.chdir(tmp)  # `--out`'s defaults name files here; nothing is written
            records[key] = record = []
            for module, attribute, name, stop, returns in spies:
                patch.setattr(module, attribute, _spy(record, name, stop, returns))
            if stand_in:
                saved = stand_in[0](tmp / "stand-in.npz", record)
                patch.setattr(jaxslip, "load_run", lambda path, saved=saved: saved)
                record.append(("load_run", Call((saved.path,), {})))
            with pytest.raises(Stop):
                main(argv)
            patch.undo()
    finally:
        patch.undo()
    return records, tmp


# ------------------------------------------------------------------------------------------------
# Where each flag's value ends up


def _call(record, name) -> Call:
    calls = [call for n, call in record if n == name]
    assert calls, f"the command never called {name}"
    return calls[0]


@dataclasses.dataclass
class View:
    """The objects a model flag ends up in, whichever library call received them."""

    params: object
    chain: object
    integrator: object
    events: object
    kwargs: dict


def simulate_view(record) -> View:
    call = _call(record, "simulate")
    kw = call.kwargs
    return View(call.args[0], call.args[1], kw["integrator"], kw["events"], kw)


def scan_view(record) -> View:
    kw = _call(record, "scan").kwargs
    return View(kw["params"], kw["chain"], kw["integrator"], kw["events"], kw)


def fit_view(record) -> View:
    call = _call(record, "prepare_ensembles")
    kw = call.kwargs
    return View(call.args[1], call.args[2], kw["integrator"], kw["events"], kw)


def _preset_name(params) -> str:
    names = [n for n, v in PRESETS.items() if jaxslip.Params(**v).as_dict() == params.as_dict()]
    return names[0] if names else repr(params.as_dict())


def _is_presets(view, name):
    value = float(getattr(view.params, name))
    return "the preset's" if value == PRESETS["standard"][name] else value


def _dt(view):
    if view.integrator.dt is None and view.params.default_dt() == 0.0002 / float(view.params.v):
        return "0.0002/v"
    return view.integrator.dt


def _law(params) -> str:
    return next(name for name, cls in LAWS.items() if type(params.law) is cls)


def _model_flags(view, key: str) -> dict:
    """Entries of the model, numerics and event flags that run, fit and scan share."""
    return {
        "preset": (r"default (\w+)(?:$| or)", key, lambda r: _preset_name(view(r).params)),
        "N": (r"\(default (\d+)\)", key, lambda r: view(r).chain.n_blocks),
        **{
            name: (r"\(default: (the preset's)\)", key, lambda r, n=name: _is_presets(view(r), n))
            for name in ("s1", "s2", "k", "d", "v", "gamma")
        },
        "boundary": (r"\(default (\w+)\)", key, lambda r: boundary_name(view(r).chain.boundary)),
        "dt": (r"\(default (0\.0002/v)\)", key, lambda r: _dt(view(r))),
        "solver": (r"\(default (\w+)", key, lambda r: solver_name(view(r).integrator.solver)),
        "sample_every": (r"\(default (\d+)\)", key, lambda r: view(r).integrator.sample_every),
        "precision": (
            r"\(default (\w+)\)",
            key,
            lambda r: np.dtype(view(r).integrator.dtype).name,
        ),
        "seed": (r"\(default (\d+)\)", key, lambda r: view(r).kwargs["seed"]),
        "threshold_factor": (
            r"\(default ([\d.]+)\)",
            key,
            lambda r: float(view(r).events.threshold_factor),
        ),
    }


def _tolerances(view, key_atol: str, key_rtol: str) -> dict:
    return {
        "rtol": (
            r"default ([\de.-]+) with --atol",
            key_atol,
            lambda r: view(r).integrator.stepsize_controller.rtol,
        ),
        "atol": (
            r"default ([\de.-]+) with --rtol",
            key_rtol,
            lambda r: view(r).integrator.stepsize_controller.atol,
        ),
    }


def _carlson_langer_flags(view, key: str) -> dict:
    return {
        name: (r"\(default ([\d.]+)\)", key, lambda r, n=name: float(getattr(view(r).params, n)))
        for name in ("l", "alpha", "sigma", "nu")
    }


def _initial_kind(view):
    return lambda r: initial_to_dict(view(r).chain.initial)["kind"]


def _fit_call(r) -> Call:
    return _call(r, "fit")


def _target(r):
    return _call(r, "prepare_ensembles").args[0][0]


RUN = {
    **_model_flags(simulate_view, "run"),
    **_tolerances(simulate_view, "run atol", "run rtol"),
    "init": (r"\((uniform), default\)", "run", _initial_kind(simulate_view)),
    "delta": (
        r"default ([\d.]+)\)",
        "run random",
        lambda r: float(simulate_view(r).chain.initial.delta),
    ),
    "cycles": (r"\(default ([\d.]+);", "run", lambda r: simulate_view(r).kwargs["cycles"]),
    "burn_cycles": (
        r"\(default ([\d.]+);",
        "run",
        lambda r: simulate_view(r).kwargs["burn_cycles"],
    ),
    "realizations": (
        r"\(default (\d+);",
        "run",
        lambda r: simulate_view(r).kwargs["realizations"],
    ),
    "connectivity": (
        r"^(\d) \(nearest neighbours, default\)",
        "run",
        lambda r: simulate_view(r).events.connectivity,
    ),
    "out": (r"\(default ([\w.]+)\)", "run", lambda r: str(_call(r, "out").args[0])),
    "model": (
        r"^([\w-]+) \(paper Eq\. 5, default\)",
        "run",
        lambda r: "random-potential" if isinstance(simulate_view(r).params, jaxslip.Params) else "",
    ),
    # the Carlson-Langer chain's flags, and its lengths, from `run --model carlson-langer`
    **_carlson_langer_flags(simulate_view, "run cl"),
    "law": (
        r"(\d+) \(stuck while f < 1, default\)",
        "run cl",
        lambda r: _law(simulate_view(r).params),
    ),
    "event_reading": (
        r"(\w+) \(connected clusters of slipping cells, default\)",
        "run cl",
        lambda r: simulate_view(r).events.reading,
    ),
    "cycles (carlson-langer)": (
        r"; ([\d.]+) plate units with --model carlson-langer",
        "run cl",
        lambda r: simulate_view(r).kwargs["cycles"],
    ),
    "burn_cycles (carlson-langer)": (
        r"; ([\d.]+) plate units with --model carlson-langer",
        "run cl",
        # None is handed on: the plan's own default, read from a plan made with it
        lambda r: (
            jaxslip.make_plan(
                simulate_view(r).params,
                jaxslip.Chain(4, initial=jaxslip.RandomOffsets(0.002)),
                cycles=1.0,
                burn_cycles=simulate_view(r).kwargs["burn_cycles"],
            ).burn_travel
        ),
    ),
    "realizations (carlson-langer)": (
        r"; (\d+) with --model carlson-langer",
        "run cl",
        lambda r: simulate_view(r).kwargs["realizations"],
    ),
}

SCAN = {
    **_model_flags(scan_view, "scan"),
    "preset": (r"(\w+) \(default\)", "scan", lambda r: _preset_name(scan_view(r).params)),
    "N": (r"\(default (\d+)\)", "scan", lambda r: scan_view(r).chain.n_blocks),
    "init": (
        r"^initial state: (uniform) \(default;",
        "scan",
        _initial_kind(scan_view),
    ),
    "init (carlson-langer)": (
        r"random with --delta ([\d.]+) for carlson-langer",
        "scan cl",
        lambda r: float(scan_view(r).chain.initial.delta),
    ),
    "cycles": (r"\(default ([\d.]+)\)", "scan", lambda r: scan_view(r).kwargs["cycles"]),
    "burn_cycles": (r"\(default ([\d.]+)\)", "scan", lambda r: scan_view(r).kwargs["burn_cycles"]),
    "realizations": (r"\(default (\d+)\)", "scan", lambda r: scan_view(r).kwargs["realizations"]),
    "connectivity": (r"^(\d) \(default\)", "scan", lambda r: scan_view(r).events.connectivity),
    "event_reading": (r"^(\w+) \(default\)", "scan", lambda r: scan_view(r).events.reading),
    "bin_width": (
        r"\(default ([\d.]+)\)",
        "scan",
        lambda r: scan_view(r).kwargs["statistics"].bin_width,
    ),
    "window": (
        r"\(default: (automatic), per point\)",
        "scan",
        lambda r: "automatic" if scan_view(r).kwargs["statistics"].window is None else "",
    ),
    "n_bootstrap": (
        r"\(default (\d+)\)",
        "scan",
        lambda r: scan_view(r).kwargs["statistics"].n_bootstrap,
    ),
    "members_per_task": (
        r"\(default (\d+) per CPU device",
        "scan",
        # None is handed on: the task layout's default, per local device
        lambda r: (
            (scan_view(r).kwargs["batching"].members_per_task or _default_members())
            // jax.local_device_count()
        ),
    ),
    "out": (r"\(default ([\w.]+)\)", "scan", lambda r: str(scan_view(r).kwargs["out"])),
    "model": (
        r"^([\w-]+) \(default\)",
        "scan",
        lambda r: "random-potential" if isinstance(scan_view(r).params, jaxslip.Params) else "",
    ),
    "law": (r"\(default (\d+)\)", "scan cl", lambda r: _law(scan_view(r).params)),
    **_carlson_langer_flags(scan_view, "scan cl"),
}

FIT = {
    **_model_flags(fit_view, "fit"),
    **_tolerances(fit_view, "fit atol", "fit rtol"),
    "delta": (
        r"default ([\d.]+)\)",
        "fit random",
        lambda r: float(fit_view(r).chain.initial.delta),
    ),
    "cycles": (r"\(default ([\d.]+)\)", "fit", lambda r: fit_view(r).kwargs["cycles"]),
    "burn_cycles": (r"\(default ([\d.]+)\)", "fit", lambda r: fit_view(r).kwargs["burn_cycles"]),
    "realizations": (r"\(default (\d+)\)", "fit", lambda r: fit_view(r).kwargs["realizations"]),
    "connectivity": (
        r"^(\d) \(nearest neighbours, default\)",
        "fit",
        lambda r: fit_view(r).events.connectivity,
    ),
    "window": (r"\(default ([-\d. ]+)\)", "fit b", lambda r: _target(r).window),
    # the curve file's `# bin_width:` line, else 0.25: this curve has none
    "bin_width": (r"else ([\d.]+)\)", "fit", lambda r: _target(r).bin_width),
    # the reach check (issue 28) reads its scan before the spies' calls; tests/
    # test_catalog_reach.py checks that the kept scan refuses a curve out of reach
    "reach_scan": (r"\(default: (the one kept with jaxslip)", None, None),
    "cl_step": (
        r"\(default ([\d.]+)\)",
        "fit cl",
        lambda r: _call(r, "fit_carlson_langer").kwargs["relative_step"],
    ),
    "model": (
        r"^([\w-]+) \(paper Eq\. 5, default\)",
        "fit",
        lambda r: "random-potential" if isinstance(fit_view(r).params, jaxslip.Params) else "",
    ),
    "law": (
        r"(\d+) \(stuck while f < 1, default\)",
        "fit cl",
        lambda r: _law(_call(r, "fit_carlson_langer").args[2]),
    ),
    **{
        name: (
            r"\(default ([\d.]+)\)",
            "fit cl",
            lambda r, n=name: float(getattr(_call(r, "fit_carlson_langer").args[2], n)),
        )
        for name in ("l", "alpha", "sigma", "nu")
    },
    # the Carlson-Langer fit reads its events on the lattice (fit_carlson_langer's runs);
    # another reading is refused (tests/test_fit_carlson_langer.py)
    "event_reading": (r"(\w+) \(connected clusters of slipping cells, default\)", None, None),
    "curve_binning": (
        r"^how the curves were binned: (\w+) \(default:",
        "fit",
        lambda r: _target(r).binning,
    ),
    "magnitude_offset": (
        r"a number \(default ([\d.]+)\)",
        "fit",
        lambda r: float(_target(r).magnitude_offset),
    ),
    "offset_bounds": (
        r"\(default: (wherever the curves overlap the model's events)\)",
        "fit free",
        lambda r: (
            "wherever the curves overlap the model's events"
            if _target(r).magnitude_offset.bounds is None
            else _target(r).magnitude_offset.bounds
        ),
    ),
    "normalized_over": (
        r"^(all): P normalized by all the model's events \(the paper's, default\)",
        "fit",
        lambda r: "all" if isinstance(_target(r).normalization, jaxslip.AllEvents) else "",
    ),
    "observed_range": (
        r"\(default: (the curve's bins)\)",
        "fit free",
        lambda r: (
            "the curve's bins"
            if _target(r).normalization.mu_range is None
            else _target(r).normalization.mu_range
        ),
    ),
    "target_correlation": (r"^.*: ([\w-]+) \(default:", "fit", lambda r: _target(r).correlation),
    "init": (
        r"\(default: (the preset/flags)\)",
        "fit",
        lambda r: (
            "the preset/flags"
            if _fit_call(r).kwargs["init"] is None
            and _preset_name(fit_view(r).params) == "standard"
            else _fit_call(r).kwargs["init"]
        ),
    ),
    "bounds": (
        r"\(default: (physical, RK4-stable)\)",
        "fit",
        lambda r: (
            "physical, RK4-stable"
            if _fit_call(r).kwargs["bounds"] is None
            else _fit_call(r).kwargs["bounds"]
        ),
    ),
    "iterations": (r"\(default (\d+)\)", "fit", lambda r: _fit_call(r).kwargs["steps"]),
    "optimizer": (
        r"^(damped Gauss-Newton) on a median of the recent Jacobians \(default\)",
        "fit",
        lambda r: (
            "damped Gauss-Newton"
            if isinstance(_fit_call(r).kwargs["optimizer"], GaussNewton)
            else ""
        ),
    ),
    "learning_rate": (r"\(default ([\d.]+):", "fit adam", lambda r: _call(r, "adam").args[0]),
    "max_step": (
        r"\(default ([\d.]+);",
        "fit",
        lambda r: _fit_call(r).kwargs["optimizer"].max_step,
    ),
    "max_step (carlson-langer)": (
        r"--model carlson-langer ([\d.]+)\)",
        "fit cl",
        lambda r: _call(r, "fit_carlson_langer").kwargs["optimizer"].max_step,
    ),
    "estimator": (
        r"\(default (\w+),",
        "fit",
        lambda r: "smoothed" if isinstance(_fit_call(r).kwargs["estimator"], Smoothed) else "",
    ),
    # central differences' own flag, its default where they are chosen
    "span": (
        r"\(default ([\d.]+)\)",
        "fit central",
        lambda r: _fit_call(r).kwargs["estimator"].span,
    ),
    "directions": (
        r"\(default (\d+)\)",
        "fit",
        lambda r: _fit_call(r).kwargs["estimator"].n_directions,
    ),
    "scale": (r"\(default ([\d.]+)\)", "fit", lambda r: _fit_call(r).kwargs["estimator"].scale),
    "relax_cycles": (r"\(default ([\d.]+)\)", "fit", lambda r: fit_view(r).kwargs["relax_cycles"]),
    "initial_state": (r"; default (\w+)\)", "fit", _initial_kind(fit_view)),
    "fit_seed": (r"\(default (\d+)\)", "fit", lambda r: _fit_call(r).kwargs["seed"]),
    "out": (r"; default ([\w.]+)\)", "fit", lambda r: str(_call(r, "out").args[0])),
    "profile_points": (
        r"odd, default (\d+)\)",
        "fit",
        lambda r: _call(r, "profile_fit").kwargs["points"],
    ),
    "profile_cycles": (
        r"\(default: (--cycles)\)",
        "fit",
        # None is handed on: profile_fit then runs the ensembles' own length (its docstring)
        lambda r: "--cycles" if _call(r, "profile_fit").kwargs["cycles"] is None else "",
    ),
    # Drawn after the fit, which the spies stop before: test_cli_fit.py's tiny fit checks that
    # `--out fit.json` writes fit.png beside it.
    "plot": (r"\(default: (the --out name with \.png)\)", None, None),
}

SUMMARY = {
    "window": (
        r"\(default: (most populated bin to -1), the paper's mu_0\)",
        "summary",
        lambda r: (
            "most populated bin to -1"
            if _call(r, "summary").kwargs["window"] is None and st.AUTOMATIC_WINDOW_END == -1.0
            else _call(r, "summary").kwargs["window"]
        ),
    ),
    "bin_width": (
        r"\(default ([\d.]+)\)",
        "summary",
        lambda r: _call(r, "summary").kwargs["bin_width"],
    ),
}

PLOT = {
    "out_dir": (
        r"\(default: (the results file's folder)\)",
        "plot",
        lambda r: (
            "the results file's folder"
            if Path(_call(r, "save_figure").args[1]).parent == _call(r, "load_run").args[0].parent
            else _call(r, "save_figure").args[1]
        ),
    ),
    "bin_width": (
        r"\(default ([\d.]+)\)",
        "plot",
        lambda r: (
            _call(r, "draw").kwargs["bin_width"]
            if _call(r, "draw").kwargs["bin_width"] == _call(r, "summary").kwargs["bin_width"]
            else None
        ),
    ),
}

PLOT_SCAN = {
    "estimator": (
        r"(ml) \(maximum likelihood, default\)",
        "plot-scan",
        lambda r: {"maximum_likelihood": "ml"}.get(_call(r, "plot_scan").kwargs["estimator"]),
    ),
    "out": (
        r"\(default (<stem>_phase\.png beside the scan file)\)",
        "plot-scan",
        lambda r: (
            "<stem>_phase.png beside the scan file"
            if Path(_call(r, "save_figure").args[1]).name == "grid_phase.png"
            else _call(r, "save_figure").args[1]
        ),
    ),
}

REPRODUCE = {
    "report": (
        r"\(default (DIR/REPRODUCTION\.md)\)",
        "reproduce",
        lambda r: (
            "DIR/REPRODUCTION.md"
            if _call(r, "write_report").kwargs["report"] is None
            else _call(r, "write_report").kwargs["report"]
        ),
    ),
}

CATALOG = {
    "kind": (r"default (\w+)$", "catalog", lambda r: _call(r, "read_catalog").kwargs["kind"].name),
    "magnitude_scale": (
        r"\(default ([\d.]+)\)",
        "catalog",
        lambda r: _call(r, "read_catalog").kwargs["kind"].scale,
    ),
    "bin_width": (
        r"\(default: (the rounding step),",
        "catalog",
        # None is handed on: catalog_statistics then bins by the rounding step (its docstring)
        lambda r: (
            "the rounding step"
            if _call(r, "catalog_statistics").kwargs["bin_width"] is None
            else ""
        ),
    ),
    "upper": (
        r"default: (every event)\)",
        "catalog",
        lambda r: "every event" if _call(r, "catalog_curve").kwargs["upper"] is None else "",
    ),
    "bootstrap": (
        r"\(default (\d+)\)",
        "catalog",
        lambda r: _call(r, "catalog_statistics").kwargs["bootstrap"],
    ),
    "seed": (
        r"\(default (\d+)\)",
        "catalog",
        lambda r: _call(r, "catalog_statistics").kwargs["seed"],
    ),
    "completeness": (
        r"^Mc: (auto) \(default\)",
        "catalog",
        lambda r: (
            "auto"
            if isinstance(
                _call(r, "catalog_statistics").kwargs["completeness"], jaxslip.MaximumCurvature
            )
            else ""
        ),
    ),
}

ENTRIES = {
    "catalog": CATALOG,
    "run": RUN,
    "scan": SCAN,
    "fit": FIT,
    "summary": SUMMARY,
    "plot": PLOT,
    "plot-scan": PLOT_SCAN,
    "reproduce": REPRODUCE,
}


@functools.cache
def _subparsers():
    parser = _build_parser()
    (commands,) = [a for a in parser._actions if a.dest == "command"]
    return commands.choices


def _same(printed: str, value) -> bool:
    """The printed default against the value handed on, in the value's own type."""
    if isinstance(value, tuple):
        return tuple(float(x) for x in printed.split()) == tuple(float(v) for v in value)
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool):
        return float(printed) == float(value)
    return printed == value


def test_every_printed_default_is_in_the_list():
    for command, parser in _subparsers().items():
        entries = ENTRIES.get(command, {})
        for action in parser._actions:
            if action.help and re.search(r"\bdefault\b", action.help):
                assert action.dest in entries, (command, action.dest, action.help)
        # ... and every entry names a flag the command has
        dests = {action.dest for action in parser._actions}
        assert {name.split(" (")[0] for name in entries} <= dests, command


@pytest.mark.parametrize(
    "command, name",
    [(command, name) for command, entries in ENTRIES.items() for name in entries],
)
def test_printed_default_is_what_the_command_hands_on(command, name, handed_on):
    records, _ = handed_on
    pattern, key, getter = ENTRIES[command][name]
    dest = name.split(" (")[0]
    (action,) = [a for a in _subparsers()[command]._actions if a.dest == dest]
    found = re.search(pattern, action.help)
    assert found, f"{command} --{dest}'s help {action.help!r} does not match {pattern!r}"
    if getter is None:
        return  # the reason is beside the entry
    value = getter(records[key])
    assert _same(found.group(1), value), (command, dest, found.group(1), value)


def test_fit_help_prints_the_fit_s_lengths_not_run_s(capsys):
    # The bug of issue 29: `fit --help` printed run's 40 cycles, 100 burn-in cycles and 16
    # realizations, while a fit uses 3, 20 and 8.
    assert main(["fit", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default 40" not in text and "(default 100" not in text and "(default 16" not in text
    assert "per gradient estimate (default 3)" in text and "ensemble (default 8)" in text
    assert "--save-positions" not in text  # refused by a fit: not offered
