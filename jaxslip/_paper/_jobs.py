"""The runs of the reproduction: one `Job` per `simulate` call behind the paper's figures and
claims (`paper_jobs`), run and stored in `out/data` (`run_jobs`), and read back (`Stored`)."""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .._events import EventOptions
from .._integration import Integrator
from .._io import boundary_from_name, load_run, save_run
from .._model import PRESETS, Chain, Params, RandomOffsets, Uniform
from .._simulation import simulate

STANDARD = PRESETS["standard"]
FIG2 = PRESETS["fig2"]


@dataclasses.dataclass(frozen=True)
class Job:
    """One `simulate` call of the reproduction (one or several parameter sets, same realizations).

    - `name`: file stem in `data/`; `labels`: one curve name per parameter set.
    - `param_sets`: one dict of parameter overrides (on the standard set) per curve.
    - `n_blocks`, `boundary` (a name of `_io/_names.py`: "free", "free-literal", "periodic"),
      `initial` ("uniform"/"random"),
      `threshold_factor`, `connectivity`, `dt` (None: 0.0002/v): as in the paper's variants.
    - `realizations`, `cycles`, `burn_cycles`, `seed`: run length and randomness.
    - `positions`: keep x_i(t) at every step (then one single-realization run per seed
      `seed + j`, stored as `<name>_r<j>.npz`).
    - `sample_every`: steps per row of the event lattice (threshold `c v dt sample_every`).
    """

    name: str
    labels: tuple[str, ...]
    param_sets: tuple[dict, ...]
    realizations: int
    cycles: float
    burn_cycles: float
    n_blocks: int = 50
    boundary: str = "free"
    initial: str = "uniform"
    threshold_factor: float = 2.0
    connectivity: int = 4
    dt: float | None = None
    seed: int = 1
    positions: bool = False
    sample_every: int = 1

    def spec(self) -> dict:
        out = dataclasses.asdict(self)
        if self.sample_every == 1:  # specs written before the field existed stay valid
            del out["sample_every"]
        out["labels"], out["param_sets"] = list(self.labels), [dict(p) for p in self.param_sets]
        return out

    def params(self) -> Params:
        sets = [{**STANDARD, **p} for p in self.param_sets]
        if len(sets) == 1:
            return Params(**sets[0])
        return Params(**{n: np.array([s[n] for s in sets], float) for n in STANDARD})

    def chain(self) -> Chain:
        boundary = boundary_from_name(self.boundary)
        initial = {"uniform": Uniform(), "random": RandomOffsets(0.1)}[self.initial]
        return Chain(n_blocks=self.n_blocks, boundary=boundary, initial=initial)

    def files(self, data: Path) -> list[Path]:
        if self.positions:
            return [data / f"{self.name}_r{j}.npz" for j in range(self.realizations)]
        return [data / f"{self.name}.npz"]


def paper_jobs(quick: bool = False) -> list[Job]:
    """The runs of the reproduction, most important first.

    Full scale: 8 realizations x 250 cycles after 100 burn-in cycles per curve; runs that keep
    positions: a few cycles each. `quick`: 2 realizations x 2 cycles after 2 burn-in cycles.
    """
    r, c, b = (2, 2.0, 2.0) if quick else (8, 250.0, 100.0)
    pos_r, pos_c, pos_b = (2, 1.0, 2.0) if quick else (8, 4.0, 100.0)

    def curves(name, labels, sets, **kw):
        kw.setdefault("cycles", c)
        return Job(name, tuple(labels), tuple(sets), realizations=r, burn_cycles=b, **kw)

    def positions(name, label, overrides, realizations=pos_r):
        return Job(
            name,
            (label,),
            (overrides,),
            realizations=realizations,
            cycles=pos_c,
            burn_cycles=pos_b,
            positions=True,
            seed=101,
        )

    fig2 = {n: FIG2[n] for n in ("s1", "k", "gamma")}
    return [
        curves("fig5a", ("standard", "k320_gamma5"), ({}, {"k": 320.0, "gamma": 5.0})),
        positions("fig2_positions", "fig2", fig2),
        curves("fig5b", ("s1_30", "s1_90"), ({"s1": 30.0}, {"s1": 90.0})),
        curves(
            "fig7_8",
            ("s2_100", "gamma7", "k800", "k500"),
            ({"s2": 100.0}, {"gamma": 7.0}, {"k": 800.0}, {"k": 500.0}),
        ),
        positions("fig6_positions", "k320_gamma5", {"k": 320.0, "gamma": 5.0}, 1),
        positions("fig7_positions", "s2_100", {"s2": 100.0}, 1),
        curves("fig9_c1.5", ("dxmin_1.5",), ({},), threshold_factor=1.5),
        curves("fig9_c2.5", ("dxmin_2.5",), ({},), threshold_factor=2.5),
        curves("fig10_v0.005", ("v_0.005",), ({"v": 0.005},)),
        curves("fig10_v0.03", ("v_0.03",), ({"v": 0.03},)),
        curves("fig2_stats", ("fig2",), (fig2,)),
        curves(
            "sens_dt0.015",
            ("standard_dt0.015", "k320_gamma5_dt0.015"),
            ({}, {"k": 320.0, "gamma": 5.0}),
            dt=0.015,
        ),
        curves(
            "sens_conn8",
            ("standard_conn8", "k320_gamma5_conn8"),
            ({}, {"k": 320.0, "gamma": 5.0}),
            connectivity=8,
        ),
        # Eq. 5 read literally at the free ends (x_0 = x_1): the end blocks pulled inward by s1
        curves(
            "sens_literal",
            ("standard_literal", "k320_gamma5_literal"),
            ({}, {"k": 320.0, "gamma": 5.0}),
            boundary="free-literal",
        ),
        # N = 100, 150: as many events as 2000 cycles of N = 50 (events grow ~ N)
        curves("size_n100", ("N100",), ({},), n_blocks=100, cycles=c / 2),
        curves("size_n150", ("N150",), ({},), n_blocks=150, cycles=round(c / 3)),
        curves("periodic_n50", ("periodic_N50",), ({},), boundary="periodic"),
        curves(
            "periodic_n100",
            ("periodic_N100",),
            ({},),
            boundary="periodic",
            n_blocks=100,
            cycles=c / 2,
        ),
        curves(
            "literal_n100",
            ("literal_N100",),
            ({},),
            boundary="free-literal",
            n_blocks=100,
            cycles=c / 2,
        ),
        curves("random_initial", ("random_initial",), ({},), initial="random"),
        # the event lattice sampled every 10 or 67 steps ("one time unit in the figure is 67
        # time steps"), threshold 2 v (sampling interval)
        curves(
            "sens_sample10",
            ("standard_sample10", "k320_gamma5_sample10"),
            ({}, {"k": 320.0, "gamma": 5.0}),
            sample_every=10,
        ),
        curves(
            "sens_sample67",
            ("standard_sample67", "k320_gamma5_sample67"),
            ({}, {"k": 320.0, "gamma": 5.0}),
            sample_every=67,
        ),
    ]


def _stored_spec(data: Path, job: Job) -> dict | None:
    sidecar = data / f"{job.name}.json"
    if not sidecar.is_file() or not all(f.is_file() for f in job.files(data)):
        return None
    try:
        return json.loads(sidecar.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_stored(data: Path, job: Job) -> bool:
    """Whether `data` holds the results of exactly this job."""
    stored = _stored_spec(data, job)
    return stored is not None and stored.get("spec") == job.spec()


def run_job(job: Job, data: Path, *, progress: bool = False) -> float:
    """Simulate `job` and store its results in `data`; returns the wall time in seconds."""
    data.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    events = EventOptions(threshold_factor=job.threshold_factor, connectivity=job.connectivity)
    common = {
        "chain": job.chain(),
        "cycles": job.cycles,
        "burn_cycles": job.burn_cycles,
        "integrator": Integrator(dt=job.dt, sample_every=job.sample_every),
        "events": events,
        "progress": progress,
    }
    if job.positions:
        for j, path in enumerate(job.files(data)):
            run = simulate(
                job.params(), seed=job.seed + j, realizations=1, save_positions=True, **common
            )
            save_run(run, path)
    else:
        run = simulate(job.params(), seed=job.seed, realizations=job.realizations, **common)
        save_run(run, job.files(data)[0])
    wall = time.perf_counter() - start
    (data / f"{job.name}.json").write_text(
        json.dumps({"spec": job.spec(), "wall_time": wall}, indent=1)
    )
    return wall


def run_jobs(
    out: str | Path,
    *,
    quick: bool = False,
    rerun: bool = False,
    only: Callable[[Job], bool] | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
) -> dict[str, float]:
    """Run every job of `paper_jobs(quick)` not yet stored in `out/data`; returns the wall time
    of each job (stored ones: the time they took when they ran)."""
    data = Path(out) / "data"
    jobs = [j for j in paper_jobs(quick) if only is None or only(j)]
    walls = {}
    for index, job in enumerate(jobs, 1):
        if not rerun and is_stored(data, job):
            stored = _stored_spec(data, job) or {}  # ({}: removed since is_stored looked)
            walls[job.name] = float(stored.get("wall_time", float("nan")))
            log(f"[{index}/{len(jobs)}] {job.name}: stored ({walls[job.name]:.0f} s when run)")
            continue
        log(
            f"[{index}/{len(jobs)}] {job.name}: {', '.join(job.labels)}; {job.realizations} "
            f"realization(s) x {job.cycles:g} cycles after {job.burn_cycles:g}, N={job.n_blocks}"
        )
        walls[job.name] = run_job(job, data, progress=progress)
        log(f"[{index}/{len(jobs)}] {job.name}: done in {walls[job.name]:.0f} s")
    return walls


def load_job(out: str | Path, job: Job):
    """The stored `SavedRun`s of a job (one per file)."""
    return [load_run(path) for path in job.files(Path(out) / "data")]


def _jobs_by_name(quick: bool) -> dict[str, Job]:
    return {job.name: job for job in paper_jobs(quick)}


class Stored:
    """The stored runs of a reproduction, by curve label (loaded once each)."""

    def __init__(self, out: str | Path, quick: bool):
        self.out = Path(out)
        self.jobs = _jobs_by_name(quick)
        self._runs: dict[str, list] = {}

    def runs(self, job: str) -> list:
        if job not in self._runs:
            self._runs[job] = load_job(self.out, self.jobs[job])
        return self._runs[job]

    def curve_job(self, label: str) -> tuple[Job, int]:
        for job in self.jobs.values():
            if label in job.labels and not job.positions:
                return job, job.labels.index(label)
        raise KeyError(f"no curve {label!r} in the reproduction's jobs")

    def events(self, label: str):
        """(events, member, saved run) of the curve `label`."""
        job, index = self.curve_job(label)
        saved = self.runs(job.name)[0]
        keep = saved.param_index == index
        return saved.events.select(keep), saved.member[keep], saved

    def mu(self, label: str) -> np.ndarray:
        return self.events(label)[0].mu


def _run_note(job: Job) -> str:
    return (
        f"N={job.n_blocks}, {job.realizations} realization(s) x {job.cycles:g} cycles "
        f"after {job.burn_cycles:g}; dt=0.0002/v, dx_min={job.threshold_factor:g} v dt"
    )
