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
