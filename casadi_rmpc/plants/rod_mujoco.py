"""Ch. 10's rod transport in MuJoCo: a planar rigid rod (slide x, slide y, hinge z) with point
masses at its ends, box obstacles, lidar by ray casting and collisions from MuJoCo's contacts.

The robots' inputs are forces on the rod in its frame (axial along follower -> leader,
perpendicular) applied at their ends, and torques; they are summed into the rod's applied
wrench (force at the centre of mass plus the moments of the end forces). Which end leads is a
label (``swap()``): ``state()`` is the joint state S of (10.3) seen from the current leader.
"""

from __future__ import annotations

import numpy as np

from ..errors import MissingDependencyError, PlantError
from ..systems.rod import RodParameters

__all__ = ["MujocoRodPlant", "rod_mjcf"]


def rod_mjcf(boxes, params: RodParameters = RodParameters(), timestep: float = 0.001) -> str:
    """The MJCF of the rod among ``boxes`` (x_lo, x_hi, y_lo, y_hi); the rod lies at height 0.1 m."""
    if abs(params.l_l - params.l_f) > 1e-12:
        raise PlantError("the MuJoCo rod puts its centre of mass mid-rod: it needs l_l = l_f")
    half = params.length / 2
    obstacles = "".join(
        f'<geom name="obstacle{i}" type="box" pos="{(a + b) / 2} {(c + d) / 2} 0.1" '
        f'size="{(b - a) / 2} {(d - c) / 2} 0.1" rgba="0.6 0.6 0.6 1"/>'
        for i, (a, b, c, d) in enumerate(boxes))
    return f"""<mujoco model="rod_transport">
  <option timestep="{timestep}" gravity="0 0 0" integrator="RK4"/>
  <worldbody>
    {obstacles}
    <body name="rod" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="theta" type="hinge" axis="0 0 1"/>
      <geom name="bar" type="capsule" fromto="{-half} 0 0 {half} 0 0" size="0.005" mass="{params.m_r}"
            contype="1" conaffinity="1"/>
      <geom name="end_leader" type="sphere" pos="{half} 0 0" size="0.01" mass="{params.m_l}"/>
      <geom name="end_follower" type="sphere" pos="{-half} 0 0" size="0.01" mass="{params.m_f}"/>
    </body>
  </worldbody>
</mujoco>"""


class MujocoRodPlant:
    """The rod among ``boxes`` in MuJoCo (see the module docstring); a ``plants.rod_world.RodPlant``:
    reset, state, advance(u, v, h), scan, collides, swap."""

    def __init__(self, boxes, params: RodParameters = RodParameters(), timestep: float = 0.001):
        try:
            import mujoco
        except ImportError:
            raise MissingDependencyError("MujocoRodPlant needs MuJoCo: pip install 'casadi_rmpc[mujoco]'") from None
        self._mj, self.params = mujoco, params
        self.model = mujoco.MjModel.from_xml_string(rod_mjcf(boxes, params, timestep))
        self.data = mujoco.MjData(self.model)
        self.dt = timestep
        self._rod = self.model.body("rod").id
        self._rod_geoms = np.flatnonzero(self.model.geom_bodyid == self._rod)
        self._is_rod = self.model.geom_bodyid == self._rod
        self.leader_end = +1  # +1: the body's +x end leads

    def reset(self, S) -> np.ndarray:
        """Place the rod so that the current leader has joint state S (at rest otherwise as S says)."""
        self._mj.mj_resetData(self.model, self.data)
        self.leader_end = +1
        L, th, thd = self.params.length / 2, S[4], S[5]
        com = np.array([S[0], S[2]]) - L * np.array([np.cos(th), np.sin(th)])
        vcom = np.array([S[1], S[3]]) - L * thd * np.array([-np.sin(th), np.cos(th)])
        self.data.qpos[:] = [com[0], com[1], th]
        self.data.qvel[:] = [vcom[0], vcom[1], thd]
        self._mj.mj_forward(self.model, self.data)
        return self.state()

    def _pose(self):
        x, y, th = self.data.qpos
        vx, vy, thd = self.data.qvel
        return np.array([x, y]), np.array([vx, vy]), th, thd

    def state(self) -> np.ndarray:
        """S of (10.3) for the current leader: its position, velocity, the angle follower -> leader."""
        com, vcom, th, thd = self._pose()
        a = th if self.leader_end > 0 else th + np.pi
        L = self.params.length / 2
        e = np.array([np.cos(a), np.sin(a)])
        lead, vlead = com + L * e, vcom + L * thd * np.array([-e[1], e[0]])
        return np.array([lead[0], vlead[0], lead[1], vlead[1], a, thd])

    def swap(self) -> None:
        """The follower becomes the leader (nothing moves)."""
        self.leader_end = -self.leader_end

    def advance(self, u, v, h: float) -> None:
        """Hold the leader's u and the follower's v for h seconds."""
        steps = int(round(h / self.dt))
        for _ in range(steps):
            com, _, th, _ = self._pose()
            a = th if self.leader_end > 0 else th + np.pi
            e, n = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
            L = self.params.length / 2
            F_l, F_f = u[0] * e + u[1] * n, v[0] * e + v[1] * n
            r_l, r_f = L * e, -L * e
            torque = u[2] + v[2] + (r_l[0] * F_l[1] - r_l[1] * F_l[0]) + (r_f[0] * F_f[1] - r_f[1] * F_f[0])
            F = F_l + F_f
            self.data.xfrc_applied[self._rod] = [F[0], F[1], 0.0, 0.0, 0.0, torque]
            self._mj.mj_step(self.model, self.data)
            if not np.all(np.isfinite(self.data.qpos)):
                raise PlantError("MuJoCo rod simulation unstable")

    def scan(self, p, rays: int = 100, reach: float = 1.2) -> np.ndarray:
        """Lidar by ray casting from p (at the rod's height), the rod itself excluded."""
        ang = np.linspace(0.0, 2 * np.pi, rays, endpoint=False)
        origin = np.array([p[0], p[1], 0.1])
        geomid = np.zeros(1, np.int32)
        hits = []
        for a in ang:
            d = np.array([np.cos(a), np.sin(a), 0.0])
            dist = self._mj.mj_ray(self.model, self.data, origin, d, None, 1, self._rod, geomid)
            if 0 <= dist <= reach:
                hits.append(origin[:2] + dist * d[:2])
        return np.array(hits).reshape(-1, 2)

    def collides(self) -> bool:
        """A MuJoCo contact between the rod (its ends included) and an obstacle."""
        c = self.data.contact
        g1, g2 = c.geom1, c.geom2
        return bool(np.any(self._is_rod[g1] != self._is_rod[g2]))
