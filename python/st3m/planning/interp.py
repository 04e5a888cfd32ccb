"""Linear interpolation of sampled 3-vectors, compiled: ``np.interp`` per axis, in one call.

The ground station looks up BalancePath's schedule twice and the trajectory once per control tick,
each a ``np.stack`` of three ``np.interp`` calls: about 10 us of call overhead for a few
multiplications. :func:`interp3` gives the same numbers (numpy's algorithm: the interval found by
bisection, ``slope * (x - xp[j]) + fp[j]``, ``fp[j]`` exactly at a sample, the end values held
outside, NaN in NaN out) for all three axes at once; ``tests/test_planning_interp.py`` checks it
bit for bit against ``np.interp``.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["interp3"]


def interp3(x: np.ndarray | float, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``x`` (...,) at sample times ``xp`` (K,) increasing, values ``fp`` (K, 3) -> (..., 3).

    Equal to ``np.stack([np.interp(x, xp, fp[:, i]) for i in range(3)], axis=-1)``.
    """
    xa = np.asarray(x, dtype=np.float64)
    if len(xp) == 0 or len(xp) != len(fp) or np.shape(fp)[1:] != (3,):
        raise ValueError(
            f"interp3 needs K >= 1 sample times and (K, 3) values, got {np.shape(xp)} and {np.shape(fp)}"
        )
    flat = np.ascontiguousarray(xa.reshape(-1))
    out = np.empty((flat.shape[0], 3))
    _interp3(
        flat, np.ascontiguousarray(xp, dtype=np.float64), np.ascontiguousarray(fp, dtype=np.float64), out
    )
    return out.reshape(xa.shape + (3,))


@nb.njit(cache=True)
def _interp3(x, xp, fp, out):
    k = xp.shape[0]
    for i in range(x.shape[0]):
        xv = x[i]
        if k == 1:  # numpy: the one value everywhere, NaN included
            for a in range(3):
                out[i, a] = fp[0, a]
            continue
        if math.isnan(xv):
            for a in range(3):
                out[i, a] = xv
            continue
        if xv < xp[0]:
            j = -1
        elif xv > xp[k - 1]:
            j = k
        else:  # xp[j] <= xv < xp[j + 1], or j = k - 1 at the last sample
            lo, hi = 0, k - 1
            if xv >= xp[k - 1]:
                lo = k - 1
            else:
                while hi - lo > 1:
                    mid = (lo + hi) >> 1
                    if xp[mid] <= xv:
                        lo = mid
                    else:
                        hi = mid
            j = lo
        for a in range(3):
            if j == -1:
                out[i, a] = fp[0, a]
            elif j == k:
                out[i, a] = fp[k - 1, a]
            elif j == k - 1 or xp[j] == xv:
                out[i, a] = fp[j, a]
            else:
                slope = (fp[j + 1, a] - fp[j, a]) / (xp[j + 1] - xp[j])
                r = slope * (xv - xp[j]) + fp[j, a]
                if math.isnan(r):
                    r = slope * (xv - xp[j + 1]) + fp[j + 1, a]
                    if math.isnan(r) and fp[j, a] == fp[j + 1, a]:
                        r = fp[j, a]
                out[i, a] = r


# Compile (or load from numba's cache) now, at import, not in the first control tick of a flight.
interp3(np.zeros(1), np.array([0.0, 1.0]), np.zeros((2, 3)))
interp3(0.0, np.array([0.0, 1.0]), np.zeros((2, 3)))
