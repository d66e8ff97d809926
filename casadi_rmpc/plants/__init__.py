"""Plants: LinearPlant (disturbance samplers), OffsetPlant (6.1), Camera (9.15) and MujocoPlant (needs the ``mujoco`` extra)."""

from .camera import Camera
from .linear import SAMPLERS, LinearPlant, OffsetPlant

__all__ = ["LinearPlant", "OffsetPlant", "Camera", "SAMPLERS", "MujocoPlant", "CupBallPlant", "CupVelocityServo", "CommandGain"]


def __getattr__(name):  # MuJoCo is optional: import it only when asked for
    if name == "MujocoPlant":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    if name in ("CupBallPlant", "CupVelocityServo", "CommandGain"):
        from . import cup_ball

        return getattr(cup_ball, name)
    raise AttributeError(name)
