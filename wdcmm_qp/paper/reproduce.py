"""Reproduce the paper's section IV: the four runs, the figures, and the claims report.

Runs (Table I; paper section IV): the circle under Scheme 1 (formulation ``scheme1``, eta = 0) and
Scheme 2 (``wdcmm``, eta = 0.01), the V path under Scheme 2 and, as a counterpart the paper does not
show, Scheme 1. Each is written as ``<run>.npz`` + ``<run>.json`` (:meth:`SimulationResult.save`);
then the figures (:mod:`wdcmm_qp.paper.figures`), the replay pages ``<run>.html``
(:mod:`wdcmm_qp.replay`), ``claims.json`` and ``report.md`` (:mod:`wdcmm_qp.paper.claims`,
:mod:`wdcmm_qp.paper.report`).

Readings (:mod:`wdcmm_qp.paper.readings`): the paper does not print where the circle lies, which
way it is traversed, how the V is timed at its corner, nor the integrator. The runs are made
under one reading (``reading``, by default the one the study of these choices supports; its
runs and figures at the top of ``out_dir``) and, for the claim x reading table, under every
other reading in ``compare`` (runs in ``out_dir/readings/<name>/``; a run that two readings
share is simulated once).

With ``workers > 1`` the runs, figures and replay pages are jobs (:mod:`wdcmm_qp.paper.jobs`) of
worker processes (:func:`wdcmm_qp.infra.parallel.worker_processes`, the fork server started
before the inputs are checked), handed out by rank (:class:`wdcmm_qp.infra.jobs.JobQueue`,
:data:`RANK`): the runs of ``reading`` first, each figure as soon as the runs it draws are done,
then the longest jobs. One worker draws every figure (:data:`FIGURE_WORKER`; it imports the
plotting library while the first runs are made). Each reading's claims are evaluated in this
process as soon as its runs are done. ``workers = 1`` does everything in this process with one
shared :class:`Kinematics`. Both give identical arrays.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ..config import RunConfig, make_run_config
from ..errors import ConfigError
from ..infra.files import check_out_dir, json_text
from ..infra.jobs import JobQueue
from ..infra.lock import OutputLock
from ..infra.parallel import available_cores, start_workers, worker_processes
from ..kinematics import Kinematics
from ..result import SimulationResult, ensure_out_dir
from ..robot import Robot
from .claims import CIRCLE_S1, CIRCLE_S2, V_S1, V_S2, Claim, evaluate_claims
from .figures import FIGURES
from .jobs import adaptive, figure_job, model, replay_job, run_job, warm_up_figures
from .readings import DEFAULT_READING, READINGS, Reading, get_reading
from .report import write_claims_json, write_report


@dataclass(frozen=True)
class RunSpec:
    """One run of the reproduction: its name (file stem), task, formulation and the paper's scheme label."""

    name: str
    task: str
    formulation: str
    scheme: str


RUNS: tuple[RunSpec, ...] = (
    RunSpec(CIRCLE_S1, "circle", "scheme1", "Scheme 1"),
    RunSpec(CIRCLE_S2, "circle", "wdcmm", "Scheme 2"),
    RunSpec(V_S2, "v", "wdcmm", "Scheme 2"),
    RunSpec(V_S1, "v", "scheme1", "Scheme 1"),
)


RANK = {"warm-up": -1, "main run": 0, "figure": 1, "adaptive run": 2, "replay": 3, "run": 4}
"""Job order when workers are free (lower first): the runs the figures and replays wait for, then the
longest jobs, the short ones last."""

FIGURE_WORKER = 1
"""The worker that draws every figure (it alone imports matplotlib); the others make the runs first."""

PRELOAD = ("wdcmm_qp.simulator", "wdcmm_qp.paper.jobs")
"""Imported once by the fork server for every worker, and only these (not
:data:`wdcmm_qp.infra.parallel.PRELOAD`: the runs are closed-form laws, no QP solver; the server
is ready sooner); what only some jobs need (scipy's integrators, matplotlib) each worker imports
itself, while the other works."""


@dataclass
class ReadingOutcome:
    """One reading's runs and claims.

    Attributes:
        reading: the reading.
        out_dir: where its runs are written.
        runs: the results by run name.
        claims: every claim evaluated on these runs.
        errors: run name -> why it stopped early.
    """

    reading: Reading
    out_dir: Path
    runs: dict[str, SimulationResult] = field(default_factory=dict)
    claims: list[Claim] = field(default_factory=list)
    errors: dict[str, str] = field(default_factory=dict)

    @property
    def n_holds(self) -> int:
        """How many claims hold."""
        return sum(c.holds for c in self.claims)


@dataclass
class ReproduceReport:
    """What :func:`reproduce` did.

    Attributes:
        out_dir: the output directory.
        runs: the results by run name under ``reading`` (a run that stopped early holds what was recorded).
        claims: the evaluated claims of section IV under ``reading``.
        paths: every file written, by key (``<run>.npz``, ``<run>.json``, ``<run>.html``, figure names,
            ``report``, ``claims``).
        wall_time_s: wall time of the whole reproduction [s].
        timings: ``simulations_s`` (wall time until every run was done), ``claims_s``, ``figures_s`` and
            ``replays_s`` (the figure and replay jobs' summed time; they overlap the runs), ``run:<name>``,
            ``figure:<name>`` and ``replay:<name>`` (each job's own time) [s].
        params: dt, integrator, robot, workers, version, the runs, the readings, date, cores, Python version.
        errors: run name -> why it stopped early under ``reading`` (empty when every run completed).
        reading: the name of the reading of ``runs`` and ``claims``.
        readings: every evaluated reading's outcome by name, ``reading`` first.
    """

    out_dir: Path
    runs: dict[str, SimulationResult]
    claims: list[Claim]
    paths: dict[str, Path]
    wall_time_s: float
    timings: dict[str, float] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    reading: str = DEFAULT_READING
    readings: dict[str, ReadingOutcome] = field(default_factory=dict)

    @property
    def n_holds(self) -> int:
        """How many claims hold."""
        return sum(c.holds for c in self.claims)

    @property
    def complete(self) -> bool:
        """True if every run reached its task's end."""
        return not self.errors

    def claim(self, claim_id: str) -> Claim:
        """The claim with this id (KeyError if none)."""
        for c in self.claims:
            if c.id == claim_id:
                return c
        raise KeyError(claim_id)


def _config(robot: Robot, spec: RunSpec, rd: Reading, dt: float, integrator: str | None) -> RunConfig:
    """The run configuration of one run under a reading."""
    return make_run_config(robot, spec.formulation, rd.trajectory(spec.task), dt=dt,
                           **rd.simulate_options(integrator))


def _run_key(rd: Reading, spec: RunSpec, integrator: str | None) -> str:
    """What makes a run: two readings with the same key share it."""
    return json_text([rd.trajectory(spec.task).to_dict(), spec.formulation, rd.simulate_options(integrator)],
                     sort_keys=True)


def default_workers() -> int:
    """Worker processes used by default: the cores available (at most one per run), at least 1."""
    return max(1, min(available_cores(), len(RUNS)))


def _check(workers: int | None) -> None:
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)


def reproduce(
    out_dir: str | Path = "results/paper",
    *,
    reading: str = DEFAULT_READING,
    compare: Sequence[str] | None = None,
    dt: float = 0.01,
    integrator: str | None = None,
    robot: str = "wmsdm",
    figures: bool = True,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
    replays: bool = True,
) -> ReproduceReport:
    """Run the paper's four simulations under ``reading`` (and every reading in ``compare``), write them,
    the figures, ``claims.json`` and ``report.md``.

    Args:
        out_dir: output directory (created; checked writable before any work).
        reading: the reading of the main runs, figures and claims (default :data:`DEFAULT_READING`).
        compare: the other readings to evaluate every claim under (default: all of :data:`READINGS`;
            ``()`` for none).
        dt: time step of every run [s] (RK4 step, recording step).
        integrator: ``rk4`` or a scipy method for every run (default: each reading's own).
        robot: shipped robot name or robot TOML path (default: the paper's WMSDM).
        figures: draw the PNG figures (of ``reading``).
        replays: write each run's interactive replay page ``<run>.html`` (of ``reading``; docs/replay.md).
        workers: worker processes (default :func:`default_workers`); 1 runs everything in this process.
        progress: called with a one-line message as each job ends.

    Returns:
        A :class:`ReproduceReport`. Runs that stop early are kept (partial arrays written) and listed
        in ``errors``; the claims about them do not hold.

    Raises:
        OutputError: ``out_dir`` cannot be written, or is in use by another process (locked).
        ConfigError: a bad reading, dt, integrator, robot or worker count (before anything is written).
    """

    t_start = time.perf_counter()
    _check(workers)
    out = check_out_dir(out_dir)  # nothing is created before every input is checked
    names = [reading, *[n for n in (READINGS if compare is None else compare) if n != reading]]
    outcomes = {n: ReadingOutcome(get_reading(n), out if n == reading else out / "readings" / n) for n in names}
    n_workers = workers if workers is not None else default_workers()
    start_workers(n_workers, PRELOAD, common=False)  # the fork server's imports overlap the checks below
    rob, kin = model(robot)  # validates the robot here; serves the claims (and inline jobs)
    jobs: dict[str, list[tuple[str, RunSpec]]] = {}  # run key -> the (reading, run) pairs it serves
    for n, oc in outcomes.items():
        for s in RUNS:  # every run's configuration valid for this robot, before any worker starts
            _config(rob, s, oc.reading, dt, integrator)
            jobs.setdefault(_run_key(oc.reading, s, integrator), []).append((n, s))
    with OutputLock(out, command="wdcmm-qp reproduce"):
        return _reproduce(out, outcomes, jobs, reading, dt, integrator, robot, figures, n_workers, progress,
                          rob, kin, t_start, replays)


def _reproduce(out: Path, outcomes: dict[str, ReadingOutcome], jobs: dict[str, list[tuple[str, RunSpec]]],
               reading: str, dt: float, integrator: str | None, robot: str, figures: bool, n_workers: int,
               progress: Callable[[str], None] | None, rob: Robot, kin: Kinematics,
               t_start: float, replays: bool = True) -> ReproduceReport:
    """The runs, figures and reports of :func:`reproduce` (inputs checked, ``out`` locked)."""
    from ..version import __version__

    ensure_out_dir(out)
    for oc in outcomes.values():
        if oc.out_dir != out:
            ensure_out_dir(oc.out_dir)
    say = progress or (lambda _msg: None)
    params: dict[str, Any] = {
        "robot": rob.name, "dt_s": dt, "integrator": integrator or outcomes[reading].reading.integrator,
        "workers": n_workers, "version": __version__, "runs": [vars(s) for s in RUNS], "reading": reading,
        "readings": {n: oc.reading.to_dict() for n, oc in outcomes.items()},
        "date": datetime.now(UTC).isoformat(timespec="seconds"), "cores": available_cores(),
        "python": platform.python_version()}

    main = outcomes[reading]
    workers = worker_processes(n_workers, PRELOAD)
    timings: dict[str, float] = {"claims_s": 0.0}
    fig_paths: dict[str, Path] = {}
    paths: dict[str, Path] = {}
    try:
        queue = JobQueue(workers)
        if figures:  # the figures' worker imports the plotting library while the first runs are made
            queue.add(RANK["warm-up"], ("warm-up", None), warm_up_figures, worker=FIGURE_WORKER)
        for members in jobs.values():
            n0, s0 = members[0]
            dirs = [str(outcomes[n].out_dir) for n, _ in members]
            adaptive_run = adaptive(s0, outcomes[n0].reading.simulate_options(integrator))
            rank = RANK["main run"] if any(n == reading for n, _ in members) else \
                RANK["adaptive run"] if adaptive_run else RANK["run"]
            queue.add(rank, ("run", members), run_job, robot, s0, n0, dt, integrator, dirs)
        figure_jobs = list(FIGURES) if figures else []
        while queue:
            for (kind, what), fut in queue.done():
                if kind == "warm-up":
                    fut.result()
                    continue
                if kind == "replay":
                    paths[f"{what}.html"], timings[f"replay:{what}"] = fut.result()
                    continue
                if kind == "figure":
                    fig_paths[what], sec = fut.result()
                    timings[f"figure:{what}"] = sec
                    say(f"{fig_paths[what].name}: {sec:.2f} s")
                    continue
                res, err, sec, files = fut.result()
                for (n, s), (npz, js) in zip(what, files, strict=True):
                    oc = outcomes[n]
                    oc.runs[s.name] = res
                    prefix = "" if n == reading else f"readings/{n}/"
                    paths[f"{prefix}{s.name}.npz"], paths[f"{prefix}{s.name}.json"] = npz, js
                    timings[f"run:{prefix}{s.name}"] = sec
                    if err:
                        oc.errors[s.name] = err
                for n, s in what:
                    if replays and n == reading:
                        queue.add(RANK["replay"], ("replay", s.name), replay_job, robot, s.name, res, str(out))
                n0, s0 = what[0]
                say(f"{s0.name} ({', '.join(n for n, _ in what)}): {s0.task} under {s0.scheme} ({s0.formulation}), "
                    f"{len(res.t)} steps, {sec:.2f} s{'  STOPPED EARLY: ' + err if err else ''}")
                if all(len(oc.runs) == len(RUNS) for oc in outcomes.values()):
                    timings["simulations_s"] = time.perf_counter() - t_start
                for fig in [f for f in figure_jobs if all(r in main.runs for r in f.runs)]:
                    figure_jobs.remove(fig)
                    sub = {r: main.runs[r] for r in fig.runs}
                    queue.add(RANK["figure"], ("figure", fig.name), figure_job, robot, fig.name, sub, str(out),
                              worker=FIGURE_WORKER)
                for oc in {outcomes[n].reading.name: outcomes[n] for n, _ in what}.values():
                    if len(oc.runs) == len(RUNS):  # the reading's claims while the workers go on
                        t0 = time.perf_counter()
                        oc.runs = {s.name: oc.runs[s.name] for s in RUNS}  # report order, not completion order
                        oc.claims = evaluate_claims(oc.runs, kin)
                        timings["claims_s"] += time.perf_counter() - t0
    finally:
        for w in workers:
            w.shutdown(wait=True, cancel_futures=True)
    timings["figures_s"] = sum(v for k, v in timings.items() if k.startswith("figure:"))
    timings["replays_s"] = sum(v for k, v in timings.items() if k.startswith("replay:"))

    figs = {f.name: fig_paths[f.name] for f in FIGURES if f.name in fig_paths}
    paths.update(figs)
    paths["claims"] = out / "claims.json"
    paths["report"] = out / "report.md"
    run_rows = [{"name": s.name, "scheme": s.scheme, "seconds": timings[f"run:{s.name}"],
                 "metrics": main.runs[s.name].metrics} for s in RUNS]
    by_reading = {n: (oc.reading, oc.claims) for n, oc in outcomes.items()}
    wall = time.perf_counter() - t_start
    write_claims_json(paths["claims"], main.claims, params=params, wall_time_s=wall, readings=by_reading)
    write_report(paths["report"], main.claims, params=params, run_rows=run_rows, figures=figs, wall_time_s=wall,
                 timings=timings, readings=by_reading)
    wall = time.perf_counter() - t_start
    return ReproduceReport(out, main.runs, main.claims, paths, wall, timings, params, main.errors, reading, outcomes)
