"""Problem sets: the QP sequences a controller meets along the paper's two tasks.

A set is declared by a :class:`SetSpec` (task, formulation). Generating it runs the simulator
(RK4, dt = 0.01 s) with the formulation's own law (closed form for the unconstrained sets, the QP
law with DAQP for the limited ones) and captures, at every recorded step k, exactly what the law
saw: ``J``, ``xi``, ``r'``, the joint state ``q`` and ``qdot_{k-1}``. From these it builds the QP of
paper eq. (4) (:func:`wdcmm_qp.qp.eq4.build_wdcmm_qp`), with the formulation's box
(:meth:`wdcmm_qp.qp.limits.LimitSet.box`) for the constrained sets, and its exact reference
(:mod:`.reference`). The sets are subsampled with a stride (full run: 2, every other step; ``--quick`` uses a
coarse stride) and saved as ``sets/<name>-<variant>.npz`` with a format version and a SHA-256
checksum over the arrays, so a run can be repeated on the very same instances.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..infra.manifest import check_target
from ..qp.eq4 import build_wdcmm_qp
from .problem_set import FORMAT_VERSION, ProblemSet, checksum, load_set, save_set, set_path
from .settings import sim_solver


@dataclass(frozen=True)
class SetSpec:
    """Declaration of one problem set.

    Attributes:
        name: set name (CLI ``--sets``).
        task: ``circle`` or ``v`` (paper section IV, default parameters).
        formulation: shipped formulation: the scheme's parameters and (for ``*_qp_*``) its limits.
        description: one line for the report.
    """

    name: str
    task: str
    formulation: str
    description: str

    @property
    def constrained(self) -> bool:
        return "_qp_" in self.formulation


#: Every set. Unconstrained: the closed-form run of Scheme 2 (nu = 6, eta = 0.01) and Scheme 1
#: (eta = 0); constrained: the same schemes with the velocity / joint-angle / acceleration limits
#: of the shipped ``*_qp_limits`` and ``*_qp_accel`` formulations. (``wdcmm_qp_joint_limits`` is left
#: out: along the circle its joint-angle bounds never bind, so its QPs equal ``circle_s2_limits``.)
#: Acceleration level (``*_acc_*``, :mod:`.acc_sets`): the QP (A7) of ``acc_wdcmm`` and ``acc_wdcmm_qp_limits``.
SETS: dict[str, SetSpec] = {s.name: s for s in (
    SetSpec("circle_s2", "circle", "wdcmm", "circle, Scheme 2, unconstrained"),
    SetSpec("circle_s1", "circle", "scheme1", "circle, Scheme 1 (eta = 0), unconstrained"),
    SetSpec("v_s2", "v", "wdcmm", "V path, Scheme 2, unconstrained"),
    SetSpec("v_s1", "v", "scheme1", "V path, Scheme 1 (eta = 0), unconstrained"),
    SetSpec("circle_s2_limits", "circle", "wdcmm_qp_limits", "circle, Scheme 2, velocity limits"),
    SetSpec("circle_s1_limits", "circle", "scheme1_qp_limits", "circle, Scheme 1, velocity limits"),
    SetSpec("v_s2_limits", "v", "wdcmm_qp_limits", "V path, Scheme 2, velocity limits"),
    SetSpec("circle_s2_accel", "circle", "wdcmm_qp_accel", "circle, Scheme 2, velocity + acceleration limits"),
    SetSpec("v_s2_accel", "v", "wdcmm_qp_accel", "V path, Scheme 2, velocity + acceleration limits"),
    SetSpec("circle_acc_s2", "circle", "acc_wdcmm", "circle, acceleration-level Scheme 2 (acc_derivation.md (A7))"),
    SetSpec("circle_acc_s2_limits", "circle", "acc_wdcmm_qp_limits",
            "circle, acceleration-level Scheme 2, |qddot| <= 1 rad/s^2 + velocity limits"),
    SetSpec("v_acc_s2_limits", "v", "acc_wdcmm_qp_limits",
            "V path, acceleration-level Scheme 2, |qddot| <= 1 rad/s^2 + velocity limits"),
)}

#: The sets of ``--quick`` (subsampled with QUICK_STRIDE).
QUICK_SETS = ("circle_s2", "v_s1", "circle_s2_limits", "v_s2_accel")
QUICK_STRIDE = 60
FULL_STRIDE = 2  # every other control step (0.02 s apart): the full run stays under 15 min on 2 cores


class _Capture:
    """Wraps a law and keeps what it is called with (the simulator calls it 4 times per RK4 step)."""

    def __init__(self, law: Any) -> None:
        self.law = law
        self.calls: list[tuple[np.ndarray, ...]] = []

    def __call__(self, ks: Any, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        nq = ks.J.shape[1]
        prev = np.full(nq, np.nan) if qdot_prev is None else np.array(qdot_prev, dtype=float)
        self.calls.append((ks.J.copy(), ks.xi.copy(), np.array(r_prime, dtype=float),
                           np.array(q, dtype=float), prev))
        return self.law(ks, r_prime, q=q, qdot_prev=qdot_prev)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.law, name)


def generate(spec: SetSpec, *, stride: int = FULL_STRIDE, robot: Any = None, variant: str = "full"
             ) -> ProblemSet:
    """Run the task under the spec's formulation and build its problem set (see module docstring)."""
    from ..formulation import load_formulation
    from ..kinematics import Kinematics
    from ..laws import make_law
    from ..qp.limits import parse_limits
    from ..robot import load_robot
    from ..simulator import simulate
    from ..tasks import make_task
    from ..version import __version__
    from .reference import active_count, exact_box_qp

    robot = robot if robot is not None else load_robot("wmsdm")
    form = load_formulation(spec.formulation)
    if form.law.startswith("acc_"):  # the acceleration level: its own capture and QP (A7)
        from .acc_sets import generate_acceleration

        return generate_acceleration(spec, stride=stride, robot=robot, variant=variant)
    task = make_task(spec.task)
    kin = Kinematics(robot)
    opts: dict[str, Any] = {"solver": sim_solver()} if form.law == "qp" else {}
    law = _Capture(make_law(form, robot.n_q, robot=robot, **opts))
    res = simulate(robot, form, task, kinematics=kin, law=law)
    n_rec = len(res.t)
    rec_calls = law.calls[0::4]
    if len(law.calls) != 4 * (n_rec - 1) + 1 or len(rec_calls) != n_rec:  # pragma: no cover
        raise AssertionError("unexpected number of law calls in the RK4 run")
    idx = np.arange(0, n_rec, int(stride))
    Lam = form.Lambda_diag(robot.n_q)
    limits = parse_limits(form.tables.get("limits"), robot.n_arm, robot=robot)
    dt = float(res.params["dt_s"])
    cols: dict[str, list[Any]] = {k: [] for k in ("t", "p", "qj", "J", "xi", "r_prime", "qdot_prev", "P", "q",
                                                  "lb", "ub", "x_ref", "ref_kkt", "ref_viol", "cond_H",
                                                  "n_active")}
    methods: dict[str, int] = {}
    from ..laws import wdcmm_velocity

    for k in idx:
        J, xi, rp, qj, prev = rec_calls[k]
        if not np.allclose(qj, res.q[k], rtol=0, atol=0):  # pragma: no cover
            raise AssertionError("captured joint state does not match the recorded one")
        if limits.any:
            lb, ub = limits.box(qj, None if np.any(np.isnan(prev)) else prev, dt)
            if np.any(lb > ub):  # the law dropped the (soft) acceleration bound at this step
                lb, ub = limits.box(qj, None, dt, with_acceleration=False)
        else:
            lb, ub = None, None
        prob = build_wdcmm_qp(J, xi, rp, nu=form.nu, eta=form.eta, Lambda=Lam, lb=lb, ub=ub)
        if limits.any:
            x_ref, method = exact_box_qp(prob)
        else:
            x_ref, method = wdcmm_velocity(J, xi, rp, nu=form.nu, eta=form.eta, Lambda=Lam), "eq4-closed-form"
        methods[method] = methods.get(method, 0) + 1
        nq = robot.n_q
        cols["t"].append(res.t[k])
        cols["p"].append(np.r_[res.pose[k], res.q[k, 2:]])
        cols["qj"].append(qj)
        cols["J"].append(J)
        cols["xi"].append(xi)
        cols["r_prime"].append(rp)
        cols["qdot_prev"].append(prev)
        cols["P"].append(prob.H)
        cols["q"].append(prob.f)
        cols["lb"].append(lb if lb is not None else np.full(nq, -np.inf))
        cols["ub"].append(ub if ub is not None else np.full(nq, np.inf))
        cols["x_ref"].append(x_ref)
        cols["ref_kkt"].append(prob.kkt_residual(x_ref))
        cols["ref_viol"].append(prob.bound_violation(x_ref))
        cols["cond_H"].append(np.linalg.cond(prob.H))
        cols["n_active"].append(active_count(prob, x_ref))
    arrays = {k: np.array(v, dtype=float) for k, v in cols.items()}
    arrays["n_active"] = arrays["n_active"].astype(np.int64)
    meta = {
        "format_version": FORMAT_VERSION, "package_version": __version__, "name": spec.name,
        "variant": variant, "task": task.to_dict(), "formulation": form.name, "nu": form.nu, "eta": form.eta,
        "Lambda": Lam.tolist(), "lambda_p": form.lambda_p, "dt_s": dt, "stride": int(stride),
        "n_recorded_steps": int(n_rec), "robot": robot.name, "n_q": int(robot.n_q),
        "constrained": bool(limits.any), "limits": limits.to_dict(), "reference": methods,
        "simulated_with": opts.get("solver", form.law), "description": spec.description,
        "sim_events": {k: v for k, v in res.events.items()},
    }
    meta["checksum"] = checksum(arrays)
    return ProblemSet(spec.name, arrays, meta)


def check_set_names(names: list[str] | tuple[str, ...]) -> list[str]:
    """Raise ConfigError for an unknown set name (listing the valid ones)."""
    bad = [n for n in names if n not in SETS]
    if bad:
        raise ConfigError(f"unknown problem set(s) {bad}; valid: {sorted(SETS)}", name="sets", value=bad)
    return list(names)


def ensure_sets(out_dir: Path, names: list[str], *, variant: str, stride: int, jobs: int = 2,
                progress: Any = None, log: Any = None) -> dict[str, ProblemSet]:
    """Load the named sets from ``out_dir/sets`` or generate (and save) the missing ones.

    A saved set that does not load (:func:`load_set`: corrupted, fails its checksum, holds a NaN, of
    another format) or is not the one asked for (name, stride) is generated again, with a warning to
    ``log``. Generation runs the simulations in parallel (``jobs`` processes); it is not timed.

    Raises:
        OutputError: a file at a set's path that wdcmm-qp did not write (it is kept), or a write failure.
    """
    check_set_names(names)
    out: dict[str, ProblemSet] = {}
    missing = []
    for n in names:
        p = set_path(out_dir, n, variant)
        if p.exists() or p.is_symlink():
            check_target(p)
            try:
                ps = load_set(p)
                if ps.meta.get("stride") != stride or ps.name != n:
                    raise ConfigError(f"problem set {str(p)!r} is {ps.name!r} with stride {ps.meta.get('stride')}, "
                                      f"not {n!r} with stride {stride}; wdcmm-qp bench generates it again")
                out[n] = ps
                continue
            except ConfigError as exc:
                if log is not None:
                    log(f"bench: warning: {exc}")
        missing.append(n)
    if missing:
        from ..infra.parallel import process_pool

        with process_pool(min(jobs, len(missing))) as pool:
            results = list(pool.map(_generate_by_name, missing, [stride] * len(missing), [variant] * len(missing)))
        for ps in results:
            save_set(ps, set_path(out_dir, ps.name, variant))
            out[ps.name] = ps
            if progress is not None:
                progress(ps.name)
    return {n: out[n] for n in names}


def _generate_by_name(name: str, stride: int, variant: str) -> ProblemSet:
    return generate(SETS[name], stride=stride, variant=variant)
