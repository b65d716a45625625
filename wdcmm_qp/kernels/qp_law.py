"""The QP law on compiled step data: one kernel call per law evaluation, then the solver.

:class:`CompiledKinematics` evaluates, in one call of the QP-data kernel (:mod:`.qp_data`), the
kinematics and everything of the step's QP except the box: a :class:`KernelState` carries
``G``, ``n`` (``x4 = G r' + n``) and the metric ``M``. :class:`CompiledQPLaw` is the QP law of
:mod:`wdcmm_qp.qp.law` (same box, solver, certificate, fallback and recorded facts) building its
deviation-form QP from that data instead of from SVDs in numpy. At a degenerate state (flag) it
uses the numpy step. Supported: the ``weighted`` objective without ``[damper]``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..formulation import Formulation
from ..kinematics import Kinematics, KinematicState
from ..qp.eq4 import ETA_FLOOR, WdcmmQP
from ..qp.law import QPLaw
from ..qp.problem import QPProblem
from ..robot import Robot
from .buffer import Buffered
from .closed_form import structure
from .functions import qp_data_kernel


@dataclass(frozen=True)
class KernelState(KinematicState):
    """A :class:`KinematicState` with the QP data of the step (see module docstring).

    Attributes:
        G: (2+n, 3) [rad/m]. n: (2+n,) [rad/s]. M: (2+n, 2+n) metric. degenerate: the kernel's flag.
    """

    G: np.ndarray | None = None
    n: np.ndarray | None = None
    M: np.ndarray | None = None
    degenerate: bool = False


def check_qp_compilable(form: Formulation) -> None:
    """ConfigError unless the compiled QP law supports ``form``."""
    from ..qp import qp_objective

    if qp_objective(form) != "weighted" or form.tables.get("damper"):
        raise ConfigError(f"compiled QP runs support the weighted objective without [damper]; formulation "
                          f"{form.name!r} has another", name="compiled", value=form.name)


class CompiledKinematics:
    """:class:`Kinematics` whose :meth:`evaluate` is one call of the QP-data kernel."""

    def __init__(self, robot: Robot, formulation: Formulation, *, kin: Kinematics | None = None,
                 cache: str | Path | None = None) -> None:
        self._kin = kin if kin is not None else Kinematics(robot)
        self.robot, self.n = robot, robot.n_arm
        nq = robot.n_q
        free, law_prm = structure(formulation, nq)
        self.kernel = qp_data_kernel(robot, free, cache=cache)
        self._call = Buffered(self.kernel.function)
        self._p, prm = self._call.inputs
        prm[:] = np.r_[law_prm, ETA_FLOOR]
        self._out = out = self._call.outputs[0]
        o = 5 + 3 * nq + nq
        self._views = (out[:3], out[5:5 + 3 * nq].reshape((3, nq), order="F"), out[5 + 3 * nq:o],
                       out[o:o + 3 * nq].reshape((nq, 3), order="F"), out[o + 3 * nq:o + 4 * nq],
                       out[o + 4 * nq:o + 4 * nq + nq * nq].reshape((nq, nq), order="F"))
        self._eval = self._call.eval

    def evaluate(self, p: np.ndarray) -> KernelState:
        self._p[:] = p
        self._eval()
        g, J, xi, G, n, M = (v.copy() for v in self._views)
        out = self._out
        return KernelState(g, J, float(out[3]), float(out[4]), xi, None, G, n, M, bool(out[-1] != 0.0))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._kin, name)


class CompiledQPLaw(QPLaw):
    """The QP law (see :class:`~wdcmm_qp.qp.law.QPLaw`) on :class:`KernelState` data."""

    kernel_info: dict[str, Any] | None = None

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "kernel": self.kernel_info}

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        if not isinstance(ks, KernelState) or ks.degenerate or self.damper is not None:
            return super().__call__(ks, r_prime, q=q, qdot_prev=qdot_prev)
        t0 = time.perf_counter()
        x4 = ks.G @ r_prime + ks.n  # type: ignore[operator]
        M = ks.M
        zeros = np.zeros(self.n_q)

        def build(lb: np.ndarray | None, ub: np.ndarray | None) -> WdcmmQP:
            info = {"nu": self.nu, "eta": self.eta, "form": "deviation", **self.meta}
            prob = QPProblem(M, zeros, None if lb is None else lb - x4, None if ub is None else ub - x4,  # type: ignore[arg-type]
                             reference=zeros, meta=info)
            return WdcmmQP(prob, x4, M, lb, ub, meta=info)  # type: ignore[arg-type]

        return self._solve_step(build, q, qdot_prev, t0)
