"""``run_physics_experiment``: the velocity-level laws on the MuJoCo plant (``wdcmm-qp physics-experiment``).

Laws x tasks x actuators x floor friction, each run on the MuJoCo plant (:mod:`wdcmm_qp.physics`) at
the control period with a zero-order hold (:mod:`wdcmm_qp.sampled`), next to the same law on the
kinematic plant twice: evaluated continuously inside RK4 (the project's usual run) and sampled with
the same hold (so the hold's share of the gap is told apart from the actuators' and the contact's).
Writes every run (``runs/<name>.npz`` / ``.json``), ``experiment.json`` (rows, plant settings) and
``report.md`` (the table). Progress on stderr (tqdm). A time-scaled run's error is measured against
its own progress along the path.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..config import make_run_config
from ..errors import ConfigError, SimulationError
from ..formulation import available_formulations, load_formulation
from ..infra.files import atomic_write_text, ensure_out_dir, write_json
from ..infra.suggest import did_you_mean
from ..result import SimulationResult
from ..sampled import sampled_refusal, simulate_sampled
from ..simulator import simulate

#: The laws compared.
LAWS = ("wdcmm", "wdcmm_qp_limits", "wdcmm_qp_timescaled_limits", "wdcmm_mpc_limits")
TASKS = ("circle", "v")
#: Velocity-actuator gains [N m s/rad] (wheels, arm).
ACTUATORS = {"stiff": {"wheel_kv": 100.0, "arm_kv": 200.0}, "soft": {"wheel_kv": 2.0, "arm_kv": 5.0}}
#: Sliding friction of the driving wheels on the floor [-].
FRICTIONS = (1.0, 0.3)


@dataclass
class PhysicsExperiment:
    """The rows (table order), the output folder, the wall time [s] and the files written."""

    rows: list[dict[str, Any]]
    out_dir: Path
    wall_time_s: float
    files: list[Path] = field(default_factory=list)


def default_laws() -> list[str]:
    """:data:`LAWS` that are shipped formulations here and that the sampled loop runs."""
    shipped = set(available_formulations())
    return [law for law in LAWS if law in shipped and sampled_refusal(load_formulation(law).law) is None]


def _select(value: list[Any] | None, known: tuple[Any, ...] | list[Any], default: list[Any], what: str) -> list[Any]:
    if value is None:
        return list(default)
    bad = [v for v in value if v not in known]
    hint = ""
    if bad:
        hint = did_you_mean(bad[0], known) if bad[0] not in LAWS else \
            "; it is not a shipped formulation, or the sampled loop does not run it"
        hint = f" ({bad[0]!r}{hint})"
    if bad or not value or len(set(value)) != len(value):
        raise ConfigError(f"{what} must be distinct values among {list(known)}, got {value!r}{hint}", name=what,
                          value=value)
    return list(value)


def _row(res: SimulationResult, **key: Any) -> dict[str, Any]:
    m = res.metrics
    err = res.position_error
    return {**key, "max_error_m": float(err.max()) if len(err) else float("nan"),
            "rms_error_m": float(np.sqrt(np.mean(err ** 2))) if len(err) else float("nan"),
            "max_abs_theta_dot_rad_s": m.get("max_abs_theta_dot_rad_s"),
            "max_jump_wheel_rad_s": m.get("max_command_jump_wheel_rad_s"),
            "max_jump_arm_rad_s": m.get("max_command_jump_arm_rad_s"),
            "max_slip_m_s": m.get("max_wheel_slip_m_s"), "max_lateral_m_s": m.get("max_axle_lateral_speed_m_s"),
            "max_tilt_deg": float(np.degrees(m["max_tilt_rad"])) if "max_tilt_rad" in m else None,
            "max_hop_m": m.get("max_abs_platform_z_m"), "lag_s": m.get("lag_at_nominal_end_s"),
            "complete": res.complete, "error": res.events.get("error")}


def _run(fn: Any, runs: Path, name: str, files: list[Path]) -> SimulationResult:
    try:
        res = fn()
    except SimulationError as exc:
        if exc.result is None:
            raise
        res = exc.result
    files.extend(res.save(runs, name))
    return res


def run_physics_experiment(out_dir: str | Path = "results/physics_experiment", *, laws: list[str] | None = None,
                           tasks: list[str] | None = None, actuators: list[str] | None = None,
                           frictions: list[float] | None = None, control_dt: float = 0.01,
                           progress: bool = True) -> PhysicsExperiment:
    """Run laws x tasks x actuators x frictions on the MuJoCo plant (module docstring).

    Args:
        out_dir: output folder. laws: among :func:`default_laws`. tasks: among :data:`TASKS`.
        actuators: among :data:`ACTUATORS`. frictions: among :data:`FRICTIONS` [-].
        control_dt: control period [s] (a whole number of the plant's 1 ms timesteps).
        progress: a tqdm bar on stderr.

    Raises:
        ConfigError: a bad selection or period (before anything is written); MuJoCo missing.
    """
    from tqdm import tqdm

    from ..plants import make_plant

    laws = _select(laws, default_laws(), default_laws(), "laws")
    tasks = _select(tasks, TASKS, list(TASKS), "tasks")
    acts = _select(actuators, tuple(ACTUATORS), list(ACTUATORS), "actuators")
    fr = _select(frictions, FRICTIONS, list(FRICTIONS), "frictions")
    ts = _defaults()["timestep"]
    if isinstance(control_dt, bool) or not (isinstance(control_dt, (int, float)) and np.isfinite(control_dt)
                                            and control_dt >= ts
                                            and abs(round(control_dt / ts) * ts - control_dt) <= 1e-9 * control_dt):
        raise ConfigError(f"control_dt must be a whole number of the plant's {ts:g} s timesteps, got {control_dt!r}",
                          name="control_dt", value=control_dt)
    cfgs = {(law, task): make_run_config("wmsdm", law, task, dt=control_dt) for law in laws for task in tasks}
    for cfg in cfgs.values():  # the period against each run first: a law's own grid check names the run's dt
        if control_dt > cfg.task.duration:
            raise ConfigError(f"control_dt {control_dt:g} s is longer than the {cfg.task.name} run "
                              f"({cfg.task.duration:g} s)", name="control_dt", value=control_dt)
    for cfg in cfgs.values():
        cfg.make_law()
    make_plant("mujoco", cfgs[(laws[0], tasks[0])].robot)  # MuJoCo present, model accepted
    t0 = time.perf_counter()
    out = ensure_out_dir(out_dir)
    runs = out / "runs"
    files: list[Path] = []
    rows: list[dict[str, Any]] = []
    total = len(cfgs) * (2 + len(acts) * len(fr))
    bar = tqdm(total=total, desc="physics-experiment", unit="run", file=sys.stderr, disable=not progress)
    for (law, task), cfg in cfgs.items():
        ref_rows = {}
        for plant, kw in (("continuous", {}), ("held", {"control_dt": control_dt})):
            res = _run(lambda cfg=cfg, kw=kw: simulate(cfg, **kw), runs, f"{task}_{law}_kinematic_{plant}", files)
            ref_rows[plant] = float(res.position_error.max())
            bar.update()
        for act in acts:
            for mu in fr:
                settings = {**ACTUATORS[act], "wheel_friction": mu}
                name = f"{task}_{law}_mujoco_{act}_mu{mu:g}"
                res = _run(lambda cfg=cfg, s=settings: simulate_sampled(cfg, plant="mujoco", control_dt=control_dt,
                                                                         plant_settings=s), runs, name, files)
                rows.append(_row(res, law=law, task=task, actuators=act, friction=mu, run=name,
                                 kinematic_max_error_m=ref_rows["continuous"],
                                 kinematic_held_max_error_m=ref_rows["held"]))
                bar.update()
    bar.close()
    wall = time.perf_counter() - t0
    doc = {"rows": rows, "control_dt_s": control_dt, "actuators": ACTUATORS, "frictions": fr,
           "plant_defaults": _defaults(), "wall_time_s": wall}
    files.append(write_json(out / "experiment.json", doc))
    report = out / "report.md"
    atomic_write_text(report, report_markdown(rows, control_dt))
    files.append(report)
    return PhysicsExperiment(rows, out, wall, files)


def _defaults() -> dict[str, Any]:
    from ..physics.settings import plant_settings

    return plant_settings().to_dict()


def _g(v: Any, fmt: str = ".2g") -> str:
    return "—" if v is None or (isinstance(v, float) and not np.isfinite(v)) else format(v, fmt)


def report_markdown(rows: list[dict[str, Any]], control_dt: float) -> str:
    """The experiment's table (one row a MuJoCo run, with the kinematic runs of the same law and task)."""
    head = ("| law | task | actuators | friction | max err [m] | kinematic, continuous [m] | kinematic, held [m] "
            "| max jump wheel / arm [rad/s] | max abs(θ̇) [rad/s] | max slip [m/s] | max lateral [m/s] "
            "| max tilt [deg] | max hop [m] | lag [s] | complete |")
    lines = [f"Control period {control_dt:g} s (zero-order hold); errors of time-scaled runs against their own "
             "progress along the path.", "", head, "|" + "---|" * 15]
    for r in rows:
        lines.append(
            f"| `{r['law']}` | {r['task']} | {r['actuators']} | {r['friction']:g} | {_g(r['max_error_m'])} "
            f"| {_g(r['kinematic_max_error_m'])} | {_g(r['kinematic_held_max_error_m'])} "
            f"| {_g(r['max_jump_wheel_rad_s'])} / {_g(r['max_jump_arm_rad_s'])} | {_g(r['max_abs_theta_dot_rad_s'])} "
            f"| {_g(r['max_slip_m_s'])} | {_g(r['max_lateral_m_s'])} | {_g(r['max_tilt_deg'])} | {_g(r['max_hop_m'])} "
            f"| {_g(r['lag_s'])} | {'yes' if r['complete'] else 'no: ' + str(r['error'])} |")
    return "\n".join(lines) + "\n"


__all__ = ["ACTUATORS", "FRICTIONS", "LAWS", "TASKS", "PhysicsExperiment", "default_laws", "report_markdown",
           "run_physics_experiment"]
