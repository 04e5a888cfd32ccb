"""The policy header's own tanh: a piecewise quartic table, no division, no libm call.

newlib's ``tanhf`` (with ``expm1f``) dominated the Cortex-M7 cost of the exported policy;
this replaces it in ``st3m_policy.h``. For ``a = |x|``:

* ``a < 1/8``: the odd series ``x + x^3 (-1/3 + x^2 (2/15 - 17/315 x^2))`` (truncation
  < 2e-10; the leading ``x`` is exact, which keeps the result monotone where
  ``tanh x ~ x`` and one output ulp is one input step);
* ``1/8 <= a < 9``: interval ``i = floor(8 a)`` (width ``H = 1/8``),
  ``t = a - i/8`` (exact in float32) and ``p = c0 + t (c1 + t (c2 + t (c3 + t c4)))``
  with the interval's five float32 coefficients (a 72 x 5 ``static const`` table,
  row 0 unused);
* ``a >= 9``: exactly 1 (``1 - tanh(9) = 3.0e-8``, below half an ulp of 1);
* the sign of ``x`` is put back last, so the function is exactly odd;
  NaN stays NaN.

Fit (:func:`fit_table`): per interval, the polynomial that interpolates ``tanh`` at both
ends and is least-squares on 64 Chebyshev nodes between them (near-minimax), rounded to
float32; from ``x = 6.5`` up a straight line (its error there is < 4e-8 and a line with a
non-negative slope cannot wobble across a rounding boundary); then, where the end of one
interval evaluates above the start of the next, the next start is raised to it and its
slope lowered so its own end does not move. The result is frozen in :data:`TABLE_HEX`
so every machine writes the same header.

Verified by ``tests/test_export_tanh.py`` over every float32 in [0, 9.5], compiled from
the generated C with ``a*b + c`` and with ``fmaf`` (what the Cortex-M7 build uses):
max abs error vs ``tanh`` in double :data:`MAX_ABS_ERROR` (about 1.4 ulp of values
near 1), monotone non-decreasing, ``|y| <= 1`` and exactly 1 from 9 up.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from st3m.export.c_literal import c_float

__all__ = ["H", "N_INTERVALS", "DEGREE", "SATURATE_AT", "LINEAR_FROM", "MAX_ABS_ERROR",
           "TABLE_HEX", "table", "fit_table", "render_tanh_c", "evaluate"]  # fmt: skip

H = 0.125  # interval width
N_INTERVALS = 72  # covers [0, 9)
DEGREE = 4
SATURATE_AT = 9.0  # |x| >= this -> exactly +-1
LINEAR_FROM = 6.5  # intervals starting here or above are straight lines
MAX_ABS_ERROR = 8.5e-8  # measured over every float32 in [0, 9.5], both evaluation orders
_NODES = 64
# |x| < 1/8: tanh x = x + x^3 (-1/3 + x^2 (2/15 - 17/315 x^2)) + O(x^9), truncation < 2e-10
_S1, _S2, _S3 = np.float32(-1.0 / 3.0), np.float32(2.0 / 15.0), np.float32(-17.0 / 315.0)

# fit_table(), frozen (float32 bit patterns, row-major [interval][c0..c4]).
TABLE_HEX = """
    00000000 00000000 00000000 00000000 00000000 3dfeacc9 3f7c0a73 bdfa713f bea1fe79 3de6ffc0
    3e7acbf5 3f70a4c1 be6badd1 be847780 3e2172ec 3eb77a9f 3f5f1fdf be9feb03 be36e508 3e2dae70
    3eec9a9f 3f4954b1 beba1b54 bdbe321a 3e1ce999 3f0dfa3f 3f314275 bec4a917 bc8175ea 3df49b19
    3f22991f 3f18b9ed bec20dc5 3d33fa45 3da3a327 3f343328 3f012816 beb5de13 3dab505a 3d31a452
    3f42f7d6 3ed706fa bea3caf7 3dd702d6 3c6d4efe 3f4f2e5b 3eb0a812 be8efccd 3de5236f bbb5fcd6
    3f59291e 3e8f9293 be739a1b 3ddedf73 bc90a0a3 3f613c53 3e6753aa be4b8961 3dcc6035 bcc18d46
    3f67b7cc 3e390b2a be277e30 3db3e8f1 bccfe6cf 3f6ce37d 3e132f16 be083140 3d99c3da bcc8e3bc
    3f70fdfd 3de91646 bddb6905 3d8093c5 bcb65340 3f743c4f 3db7e7c7 bdaf70b5 3d538602 bc9ed24e
    3f76ca83 3d90b155 bd8b7962 3d2bd442 bc867696 3f78cca7 3d632d78 bd5cc348 3d0a418b bc5f1186
    3f7a5feb 3d320832 bd2e1923 3cdcdb53 bc364409 3f7b9bbb 3d0b53ee bd08eb53 3caf6825 bc1342e7
    3f7c92c1 3cd9d7d6 bcd6e582 3c8ab37a bbebf27f 3f7d53ca 3caa28ea bca85bbb 3c5a9c22 bbbbcdd8
    3f7dea85 3c84d3c1 bc83b9ca 3c2bd346 bb94bf2c 3f7e6027 3c4f41cc bc4dead7 3c06c708 bb6abb03
    3f7ebbe9 3c21a512 bc20d1d9 3bd3199d bb38aabd 3f7f0376 3bfc0dc9 bbfb0ab6 3ba51e24 bb10f3d4
    3f7f3b3d 3bc47797 bbc3d85d 3b81070f bae328d1 3f7f66b6 3b991c46 bb98ba20 3b498045 bab1c0aa
    3f7f8896 3b6e9bc6 bb6e2253 3b1d3fef ba8af1f1 3f7fa2fb 3b39e745 bb399bc6 3af55268 ba590ae3
    3f7fb78c 3b10d3c2 bb10a48c 3abf4b1b ba296911 3f7fc791 3ae1a362 bae167eb 3a951f7d ba042a8e
    3f7fd40c 3aafc2bd baaf9cf7 3a6872d2 b9ce2407 3f7fddc4 3a88e723 ba88cee7 3a352309 b9a0b627
    3f7fe556 3a5543c8 ba552453 3a0d223a b97a8797 3f7feb3c 3a261b10 ba260661 39dbe870 b9433cb6
    3f7fefd4 3a015f51 ba015186 39ab4fce b918205a 3f7ff368 39c94584 b9c972d7 39857246 b8ed0b3e
    3f7ff631 399cf3aa b99ce6d2 394fe41d b8b8aa62 3f7ff85c 397479fb b974680b 3921ed44 b88fd9f5
    3f7ffa0d 393e6744 b93e5a8d 38fc3e3a b8601aa5 3f7ffb5e 39144a0e b91440ea 38c4766e b82e8ea7
    3f7ffc64 38e6faaf b8e6ed5e 389903c1 b807f5db 3f7ffd30 38b3e395 b8b3d9c5 386e58e9 b7d3ca59
    3f7ffdd0 388c1959 b88c120c 3839a1ca b7a4f41a 3f7ffe4c 385a3856 b85a2d60 38109315 b7807901
    3f7ffead 3827f371 b829eb27 37e131d4 b7481e12 3f7ffef7 38045bc8 b804557a 37af6285 b71bdb45
    3f7fff32 37ce299d b7ce1ffb 3788977c b6f2c4b1 3f7fff60 379c8f5c b7a087f7 3754c1fb b6bd1251
    3f7fff83 377a16ca b77a0b69 3725b280 b693404c 3f7fff9f 3742c515 b742bc4d 37010bc9 b6655caf
    3f7fffb5 37000000 00000000 00000000 00000000 3f7fffc5 36d00000 00000000 00000000 00000000
    3f7fffd2 36a00000 00000000 00000000 00000000 3f7fffdc 36800000 00000000 00000000 00000000
    3f7fffe4 36400000 00000000 00000000 00000000 3f7fffea 36200000 00000000 00000000 00000000
    3f7fffef 36000000 00000000 00000000 00000000 3f7ffff3 35c00000 00000000 00000000 00000000
    3f7ffff6 35800000 00000000 00000000 00000000 3f7ffff8 35800000 00000000 00000000 00000000
    3f7ffffa 35000000 00000000 00000000 00000000 3f7ffffb 35000000 00000000 00000000 00000000
    3f7ffffc 35000000 00000000 00000000 00000000 3f7ffffd 35000000 00000000 00000000 00000000
    3f7ffffe 00000000 00000000 00000000 00000000 3f7ffffe 35000000 00000000 00000000 00000000
    3f7fffff 00000000 00000000 00000000 00000000 3f7fffff 00000000 00000000 00000000 00000000
    3f7fffff 00000000 00000000 00000000 00000000 3f7fffff 00000000 00000000 00000000 00000000
"""


def fit_table() -> np.ndarray:
    """(72, 5) float32: the coefficients, computed from scratch (see the module docstring)."""
    nodes = 0.5 * (1.0 - np.cos(np.pi * (np.arange(_NODES) + 0.5) / _NODES))
    out = np.zeros((N_INTERVALS, DEGREE + 1))
    for i in range(1, N_INTERVALS):  # row 0 unused: |x| < 1/8 is the odd series
        x0 = i * H
        t = nodes * H
        f0, f1 = np.tanh(x0), np.tanh(x0 + H)
        c = np.zeros(DEGREE + 1)
        c[0], c[1] = f0, (f1 - f0) / H
        if x0 < LINEAR_FROM:
            # p(t) = line + t (t - H) r(t): interpolates both ends, r by least squares
            basis = (t * (t - H))[:, None] * t[:, None] ** np.arange(DEGREE - 1)
            r = np.linalg.lstsq(basis, np.tanh(x0 + t) - (f0 + c[1] * t), rcond=None)[0]
            for k, rk in enumerate(r):
                c[k + 2] += rk
                c[k + 1] -= H * rk
        else:
            # a line between the float32-rounded ends, slope >= 0, never above the next start
            y0, y1 = np.float32(f0), np.float32(f1)
            c[0], c[1] = y0, max(0.0, (float(y1) - float(y0)) / H)
            while np.float32(c[0]) + np.float32(c[1]) * np.float32(H) > y1:
                c[1] = float(np.nextafter(np.float32(c[1]), np.float32(0)))
        out[i] = c
    tab = out.astype(np.float32)
    for i in range(2, N_INTERVALS):  # continuity after rounding: never step down at a boundary
        prev = np.arange(i * H - 2.0**-12, i * H, 2.0**-26).astype(np.float32)
        prev = prev[prev < i * H]
        top = max(float(evaluate(prev, tab, fma=f).max()) for f in (False, True))
        if tab[i, 0] < top:
            d = top - float(tab[i, 0])
            tab[i, 0] = np.float32(top)
            tab[i, 1] = np.float32(max(0.0, float(tab[i, 1]) - d / H))
    return tab


def table() -> np.ndarray:
    """(72, 5) float32: the frozen coefficients the header uses."""
    bits = np.array([int(h, 16) for h in TABLE_HEX.split()], np.uint32)
    return bits.view(np.float32).reshape(N_INTERVALS, DEGREE + 1)


def evaluate(x: np.ndarray, tab: np.ndarray | None = None, *, fma: bool = False) -> np.ndarray:
    """The C function emulated in numpy float32 (``fma=True``: each step rounded once).

    ``fma`` rounds ``p*t + c`` computed in double once to float32, which equals a true
    fused multiply-add except in double-rounding corner cases; the tests check the C.
    """
    tab = table() if tab is None else tab
    x = np.asarray(x, np.float32)
    a = np.abs(x)
    sat = ~(a < np.float32(SATURATE_AT))
    i = np.where(sat, 0, (np.where(sat, 0, a) * np.float32(1.0 / H))).astype(np.int32)
    t = np.where(sat, np.float32(0), a - i.astype(np.float32) * np.float32(H)).astype(np.float32)
    c = tab[i]
    s = (a * a).astype(np.float32)

    def mac(acc: Any, w: Any, v: Any) -> np.ndarray:
        acc, w, v = (np.asarray(z, np.float32) for z in (acc, w, v))
        if fma:
            return (acc.astype(np.float64) + w.astype(np.float64) * v.astype(np.float64)).astype(np.float32)
        return (acc + (w * v).astype(np.float32)).astype(np.float32)

    p = c[:, DEGREE]
    for j in range(DEGREE - 1, -1, -1):
        p = mac(c[:, j], p, t)
    small = mac(a, (a * s).astype(np.float32), mac(_S1, s, mac(_S2, s, np.full_like(s, _S3))))
    y = np.where(sat, np.float32(1.0), np.where(i == 0, small, p))
    y = np.where(np.isnan(x), x, y)
    return np.where(x < 0, -y, y).astype(np.float32)


def render_tanh_c(prefix: str, mac: str) -> str:
    """C99 for ``static inline float {prefix}tanh_(float x)`` and its table.

    ``mac`` is the name of a macro ``MAC(acc, w, x)`` = ``acc + w*x`` (fused or not).
    """
    rows = [", ".join(c_float(v) for v in row) for row in table()]
    body = ",\n    ".join("{" + r + "}" for r in rows)
    n, d1 = N_INTERVALS, DEGREE + 1
    return (
        f"/* tanh(x): piecewise quartic on {n} intervals of 1/8 over [0, 9), exactly +-1 from\n"
        f" * |x| >= 9, odd, monotone, NaN -> NaN; max abs error {MAX_ABS_ERROR:.2g} (every float32\n"
        " * checked, fused and unfused). st3m.export.tanh_approx documents the fit. */\n"
        f"static const float {prefix}tanh_c_[{n}][{d1}] = {{\n    {body}\n}};\n\n"
        f"static inline float {prefix}tanh_(float x);\n"
        f"static inline float {prefix}tanh_(float x)\n"
        "{\n"
        "    const float a = fabsf(x);\n"
        "    const float *c;\n"
        "    float t, p;\n"
        "    int i;\n"
        f"    if (!(a < {c_float(SATURATE_AT)})) {{\n"
        "        return a != a ? x : (x < 0.0f ? -1.0f : 1.0f); /* NaN stays NaN */\n"
        "    }\n"
        f"    i = (int)(a * {c_float(1.0 / H)}); /* 0 <= i < {n} */\n"
        "    if (i == 0) { /* |x| < 1/8: x + x^3 (-1/3 + x^2 (2/15 - 17/315 x^2)), odd as it stands */\n"
        "        const float s = x * x;\n"
        f"        return {mac}(x, x * s, {mac}({c_float(_S1)}, s,\n"
        f"                    {mac}({c_float(_S2)}, s, {c_float(_S3)})));\n"
        "    }\n"
        f"    t = a - (float)i * {c_float(H)}; /* exact */\n"
        f"    c = {prefix}tanh_c_[i];\n"
        f"    p = {mac}(c[3], c[4], t);\n"
        f"    p = {mac}(c[2], p, t);\n"
        f"    p = {mac}(c[1], p, t);\n"
        f"    p = {mac}(c[0], p, t);\n"
        "    return x < 0.0f ? -p : p;\n"
        "}\n\n"
    )
