"""The firmware's observation v2 (st3m_obs_track.c) equals the Python builder, memory included.

The track controller's memory (reference velocity and acceleration from the reference positions,
heading, bounded error integral) is part of its observation builder, so the C copy must run the
same update rule: here the C memory (read back through ctypes) and the Python ``TrackMemory`` are
stepped side by side on random reference sequences that turn, jump, saturate every clip and wrap
the heading, and the observations built from them are compared on random attitudes, velocities and
rates. The layout string and the shipped track policy's layout are the Python one.
"""

from __future__ import annotations

import ctypes
import re

import numpy as np
import pytest

from st3m.envs.observation import (
    I_MAX,
    OBS2_DIM,
    OBS2_LAYOUT,
    TrackMemory,
    build_observation_track,
    track_update,
)
from st3m.firmware.hostlib import load_core
from st3m.paths import POLICY_DIR
from st3m.sim.frames import rotmat

_f = ctypes.c_float
_fp = ctypes.POINTER(_f)
DT = 0.01  # s, the control period (TrackController.dt, ST3M_ONBOARD_PERIOD_US)


class TrackMem(ctypes.Structure):  # st3m_obs_track_mem_t
    _fields_ = [
        ("ref", ctypes.c_double * 3),
        ("v", ctypes.c_double * 3),
        ("a", ctypes.c_double * 3),
        ("psi", ctypes.c_double),
        ("integral", ctypes.c_double * 3),
    ]


@pytest.fixture(scope="module")
def lib():
    lib = load_core()
    mp = ctypes.POINTER(TrackMem)
    lib.st3m_obs_track_layout.restype = ctypes.c_char_p
    lib.st3m_obs_track_mem_sizeof.restype = ctypes.c_uint
    lib.st3m_obs_track_reset.argtypes = [mp, _fp, _f, _fp]
    lib.st3m_obs_track_update.argtypes = [mp, _fp, _fp, ctypes.c_double]
    lib.st3m_obs_track_build.argtypes = [mp, _fp, _fp, _fp, _fp, _fp, _fp]
    for n in ("st3m_obs_track_reset", "st3m_obs_track_update", "st3m_obs_track_build"):
        getattr(lib, n).restype = None
    return lib


def ptr(x: np.ndarray):
    return x.ctypes.data_as(_fp)


def f32(x) -> np.ndarray:
    return np.ascontiguousarray(x, dtype=np.float32)


def reference_sequence(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) reference positions: smooth turns and climbs at up to 16 m/s, with jumps (clip tests)."""
    speed = rng.uniform(0, 16)
    heading = rng.uniform(-np.pi, np.pi)
    rate = rng.uniform(-1.5, 1.5)  # rad/s: turns through +-pi (the heading wraps)
    climb = rng.uniform(-3, 3)
    p = rng.normal(0, 5, size=3)
    out = np.empty((n, 3))
    for i in range(n):
        if rng.random() < 0.01:  # a jump: the raw difference saturates VREF_CLIP and AREF_CLIP
            p = p + rng.normal(0, 3, size=3)
        if rng.random() < 0.02:
            speed = rng.uniform(0, 16)
            rate = rng.uniform(-1.5, 1.5)
        heading += rate * DT
        p = p + DT * np.array([speed * np.cos(heading), speed * np.sin(heading), climb])
        out[i] = p
    return out


def c_mem(m: TrackMem) -> np.ndarray:
    return np.array([*m.ref, *m.v, *m.a, m.psi, *m.integral])


def py_mem(m: TrackMemory) -> np.ndarray:
    return np.concatenate([m.ref[0], m.v[0], m.a[0], m.psi, m.integral[0]])


def test_layout_and_struct(lib):
    assert lib.st3m_obs_track_layout().decode() == OBS2_LAYOUT
    assert lib.st3m_obs_track_mem_sizeof() == ctypes.sizeof(TrackMem)
    text = (POLICY_DIR / "track_policy.h").read_text()
    layout = re.search(r'#define ST3M_POLICY_OBS_LAYOUT "([^"]*)"', text)
    dim = re.search(r"#define ST3M_POLICY_OBS_DIM (\d+)", text)
    assert layout is not None and layout.group(1) == OBS2_LAYOUT  # the shipped policy reads v2
    assert dim is not None and int(dim.group(1)) == OBS2_DIM


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_memory_and_observation_match_python(lib, seed):
    rng = np.random.default_rng(1700 + seed)
    n = 700
    refs = f32(reference_sequence(rng, n))
    # the vehicle: off the reference by a held offset (the integral's clip and bound) plus noise
    held = np.repeat(rng.normal(0, 2, size=(n // 300 + 1, 3)), 300, axis=0)[:n]
    pos = f32(refs + held + rng.normal(0, 0.3, size=(n, 3)))
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = f32(q)
    vb = f32(rng.normal(0, 8, size=(n, 3)) * rng.choice([0.1, 1.0, 6.0], size=(n, 1)))
    w = f32(rng.normal(0, 2, size=(n, 3)) * rng.choice([0.1, 1.0, 10.0], size=(n, 1)))
    prev = f32(rng.uniform(-1, 1, size=(n, 5)))
    psi0 = np.float32(rng.uniform(-np.pi, np.pi))
    v0 = f32(rng.normal(0, 4, size=3))

    cm = TrackMem()
    lib.st3m_obs_track_reset(ctypes.byref(cm), ptr(refs[0]), float(psi0), ptr(v0))
    pm = TrackMemory(1)
    pm.reset(slice(None), refs[:1].astype(np.float64), np.array([float(psi0)]), v0[None].astype(np.float64))
    worst_mem = worst_obs = 0.0
    seen = {"psi_turned": False, "integral_bound": False, "v_clip": False, "a_clip": False}
    obs_c = np.zeros(OBS2_DIM, dtype=np.float32)
    for i in range(1, n):
        lib.st3m_obs_track_update(ctypes.byref(cm), ptr(refs[i]), ptr(pos[i]), DT)
        track_update(pm, refs[i : i + 1].astype(np.float64), pos[i : i + 1].astype(np.float64), DT)
        a, b = c_mem(cm), py_mem(pm)
        d = np.abs(a - b)
        d[9] = abs((a[9] - b[9] + np.pi) % (2 * np.pi) - np.pi)  # psi: +-pi are one heading
        worst_mem = max(worst_mem, float(d.max()))
        seen["psi_turned"] |= abs(b[9] - psi0) > 1.0
        seen["integral_bound"] |= bool(np.isclose(np.abs(b[10:13]), I_MAX).any())
        seen["v_clip"] |= bool((np.abs(np.diff(refs[i - 1 : i + 1], axis=0)) / DT > 20).any())
        seen["a_clip"] |= bool((np.abs(b[6:9]) > 5).any())
        lib.st3m_obs_track_build(ctypes.byref(cm), ptr(q[i]), ptr(vb[i]), ptr(w[i]), ptr(pos[i]),
                                 ptr(prev[i]), ptr(obs_c))  # fmt: skip
        obs_py = build_observation_track(rotmat(q[i : i + 1].astype(np.float64)), vb[i : i + 1], w[i : i + 1],
                                         pos[i : i + 1], pm, prev[i : i + 1])[0]  # fmt: skip
        worst_obs = max(worst_obs, float(np.abs(obs_c.astype(np.float64) - obs_py).max()))
    assert all(seen.values()), seen  # every rule of the memory was exercised
    assert worst_mem < 1e-9, worst_mem
    assert worst_obs < 2e-6, worst_obs  # float32 rounding of values up to 7.5


def test_known_answers(lib):
    """By hand: a reference moving north at 2 m/s from rest, the vehicle 3 m south of it."""
    cm = TrackMem()
    z = f32([0, 0, 0])
    lib.st3m_obs_track_reset(ctypes.byref(cm), ptr(z), 0.5, None)
    assert c_mem(cm).tolist() == [0.0] * 9 + [pytest.approx(0.5)] + [0.0] * 3
    ref = f32([0.02, 0.0, 0.0])
    lib.st3m_obs_track_update(ctypes.byref(cm), ptr(ref), ptr(f32([-2.98, 0.0, 0.0])), DT)
    av, aa = DT / (0.05 + DT), DT / (0.1 + DT)
    v1 = av * 2.0  # raw 2 m/s, low-passed
    assert cm.v[0] == pytest.approx(v1, rel=1e-6)
    assert cm.a[0] == pytest.approx(aa * min(v1 / DT, 10.0), rel=1e-6)  # clipped at 10 m/s^2
    assert cm.integral[0] == pytest.approx(DT * 1.0)  # the error 3 m is clipped to 1 m
    assert cm.psi == pytest.approx(0.5)  # v_ref 0.33 m/s < 1 m/s: the heading holds
    obs = np.zeros(OBS2_DIM, dtype=np.float32)
    one = f32([1, 0, 0, 0])
    lib.st3m_obs_track_build(ctypes.byref(cm), ptr(one), ptr(z), ptr(z), ptr(f32([-2.98, 0, 0])),
                             ptr(f32([0.1, 0.2, 0.3, 0.4, 0.5])), ptr(obs))  # fmt: skip
    c, s = np.cos(0.5), np.sin(0.5)
    assert obs[0:3] == pytest.approx([c, -s, 0.0], abs=1e-7)  # body x (north) in the yaw frame
    assert obs[3:6] == pytest.approx([0.0, 0.0, 1.0], abs=1e-7)
    assert obs[12:15] == pytest.approx(0.25 * 10 * np.tanh(np.array([3 * c, -3 * s, 0]) / 10), abs=1e-6)
    assert obs[24:27] == pytest.approx([0.5 * DT * c, -0.5 * DT * s, 0.0], abs=1e-7)
    assert obs[27:32] == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5])
