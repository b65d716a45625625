"""The paper's section-IV claims, measured on the reproduced runs.

Every quantitative and qualitative statement of section IV (and the captions of Figs. 2-5) is a
:class:`~.base.Claim`: the paper's words, a measurable criterion fixed in advance (the constants
of :mod:`.base`), the paper's value, what the runs give, and whether the claim holds. Nothing is
tuned to make a claim hold; where one does not, :attr:`Claim.reason` says why our set-up may
differ (``docs/model.md``: the paper does not print the circle's placement or the V's geometry).

* :mod:`.base`: the criteria constants, :class:`Claim`, :class:`ClaimSpec` and :class:`ClaimSet`;
* :mod:`.measure`: the measurements beyond :mod:`wdcmm_qp.metrics` (links in line, saltus, ...);
* :mod:`.common`: evaluations used by several claims;
* :mod:`.circle_scheme1`, :mod:`.circle_scheme2`, :mod:`.v_path`: the claims, one module per run.

:data:`CLAIMS` lists them all in report order. May import the library core and
:mod:`wdcmm_qp.infra`.
"""

from __future__ import annotations

from collections.abc import Mapping

from ...kinematics import Kinematics
from ...result import SimulationResult
from . import circle_scheme1, circle_scheme2, v_path
from .base import (
    CIRCLE_S1,
    CIRCLE_S2,
    V_S1,
    V_S2,
    Claim,
    ClaimSpec,
    criteria_constants,
)
from .measure import frame_points_series, measure

CLAIMS: tuple[ClaimSpec, ...] = (*circle_scheme1.CLAIMS, *circle_scheme2.CLAIMS, *v_path.CLAIMS)
"""Every claim, in report order."""

__all__ = ["CIRCLE_S1", "CIRCLE_S2", "CLAIMS", "V_S1", "V_S2", "Claim", "ClaimSpec", "claim_ids",
           "criteria_constants", "evaluate_claims", "frame_points_series", "measure"]


def claim_ids() -> list[str]:
    """The ids of every claim, in report order."""
    return [s.id for s in CLAIMS]


def evaluate_claims(runs: Mapping[str, SimulationResult], kin: Kinematics) -> list[Claim]:
    """Evaluate every claim on the runs (by name: ``circle_scheme1``, ``circle_scheme2``, ``v_scheme2``).

    A claim whose run is missing or stopped early does not hold, with that as its reason.
    """
    M = {name: measure(kin, res) for name, res in runs.items()}
    complete = {name: res.complete for name, res in runs.items()}  # once a run, not once a claim
    out: list[Claim] = []
    for s in CLAIMS:
        missing = [r for r in s.runs if r not in runs or len(runs[r].t) < 2]
        if missing:
            out.append(s.unmeasured(measured_value="not measured", holds=False,
                                    reason=f"run(s) {', '.join(missing)} not available"))
            continue
        claim = s.measured(M)
        stopped = [r for r in s.runs if not complete[r]]
        if stopped:
            claim.holds = False
            claim.reason = f"run(s) {', '.join(stopped)} stopped early: {runs[stopped[0]].events.get('error')}"
        out.append(claim)
    return out
