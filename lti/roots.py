"""Scalar root finding and maximization on a bracket, without scipy.optimize.

:func:`find_root` is Brent's method for a zero, :func:`golden_max` golden-section search for a
maximum.  The tuner's analysis (:mod:`mmtool.lti.bandwidth`, :mod:`mmtool.tuning.margins`)
needs only these two, and importing :mod:`scipy.optimize` for them costs a command like
``mmtool tune`` a third of a second of its start-up.

References
----------
R. P. Brent, "Algorithms for Minimization without Derivatives", Prentice-Hall, 1973, ch. 4
(the zero finder: inverse quadratic interpolation and secant steps, safeguarded by bisection).
J. Kiefer, "Sequential minimax search for a maximum", Proc. AMS 4, 502-506, 1953 (golden section).
"""

from __future__ import annotations

import math
from typing import Callable

from ..errors import DataError

__all__ = ["find_root", "golden_max"]

_EPS = 2.220446049250313e-16


def find_root(f: Callable[[float], float], a: float, b: float, *, xtol: float,
              rtol: float = 4 * _EPS, max_iter: int = 200) -> float:
    """A zero of ``f`` in ``[a, b]``, where ``f(a)`` and ``f(b)`` have opposite signs (Brent's method).

    Parameters
    ----------
    f : callable
        Continuous function of one variable.
    a, b : float
        Bracket ends.
    xtol, rtol : float, keyword-only
        The zero is located to within ``xtol + rtol |x|`` (absolute, relative).
    max_iter : int, keyword-only
        Most evaluations of ``f``.

    Raises
    ------
    DataError
        ``f(a)`` and ``f(b)`` have the same sign (no bracket).
    """
    fa, fb = float(f(a)), float(f(b))
    if fa == 0.0:
        return a
    if fb == 0.0:
        return b
    if (fa > 0) == (fb > 0):
        raise DataError(f"find_root: f({a:g}) = {fa:g} and f({b:g}) = {fb:g} have the same sign; "
                        f"give a bracket where f changes sign")
    c, fc = a, fa
    d = e = b - a
    for _ in range(max_iter):
        if (fb > 0) == (fc > 0):  # keep the zero between b and c
            c, fc = a, fa
            d = e = b - a
        if abs(fc) < abs(fb):  # b is the best estimate
            a, b, c = b, c, b
            fa, fb, fc = fb, fc, fb
        tol = 2.0 * rtol * abs(b) + 0.5 * xtol
        m = 0.5 * (c - b)
        if abs(m) <= tol or fb == 0.0:
            return b
        if abs(e) < tol or abs(fa) <= abs(fb):
            d = e = m  # bisection
        else:
            s = fb / fa
            if a == c:  # secant
                p, q = 2.0 * m * s, 1.0 - s
            else:  # inverse quadratic interpolation through (a, fa), (b, fb), (c, fc)
                q, r = fa / fc, fb / fc
                p = s * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0:
                q = -q
            else:
                p = -p
            if 2.0 * p < min(3.0 * m * q - abs(tol * q), abs(e * q)):
                e, d = d, p / q  # the interpolation step is accepted
            else:
                d = e = m
        a, fa = b, fb
        b = b + d if abs(d) > tol else b + math.copysign(tol, m)
        fb = float(f(b))
    return b


def golden_max(f: Callable[[float], float], a: float, b: float, *, xtol: float) -> tuple[float, float]:
    """``(x, f(x))`` at the maximum of a unimodal ``f`` on ``[a, b]``, by golden-section search
    until the bracket is narrower than ``xtol``."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = b - g * (b - a), a + g * (b - a)
    f1, f2 = float(f(x1)), float(f(x2))
    while b - a > xtol:
        if f1 >= f2:
            b, x2, f2 = x2, x1, f1
            x1 = b - g * (b - a)
            f1 = float(f(x1))
        else:
            a, x1, f1 = x1, x2, f2
            x2 = a + g * (b - a)
            f2 = float(f(x2))
    return (x1, f1) if f1 >= f2 else (x2, f2)
