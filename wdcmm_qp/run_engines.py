"""The ways a simulation runs, one small object each, and the choice among them.

Every engine has one signature: :meth:`RunEngine.why_not` says why it does not apply to a run
(None: it applies), :meth:`RunEngine.run` makes the run or returns ``(None, why)`` where it hands
it back. :func:`wdcmm_qp.simulator.simulate` asks the engines of :data:`ENGINES` in order, takes
the first that applies, and owns the one fallback: the Python loop (the simulator's own RK4 or
scipy loop), with ``params["kernel"]["fallback"]`` saying why.

* ``closed_form_rk4``: a closed-form law's whole RK4 trajectory in one compiled C loop
  (:mod:`wdcmm_qp.kernels.run`);
* ``closed_form_adaptive``: a closed-form law under a scipy method, its rate one compiled call
  (:mod:`wdcmm_qp.adaptive`);
* ``qp_time_scaled``: a QP law of the time-scaled objective (with or without the damper): each
  RK4 stage one compiled call of the whole step (kinematics, eq. (4) in the progress rate, box,
  damper row, the progress and WDCMM stages by DAQP with their certificates,
  :mod:`wdcmm_qp.kernels.ts_kernel`) inside the simulator's time-scaled loop
  (:mod:`wdcmm_qp.kernels.ts_run`; the path is read in Python at each stage's progress); a stage
  the kernel does not settle is taken by the law in Python (``params["kernel"]["python_steps"]``);
  another solver: the Python loop;
* ``tracking_first_rk4``: a QP law of the tracking-first objective, with or without the damper
  and the tracking tolerance, as one compiled RK4 loop: both stages by DAQP and their certificates
  in generated C (:mod:`wdcmm_qp.kernels.priority_run`); a step it cannot settle is taken by the
  Python law (``params["kernel"]["python_steps"]``); another solver: the Python loop;
* ``qpd_rk4``: a QP law of the weighted objective with the damper, as one compiled RK4 loop: the
  QP with the damper's row by DAQP and its certificates in generated C
  (:mod:`wdcmm_qp.kernels.damper_run`); a step it cannot settle is taken by the Python law;
  another solver: the Python loop;
* ``qp_rk4``: a QP law of the weighted objective without a damper, or the clipped baseline, as
  one compiled RK4 loop, DAQP inside (:mod:`wdcmm_qp.kernels.qp_run`); another solver: the Python
  loop on the compiled step data (kinematics, eq. (4) and the metric in one call).

* ``acc_rk4`` (:data:`ACC_ENGINE`, asked by :func:`wdcmm_qp.acc_simulation.simulate_acceleration`):
  an acceleration-level law, closed form or QP by DAQP, continuous or sampled control, as one
  compiled RK4 loop (:mod:`wdcmm_qp.kernels.acc_run`); a step it cannot settle is taken by the
  Python law (``params["kernel"]["python_steps"]``); an adaptive integrator, a law object, another
  solver or the textbook QP form: the Python loop.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .budget import MAX_TIME_FACTOR
from .formulation import Formulation
from .result import SimulationResult
from .robot import Robot

#: Environment variable: ``0`` makes ``compiled=None`` (the default) mean False.
COMPILED_ENV = "WDCMM_QP_COMPILED"


def default_compiled(compiled: bool | None) -> bool:
    """``compiled`` itself, or for None the default: True unless ``$WDCMM_QP_COMPILED`` is ``0``
    (how the commands' ``--no-compiled`` reaches their worker processes)."""
    if compiled is not None:
        return bool(compiled)
    return os.environ.get(COMPILED_ENV, "1").strip() not in ("0", "false", "no", "off")


def opt_out(no_compiled: bool, compiled: bool = False) -> bool:
    """A command's ``--no-compiled`` (``compiled``: its no-op ``--compiled``): when given, every
    ``simulate`` of this process and of its worker processes defaults to the Python loop
    (``$WDCMM_QP_COMPILED = 0``). Returns whether the command runs compiled.

    Raises:
        ConfigError: both flags.
    """
    if not no_compiled:
        return True
    if compiled:
        from .errors import ConfigError

        raise ConfigError("give --compiled or --no-compiled, not both", name="--no-compiled", value=True)
    os.environ[COMPILED_ENV] = "0"
    return False


@dataclass
class RunSetup:
    """What every engine is given: the validated run and its grid (as the simulator builds them)."""

    robot: Robot
    form: Formulation
    kin: Any
    ref: Any
    p0: np.ndarray
    times: list[float]
    inner: dict[int, list[float]]
    params: dict[str, Any]
    integrator: str
    rtol: float
    atol: float
    law_options: dict[str, Any]


class RunEngine:
    """One way of running a run (see module docstring)."""

    name = ""

    def why_not(self, form: Formulation, integrator: str) -> str | None:  # pragma: no cover - abstract
        raise NotImplementedError

    def law(self, robot: Robot, form: Formulation, law_options: dict[str, Any]) -> Any:
        """The law the run (and its Python fallback) uses; None: the formulation's own."""
        return None

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:  # pragma: no cover
        raise NotImplementedError


class ClosedFormRK4(RunEngine):
    name = "closed_form_rk4"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .kernels.run import CLOSED_FORM_LAWS

        return None if form.law in CLOSED_FORM_LAWS and integrator == "rk4" else "not a closed form under rk4"

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.run import run_compiled

        res = run_compiled(s.robot, s.form, s.ref, s.p0, s.times, s.inner, s.params)
        return res, "" if res is not None else "degenerate state of the partitioned eq. (4); SVD law used"


class ClosedFormAdaptive(RunEngine):
    name = "closed_form_adaptive"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .kernels.run import CLOSED_FORM_LAWS

        return None if form.law in CLOSED_FORM_LAWS else "not a closed form"

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .adaptive import run_adaptive

        return run_adaptive(s.robot, s.form, s.kin, s.ref, s.p0, s.times, s.params, integrator=s.integrator,
                            rtol=s.rtol, atol=s.atol)


class QPRK4(RunEngine):
    name = "qp_rk4"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .qp import qp_objective

        if form.law not in ("qp", "clipped"):
            return f"no compiled engine for law {form.law!r}"
        if form.law == "qp" and qp_objective(form) == "tracking_first":  # its own engine, TrackingFirstRK4
            return (f"the compiled tracking-first loop integrates with rk4, not {integrator!r}" if integrator != "rk4"
                    else "the tracking-first objective has its own engine")
        if form.law == "qp" and (qp_objective(form) != "weighted" or form.tables.get("damper")):
            return (f"the compiled QP loop covers the weighted objective without a damper; objective "
                    f"{qp_objective(form)!r}{' with a damper' if form.tables.get('damper') else ''} runs in Python")
        return None if integrator == "rk4" else f"the compiled QP loop integrates with rk4, not {integrator!r}"

    def law(self, robot: Robot, form: Formulation, law_options: dict[str, Any]) -> Any:
        if form.law != "qp":
            return None
        from .kernels.run import compiled_qp_law

        return compiled_qp_law(robot, form, law_options)

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.qp_run import run_compiled_qp

        res, why = run_compiled_qp(s.robot, s.form, law, s.ref, s.p0, s.times, s.inner, s.params)
        if res is not None:
            return res, ""
        return None, (f"compiled QP loop not used: {why}; the step data compiled" if s.form.law == "qp"
                      else f"compiled loop not used: {why}")

    def python_law(self, s: RunSetup) -> tuple[Any, Any]:
        """A fresh law (no events of the loop's try) and the kinematics of the Python fallback."""
        from .laws import make_law

        if s.form.law == "qp":
            from .kernels.run import compiled_qp_kinematics, compiled_qp_law

            law = compiled_qp_law(s.robot, s.form, s.law_options)
            return law, compiled_qp_kinematics(s.robot, s.form, s.kin, law)
        return make_law(s.form, s.robot.n_q, robot=s.robot), s.kin


class TrackingFirstRK4(QPRK4):
    """The tracking-first objective (with or without the damper) as one compiled RK4 loop, both
    stages by DAQP inside (:mod:`wdcmm_qp.kernels.priority_run`)."""

    name = "tracking_first_rk4"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .qp import qp_objective

        if form.law != "qp" or qp_objective(form) != "tracking_first":
            return "not the tracking-first objective"
        return None if integrator == "rk4" else f"the compiled QP loop integrates with rk4, not {integrator!r}"

    def law(self, robot: Robot, form: Formulation, law_options: dict[str, Any]) -> Any:
        from .laws import make_law

        return make_law(form, robot.n_q, robot=robot, **law_options)

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.priority_run import run_compiled_priority

        res, why = run_compiled_priority(s.robot, s.form, law, s.ref, s.p0, s.times, s.inner, s.params)
        return (res, "") if res is not None else (None, f"compiled tracking-first loop not used: {why}")

    def python_law(self, s: RunSetup) -> tuple[Any, Any]:
        """A fresh law (no events or damper state of the loop's try) and the run's kinematics."""
        from .laws import make_law

        return make_law(s.form, s.robot.n_q, robot=s.robot, **s.law_options), s.kin


class WeightedDamperRK4(TrackingFirstRK4):
    """The weighted objective with the damper as one compiled RK4 loop, the QP with the damper's
    row by DAQP inside (:mod:`wdcmm_qp.kernels.damper_run`)."""

    name = "qpd_rk4"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .qp import qp_objective

        if form.law != "qp" or qp_objective(form) != "weighted" or not form.tables.get("damper"):
            return "not the weighted objective with a damper"
        return None if integrator == "rk4" else f"the compiled QP loop integrates with rk4, not {integrator!r}"

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.damper_run import run_compiled_qpd

        res, why = run_compiled_qpd(s.robot, s.form, law, s.ref, s.p0, s.times, s.inner, s.params)
        return (res, "") if res is not None else (None, f"compiled weighted-QP-with-damper loop not used: {why}")


class TimeScaledQP(RunEngine):
    """The time-scaled objective (with or without the damper), each RK4 stage one compiled call of
    the whole step inside the simulator's time-scaled loop (:mod:`wdcmm_qp.kernels.ts_run`)."""

    name = "qp_time_scaled"

    def why_not(self, form: Formulation, integrator: str) -> str | None:
        from .qp import qp_objective

        if form.law != "qp" or qp_objective(form) != "time_scaled":
            return "the compiled time-scaled step covers the time-scaled QP objective"
        return None  # the time-scaled loop is fixed-step RK4 (the run's check refuses another integrator)

    def run(self, s: RunSetup, law: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.ts_run import run_compiled_ts

        res, why = run_compiled_ts(s.robot, s.form, law, s.kin, s.ref, s.p0, len(s.times) - 1, s.params["dt_s"],
                                   MAX_TIME_FACTOR, s.params)
        return res, "" if res is not None else f"compiled time-scaled step not used: {why}"

    def python_law(self, s: RunSetup) -> tuple[Any, Any]:
        """A fresh law (no events or damper state of the compiled try) and the run's kinematics."""
        from .laws import make_law

        return make_law(s.form, s.robot.n_q, robot=s.robot, **s.law_options), s.kin


class AccRK4:
    """``acc_rk4``: an acceleration-level law (closed form ``acc_wdcmm`` or QP ``acc_qp`` by DAQP),
    continuous or sampled control, as one compiled RK4 loop (:mod:`wdcmm_qp.kernels.acc_run`);
    :func:`wdcmm_qp.acc_simulation.simulate_acceleration` asks it, and falls back to its Python
    loop (``params["kernel"]["fallback"]`` saying why)."""

    name = "acc_rk4"

    def why_not(self, form: Formulation, integrator: str, *, law_given: bool = False) -> str | None:
        from .acc_spec import ACCELERATION_LAWS

        if law_given:
            return "a law object was given: the Python loop runs it"
        if form.law not in ACCELERATION_LAWS:
            return f"no compiled acceleration-level engine for law {form.law!r}"
        if integrator != "rk4":
            return f"the compiled acceleration loop integrates with rk4, not {integrator!r}"
        return None

    def run(self, robot: Robot, form: Formulation, law: Any, ref: Any, y0: np.ndarray, times: list[float],
            inner: dict[int, list[float]], params: dict[str, Any], *, mode: str, dt: float,
            kinematics: Any) -> tuple[SimulationResult | None, str]:
        from .kernels.acc_run import run_compiled_acc

        return run_compiled_acc(robot, form, law, ref, y0, times, inner, params, mode=mode, dt=dt,
                                kinematics=kinematics)


#: The compiled engine of the acceleration-level runs.
ACC_ENGINE = AccRK4()


#: The compiled engines, in the order :func:`~wdcmm_qp.simulator.simulate` asks them.
ENGINES: tuple[RunEngine, ...] = (ClosedFormRK4(), ClosedFormAdaptive(), TimeScaledQP(), TrackingFirstRK4(),
                                   WeightedDamperRK4(), QPRK4())


def pick(form: Formulation, integrator: str, *, law_given: bool) -> tuple[RunEngine | None, str]:
    """The first engine of :data:`ENGINES` that applies, or None and why none does."""
    if law_given:
        return None, "a law object was given: the Python loop runs it"
    reasons = []
    for e in ENGINES:
        why = e.why_not(form, integrator)
        if why is None:
            return e, ""
        reasons.append(why)
    return None, reasons[-1]
