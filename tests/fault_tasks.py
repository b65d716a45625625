"""Tasks that go wrong on purpose, for the tests of how a run stops (the compiled loop, batches)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wdcmm_qp import CircleTask


@dataclass(frozen=True)
class BrokenCircle(CircleTask):
    """The circle whose reference becomes NaN from t = 1 s."""

    name: str = field(default="broken", init=False)

    def reference(self, r0):
        base = super().reference(r0)

        def ref(t):
            rd, vd = base(t)
            return (rd * math.nan, vd) if t >= 1.0 else (rd, vd)
        return ref
