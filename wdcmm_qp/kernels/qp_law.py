"""The QP law on compiled step data: one kernel call per law evaluation, then the solver.

:class:`CompiledKinematics` evaluates, in one call of the QP-data kernel (:mod:`.qp_data`), the
kinematics and everything of the step's QP except the box: a :class:`KernelState` carries
``G``, ``n`` (``x4 = G r' + n``) and the metric ``M``. :class:`CompiledQPLaw` is the QP law of
:mod:`wdcmm_qp.qp.law` (same box, solver, certificate, fallback and recorded facts) building its
deviation-form QP from that data instead of from SVDs in numpy, through the lean step of
:mod:`.qp_step`: the box in few numpy calls; no solver call when eq. (4) lies in the box (then
d = 0 exactly, status ``"inside_box"``, no iterations); otherwise DAQP's lean entry
(:meth:`~wdcmm_qp.qp.backends.daqp_backend.DaqpBackend.solve_box`, other solvers through the
generic step) and the box-only certificate as a compiled kernel
(:class:`~.qp_step.CertificateKernel`). Whatever the lean step cannot settle (an empty box, a
failed solve or certificate, non-finite input) goes through the generic step of
:class:`~wdcmm_qp.qp.law.QPLaw`, which raises or falls back by the policy. At a degenerate state
(flag) it uses the numpy step. Supported: the ``weighted`` objective without ``[damper]``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..formulation import Formulation
from ..kinematics import Kinematics, KinematicState
from ..qp.eq4 import ETA_FLOOR, WdcmmQP
from ..qp.law import QPLaw, eq4_info
from ..qp.problem import QPProblem
from ..robot import Robot
from .buffer import Buffered
from .closed_form import structure
from .qp_data import qp_data_kernel
from .qp_step import NO_BOUNDS, CertificateKernel, FastBox, inside_certificate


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
        # slices of one copy of the output: g, J, xi, G, n (M is copied C-contiguous for the solver)
        self._cuts = (slice(0, 3), slice(5, 5 + 3 * nq), slice(5 + 3 * nq, o), slice(o, o + 3 * nq),
                      slice(o + 3 * nq, o + 4 * nq))
        self._m = out[o + 4 * nq:o + 4 * nq + nq * nq].reshape((nq, nq), order="F")
        self._eval = self._call.eval
        self._nq = nq

    def evaluate(self, p: np.ndarray) -> KernelState:
        self._p[:] = p
        self._eval()
        out = self._out.copy()
        nq, (cg, cj, cx, cG, cn) = self._nq, self._cuts
        st = object.__new__(KernelState)
        # the frozen dataclass's fields set directly: ~4x cheaper than its __init__ (same instance)
        st.__dict__.update(position=out[cg], J=out[cj].reshape((3, nq), order="F"), w=float(out[3]),
                           w_arm=float(out[4]), xi=out[cx], xi_arm=None, G=out[cG].reshape((nq, 3), order="F"),
                           n=out[cn], M=self._m.copy(), degenerate=bool(out[-1] != 0.0 or out[-2] != 0.0))
        return st

    def __getattr__(self, name: str) -> Any:
        return getattr(self._kin, name)


class CompiledQPLaw(QPLaw):
    """The QP law (see :class:`~wdcmm_qp.qp.law.QPLaw`) on :class:`KernelState` data."""

    kernel_info: dict[str, Any] | None = None
    _fast_box: FastBox | None = None
    _certifier: CertificateKernel | None = None

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "kernel": self.kernel_info}

    def __init__(self, formulation: Formulation, n_q: int, **options: Any) -> None:
        super().__init__(formulation, n_q, **options)
        self._limited = self.limits.any

    def bind(self, *, dt: float) -> None:
        super().bind(dt=dt)
        self._fast_box = None

    def __call__(self, ks: KinematicState, r_prime: np.ndarray, *, q: np.ndarray | None = None,
                 qdot_prev: np.ndarray | None = None) -> np.ndarray:
        if not isinstance(ks, KernelState) or ks.degenerate or self.damper is not None:
            return super().__call__(ks, r_prime, q=q, qdot_prev=qdot_prev)
        t0 = time.perf_counter()
        x4 = ks.G @ r_prime + ks.n  # type: ignore[operator]
        limited = self._limited
        if limited:
            if q is None or not math.isfinite(float(x4 @ x4) + float(q @ q) + (
                    0.0 if qdot_prev is None else float(qdot_prev @ qdot_prev))):
                return self._generic(ks, r_prime, x4, q, qdot_prev, t0)  # raises the input's ConfigError
            box = self._fast_box
            if box is None:
                box = self._fast_box = FastBox(self.limits, self.dt)
            lb, ub = box(q, qdot_prev)
            lo, hi = lb - x4, ub - x4
            inside = bool(lo.max() <= 0.0 and hi.min() >= 0.0)  # NaN-safe: a NaN is never inside
            if not inside and not (lb <= ub).all():
                return self._generic(ks, r_prime, x4, q, qdot_prev, t0)  # an empty box: the policy decides
        elif not math.isfinite(float(x4 @ x4)):
            return self._generic(ks, r_prime, x4, q, qdot_prev, t0)
        else:
            inside = True
        sol = None
        if inside:  # d = 0 is the exact solution
            build_time = time.perf_counter() - t0
            x, cert = x4, inside_certificate(lo, hi) if limited else NO_BOUNDS
        else:
            solve_box = getattr(self.backend, "solve_box", None)
            if solve_box is None:
                return self._generic(ks, r_prime, x4, q, qdot_prev, t0)
            M = ks.M
            build_time = time.perf_counter() - t0
            sol = solve_box(M, lo, hi, finite=self._fast_box.finite)  # type: ignore[union-attr]
            if not sol.success:
                return self._generic(ks, r_prime, x4, q, qdot_prev, t0)
            x = np.minimum(np.maximum(x4 + sol.x, lb), ub)
            certifier = self._certifier
            if certifier is None:
                certifier = self._certifier = CertificateKernel(self.n_q)
            cert = certifier(M, x - x4, lo, hi, x4, stationarity_tol=self.stationarity_tol)  # type: ignore[arg-type]
            if not cert.ok:
                return self._generic(ks, r_prime, x4, q, qdot_prev, t0)
        e4 = self.eq4_certificate((ks.J, ks.xi, r_prime), x, lb if limited else None, ub if limited else None,
                                  ks.M)  # type: ignore[arg-type]
        if e4.outcome == "wrong":
            return self._generic(ks, r_prime, x4, q, qdot_prev, t0)
        self.last_info = {
            "solver_status": "inside_box" if sol is None else sol.status, "solver_success": 1.0,
            "solver_iterations": 0.0 if sol is None else float(sol.iterations),  # type: ignore[arg-type]
            "build_time": build_time, "setup_time": 0.0 if sol is None else sol.setup_time,
            "solve_time": 0.0 if sol is None else sol.solve_time, "bound_violation": cert.primal,
            "cert_stationarity": cert.stationarity, "cert_eq4_distance": cert.eq4_distance, "cert_ok": 1.0,
            "cert_row_violation": 0.0, "fallback_used": 0.0, "box_relaxed": 0.0, **eq4_info(e4),
        }
        return x

    def _generic(self, ks: KernelState, r_prime: np.ndarray, x4: np.ndarray, q: np.ndarray | None,
                 qdot_prev: np.ndarray | None, t0: float) -> np.ndarray:
        """The generic step of :class:`QPLaw` on the kernel's data (input checks, empty boxes,
        failures, fallbacks)."""
        self.check_inputs(ks, r_prime=r_prime, q=q, qdot_prev=qdot_prev)
        M = ks.M
        zeros = np.zeros(self.n_q)

        def build(lb: np.ndarray | None, ub: np.ndarray | None) -> WdcmmQP:
            info = {"nu": self.nu, "eta": self.eta, "form": "deviation", **self.meta}
            prob = QPProblem(M, zeros, None if lb is None else lb - x4, None if ub is None else ub - x4,  # type: ignore[arg-type]
                             reference=zeros, meta=info)
            return WdcmmQP(prob, x4, M, lb, ub, meta=info)  # type: ignore[arg-type]

        return self._solve_step(build, q, qdot_prev, t0, eq4=(ks.J, ks.xi, r_prime))
