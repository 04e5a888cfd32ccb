"""Float32 values as C literals that parse back to the same bits: what every generated C file writes."""

from __future__ import annotations

import numpy as np

from st3m.errors import St3mError

__all__ = ["c_float"]


def c_float(x: float) -> str:
    """A float32 as a C literal that parses back to the same bits (``%.9g`` + ``f``)."""
    x = float(np.float32(x))
    if not np.isfinite(x):
        raise St3mError(f"cannot write non-finite weight {x} to C; the model is broken, retrain it")
    s = f"{x:.9g}"
    if "e" not in s and "." not in s:
        s += ".0"
    return s + "f"
