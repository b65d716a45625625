"""The CasADi functions compiled into kernels, and the descriptions that key them in the cache.

* ``law``: ``(p, ref, prm) -> [g, w, w_arm, qdot, flag]``: one control step, kinematics at p
  plus the closed-form law (paper eq. (4), :mod:`.closed_form`) at
  ``r' = rdot_d + lambda_p (r_d - g(p))``; ``ref = [r_d, rdot_d]`` (6 numbers, [m], [m/s]),
  ``prm = [lambda_p, nu, eta, Lambda_D...]``.
* ``rk4``: ``(y, h, ref, prm) -> [y_next, g, w, w_arm, qdot, flag]``: one classical RK4 step of
  ``y = [p, phi_l, phi_r]`` with ``y' = [T(phi) qdot, qdot_wheels]`` (four law evaluations), the
  recorded quantities at the first stage, and the flag of any stage. ``ref`` holds
  ``[r_d, rdot_d]`` at t, t + h/2 and t + h (18 numbers); ``prm`` as for ``law``.

Units: p = [x_C [m], y_C [m], phi [rad], theta [rad]], h [s], qdot [rad/s].
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import casadi as ca

from ..kinematics import Kinematics, symbolic
from ..robot import Robot
from .cache import Kernel, cache_dir, load_kernel
from .closed_form import law_expr


def robot_description(robot: Robot) -> dict[str, Any]:
    """Everything of a robot that the generated code depends on (chain geometry with the mount,
    frozen values and mimic relations; platform)."""
    pl = robot.platform
    return {"chain": [(j.name, j.kind, j.xyz, j.rpy, j.axis, j.frozen, j.mimic) for j in robot.chain],
            "platform": (pl.wheel_radius, pl.half_axle, pl.offset)}


class _Parts:
    """Symbolic kinematics of a robot, split into the pieces the kernels need."""

    def __init__(self, robot: Robot) -> None:
        sym = symbolic(Kinematics(robot))
        self._kin = ca.Function("kin", [sym["p"]], [sym[k] for k in ("g", "J", "w", "w_arm", "xi")])
        self.n_p = 3 + robot.n_arm
        self.n_q = robot.n_q
        pl = robot.platform
        self.r, self.d, self.c = pl.wheel_radius, pl.offset, pl.wheel_radius / (2 * pl.half_axle)

    def kinematics(self, p: ca.SX) -> tuple[ca.SX, ca.SX, ca.SX, ca.SX, ca.SX]:
        """g, J, w, w_arm, xi at p (the expressions of :class:`Kinematics`)."""
        g, J, w, w_arm, xi = self._kin(p)
        return g, J, w, w_arm, xi

    def qdot(self, p: ca.SX, ref: ca.SX, prm: ca.SX, free: tuple[int, ...]) -> tuple[ca.SX, ...]:
        """g, w, w_arm, qdot, flag of one control step (see module docstring)."""
        g, J, w, w_arm, xi = self.kinematics(p)
        qdot, flag = law_expr(J, xi, ref[3:6] + prm[0] * (ref[:3] - g), prm[1:], free)
        return g, w, w_arm, qdot, flag

    def platform_rates(self, phi: Any, qdot: Any) -> Any:
        """p' = T(phi) qdot (as :meth:`Kinematics.platform_rates`; SX or MX)."""
        v = self.r / 2 * (qdot[0] + qdot[1])
        om = self.c * (qdot[1] - qdot[0])
        cph, sph = ca.cos(phi), ca.sin(phi)
        return ca.vertcat(v * cph - self.d * om * sph, v * sph + self.d * om * cph, om, qdot[2:])


def law_function(robot: Robot, free: tuple[int, ...], name: str) -> ca.Function:
    """The ``law`` function of the module docstring."""
    parts = _Parts(robot)
    n_d = parts.n_q - len(free)
    p, ref, prm = ca.SX.sym("p", parts.n_p), ca.SX.sym("ref", 6), ca.SX.sym("prm", 3 + n_d)
    g, w, w_arm, qdot, flag = parts.qdot(p, ref, prm, free)
    return ca.Function(name, [p, ref, prm], [ca.vertcat(g, w, w_arm, qdot, flag)], ["p", "ref", "prm"], ["out"])


def rk4_function(robot: Robot, free: tuple[int, ...], name: str) -> ca.Function:
    """The ``rk4`` function of the module docstring: four calls of the ``law`` function (its code
    generated once, not four times inlined: a quarter of the C to compile)."""
    parts = _Parts(robot)
    n_p, n_q, n_d = parts.n_p, parts.n_q, parts.n_q - len(free)
    law = law_function(robot, free, f"{name}_law")
    y, h = ca.MX.sym("y", n_p + 2), ca.MX.sym("h")
    ref, prm = ca.MX.sym("ref", 18), ca.MX.sym("prm", 3 + n_d)

    def rates(yy: ca.MX, stage: int) -> tuple[ca.MX, ...]:
        out = law(yy[:n_p], ref[6 * stage:6 * stage + 6], prm)
        g, w, w_arm, qdot, flag = out[0:3], out[3], out[4], out[5:5 + n_q], out[5 + n_q]
        return ca.vertcat(parts.platform_rates(yy[2], qdot), qdot[:2]), qdot, g, w, w_arm, flag

    k1, qdot, g, w, w_arm, f1 = rates(y, 0)
    k2, *_, f2 = rates(y + h / 2 * k1, 1)
    k3, *_, f3 = rates(y + h / 2 * k2, 1)
    k4, *_, f4 = rates(y + h * k3, 2)
    y_next = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    flag = ca.fmax(ca.fmax(f1, f2), ca.fmax(f3, f4))
    return ca.Function(name, [y, h, ref, prm], [ca.vertcat(y_next, g, w, w_arm, qdot, flag)],
                       ["y", "h", "ref", "prm"], ["out"])


_LOADED: dict[tuple[str, str, str], Any] = {}


def _load(base: str, robot: Robot, free: tuple[int, ...], builder: Any, cache: str | Path | None,
          extra_c: Any = None) -> Kernel:
    desc = {"kind": base, "robot": robot_description(robot), "free": list(free)}
    memo = (base, json.dumps(desc, sort_keys=True, default=str), str(cache_dir(cache)))
    k = _LOADED.get(memo)
    if k is None:
        k = load_kernel(base, desc, lambda name: builder(robot, free, name), extra_c=extra_c, cache=cache)
        _LOADED[memo] = k
    return k


def law_kernel(robot: Robot, free: tuple[int, ...], *, cache: str | Path | None = None) -> Kernel:
    """The compiled ``law`` kernel of ``robot`` with undamped coordinates ``free`` (cached)."""
    return _load("wdcmm_law", robot, free, law_function, cache)


def rk4_kernel(robot: Robot, free: tuple[int, ...], *, cache: str | Path | None = None) -> Kernel:
    """The compiled ``rk4`` kernel (with its whole-trajectory loop) of ``robot`` (cached)."""
    from .trajectory import driver_c

    return _load("wdcmm_rk4", robot, free, rk4_function, cache, driver_c(5 + robot.n_arm, robot.n_q))
