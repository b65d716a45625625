"""The manipulability damper's floor as a discrete-time barrier with margin: the row aims above
the floor, and the floor holds at every recorded sample of a run that presses against it."""

from __future__ import annotations

import numpy as np
import pytest

import wdcmm_qp as w
from wdcmm_qp.formulation import load_formulation
from wdcmm_qp.qp.damper import MARGIN, ManipulabilityDamper


@pytest.mark.parametrize("floor", [0.2, 0.5, 0.9, 0.9995])
def test_row_aims_above_the_floor(kin, floor):
    ks = kin.evaluate(np.r_[0.0, 0.0, 0.3, 0.2, 1.1, 0.9, 1.4, 1.2, 0.0])
    d = ManipulabilityDamper(floor=floor, gain=2.0)
    d.w_arm0 = ks.w_arm / floor  # w_arm exactly at the floor
    a, lower = d.row(ks)
    margin = min(MARGIN, (1 - floor) / 2)
    assert lower == pytest.approx(2.0 * margin * d.w_arm0, rel=1e-12)  # at the floor, w_arm must rise
    assert np.array_equal(a, ks.xi_arm)


@pytest.mark.slow
def test_floor_holds_at_every_sample_on_the_circle():
    """Weighted QP with limits and a damper at floor 0.9 on the 30 s circle: without the margin the
    sampled w_arm fell to 0.89992 w_arm(0); with it every sample stays >= 0.9 w_arm(0)."""
    base = load_formulation("wdcmm_qp_priority_limits")
    form = base.with_params(name="floor_0.9", tables={**base.tables, "damper": {"floor": 0.9, "gain": 1.0}})
    r = w.simulate("wmsdm", form, w.CircleTask())
    assert np.min(r.w_arm / r.w_arm[0]) >= 0.9
