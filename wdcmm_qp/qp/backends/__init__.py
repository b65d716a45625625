"""Solver backends, registered by name; optional ones only when their package imports.

``make_backend(name, n, settings=..., warm_start=...)`` gives a :class:`~.base.Backend`. Names:

* direct, workspace-keeping backends (when importable): ``daqp``, ``proxqp``, ``osqp``;
* every solver qpsolvers reports installed as ``qpsolvers:<name>``, and under its bare name when
  no direct backend has that name (``quadprog``, ``clarabel``, ``piqp``, ``highs``, ...).

Imports :mod:`wdcmm_qp.errors`, :mod:`wdcmm_qp.qp.problem` and the solver packages only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from ...errors import ConfigError
from .base import Backend, QPSolution, sanitize_bounds

_DIRECT = {  # name -> (module, class); each registered only if its module imports
    "daqp": (".daqp_backend", "DaqpBackend"),
    "proxqp": (".proxqp_backend", "ProxqpBackend"),
    "osqp": (".osqp_backend", "OsqpBackend"),
}


def _direct_factories() -> dict[str, Callable[..., Backend]]:
    out: dict[str, Callable[..., Backend]] = {}
    for name, (mod, cls) in _DIRECT.items():
        try:
            m = importlib.import_module(mod, __package__)
        except ImportError:
            continue
        out[name] = getattr(m, cls)
    return out


def _qpsolvers_names() -> list[str]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover
        return []
    return sorted(qpsolvers.available_solvers)


def available_solvers() -> list[str]:
    """Every solver name :func:`make_backend` accepts on this machine."""
    direct = _direct_factories()
    qs = _qpsolvers_names()
    names = set(direct) | {f"qpsolvers:{s}" for s in qs} | {s for s in qs if s not in direct}
    return sorted(names)


def is_exact(name: str) -> bool:
    """Whether the named solver is exact to rounding (active-set / direct)."""
    direct = _direct_factories()
    if name in direct:
        return bool(getattr(direct[name], "exact", False))
    from .qpsolvers_backend import EXACT

    return name.removeprefix("qpsolvers:") in EXACT


def make_backend(name: str, n: int, *, settings: dict[str, Any] | None = None,
                 warm_start: bool = False) -> Backend:
    """Create the named backend for problems of size n.

    Raises:
        ConfigError: unknown or uninstalled solver (the message lists the installed ones), or
            settings the backend does not accept.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a solver name is required; installed: {available_solvers()}", name="solver",
                          value=name)
    direct = _direct_factories()
    if name in direct:
        return direct[name](n, settings=settings, warm_start=warm_start)
    qs = _qpsolvers_names()
    bare = name.removeprefix("qpsolvers:")
    if bare in qs and (name.startswith("qpsolvers:") or name not in direct):
        from .qpsolvers_backend import QpsolversBackend

        return QpsolversBackend(n, solver=bare, settings=settings, warm_start=warm_start)
    raise ConfigError(f"unknown or uninstalled solver {name!r}; installed: {available_solvers()}",
                      name="solver", value=name)


__all__ = ["Backend", "QPSolution", "available_solvers", "is_exact", "make_backend", "sanitize_bounds"]
