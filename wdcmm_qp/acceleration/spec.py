"""Moved to :mod:`wdcmm_qp.acc_spec` (below :mod:`wdcmm_qp.formulation`, which validates with it);
this path keeps working."""

from ..acc_spec import ACCELERATION_LAWS, GAIN_KEYS, LIMIT_KEYS, Gains, check_formulation

__all__ = ["ACCELERATION_LAWS", "GAIN_KEYS", "LIMIT_KEYS", "Gains", "check_formulation"]
