"""What the commands share: the usage error (one line `jaxslip: error: ...` on stderr, exit status
2) and the parser that raises it, and the helpers that turn `jaxslip run`'s flags into objects
(also used by `fit` and `scan`, so that every command spells and checks them alike)."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

import diffrax
import jax.numpy as jnp
import numpy as np

import jaxslip

from .._integration import solver_from_name
from .._io import law_from_name
from .._model import PRESETS

_PARAMETERS = {
    "s1": "spring constant between neighbouring blocks",
    "s2": "pulling-spring constant",
    "k": "depth of the random potential",
    "d": "width parameter of the potential wells",
    "v": "pulling speed (a loading cycle is 1/v)",
    "gamma": "viscous damping",
}
# The Carlson-Langer chain's parameters (`--model carlson-langer`) and their defaults, the
# literature's 1991 set (Carlson, Langer, Shaw & Tang 1991).
_CARLSON_LANGER = {
    "l": ("the coupling (l^2 between neighbouring blocks, 1 to the plate)", 6.0),
    "alpha": ("the velocity-weakening rate of the friction", 3.0),
    "sigma": ("the drop from static to dynamic friction (1991 law)", 0.01),
    "nu": ("the plate speed; 0 is the limit nu -> 0 (1991 law only)", 0.0),
}
MODEL_NAMES = ("random-potential", "carlson-langer")
_DEFAULT_CYCLES = 20.0  # of `scan` and `fit` (per point / per estimate); `run` has its own below
_DEFAULT_BURN_CYCLES = 100.0
# `jaxslip run` with no flags gives the standard set's statistics, not noise: 16 realizations
# (both cores) of 40 cycles after the paper's 100 burn-in cycles give a maximum-likelihood b with
# a standard error of about 0.016 (0.020 at 16 x 20, 0.028 at 8 x 40, measured: benchmarks/README,
# "Time to a result"), in about 20 s here.
_RUN_CYCLES = 40.0
_RUN_REALIZATIONS = 16
_PRECISIONS = {"float64": jnp.float64, "float32": jnp.float32}


class _UsageError(Exception):
    """A bad command line or input; becomes `jaxslip: error: ...` and exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would print the usage and exit; we want one line
        raise _UsageError(f"{message} (see `{self.prog} --help`)")


# The largest count a flag takes: every integer up to it is exact in float64 (the memory and
# cost estimates multiply counts in floating point); a count beyond it is a typo, not a run.
LARGEST_COUNT = 2**53


def _integer(text: str) -> int:
    """An integer, also written as `2e4` or `20_000`, of magnitude at most `LARGEST_COUNT`."""
    try:
        value = int(text)
    except ValueError:
        try:
            number = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not math.isfinite(number) or number != int(number):
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer")
        value = int(number)
    if abs(value) > LARGEST_COUNT:
        raise argparse.ArgumentTypeError(
            f"{text!r} is too large: at most 2**53 = {LARGEST_COUNT:.3g}"
        )
    return value


def _load_array(path: str, flag: str) -> np.ndarray:
    file = Path(path)
    if not file.is_file():
        raise _UsageError(f"{flag} {path}: no such file")
    try:
        array = np.load(file, allow_pickle=False)
    except (ValueError, OSError, EOFError) as error:
        raise _UsageError(
            f"{flag} {path} is not a NumPy .npy file ({error}); write one with numpy.save"
        ) from None
    if not isinstance(array, np.ndarray):
        array.close()
        raise _UsageError(
            f"{flag} {path} is an .npz archive; pass a single array written with numpy.save"
        )
    if not (np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)):
        raise _UsageError(f"{flag} {path} holds {array.dtype} values; it must hold real numbers")
    array = np.asarray(array, float)
    if not np.all(np.isfinite(array)):
        raise _UsageError(f"{flag} {path} contains NaN or inf; every value must be finite")
    return array


def _params(args) -> jaxslip.Params:
    values = dict(PRESETS[args.preset])
    values.update(
        {name: getattr(args, name) for name in _PARAMETERS if getattr(args, name) is not None}
    )
    return jaxslip.Params(**values)


def _carlson_langer_params(args, **overrides) -> jaxslip.CarlsonLangerParams:
    """`--law`, `--l`, `--alpha`, `--sigma`, `--nu` (the literature's 1991 set by default) as a
    `jaxslip.CarlsonLangerParams`; `overrides` (name -> value or array) take precedence."""
    values = {
        name: default if getattr(args, name, None) is None else getattr(args, name)
        for name, (_, default) in _CARLSON_LANGER.items()
    }
    values.update(overrides)
    return jaxslip.CarlsonLangerParams(
        **values, law=law_from_name(getattr(args, "law", None) or "1991")
    )


def _scan_model(args, fixed: dict, scanned) -> tuple:
    """`jaxslip scan`'s base parameters and integrator for `--model`: the defaults with the
    single values of `fixed` (the lists are the grid); the other model's flags are refused.
    `scanned` names the random potential's scannable flags. Sets `--init random --delta 0.002`
    for the Carlson-Langer chain when no `--init` is given."""
    if args.model == "carlson-langer":
        given = [f"--{n}" for n in scanned if getattr(args, n) is not None]
        given += [
            flag
            for flag, value, default in (
                ("--preset", args.preset, "standard"),
                ("--solver", args.solver, "rk4"),
                ("--rtol", args.rtol, None),
                ("--atol", args.atol, None),
                ("--sample-every", args.sample_every, 1),
                ("--precision", args.precision, "float64"),
                ("--threshold-factor", args.threshold_factor, (2.0,)),
            )
            if value != default
        ]
        if given:
            raise ValueError(
                f"{', '.join(given)} belong(s) to the random-potential model; drop "
                "it with --model carlson-langer"
            )
        if args.init is None:
            args.init, args.delta = "random", 0.002 if args.delta is None else args.delta
        params = _carlson_langer_params(
            argparse.Namespace(law=args.law),
            **{n: v for n, v in fixed.items() if n in _CARLSON_LANGER},
        )
        return params, jaxslip.Integrator(dt=args.dt)
    given = [f"--{n}" for n in ("law", *_CARLSON_LANGER) if getattr(args, n) is not None]
    if given:
        raise ValueError(
            f"{', '.join(given)} belong(s) to the Carlson-Langer chain; add --model carlson-langer"
        )
    values = dict(PRESETS[args.preset])
    values.update({n: v for n, v in fixed.items() if n in scanned})
    return jaxslip.Params(**values), _integrator(args)


def _initial(args):
    if args.positions is not None:
        if args.init is not None or args.delta is not None:
            raise _UsageError("--positions sets the initial state; drop --init/--delta")
        positions = _load_array(args.positions, "--positions")
        if positions.shape != (args.N,):
            raise _UsageError(
                f"--positions {args.positions} holds an array of shape "
                f"{positions.shape}, but the chain has --N {args.N} blocks; pass "
                f"a 1-D array of {args.N} positions (or set --N)"
            )
        return jaxslip.Given(positions)
    if args.init == "random":
        return jaxslip.RandomOffsets(0.1 if args.delta is None else args.delta)
    if args.delta is not None:
        raise _UsageError("--delta sets the width of random initial offsets; add --init random")
    return jaxslip.Uniform()


def _potential(args):
    if args.potential is None:
        return None
    depths = _load_array(args.potential, "--potential")
    if depths.ndim not in (1, 2):
        raise _UsageError(
            f"--potential {args.potential} holds an array of shape {depths.shape}; "
            "pass R[l] as a 1-D array (or 2-D: one row per realization)"
        )
    try:
        return jaxslip.Potential(depths)
    except ValueError as error:
        raise _UsageError(f"--potential {args.potential}: {error}") from None


def _integrator(args) -> jaxslip.Integrator:
    adaptive = args.rtol is not None or args.atol is not None
    if adaptive:
        rtol = 1e-6 if args.rtol is None else args.rtol
        atol = 1e-9 if args.atol is None else args.atol
        for flag, value in (("--rtol", rtol), ("--atol", atol)):
            if not (math.isfinite(value) and value > 0):
                raise _UsageError(f"{flag}={value} must be a positive tolerance, e.g. 1e-6")
        controller = diffrax.PIDController(rtol=rtol, atol=atol)
        if args.solver == "rk4":
            raise _UsageError(
                "--rtol/--atol need an adaptive solver with an error estimate; add "
                "--solver tsit5 (or dopri5, bosh3, ...)"
            )
    else:
        controller = diffrax.ConstantStepSize()
    return jaxslip.Integrator(
        solver=solver_from_name(args.solver),
        stepsize_controller=controller,
        dt=args.dt,
        sample_every=args.sample_every,
        dtype=_PRECISIONS[args.precision],
    )


def _output_path(text: str, flag: str = "--out") -> Path:
    """The output file of a command, checked before any work: not a folder, in a folder that
    exists and that a file can be written into (tried: a probe file is created and removed, so
    a read-only folder or file system is refused now, not after a long run)."""
    out = Path(text)
    if out.is_dir():
        raise _UsageError(f"{flag} {text} is a folder; name a file such as {out / 'run.npz'}")
    if not out.parent.is_dir():
        raise _UsageError(f"{flag} {text}: the folder {out.parent} does not exist; create it first")
    _check_writable(out.parent, flag, text)
    return out


def _check_writable(folder: Path, flag: str, text: str) -> None:
    """Refuse a folder in which no file can be created (results are written beside their final
    name and moved over it, so the folder must take new files)."""
    try:
        handle, probe = tempfile.mkstemp(dir=folder, prefix=".jaxslip-write-check-")
    except OSError as error:
        raise _UsageError(
            f"{flag} {text}: cannot write in the folder {folder} ({error.strerror or error}); "
            "choose a folder you can write to"
        ) from None
    os.close(handle)
    os.remove(probe)


def _describe(meta: dict) -> str:
    params = meta["param_sets"]
    text = ", ".join(f"{name}={value:g}" for name, value in params[0].items())
    if len(params) > 1:
        text = f"{len(params)} parameter sets"
    if meta.get("model") == "carlson-langer":
        return (
            f"Carlson-Langer chain ({meta['law']} law), N={meta['N']} ({meta['boundary']} "
            f"ends), {text}; {meta['realizations']} realization(s), {meta['cycles']:g} "
            f"plate units collected (mean) after {meta['burn_cycles']:g} of burn-in, seed "
            f"{meta['seed']}"
        )
    return (
        f"N={meta['N']} ({meta['boundary']} ends), {text}; {meta['realizations']} "
        f"realization(s) of {meta['cycles']:g} cycles after {meta['burn_cycles']:g} burn-in "
        f"cycles, seed {meta['seed']}"
    )


def _check_counts(args) -> None:
    """Refuse bad run lengths with the flag's name (the API would name its argument): the
    collection must collect something (> 0), the burn-in may be empty."""
    if args.steps is not None and args.steps <= 0:
        raise _UsageError(
            f"--steps {args.steps} must be a positive number of steps to collect (a run of "
            "none has no events)"
        )
    if args.burn_steps is not None and args.burn_steps < 0:
        raise _UsageError(f"--burn-steps {args.burn_steps} must be a non-negative number of steps")
    if args.cycles is not None and not (math.isfinite(args.cycles) and args.cycles > 0):
        raise _UsageError(
            f"--cycles {args.cycles} must be a finite, positive number of loading cycles to "
            "collect (a cycle is 1/v; a run of none has no events)"
        )
    if args.burn_cycles is not None and not (
        math.isfinite(args.burn_cycles) and args.burn_cycles >= 0
    ):
        raise _UsageError(
            f"--burn-cycles {args.burn_cycles} must be a finite, non-negative number of "
            "loading cycles (a cycle is 1/v)"
        )
    for flag, value in (
        ("--realizations", args.realizations),
        ("--sample-every", args.sample_every),
    ):
        if value is not None and value < 1:
            raise _UsageError(f"{flag} {value} must be a positive integer")


def _select_param_set(saved, param_set):
    n_sets = saved.meta["n_param_sets"]
    if param_set is None:
        if n_sets > 1:
            raise _UsageError(
                f"{saved.path} holds {n_sets} parameter sets; choose one with "
                f"--param-set 0..{n_sets - 1}"
            )
        return None
    if not 0 <= param_set < n_sets:
        raise _UsageError(
            f"--param-set {param_set} is out of range; {saved.path} holds "
            f"{n_sets} parameter set(s): 0..{n_sets - 1}"
        )
    return param_set


def _one_line(error: BaseException) -> str:
    return " ".join(str(error).split())


def _refuse_nan(args: argparse.Namespace) -> None:
    """Refuse NaN in any numeric flag of a command, before any work (no flag means anything by
    it: a NaN would run silently and give NaN statistics). `fit` calls it first: many of its
    flags reach the model only inside the fit."""
    for name, value in vars(args).items():
        values = value if isinstance(value, (list, tuple)) else [value]
        if any(isinstance(v, float) and math.isnan(v) for v in values):
            raise _UsageError(
                f"--{name.replace('_', '-')} nan is not a number; give a finite value (see "
                "`jaxslip --help`)"
            )
