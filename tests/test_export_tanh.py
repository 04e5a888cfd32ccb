"""The policy header's own tanh (st3m.export.tanh_approx), checked over every float32 it can see.

The C is the text the exporter writes, compiled twice: with ``a*b + c`` (the host build)
and with ``fmaf`` (what the Cortex-M7 build uses, FP_FAST_FMAF). Every float32 in
[0, 9.5] is visited for monotonicity, oddness, range and saturation, every sixteenth one for
the error against ``tanh`` in double and for oddness.
"""

from __future__ import annotations

import platform
import re
import shutil
import subprocess

import numpy as np
import pytest

from st3m.export import tanh_approx as ta

CHECK_C = r"""
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <stdint.h>
#ifdef USE_FMA
#define MAC_(acc, w, x) fmaf((w), (x), (acc))
#else
#define MAC_(acc, w, x) ((acc) + (w) * (x))
#endif
#include "tanh_snippet.h"
int main(void)
{
    uint32_t u, hi;
    float x, prev = -1.0f, lim = 9.5f;
    double err = 0.0;
    long mono = 0, odd = 0, range = 0, sat = 0;
    memcpy(&hi, &lim, 4);
    for (u = 0; u <= hi; ++u) {
        float y, yn;
        memcpy(&x, &u, 4);
        y = t_tanh_(x);
        if (u % 16u == 0u) {
            double e = fabs((double)y - tanh((double)x));
            if (e > err) err = e;
            yn = t_tanh_(-x);
            if (yn != -y) ++odd;
        }
        if (y < prev) ++mono;
        if (y > 1.0f || y < 0.0f) ++range;
        if (x >= 9.0f && y != 1.0f) ++sat;
        prev = y;
    }
    printf("%.9g %ld %ld %ld %ld %d ", err, mono, odd, range, sat, isnan(t_tanh_(NAN)) ? 1 : 0);
    printf("%.9g %.9g ", (double)t_tanh_(INFINITY), (double)t_tanh_(-INFINITY));
    printf("%.9g %.9g\n", (double)t_tanh_(1e30f), (double)t_tanh_(-3.0e38f));
    return 0;
}
"""


def _cpu_flags() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return " " + f.read().replace("\n", " ") + " "
    except OSError:
        return ""


@pytest.fixture(scope="module")
def snippet(tmp_path_factory):
    d = tmp_path_factory.mktemp("tanh")
    (d / "tanh_snippet.h").write_text(ta.render_tanh_c("t_", "MAC_"))
    (d / "check.c").write_text(CHECK_C)
    return d


@pytest.mark.slow
@pytest.mark.parametrize("fma", [False, True], ids=["unfused", "fmaf"])
def test_every_float32(snippet, fma):
    if shutil.which("gcc") is None:
        pytest.skip("gcc is not installed")
    exe = snippet / f"check_{int(fma)}"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic"]
    if fma:
        flags += ["-DUSE_FMA", "-ffp-contract=off"]  # fmaf is correctly rounded, hardware or libm
        if platform.machine() == "x86_64" and " fma " in _cpu_flags():
            flags.append("-mfma")  # the same results, ten times faster than glibc's software fmaf
    subprocess.run(["gcc", *flags, "-o", str(exe), str(snippet / "check.c"), "-lm"], check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    err = float(out[0])
    mono, odd, rng, sat, nan = (int(v) for v in out[1:6])
    assert err <= ta.MAX_ABS_ERROR, err
    assert err > 1e-8  # it is an approximation: the check would see a wrong table
    assert (mono, odd, rng, sat, nan) == (0, 0, 0, 0, 1)
    assert [float(v) for v in out[6:]] == [1.0, -1.0, 1.0, -1.0]


def test_frozen_table_is_the_fit():
    """TABLE_HEX is what fit_table() computes (to an ulp, in case another LAPACK rounds differently)."""
    frozen, fresh = ta.table(), ta.fit_table()
    assert frozen.shape == fresh.shape == (ta.N_INTERVALS, ta.DEGREE + 1)
    ulps = np.abs(frozen.view(np.int32).astype(np.int64) - fresh.view(np.int32).astype(np.int64))
    assert ulps.max() <= 1


def test_numpy_model_matches_known_values():
    x = np.array([0.0, 1e-3, 0.1, 0.5, 1.0, 2.0, 4.0, 8.0, 9.0, 50.0, -0.5, -9.0], np.float32)
    for fma in (False, True):
        y = ta.evaluate(x, fma=fma)
        assert np.abs(y.astype(np.float64) - np.tanh(x.astype(np.float64))).max() <= ta.MAX_ABS_ERROR
        assert y[8] == 1.0 and y[9] == 1.0 and y[11] == -1.0 and y[0] == 0.0
    assert np.isnan(ta.evaluate(np.array([np.nan], np.float32)))[0]


def test_header_calls_no_libm_tanh():
    c = ta.render_tanh_c("p_", "M_")
    code = re.sub(r"/\*.*?\*/", "", c, flags=re.S)
    assert "tanhf(" not in code and "exp" not in code and "/" not in code  # no libm call, no division
