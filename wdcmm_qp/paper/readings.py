"""Readings of what the paper does not print: named, complete sets of the unprinted choices.

The paper prints the circle's radius, tilt, duration and initial state, and the V's leg length,
plane, duration and initial state, but not where the circle lies relative to the robot, which
way it is traversed, how the V is timed at its corner, nor the integrator. A :class:`Reading`
fixes all of them; the reproduction evaluates every claim under every reading
(docs/readings.md).

* ``baseline``: the circle starts at r0 with its centre at r0 - [R, 0, 0] (world -x), counter-
  clockwise seen from above; the V stops at its corner (rest to rest on each leg); RK4.
* ``baseline-cw``: as ``baseline``, the circle traversed clockwise.
* ``behind-ccw``: the circle's centre straight behind the platform (the direction phi0 + pi from
  r0), counter-clockwise; the V passed at speed (one sin^2 law over the whole 7 m); RK4 landing
  on the corner.
* ``behind-cw`` (the default): as ``behind-ccw``, the circle traversed clockwise seen from above.
* ``behind-cw-rk45``: as ``behind-cw``, integrated by scipy's adaptive RK45 (rtol 1e-6,
  atol 1e-9), whose errors are of the size the paper reports.

In every reading the circle's plane is tilted about the line through r0 and the centre, the
timing law is sin^2(pi t / (2 T)), and the schemes' parameters are the paper's (Table I).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError
from ..infra.suggest import did_you_mean
from ..trajectories import CircleTrajectory, Trajectory, VTrajectory


@dataclass(frozen=True)
class Reading:
    """One complete set of the choices the paper leaves open.

    Attributes:
        name: the reading's name (``--reading NAME``).
        summary: one line saying what it chooses.
        circle: :class:`CircleTrajectory` parameters beyond the printed ones.
        v: :class:`VTrajectory` parameters beyond the printed ones.
        integrator: ``rk4`` or a scipy ``solve_ivp`` method.
        rtol, atol: tolerances of an adaptive integrator.
        choices: each unprinted choice (by name) and its value in words, for the report.
    """

    name: str
    summary: str
    circle: dict[str, Any] = field(default_factory=dict)
    v: dict[str, Any] = field(default_factory=dict)
    integrator: str = "rk4"
    rtol: float = 1e-10
    atol: float = 1e-12
    choices: dict[str, str] = field(default_factory=dict)

    def trajectory(self, task: str) -> Trajectory:
        """The reading's ``"circle"`` or ``"v"``."""
        if task == "circle":
            return CircleTrajectory(**self.circle)
        if task == "v":
            return VTrajectory(**self.v)
        raise ConfigError(f"a reading defines the tasks 'circle' and 'v', not {task!r}", name="task", value=task)

    def simulate_options(self, integrator: str | None = None) -> dict[str, Any]:
        """``integrator`` (the reading's unless given) and, for an adaptive one, ``rtol``/``atol``."""
        integ = integrator or self.integrator
        return {"integrator": integ, **({} if integ == "rk4" else {"rtol": self.rtol, "atol": self.atol})}

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "summary": self.summary, "circle": self.trajectory("circle").to_dict(),
                "v": self.trajectory("v").to_dict(), "integrator": self.integrator,
                **({} if self.integrator == "rk4" else {"rtol": self.rtol, "atol": self.atol}),
                "choices": dict(self.choices)}


CIRCLE_CHOICES = ("circle centre", "circle sense")
"""The unprinted choices the circle's runs depend on (the tilt axis and the law are the same in every reading)."""
V_CHOICES = ("V corner",)
"""The unprinted choice the V's runs depend on."""
INTEGRATOR_CHOICE = "integrator"

_BEHIND = {"centre_angle": math.pi, "centre_frame": "platform", "sense": "cw", "tilt_axis": "radial"}

READINGS: dict[str, Reading] = {r.name: r for r in (
    Reading("baseline", "circle centre at r0 - [R, 0, 0], counter-clockwise; V stops at its corner; RK4",
            circle={}, v={"timing": "stop"},
            choices={"circle centre": "r0 - [R, 0, 0] (world -x)", "circle sense": "counter-clockwise",
                     "V corner": "stops there (rest to rest per leg)", "integrator": "RK4, dt = 0.01 s"}),
    Reading("baseline-cw", "as baseline, the circle traversed clockwise",
            circle={"sense": "cw"}, v={"timing": "stop"},
            choices={"circle centre": "r0 - [R, 0, 0] (world -x)", "circle sense": "clockwise",
                     "V corner": "stops there (rest to rest per leg)", "integrator": "RK4, dt = 0.01 s"}),
    Reading("behind-ccw", "circle centre straight behind the platform, counter-clockwise; V passed at speed; RK4",
            circle={**_BEHIND, "sense": "ccw"}, v={"timing": "corners"},
            choices={"circle centre": "behind the platform (phi0 + pi)", "circle sense": "counter-clockwise",
                     "V corner": "passed at speed (one law over 7 m)", "integrator": "RK4, dt = 0.01 s"}),
    Reading("behind-cw", "circle centre straight behind the platform, clockwise; V passed at speed; RK4",
            circle=dict(_BEHIND), v={"timing": "corners"},
            choices={"circle centre": "behind the platform (phi0 + pi)", "circle sense": "clockwise",
                     "V corner": "passed at speed (one law over 7 m)", "integrator": "RK4, dt = 0.01 s"}),
    Reading("behind-cw-rk45", "as behind-cw, integrated by adaptive RK45 (rtol 1e-6, atol 1e-9)",
            circle=dict(_BEHIND), v={"timing": "corners"}, integrator="RK45", rtol=1e-6, atol=1e-9,
            choices={"circle centre": "behind the platform (phi0 + pi)", "circle sense": "clockwise",
                     "V corner": "passed at speed (one law over 7 m)", "integrator": "RK45, rtol 1e-6, atol 1e-9"}),
)}
"""Every named reading, in report order."""

DEFAULT_READING = "behind-cw"
"""The reading the study of the unprinted choices supports: ``wdcmm-qp reproduce`` runs it by default."""


def get_reading(name: str) -> Reading:
    """The reading called ``name``.

    Raises:
        ConfigError: no such reading.
    """
    if name not in READINGS:
        raise ConfigError(f"unknown reading {name!r}{did_you_mean(name, READINGS)}; known: {list(READINGS)}",
                          name="reading", value=name)
    return READINGS[name]


def choices_of(claim_runs: list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """The unprinted choices a claim measured on ``claim_runs`` can depend on."""
    out: list[str] = []
    if any(r.startswith("circle") for r in claim_runs):
        out += CIRCLE_CHOICES
    if any(r.startswith("v_") for r in claim_runs):
        out += V_CHOICES
    return (*out, INTEGRATOR_CHOICE)
