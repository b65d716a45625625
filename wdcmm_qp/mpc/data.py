"""The predictive QP's data (formulations/mpc_derivation.md) as one compiled CasADi kernel.

One call ``(X, U, prm) -> (F, A, B, g, G, w_arm, dw_arm, n)`` linearises the prediction at all
N + 1 nodes of the linearisation point at once (``node.map(N + 1)``, generated C, cached by
:func:`wdcmm_qp.kernels.cache.load_kernel`, called through the buffer API):

* ``F = f(x_k, u_k, h)``: the exact platform transition over one hold of ``h`` [s]
  (:func:`wdcmm_qp.discrete.discrete_model`, wheel angles dropped: nothing depends on them);
  ``A = dF/dx``, ``B = dF/du``: the Jacobians of the shooting defects;
* ``g(x_k)`` [m] and ``G = dg/dx``: the end-effector position and its Jacobian (tracking residuals);
* ``w_arm(x_k)`` and its gradient: the linearised manipulability floor;
* ``n = nu (I - J^+ J) xi`` [rad/s] at x_k: eq. (4)'s null-space velocity, the target of the
  damping term.

Layout: ``x = p = [x_C, y_C, phi, theta]`` (3 + n), ``u = qdot`` (2 + n); ``X`` is (3 + n, N + 1)
with column 0 the measured state, ``U`` is (2 + n, N + 1) (its last column only feeds F's unused
last column); ``prm`` is (2, N + 1): each node's interval h_k [s] over nu. Every output is
column-major, one column a node.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..discrete import discrete_model
from ..kernels.buffer import Buffered
from ..kernels.cache import Kernel, load_kernel
from ..kernels.functions import robot_description
from ..kinematics import Kinematics, symbolic
from ..robot import Robot


@functools.cache
def _source_digest() -> str:
    """SHA-256 of this module and the discrete model (the cache key's own part: the kernel cache
    hashes only :mod:`wdcmm_qp.kernels`)."""
    from .. import discrete as model

    h = hashlib.sha256(Path(__file__).read_bytes())
    h.update(Path(model.__file__).read_bytes())
    return h.hexdigest()


def node_function(robot: Robot, kinematics: Kinematics | None = None) -> ca.Function:
    """The per-node linearisation ``(x, u, prm) -> (F, vec A, vec B, g, vec G, w_arm, dw_arm, n)``
    (module docstring; ``prm = [h, nu]``)."""
    kin = kinematics if kinematics is not None else Kinematics(robot)
    model = discrete_model(robot, kinematics=kin)
    sym = symbolic(kin)
    n = robot.n_arm
    nx, nu = 3 + n, 2 + n
    x, u, prm = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("prm", 2)
    h, nu_gain = prm[0], prm[1]
    xf = model.step(ca.vertcat(x, 0, 0), u, h)[:nx]
    on_p = ca.Function("on_p", [sym["p"]], [sym["g"], sym["J"], sym["xi"], sym["w_arm"]])
    g, J, xi, wa = on_p(x)
    null_xi = xi - J.T @ ca.solve(J @ J.T, J @ xi)  # (I - J^+ J) xi for a full-rank J
    outs = [xf, ca.vec(ca.jacobian(xf, x)), ca.vec(ca.jacobian(xf, u)), g, ca.vec(ca.jacobian(g, x)), wa,
            ca.gradient(wa, x), nu_gain * null_xi]
    outs = [ca.densify(o) for o in outs]  # dense buffers: structural zeros stored too
    return ca.Function("mpc_node", [x, u, prm], outs, ["x", "u", "prm"],
                       ["F", "A", "B", "g", "G", "w_arm", "dw_arm", "n"])


def horizon_function(name: str, robot: Robot, nodes: int, kinematics: Kinematics | None = None) -> ca.Function:
    """All N + 1 nodes in one function named ``name`` (the kernel that is compiled); its third input
    is (2, N + 1): each node's interval h_k [s] over the gain nu."""
    node = node_function(robot, kinematics)
    n = robot.n_arm
    X, U, prm = ca.MX.sym("X", 3 + n, nodes + 1), ca.MX.sym("U", 2 + n, nodes + 1), ca.MX.sym("prm", 2, nodes + 1)
    outs = node.map(nodes + 1)(X, U, prm)
    return ca.Function(name, [X, U, prm], list(outs), ["X", "U", "prm"], node.name_out())


def _steps_function(name: str, step: ca.Function, m: int) -> ca.Function:
    """``step`` at m states at once, named ``name``: (X (nx + 2, m), U (nu, m), h (m,)) -> X+ (the plan's shift)."""
    X = ca.MX.sym("X", step.size1_in(0), m)
    U = ca.MX.sym("U", step.size1_in(1), m)
    h = ca.MX.sym("h", m)
    return ca.Function(name, [X, U, h], [step.map(m)(X, U, h.T)], ["X", "U", "h"], ["X_next"])


@dataclass
class NodeData:
    """One evaluation of the horizon kernel, as arrays with the node last (views into the kernel's buffers).

    Attributes:
        F: (nx, N+1) transitions [m, rad]. A: (nx, nx, N+1). B: (nx, nu, N+1) [m s, s].
        g: (3, N+1) [m]. G: (3, nx, N+1). w_arm: (N+1,). dw_arm: (nx, N+1). n: (nu, N+1) [rad/s].
    """

    F: np.ndarray
    A: np.ndarray
    B: np.ndarray
    g: np.ndarray
    G: np.ndarray
    w_arm: np.ndarray
    dw_arm: np.ndarray
    n: np.ndarray


class HorizonKernel:
    """The compiled horizon kernel of ``robot`` for N = ``nodes`` intervals, called in place.

    Args:
        robot: the robot. nodes: N. kinematics: reuse a built :class:`Kinematics`.
        cache: kernel cache directory (default: :func:`wdcmm_qp.kernels.cache.cache_dir`).
    """

    def __init__(self, robot: Robot, nodes: int, *, kinematics: Kinematics | None = None,
                 cache: str | None = None) -> None:
        self.nx, self.nu, self.nodes = 3 + robot.n_arm, 2 + robot.n_arm, nodes
        description = {"kind": "mpc_horizon", "robot": robot_description(robot), "nodes": nodes,
                       "source": _source_digest()}
        self.kernel: Kernel = load_kernel("wdcmm_mpc", description,
                                          lambda name: horizon_function(name, robot, nodes, kinematics), cache=cache)
        self._buf = Buffered(self.kernel.function)
        nx, nu, m = self.nx, self.nu, nodes + 1
        o = self._buf.outputs
        self.data = NodeData(o[0].reshape(nx, m, order="F"), o[1].reshape(nx, nx, m, order="F"),
                             o[2].reshape(nx, nu, m, order="F"), o[3].reshape(3, m, order="F"),
                             o[4].reshape(3, nx, m, order="F"), o[5], o[6].reshape(nx, m, order="F"),
                             o[7].reshape(nu, m, order="F"))
        self._step = discrete_model(robot, kinematics=kinematics).step
        self.shift_kernel: Kernel = load_kernel("wdcmm_mpc_shift", {**description, "kind": "mpc_shift"},
                                                lambda name: _steps_function(name, self._step, m), cache=cache)
        self._shift = Buffered(self.shift_kernel.function)
        self._xw = np.zeros((nx + 2, m))
        self._prm = np.zeros((2, m))

    def node_step(self, x: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
        """The exact transition of one state x over h [s] with u held (:mod:`wdcmm_qp.discrete`)."""
        return np.asarray(self._step(np.r_[x, 0.0, 0.0], u, h)).ravel()[:self.nx]

    def steps(self, X: np.ndarray, U: np.ndarray, h: np.ndarray) -> np.ndarray:
        """``node_step`` at N + 1 states at once: X (nx, N+1), U (nu, N+1), h (N+1,) -> (nx, N+1)."""
        self._xw[:self.nx] = X
        out = self._shift(self._xw, U, h)[0]
        return out.reshape(self.nx + 2, -1, order="F")[:self.nx].copy()

    def __call__(self, X: np.ndarray, U: np.ndarray, h: np.ndarray, nu_gain: float) -> NodeData:
        """Evaluate at the linearisation point (X (nx, N+1), U (nu, N+1)), node intervals h (N+1,) [s];
        returns :attr:`data` (overwritten by the next call)."""
        self._prm[0] = h
        self._prm[1] = nu_gain
        self._buf(X, U, self._prm)
        return self.data
