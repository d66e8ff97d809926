"""MujocoPlant: readouts, input map, bounded disturbance forces, instability as a PlantError."""

import numpy as np
import pytest

pytest.importorskip("mujoco")

from casadi_rmpc.errors import (
    InvalidArgumentError,  # noqa: E402
    PlantError,  # noqa: E402
)
from casadi_rmpc.plants import MujocoPlant  # noqa: E402
from casadi_rmpc.plants.mujoco_plant import asset_path  # noqa: E402

ASSET = asset_path("block_rail.xml")


def test_block_is_a_double_integrator():
    plant = MujocoPlant(ASSET, ["slide"], [[2.0]])
    assert plant.dt == pytest.approx(0.01) and plant.nx == 2
    x = plant.reset([1.0, 0.5])
    np.testing.assert_allclose(x, [1.0, 0.5])
    x = plant.step([1.0])  # force 2 N on 1 kg for 10 ms, semi-implicit Euler
    np.testing.assert_allclose(x, [1.0 + 0.01 * (0.5 + 0.02), 0.5 + 0.02], atol=1e-12)


def test_disturbance_force_is_bounded_and_resampled_every_hold_steps():
    plant = MujocoPlant(ASSET, ["slide"], [[1.0]], disturbance=("block", [1.0, 0.0, 0.0]), hold=5, seed=3)
    plant.reset([0.0, 0.0])
    forces = []
    for _ in range(20):
        plant.step([0.0])
        forces.append(plant.data.xfrc_applied[1, 0])
    forces = np.array(forces)
    assert np.all(np.abs(forces) <= 1.0)
    assert len(np.unique(forces)) == 4  # one draw per 5 steps


def test_instability_raises_plant_error():
    plant = MujocoPlant(ASSET, ["slide"], [[1.0]])
    plant.reset([0.0, 0.0])
    with pytest.raises(PlantError, match="unstable"):
        for _ in range(5):
            plant.step([np.inf])


def test_bad_names():
    with pytest.raises(InvalidArgumentError, match="readouts"):
        MujocoPlant(ASSET, ["nope"], [[1.0]])
    with pytest.raises(InvalidArgumentError, match="disturbance"):
        MujocoPlant(ASSET, ["slide"], [[1.0]], disturbance=("ghost", [1, 0, 0]))
