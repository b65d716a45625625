"""The direct C call of a compiled step (wdcmm_qp.direct_call) against the same kernel called
through CasADi's function buffer: the same output rows to the bit, every input form, the fallback."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import wdcmm_qp as w
import wdcmm_qp.direct_call as dc
from wdcmm_qp.compiled_step import KernelEngine
from wdcmm_qp.kernels import KernelNotice

CIRCLE = w.CircleTask(duration=8.0)


class _Plain(KernelEngine):
    """The engine without the direct call (a subclass keeps the CasADi buffer path)."""


def _plain(ctrl: w.Controller, qp: bool) -> _Plain:
    eng = ctrl._engine
    prm = np.r_[eng._lam, eng._prm[1:]]
    return _Plain(eng.kernel, prm, eng._nq, qp=(ctrl.law, ctrl.formulation) if qp else None)


def _controllers(robot: w.Robot) -> list[tuple[str, w.Controller, bool]]:
    th0 = np.array(CIRCLE.theta0)
    limits = [w.VelocityLimit(wheel=4.0, joint=0.3), w.AccelerationLimit(2.0),
              w.JointPositionLimit(gain=5.0, lower=(th0 - 1.0).tolist(), upper=(th0 + 1.0).tolist())]
    return [("qp", w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp", limits=limits, dt=0.01), True),
            ("qp eta=0", w.Controller(robot, w.Parameters(nu=6.0, eta=0.0), solver="daqp",
                                      limits=[w.VelocityLimit(wheel=4.0, joint=0.3)]), True),
            ("qp free start", w.Controller(robot, w.Parameters(nu=6.0, eta=0.01), solver="daqp", dt=0.01,
                                           limits=[w.VelocityLimit(wheel=4.0, joint=0.3),
                                                   w.AccelerationLimit(2.0, initial_velocity="free")]), True),
            ("wdcmm", w.Controller(robot, law="wdcmm"), False),
            ("mvn", w.Controller(robot, law="mvn"), False)]


def test_direct_rows_are_the_buffer_rows_to_the_bit(robot, kin):
    """400 states a controller (random, stretched-arm singular, far targets that bind the box), with
    r' given and with the target, with and without a previous velocity (the first step of an
    acceleration-limited run uses its own limit row): every row, the settled/unsettled split and
    the buffers left behind are those of the buffer call."""
    rng = np.random.default_rng(11)
    th0 = np.array(CIRCLE.theta0)
    for name, ctrl, qp in _controllers(robot):
        eng = ctrl._engine
        assert eng._fast is not None and eng._free_start == (name == "qp free start"), name
        ref = _plain(ctrl, qp)
        settled = unsettled = 0
        for k in range(400):
            p = np.r_[rng.normal(size=2), rng.uniform(-math.pi, math.pi), th0 + rng.uniform(-1.2, 1.2, robot.n_arm)]
            if k % 10 == 0:
                p[4:6] = 0.0
            q = np.r_[rng.normal(size=2), p[3:]]
            r_d = None if k % 3 == 0 else kin.evaluate(p).position + rng.normal(scale=0.5, size=3)
            rdot = rng.normal(scale=0.3, size=3)
            prev = None if k % 4 == 0 else np.r_[rng.uniform(-4.0, 4.0, 2), rng.uniform(-0.3, 0.3, robot.n_arm)]
            a, b = eng.step(p, q, rdot, r_d, prev), ref.step(p, q, rdot, r_d, prev)
            assert (a is None) == (b is None), (name, k)
            if a is None:
                unsettled += 1
                continue
            settled += 1
            assert a.tobytes() == b.tobytes(), (name, k)
            assert a is not eng._out and eng._out.tobytes() == a.tobytes()
        assert settled > 100, name
        if name == "qp":
            assert unsettled > 0  # empty boxes (acceleration and position bounds) reach the numpy path


def test_every_input_form_gives_the_same_row(robot):
    """Lists, integer arrays, strided views and byte-swapped arrays are read (converted once) as the
    float64 vectors they hold; a wrong size is a ValueError the controller turns into its ConfigError."""
    ctrl = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    eng = ctrl._engine
    p = w.CircleTrajectory().initial_p(robot.n_arm)
    q = np.r_[0.0, 0.0, p[3:]]
    r = np.array([0.4, -0.2, 0.1])
    base = eng.step(p, q, r, None, None)
    assert base is not None
    wide = np.zeros((p.size, 3))
    wide[:, 1] = p
    forms = [(list(p), list(q), list(r)), (wide[:, 1], q, r), (p.astype(">f8"), q.astype(">f8"), r.astype(">f8")),
             (p, q, np.array([4, -2, 1]) / 10)]
    for args in forms:
        got = eng.step(*args, None, None)
        assert got is not None and got.tobytes() == base.tobytes()
    prev = base[5:5 + robot.n_q]
    assert eng.step(p, q, r, r, list(prev)).tobytes() == eng.step(p, q, r, r, prev.copy()).tobytes()
    for bad in [(p[:-1], q, r), (p, q, r[:2]), (p, q, 0.5), (p, "abc", r)]:
        with pytest.raises((ValueError, TypeError)):
            eng.step(*bad, None, None)
    with pytest.raises(w.ConfigError, match="shapes"):
        ctrl.step(p[:-1], q, r)
    assert eng.step(p, np.r_[q[:-1], np.nan], r, None, None) is None  # a non-finite q: numpy's step


def test_no_extension_keeps_the_buffer_call(robot, monkeypatch, tmp_path):
    """A direct call that cannot be built (the compiler fails): one notice, and the controller steps
    through CasADi's buffer call, with the same rows."""
    import wdcmm_qp.kernels.cache as kc

    def fail(lib: object) -> None:
        raise OSError("no Python headers")

    monkeypatch.setattr(dc, "_MODULE", [])
    monkeypatch.setattr(dc, "cache_dir", lambda: tmp_path)
    monkeypatch.setattr(dc, "_build", fail)
    monkeypatch.setattr(kc, "_NOTICES", set())
    with warnings.catch_warnings(record=True) as got:
        warnings.simplefilter("always")
        ctrl = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
        again = w.Controller(robot, law="wdcmm")
    notes = [str(g.message) for g in got if issubclass(g.category, KernelNotice)]
    assert len(notes) == 1 and "no Python headers" in notes[0]
    assert ctrl.path == again.path == "kernel" and ctrl._engine._fast is None and again._engine._fast is None
    monkeypatch.undo()
    fast = w.Controller(robot, solver="daqp", limits=[w.VelocityLimit(wheel=4.0, joint=0.3)])
    assert fast._engine._fast is not None
    p = w.CircleTrajectory().initial_p(robot.n_arm)
    q, r = np.r_[0.0, 0.0, p[3:]], np.array([0.4, -0.2, 0.1])
    assert ctrl.step(p, q, r).qdot.tobytes() == fast.step(p, q, r).qdot.tobytes()


def test_an_unwritable_cache_builds_in_a_private_directory(monkeypatch):
    """A cache the extension cannot be written to (PermissionError): it is built into a private
    temporary directory instead, and loads."""
    real, seen = dc._library, []

    def library(d):
        seen.append(d)
        if len(seen) == 1:
            raise PermissionError(f"{d} is read-only")
        return real(d)

    monkeypatch.setattr(dc, "_MODULE", [])
    monkeypatch.setattr(dc, "_library", library)
    mod = dc.extension()
    assert mod is not None and hasattr(mod, "make")
    assert len(seen) == 2 and seen[1] != seen[0] and dc.MODULE in seen[1].name
