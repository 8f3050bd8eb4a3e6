"""``lfilter``: the difference equation ``a[0] y[k] + a[1] y[k-1] + ... = b[0] x[k] + ...``
of :func:`scipy.signal.lfilter` for one real sequence, compiled (numba).

The same direct form II transposed with the same operations in the same order as
SciPy's, so the results are identical to the bit (``tests/test_lfilter.py``):

    y[k]      = z[0] + (b[0] / a[0]) x[k]
    z[i]      = z[i+1] + x[k] (b[i+1] / a[0]) - y[k] (a[i+1] / a[0])
    z[n-1]    = x[k] (b[n] / a[0]) - y[k] (a[n] / a[0])

It exists so that the identification does not import :mod:`scipy.signal`, whose import
costs about a second (``docs/identification.md``, section on speed); the kernel is
compiled on first use and cached on disk.
"""

from __future__ import annotations

import numpy as np

from ..errors import OptionError

__all__ = ["lfilter", "lfilter_sections"]

_COMPILED: dict = {}


def compiled(fn):
    """``fn`` compiled by numba once per process (``nogil``; cached on disk; no fast-math, so
    no fused multiply-add: the operations as written, to the bit)."""
    k = _COMPILED.get(fn)
    if k is None:
        import numba

        k = _COMPILED[fn] = numba.njit(cache=True, nogil=True)(fn)
    return k


def _df2t(b, a, x, z, y):
    n = b.shape[0] - 1
    a0 = a[0]
    bn = b / a0  # the quotients once, not per sample: the same values, so the same bits
    an = a / a0
    # orders 1 and 2 (every section of a modal bank, mmtool.sysid.simulate): the same operations
    # with the state in local variables (registers) instead of the array, about 1.6x faster
    if n == 2:
        z0, z1 = z[0], z[1]
        b0, b1, b2, a1, a2 = bn[0], bn[1], bn[2], an[1], an[2]
        for k in range(x.shape[0]):
            xk = x[k]
            yk = z0 + b0 * xk
            z0 = z1 + xk * b1 - yk * a1
            z1 = xk * b2 - yk * a2
            y[k] = yk
        z[0] = z0
        z[1] = z1
        return
    if n == 1:
        z0 = z[0]
        b0, b1, a1 = bn[0], bn[1], an[1]
        for k in range(x.shape[0]):
            xk = x[k]
            yk = z0 + b0 * xk
            z0 = xk * b1 - yk * a1
            y[k] = yk
        z[0] = z0
        return
    for k in range(x.shape[0]):
        xk = x[k]
        if n > 0:
            yk = z[0] + bn[0] * xk
            for i in range(n - 1):
                z[i] = z[i + 1] + xk * bn[i + 1] - yk * an[i + 1]
            z[n - 1] = xk * bn[n] - yk * an[n]
        else:
            yk = xk * bn[0]
        y[k] = yk


def lfilter(b, a, x, zi=None):
    """Filter the 1-D sequence ``x`` with ``b(z^-1) / a(z^-1)`` (as :func:`scipy.signal.lfilter`).

    Parameters
    ----------
    b, a : array_like
        Numerator and denominator coefficients in powers of ``z^-1`` (``a[0] != 0``; the
        shorter is padded with zeros).
    x : array_like, shape (N,)
        Input samples.
    zi : array_like, optional
        Initial state, ``max(len(a), len(b)) - 1`` values.

    Returns
    -------
    y : ndarray, shape (N,)
        Output; with ``zi`` the tuple ``(y, zf)``, ``zf`` the final state.
    """
    b, a = _coefficients(b, a, "lfilter")
    m = b.size
    x = _samples(x, "lfilter")
    z = np.zeros(m - 1) if zi is None else np.array(zi, dtype=float).reshape(m - 1)
    y = np.empty_like(x)
    compiled(_df2t)(b, a, x, z, y)
    return y if zi is None else (y, z)


def _coefficients(b, a, what: str, max_size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``b``, ``a`` as float arrays padded with zeros to the same length, validated."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    m = max(a.size, b.size)
    if b.ndim != 1 or a.ndim != 1 or b.size == 0 or a.size == 0:
        raise OptionError(f"{what}: b and a must be non-empty 1-D coefficient sequences")
    if max_size is not None and m > max_size:
        raise OptionError(f"{what}: each b and a must have at most {max_size} coefficients (order <= "
                          f"{max_size - 1}), got {m}")
    if a[0] == 0.0:
        raise OptionError(f"{what}: a[0] must be non-zero (it normalizes the difference equation)")
    if a.size < m:
        a = np.concatenate([a, np.zeros(m - a.size)])
    if b.size < m:
        b = np.concatenate([b, np.zeros(m - b.size)])
    return b, a


def _samples(x, what: str) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=float)
    if x.ndim != 1:
        raise OptionError(f"{what}: x must be 1-D, got shape {x.shape}")
    return x


def _df2t_sections(bn, an, order, x, y):
    """:func:`_df2t` of several filters of order <= 2 on the same input, interleaved sample by
    sample (independent recursions: their latencies overlap); ``bn``, ``an`` (S, 3) already
    divided by ``a[0]``, ``order`` (S,) each filter's order.  Per filter the operations of
    :func:`_df2t` in its order, so the same bits."""
    S = bn.shape[0]
    z0 = np.zeros(S)
    z1 = np.zeros(S)
    for k in range(x.shape[0]):
        xk = x[k]
        for s in range(S):
            if order[s] == 2:
                yk = z0[s] + bn[s, 0] * xk
                z0[s] = z1[s] + xk * bn[s, 1] - yk * an[s, 1]
                z1[s] = xk * bn[s, 2] - yk * an[s, 2]
            elif order[s] == 1:
                yk = z0[s] + bn[s, 0] * xk
                z0[s] = xk * bn[s, 1] - yk * an[s, 1]
            else:
                yk = xk * bn[s, 0]
            y[s, k] = yk


def lfilter_sections(bs, as_, x, *, out: np.ndarray | None = None) -> np.ndarray:
    """Several filters of order <= 2 (e.g. the sections of a parallel form) on one input:
    row ``s`` is ``lfilter(bs[s], as_[s], x)`` to the bit, computed in one compiled pass.

    Parameters
    ----------
    bs, as_ : sequence of array_like
        Numerator and denominator of each filter (``as_[s][0] != 0``, at most 3 coefficients).
    x : array_like, shape (N,)
        Input samples.
    out : ndarray, shape (S, N), optional
        C-contiguous float array to write the outputs into (default: a new one).

    Returns
    -------
    ndarray, shape (S, N)
    """
    if len(bs) != len(as_):
        raise OptionError(f"lfilter_sections: {len(bs)} numerators for {len(as_)} denominators")
    S = len(bs)
    bn, an = np.zeros((S, 3)), np.zeros((S, 3))
    order = np.zeros(S, dtype=np.int64)
    for i, (b, a) in enumerate(zip(bs, as_)):
        b, a = _coefficients(b, a, "lfilter_sections", max_size=3)
        bn[i, :b.size] = b / a[0]  # as _df2t: the padded coefficients divided (0 / a0 keeps its sign)
        an[i, :a.size] = a / a[0]
        order[i] = a.size - 1
    x = _samples(x, "lfilter_sections")
    if out is None:
        out = np.empty((S, x.size))
    elif out.shape != (S, x.size) or out.dtype != float or not out.flags.c_contiguous:
        raise OptionError(f"lfilter_sections: out must be a C-contiguous float array of shape {(S, x.size)}, "
                          f"got {out.dtype} {out.shape}")
    compiled(_df2t_sections)(bn, an, order, x, out)
    return out
