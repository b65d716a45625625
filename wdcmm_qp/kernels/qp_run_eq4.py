"""The eq. (4) certificate of the steps the compiled QP loop took (:mod:`.qp_run`).

The loop's generated C certifies each step against the QP it solved (bounds, KKT stationarity in the
step's floored metric). Whether that step is eq. (4)'s answer, and eq. (4) well determined there,
is checked afterwards in numpy on every recorded row the loop took itself, by
:func:`wdcmm_qp.qp.eq4_certificate.check_eq4` at the recorded state: J and xi at the recorded p,
``r' = rdot_d + lambda_p (r_d - g(p))``, the recorded velocity, the box at (q, the previous recorded
velocity) and the metric of :func:`wdcmm_qp.qp.eq4.metric` (the kernel's, at every state). Rows the
law stepped in Python carry the law's own facts already.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kinematics import Kinematics
from ..qp.eq4 import metric
from ..qp.law import eq4_info
from ..robot import Robot
from .qp_step import FastBox


def eq4_facts(robot: Robot, form: Any, law: Any, ref_rows: np.ndarray, Y: np.ndarray, rec: np.ndarray,
              skip: set[int]) -> tuple[dict[str, np.ndarray], list[int]]:
    """Per recorded row: the ``cert_*`` facts of :func:`~wdcmm_qp.qp.law.eq4_info` (rows in ``skip``
    NaN / 0) and ``cert_ok`` (0 where the eq. (4) certificate does not certify); and the rows whose
    answer the certificate finds wrong.

    Args:
        ref_rows: (rows, >= 6) the reference of each row's first stage, ``[r_d, rdot_d, ...]`` [m, m/s].
        Y: (rows, 3 + n + 2) the recorded states. rec: (rows, 5 + (2+n) + ...) the loop's records.
    """
    kin = Kinematics(robot)
    nq, n = robot.n_q, len(rec)
    n_p = Y.shape[1] - 2
    box = FastBox(law.limits, law.dt) if law.limits.any else None
    keys = list(eq4_info(None))
    facts = {k: np.array([eq4_info(None)[k]] * n, dtype=float) for k in keys}
    facts["cert_ok"] = np.ones(n)
    wrong = []
    for k in range(n):
        if k in skip:
            continue
        p = Y[k, :n_p]
        ks = kin.evaluate(p)
        rp = ref_rows[k, 3:6] + form.lambda_p * (ref_rows[k, :3] - ks.position)
        x = rec[k, 5:5 + nq]
        lb = ub = None
        if box is not None:
            lb, ub = box(np.r_[Y[k, n_p:], p[3:]], rec[k - 1, 5:5 + nq] if k > 0 else None)
        M = metric(ks.J, eta=law.eta, Lambda=law.Lambda)
        e4 = law.eq4_certificate((ks.J, ks.xi, rp), x, lb, ub, M)
        if e4.outcome == "wrong":
            wrong.append(k)
        for key, v in eq4_info(e4).items():
            facts[key][k] = v
    return facts, wrong
