"""The compiled PCG64 stream: numpy's words, and the generator left where numpy leaves it."""

import numpy as np
import pytest

from tactbench.sensor.pcg64 import random_raw


@pytest.mark.parametrize("seed,n,drawn", [(0, 57600, 0), (1, 7, 3), (5, 1, 0), (7, 4, 1),
                                          (9, 5, 2), (3, 0, 0), (11, 6, 5), (2**40, 1001, 9)])
def test_words_and_state_match_numpy(seed, n, drawn):
    ours, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
    for g in (ours, theirs):  # a used generator: raw words and a buffered 32-bit half word
        g.bit_generator.random_raw(drawn)
        g.integers(0, 2**32, dtype=np.uint32)
    np.testing.assert_array_equal(random_raw(ours, n), theirs.bit_generator.random_raw(n))
    assert ours.bit_generator.state == theirs.bit_generator.state
    assert ours.random() == theirs.random()


def test_other_bit_generators_use_numpy():
    ours, theirs = (np.random.Generator(np.random.Philox(4)) for _ in range(2))
    np.testing.assert_array_equal(random_raw(ours, 9), theirs.bit_generator.random_raw(9))
    assert ours.random() == theirs.random()
