"""The planar cup-and-ball of Ch. 9 in MuJoCo, in the coordinates of the cart-pendulum model (9.1).

The MJCF models (``casadi_rmpc.plants`` assets ``cup_ball_force.xml`` and
``cup_ball_velocity.xml``) have the cup and the ball each on two slide joints, joined by a string
(a spatial tendon limited to [0, 0.43] m). ``CupBallPlant`` reads and sets them as the model's
state x = [x_a, z_a, φ, ẋ_a, ż_a, φ̇]: the string anchor's world position (the cup's pivot) and
the string angle from hanging straight down. While the string is taut this is exactly the state
of ``systems.cart_pendulum``; when it is slack φ is the direction of the ball from the anchor.
"""

from __future__ import annotations

import numpy as np

from .._validate import as_vector
from ..errors import InvalidArgumentError
from .mujoco_plant import MujocoPlant, asset_path

__all__ = ["CupBallPlant", "CupVelocityServo", "CommandGain", "cup_ball_asset", "STRING_LENGTH", "ANCHOR_OFFSET", "REST_OFFSET"]

STRING_LENGTH = 0.43  # the tendon's upper limit, m
ANCHOR_OFFSET = np.array([0.0, -0.09])  # anchor in the cup frame (x, z), m
_CUP_HOME = np.array([0.0, 0.6])  # the cup body's position at qpos = 0
_BALL_HOME = np.array([0.0, 0.08])  # the ball body's position at qpos = 0 (hanging: 0.6 - 0.09 - 0.43)
#: e = cup - ball with the ball at rest on the cup's lips (measured in the MJCF: 1500 steps held still)
REST_OFFSET = np.array([0.0, 0.0277])


def cup_ball_asset(actuation: str = "force"):
    """Path of the shipped MJCF: ``"force"`` (motors on cup x, z: ours) or ``"velocity"`` (the
    author's velocity servos and weight motor)."""
    if actuation not in ("force", "velocity"):
        raise InvalidArgumentError(f"actuation {actuation!r} unknown; valid: force, velocity")
    return asset_path(f"cup_ball_{actuation}.xml")


class CupBallPlant(MujocoPlant):
    """The cup-and-ball as a runtime Plant; ``step(u)``: u = forces on the cup [N] (force
    actuation) or the actuators' controls (velocity actuation)."""

    def __init__(self, actuation: str = "force", seed: int = 0):
        n_ctrl = 2 if actuation == "force" else 3
        super().__init__(str(cup_ball_asset(actuation)), ["cup_x", "cup_z", "ball_x", "ball_z"], np.eye(n_ctrl),
                         seed=seed)
        self.actuation = actuation
        self.nx = 6
        self.cup_mass = float(self.model.body_subtreemass[self.model.body("cup").id])
        self.ball_mass = float(self.model.body_mass[self.model.body("ball").id])

    def _points(self):
        q = self.joint_state()
        anchor = _CUP_HOME + ANCHOR_OFFSET + q[0:2]
        ball = _BALL_HOME + q[2:4]
        return anchor, ball, q[4:6], q[6:8]

    def state(self) -> np.ndarray:
        """[x_a, z_a, φ, ẋ_a, ż_a, φ̇] (see the module docstring)."""
        a, b, va, vb = self._points()
        d, dv = b - a, vb - va
        phi = np.arctan2(d[0], -d[1])
        phidot = (d[0] * dv[1] - d[1] * dv[0]) / float(d @ d)
        return np.array([a[0], a[1], phi, va[0], va[1], phidot])

    def reset(self, x0) -> np.ndarray:
        """Set the plant to model state x0 with a taut string."""
        x0 = as_vector(x0, "x0", 6)
        a, phi, va, phidot = x0[0:2], x0[2], x0[3:5], x0[5]
        r = STRING_LENGTH * np.array([np.sin(phi), -np.cos(phi)])
        ball = a + r
        vball = va + STRING_LENGTH * phidot * np.array([np.cos(phi), np.sin(phi)])
        qpos = np.concatenate([a - _CUP_HOME - ANCHOR_OFFSET, ball - _BALL_HOME])
        super().reset_joints(np.concatenate([qpos, va, vball]))
        return self.state()

    def relative_position(self) -> np.ndarray:
        """e = [x_cup - x_ball, z_cup - z_ball]: the cup body's position relative to the ball centre (§9.3)."""
        a, b, _, _ = self._points()
        return a - ANCHOR_OFFSET - b

    def string_length(self) -> float:
        """Distance from the anchor to the ball centre."""
        a, b, _, _ = self._points()
        return float(np.linalg.norm(b - a))

    def ball_touches_cup(self) -> bool:
        """Whether MuJoCo reports a contact between the ball and any of the cup's geoms."""
        if not hasattr(self, "_cup_geom"):
            self._cup_geom = self.model.geom_bodyid == self.model.body("cup").id  # per geom: on the cup?
            self._ball_geom = self.model.geom("ball_geom").id
        c = self.data.contact
        g1, g2 = c.geom1, c.geom2
        return bool(np.any(((g1 == self._ball_geom) & self._cup_geom[g2]) | ((g2 == self._ball_geom) & self._cup_geom[g1])))

    def ball_position(self) -> np.ndarray:
        """The ball centre in world (x, z)."""
        return self._points()[1]


class CupVelocityServo:
    """The cup commanded by velocity, as a robot's low-level controller does: a Plant whose input
    is the cup's desired velocity v_des (x, z) [m/s]. Every physics step it applies
    F = m_c (v_des - v_cup) / tau + (m_c + m_b) g ẑ to the force-actuated cup (``actuation="force"``),
    a first-order velocity loop with time constant ``tau``; the commanded/realized mismatch it
    leaves is the text's model uncertainty (ii) of §9.3. ``state()`` is the cup-and-ball state."""

    def __init__(self, plant: CupBallPlant, tau: float = 0.004):
        if plant.actuation != "force":
            raise InvalidArgumentError("CupVelocityServo drives the force-actuated cup-and-ball")
        if not (tau >= 1.01 * plant.dt / 2):  # the discrete loop is stable for dt / tau < 2
            raise InvalidArgumentError(f"tau = {tau}: must exceed half the physics step {plant.dt}")
        self.plant, self.tau, self.dt, self.nx = plant, float(tau), plant.dt, plant.nx
        self._weight = np.array([0.0, (plant.cup_mass + plant.ball_mass) * 9.81])

    def reset(self, x0):
        """Reset the cup-and-ball to model state x0."""
        return self.plant.reset(x0)

    def state(self):
        """The cup-and-ball's state."""
        return self.plant.state()

    def cup_velocity(self) -> np.ndarray:
        """The cup's realized velocity (x, z)."""
        return self.plant.joint_state()[4:6]

    def step(self, v_des):
        """One physics step toward cup velocity v_des; the new state."""
        self.advance(v_des)
        return self.plant.state()

    def advance(self, v_des) -> None:
        """One physics step toward v_des without computing the state."""
        v_des = as_vector(v_des, "v_des", 2)
        force = self.plant.cup_mass * (v_des - self.cup_velocity()) / self.tau + self._weight
        self.plant.advance(force)


class CommandGain:
    """A plant receiving ``gain`` x the commanded input (a command mismatch, §9.2's uncertainty (iv))."""

    def __init__(self, plant, gain: float):
        self.plant, self.gain, self.dt, self.nx = plant, float(gain), plant.dt, plant.nx

    def reset(self, x0):
        """Reset the wrapped plant."""
        return self.plant.reset(x0)

    def state(self):
        """The wrapped plant's state."""
        return self.plant.state()

    def step(self, u):
        """Step the wrapped plant under gain x u."""
        return self.plant.step(self.gain * np.asarray(u, float))
