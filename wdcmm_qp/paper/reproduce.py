"""Reproduce the paper's section IV: the four runs, the figures, and the claims report.

Runs (Table I; paper section IV): the circle under Scheme 1 (formulation ``scheme1``, eta = 0) and
Scheme 2 (``wdcmm``, eta = 0.01), the V path under Scheme 2 and, as a counterpart the paper does not
show, Scheme 1. Each is written as ``<run>.npz`` + ``<run>.json`` (:meth:`SimulationResult.save`);
then the figures (:mod:`wdcmm_qp.paper.figures`), ``claims.json`` and ``report.md``
(:mod:`wdcmm_qp.paper.claims`, :mod:`wdcmm_qp.paper.report`).

With ``workers > 1`` the runs and then the figures are jobs of a process pool
(:func:`wdcmm_qp.infra.parallel.process_pool`; CasADi functions do not pickle, so each worker
builds its own :class:`Kinematics` once and reuses it). A figure job starts as soon as the runs
it draws are done. ``workers = 1`` does everything in this process with one shared
:class:`Kinematics`. Both give identical arrays.
"""

from __future__ import annotations

import math
import platform
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, wait
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from ..errors import ConfigError, SimulationError
from ..formulation import load_formulation
from ..infra.parallel import available_cores, process_pool
from ..kinematics import Kinematics
from ..result import SimulationResult, ensure_out_dir
from ..robot import Robot, load_robot
from ..simulator import INTEGRATORS
from ..tasks import make_task
from .claims import CIRCLE_S1, CIRCLE_S2, V_S1, V_S2, Claim, evaluate_claims
from .figures import FIGURES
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
class ReproduceReport:
    """What :func:`reproduce` did.

    Attributes:
        out_dir: the output directory.
        runs: the results by run name (a run that stopped early holds what was recorded).
        claims: the evaluated claims of section IV.
        paths: every file written, by key (``<run>.npz``, ``<run>.json``, figure names, ``report``, ``claims``).
        wall_time_s: wall time of the whole reproduction [s].
        timings: ``simulations_s`` (wall time until every run was done), ``claims_s``, ``figures_s``
            (the figure jobs' summed time; they overlap the runs), ``run:<name>`` and ``figure:<name>``
            (each job's own time) [s].
        params: dt, integrator, robot, workers, version, the runs, date, cores, Python version.
        errors: run name -> why it stopped early (empty when every run completed).
    """

    out_dir: Path
    runs: dict[str, SimulationResult]
    claims: list[Claim]
    paths: dict[str, Path]
    wall_time_s: float
    timings: dict[str, float] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)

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


def _run_job(robot: str, spec: RunSpec, dt: float, integrator: str,
             out_dir: str) -> tuple[SimulationResult, str | None, float, tuple[Path, Path]]:
    """Simulate one run and save it; returns (result, error or None, seconds, (npz, json))."""
    from ..simulator import simulate

    t0 = time.perf_counter()
    rob, kin = _model(robot)
    error = None
    try:
        res = simulate(rob, spec.formulation, make_task(spec.task), dt=dt, integrator=integrator, kinematics=kin)
    except SimulationError as exc:
        if exc.result is None:
            raise
        res, error = exc.result, str(exc)
    files = res.save(out_dir, spec.name)
    return res, error, time.perf_counter() - t0, files


def _figure_job(robot: str, name: str, runs: dict[str, SimulationResult], out_dir: str) -> tuple[Path, float]:
    """Draw one figure; returns (PNG path, seconds)."""
    from .figures import make_figures

    t0 = time.perf_counter()
    path = make_figures(runs, _model(robot)[1], out_dir, [name])[name]
    return path, time.perf_counter() - t0


def default_workers() -> int:
    """Worker processes used by default: the cores available (at most one per run), at least 1."""
    return max(1, min(available_cores(), len(RUNS)))


def _check(dt: float, integrator: str, workers: int | None) -> None:
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite positive time step [s], got {dt!r}", name="dt", value=dt)
    if integrator not in INTEGRATORS:
        raise ConfigError(f"unknown integrator {integrator!r}; known: {list(INTEGRATORS)}",
                          name="integrator", value=integrator)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}", name="workers", value=workers)


def reproduce(
    out_dir: str | Path = "results/paper",
    *,
    dt: float = 0.01,
    integrator: str = "rk4",
    robot: str = "wmsdm",
    figures: bool = True,
    workers: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> ReproduceReport:
    """Run the paper's four simulations, write them, the figures, ``claims.json`` and ``report.md``.

    Args:
        out_dir: output directory (created; checked writable before any work).
        dt: time step of every run [s] (RK4 step).
        integrator: ``rk4`` or a scipy method (see :func:`wdcmm_qp.simulate`).
        robot: shipped robot name or robot TOML path (default: the paper's WMSDM).
        figures: draw the PNG figures.
        workers: worker processes (default :func:`default_workers`); 1 runs everything in this process.
        progress: called with a one-line message as each job ends.

    Returns:
        A :class:`ReproduceReport`. Runs that stop early are kept (partial arrays written) and listed
        in ``errors``; the claims about them do not hold.

    Raises:
        OutputError: ``out_dir`` cannot be written.
        ConfigError: a bad dt, integrator, robot or worker count (before any simulation).
    """
    from .. import __version__

    t_start = time.perf_counter()
    out = ensure_out_dir(out_dir)
    _check(dt, integrator, workers)
    n_workers = workers if workers is not None else default_workers()
    rob, kin = _model(robot)  # validates the robot here; serves the claims (and inline jobs)
    for s in RUNS:  # formulations and initial states valid for this robot, before any worker starts
        load_formulation(s.formulation)
        make_task(s.task).initial_p(rob.n_arm)
    say = progress or (lambda _msg: None)
    params: dict[str, Any] = {
        "robot": rob.name, "dt_s": dt, "integrator": integrator, "workers": n_workers, "version": __version__,
        "runs": [vars(s) for s in RUNS], "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "cores": available_cores(), "python": platform.python_version()}

    pool = process_pool(n_workers)
    runs: dict[str, SimulationResult] = {}
    errors: dict[str, str] = {}
    timings: dict[str, float] = {}
    fig_paths: dict[str, Path] = {}
    paths: dict[str, Path] = {}
    try:
        pending: dict[Future, tuple[str, Any]] = {
            pool.submit(_run_job, robot, s, dt, integrator, str(out)): ("run", s) for s in RUNS}
        figure_jobs = list(FIGURES) if figures else []
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                kind, what = pending.pop(fut)
                if kind == "run":
                    res, err, sec, files = fut.result()
                    runs[what.name] = res
                    paths[f"{what.name}.npz"], paths[f"{what.name}.json"] = files
                    timings[f"run:{what.name}"] = sec
                    if err:
                        errors[what.name] = err
                    say(f"{what.name}: {what.task} under {what.scheme} ({what.formulation}), {len(res.t)} steps, "
                        f"{sec:.2f} s{'  STOPPED EARLY: ' + err if err else ''}")
                    if len(runs) == len(RUNS):
                        timings["simulations_s"] = time.perf_counter() - t_start
                    for fig in [f for f in figure_jobs if all(r in runs for r in f.runs)]:
                        figure_jobs.remove(fig)
                        sub = {r: runs[r] for r in fig.runs}
                        pending[pool.submit(_figure_job, robot, fig.name, sub, str(out))] = ("figure", fig.name)
                else:
                    fig_paths[what], sec = fut.result()
                    timings[f"figure:{what}"] = sec
                    say(f"{fig_paths[what].name}: {sec:.2f} s")
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    runs = {s.name: runs[s.name] for s in RUNS}  # report order, not completion order
    timings["figures_s"] = sum(v for k, v in timings.items() if k.startswith("figure:"))
    t0 = time.perf_counter()
    claims = evaluate_claims(runs, kin)
    timings["claims_s"] = time.perf_counter() - t0

    figs = {f.name: fig_paths[f.name] for f in FIGURES if f.name in fig_paths}
    paths.update(figs)
    paths["claims"] = out / "claims.json"
    paths["report"] = out / "report.md"
    run_rows = [{"name": s.name, "scheme": s.scheme, "seconds": timings[f"run:{s.name}"],
                 "metrics": runs[s.name].metrics} for s in RUNS]
    wall = time.perf_counter() - t_start
    write_claims_json(paths["claims"], claims, params=params, wall_time_s=wall)
    write_report(paths["report"], claims, params=params, run_rows=run_rows, figures=figs, wall_time_s=wall,
                 timings=timings)
    wall = time.perf_counter() - t_start
    return ReproduceReport(out, runs, claims, paths, wall, timings, params, errors)

