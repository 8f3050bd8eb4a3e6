"""mmtool.lti.lfilter against scipy.signal.lfilter (identical to the bit) and the FFT helpers."""

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from mmtool.errors import OptionError
from mmtool.lti.lfilter import lfilter
from mmtool.sysid.fft import fast_len


@pytest.mark.parametrize("order", [0, 1, 2, 3, 6])
def test_identical_to_scipy(order):
    rng = np.random.default_rng(order)
    for _ in range(10):
        a = np.poly(rng.uniform(-0.95, 0.95, order)) * rng.uniform(0.5, 2.0)  # a[0] != 1 too
        b = rng.standard_normal(order + 1)
        x = rng.standard_normal(5000)
        assert np.array_equal(lfilter(b, a, x), scipy.signal.lfilter(b, a, x))
        if order:
            zi = rng.standard_normal(order)
            y1, z1 = lfilter(b, a, x, zi=zi)
            y2, z2 = scipy.signal.lfilter(b, a, x, zi=zi)
            assert np.array_equal(y1, y2) and np.array_equal(z1, z2)


def test_unequal_lengths_strided_input_and_errors():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(3001)[::-1]
    for b, a in (([1.0], [1.0, -0.9, 0.2]), ([0.5, 0.1, 0.3, 0.2], [2.0, -0.3])):
        assert np.array_equal(lfilter(b, a, x), scipy.signal.lfilter(b, a, x))
    with pytest.raises(OptionError, match="a\\[0\\]"):
        lfilter([1.0], [0.0, 1.0], x)
    assert lfilter([1.0], [1.0, 0.5], np.zeros(0)).size == 0


def test_fast_len_is_scipys_real_fast_length():
    assert [fast_len(n) for n in range(1, 3000)] == [scipy.fft.next_fast_len(n, real=True) for n in range(1, 3000)]
