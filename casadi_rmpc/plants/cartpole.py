"""The MuJoCo pendulum on a cart (``assets/cartpole.xml``, package data of ``casadi_rmpc.plants``):
the plant of the NMPC swing-up, whose model is ``systems.pendulum_on_cart``."""

from __future__ import annotations

from .mujoco_plant import MujocoPlant, asset_path

__all__ = ["CartPolePlant", "cartpole_xml"]


def cartpole_xml() -> str:
    """Path of the shipped cart-pole MJCF."""
    return str(asset_path("cartpole.xml"))


class CartPolePlant(MujocoPlant):
    """State [p, θ, v, ω] (cart position, pole angle from upright, their rates); input the cart
    force F in N (MuJoCo clamps it to ±80 N, the actuator's range)."""

    def __init__(self, seed: int = 0):
        super().__init__(cartpole_xml(), ["slider", "hinge"], [[1.0]], seed=seed)
