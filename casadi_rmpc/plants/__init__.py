"""Plants: LinearPlant (disturbance samplers), OffsetPlant (6.1), ModelPlant (a nonlinear model's discretization), MapPlant (x+ = f(x, u)), Camera (9.15), MujocoPlant and its
models (the Ch. 9 cup-and-ball, the NMPC cart-pole; they need the ``mujoco`` extra)."""

from .camera import Camera
from .linear import SAMPLERS, LinearPlant, OffsetPlant
from .model import MapPlant, ModelPlant

__all__ = ["LinearPlant", "OffsetPlant", "ModelPlant", "MapPlant", "Camera", "SAMPLERS", "MujocoPlant", "CupBallPlant", "CupVelocityServo", "CommandGain",
           "CartPolePlant"]


def __getattr__(name):  # MuJoCo is optional: import it only when asked for
    if name == "MujocoPlant":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    if name in ("CupBallPlant", "CupVelocityServo", "CommandGain"):
        from . import cup_ball

        return getattr(cup_ball, name)
    if name == "CartPolePlant":
        from .cartpole import CartPolePlant

        return CartPolePlant
    raise AttributeError(name)
