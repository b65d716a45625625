"""What defines a sweep: :class:`SweepSpec` (robot, formulation, task, grids, ...), its cells, and
:func:`make_spec`, which validates the inputs before any cell runs."""

from __future__ import annotations

import hashlib
import itertools
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..budget import MAX_CELLS, MAX_STEPS, check_cap, check_cell_count
from ..config import RunConfig, make_run_config
from ..errors import ConfigError
from ..formulation import Formulation
from ..infra.files import json_text, to_jsonable
from ..robot import Robot
from ..trajectories import Trajectory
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
    """Everything that defines a sweep (and so its results); the manifest records :meth:`identity`.

    Attributes:
        config: the run of every cell but for nu and eta (:class:`~wdcmm_qp.config.RunConfig`).
        nu, eta: the grids (sorted).
        notes: remarks on the sweep (a law that ignores nu or eta), repeated in the summary.
    """

    config: RunConfig
    nu: tuple[float, ...]
    eta: tuple[float, ...]
    notes: tuple[str, ...] = field(default=(), compare=False)

    @property
    def solver(self) -> str | None:
        """The QP solver of every cell (None: the formulation's, or a closed form)."""
        return self.config.solver.solver

    @property
    def cells(self) -> list[Cell]:
        return [Cell(i, j, nu, eta) for i, nu in enumerate(self.nu) for j, eta in enumerate(self.eta)]

    def cell_config(self, cell: Cell) -> RunConfig:
        """The run of one cell."""
        return self.config.with_params(nu=cell.nu, eta=cell.eta)

    def identity(self) -> dict[str, Any]:
        """JSON-ready description that must match for a resume (paths and versions are left out)."""
        cfg = self.config
        r, f = cfg.robot, cfg.formulation
        return to_jsonable({
            "robot": {"name": r.name, "urdf_sha256": _file_sha256(r.urdf_path), "base_frame": r.base_frame,
                      "ee_frame": r.ee_frame, "n_arm": r.n_arm,
                      "platform": {"wheel_radius_m": r.platform.wheel_radius,
                                   "half_axle_m": r.platform.half_axle, "offset_m": r.platform.offset}},
            "formulation": {"name": f.name, "law": f.law, "lambda_p": f.lambda_p,
                            "Lambda": f.Lambda if isinstance(f.Lambda, str) else list(f.Lambda),
                            "tables": f.tables},
            "task": cfg.task.to_dict(),
            "nu": list(self.nu), "eta": list(self.eta),
            "dt_s": cfg.dt, "integrator": cfg.integrator, "solver": self.solver,
        })

    def digest(self) -> str:
        return hashlib.sha256(json_text(self.identity(), indent=None, sort_keys=True).encode()).hexdigest()[:16]


def _probe_values(vals: tuple[float, ...]) -> list[float]:
    """The values a law is checked at before a sweep: the extremes and the smallest positive one."""
    return sorted({vals[0], vals[-1], *[v for v in vals if v > 0][:1]})


def make_spec(
    task: str | Trajectory = "circle",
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
    max_cells: int | None = MAX_CELLS,
    max_steps: int | None = MAX_STEPS,
) -> SweepSpec:
    """Validate the inputs of a sweep and build the law of its cells (no simulation is run).

    The run is one :func:`~wdcmm_qp.config.make_run_config`; ``params`` are its fixed formulation
    parameters (not nu, eta: they are swept), ``solver`` its QP solver.

    Args:
        max_cells: refuse more cells than this (``None``: no cap). max_steps: the same for the steps
            of each cell's run.

    Raises:
        ConfigError: a bad grid, task, formulation, option, or ``solver`` given for a closed-form
            formulation / unknown to the QP layer; too many cells or steps.
    """
    cap = check_cap(max_cells, "max_cells")
    nus = parse_values(nu, "nu", max_count=cap)
    etas = parse_values(eta, "eta", max_count=cap)
    check_cell_count(len(nus), len(etas), cap)
    swept = sorted(set(params or {}) & {"nu", "eta"})
    if swept:
        raise ConfigError(f"{swept} are swept; give them as the nu/eta grids, not as fixed parameters",
                          name="params", value=swept)
    cfg = make_run_config(robot, formulation, task, params=params, task_params=task_params, dt=dt,
                          integrator=integrator, law_options=None if solver is None else {"solver": solver},
                          max_steps=max_steps)
    form = cfg.formulation
    notes: list[str] = []
    if form.law == "mvn":
        notes.append(f"formulation {form.name!r} has law 'mvn' (J^+ r'), which uses neither nu nor eta: "
                     "every cell is the same run")
    elif form.law == "gradient_projection":
        notes.append(f"formulation {form.name!r} has law 'gradient_projection' (eq. (2)), which does not "
                     "use eta: the eta columns repeat")
    for msg in notes:
        warnings.warn(msg, stacklevel=2)
    spec = SweepSpec(cfg, nus, etas, tuple(notes))
    # pre-flight: the law at the grids' extremes (and smallest positive values), so bad options fail
    # before any work, in a time independent of the grid size
    for c_nu, c_eta in itertools.product(_probe_values(nus), _probe_values(etas)):
        cfg.with_params(nu=c_nu, eta=c_eta).make_law()
        if form.law in ("mvn", "gradient_projection", "wdcmm"):
            break  # closed-form laws do not depend on nu/eta beyond validation
    return spec
