"""Real FFTs for the correlations of the identification: :func:`numpy.fft.rfft` /
:func:`numpy.fft.irfft` and :func:`fast_len`, a 5-smooth transform length.

numpy's FFT is loaded with numpy; :mod:`scipy.fft` would add its import to every
identification (``docs/identification.md``, section on speed).
"""

from __future__ import annotations

from numpy.fft import irfft, rfft

__all__ = ["fast_len", "rfft", "irfft"]


def fast_len(n: int) -> int:
    """The smallest ``2^a 3^b 5^c >= n`` (a length the FFT handles fast), for ``n >= 1``."""
    n = max(1, int(n))
    best = 1 << (n - 1).bit_length()  # the power of two
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            m = p35
            while m < n:
                m *= 2
            best = min(best, m)
            p35 *= 3
        p5 *= 5
    return best
