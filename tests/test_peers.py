"""The peer column of ``wdcmm-qp bench``: pink's solve_ik beside our compiled step (no timing asserted)."""

from __future__ import annotations

import sys

import pytest

from wdcmm_qp.bench import peers


def test_peer_comparison_reports_both_and_the_ratio():
    if peers.pink_version() is None:
        pytest.skip("pink is not installed (optional extra 'peers')")
    res = peers.peer_comparison(steps=60)
    ours, pk = res["ours"]["closed_form"], res["pink"]
    assert ours["n"] == 60 and pk["n"] == 60 and ours["compiled"]
    assert 0 < ours["median_us"] <= ours["p95_us"] and 0 < pk["median_us"] <= pk["p95_us"]
    assert res["ratio"]["closed_form"]["median"] == pytest.approx(pk["median_us"] / ours["median_us"])
    assert pk["final_position_error_m"] < 1e-2  # pink really tracked the circle
    text = "\n".join(peers.report_lines(res))
    assert "Ratio pink / wdcmm-qp closed_form" in text and "target >= 8x" in text


def test_without_pink_the_column_is_skipped_with_a_message(monkeypatch):
    monkeypatch.setitem(sys.modules, "pink", None)  # import pink -> ImportError
    res = peers.peer_comparison(steps=20)
    assert "not installed" in res["pink"]["skipped"] and "ratio" not in res
    assert res["ours"]["closed_form"]["n"] == 20
    assert any("skipped" in line for line in peers.report_lines(res))


def test_step_profile_breakdown_adds_up():
    from wdcmm_qp.bench import step_profile

    res = step_profile.control_steps(n=40, duration=1.0)
    cf, qp = res["closed_form"], res["qp_daqp_limits"]
    assert cf["compiled"] and qp["compiled"]
    for part in ("step", "kernel", "python", "uncompiled"):
        assert cf[part]["median"] > 0
    assert qp["kernel"]["median"] > 0 and qp["solver_own"]["median"] > 0 and qp["law_rest"]["median"] > 0
    lines = step_profile.report_lines(res)
    assert any("target <= 5 us" in s for s in lines) and any("target <= 12 us" in s for s in lines)
    one = res["qp_compiled_step"]
    assert one["step"]["median"] > 0 and one["kernel"]["median"] > 0 and one["fallbacks"] == 0
    assert any("one compiled call" in s for s in lines)


def test_step_profile_without_active_bounds_reports_none():
    """The first steps of the slow circle (bench --quick) have no active bound: no solver parts."""
    from wdcmm_qp.bench import step_profile

    res = step_profile.control_steps(n=20, duration=30.0)
    assert "step_active" not in res["qp_daqp_limits"] and "solver_own" not in res["qp_daqp_limits"]
    lines = step_profile.report_lines(res)
    assert any("DAQP's own setup + solve" in s and s.endswith("| none |") for s in lines)
