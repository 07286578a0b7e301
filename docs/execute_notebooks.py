"""Execute every notebook in `notebooks/` and store its outputs, so that the site (and GitHub)
show their figures.

    python docs/execute_notebooks.py [--quick [NAME ...]] [--only NAME ...] [--timeout SECONDS]

Each notebook runs top to bottom in `notebooks/` (its own folder, so that its relative paths
such as `../benchmarks/results` hold) with the inline matplotlib backend, and is written back in
place with its outputs. Full settings by default; `--quick` sets `JAXSLIP_NOTEBOOK_QUICK=1` (the
tests' quick mode) for every notebook, `--quick NAME ...` for those named only (four notebooks
are committed from their quick mode: docs/examples.md says which and why). A notebook
that raises is reported and left unchanged; the exit status is then 1. New notebooks are picked
up with no edit (every `notebooks/*.ipynb`). Run it under `nice -n 19` on a shared machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def execute(path: Path, *, quick: bool, timeout: int) -> float:
    """Run one notebook in its folder and write it back with its outputs; return the seconds."""
    import nbformat
    from nbclient import NotebookClient

    env = {"MPLBACKEND": "module://matplotlib_inline.backend_inline"}
    if quick:
        env["JAXSLIP_NOTEBOOK_QUICK"] = "1"
    else:
        env["JAXSLIP_NOTEBOOK_QUICK"] = "0"
    saved = {key: os.environ.get(key) for key in env}
    os.environ.update(env)  # the kernel inherits this process's environment
    try:
        notebook = nbformat.read(path, as_version=4)
        start = time.perf_counter()
        NotebookClient(
            notebook,
            timeout=timeout,
            kernel_name="python3",
            resources={"metadata": {"path": str(path.parent)}},
        ).execute()
        seconds = time.perf_counter() - start
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    nbformat.write(notebook, path)
    return seconds


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick",
        nargs="*",
        metavar="NAME",
        help="the tests' quick mode: for every notebook, or for those named",
    )
    parser.add_argument("--only", nargs="+", metavar="NAME", help="notebook names, e.g. quickstart")
    parser.add_argument("--timeout", type=int, default=1800, help="seconds per cell (default 1800)")
    args = parser.parse_args(argv)
    paths = sorted(NOTEBOOKS.glob("*.ipynb"))

    def names(given: list[str]) -> set[str]:
        wanted = {name.removesuffix(".ipynb") for name in given}
        unknown = wanted - {p.stem for p in paths}
        if unknown:
            parser.error(f"no notebook named {', '.join(sorted(unknown))} in {NOTEBOOKS}")
        return wanted

    if args.only:
        paths = [p for p in paths if p.stem in names(args.only)]
    quick = set() if args.quick is None else names(args.quick) or {p.stem for p in paths}
    failed = []
    total = 0.0
    for path in paths:
        mode = "quick" if path.stem in quick else "full"
        print(f"{path.name}: running ({mode} settings) ...", flush=True)
        try:
            seconds = execute(path, quick=path.stem in quick, timeout=args.timeout)
        except Exception as error:  # noqa: BLE001 (a cell raised or timed out: report, go on)
            failed.append(path.name)
            print(f"{path.name}: FAILED: {type(error).__name__}: {error}", flush=True)
            continue
        total += seconds
        print(f"{path.name}: {seconds:.0f} s", flush=True)
    print(f"{len(paths) - len(failed)} notebook(s) executed in {total:.0f} s", flush=True)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
