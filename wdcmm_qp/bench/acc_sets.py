"""Problem sets of the acceleration-level law for the solver benchmark (acc_derivation.md eq. (A7)).

Generated like the velocity-level sets (:mod:`.problem_sets`): the set's run
(:func:`wdcmm_qp.simulate_acceleration`, RK4, dt = 0.01 s) and, at every recorded
step (subsampled with the stride), what the law saw, recomputed from the recorded state (the
recorded q'' is the law at the recorded state): J, xi, the task acceleration
``a_task = a_d - J' q'`` [m/s^2] (stored as ``r_prime``) and the velocity q'_k [rad/s] (stored as
``qdot_prev``: the box (A8) depends on it). The QP is (A7) in textbook form, ``H = M``,
``f = -M y`` with the box (A8); the reference is y (eq. (A5)) or, with limits, the exact box-QP
solution. ``meta["level"] = "acceleration"`` tells the worker to rebuild with
:class:`AccelerationSteps`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..acc_simulation import simulate_acceleration
from ..acceleration import (
    AccelerationKinematics,
    acceleration_box,
    build_acceleration_qp,
    commanded_acceleration,
    wdcmm_acceleration,
)
from ..formulation import Formulation, load_formulation
from ..qp.eq4 import WdcmmQP
from ..qp.limits import parse_limits
from ..qp.problem import QPProblem


class AccelerationSteps:
    """Box (A8), step QP and closed form of an acceleration-level set, from its metadata and formulation."""

    def __init__(self, meta: dict[str, Any], form: Formulation) -> None:
        self.nu, self.eta, self.Lambda = float(meta["nu"]), float(meta["eta"]), np.array(meta["Lambda"])
        self.kn, self.dt = float(meta["gains"]["kn"]), float(meta["dt_s"])
        ls = parse_limits(form.tables.get("limits"), int(meta["n_q"]) - 2)
        self.any = ls.any
        self.acc_max = ls.acc_max
        self.vel_max = None if ls.wheel_vmax is None and ls.joint_vmax is None else ls.velocity_box()[1]

    def eq4_formulation(self) -> Formulation:
        """The velocity-level formulation whose eq. (4) the law evaluates at r'_eff (same nu, eta, Lambda)."""
        return Formulation("eq4_of_acc", law="wdcmm", nu=self.nu, eta=self.eta, Lambda=tuple(self.Lambda.tolist()))

    def box(self, qdot: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        if not self.any:
            return None, None
        return acceleration_box(qdot, self.dt, acc_max=self.acc_max, vel_max=self.vel_max)

    def _kw(self) -> dict[str, Any]:
        return {"nu": self.nu, "eta": self.eta, "Lambda": self.Lambda, "kn": self.kn}

    def textbook(self, J: np.ndarray, xi: np.ndarray, a_task: np.ndarray, qdot: np.ndarray,
                 lb: np.ndarray | None, ub: np.ndarray | None) -> QPProblem:
        """(A7) in q'' (textbook form)."""
        return build_acceleration_qp(J, xi, qdot, a_task, lb=lb, ub=ub, form="textbook", **self._kw())[0]

    def step(self, J: np.ndarray, xi: np.ndarray, a_task: np.ndarray, qdot: np.ndarray,
             lb: np.ndarray | None, ub: np.ndarray | None) -> WdcmmQP:
        """(A7) in deviation form, as the step object the velocity-level sets use (``x4`` = y)."""
        prob, y = build_acceleration_qp(J, xi, qdot, a_task, lb=lb, ub=ub, **self._kw())
        return WdcmmQP(prob, y, prob.H, lb, ub, meta=dict(prob.meta))

    def closed_form(self, J: np.ndarray, xi: np.ndarray, a_task: np.ndarray, qdot: np.ndarray) -> np.ndarray:
        """Eq. (A5) [rad/s^2]."""
        return wdcmm_acceleration(J, xi, qdot, a_task, **self._kw())


def generate_acceleration(spec: Any, *, stride: int, robot: Any, variant: str) -> Any:
    """The :class:`~.problem_set.ProblemSet` of an acceleration-level spec (module docstring)."""
    from ..kinematics import Kinematics
    from ..trajectories import make_trajectory
    from ..version import __version__
    from .problem_set import FORMAT_VERSION, ProblemSet, checksum
    from .reference import active_count, exact_box_qp
    from .settings import sim_solver

    form = load_formulation(spec.formulation)
    task = make_trajectory(spec.task)
    kin = Kinematics(robot)
    opts = {"solver": sim_solver()} if form.law == "acc_qp" else None
    res = simulate_acceleration(robot, form, task, kinematics=kin, law_options=opts)
    akin = AccelerationKinematics(kin)
    ref = task.reference(res.r[0])
    gains = res.params["gains"]
    meta = {"nu": form.nu, "eta": form.eta, "Lambda": form.Lambda_diag(robot.n_q).tolist(), "gains": gains,
            "dt_s": float(res.params["dt_s"]), "n_q": int(robot.n_q)}
    steps = AccelerationSteps(meta, form)
    cols: dict[str, list[Any]] = {k: [] for k in ("t", "p", "qj", "J", "xi", "r_prime", "qdot_prev", "P", "q", "lb",
                                                  "ub", "x_ref", "ref_kkt", "ref_viol", "cond_H", "n_active")}
    methods: dict[str, int] = {}
    nq = robot.n_q
    for k in range(0, len(res.t), int(stride)):
        p, qdot, t = np.r_[res.pose[k], res.q[k, 2:]], res.qdot[k], float(res.t[k])
        ks, drift = akin.evaluate(p, qdot)
        r_d, v_d = ref(t)
        a_task = commanded_acceleration(ref.acceleration(t), v_d, r_d, ks.position, ks.J @ qdot,
                                        kp=gains["kp"], kv=gains["kv"]) - drift
        lb, ub = steps.box(qdot)
        prob = steps.textbook(ks.J, ks.xi, a_task, qdot, lb, ub)
        if steps.any:
            x_ref, method = exact_box_qp(prob)
        else:
            x_ref, method = steps.closed_form(ks.J, ks.xi, a_task, qdot), "acc-closed-form"
        methods[method] = methods.get(method, 0) + 1
        for key, v in (("t", t), ("p", p), ("qj", res.q[k]), ("J", ks.J), ("xi", ks.xi), ("r_prime", a_task),
                       ("qdot_prev", qdot), ("P", prob.H), ("q", prob.f),
                       ("lb", lb if lb is not None else np.full(nq, -np.inf)),
                       ("ub", ub if ub is not None else np.full(nq, np.inf)), ("x_ref", x_ref),
                       ("ref_kkt", prob.kkt_residual(x_ref)), ("ref_viol", prob.bound_violation(x_ref)),
                       ("cond_H", np.linalg.cond(prob.H)), ("n_active", active_count(prob, x_ref))):
            cols[key].append(v)
    arrays = {k: np.array(v, dtype=float) for k, v in cols.items()}
    arrays["n_active"] = arrays["n_active"].astype(np.int64)
    limits = parse_limits(form.tables.get("limits"), robot.n_arm)
    meta.update({
        "format_version": FORMAT_VERSION, "package_version": __version__, "name": spec.name, "variant": variant,
        "task": task.to_dict(), "formulation": form.name, "lambda_p": None, "stride": int(stride),
        "n_recorded_steps": int(len(res.t)), "robot": robot.name, "constrained": bool(limits.any),
        "limits": limits.to_dict(), "reference": methods, "simulated_with": (opts or {}).get("solver", form.law),
        "description": spec.description, "sim_events": dict(res.events), "level": "acceleration",
    })
    meta["checksum"] = checksum(arrays)
    return ProblemSet(spec.name, arrays, meta)
