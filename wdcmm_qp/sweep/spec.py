"""What defines a sweep: :class:`SweepSpec` (robot, formulation, task, grids, ...), its cells, and
:func:`make_spec`, which validates the inputs before any cell runs."""

from __future__ import annotations

import hashlib
import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..formulation import Formulation, load_formulation
from ..infra.files import json_text, to_jsonable
from ..robot import Robot, load_robot
from ..tasks import Task, make_task
from .grid import DEFAULT_ETA, DEFAULT_NU, parse_values


def _file_sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


@dataclass(frozen=True)
class Cell:
    """One grid point: indices into the nu and eta grids and the values."""

    i_nu: int
    i_eta: int
    nu: float
    eta: float

    @property
    def key(self) -> str:
        return f"nu{self.i_nu:03d}_eta{self.i_eta:03d}"


@dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep (and so its results); the manifest records :meth:`identity`."""

    robot: Robot
    formulation: Formulation
    task: Task
    nu: tuple[float, ...]
    eta: tuple[float, ...]
    dt: float = 0.01
    integrator: str = "rk4"
    solver: str | None = None
    notes: tuple[str, ...] = field(default=(), compare=False)

    @property
    def law_options(self) -> dict[str, Any] | None:
        return {"solver": self.solver} if self.solver else None

    @property
    def cells(self) -> list[Cell]:
        return [Cell(i, j, nu, eta) for i, nu in enumerate(self.nu) for j, eta in enumerate(self.eta)]

    def identity(self) -> dict[str, Any]:
        """JSON-ready description that must match for a resume (paths and versions are left out)."""
        r = self.robot
        f = self.formulation
        return to_jsonable({
            "robot": {"name": r.name, "urdf_sha256": _file_sha256(r.urdf_path), "base_frame": r.base_frame,
                      "ee_frame": r.ee_frame, "n_arm": r.n_arm,
                      "platform": {"wheel_radius_m": r.platform.wheel_radius,
                                   "half_axle_m": r.platform.half_axle, "offset_m": r.platform.offset}},
            "formulation": {"name": f.name, "law": f.law, "lambda_p": f.lambda_p,
                            "Lambda": f.Lambda if isinstance(f.Lambda, str) else list(f.Lambda),
                            "tables": f.tables},
            "task": self.task.to_dict(),
            "nu": list(self.nu), "eta": list(self.eta),
            "dt_s": self.dt, "integrator": self.integrator, "solver": self.solver,
        })

    def digest(self) -> str:
        return hashlib.sha256(json_text(self.identity(), indent=None, sort_keys=True).encode()).hexdigest()[:16]


def make_spec(
    task: str | Task = "circle",
    formulation: str | Path | Formulation = "wdcmm",
    nu: str | Sequence[float] = DEFAULT_NU,
    eta: str | Sequence[float] = DEFAULT_ETA,
    *,
    solver: str | None = None,
    dt: float = 0.01,
    task_params: dict[str, Any] | None = None,
    robot: str | Path | Robot = "wmsdm",
    integrator: str = "rk4",
    params: dict[str, Any] | None = None,
) -> SweepSpec:
    """Validate the inputs of a sweep and check the first cell can be built (no simulation is run).

    Raises:
        ConfigError: a bad grid, task, formulation, option, or ``solver`` given for a closed-form
            formulation / unknown to the QP layer.
    """
    from ..laws import make_law
    from ..simulator import INTEGRATORS

    nus = parse_values(nu, "nu")
    etas = parse_values(eta, "eta")
    rob = robot if isinstance(robot, Robot) else load_robot(robot)
    form = load_formulation(formulation)
    if params:
        bad = set(params) & {"nu", "eta"}
        if bad:
            raise ConfigError(f"{sorted(bad)} are swept; give them as the nu/eta grids, not as fixed "
                              "parameters", name="params", value=sorted(bad))
        over = dict(params)
        if isinstance(over.get("Lambda"), list):
            over["Lambda"] = tuple(over["Lambda"])
        unknown = set(over) - {"lambda_p", "Lambda"}
        if unknown:
            raise ConfigError(f"unknown formulation parameters {sorted(unknown)}", name="params",
                              value=sorted(unknown))
        form = form.with_params(**over)
    if isinstance(task, Task):
        if task_params:
            raise ConfigError("task_params apply to a task given by name, not to a Task object",
                              name="task_params", value=task_params)
        tk = task
    else:
        tp = dict(task_params or {})
        for key in ("theta0", "xy0"):
            if isinstance(tp.get(key), list):
                tp[key] = tuple(tp[key])
        tk = make_task(str(task), **tp)
    tk.initial_p(rob.n_arm)
    form.Lambda_diag(rob.n_q)
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) or dt <= 0:
        raise ConfigError(f"dt must be a finite positive time step [s], got {dt!r}", name="dt", value=dt)
    if integrator not in INTEGRATORS:
        raise ConfigError(f"unknown integrator {integrator!r}; known: {list(INTEGRATORS)}",
                          name="integrator", value=integrator)
    if solver is not None and (not isinstance(solver, str) or not solver.strip()):
        raise ConfigError(f"solver must be a solver name, got {solver!r}", name="solver", value=solver)
    notes: list[str] = []
    if form.law == "mvn":
        notes.append(f"formulation {form.name!r} has law 'mvn' (J^+ r'), which uses neither nu nor eta: "
                     "every cell is the same run")
    elif form.law == "gradient_projection":
        notes.append(f"formulation {form.name!r} has law 'gradient_projection' (eq. (2)), which does not "
                     "use eta: the eta columns repeat")
    for msg in notes:
        warnings.warn(msg, stacklevel=2)
    spec = SweepSpec(rob, form, tk, nus, etas, float(dt), integrator, solver, tuple(notes))
    # Pre-flight: build the law of every cell (cheap) so bad options fail before any work.
    for c in spec.cells:
        try:
            law = make_law(form.with_params(nu=c.nu, eta=c.eta), rob.n_q, robot=rob, **(spec.law_options or {}))
        except ConfigError:
            raise
        except ImportError as exc:
            raise ConfigError(f"formulation {form.name!r} (law {form.law!r}) cannot be built here: {exc}",
                              name="formulation", value=form.name) from exc
        if integrator != "rk4" and getattr(law, "stateful", False):
            raise ConfigError(f"formulation {form.name!r} depends on the previous step; use the rk4 integrator",
                              name="integrator", value=integrator)
        if form.law in ("mvn", "gradient_projection", "wdcmm"):
            break  # closed-form laws do not depend on nu/eta beyond validation
    return spec
