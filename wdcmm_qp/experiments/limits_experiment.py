"""What the QP buys: the paper's circle under speed limits and an acceleration bound.

Scheme 1 and Scheme 2 parameters (paper Table I) with |thetadot_i| <= 0.3 rad/s and
|phidot_l,r| <= 4 rad/s, with and without the acceleration bound |qdot_k - qdot_{k-1}| <= a_max dt,
each solved as the QP (formulations ``*_qp_limits``, ``*_qp_accel``) and compared with naively
clipping the closed-form eq. (4) velocity (``*_clipped``, ``*_clipped_accel``) and with the
unconstrained closed form. Violations are measured from the recorded velocities against the
declared limits, independently of what each law reports.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..infra.files import ensure_out_dir, to_jsonable
from ..result import SimulationResult

WHEEL_VMAX = 4.0  # [rad/s]
JOINT_VMAX = 0.3  # [rad/s]
ACC_MAX = 1.0  # [rad/s^2], as in the *_accel formulations

VARIANTS = [  # (label, formulation, uses the QP solver, acceleration bound declared)
    ("closed form (no limits)", "{s}", False, False),
    ("clipped closed form", "{s}_clipped", False, False),
    ("QP, speed limits", "{s}_qp_limits", True, False),
    ("clipped closed form + accel box", "{s}_clipped_accel", False, True),
    ("QP, speed limits + accel bound", "{s}_qp_accel", True, True),
]
SCHEMES = {"scheme1": "Scheme 1 (nu=6, eta=0)", "wdcmm": "Scheme 2 (nu=6, eta=0.01)"}


@dataclass
class LimitsExperiment:
    """Rows (one per scheme x variant), the run files, and the wall time [s]."""

    rows: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def violations(res: SimulationResult, *, accel: bool) -> dict[str, float]:
    """Max violation of the declared speed limits and of the acceleration bound, both as bounds on
    qdot [rad/s]: ``max(|qdot| - vmax)`` and ``max(|qdot_k - qdot_{k-1}| - a_max dt)`` (from rest)."""
    qd = res.qdot
    v = max(float(np.max(np.abs(qd[:, :2]) - WHEEL_VMAX)), float(np.max(np.abs(qd[:, 2:]) - JOINT_VMAX)), 0.0)
    steps = np.diff(np.vstack([np.zeros(qd.shape[1]), qd]), axis=0)  # the first step starts at rest
    dts = np.diff(np.r_[res.t[0] - (res.t[1] - res.t[0]), res.t])
    a = float(np.max(np.abs(steps) - ACC_MAX * dts[:, None]))
    return {"speed_violation_rad_s": v, "accel_violation_rad_s": max(a, 0.0) if accel else float("nan")}


def _run(args: tuple[str, str, str | None, float]) -> tuple[str, dict[str, Any]]:
    from ..simulator import simulate
    from ..tasks import CircleTask

    form, out, solver, dt = args
    opts = {"solver": solver} if solver else None
    t0 = time.perf_counter()
    res: SimulationResult | None
    try:
        res = simulate("wmsdm", form, CircleTask(), dt=dt, law_options=opts)
        err = None
    except Exception as exc:  # recorded, not fatal: the table says which variant failed
        res = getattr(exc, "result", None)
        err = f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    info: dict[str, Any] = {"wall_s": wall, "error": err}
    if res is not None and len(res.t) > 1:
        res.save(out, form)
        info["metrics"] = res.metrics
    return form, info


def run_limits_experiment(out_dir: str | Path = "results/qp_experiment", *, solver: str = "daqp",
                          dt: float = 0.01, workers: int = 2, figures: bool = True) -> LimitsExperiment:
    """Run the 10 circle runs (2 schemes x 5 variants), write runs, ``experiment.json``,
    ``report.md`` and figures into ``out_dir``.

    Args:
        solver: QP solver for the QP variants (an exact one gives bounds to 1e-9).
        dt: step [s]. workers: processes (runs are independent).
    """
    from ..qp.backends import make_backend

    out = ensure_out_dir(out_dir)
    make_backend(solver, 8)  # unknown solver: ConfigError now, not in a worker
    t0 = time.perf_counter()
    jobs = [(v[1].format(s=s), str(out), solver if v[2] else None, dt) for s in SCHEMES for v in VARIANTS]
    if workers > 1:
        import multiprocessing

        # spawn, not fork: the caller may hold threads (BLAS, a test runner, a Dask client)
        with ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn")) as ex:
            done = dict(ex.map(_run, jobs))
    else:
        done = dict(map(_run, jobs))
    rows = []
    for s, s_label in SCHEMES.items():
        for label, pattern, uses_qp, accel in VARIANTS:
            form = pattern.format(s=s)
            info = done[form]
            row: dict[str, Any] = {"scheme": s_label, "variant": label, "formulation": form,
                                   "solver": solver if uses_qp else "-", "error": info["error"],
                                   "wall_s": info["wall_s"]}
            npz = out / f"{form}.npz"
            if npz.is_file() and "metrics" in info:
                res = SimulationResult.load(npz)
                m = info["metrics"]
                row.update(violations(res, accel=accel))
                for k in ("max_position_error_m", "rms_position_error_m", "max_abs_theta_dot_rad_s",
                          "max_abs_phi_dot_rad_s", "saltus_rad_s2", "min_w_arm", "final_w", "complete",
                          "fallbacks", "solver_failures", "infeasible_steps", "solve_time_median_us"):
                    if k in m:
                        row[k] = m[k]
            rows.append(row)
    wall = time.perf_counter() - t0
    exp = LimitsExperiment(rows, out, wall)
    (out / "experiment.json").write_text(json.dumps(to_jsonable(
        {"rows": rows, "wall_time_s": wall, "solver": solver, "dt_s": dt,
         "limits": {"wheel_velocity_rad_s": WHEEL_VMAX, "joint_velocity_rad_s": JOINT_VMAX,
                    "acceleration_rad_s2": ACC_MAX}}), indent=2) + "\n")
    if figures:
        exp.files += _figures(out)
    (out / "report.md").write_text(_report(exp, solver, dt))
    return exp


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return "nan" if np.isnan(v) else f"{v:.3g}"
    return str(v)


def _report(exp: LimitsExperiment, solver: str, dt: float) -> str:
    cols = [("variant", "variant"), ("speed viol. [rad/s]", "speed_violation_rad_s"),
            ("accel viol. [rad/s]", "accel_violation_rad_s"), ("max err [m]", "max_position_error_m"),
            ("RMS err [m]", "rms_position_error_m"), ("max |θ̇| [rad/s]", "max_abs_theta_dot_rad_s"),
            ("saltus [rad/s²]", "saltus_rad_s2"), ("min w_arm", "min_w_arm"), ("complete", "complete")]
    lines = ["# What the QP buys: speed limits and an acceleration bound on the circle", "",
             f"Circle of the paper (docs/model.md), dt = {dt} s, RK4; QP solver `{solver}`. Limits: "
             f"|θ̇ᵢ| ≤ {JOINT_VMAX} rad/s, |φ̇| ≤ {WHEEL_VMAX} rad/s; acceleration bound "
             f"|q̇ₖ − q̇ₖ₋₁| ≤ {ACC_MAX} rad/s² · dt (from rest). Violations are measured on the recorded "
             "velocities against these limits (the acceleration bound as the bound it sets on each q̇ₖ, "
             f"in rad/s). Wall time of the experiment: {exp.wall_time_s:.1f} s.", ""]
    for scheme in SCHEMES.values():
        lines += [f"## {scheme}", "", "| " + " | ".join(c[0] for c in cols) + " |",
                  "|" + "---|" * len(cols)]
        for r in exp.rows:
            if r["scheme"] == scheme:
                lines.append("| " + " | ".join(_fmt(r.get(k)) for _, k in cols) + " |")
                if r.get("error"):
                    lines.append(f"| ↳ stopped: {r['error'][:120]} |" + " |" * (len(cols) - 1))
        lines.append("")
    lines += ["Figures: `limits_theta_dot.png` (joint speeds), `limits_error.png` (position error), "
              "`limits_wheels.png` (wheel speeds).", ""]
    return "\n".join(lines)


def _figures(out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    for what, fname, ylab in (("theta_dot", "limits_theta_dot.png", "θ̇ [rad/s]"),
                              ("error", "limits_error.png", "position error [m]"),
                              ("wheels", "limits_wheels.png", "φ̇ [rad/s]")):
        fig, axes = plt.subplots(len(SCHEMES), len(VARIANTS), figsize=(18, 6.5), sharex=True, squeeze=False)
        for i, s in enumerate(SCHEMES):
            for j, (label, pattern, _, _) in enumerate(VARIANTS):
                ax = axes[i, j]
                npz = out / f"{pattern.format(s=s)}.npz"
                if npz.is_file():
                    r = SimulationResult.load(npz)
                    if what == "theta_dot":
                        ax.plot(r.t, r.qdot[:, 2:], lw=0.8)
                    elif what == "wheels":
                        ax.plot(r.t, r.qdot[:, :2], lw=0.8)
                    else:
                        ax.semilogy(r.t, np.maximum(r.position_error, 1e-12), lw=0.8)
                ax.set_title(f"{SCHEMES[s].split(' (')[0]}: {label}", fontsize=8)
                if j == 0:
                    ax.set_ylabel(ylab)
                if i == len(SCHEMES) - 1:
                    ax.set_xlabel("t [s]")
        fig.tight_layout()
        path = out / fname
        fig.savefig(path, dpi=90)
        plt.close(fig)
        files.append(path)
    return files
