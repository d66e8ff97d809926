"""Learning: data -> sets (confidence supports of Ch. 7)."""

from .confidence import (
    FAMILIES,
    SymmetricUniform,
    TruncatedNormal,
    Uniform,
    confidence_support,
    convex_hull_support,
)

__all__ = ["confidence_support", "convex_hull_support", "SymmetricUniform", "Uniform", "TruncatedNormal",
           "FAMILIES"]
