"""System models: LTI (2.9) and LPV (2.10)-(2.16)."""

from .lpv import LPVSystem
from .lti import LTISystem, dlqr, spectral_radius

__all__ = ["LTISystem", "LPVSystem", "dlqr", "spectral_radius"]
