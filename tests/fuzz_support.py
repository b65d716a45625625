"""The fuzz suite's machinery: the outcome classes, their tally, a per-input time limit, the two
profiles, and a small TOML writer for generated files.

Every fuzzed input ends in exactly one class:

* ``typed_error``: a :class:`~wdcmm_qp.errors.WdcmmError` (CLI: exit 2 or 3 with one error line);
* ``finite_result``: a result that is finite and inside its bounds;
* ``traceback``: any other exception (CLI: exit code 1 or a "Traceback" on stderr);
* ``silent_nan``: a result holding NaN or inf without an error;
* ``wrong_success``: a result outside its bounds, or a success for an input known to be bad;
* ``hang``: an input that ran past its time limit.

Only the first two pass. The tally is printed at the end of the session (and written to
``$WDCMM_FUZZ_REPORT`` as JSON when that is set); ``docs/reliability.md`` quotes the long run's.
"""

from __future__ import annotations

import json
import math
import os
import signal
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

CLASSES = ("typed_error", "finite_result", "traceback", "silent_nan", "wrong_success", "hang")
TALLY: dict[str, Counter] = {}


class Hang(Exception):
    """An input ran past its time limit."""


class Outcome(AssertionError):
    """A failing outcome class (raised after it is tallied)."""


def tally(target: str, outcome: str) -> None:
    assert outcome in CLASSES
    TALLY.setdefault(target, Counter())[outcome] += 1


def fail(target: str, outcome: str, message: str) -> None:
    tally(target, outcome)
    raise Outcome(f"{target}: {outcome}: {message}")


@contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`Hang` in the main thread if the block runs longer than ``seconds``."""
    def on_alarm(signum: int, frame: Any) -> None:
        raise Hang(f"no outcome within {seconds} s")

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def run_one(target: str, call: Callable[[], Any], check: Callable[[Any], None], *, bad: str | None = None,
            seconds: float = 30.0) -> str:
    """Run one input and tally its outcome class; fail the test for any class but the first two.

    Args:
        call: the code under test. check: raises :class:`Outcome` (through :func:`fail`) for a
            result that is not finite or not inside its bounds.
        bad: why the input is known to be bad (then only a typed error passes), or None.
    """
    from wdcmm_qp.errors import WdcmmError

    try:
        with time_limit(seconds):
            result = call()
    except WdcmmError as exc:
        msg = str(exc)
        if not msg or "\n" in msg:
            fail(target, "traceback", f"typed error without a one-line message: {msg!r}")
        tally(target, "typed_error")
        return "typed_error"
    except Hang as exc:
        fail(target, "hang", str(exc))
    except Outcome:
        raise
    except Exception:  # noqa: BLE001 - the class being counted
        tally(target, "traceback")
        raise
    if bad is not None:
        fail(target, "wrong_success", f"accepted although {bad}")
    check(result)
    tally(target, "finite_result")
    return "finite_result"


def require_finite(target: str, what: str, x: Any) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(a)):
        fail(target, "silent_nan", f"{what} is not finite: {a!r}")
    return a


# ---------------------------------------------------------------------------------------------
# profiles: a fast one in the default suite, a long one under -m fuzz

def profiles(fast: int, long: int) -> Callable[[Callable[[Any], None]], tuple[Any, Any]]:
    """Decorate a property of one hypothesis ``data`` object; returns (fast test, long test marked
    ``fuzz``): ``fast`` inputs, derandomized (the same every run), or ``long`` random ones."""
    from hypothesis import strategies as st

    common: dict[str, Any] = dict(deadline=None, database=None, suppress_health_check=list(HealthCheck))

    def wrap(prop: Callable[[Any], None]) -> tuple[Any, Any]:
        def make(n: int, derandomize: bool) -> Any:
            def test(data: Any) -> None:
                prop(data)

            test.__doc__ = prop.__doc__
            return settings(max_examples=n, derandomize=derandomize, **common)(given(data=st.data())(test))

        return make(fast, True), pytest.mark.fuzz(make(long, False))

    return wrap


def report() -> dict[str, Any]:
    """The tally as a document: per target and in total."""
    total: Counter = Counter()
    for c in TALLY.values():
        total.update(c)
    return {"inputs": sum(total.values()), "total": {k: total.get(k, 0) for k in CLASSES},
            "targets": {t: {k: c.get(k, 0) for k in CLASSES} for t, c in sorted(TALLY.items())}}


def write_report() -> None:
    path = os.environ.get("WDCMM_FUZZ_REPORT")
    if path and TALLY:
        with open(path, "w") as fh:
            json.dump(report(), fh, indent=1)


# ---------------------------------------------------------------------------------------------
# a TOML writer for generated documents (the standard library only reads TOML)

def _key(k: str) -> str:
    return k if k and all(c.isalnum() or c in "-_" for c in k) else json.dumps(k)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(type(v))


def toml_text(doc: dict[str, Any]) -> str:
    """``doc`` as TOML: plain values first, then one ``[table]`` per dict value."""
    lines = [f"{_key(k)} = {toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{_key(k)}]")
            lines += [f"{_key(kk)} = {toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"
