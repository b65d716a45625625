"""The jobs of :func:`wdcmm_qp.paper.reproduce.reproduce`: one run, one figure, one replay page.

Module-level functions, so that a process pool can run them. CasADi functions do not pickle, so
each worker process builds its robot's :class:`Kinematics` once (:func:`model`) and reuses it.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import SimulationError
from ..kinematics import Kinematics
from ..result import SimulationResult
from ..robot import Robot, load_robot
from .readings import get_reading

if TYPE_CHECKING:
    from .reproduce import RunSpec

_KIN: dict[str, tuple[Robot, Kinematics]] = {}


def model(robot: str) -> tuple[Robot, Kinematics]:
    """The robot and its one :class:`Kinematics` in this process (built on first use)."""
    if robot not in _KIN:
        rob = load_robot(robot)
        _KIN[robot] = (rob, Kinematics(rob))
    return _KIN[robot]


def run_job(robot: str, spec: RunSpec, reading: str, dt: float, integrator: str | None,
             out_dirs: list[str]) -> tuple[SimulationResult, str | None, float, list[tuple[Path, Path]]]:
    """Simulate one run under a reading and save it in each of ``out_dirs``; (result, error or None, seconds, files)."""
    from ..simulator import simulate, simulate_adaptive

    t0 = time.perf_counter()
    rob, kin = model(robot)
    rd = get_reading(reading)
    error = None
    opts = rd.simulate_options(integrator)
    try:
        if adaptive(spec, opts):
            res = simulate_adaptive(rob, spec.formulation, rd.trajectory(spec.task), dt=dt, kinematics=kin, **opts)
        else:
            res = simulate(rob, spec.formulation, rd.trajectory(spec.task), dt=dt, kinematics=kin,
                           compiled=_compiled(spec, opts), **opts)  # validated by reproduce() before any job
    except SimulationError as exc:
        if exc.result is None:
            raise
        res, error = exc.result, str(exc)
    first = res.save(out_dirs[0], spec.name)
    files = [first, *(_copy(first, Path(d)) for d in out_dirs[1:])]  # a shared run: the same files again
    return res, error, time.perf_counter() - t0, files


def _copy(files: tuple[Path, Path], out_dir: Path) -> tuple[Path, Path]:
    """The run files ``files`` (npz, json) written again into ``out_dir`` (both targets checked first,
    as :meth:`SimulationResult.save` does)."""
    from ..infra.files import atomic_write_bytes, ensure_out_dir
    from ..infra.manifest import check_target

    ensure_out_dir(out_dir)
    targets = [out_dir / f.name for f in files]
    for t in targets:
        check_target(t)
    npz, js = (atomic_write_bytes(t, f.read_bytes()) for t, f in zip(targets, files, strict=True))
    return npz, js


def _compiled(spec: RunSpec, opts: dict[str, Any]) -> bool:
    """Whether a run goes through a compiled engine (RK4 runs, unless ``$WDCMM_QP_COMPILED`` is
    ``0``; :mod:`wdcmm_qp.run_engines`; the same arrays to <= 1e-10 rad, docs/performance.md)."""
    from ..run_engines import default_compiled

    return opts["integrator"] == "rk4" and default_compiled(None)


def adaptive(spec: RunSpec, opts: dict[str, Any]) -> bool:
    """Whether a run is integrated by scipy's adaptive method with the closed-form law's rate in compiled
    code (:mod:`wdcmm_qp.adaptive`; the arrays of the Python path to round-off, well within rtol/atol)."""
    from ..adaptive import applies
    from ..formulation import load_formulation

    return applies(load_formulation(spec.formulation).law, opts["integrator"])


def figure_job(robot: str, name: str, runs: dict[str, SimulationResult], out_dir: str) -> tuple[Path, float]:
    """Draw one figure; returns (PNG path, seconds)."""
    from .figures import make_figures

    t0 = time.perf_counter()
    path = make_figures(runs, model(robot)[1], out_dir, [name])[name]
    return path, time.perf_counter() - t0


def warm_up_figures() -> None:
    """Import what the figure jobs draw with (so that the first figure does not wait for it)."""
    import matplotlib.backends.backend_agg  # noqa: F401
    import matplotlib.figure  # noqa: F401
    import mpl_toolkits.mplot3d  # noqa: F401


def replay_job(robot: str, name: str, res: SimulationResult, out_dir: str) -> tuple[Path, float]:
    """Write one run's replay page ``<name>.html``; returns (path, seconds)."""
    from ..replay import write_replay

    t0 = time.perf_counter()
    path = write_replay(res, Path(out_dir) / f"{name}.html", kinematics=model(robot)[1], name=name)
    return path, time.perf_counter() - t0
