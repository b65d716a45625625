"""Counts of the eq. (4) certificate's outcomes against eq. (4) in 60-digit arithmetic (mpmath).

States: half of them with the end effector 0 to 1e-3 m from the wheel-axle line (log-uniform
distance, a tenth exactly on it), half 1e-2 to 0.5 m away (the hold-out set); random commanded
velocities; for each eta, the step of the per-step Controller (numpy law, DAQP) and of the
compiled step (generated C, :class:`~wdcmm_qp.kernels.qp_control.CompiledQPStep`; a step it hands
back is the law's). Printed per eta and path: outcomes, how many certified steps are more than
1e-6 relative from eq. (4) (must be 0), how many far steps are not certified (must be 0), and how
often the two paths disagree. Then, with box limits (|phidot| <= 4, |thetadot| <= 0.3 rad/s),
the constrained steps of eta = 1e-2 within 2 mm to 3 cm of the line: how many are regularised by
the metric's floor, and their largest distance to the unfloored box optimum [rad/s].

Run: python benchmarks/eq4_certificate.py [--states N] [--no-compiled]
"""

from __future__ import annotations

import argparse
import collections
import math
import sys
import time
from pathlib import Path

import numpy as np

import wdcmm_qp as w

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_eq4_certificate import axle_state, mp_eq4  # noqa: E402

ETAS = (0.0, 1e-9, 1e-8, 1e-6, 1e-4, 1e-2, 0.1, 1.0)


def _distances(rng: np.random.Generator, n: int) -> list[float]:
    near = [0.0 if k % 10 == 0 else float(10 ** rng.uniform(-15, -3)) for k in range(n // 2)]
    return near + [float(10 ** rng.uniform(-2, math.log10(0.5))) for _ in range(n - n // 2)]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--states", type=int, default=400)
    ap.add_argument("--no-compiled", action="store_true")
    a = ap.parse_args()
    robot = w.load_robot("wmsdm")
    kin = w.Kinematics(robot)
    rng = np.random.default_rng(2026)
    states = [(d, axle_state(kin, rng, d), rng.normal(size=3) * 0.3) for d in _distances(rng, a.states)]
    print(f"{len(states)} states ({sum(d < 1e-2 for d, _, _ in states)} within 1e-3 m of the axle line), "
          f"{len(ETAS)} values of eta")
    t0 = time.perf_counter()
    for eta in ETAS:
        ctrl = w.Controller(robot, w.Parameters(eta=eta), solver="daqp", fallback="zero")
        cs = None
        if not a.no_compiled:
            from wdcmm_qp.kernels.qp_control import CompiledQPStep

            cs = CompiledQPStep(robot, w.load_formulation("wdcmm_qp").with_params(eta=eta), dt=0.01)
        c: collections.Counter[str] = collections.Counter()
        for d, p, rp in states:
            ks = kin.evaluate(p)
            ref = mp_eq4(ks.J, ks.xi, rp, nu=6.0, eta=eta)
            st = ctrl.step(p, np.r_[0.0, 0.0, p[3:]], rp)
            ctrl.reset()
            info = st.info
            outcome = ("ill-conditioned" if info["cert_ill_conditioned"] else "certified" if st.certified
                       else "failed")
            c[f"numpy {'far' if d >= 1e-2 else 'near'} {outcome}"] += 1
            err = float(np.linalg.norm(st.qdot - ref) / np.linalg.norm(ref))
            c["numpy certified and wrong"] += int(st.certified and err > 1e-6)
            c["numpy far not certified"] += int(d >= 1e-2 and not st.certified)
            if cs is not None:
                try:
                    x = cs.step(p, ks.position, rp)
                except w.SolverError:  # its law's policy is "raise": a wrong answer refused
                    c["compiled refused"] += 1
                    c["paths disagree"] += int(st.certified)
                    continue
                vouched = not cs.last["fallback"]
                cert = vouched or cs.law.last_info["cert_ok"] == 1.0
                c["compiled vouched (no Python)"] += int(vouched)
                errc = float(np.linalg.norm(x - ref) / np.linalg.norm(ref))
                c["compiled certified and wrong"] += int(cert and errc > 1e-6)
                c["compiled far not certified"] += int(d >= 1e-2 and not cert)
                c["paths disagree"] += int(cert != st.certified)
        print(f"eta = {eta:g}: " + ", ".join(f"{k} {v}" for k, v in sorted(c.items())))
    print(f"({time.perf_counter() - t0:.0f} s)")
    _constrained(robot, kin, rng)


def _constrained(robot: w.Robot, kin: w.Kinematics, rng: np.random.Generator, n: int = 620) -> None:
    ctrl = w.Controller(robot, w.Parameters(eta=1e-2), solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)],
                        fallback="zero")
    c: collections.Counter[str] = collections.Counter()
    worst = 0.0
    while c["constrained"] < n:
        d = float(10 ** rng.uniform(math.log10(2e-3), math.log10(3e-2)))
        p = axle_state(kin, rng, d)
        st = ctrl.step(p, np.r_[0.0, 0.0, p[3:]], rng.normal(size=3) * 0.3)
        ctrl.reset()
        if st.info["solver_status"] == "inside_box" or not np.any(np.abs(st.qdot[2:]) >= 0.3 - 1e-12):
            continue
        c["constrained"] += 1
        if st.info["cert_regularised"]:
            c["regularised"] += 1
            c["regularised, certified"] += int(st.certified)
            worst = max(worst, st.info["cert_regularised_distance"])
        c["certified"] += int(st.certified)
    print(f"box limits, eta = 0.01, 2 mm to 3 cm from the axle line: {dict(c)}; largest distance of a "
          f"regularised step to the unfloored optimum {worst:.3g} rad/s")


if __name__ == "__main__":
    main()
