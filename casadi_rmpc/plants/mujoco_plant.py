"""MujocoPlant: an MJCF model stepped by MuJoCo, with named readouts, an input map to actuators,
bounded random disturbance forces, and instability detection (a PlantError for the loop)."""

from __future__ import annotations

import math

import numpy as np

from .._validate import as_matrix, as_rng, as_vector
from ..errors import InvalidArgumentError, MissingDependencyError, PlantError

__all__ = ["MujocoPlant", "asset_path"]


def asset_path(name: str):
    """The path of an MJCF model shipped with the package (``casadi_rmpc.plants`` assets:
    block_rail.xml, cartpole.xml, cup_ball_force.xml, cup_ball_velocity.xml)."""
    from importlib.resources import files

    path = files("casadi_rmpc.plants").joinpath("assets", name)
    if not path.is_file():
        raise InvalidArgumentError(f"no MJCF asset {name!r} in casadi_rmpc.plants")
    return path


class MujocoPlant:
    """A MuJoCo model as a plant of the runtime loop.

    readouts: names of joints whose (qpos, qvel) form the state, in order [qpos..., qvel...].
    input_map: matrix mapping the controller's input u to the actuator controls (ctrl = input_map @ u).
    disturbance: None or (body name, max |force| per axis as a 3-vector); a force uniform in the
      box is drawn every ``hold`` plant steps and applied through xfrc_applied.
    """

    def __init__(self, xml: str, readouts, input_map, disturbance=None, hold: int = 1, seed: int = 0):
        try:
            import mujoco
        except ImportError:
            raise MissingDependencyError("MujocoPlant needs MuJoCo: pip install 'casadi_rmpc[mujoco]'") from None

        self._mj = mujoco
        self.model = mujoco.MjModel.from_xml_path(str(xml)) if str(xml).endswith(".xml") else \
            mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        self._qpos, self._qvel = [], []
        for name in readouts:
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                raise InvalidArgumentError(f"readouts: no joint named {name!r} in the model")
            self._qpos.append(int(self.model.jnt_qposadr[jid]))
            self._qvel.append(int(self.model.jnt_dofadr[jid]))
        self._qpos, self._qvel = np.array(self._qpos, int), np.array(self._qvel, int)
        w = mujoco.mjtWarning
        self._warnings = np.array([int(k) for k in (w.mjWARN_BADQACC, w.mjWARN_BADQPOS, w.mjWARN_BADQVEL,
                                                    w.mjWARN_BADCTRL)])
        self.input_map = as_matrix(input_map, "input_map", rows=self.model.nu)
        self.nx = 2 * len(readouts)
        self.rng = as_rng(seed)
        self.hold = int(hold)
        self._k = 0
        self._body, self._fmax = None, None
        #: switch the random disturbance force off (e.g. to identify the model) and on again
        self.disturbance_enabled = True
        if disturbance is not None:
            body, fmax = disturbance
            bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
            if bid < 0:
                raise InvalidArgumentError(f"disturbance: no body named {body!r} in the model")
            self._body, self._fmax = bid, as_vector(fmax, "disturbance force bound", 3)

    def joint_state(self) -> np.ndarray:
        """The readout joints' positions and velocities, [qpos..., qvel...]."""
        return np.concatenate([self.data.qpos[self._qpos], self.data.qvel[self._qvel]])

    def state(self) -> np.ndarray:
        """The plant's state: the readout joints' positions and velocities (subclasses map them)."""
        return self.joint_state()

    def reset(self, x0) -> np.ndarray:
        """Reset MuJoCo's data and set the readout joints to x0."""
        return self.reset_joints(x0)

    def reset_joints(self, x0) -> np.ndarray:
        """Reset MuJoCo's data and set the readout joints' [qpos..., qvel...] to x0."""
        x0 = as_vector(x0, "x0", 2 * len(self._qpos))
        self._mj.mj_resetData(self.model, self.data)
        n = len(self._qpos)
        self.data.qpos[self._qpos] = x0[:n]
        self.data.qvel[self._qvel] = x0[n:]
        self._mj.mj_forward(self.model, self.data)
        self._k = 0
        return self.state()

    def step(self, u) -> np.ndarray:
        """One MuJoCo step under ctrl = input_map @ u (plus the disturbance force); PlantError if unstable."""
        self.advance(u)
        return self.state()

    def advance(self, u) -> None:
        """``step`` without computing the state (for inner loops that read only what they need)."""
        u = np.atleast_1d(np.asarray(u, float))
        if self._body is not None and self._k % self.hold == 0:
            force = self.rng.uniform(-self._fmax, self._fmax)  # drawn even when off: same random stream
            self.data.xfrc_applied[self._body, :3] = force if self.disturbance_enabled else 0.0
        self.data.ctrl[:] = self.input_map @ u
        self._mj.mj_step(self.model, self.data)
        self._k += 1
        unstable = self.data.warning.number[self._warnings].any()
        if unstable or not math.isfinite(self.data.qpos.sum() + self.data.qvel.sum()):  # one NaN poisons the sum
            raise PlantError(f"MuJoCo simulation unstable at step {self._k} (qpos {self.data.qpos})")
