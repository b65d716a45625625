"""What defines a suite run: :class:`SuiteSpec` (every trajectory x formulation x robot, validated) and
:func:`make_suite_spec`, which checks every input before anything is written."""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..budget import MAX_STEPS
from ..config import RunConfig, make_run_config
from ..errors import ConfigError
from ..formulation import load_formulation
from ..infra.files import json_text, plain_name, to_jsonable
from ..infra.suggest import did_you_mean
from ..robot import Robot, load_robot
from ..trajectories import imports_code
from .definition import Home, Success, SuiteFile, TrajectoryEntry, load_suite, load_trajectory_file
from .reaching import build_trajectory

DEFAULT_FORMULATIONS = ("scheme1", "wdcmm", "scheme1_qp", "wdcmm_qp", "scheme1_qp_limits", "wdcmm_qp_limits")
"""The paper's two schemes in closed form (eq. (4)), as QPs, and as QPs with velocity limits."""
DEFAULT_ROBOTS = ("wmsdm", "iiwa7_like")


@dataclass(frozen=True)
class SuiteCell:
    """One run of the suite: a trajectory id, a formulation name and a robot name."""

    trajectory: str
    formulation: str
    robot: str

    @property
    def key(self) -> str:
        return f"{self.trajectory}__{self.formulation}__{self.robot}"


def _sha256(path: Path) -> str | None:
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


@dataclass(frozen=True)
class SuiteSpec:
    """Everything that defines a suite run (and so its results); the manifest records :meth:`identity`.

    Attributes:
        suite: the suite file. entries: the trajectories run (user files' entries included).
        formulations, robots: the names run, in order. configs: the run of each cell, by key.
        success: the criterion. quick: the ``--quick`` subset. compiled: simulate's ``compiled``.
    """

    suite: SuiteFile
    entries: tuple[TrajectoryEntry, ...]
    formulations: tuple[str, ...]
    robots: tuple[str, ...]
    configs: dict[str, RunConfig]
    quick: bool = False
    compiled: bool = True

    @property
    def success(self) -> Success:
        return self.suite.success

    @property
    def cells(self) -> list[SuiteCell]:
        return [SuiteCell(e.id, f, r) for e in self.entries for f in self.formulations for r in self.robots]

    def identity(self) -> dict[str, Any]:
        """JSON-ready description that must match for a resume."""
        cells = {}
        for c in self.cells:
            cfg = self.configs[c.key]
            r = cfg.robot
            cells[c.key] = {**cfg.to_dict(), "urdf_sha256": _sha256(r.urdf_path), "base_frame": r.base_frame,
                            "ee_frame": r.ee_frame, "platform": [r.platform.wheel_radius, r.platform.half_axle,
                                                                 r.platform.offset]}
        return to_jsonable({"suite": self.suite.name, "version": self.suite.version, "quick": self.quick,
                            "compiled": self.compiled, "success": self.success.model_dump(), "cells": cells})

    def digest(self) -> str:
        return hashlib.sha256(json_text(self.identity(), indent=None, sort_keys=True).encode()).hexdigest()[:16]


def _names(values: Sequence[str] | None, default: Sequence[str], what: str) -> list[str]:
    """The names given, or the defaults; when every name starts with ``+``, the defaults and them."""
    vals = list(default if values is None else values)
    if not vals or any(not isinstance(v, str) or not v.strip().lstrip("+").strip() for v in vals):
        raise ConfigError(f"{what}: give at least one name or file, got {values!r}", name=what, value=values)
    vals = [v.strip() for v in vals]
    if all(v.startswith("+") for v in vals):
        return [*default, *(v[1:].strip() for v in vals)]
    return vals


def _unique(labels: list[str], given: list[str], what: str) -> None:
    """Each label a plain file name (it names the cells' files), and given once."""
    for i, lab in enumerate(labels):
        try:
            plain_name(lab, f"{what} name")
        except ConfigError as exc:
            raise ConfigError(f"{what} {given[i]!r}: its name names the suite's files: {exc}", name=what,
                              value=lab) from None
        if labels.index(lab) != i:
            raise ConfigError(f"{what} {given[i]!r} has the name {lab!r} of another one given; rename it",
                              name=what, value=given[i])


def make_suite_spec(
    formulations: Sequence[str] | None = None,
    robots: Sequence[str] | None = None,
    *,
    trajectory_files: Sequence[str | Path] = (),
    trajectories: Sequence[str] | None = None,
    suite: str | Path | None = None,
    quick: bool = False,
    compiled: bool = True,
    max_steps: int | None = MAX_STEPS,
    allow_code: bool = False,
) -> SuiteSpec:
    """Validate a suite run and build every cell's run configuration (no simulation is run).

    Args:
        formulations: shipped names or TOML paths (default :data:`DEFAULT_FORMULATIONS`; with
            ``quick``, the suite's ``[quick]`` ones); names all written ``+name`` are run after
            the defaults (``["+my_scheme.toml"]``: the defaults and yours).
        robots: shipped names or TOML paths (default :data:`DEFAULT_ROBOTS`, or ``[quick]``'s),
            ``+`` as for formulations.
        trajectory_files: users' trajectory files, their trajectories run after the suite's.
        trajectories: run only these ids (of the suite and the files).
        suite: a suite file (default: the shipped standard suite).
        quick: the suite's ``[quick]`` subset (its trajectories, unless ``trajectories`` are given,
            and the users'), each run lasting the subset's duration.
        allow_code: let a trajectory of a file have a ``kind`` that imports code (``module:function``
            or ``file.py:function``); without it such a trajectory is refused and nothing is imported
            (a file is data: running code named in it is the user's explicit choice; CLI ``--allow-code``).

    Raises:
        ConfigError: a bad file, name or value, a duplicate id or name, an unknown id, a robot
            without initial joints, a trajectory not starting at the robot's end effector, a law
            that cannot be built here, too many steps.
    """
    from ..kinematics import Kinematics

    sf = load_suite(suite)
    entries = list(sf.trajectory)
    home = dict(sf.home)
    user_ids: list[str] = []
    for path in trajectory_files:
        tf = load_trajectory_file(path)
        for t in tf.trajectory:
            if t.id in {e.id for e in entries}:
                raise ConfigError(f"trajectory file {str(path)!r}: id {t.id!r} is already in the suite; rename it",
                                  name="id", value=t.id)
            entries.append(t)
            user_ids.append(t.id)
        home.update(tf.home)
    q = sf.quick
    if trajectories is not None:
        known = [e.id for e in entries]
        bad = [t for t in trajectories if t not in known]
        if bad or not trajectories:
            raise ConfigError(f"unknown trajectory id {bad[0]!r}{did_you_mean(bad[0], known)}; known: {known}"
                              if bad else
                              "give at least one trajectory id", name="trajectories",
                              value=bad[0] if bad else list(trajectories))
        entries = [e for e in entries if e.id in trajectories]
    elif quick:
        known = [e.id for e in entries]
        bad = [t for t in q.trajectories if t not in known]
        if bad:
            raise ConfigError(f"suite file's [quick] trajectories name the unknown id {bad[0]!r}; known: {known}",
                              name="quick.trajectories", value=bad[0])
        entries = [e for e in entries if e.id in (*q.trajectories, *user_ids)]
    code = [e for e in entries if imports_code(e.kind)]
    if code and not allow_code:
        e = code[0]
        raise ConfigError(f"trajectory {e.id!r} has kind {e.kind!r}, which imports and runs Python code; a suite or "
                          "trajectory file is data: pass --allow-code (allow_code=True) if you trust it",
                          name="kind", value=e.kind)
    form_given = _names(formulations, q.formulations if quick else DEFAULT_FORMULATIONS, "formulations")
    robot_given = _names(robots, q.robots if quick else DEFAULT_ROBOTS, "robots")
    forms = [load_formulation(f) for f in form_given]
    robs: list[Robot] = [load_robot(r) for r in robot_given]
    _unique([f.name for f in forms], form_given, "formulation")
    _unique([r.name for r in robs], robot_given, "robot")
    configs: dict[str, RunConfig] = {}
    for rob in robs:
        kin = Kinematics(rob)
        homes = home if rob.name in home or rob.home is None else {**home, rob.name: Home(theta0=rob.home)}
        for e in entries:
            traj = build_trajectory(e, rob.name, rob.n_arm, homes, duration=q.duration if quick else None)
            try:
                traj.reference(kin.evaluate(traj.initial_p(rob.n_arm)).position)
            except ConfigError as exc:
                raise ConfigError(f"trajectory {e.id!r} for robot {rob.name!r}: {exc}", name=exc.name,
                                  value=exc.value) from None
            for f in forms:
                configs[SuiteCell(e.id, f.name, rob.name).key] = make_run_config(
                    rob, f, traj, dt=sf.dt, max_steps=max_steps)
        for f in forms:  # the law can be built here (solver installed, options valid)
            configs[SuiteCell(entries[0].id, f.name, rob.name).key].make_law()
    spec = SuiteSpec(sf, tuple(entries), tuple(f.name for f in forms), tuple(r.name for r in robs), configs,
                     quick=quick, compiled=compiled)
    keys = [c.key for c in spec.cells]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ConfigError(f"two runs of the suite would share the file cells/{dup}.json (names joined by '__'); "
                          "rename a formulation or robot", name="formulations", value=dup)
    return spec
