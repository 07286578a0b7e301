"""Reproduction of the paper: the runs behind every figure and claim, stored, then used.

`reproduce(out)` runs the `Job`s of `paper_jobs()` (skipping those whose results are already
stored with the same specification, `_jobs.py`), then draws the figures (`_figures.py`, with the
figure functions of `_plots.py`) and writes the report (`_report.py`: the claims of `_claims.py`,
measured by `_magnitude_statistics.py` and `_time_statistics.py` on the `Curve`s of `_curve.py`,
and the sensitivity study of `_sensitivity.py`) from the stored runs only. Layout of `out`:

- `data/<job>.npz` (`jaxslip.save_run` files; one per realization for jobs that keep positions,
  `data/<job>_r<j>.npz`) and `data/<job>.json` (the job's specification and wall time);
- `figures/fig<n>.png`;
- the report, `REPRODUCTION.md` (or the `report=` path).

Paper scale (`quick=False`): every distribution curve has 8 independent realizations of 250
loading cycles after the paper's 100 burn-in cycles (2000 collected cycles per curve, as the
paper's ~2200 of one run), or, for N = 100 and 150, as many events from fewer cycles. `quick=True`
keeps every job but shortens it to a few cycles (for CI and the notebook).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from ._figures import draw_figures
from ._jobs import Stored, is_stored, run_jobs
from ._report import write_report


def reproduce(
    out: str | Path,
    *,
    quick: bool = False,
    report: str | Path | None = None,
    rerun: bool = False,
    simulate_missing: bool = True,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> Path:
    """Run (or reuse) every job, draw every figure and write the report; returns its path.

    **Arguments:**

    - `out`: folder for `data/`, `figures/` and (by default) `REPRODUCTION.md`.
    - `quick`: a few cycles per curve (minutes) instead of paper scale.
    - `report`: where to write the report (default `out/REPRODUCTION.md`).
    - `rerun`: simulate again even where results are stored.
    - `simulate_missing`: `False` writes figures and a (partial) report from what is stored.
    - `progress`: progress bars of the runs; `log`: where the progress lines go.

    **Example:**

    ```python
    import jaxslip
    jaxslip.reproduce("reproduction-quick", quick=True)
    ```
    """
    start = time.perf_counter()
    if simulate_missing:
        run_jobs(out, quick=quick, rerun=rerun, progress=progress, log=log)
    stored = Stored(out, quick)
    figures = {}
    data = stored.out / "data"
    if all(is_stored(data, job) for job in stored.jobs.values()):
        figures = draw_figures(out, quick=quick, stored=stored, log=log)
    else:
        log("figures: skipped, some runs are missing")
    path = write_report(out, quick=quick, report=report, stored=stored, figures=figures, log=log)
    log(f"done in {time.perf_counter() - start:.0f} s")
    return path


if __name__ == "__main__":  # background runs: python -m jaxslip._paper._reproduce OUT [--quick]
    import sys

    run_jobs(sys.argv[1], quick="--quick" in sys.argv[2:])
