"""A tracking-first QP law's whole RK4 trajectory as one compiled loop (``simulate(...,
compiled=True)`` for ``[qp] objective = "tracking_first"``, with or without the damper).

The C loop of :mod:`.qp_run` around the ``tf_rk4`` kernel of :mod:`.priority_kernel` (kinematics,
QP data, box, damper row, both stages by DAQP and their certificates in generated C), with the
previous velocities passed as the simulator's loop passes them. The damper's ``w_arm(0)`` is the
arm's manipulability at the run's initial state, as the law takes it at its first step; the law
bound to the run is given the same value, so that the steps it takes agree.

Recorded: the arrays of the Python loop, and per step the law's facts (``solver_status``
``"closed form feasible"``, ``"optimal"`` or ``"tracking stage only (WDCMM stage: certificate
failed)"``, the certificates' measures, ``tracking_loss``), except what the loop does not measure
separately (build, set-up and solve times and DAQP's iterations: NaN; ``compute_time`` is the
wall time of the whole RK4 step). ``secondary_failures`` counts the stage-2 failures of the
compiled evaluations of the recorded steps (four a step) and those of the law.

A sub-step the loop cannot settle (a degenerate state, an empty box, a DAQP status other than
optimal, a tracking stage that does not certify, a non-finite value) is handed back: the law takes
it in Python (its policy for empty boxes and failures), its row records the law's own facts, and
the loop resumes; ``params["kernel"]["python_steps"]`` counts them. Where the law fails there too
the caller runs the whole trajectory through the Python loop with a new law.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..kinematics import Kinematics
from ..qp.damper import MARGIN
from ..qp.priority import STAGE1_STATIONARITY
from ..qp.priority_law import TrackingFirstLaw
from ..qp.step_certificate import PRIMAL_TOL
from ..result import SimulationResult
from ..robot import Robot
from .closed_form import structure
from .priority_kernel import N_INFO, tf_kernel
from .qp_kernel import loop_inputs
from .qp_run import DRIVER, _Loop, _PythonSteps, _with_python_rows, drive, loop_result
from .trajectory import schedule

#: Why the loop stopped (the ``status`` of the driver).
STOPS = {1: "a non-finite velocity", 2: "a non-finite state",
         3: "a step the compiled step cannot settle (degenerate state, empty box, a tracking stage that does not "
            "certify, or a non-finite value)",
         4: "a DAQP status other than optimal"}
#: ``solver_status`` of the compiled steps, by ``info[0]``.
STATUS = ("closed form feasible", "optimal", "tracking stage only (WDCMM stage: certificate failed)")


def tf_prm(law: TrackingFirstLaw, form: Any, n_q: int, w_arm0: float) -> np.ndarray:
    """The kernel's ``prm`` (:mod:`.priority_kernel`) for the bound law."""
    prm = loop_inputs(law, form, n_q)[0]
    d = law.damper
    target = 0.0 if d is None else (d.floor + min(MARGIN, (1.0 - d.floor) / 2)) * w_arm0
    extra = [max(law.stationarity_tol, STAGE1_STATIONARITY), max(PRIMAL_TOL, law.backend.tolerance),
             law.tracking_tolerance, 0.0 if d is None else 1.0, 0.0 if d is None else d.gain, target]
    return np.r_[prm, extra]


def run_compiled_priority(robot: Robot, form: Any, law: TrackingFirstLaw, ref: Any, p0: np.ndarray,
                          times: list[float], inner: dict[int, list[float]], params: dict[str, Any], *,
                          cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the bound tracking-first ``law`` of ``form`` on ``robot`` (module docstring);
    ``(None, reason)`` when the loop does not apply, or when a step it hands back fails in Python
    too (then ``law`` has been used: take a new one)."""
    if law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled loop solves with DAQP)"
    free, _ = structure(form, robot.n_q)
    n_y, nq = 5 + robot.n_arm, robot.n_q
    t0 = time.perf_counter()
    kernel = tf_kernel(robot, free, law.backend.settings, cache=cache,
                       extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=5 + nq + N_INFO,
                                                          nout=n_y + 5 + nq + N_INFO + 1))
    load_s = time.perf_counter() - t0
    if kernel is None or kernel.library is None:
        return None, "no compiled library (the loop needs generated C)"
    kin = Kinematics(robot)
    if law.damper is not None and law.damper.w_arm0 is None:
        law.damper.w_arm0 = float(kin.evaluate(np.asarray(p0, float)).w_arm)  # as the law's first step takes it
    w_arm0 = float(law.damper.w_arm0 or 0.0) if law.damper is not None else 0.0
    sched = schedule(ref, times, inner, tuple(getattr(ref, "breakpoints", ())))
    _, lim, step, step0 = loop_inputs(law, form, nq)
    loop = _Loop(kernel, sched, (tf_prm(law, form, nq, w_arm0), lim, step, step0), np.r_[p0, 0.0, 0.0],
                 nq, n_info=N_INFO)
    python = _PythonSteps(robot, form, law, sched, loop)
    python.kin = kin
    why = drive(loop, python, STOPS)
    if why:
        return None, why
    res, info = loop_result(kernel, loop, python, times, params, load_s, "tf_rk4")
    facts, secondary = _facts(loop.rec[:, 5 + nq:], set(python.info))
    res.extra.update(_with_python_rows(facts, python.info))
    events = dict(getattr(law, "events", {}) or {})
    events["secondary_failures"] = int(events.get("secondary_failures", 0)) + secondary
    res.events.update(events)
    res.params["law"] = law.describe()
    return res, ""


def _facts(info: np.ndarray, python_rows: set[int]) -> tuple[dict[str, np.ndarray], int]:
    """The per-step facts of the tracking-first law (module docstring) and the compiled steps'
    count of stage-2 failures (rows taken in Python excluded: the law counted those)."""
    n = len(info)
    code = info[:, 0].astype(int)
    status = np.array([STATUS[c] if 0 <= c < len(STATUS) else "" for c in code], dtype=object)
    compiled = np.ones(n, dtype=bool)
    compiled[list(python_rows)] = False
    secondary = int(np.sum(info[compiled, 6]))
    return {
        "solver_status": status, "solver_success": np.ones(n), "solver_iterations": np.full(n, np.nan),
        "build_time": np.full(n, np.nan), "setup_time": np.full(n, np.nan), "solve_time": np.full(n, np.nan),
        "bound_violation": info[:, 1].copy(), "cert_stationarity": info[:, 2].copy(),
        "cert_eq4_distance": info[:, 3].copy(), "cert_ok": np.ones(n), "cert_row_violation": info[:, 4].copy(),
        "fallback_used": np.zeros(n), "box_relaxed": np.zeros(n), "tracking_loss": info[:, 5].copy()}, secondary
