"""Evaluation time of the kinematics a control step needs, three ways, on the same states.

* ``casadi_graph``: ``Kinematics(robot).evaluate(p)`` (CasADi SX graph, interpreted): g, J, w, w_arm, xi.
* ``casadi_codegen``: ``Kinematics(robot, codegen=True).evaluate(p)`` (the same function as
  generated C, compiled with cc): g, J, w, w_arm, xi.
* ``pinocchio_J``: Pinocchio's numeric ``computeFrameJacobian`` (LOCAL_WORLD_ALIGNED) of the arm
  URDF at theta plus the differential-drive platform composition by hand (as the tests'
  reference does): g and J only. Pinocchio gives no xi = dw/dq without a further derivative,
  so this is a lower bound on what a Pinocchio-based step would cost.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np


def _pinocchio_fn(robot: Any) -> Any:
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(robot.urdf_path))
    data = model.createData()
    fid = model.getFrameId(robot.ee_frame)
    pl = robot.platform
    r, b, d = pl.wheel_radius, pl.half_axle, pl.offset
    dom_l, dom_r = -r / (2 * b), r / (2 * b)

    def jac(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        th = p[3:]
        J6 = pin.computeFrameJacobian(model, data, th, fid, pin.LOCAL_WORLD_ALIGNED)
        f = data.oMf[fid].translation  # computeFrameJacobian updates the frame placement
        c, s = math.cos(p[2]), math.sin(p[2])
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        dR = np.array([[-s, -c, 0.0], [c, -s, 0.0], [0.0, 0.0, 0.0]])
        dRf = dR @ f
        col_l = R @ np.array([r / 2, d * dom_l, 0.0]) + dom_l * dRf
        col_r = R @ np.array([r / 2, d * dom_r, 0.0]) + dom_r * dRf
        J = np.column_stack([col_l, col_r, R @ J6[:3, :]])
        g = np.array([p[0], p[1], 0.0]) + R @ f
        return g, J

    return jac


def _time(fn: Any, states: np.ndarray, repeats: int) -> np.ndarray:
    n = len(states)
    out = np.empty(repeats)
    for k in range(min(20, n)):
        fn(states[k])
    for k in range(repeats):
        p = states[k % n]
        t0 = time.perf_counter()
        fn(p)
        out[k] = time.perf_counter() - t0
    return out


def time_kinematics(states: np.ndarray, *, robot: Any = None, repeats: int = 2000) -> dict[str, Any]:
    """Median / p95 / max [us] of each variant over ``repeats`` evaluations cycling through ``states``,
    plus the largest difference of J from the CasADi graph (agreement check) and the codegen build time."""
    import gc

    from ..kinematics import Kinematics
    from ..robot import load_robot

    robot = robot if robot is not None else load_robot("wmsdm")
    states = np.asarray(states, dtype=float)
    graph = Kinematics(robot)
    t0 = time.perf_counter()
    out: dict[str, Any] = {"repeats": repeats, "n_states": len(states), "variants": {}}
    try:
        cg = Kinematics(robot, codegen=True)
        out["codegen_build_s"] = time.perf_counter() - t0
    except Exception as exc:  # no C compiler: reported, not fatal
        cg = None
        out["codegen_error"] = f"{type(exc).__name__}: {exc}"
    try:
        pj = _pinocchio_fn(robot)
    except Exception as exc:  # pragma: no cover
        pj = None
        out["pinocchio_error"] = f"{type(exc).__name__}: {exc}"
    variants = {"casadi_graph": (graph.evaluate, "g, J, w, w_arm, xi"),
                "casadi_codegen": (cg.evaluate if cg else None, "g, J, w, w_arm, xi"),
                "pinocchio_J": (pj, "g, J (no xi)")}
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for name, (fn, what) in variants.items():
            if fn is None:
                continue
            t = _time(fn, states, repeats) * 1e6
            out["variants"][name] = {"median_us": float(np.median(t)), "p95_us": float(np.percentile(t, 95)),
                                     "max_us": float(np.max(t)), "computes": what}
    finally:
        if gc_was:
            gc.enable()
    dJ = {"casadi_codegen": 0.0, "pinocchio_J": 0.0}
    for p in states[: min(len(states), 200)]:
        J = graph.evaluate(p).J
        if cg is not None:
            dJ["casadi_codegen"] = max(dJ["casadi_codegen"], float(np.max(np.abs(cg.evaluate(p).J - J))))
        if pj is not None:
            dJ["pinocchio_J"] = max(dJ["pinocchio_J"], float(np.max(np.abs(pj(p)[1] - J))))
    out["max_abs_J_difference_vs_graph"] = dJ
    return out
