"""What a claim is: the criteria constants, the :class:`Claim` record and the :class:`ClaimSpec` registry.

A claim module declares its claims with :meth:`ClaimSet.claim`, a decorator on the function that
evaluates the claim. That function gets the measurements by run name
(:func:`~wdcmm_qp.paper.claims.measure.measure`) and returns ``(holds, measured text, measured
numbers)``. The thresholds below are fixed in advance and never tuned to the results.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

from ...infra.files import to_jsonable

LINE_ANGLE_DEG = 10.0  # links "in a straight line": within this angle of link 2's line [deg]
MOST_OF_TIME = 0.5  # "most of the time": more than this fraction of the task duration
NEAR_SINGULAR = 1e-3  # "(nearly) singular / zero": w_arm below this fraction of w_arm(0)
SALTUS_SPIKE = 10.0  # a saltus: peak joint acceleration >= this many times its median
AROUND_S = 1.0  # "at around t = T": within this many seconds of T
MUCH = 0.5  # "much smaller / much smoother": at most this fraction of the other scheme's value
DRAWDOWN = 0.01  # "increasing throughout": no drop below the running max larger than this x the rise
NONZERO_RATIO = 100.0  # "w still nonzero where w_arm is (nearly) zero": w >= this x w_arm there

# The runs the claims are about (names as written by wdcmm_qp.paper.reproduce).
CIRCLE_S1, CIRCLE_S2, V_S2, V_S1 = "circle_scheme1", "circle_scheme2", "v_scheme2", "v_scheme1"

Measurements = dict[str, dict[str, Any]]
"""Measurements by run name: the run's metrics plus :func:`~.measure.measure`'s own."""
Evaluation = tuple[bool, str, dict[str, Any]]
"""(holds, measured value as text, the numbers behind it)."""


def criteria_constants() -> dict[str, float]:
    """The thresholds the criteria use (fixed in advance, never tuned to the results)."""
    return {"LINE_ANGLE_DEG": LINE_ANGLE_DEG, "MOST_OF_TIME": MOST_OF_TIME, "NEAR_SINGULAR": NEAR_SINGULAR,
            "SALTUS_SPIKE": SALTUS_SPIKE, "AROUND_S": AROUND_S, "MUCH": MUCH, "DRAWDOWN": DRAWDOWN,
            "NONZERO_RATIO": NONZERO_RATIO}


@dataclass
class Claim:
    """One claim of the paper's section IV beside what was measured.

    Attributes:
        id: short stable identifier (``circle.s1.saltus_time``).
        section: where the paper says it (section, figure).
        text: the paper's words.
        criterion: how it is measured and when it holds.
        paper_value: the paper's value or wording.
        measured_value: what the runs give, as readable text.
        holds: whether the criterion is met.
        reason: why it may not hold here (empty when it holds).
        runs: the runs it is measured on.
        measured: the numbers behind ``measured_value`` (JSON-ready).
    """

    id: str
    section: str
    text: str
    criterion: str
    paper_value: str
    measured_value: str
    holds: bool
    reason: str = ""
    runs: list[str] = field(default_factory=list)
    measured: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return to_jsonable(asdict(self))


@dataclass(frozen=True)
class ClaimSpec:
    """A claim before it is measured: the paper's side, the criterion and how to evaluate it.

    Attributes:
        id, section, text, criterion: as in :class:`Claim`.
        paper: the paper's value or wording.
        runs: the runs it needs.
        evaluate: measurements by run name -> :data:`Evaluation`.
        reason: why it may not hold here; reported when it does not.
    """

    id: str
    section: str
    runs: tuple[str, ...]
    text: str
    criterion: str
    paper: str
    evaluate: Callable[[Measurements], Evaluation]
    reason: str

    def measured(self, M: Measurements) -> Claim:
        """The claim evaluated on complete runs."""
        holds, text, numbers = self.evaluate(M)
        return self.unmeasured(measured_value=text, holds=bool(holds), reason="" if holds else self.reason,
                               measured=numbers)

    def unmeasured(self, **kw: Any) -> Claim:
        """A :class:`Claim` with this spec's fields and the given measured ones."""
        return Claim(id=self.id, section=self.section, text=self.text, criterion=self.criterion,
                     paper_value=self.paper, runs=list(self.runs), **kw)


class ClaimSet:
    """An ordered collection of :class:`ClaimSpec`, filled by the :meth:`claim` decorator."""

    def __init__(self) -> None:
        self.specs: list[ClaimSpec] = []

    def claim(self, id: str, *, section: str, runs: tuple[str, ...], text: str, criterion: str, paper: str,
              reason: str) -> Callable[[Callable[[Measurements], Evaluation]], Callable[[Measurements], Evaluation]]:
        """Register the decorated evaluation function as claim ``id``."""

        def add(fn: Callable[[Measurements], Evaluation]) -> Callable[[Measurements], Evaluation]:
            self.add(ClaimSpec(id, section, runs, text, criterion, paper, fn, reason))
            return fn

        return add

    def add(self, spec: ClaimSpec) -> None:
        if any(s.id == spec.id for s in self.specs):
            raise ValueError(f"claim {spec.id!r} declared twice")
        self.specs.append(spec)

    def __iter__(self) -> Iterator[ClaimSpec]:
        return iter(self.specs)

    def __len__(self) -> int:
        return len(self.specs)


def pct(x: float) -> str:
    """A fraction of the task duration as text (``0.83`` -> ``83% of the time``)."""
    return f"{100 * x:.0f}% of the time"
