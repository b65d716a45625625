"""The runs of the constrained experiment: tasks x schemes x variants, one process-pool job each.

Every limited variant declares |thetadot_i| <= ``JOINT_VMAX``, |phidot| <= ``WHEEL_VMAX``
(checked before any run starts). A job simulates one run, saves it (``<run>.npz`` +
``<run>.json``) and measures it (:func:`measure`) from the recorded arrays; the unconstrained
closed form is measured against the same limits, to show by how much it breaks them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...errors import ConfigError
from ...formulation import Formulation, load_formulation
from ...infra.parallel import process_pool
from ...infra.progress import run_with_progress
from ...infra.suggest import did_you_mean
from ...result import SimulationResult
from .metrics import speed_violation, task_path, w_arm_ratio

WHEEL_VMAX = 4.0  # [rad/s]
JOINT_VMAX = 0.3  # [rad/s]

TASKS = {"circle": "circle", "v": "V"}
SCHEMES = {"scheme1": "Scheme 1 (nu=6, eta=0)", "wdcmm": "Scheme 2 (nu=6, eta=0.01)"}
#: name -> (label, formulation pattern, uses the QP solver)
VARIANTS = {
    "closed": ("closed form (no limits)", "{s}", False),
    "clipped": ("clipped closed form", "{s}_clipped", False),
    "qp": ("weighted QP", "{s}_qp_limits", True),
    "priority": ("tracking-first QP", "{s}_qp_priority_limits", True),
    "timescaled": ("time-scaled QP", "{s}_qp_timescaled_limits", True),
    "plan": ("whole-task plan", "{s}_qp_limits", False),  # wdcmm_qp.planning; its run cached (.plan_rows)
}
EVENTS = ("solver_failures", "fallbacks", "secondary_failures", "path_left_steps", "infeasible_steps")


@dataclass
class RunSpec:
    """One run: a task, a formulation (by name or object), its file name and its table labels."""

    task: str
    scheme: str
    variant: str
    formulation: str | Formulation
    name: str
    solver: str | None = None
    labels: dict[str, Any] = field(default_factory=dict)

    @property
    def formulation_name(self) -> str:
        f = self.formulation
        return f.name if isinstance(f, Formulation) else f


def select(value: list[str] | None, known: dict[str, Any], what: str) -> list[str]:
    """``value`` (None: all of ``known``) checked against ``known``.

    Raises:
        ConfigError: an unknown or repeated name, or an empty selection.
    """
    if value is None:
        return list(known)
    bad = [v for v in value if v not in known]
    if bad or not value or len(set(value)) != len(value):
        hint = did_you_mean(bad[0], known) if bad else ""
        raise ConfigError(f"{what} must be distinct names among {list(known)}, got {value!r}{hint}", name=what,
                          value=value)
    return list(value)


def experiment_specs(tasks: list[str], schemes: list[str], variants: list[str], solver: str) -> list[RunSpec]:
    """The runs of the selection, in table order (task, scheme, variant)."""
    specs = []
    for t in tasks:
        for s in schemes:
            for v in variants:
                label, pattern, uses_qp = VARIANTS[v]
                form = pattern.format(s=s)
                name = f"{t}_{form}_plan" if v == "plan" else f"{t}_{form}"
                specs.append(RunSpec(t, s, v, form, name, solver if uses_qp else None,
                                     {"task": TASKS[t], "scheme": SCHEMES[s], "variant": label, "task_key": t,
                                      "scheme_key": s, "variant_key": v}))
    return specs


def check_limits(spec: RunSpec) -> None:
    """ConfigError unless a limited formulation declares exactly the experiment's velocity limits."""
    form = load_formulation(spec.formulation)
    if spec.variant == "closed":
        return
    lim = form.tables.get("limits", {})
    if lim.get("wheel_velocity") != WHEEL_VMAX or lim.get("joint_velocity") != JOINT_VMAX or \
            set(lim) - {"wheel_velocity", "joint_velocity"}:
        raise ConfigError(f"formulation {form.name!r} declares limits {lim!r}; the experiment compares "
                          f"wheel_velocity = {WHEEL_VMAX}, joint_velocity = {JOINT_VMAX} only",
                          name="limits", value=lim)


def run_one(spec: RunSpec, out: str, dt: float) -> dict[str, Any]:
    """Simulate, save and measure one run (a process-pool job). A run that stops early is
    recorded with its error and measured on what it recorded."""
    from ...simulator import simulate
    from ...trajectories import make_trajectory

    task = make_trajectory(spec.task)
    opts = {"solver": spec.solver} if spec.solver else None
    t0 = time.perf_counter()
    res: SimulationResult | None
    extra: dict[str, Any] = {}
    if spec.variant == "plan":
        from .plan_rows import plan_row

        res, err, extra = plan_row(spec.task, spec.formulation_name, spec.name, out, dt)
    else:
        try:
            res, err = simulate("wmsdm", spec.formulation, task, dt=dt, law_options=opts), None
        except Exception as exc:  # noqa: BLE001 - recorded: the table says which run failed and why
            res, err = getattr(exc, "result", None), f"{type(exc).__name__}: {exc}"
    row: dict[str, Any] = {**spec.labels, "run": spec.name, "formulation": spec.formulation_name,
                           "solver": spec.solver or "-", "error": err, "wall_s": time.perf_counter() - t0, **extra}
    if res is not None and len(res.t) > 1:
        if spec.variant != "plan":  # a plan's run is saved (or reused) by plan_row
            res.save(out, spec.name)
        row.update(measure(res, task))
    return row


def measure(res: SimulationResult, task: Any) -> dict[str, Any]:
    """The table's numbers for one recorded run (see :mod:`.metrics`)."""
    m = res.metrics
    path, sampling_error = task_path(task, res.r[0])  # the simulator anchors the task at r(0)
    dist = path.distance(res.r)
    ratio = w_arm_ratio(res.w_arm)
    out: dict[str, Any] = {
        "steps": int(len(res.t)), "complete": bool(m["complete"]),
        "max_position_error_m": m["max_position_error_m"], "rms_position_error_m": m["rms_position_error_m"],
        "max_path_distance_m": float(dist.max()), "path_sampling_error_m": sampling_error,
        "max_abs_theta_dot_rad_s": m["max_abs_theta_dot_rad_s"], "saltus_rad_s2": m["saltus_rad_s2"],
        "min_w_arm": m["min_w_arm"], "initial_w_arm": m["initial_w_arm"],
        "min_w_arm_ratio": float(ratio.min()),
        "max_bound_violation_rad_s": speed_violation(res.qdot, WHEEL_VMAX, JOINT_VMAX),
        "law_reported_bound_violation": m.get("max_bound_violation"),
        "time_scaled": "progress_tau" in res.extra,
        "lag_at_nominal_end_s": m.get("lag_at_nominal_end_s"), "extra_time_s": m.get("extra_time_s"),
        "path_completed": m.get("path_completed"),
    }
    out.update({k: int(m[k]) if k in m else None for k in EVENTS})
    return out


def run_specs(specs: list[RunSpec], out: Path, dt: float, workers: int, *, progress: bool = True,
              desc: str = "qp-experiment") -> list[dict[str, Any]]:
    """Every run of ``specs`` on the process pool (a progress bar ``desc`` on stderr unless ``progress``
    is False); the rows in the order of ``specs``."""
    for s in specs:
        check_limits(s)
    with process_pool(min(workers, len(specs))) as pool:
        return run_with_progress(pool, run_one, [(s, str(out), dt) for s in specs], desc=desc, enabled=progress)


def load_run(out: Path, name: str) -> SimulationResult | None:
    """A saved run, or None if it recorded nothing."""
    p = out / f"{name}.npz"
    return SimulationResult.load(p) if p.is_file() else None
