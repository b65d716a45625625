"""Deprecated import path: the reproduction moved to :mod:`wdcmm_qp.paper.reproduce`.

``from wdcmm_qp.reproduce import reproduce`` keeps working for one release, with a
:class:`DeprecationWarning`; import from :mod:`wdcmm_qp.paper` instead.
"""

from __future__ import annotations

import warnings

from .paper.reproduce import RUNS, ReproduceReport, RunSpec, default_workers, reproduce

warnings.warn("wdcmm_qp.reproduce moved to wdcmm_qp.paper (from wdcmm_qp.paper import reproduce)",
              DeprecationWarning, stacklevel=2)

__all__ = ["RUNS", "ReproduceReport", "RunSpec", "default_workers", "reproduce"]
