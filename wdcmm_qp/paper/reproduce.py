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

With ``workers > 1`` the runs and then the figures are jobs of a process pool
(:func:`wdcmm_qp.infra.parallel.process_pool`; CasADi functions do not pickle, so each worker
builds its own :class:`Kinematics` once and reuses it). A figure job starts as soon as the runs
it draws are done. ``workers = 1`` does everything in this process with one shared
:class:`Kinematics`. Both give identical arrays.
"""

from __future__ import annotations

import platform
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ..config import RunConfig, make_run_config
from ..errors import ConfigError, SimulationError
from ..infra.files import check_out_dir, json_text
from ..infra.lock import OutputLock
from ..infra.parallel import available_cores, process_pool
from ..kinematics import Kinematics
from ..result import SimulationResult, ensure_out_dir
from ..robot import Robot, load_robot
from .claims import CIRCLE_S1, CIRCLE_S2, V_S1, V_S2, Claim, evaluate_claims
from .figures import FIGURES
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


# -- jobs (module level so that a process pool can run them) -----------------------------------
_KIN: dict[str, tuple[Robot, Kinematics]] = {}


def _model(robot: str) -> tuple[Robot, Kinematics]:
    """The robot and its one :class:`Kinematics` in this process (built on first use)."""
    if robot not in _KIN:
        rob = load_robot(robot)
        _KIN[robot] = (rob, Kinematics(rob))
    return _KIN[robot]


def _config(robot: Robot, spec: RunSpec, rd: Reading, dt: float, integrator: str | None) -> RunConfig:
    """The run configuration of one run under a reading."""
    return make_run_config(robot, spec.formulation, rd.trajectory(spec.task), dt=dt,
                           **rd.simulate_options(integrator))


def _run_job(robot: str, spec: RunSpec, reading: str, dt: float, integrator: str | None,
             out_dirs: list[str]) -> tuple[SimulationResult, str | None, float, list[tuple[Path, Path]]]:
    """Simulate one run under a reading and save it in each of ``out_dirs``; (result, error or None, seconds, files)."""
    from ..adaptive import simulate_adaptive
    from ..simulator import simulate

    t0 = time.perf_counter()
    rob, kin = _model(robot)
    rd = get_reading(reading)
    error = None
    opts = rd.simulate_options(integrator)
    try:
        if _adaptive(spec, opts):
            res = simulate_adaptive(rob, spec.formulation, rd.trajectory(spec.task), dt=dt, kinematics=kin, **opts)
        else:
            res = simulate(rob, spec.formulation, rd.trajectory(spec.task), dt=dt, kinematics=kin,
                           compiled=_compiled(spec, opts), **opts)  # validated as _config() before the workers start
    except SimulationError as exc:
        if exc.result is None:
            raise
        res, error = exc.result, str(exc)
    files = [res.save(d, spec.name) for d in out_dirs]
    return res, error, time.perf_counter() - t0, files


def _compiled(spec: RunSpec, opts: dict[str, Any]) -> bool:
    """Whether a run goes through the compiled RK4 loop (closed-form laws under RK4; the same arrays
    to <= 1e-10 rad, docs/performance.md)."""
    from ..formulation import load_formulation
    from ..kernels.run import CLOSED_FORM_LAWS

    return opts["integrator"] == "rk4" and load_formulation(spec.formulation).law in CLOSED_FORM_LAWS


def _adaptive(spec: RunSpec, opts: dict[str, Any]) -> bool:
    """Whether a run is integrated by scipy's adaptive method with the closed-form law's rate in compiled
    code (:mod:`wdcmm_qp.adaptive`; the arrays of the Python path to round-off, well within rtol/atol)."""
    from ..adaptive import applies
    from ..formulation import load_formulation

    return applies(load_formulation(spec.formulation).law, opts["integrator"])


def _run_key(rd: Reading, spec: RunSpec, integrator: str | None) -> str:
    """What makes a run: two readings with the same key share it."""
    return json_text([rd.trajectory(spec.task).to_dict(), spec.formulation, rd.simulate_options(integrator)],
                     sort_keys=True)


def _figure_job(robot: str, name: str, runs: dict[str, SimulationResult], out_dir: str) -> tuple[Path, float]:
    """Draw one figure; returns (PNG path, seconds)."""
    from .figures import make_figures

    t0 = time.perf_counter()
    path = make_figures(runs, _model(robot)[1], out_dir, [name])[name]
    return path, time.perf_counter() - t0


def _replay_job(robot: str, name: str, res: SimulationResult, out_dir: str) -> tuple[Path, float]:
    """Write one run's replay page ``<name>.html``; returns (path, seconds)."""
    from ..replay import write_replay

    t0 = time.perf_counter()
    path = write_replay(res, Path(out_dir) / f"{name}.html", kinematics=_model(robot)[1], name=name)
    return path, time.perf_counter() - t0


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
    rob, kin = _model(robot)  # validates the robot here; serves the claims (and inline jobs)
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
    from .. import __version__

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
    pool = process_pool(n_workers)
    timings: dict[str, float] = {}
    fig_paths: dict[str, Path] = {}
    paths: dict[str, Path] = {}
    try:
        pending: dict[Future, tuple[str, Any]] = {}
        for members in jobs.values():
            n0, s0 = members[0]
            dirs = [str(outcomes[n].out_dir) for n, _ in members]
            pending[pool.submit(_run_job, robot, s0, n0, dt, integrator, dirs)] = ("run", members)
        figure_jobs = list(FIGURES) if figures else []
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                kind, what = pending.pop(fut)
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
                        pending[pool.submit(_replay_job, robot, s.name, res, str(out))] = ("replay", s.name)
                n0, s0 = what[0]
                say(f"{s0.name} ({', '.join(n for n, _ in what)}): {s0.task} under {s0.scheme} ({s0.formulation}), "
                    f"{len(res.t)} steps, {sec:.2f} s{'  STOPPED EARLY: ' + err if err else ''}")
                if all(len(oc.runs) == len(RUNS) for oc in outcomes.values()):
                    timings["simulations_s"] = time.perf_counter() - t_start
                for fig in [f for f in figure_jobs if all(r in main.runs for r in f.runs)]:
                    figure_jobs.remove(fig)
                    sub = {r: main.runs[r] for r in fig.runs}
                    pending[pool.submit(_figure_job, robot, fig.name, sub, str(out))] = ("figure", fig.name)
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    timings["figures_s"] = sum(v for k, v in timings.items() if k.startswith("figure:"))
    timings["replays_s"] = sum(v for k, v in timings.items() if k.startswith("replay:"))
    t0 = time.perf_counter()
    for oc in outcomes.values():
        oc.runs = {s.name: oc.runs[s.name] for s in RUNS}  # report order, not completion order
        oc.claims = evaluate_claims(oc.runs, kin)
    timings["claims_s"] = time.perf_counter() - t0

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
