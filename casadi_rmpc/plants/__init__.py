"""Plants: LinearPlant (disturbance samplers); MujocoPlant arrives with the runtime issue."""

from .linear import SAMPLERS, LinearPlant

__all__ = ["LinearPlant", "SAMPLERS"]
