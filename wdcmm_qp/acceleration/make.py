"""The acceleration-level law a formulation declares: the closed form (:mod:`.law`) or its QP (:mod:`.qp_law`)."""

from __future__ import annotations

from typing import Any

from ..acc_spec import ACCELERATION_LAWS
from ..errors import ConfigError
from ..formulation import Formulation
from .law import AccelerationLaw, ClosedFormAccelerationLaw
from .qp_law import AccelerationQPLaw


def make_acceleration_law(formulation: Formulation, n_q: int, *, robot: Any = None, **kw: Any) -> AccelerationLaw:
    """The law of an acceleration-level formulation: closed form (``acc_wdcmm``) or QP (``acc_qp``,
    options ``solver=``, ``settings=``, ``warm_start=``, ``fallback=``, ``form=``).

    Raises:
        ConfigError: a velocity-level formulation, or options for the closed form.
    """
    if formulation.law not in ACCELERATION_LAWS:
        raise ConfigError(f"formulation {formulation.name!r} has the velocity-level law {formulation.law!r}; the "
                          f"acceleration-level laws are {list(ACCELERATION_LAWS)}", name="formulation",
                          value=formulation.name)
    if formulation.law == "acc_qp":
        return AccelerationQPLaw(formulation, n_q, robot=robot, **kw)
    if kw:
        raise ConfigError(f"options {sorted(kw)} apply only to acceleration-level QP formulations", name="options",
                          value=sorted(kw))
    return ClosedFormAccelerationLaw(formulation, n_q)
