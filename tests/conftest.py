import os

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("CASADI_RMPC_FAST", "1")


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)
