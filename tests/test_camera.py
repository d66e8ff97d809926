"""The simulated camera of §9.3.3: noise model (9.15), its support, frame timing."""

import numpy as np
import pytest

from casadi_rmpc.errors import InvalidArgumentError
from casadi_rmpc.plants import Camera


def test_noise_is_the_truncated_normal_of_9_15():
    cam = Camera([0.01, 0.02], mu=[0.001, -0.002], seed=0)
    Z = cam.static_samples(50_000, position=[0.3, 0.2])
    lo, hi = cam.support
    assert np.all(Z >= lo) and np.all(Z <= hi)
    assert np.allclose(Z.mean(axis=0), [0.001, -0.002], atol=3e-4)
    assert np.allclose(Z.std(axis=0), 0.9866 * np.array([0.01, 0.02]), rtol=0.02)  # truncation at 3σ


def test_frames_at_60fps_read_at_100hz():
    cam = Camera([0.01, 0.01], seed=1)
    reads = [cam.measure(k * 0.01, [k * 0.01, 0.0]) for k in range(61)]
    changes = sum(not np.array_equal(a, b) for a, b in zip(reads, reads[1:]))
    assert changes == 36  # frames 0..36 within 0.6 s: a new one at 36 of the 60 later reads
    cam.reset()
    first = cam.measure(0.0, [0.0, 0.0])
    assert np.array_equal(cam.measure(0.01, [9.0, 9.0]), first)  # still frame 0: the stale position
    assert not np.array_equal(cam.measure(0.02, [9.0, 9.0]), first)  # frame 1 (t = 1/60) sees it


def test_bad_camera_arguments():
    with pytest.raises(InvalidArgumentError):
        Camera([0.0, 0.01])
    with pytest.raises(InvalidArgumentError):
        Camera([0.01], rate_hz=0.0)
