"""The exact discrete model of the robot over one control interval: :mod:`wdcmm_qp.discrete`, kept
under this name (it lives in the core, below the simulator, because the predictive law uses it too)."""

from ..discrete import SINC_SERIES_BELOW, DiscreteModel, discrete_model, sinc

__all__ = ["SINC_SERIES_BELOW", "DiscreteModel", "discrete_model", "sinc"]
