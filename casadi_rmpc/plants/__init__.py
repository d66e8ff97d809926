"""Plants: LinearPlant (disturbance samplers), OffsetPlant (6.1), Camera (9.15) and MujocoPlant (needs the ``mujoco`` extra)."""

from .camera import Camera
from .linear import SAMPLERS, LinearPlant, OffsetPlant

__all__ = ["LinearPlant", "OffsetPlant", "Camera", "SAMPLERS", "MujocoPlant", "CupBallPlant"]


def __getattr__(name):  # MuJoCo is optional: import it only when asked for
    if name == "MujocoPlant":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    if name == "CupBallPlant":
        from .cup_ball import CupBallPlant

        return CupBallPlant
    raise AttributeError(name)
