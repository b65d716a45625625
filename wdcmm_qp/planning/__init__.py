"""Planning over the whole task: the exact discrete model (:mod:`.model`)."""

from .model import DiscreteModel, discrete_model, sinc

__all__ = ["DiscreteModel", "discrete_model", "sinc"]
