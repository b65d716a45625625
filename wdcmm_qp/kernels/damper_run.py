"""A weighted QP run with the manipulability damper as one compiled RK4 loop (``qpd_rk4``).

The loop of :mod:`.qp_run` (its C driver, the schedule of the Python RK4 loop, the sub-steps it
hands back to the law in Python), over the ``qpd_rk4`` kernel of :mod:`.damper_kernel`: each RK4
stage is one ``qpd_step`` (the QP data, the box, the damper's row, one DAQP solve and its
certificates). The damper's w_arm(0) is the law's, set at p0 where unset, as the law's first step
sets it. Recorded: the arrays and per-step facts of the Python loop (the facts of the weighted QP
law, :func:`.qp_run._facts`, with the row's violation); a sub-step the kernel cannot settle is taken
by the law in Python (``params["kernel"]["python_steps"]``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..kinematics import Kinematics
from ..result import SimulationResult
from ..robot import Robot
from .closed_form import structure
from .damper_kernel import qpd_kernel, qpd_prm
from .qp_kernel import N_INFO, loop_inputs
from .qp_run import DRIVER, _facts, _Loop, _PythonSteps, drive, loop_result
from .trajectory import schedule


def run_compiled_qpd(robot: Robot, form: Any, law: Any, ref: Any, p0: np.ndarray, times: list[float],
                     inner: dict[int, list[float]], params: dict[str, Any], *,
                     cache: str | Path | None = None) -> tuple[SimulationResult | None, str]:
    """Integrate the bound weighted QP ``law`` (with its damper) of ``form`` on ``robot`` (module
    docstring); ``(None, reason)`` when the loop does not apply, or when a step it hands back fails
    in Python too (then ``law`` has been used: take a new one)."""
    if law.solver_name != "daqp":
        return None, f"solver {law.solver_name!r} (the compiled loop solves with DAQP)"
    free, _ = structure(form, robot.n_q)
    n_y, nq = 5 + robot.n_arm, robot.n_q
    nrec = 5 + nq + N_INFO + 1
    t0 = time.perf_counter()
    kernel = qpd_kernel(robot, free, law.backend.settings, rk4=True, cache=cache,
                        extra_c=lambda name: DRIVER.format(name=name, ny=n_y, nq=nq, nrec=nrec, nout=n_y + nrec + 1))
    load_s = time.perf_counter() - t0
    if kernel is None or kernel.library is None:
        return None, "no compiled library (the loop needs generated C)"
    kin = Kinematics(robot)
    if law.damper.w_arm0 is None:
        law.damper.w_arm0 = float(kin.evaluate(np.asarray(p0, float)).w_arm)  # as the law's first step takes it
    sched = schedule(ref, times, inner, tuple(getattr(ref, "breakpoints", ())))
    _, lim, step, step0 = loop_inputs(law, form, nq)
    loop = _Loop(kernel, sched, (qpd_prm(law, form, nq, law.damper.w_arm0), lim, step, step0),
                 np.r_[p0, 0.0, 0.0], nq, n_info=N_INFO + 1)
    python = _PythonSteps(robot, form, law, sched, loop)
    python.kin = kin  # the damper's row needs xi_arm
    why = drive(loop, python)
    if why:
        return None, why
    facts = _facts(loop.rec[:, 5 + nq:])
    facts["cert_row_violation"] = loop.rec[:, 5 + nq + N_INFO].copy()
    res, _ = loop_result(kernel, loop, python, times, params, load_s, "qpd_rk4", law=law, facts=facts)
    return res, ""

