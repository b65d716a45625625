"""A package's public names imported on first use (PEP 562), so that importing the package, or a
light module of it, does not import everything the names live in."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def lazy_exports(namespace: dict[str, Any], package: str, homes: dict[str, tuple[str, ...]]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for the package whose globals are ``namespace``: each name of
    ``homes`` (``{relative module: names}``) is imported from its module on first access and kept
    in ``namespace``; any other name is an AttributeError."""
    home = {name: mod for mod, names in homes.items() for name in names}

    def __getattr__(name: str) -> Any:
        mod = home.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod, package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted({*namespace, *home})

    return __getattr__, __dir__
