"""Solver backends, registered by name; optional ones only when their package imports.

``make_backend(name, n, settings=..., warm_start=...)`` gives a :class:`~.base.Backend`. Names:

* direct, workspace-keeping backends (when importable): ``daqp``, ``proxqp``, ``osqp``;
* every solver qpsolvers reports installed as ``qpsolvers:<name>``, and under its bare name when
  no direct backend has that name (``quadprog``, ``clarabel``, ``piqp``, ``highs``, ...).

:func:`capabilities` tells what a solver supports (general constraint rows, a singular H) without
creating it, and :func:`require` raises a ConfigError when a formulation needs more than the
named solver supports, before any run starts.

Imports :mod:`wdcmm_qp.errors`, :mod:`wdcmm_qp.qp.problem` and the solver packages only.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from ...errors import ConfigError
from ...infra.suggest import unknown_name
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


def _resolve(name: str) -> tuple[str, Callable[..., Backend] | None, str | None]:
    """(canonical name, direct backend class or None, qpsolvers solver name or None)."""
    if not isinstance(name, str) or not name:
        raise ConfigError(f"a solver name is required; installed: {available_solvers()}", name="solver",
                          value=name)
    direct = _direct_factories()
    if name in direct:
        return name, direct[name], None
    bare = name.removeprefix("qpsolvers:")
    if bare in _qpsolvers_names() and (name.startswith("qpsolvers:") or name not in direct):
        return f"qpsolvers:{bare}", None, bare
    raise unknown_name("or uninstalled solver", name, available_solvers(), listed="installed", field="solver")


def capabilities(name: str) -> dict[str, bool]:
    """What the named solver supports: ``{"constraints": ..., "semidefinite": ...}`` (general
    rows ``lc <= C x <= uc``; a positive semidefinite, singular H).

    Raises:
        ConfigError: unknown or uninstalled solver.
    """
    _, cls, bare = _resolve(name)
    if cls is not None:
        return {"constraints": bool(getattr(cls, "supports_constraints", False)),
                "semidefinite": bool(getattr(cls, "supports_semidefinite", False))}
    from .qpsolvers_backend import SEMIDEFINITE, QpsolversBackend

    return {"constraints": QpsolversBackend.supports_constraints, "semidefinite": bare in SEMIDEFINITE}


def require(name: str, *, constraints: bool = False, semidefinite: bool = False) -> None:
    """Check that the named solver supports what a formulation needs.

    Args:
        constraints: the problems have general rows ``lc <= C x <= uc``.
        semidefinite: H may be singular (positive semidefinite).

    Raises:
        ConfigError: unknown solver, or one that lacks a needed feature; the message names the
            solver and lists the installed solvers that have every needed feature.
    """
    have = capabilities(name)
    need = {"constraints": constraints, "semidefinite": semidefinite}
    missing = [k for k, v in need.items() if v and not have[k]]
    if not missing:
        return
    wanted = [k for k, v in need.items() if v]
    able = [s for s in available_solvers() if all(capabilities(s)[k] for k in wanted)]
    what = {"constraints": "general constraint rows (C)", "semidefinite": "a positive semidefinite (singular) H"}
    raise ConfigError(f"solver {name!r} does not support {' and '.join(what[k] for k in missing)}; "
                      f"installed solvers that do: {able}", name="solver", value=name)


def make_backend(name: str, n: int, *, settings: dict[str, Any] | None = None,
                 warm_start: bool = False) -> Backend:
    """Create the named backend for problems of size n.

    Raises:
        ConfigError: unknown or uninstalled solver (the message lists the installed ones), or
            settings the backend does not accept.
    """
    _, cls, bare = _resolve(name)
    if cls is not None:
        return cls(n, settings=settings, warm_start=warm_start)
    from .qpsolvers_backend import QpsolversBackend

    return QpsolversBackend(n, solver=str(bare), settings=settings, warm_start=warm_start)


__all__ = ["Backend", "QPSolution", "available_solvers", "capabilities", "is_exact", "make_backend", "require",
           "sanitize_bounds"]
