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


def parallel_wheels_task(kin):
    """A short circle starting where the two wheel columns of J are parallel (theta_1 found by
    bisection on the sign of their cross product): the partitioned eq. (4) flags that state."""
    import numpy as np

    def sine(th1):
        J = kin.evaluate(np.r_[0.0, 0.0, 0.3, th1, 0.4, 0.5, 0.2, 0.3, 0.1]).J
        return np.cross(J[:, 0], J[:, 1])[2]
    a, b = -2.0, -1.5
    for _ in range(80):
        m = 0.5 * (a + b)
        a, b = (a, m) if sine(a) * sine(m) <= 0 else (m, b)
    return CircleTask(theta0=(0.5 * (a + b), 0.4, 0.5, 0.2, 0.3, 0.1), phi0=0.3, duration=0.5, radius=0.2)
