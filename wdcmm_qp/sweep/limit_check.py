"""Eq. (4) at the task's initial state for eta -> 0+, eta = 0 and the Lambda-weighted limit (summary table)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..infra.numbers import fmt_number as fmt
from .spec import SweepSpec


def limit_check(spec: SweepSpec, etas: Sequence[float]) -> list[str]:
    """Evaluate eq. (4)'s first term at the task's initial state: eta -> 0+ vs eta = 0 vs the Lambda-weighted limit."""
    from ..kinematics import Kinematics
    from ..laws import wdcmm_velocity

    try:
        cfg = spec.config
        kin = Kinematics(cfg.robot)
        ks = kin.evaluate(cfg.task.initial_p(cfg.robot.n_arm))
        J = ks.J
        Lam = cfg.formulation.Lambda_diag(cfg.robot.n_q)
        rp = np.ones(3) / math.sqrt(3.0)  # a unit commanded velocity [m/s], with a vertical part
        Jp = np.linalg.pinv(J)
        q_mn = Jp @ rp
        # Lambda-weighted limit: minimise ||Lambda qdot|| over J qdot = r', ties broken by min ||qdot||.
        _, s, Vt = np.linalg.svd(J)
        rank = int((s > s.max() * 1e-12).sum())
        N = Vt[rank:].T
        z = -np.linalg.pinv(np.diag(Lam) @ N) @ (Lam * q_mn)
        q_lam = q_mn + N @ z
        zero = np.zeros_like(ks.xi)
        lines = [f"At the task's initial configuration, for a unit commanded velocity r' = [1, 1, 1]/sqrt(3) m/s "
                 f"(the first term of eq. (4) only, nu = 0): ||J^+ r' - qdot_Lambda|| = "
                 f"{fmt(np.linalg.norm(q_mn - q_lam))} rad/s, where qdot_Lambda minimises ||Lambda qdot|| "
                 "(the arm's speed) subject to J qdot = r'. The eta > 0 solution approaches qdot_Lambda, "
                 "not J^+ r':", ""]
        lines.append("| eta | \\|\\|qdot(eta) - qdot_Lambda\\|\\| | \\|\\|qdot(eta) - J^+ r'\\|\\| | arm speed "
                     "\\|\\|theta-dot\\|\\| |")
        lines.append("| --- | --- | --- | --- |")
        for e in [0.0, *sorted(set(etas) - {0.0})[:4], 1e-8]:
            q = wdcmm_velocity(J, zero, rp, nu=0.0, eta=e, Lambda=Lam)
            lines.append(f"| {fmt(e)} | {fmt(np.linalg.norm(q - q_lam))} | {fmt(np.linalg.norm(q - q_mn))} | "
                         f"{fmt(np.linalg.norm(q[2:]))} |")
        lines.append(f"| limit qdot_Lambda | 0 | {fmt(np.linalg.norm(q_mn - q_lam))} | "
                     f"{fmt(np.linalg.norm(q_lam[2:]))} |")
        return lines
    except Exception as exc:  # noqa: BLE001 - an illustration; never fail the summary for it
        return [f"(the limit check at the initial configuration could not be computed: {exc})"]
