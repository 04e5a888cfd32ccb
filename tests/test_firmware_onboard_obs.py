"""The on-board mode's observation (st3m_onboard.c + st3m_obs.c) equals the ST3M controller's.

On board, the observation is built from the navigation filter's state and the
uplinked reference: the preview extrapolated to the vehicle's time, the
target damping (st3m.control.target_damping.damped_targets) with the filter's
velocity, the heading frame (st3m.control.heading.yaw_frame) as a rotated
quaternion. Here the C state after real IMU samples and uplinks is read back
(st3m_nav_output), the Python wrappers are applied to it and
build_observation is compared with the C builder's output, on random
references, headings and preview ages, through the host build and ctypes.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pytest

from st3m.control.heading import yaw_frame
from st3m.control.target_damping import DEFAULT_DAMPING, damped_targets
from st3m.envs.observation import build_observation
from st3m.firmware.hostlib import load_core
from st3m.nav.cbind import NavOutput  # the one ctypes type for st3m_nav_output_t: argtypes are per library
from st3m.sim.frames import rotmat

_f = ctypes.c_float
_fp = ctypes.POINTER(_f)
_F3 = _f * 3
G = 9.80665


class NavUplink(ctypes.Structure):  # st3m_nav_uplink_t
    _fields_ = [
        ("t_meas_us", ctypes.c_uint32),
        ("t_ref_us", ctypes.c_uint32),
        ("pos", _f * 3),
        ("vel", _f * 3),
        ("pos_sigma", _f),
        ("vel_sigma", _f),
        ("ref_pos", _f * 3),
        ("ref_vel", _f * 3),
        ("ref_acc", _f * 3),
        ("ref_yaw", _f),
    ]


class Damping(ctypes.Structure):  # st3m_onboard_damping_t
    _fields_ = [("gain_h_s", _f), ("gain_v_s", _f), ("shift_max_m", _f)]


@pytest.fixture(scope="module")
def lib():
    lib = load_core()
    vp = ctypes.c_void_p
    lib.st3m_onboard_sizeof.restype = ctypes.c_uint32
    lib.st3m_onboard_init.argtypes = [vp]
    lib.st3m_onboard_imu.argtypes = [vp, _F3, _F3, ctypes.c_uint32]
    lib.st3m_onboard_uplink.argtypes = [vp, ctypes.POINTER(NavUplink)]
    lib.st3m_onboard_uplink.restype = ctypes.c_bool
    lib.st3m_onboard_ready.argtypes = [vp]
    lib.st3m_onboard_ready.restype = ctypes.c_bool
    lib.st3m_onboard_observe.argtypes = [vp, ctypes.c_uint32, ctypes.POINTER(Damping), _fp, _fp, _fp]
    lib.st3m_nav_output.argtypes = [vp, ctypes.POINTER(NavOutput)]
    lib.st3m_obs_build.argtypes = [_fp] * 6
    for name in ("st3m_onboard_init", "st3m_onboard_imu", "st3m_onboard_observe", "st3m_nav_output",
                 "st3m_obs_build"):  # fmt: skip
        getattr(lib, name).restype = None
    return lib


def _uplink(t_meas, t_ref, pos, vel, ref=(0, 0, 0), ref_vel=(0, 0, 0), ref_acc=(0, 0, 0), yaw=0.0):
    u = NavUplink()
    u.t_meas_us, u.t_ref_us = t_meas & 0xFFFFFFFF, t_ref & 0xFFFFFFFF
    u.pos[:], u.vel[:] = list(pos), list(vel)
    u.pos_sigma, u.vel_sigma = 0.02, 0.05
    u.ref_pos[:], u.ref_vel[:], u.ref_acc[:] = list(ref), list(ref_vel), list(ref_acc)
    u.ref_yaw = yaw
    return u


def _flown(lib):
    """A filter after 3 s of a level vehicle turning at 0.3 rad/s and drifting, fed 100 ms-old samples."""
    mem = (ctypes.c_uint64 * ((lib.st3m_onboard_sizeof() + 7) // 8))()
    ob = ctypes.cast(mem, ctypes.c_void_p)
    lib.st3m_onboard_init(ob)
    t0 = 4_000_000
    v = np.array([1.5, -0.5, 0.2])
    for i in range(3000):
        t = t0 + 1000 * i
        lib.st3m_onboard_imu(ob, _F3(0.0, 0.0, -G), _F3(0.0, 0.0, 0.3), t)
        if i % 10 == 0 and i >= 100:
            tm = t - 100_000
            p = v * (tm - t0) * 1e-6
            u = _uplink(tm, t, p, v)
            assert lib.st3m_onboard_uplink(ob, ctypes.byref(u))
    assert lib.st3m_onboard_ready(ob)
    return ob, mem, t


def test_onboard_observation_matches_the_controllers_wrappers(lib):
    ob, _mem, now = _flown(lib)
    o = NavOutput()
    lib.st3m_nav_output(ob, ctypes.byref(o))
    q = np.array(o.q, dtype=np.float64)
    R = rotmat(q[None, :])
    v_ned = np.array(o.v, dtype=np.float64)
    p = np.array(o.p, dtype=np.float64)
    assert abs(np.arctan2(R[0, 1, 0], R[0, 0, 0])) > 0.3  # it has turned: the heading frame matters
    d = DEFAULT_DAMPING
    damp = Damping(d.gain_h_s, d.gain_v_s, d.shift_max_m)
    rng = np.random.default_rng(21)
    omega = rng.normal(0, 0.5, size=3)
    prev = rng.uniform(-1, 1, size=5)
    worst = 0.0
    for _ in range(300):
        ref = p + rng.normal(0, 4, size=3)
        rv = rng.normal(0, 3, size=3)
        ra = rng.normal(0, 1, size=3)
        yaw = float(rng.uniform(-np.pi, np.pi))
        age_us = int(rng.uniform(-20_000, 700_000))  # incl. a reference from the future and a stale one
        u = _uplink(now - 100_000, now - age_us, p, v_ned, ref, rv, ra, yaw)
        # the same t_meas as the last: only the reference changes (the sample is not fused again)
        mem_u = ctypes.byref(u)
        assert lib.st3m_onboard_uplink(ob, mem_u)
        qo, vb, dp = (_f * 4)(), (_f * 3)(), (_f * 3)()
        lib.st3m_onboard_observe(ob, now, ctypes.byref(damp), qo, vb, dp)
        obs_c = (_f * 20)()
        lib.st3m_obs_build(qo, vb, (_f * 3)(*omega), dp, (_f * 5)(*prev), obs_c)
        # Python: the ST3M controller's wrappers on the same state (f32 inputs as the C saw them)
        f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731
        dt = min(max(age_us, 0), 500_000) * 1e-6
        ref_t = f32(u.ref_pos) + f32(u.ref_vel) * dt + 0.5 * f32(u.ref_acc) * dt * dt
        vel_t = f32(u.ref_vel) + f32(u.ref_acc) * dt
        tgt = damped_targets(d, ref_t[None, :], v_ned[None, :], vel_t[None, :])
        Ry, dpy = yaw_frame(np.array([float(np.float32(yaw))]), R, tgt - p[None, :])
        obs_py = build_observation(Ry, (R[0].T @ v_ned)[None, :], omega[None, :], dpy, prev[None, :])[0]
        err = np.abs(np.array(obs_c, dtype=np.float64) - obs_py).max()
        worst = max(worst, err)
    assert worst < 2e-4, worst


def _handled(lib, ob) -> float:
    d = (_f * 20)()  # st3m_nav_get_diag writes 20 floats
    lib.st3m_nav_get_diag(ob, d)
    return d[2] + d[4] + d[6] + d[7]  # position samples fused, gated out, late, queue full


def test_each_sample_is_handed_to_the_filter_once_and_bad_ones_never(lib):
    lib.st3m_nav_get_diag.argtypes = [ctypes.c_void_p, _f * 20]
    lib.st3m_nav_get_diag.restype = None
    counts = []
    for repeats, bad_ones in ((0, False), (1, False), (5, True)):
        ob, _mem, t = _flown(lib)
        for i in range(1, 300):  # the queue empties (the filter holds samples until its horizon)
            lib.st3m_onboard_imu(ob, _F3(0.0, 0.0, -G), _F3(0.0, 0.0, 0.3), t + 1000 * i)
        now = t + 299_000
        u = _uplink(now - 50_000, now, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        for _ in range(repeats):  # the same sample with new references: handed over once
            assert lib.st3m_onboard_uplink(ob, ctypes.byref(u))
        if bad_ones:
            bad = _uplink(now - 40_000, now, (float("nan"), 0.0, 0.0), (0.0, 0.0, 0.0))
            assert not lib.st3m_onboard_uplink(ob, ctypes.byref(bad))
            bad = _uplink(now - 40_000, now, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            bad.pos_sigma = 0.0
            assert not lib.st3m_onboard_uplink(ob, ctypes.byref(bad))
        for i in range(1, 400):  # past the filter's horizon: everything queued has been judged
            lib.st3m_onboard_imu(ob, _F3(0.0, 0.0, -G), _F3(0.0, 0.0, 0.3), now + 1000 * i)
        counts.append(_handled(lib, ob))
    assert counts[1] == counts[0] + 1 and counts[2] == counts[1]
