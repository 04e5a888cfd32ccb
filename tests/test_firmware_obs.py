"""The firmware's observation (st3m_obs.c) equals build_observation, so the two cannot drift.

Through the host build of the core (st3m.firmware.hostlib.load_core) and ctypes, on
thousands of random inputs well inside and far outside the soft clips.
"""

from __future__ import annotations

import ctypes
import re

import numpy as np
import pytest

from st3m.envs.observation import DP_CLIP, OBS_DIM, OBS_LAYOUT, V_CLIP, W_CLIP, build_observation
from st3m.firmware.hostlib import load_core
from st3m.paths import FIRMWARE_DIR
from st3m.sim.actions import ActionMap
from st3m.sim.frames import rotmat
from st3m.sim.params import load_vehicle

N = 4000
_f = ctypes.c_float
_fp = ctypes.POINTER(_f)
OBS_H = FIRMWARE_DIR / "lib" / "st3m_core" / "src" / "st3m_obs.h"


class ObsInput(ctypes.Structure):  # st3m_fw_obs_input_t
    _fields_ = [
        ("now_us", ctypes.c_uint32),
        ("since_link_loss_us", ctypes.c_uint32),
        ("quat", _f * 4),
        ("gyro", _f * 3),
        ("accel", _f * 3),
        ("last_command", _f * 5),
        ("hover_throttle", _f),
        ("hover_tilt_rad", _f),
        ("tilt_min_rad", _f),
        ("tilt_max_rad", _f),
    ]


class Onboard(ctypes.Structure):  # st3m_obs_onboard_t
    _fields_ = [("v_body", _f * 3), ("delta_p_ned", _f * 3)]


@pytest.fixture(scope="module")
def lib():
    lib = load_core()
    lib.st3m_obs_build.argtypes = [_fp] * 6
    lib.st3m_obs_build.restype = None
    lib.st3m_obs_action_from_command.argtypes = [_fp, _f, _f, _fp]
    lib.st3m_obs_action_from_command.restype = None
    lib.st3m_obs_fw_fn.argtypes = [ctypes.POINTER(ObsInput), _fp, ctypes.c_size_t, ctypes.c_void_p]
    lib.st3m_obs_fw_fn.restype = ctypes.c_size_t
    return lib


def random_inputs(rng: np.random.Generator, n: int):
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[: n // 20] = [1.0, 0.0, 0.0, 0.0]  # level
    scale = rng.choice([0.1, 1.0, 10.0, 100.0], size=(n, 1))  # inside, near and far past the clips
    v = rng.normal(size=(n, 3)) * scale * V_CLIP / 10
    w = rng.normal(size=(n, 3)) * scale * W_CLIP / 10
    dp = rng.normal(size=(n, 3)) * scale * DP_CLIP / 10
    a = rng.uniform(-1, 1, size=(n, 5))
    return tuple(x.astype(np.float32) for x in (q, v, w, dp, a))


def ptr(x: np.ndarray):
    return x.ctypes.data_as(_fp)


def max_ulps(a: np.ndarray, b: np.ndarray) -> int:
    ia, ib = (
        a.astype(np.float32).view(np.int32).astype(np.int64),
        b.astype(np.float32).view(np.int32).astype(np.int64),
    )
    ia = np.where(ia < 0, -(ia & 0x7FFFFFFF), ia)
    ib = np.where(ib < 0, -(ib & 0x7FFFFFFF), ib)
    return int(np.abs(ia - ib).max())


def test_layout_is_the_envs(lib):
    lib.st3m_obs_layout.restype = ctypes.c_char_p
    assert lib.st3m_obs_layout().decode() == OBS_LAYOUT
    text = OBS_H.read_text()
    assert re.search(rf"#define ST3M_OBS_DIM {OBS_DIM}\b", text)
    for name, val in (("V", V_CLIP), ("W", W_CLIP), ("DP", DP_CLIP)):
        assert re.search(rf"#define ST3M_OBS_{name}_CLIP {val}\b", text), name


def test_build_equals_build_observation(lib):
    q, v, w, dp, a = random_inputs(np.random.default_rng(7), N)
    # the env's arithmetic: float64 state (here the float32 values, widened), rounded once
    want = build_observation(*(x.astype(np.float64) for x in (rotmat(q.astype(np.float64)), v, w, dp, a)))
    got = np.empty((N, OBS_DIM), np.float32)
    for i in range(N):
        lib.st3m_obs_build(ptr(q[i]), ptr(v[i]), ptr(w[i]), ptr(dp[i]), ptr(a[i]), ptr(got[i]))
    assert np.isfinite(got).all()
    # both compute in double and round once; libm's and numpy's tanh may differ in the last
    # bit of a double, which moves a float32 by at most one ulp, and only rarely
    assert max_ulps(got, want) <= 1
    assert (got == want).mean() > 0.999
    # and the soft clips did saturate somewhere, so the test covers them
    assert np.abs(got[:, 9:12]).max() > 0.99 * W_CLIP and np.abs(got[:, 6:9]).max() > 0.99 * 0.25 * V_CLIP


def test_action_from_command_is_action_map_inverse(lib):
    v = load_vehicle()
    amap = ActionMap.from_vehicle(v)
    lo, hi = np.float32(v.servo.mu_min), np.float32(v.servo.mu_max)
    amap32 = ActionMap(mu_min=float(lo), mu_max=float(hi))
    rng = np.random.default_rng(3)
    act = rng.uniform(-1.3, 1.3, size=(N, 5))
    cmd = amap.to_command(act).astype(np.float32) + rng.normal(0, 0.05, (N, 5)).astype(np.float32)
    got = np.empty((N, 5), np.float32)
    for i in range(N):
        lib.st3m_obs_action_from_command(ptr(cmd[i]), lo, hi, ptr(got[i]))
    want = amap32.to_action(cmd.astype(np.float64)).astype(np.float32)
    np.testing.assert_array_equal(got, want)
    assert got.min() == -1.0 and got.max() == 1.0


def test_fw_builder_is_the_onboard_observation(lib):
    """What the policy fallback sees: attitude + gyro, V and dP from the estimate (zero by default)."""
    v = load_vehicle()
    amap = ActionMap(mu_min=float(np.float32(v.servo.mu_min)), mu_max=float(np.float32(v.servo.mu_max)))
    q, vel, w, dp, a = random_inputs(np.random.default_rng(11), 200)
    cmd = amap.to_command(a.astype(np.float64)).astype(np.float32)
    for est in (None, "given"):
        for i in range(len(q)):
            inp = ObsInput()
            inp.quat[:] = q[i].tolist()
            inp.gyro[:] = w[i].tolist()
            inp.accel[:] = [0.0, 0.0, -9.81]
            inp.last_command[:] = cmd[i].tolist()
            inp.tilt_min_rad, inp.tilt_max_rad = amap.mu_min, amap.mu_max
            out = np.full(OBS_DIM, np.nan, np.float32)
            if est is None:
                ctx, v_i, dp_i = None, np.zeros(3, np.float32), np.zeros(3, np.float32)
            else:
                ob = Onboard()
                ob.v_body[:], ob.delta_p_ned[:] = vel[i].tolist(), dp[i].tolist()
                ctx, v_i, dp_i = ctypes.cast(ctypes.pointer(ob), ctypes.c_void_p), vel[i], dp[i]
            assert lib.st3m_obs_fw_fn(ctypes.byref(inp), ptr(out), OBS_DIM, ctx) == OBS_DIM
            prev = amap.to_action(cmd[i : i + 1].astype(np.float64))
            args = (rotmat(q[i : i + 1].astype(np.float64)), v_i[None], w[i : i + 1], dp_i[None], prev)
            want = build_observation(*(x.astype(np.float64) for x in args))[0]
            assert max_ulps(out, want) <= 1, (i, out, want)
        out = np.zeros(OBS_DIM, np.float32)
        assert lib.st3m_obs_fw_fn(ctypes.byref(inp), ptr(out), OBS_DIM - 1, None) == 0  # too small
