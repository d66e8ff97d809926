"""Learning: data -> sets (confidence supports of Ch. 7; disturbances consistent with data)."""

from .confidence import (
    FAMILIES,
    SymmetricUniform,
    TruncatedNormal,
    Uniform,
    confidence_support,
    convex_hull_support,
)
from .consistency import consistent_disturbance

__all__ = ["confidence_support", "convex_hull_support", "SymmetricUniform", "Uniform", "TruncatedNormal",
           "FAMILIES", "consistent_disturbance"]
