"""Constructors, and trajectories by specification: a name, a CSV file, or ``module:function``."""

from __future__ import annotations

import dataclasses
import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..infra.suggest import check_keywords, did_you_mean, keywords_of
from .base import Trajectory
from .curves import HelixTrajectory, LissajousTrajectory
from .function import CallableTrajectory
from .paper import CircleTrajectory, VTrajectory
from .samples import SampledTrajectory, read_csv
from .waypoints import WaypointTrajectory

NAMED: dict[str, type[Trajectory]] = {"circle": CircleTrajectory, "v": VTrajectory, "waypoints": WaypointTrajectory,
                                      "helix": HelixTrajectory, "lissajous": LissajousTrajectory}
"""The trajectories known by name (their parameters are the classes' fields)."""


def _build(cls: Callable[..., Trajectory], what: str, *, accepted: Sequence[str] | None = None,
           **params: Any) -> Trajectory:
    """``cls(**params)``; a parameter ``cls`` does not take (``accepted``, default: its signature's) is
    refused with the closest valid one suggested and the valid ones listed."""
    keys = keywords_of(cls) if accepted is None else list(accepted)
    if keys is not None:
        check_keywords(f"trajectory {what}", params, keys, field="task")
    try:
        return cls(**params)
    except TypeError as exc:  # unknown or missing parameter
        raise ConfigError(f"bad parameters for trajectory {what}: {exc}", name="task", value=sorted(params)) from exc


def from_callable(function: Callable[[float], Any], *, duration: float, **params: Any) -> CallableTrajectory:
    """A trajectory whose world position (or (position, velocity)) at t is ``function(t)``.

    Args:
        function: ``t [s] -> r_d [m]`` (3 numbers) or ``t -> (r_d [m], v_d [m/s])``.
        duration: D [s].
        **params: ``theta0``, ``phi0``, ``xy0``, ``start``, ``start_tol``, ``velocity_jumps``, ``fd_step``.

    Raises:
        ConfigError: a bad parameter, or ``function`` fails or returns the wrong shape at a checked time.
    """
    return _build(CallableTrajectory, "from a callable", function=function, duration=duration,  # type: ignore[return-value]
                  **params)


def from_waypoints(points: Sequence[Sequence[float]], *, mode: str = "smooth", **params: Any) -> WaypointTrajectory:
    """A trajectory through world waypoints [m]: ``mode`` ``"smooth"``, ``"stop"`` or ``"corners"``.

    Args:
        points: at least 2 points, the first one the start.
        mode: see :mod:`wdcmm_qp.trajectories.waypoints`.
        **params: the timing (one of ``durations`` [s] per leg, ``speed`` [m/s], ``duration`` [s]),
            ``scaling``, ``theta0``, ``phi0``, ``xy0``, ``start``, ``start_tol``.
    """
    return _build(WaypointTrajectory, "from waypoints", points=points, mode=mode, **params)  # type: ignore[return-value]


def from_samples(t: Sequence[float], points: Sequence[Sequence[float]], **params: Any) -> SampledTrajectory:
    """A trajectory through samples (t_i [s], r_i [m]), interpolated by a cubic spline."""
    return _build(SampledTrajectory, "from samples", t=t, points=points, **params)  # type: ignore[return-value]


def from_csv(path: str | Path, **params: Any) -> SampledTrajectory:
    """A trajectory from a CSV file of ``t, x, y, z`` samples (see :mod:`wdcmm_qp.trajectories.samples`).

    Raises:
        ConfigError: unreadable file, a bad row, non-finite samples, t not starting at 0 or not increasing,
            fewer than 4 samples, or a bad parameter.
    """
    t, pts = read_csv(path)
    return _build(SampledTrajectory, f"from {str(path)!r}", t=t, points=pts, source=str(path), **params)  # type: ignore[return-value]


def imports_code(spec: Any) -> bool:
    """Whether the trajectory specification ``spec`` names code to import (``module:function`` or
    ``file.py:function``), rather than a shipped name or a CSV file of samples."""
    return isinstance(spec, str) and ":" in spec and spec not in NAMED and not spec.lower().endswith(".csv")


_FILE_PREFIX = "_wdcmm_file_"


def _file_module_name(path: Path) -> str:
    """The module name a ``file.py`` is imported under: its absolute path, hex-encoded, so that any
    process (a pool's spawned worker, a dask worker) that unpickles one of its functions imports
    the same file again by :class:`_FileFinder`."""
    return _FILE_PREFIX + os.fsencode(str(path.resolve())).hex()


class _FileFinder(importlib.abc.MetaPathFinder):
    """Imports the modules named by :func:`_file_module_name` from their files (and no others)."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        if not fullname.startswith(_FILE_PREFIX):
            return None
        try:
            file = os.fsdecode(bytes.fromhex(fullname[len(_FILE_PREFIX):]))
        except ValueError:
            return None
        return importlib.util.spec_from_file_location(fullname, file) if file.endswith(".py") else None


if not any(isinstance(f, _FileFinder) for f in sys.meta_path):
    sys.meta_path.append(_FileFinder())


def load_object(spec: str) -> Any:
    """The object named by ``module:attr`` (an importable module) or ``path/to/file.py:attr``.

    Raises:
        ConfigError: the module cannot be imported or has no such attribute.
    """
    mod_name, _, attr = spec.rpartition(":")
    if not mod_name or not attr:
        raise ConfigError(f"{spec!r} is not module:function", name="task", value=spec)
    try:
        if mod_name.endswith(".py"):
            path = Path(mod_name)
            if not path.is_file():
                raise ConfigError(f"no Python file {mod_name!r} (from {spec!r})", name="task", value=spec)
            key = _file_module_name(path)
            sys.modules.pop(key, None)  # the file as it is now
            module = importlib.import_module(key)
        else:
            module = importlib.import_module(mod_name)
    except ConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - any import failure of the user's module
        raise ConfigError(f"cannot import {mod_name!r} (from {spec!r}): {type(exc).__name__}: {exc}",
                          name="task", value=spec) from exc
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ConfigError(f"{mod_name!r} has no attribute {attr!r} (from {spec!r})", name="task", value=spec)
        obj = getattr(obj, part)
    return obj


def make_trajectory(spec: str | Trajectory = "circle", **params: Any) -> Trajectory:
    """A trajectory from a specification, ``params`` overriding or completing its parameters.

    ``spec`` is one of:

    * a name: ``"circle"``, ``"v"`` (the paper's paths), ``"waypoints"`` (``points=`` and a timing),
      ``"helix"``, ``"lissajous"`` (:mod:`.curves`);
    * a CSV file of ``t, x, y, z`` samples (a path ending in ``.csv``);
    * ``module:function`` or ``file.py:function``: ``function(t)`` gives the world position (or
      (position, velocity)) and ``duration`` is required; the name may instead refer to a
      :class:`Trajectory` (``params`` replace its fields) or a Trajectory subclass (built with ``params``);
    * a :class:`Trajectory` (``params`` replace its fields).

    The initial state is set the same way for every kind: ``theta0``, ``phi0``, ``xy0``.

    Raises:
        ConfigError: unknown name, unreadable file or module, unknown parameter, or a bad value.
    """
    if isinstance(spec, Trajectory):
        return _build(lambda **p: dataclasses.replace(spec, **p), type(spec).__name__,
                      accepted=[f.name for f in dataclasses.fields(spec) if f.init], **params)
    if not isinstance(spec, str) or not spec:
        raise ConfigError(f"a trajectory is a name, a CSV path or module:function, got {spec!r}",
                          name="task", value=spec)
    if spec in NAMED:
        return _build(NAMED[spec], repr(spec), **params)
    if spec.lower().endswith(".csv"):
        return from_csv(spec, **params)
    if ":" in spec:
        obj = load_object(spec)
        if isinstance(obj, Trajectory):
            return make_trajectory(obj, **params)
        if isinstance(obj, type) and issubclass(obj, Trajectory):
            return _build(obj, spec, **params)
        if callable(obj):
            if "duration" not in params:
                raise ConfigError(f"a trajectory from the function {spec!r} needs its duration [s] "
                                  "(CLI: --task-param duration=...)", name="duration", value=None)
            return from_callable(obj, **params)
        raise ConfigError(f"{spec!r} is neither a function nor a Trajectory: {obj!r}", name="task", value=spec)
    raise ConfigError(f"unknown trajectory {spec!r}{did_you_mean(spec, NAMED)}; give one of {sorted(NAMED)}, a .csv "
                      "file of t,x,y,z samples, or module:function", name="task", value=spec)
