"""``atan2`` and ``tanh`` for the compiled kernels, to double precision at a fraction of libm's cost.

This machine's libm (through numba) takes about 36 ns per ``atan2`` and 33 ns per ``tanh``, against
5 ns per ``exp``; the wing model calls ``atan2`` in each of the 17 force evaluations of a control step,
and the observation and reward call ``tanh`` 15 times per vehicle and step, which made them most of
the batched task's time. These are the Cephes approximations (S. L. Moshier, *Methods and Programs
for Mathematical Functions*, 1989: ``atan.c``, ``tanh.c``): a range reduction and a rational function,
within a few units in the last place of the correctly rounded result (``tests/test_sim_fastmath.py``
checks them against :mod:`math`). They inline into the caller (numba ``inline="always"``).
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["atan2", "tanh"]

_T3P8 = 2.41421356237309504880  # tan(3 pi / 8)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)
_AP0 = -8.750608600031904122785e-1
_AP1 = -1.615753718733365076637e1
_AP2 = -7.500855792314704667340e1
_AP3 = -1.228866684490136173410e2
_AP4 = -6.485021904942025371773e1
_AQ0 = 2.485846490142306297962e1
_AQ1 = 1.650270098316988542046e2
_AQ2 = 4.328810604912902668951e2
_AQ3 = 4.853903996359136964868e2
_AQ4 = 1.945506571482613964425e2

_TP0 = -9.64399179425052238628e-1
_TP1 = -9.92877231001918586564e1
_TP2 = -1.61468768441708447952e3
_TQ0 = 1.12811678491632931402e2
_TQ1 = 2.23548839060100448583e3
_TQ2 = 4.84406305325125486048e3


@nb.njit(inline="always", cache=True)
def _atan_pos(x):
    """atan(x) for x >= 0."""
    if x > _T3P8:
        y0 = 0.5 * math.pi
        extra = _MOREBITS
        x = -1.0 / x
    elif x <= 0.66:
        y0 = 0.0
        extra = 0.0
    else:
        y0 = 0.25 * math.pi
        extra = 0.5 * _MOREBITS
        x = (x - 1.0) / (x + 1.0)
    z = x * x
    p = (((_AP0 * z + _AP1) * z + _AP2) * z + _AP3) * z + _AP4
    q = ((((z + _AQ0) * z + _AQ1) * z + _AQ2) * z + _AQ3) * z + _AQ4
    return y0 + (x * (z * p / q) + x + extra)


@nb.njit(inline="always", cache=True)
def atan2(y, x):
    """The angle of (x, y) in [-pi, pi], as :func:`math.atan2` (finite arguments)."""
    if x == 0.0:
        if y > 0.0:
            return 0.5 * math.pi
        if y < 0.0:
            return -0.5 * math.pi
        return 0.0
    a = _atan_pos(abs(y) / abs(x))
    if x < 0.0:
        a = math.pi - a
    return a if y >= 0.0 else -a


@nb.njit(inline="always", cache=True)
def tanh(x):
    """Hyperbolic tangent, as :func:`math.tanh` (finite argument)."""
    ax = abs(x)
    if ax >= 0.625:
        if ax > 40.0:
            t = 1.0
        else:
            t = 1.0 - 2.0 / (math.exp(2.0 * ax) + 1.0)
        return t if x > 0.0 else -t
    z = x * x
    p = (_TP0 * z + _TP1) * z + _TP2
    q = ((z + _TQ0) * z + _TQ1) * z + _TQ2
    return x + x * (z * p / q)
