"""Plants: LinearPlant (disturbance samplers) and MujocoPlant (needs the ``mujoco`` extra)."""

from .linear import SAMPLERS, LinearPlant

__all__ = ["LinearPlant", "SAMPLERS", "MujocoPlant"]


def __getattr__(name):  # MuJoCo is optional: import it only when asked for
    if name == "MujocoPlant":
        from .mujoco_plant import MujocoPlant

        return MujocoPlant
    raise AttributeError(name)
