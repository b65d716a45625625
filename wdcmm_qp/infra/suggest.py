"""Suggestions ("did you mean"): the one rule for suggesting a known name in place of a misspelt one.

Every lookup of a name (a formulation, trajectory, robot, solver, parameter, table key, command-line
option, a constructor's keyword) that fails says the closest known name, found by
:func:`difflib.get_close_matches`::

    did_you_mean("wdcm", ["wdcmm", "mvn"])          # "; did you mean 'wdcmm'?"
    raise unknown_name("formulation", "wdcm", ["wdcmm", "mvn"])   # a ConfigError, one line
"""

from __future__ import annotations

import difflib
import functools
import inspect
from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from ..errors import ConfigError

T = TypeVar("T")

CUTOFF = 0.5
"""Similarity below which no name is suggested (difflib's ratio, 0..1; 0.5 lets ``mu`` suggest ``nu``)."""

LONG = 12
"""A list of more names than this is counted, not written out, when a suggestion is made."""


def closest(name: object, known: Iterable[object]) -> str | None:
    """The known name closest to ``name``, or None if none is close: a case-only difference first, then
    the closest by :func:`difflib.get_close_matches`, then the closest ignoring case."""
    names = [str(k) for k in known]
    text = str(name)
    folded = [k for k in names if k.lower() == text.lower() and k != text]
    if folded:
        return folded[0]
    match = difflib.get_close_matches(text, names, n=1, cutoff=CUTOFF)
    if match:
        return match[0]
    by_lower = {k.lower(): k for k in reversed(names)}
    match = difflib.get_close_matches(text.lower(), list(by_lower), n=1, cutoff=CUTOFF)
    return by_lower[match[0]] if match else None


def did_you_mean(name: object, known: Iterable[object], *, quote: Callable[[str], str] = repr) -> str:
    """``"; did you mean 'x'?"`` for the closest known name, or ``""`` (see :func:`closest`)."""
    match = closest(name, known)
    return f"; did you mean {quote(match)}?" if match is not None else ""


def unknown_name(kind: str, name: object, known: Iterable[object], *, listed: str = "known",
                 tail: str = "", field: str | None = None, where: str | None = None) -> ConfigError:
    """The :class:`ConfigError` of an unknown ``kind`` called ``name``: the suggestion first, then the
    known names (``listed``: how they are introduced, e.g. ``"shipped"``), then ``tail``.

    With a suggestion, more than :data:`LONG` names and ``where`` (how to list them), the names are
    counted instead of listed. ``field`` is the error's ``name`` attribute (default: ``kind``)."""
    names = sorted({str(k) for k in known})
    hint = did_you_mean(name, names)
    shown = f"{len(names)} names ({where})" if hint and where and len(names) > LONG else str(names)
    return ConfigError(f"unknown {kind} {str(name)!r}{hint}; {listed}: {shown}{tail}", name=field or kind,
                       value=name)


def check_keywords(what: str, given: Iterable[str], accepted: Iterable[str], *, field: str | None = None) -> None:
    """Refuse keywords of ``what`` (e.g. ``"Parameters()"``) that are not ``accepted``, naming the first and
    suggesting the closest; the valid keys are listed.

    Raises:
        ConfigError: an unknown keyword.
    """
    valid = list(accepted)
    for key in given:
        if key not in valid:
            raise ConfigError(f"{what} has no parameter {key!r}{did_you_mean(key, valid)}; valid: {sorted(valid)}",
                              name=field or key, value=key)


def keywords_of(target: Callable[..., Any]) -> list[str] | None:
    """The keyword names ``target`` accepts, or None when it takes ``**kwargs`` (anything goes)."""
    try:
        params = inspect.signature(target).parameters.values()
    except (TypeError, ValueError):
        return None
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return None
    return [p.name for p in params if p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD,
                                                  inspect.Parameter.KEYWORD_ONLY)]


def checked_keywords(cls: type[T]) -> type[T]:
    """Class decorator: an unknown keyword of the constructor is a :class:`ConfigError` that names it
    and suggests the closest valid one (not Python's bare ``TypeError``)."""
    init = cls.__init__  # type: ignore[misc]
    keys = keywords_of(init)
    if keys is None:  # takes **kwargs: anything goes
        return cls
    accepted = [k for k in keys if k != "self"]

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        check_keywords(f"{cls.__name__}()", kwargs, accepted)
        init(self, *args, **kwargs)

    cls.__init__ = __init__  # type: ignore[method-assign]
    return cls


__all__ = ["CUTOFF", "LONG", "check_keywords", "checked_keywords", "closest", "did_you_mean", "keywords_of",
           "unknown_name"]
