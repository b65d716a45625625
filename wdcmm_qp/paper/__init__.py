"""The paper's section IV reproduced: its runs, its claims measured, its figures redrawn.

* :mod:`.reproduce`: :func:`reproduce` runs the four simulations and writes everything
  (``wdcmm-qp reproduce``);
* :mod:`.claims`: every claim of section IV as a criterion fixed in advance, measured on the runs;
* :mod:`.figures`: Figs. 2-5 as PNG files; :mod:`.report`: ``claims.json`` and ``report.md``.

May import the library core and :mod:`wdcmm_qp.infra`; nothing in the core imports this package.
"""

from __future__ import annotations

from .reproduce import RUNS, ReproduceReport, RunSpec, reproduce

__all__ = ["RUNS", "ReproduceReport", "RunSpec", "reproduce"]
