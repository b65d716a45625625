"""The files of one suite run in its output directory: the sweep's store, with the suite's names.

``suite.json`` (the manifest: what defines the run) and ``cells/<trajectory>__<formulation>__<robot>.json``,
each written atomically with a checksum (:class:`wdcmm_qp.sweep.store.SweepStore`), so a run killed
at any moment resumes with only the missing cells computed.
"""

from __future__ import annotations

from typing import Any

from ..sweep.store import SweepStore

OUTPUT_FILES = ("results.json", "leaderboard.csv", "report.md", "errors.png", "w_arm.png")


class SuiteStore(SweepStore):
    """``suite.json`` and ``cells/*.json`` in ``out`` (see :class:`~wdcmm_qp.sweep.store.SweepStore`)."""

    KIND = "wdcmm-qp suite"
    MANIFEST = "suite.json"
    OUTPUT_FILES = OUTPUT_FILES
    LABEL = "suite"

    def header(self) -> dict[str, Any]:
        s = self.spec
        return {"suite": f"{s.suite.name} v{s.suite.version}", "trajectories": [e.id for e in s.entries],
                "formulations": list(s.formulations), "robots": list(s.robots)}

    def cell_fields(self, cell: Any) -> tuple[dict[str, Any], dict[str, Any]]:
        return {"trajectory": cell.trajectory, "formulation": cell.formulation, "robot": cell.robot}, {}

    def output_names(self) -> list[str]:
        return list(self.OUTPUT_FILES)

    def owns(self, name: str) -> bool:
        return name in (self.MANIFEST, *self.OUTPUT_FILES)
