"""mmtool.lti.lfilter against scipy.signal.lfilter (identical to the bit) and the FFT helpers."""

import numpy as np
import pytest
import scipy.fft
import scipy.signal

from mmtool.errors import OptionError
from mmtool.lti.lfilter import lfilter, lfilter_sections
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


def test_sections_are_lfilter_of_each_section_to_the_bit():
    """The interleaved pass gives each row exactly what lfilter gives that section alone:
    orders 0-2 mixed, a[0] != 1 (also negative), numerators shorter than denominators."""
    rng = np.random.default_rng(7)
    x = rng.standard_normal(4001)[::-1]  # strided input too
    bs, as_ = [], []
    for order in (2, 1, 0, 2, 2, 1):
        a = np.poly(rng.uniform(-0.95, 0.95, order)) * rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 2.0)
        bs.append(rng.standard_normal(rng.integers(1, order + 2)))
        as_.append(a)
    Y = lfilter_sections(bs, as_, x)
    assert Y.shape == (len(bs), x.size)
    for row, b, a in zip(Y, bs, as_):
        assert np.array_equal(row, lfilter(b, a, x))
        assert np.array_equal(row, scipy.signal.lfilter(b, a, x))
    assert lfilter_sections([], [], x).shape == (0, x.size)


@pytest.mark.parametrize("bs, as_, x, match", [
    ([[1.0]], [[1.0, 0.5]] * 2, np.ones(5), "1 numerators for 2 denominators"),
    ([[1.0]], [[1.0, 0.5, 0.1, 0.2]], np.ones(5), "at most 3 coefficients"),
    ([[1.0]], [[0.0, 0.5]], np.ones(5), "a\\[0\\] must be non-zero"),
    ([[1.0]], [[1.0, 0.5]], np.ones((2, 5)), "x must be 1-D"),
], ids=["count-mismatch", "order-3", "a0-zero", "x-2d"])
def test_sections_errors(bs, as_, x, match):
    with pytest.raises(OptionError, match=match):
        lfilter_sections(bs, as_, x)


def test_fast_len_is_scipys_real_fast_length():
    assert [fast_len(n) for n in range(1, 3000)] == [scipy.fft.next_fast_len(n, real=True) for n in range(1, 3000)]
