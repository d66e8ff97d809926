"""The seed rule of every campaign (experiments.seeds)."""

import numpy as np
import pytest


def test_the_seed_rule_derives_independent_named_streams():
    """experiments.seeds: stream(seed) is default_rng(seed); keys (ints, names, nested run keys)
    give reproducible, distinct streams; a bad key is a typed error."""
    from casadi_rmpc.errors import InvalidArgumentError
    from casadi_rmpc.experiments.seeds import key, seed_sequence, stream

    assert stream(5).random() == np.random.default_rng(5).random()
    assert stream(0, "disturbance", 3).random() == stream(0, "disturbance", 3).random()
    assert stream((0, 7), 2).random() == stream(0, 7, 2).random()  # a run key passed down is flattened
    draws = {stream(0, *k).random() for k in [(), (1,), (2,), ("a",), ("b",), (1, 2), (2, 1)]}
    assert len(draws) == 7
    assert key("disturbance") == 4007638786  # CRC-32 of the name: the same on every machine
    assert seed_sequence(0, "x").entropy == [0, key("x")]
    for bad in (-1, 1.5, None, True):
        with pytest.raises(InvalidArgumentError):
            stream(0, bad)


def test_clustered_interval_widens_for_correlated_steps():
    """Runs of perfectly correlated steps (all violate or none) carry one trial's information each:
    the run-clustered interval is as wide as that; for independent steps it matches Wilson's."""
    from casadi_rmpc.experiments.montecarlo import clustered_interval, wilson_interval

    rng = np.random.default_rng(0)
    runs, T = 400, 50
    independent = rng.random((runs, T)) < 0.1
    lo, hi = clustered_interval(independent.sum(axis=1), T)
    wlo, whi = wilson_interval(int(independent.sum()), runs * T)
    assert abs((hi - lo) - (whi - wlo)) < 0.2 * (whi - wlo) and lo < 0.1 < hi
    correlated = np.repeat(rng.random((runs, 1)) < 0.1, T, axis=1)
    clo, chi = clustered_interval(correlated.sum(axis=1), T)
    assert chi - clo > 4 * (whi - wlo)
    assert clustered_interval([3], T) == (0.0, 1.0)
