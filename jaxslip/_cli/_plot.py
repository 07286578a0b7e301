"""`jaxslip plot`: plot P(mu) and the event times of a results file."""

from __future__ import annotations

from pathlib import Path

import jaxslip

from .. import _plotting as plots
from ._common import _integer, _select_param_set, _UsageError


def add_plot_command(commands) -> None:
    """Add `plot` to the subcommands of the `jaxslip` parser."""
    plot = commands.add_parser(
        "plot",
        allow_abbrev=False,
        help="plot P(mu) and the event times of a results file",
        description="Write <stem>_pmu.png (ln P(mu) with the fitted b line) and "
        "<stem>_events.png (magnitude against time in loading cycles).",
    )
    plot.add_argument("file", metavar="FILE.npz")
    plot.add_argument(
        "--out-dir",
        metavar="DIR",
        default=None,
        help="folder for the PNG files (default: the results file's folder)",
    )
    plot.add_argument(
        "--bin-width", type=float, default=0.25, help="histogram bin width in mu (default 0.25)"
    )
    plot.add_argument(
        "--param-set",
        type=_integer,
        default=None,
        help="which parameter set, for files holding several",
    )


def _plot(args) -> int:
    saved = jaxslip.load_run(args.file)
    index = _select_param_set(saved, args.param_set)
    out_dir = saved.path.parent if args.out_dir is None else Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise _UsageError(f"--out-dir {out_dir} is a file, not a folder")
    events = saved.events if index is None else saved.events.select(saved.param_index == index)
    if len(events) == 0:
        raise _UsageError(
            f"{saved.path} holds no events{'' if index is None else f' of --param-set {index}'}: "
            "nothing to plot; collect longer (--cycles) or lower --threshold-factor"
        )
    summary = saved.summary(param_index=index, bin_width=args.bin_width)
    meta = saved.meta
    params = meta["param_sets"][0 if index is None else index]
    title = (
        f"N={meta['N']}, "
        + ", ".join(f"{name}={value:g}" for name, value in params.items())
        + f"\n{meta['realizations']} realization(s), {meta['cycles']:g} cycles"
    )
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = saved.path.stem
    written = []
    figure = plots.plot_magnitude_distribution(
        events, bin_width=args.bin_width, fit=summary, title=title
    )
    written.append(plots.save_figure(figure, out_dir / f"{stem}_pmu.png"))
    figure = plots.plot_event_times(
        saved if index is None else events, cycle_steps=saved.cycle_steps, title=title
    )
    written.append(plots.save_figure(figure, out_dir / f"{stem}_events.png"))
    for path in written:
        print(path)
    return 0


PLOT_COMMANDS = {"plot": _plot}
