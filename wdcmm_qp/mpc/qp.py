"""The structured QP of one replan (formulations/mpc_derivation.md), assembled with a fixed sparsity.

Unknowns: the step ``d`` from the linearisation point, stage by stage,
``d = [du_0, dx_1, du_1, dx_2, ..., du_{N-1}, dx_N]`` (N (nu + nx)), so every matrix is banded.

    minimize   1/2 d^T P d + q^T d
    subject to dx_{k+1} - A_k dx_k - B_k du_k = F_k - x_{k+1}          (shooting defects, dx_0 = 0)
               lb - u_k <= du_k <= ub - u_k                           (the velocity box)
               dw_arm(x_k)^T dx_k >= w_min - w_arm(x_k),  k = 1..N    (the manipulability floor)

The pattern of P (upper triangle) and of the constraint matrices is built once (a CSC of
index arrays); a replan only scatters the kernel's numbers into it (``values[perm]``), so a solver
keeps its symbolic factorisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .data import NodeData


def _csc_perm(rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int]) -> tuple[sp.csc_matrix, np.ndarray]:
    """The CSC pattern of (rows, cols) (no duplicates) and the permutation from entry order to CSC data order."""
    m = sp.coo_matrix((np.arange(1, rows.size + 1, dtype=float), (rows, cols)), shape=shape).tocsc()
    if m.nnz != rows.size:
        raise AssertionError("duplicate entries in a QP pattern")
    perm = m.data.astype(np.int64) - 1
    m.data = np.zeros(m.nnz)
    return m, perm


@dataclass
class QPData:
    """One replan's QP (module docstring): P upper triangle, the equality rows (Aeq d = beq), the
    inequality rows ``Ain d >= lin`` (the floor), and the box ``lb <= d <= ub`` (inf for states)."""

    P: sp.csc_matrix
    q: np.ndarray
    Aeq: sp.csc_matrix
    beq: np.ndarray
    Ain: sp.csc_matrix
    lin: np.ndarray
    lb: np.ndarray
    ub: np.ndarray


class StructuredQP:
    """The fixed pattern of the predictive QP for N nodes, nx states, nu controls, and its assembly.

    Args:
        nx, nu, nodes: sizes. h: the N intervals [s]. tracking: w_r [1/s^2]. damping: diag weight per control
            (max(eta, eta_floor) Lambda) [-]. regularization: rho [-]. floor: with the floor rows (else none).
    """

    def __init__(self, nx: int, nu: int, nodes: int, *, h: np.ndarray, tracking: float, damping: np.ndarray,
                 regularization: float, floor: bool = True) -> None:
        self.nx, self.nu, self.N = nx, nu, nodes
        self.stage = nx + nu
        self.nz = nodes * self.stage
        self.h, self.w_r, self.rho = np.asarray(h, dtype=float), tracking, regularization
        self.D2 = np.asarray(damping, dtype=float) ** 2
        N, s = nodes, self.stage
        ui = np.arange(N)[:, None] * s + np.arange(nu)[None, :]  # column of du_k[i]
        xi = np.arange(N)[:, None] * s + nu + np.arange(nx)[None, :]  # column of dx_{k+1}[i]
        self.u_cols, self.x_cols = ui, xi
        # P: du blocks diagonal, dx blocks dense upper triangles
        iu, ju = np.triu_indices(nx)
        self._tri = (iu, ju)
        prow = np.r_[ui.ravel(), (xi[:, iu]).ravel()]
        pcol = np.r_[ui.ravel(), (xi[:, ju]).ravel()]
        self.P, self._pperm = _csc_perm(prow, pcol, (self.nz, self.nz))
        # Aeq: row block k = dx_{k+1} - A_k dx_k - B_k du_k (A_k only for k >= 1); entries column-major per block
        rows_dyn = np.arange(N)[:, None] * nx + np.arange(nx)[None, :]
        ii, jj = np.meshgrid(np.arange(nx), np.arange(nx), indexing="ij")
        ia, ja = ii.ravel(order="F"), jj.ravel(order="F")  # vec order of A (column-major)
        ib, jb = (a.ravel(order="F") for a in np.meshgrid(np.arange(nx), np.arange(nu), indexing="ij"))
        r_id, c_id = rows_dyn.ravel(), xi.ravel()
        r_a = (rows_dyn[1:, ia]).ravel()
        c_a = (xi[:-1, ja]).ravel()
        r_b = (rows_dyn[:, ib]).ravel()
        c_b = (ui[:, jb]).ravel()
        self.Aeq, self._aperm = _csc_perm(np.r_[r_id, r_a, r_b], np.r_[c_id, c_a, c_b], (N * nx, self.nz))
        self._n_id, self._n_a = r_id.size, r_a.size
        # Ain: the floor row of node k = 1..N on dx_k
        self.floor = floor
        nf = N if floor else 0
        r_f = np.repeat(np.arange(nf), nx)
        self.Ain, self._fperm = _csc_perm(r_f, xi[:nf].ravel(), (nf, self.nz))
        self.q = np.zeros(self.nz)
        self.beq = np.zeros(N * nx)
        self.lin = np.zeros(nf)
        self.lb = np.full(self.nz, -np.inf)
        self.ub = np.full(self.nz, np.inf)

    def assemble(self, d: NodeData, X: np.ndarray, U: np.ndarray, r_d: np.ndarray, box: tuple[np.ndarray, np.ndarray],
                 w_min: float) -> QPData:
        """The QP at the linearisation point (X (nx, N+1), U (nu, N+1)) for the node references
        ``r_d`` (3, N) at t_1..t_N [m], the box (lb, ub) on u [rad/s] and the floor ``w_min``."""
        N, w_r, rho = self.N, self.w_r, self.rho
        h = self.h[:, None]  # (N, 1): interval k weighs u_k and x_{k+1}
        G = d.G[:, :, 1:]  # (3, nx, N) at x_1..x_N
        e = d.g[:, 1:] - r_d  # (3, N) [m]
        GtG = np.einsum("ain,ajn->nij", G, G)  # (N, nx, nx)
        Px = 2 * w_r * h[:, :, None] * GtG
        Px[:, np.arange(self.nx), np.arange(self.nx)] += 2 * rho
        Pu = 2 * h * self.D2 + 2 * rho
        iu, ju = self._tri
        self.P.data[:] = np.r_[Pu.ravel(), Px[:, iu, ju].ravel()][self._pperm]
        uN = U[:, :N]
        q = self.q
        q[self.u_cols] = (2 * h * self.D2 * (uN - d.n[:, :N]).T)
        q[self.x_cols] = 2 * h * w_r * np.einsum("ain,an->ni", G, e)
        vals = np.empty(self.Aeq.nnz)
        vals[:self._n_id] = 1.0
        vals[self._n_id:self._n_id + self._n_a] = -d.A[:, :, 1:N].reshape(self.nx * self.nx, N - 1, order="F").T.ravel()
        vals[self._n_id + self._n_a:] = -d.B[:, :, :N].reshape(self.nx * self.nu, N, order="F").T.ravel()
        self.Aeq.data[:] = vals[self._aperm]
        self.beq[:] = (d.F[:, :N] - X[:, 1:]).T.ravel()
        if self.floor:
            self.Ain.data[:] = d.dw_arm[:, 1:].T.ravel()[self._fperm]
            self.lin[:] = w_min - d.w_arm[1:]
        lo, hi = box
        self.lb[self.u_cols] = lo[None, :] - uN.T
        self.ub[self.u_cols] = hi[None, :] - uN.T
        return QPData(self.P, q, self.Aeq, self.beq, self.Ain, self.lin, self.lb, self.ub)
