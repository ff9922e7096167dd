"""``assert_identical``: the bit-for-bit comparison of the compiled kernels' tests."""

from __future__ import annotations

import numpy as np


def assert_identical(actual, expected):
    """Same shape, NaN at the same places and every other value with the same bits (so -0.0 differs from 0.0)."""
    actual, expected = np.asarray(actual, dtype=np.float64), np.asarray(expected, dtype=np.float64)
    assert actual.shape == expected.shape
    nan = np.isnan(expected)
    np.testing.assert_array_equal(np.isnan(actual), nan)
    np.testing.assert_array_equal(actual[~nan].view(np.uint64), expected[~nan].view(np.uint64))
