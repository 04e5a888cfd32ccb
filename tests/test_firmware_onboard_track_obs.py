"""On board, the track controller's observation equals TrackController's on the same state.

The C side (st3m_onboard_track_prepare + st3m_onboard_track_observe): the navigation filter's
state after real IMU samples and uplinks, the reference evaluated from the uplinked preview at the
vehicle's time, the v2 memory advanced once per 10 ms period. The Python side: the same filter
state read back (st3m_nav_output), the preview evaluated by hand, TrackMemory and
build_observation_track as the ground's TrackController runs them. Through the host build.
"""

from __future__ import annotations

import ctypes

import numpy as np

from st3m.envs.observation import OBS2_DIM, TrackMemory, build_observation_track, track_update
from st3m.firmware.hostlib import load_core
from st3m.nav.cbind import NavOutput
from st3m.sim.actions import ActionMap
from st3m.sim.frames import rotmat
from st3m.sim.params import load_vehicle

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


class TrackMem(ctypes.Structure):  # st3m_obs_track_mem_t, the first field of st3m_onboard_track_t
    _fields_ = [("ref", ctypes.c_double * 3), ("v", ctypes.c_double * 3), ("a", ctypes.c_double * 3),
                ("psi", ctypes.c_double), ("integral", ctypes.c_double * 3)]  # fmt: skip


def _lib():
    lib = load_core()
    vp = ctypes.c_void_p
    lib.st3m_onboard_sizeof.restype = ctypes.c_uint32
    lib.st3m_onboard_init.argtypes = [vp]
    lib.st3m_onboard_imu.argtypes = [vp, _F3, _F3, ctypes.c_uint32]
    lib.st3m_onboard_uplink.argtypes = [vp, ctypes.POINTER(NavUplink)]
    lib.st3m_onboard_uplink.restype = ctypes.c_bool
    lib.st3m_nav_output.argtypes = [vp, ctypes.POINTER(NavOutput)]
    lib.st3m_onboard_track_init.argtypes = [vp]
    lib.st3m_onboard_track_prepare.argtypes = [vp, vp, ctypes.c_uint32, ctypes.c_bool, _fp]
    lib.st3m_onboard_track_observe.argtypes = [vp, _fp, _fp, _fp, _f, _f, _fp]
    for n in ("st3m_onboard_init", "st3m_onboard_imu", "st3m_nav_output", "st3m_onboard_track_init",
              "st3m_onboard_track_prepare", "st3m_onboard_track_observe"):  # fmt: skip
        getattr(lib, n).restype = None
    return lib


def test_onboard_track_observation_matches_the_controller():
    lib = _lib()
    mem = (ctypes.c_uint64 * ((lib.st3m_onboard_sizeof() + 7) // 8))()
    ob = ctypes.cast(mem, ctypes.c_void_p)
    lib.st3m_onboard_init(ob)
    tmem = (ctypes.c_uint64 * 64)()  # st3m_onboard_track_t, opaque (its memory first)
    tr = ctypes.cast(tmem, ctypes.c_void_p)
    lib.st3m_onboard_track_init(tr)
    cm = TrackMem.from_address(ctypes.addressof(tmem))
    veh = load_vehicle()
    amap = ActionMap.from_vehicle(veh)
    lo, hi = float(amap.command_low[3]), float(amap.command_high[3])
    rng = np.random.default_rng(5)
    t0 = 4_000_000
    v = np.array([1.5, -0.5, 0.2])
    pm = TrackMemory(1)
    worst_obs = worst_mem = 0.0
    now = t0
    n_periods = 0
    for i in range(4000):  # 4 s at 1 kHz: IMU each ms, an uplink each 10 ms with a 100 ms old sample
        now = t0 + 1000 * i
        lib.st3m_onboard_imu(ob, _F3(0.0, 0.0, -G), _F3(0.0, 0.0, 0.3), now)
        if i % 10 == 5 and i >= 100:
            tm = now - 100_000
            u = NavUplink()
            u.t_meas_us, u.t_ref_us = tm, now - int(rng.integers(0, 300_000))  # the preview's age varies
            u.pos[:] = list(v * (tm - t0) * 1e-6)
            u.vel[:] = list(v)
            u.pos_sigma, u.vel_sigma = 0.02, 0.05
            tt = (now - t0) * 1e-6
            u.ref_pos[:] = [4.0 * np.cos(0.5 * tt), 4.0 * np.sin(0.5 * tt), -2.0 - 0.3 * tt]
            u.ref_vel[:] = [-2.0 * np.sin(0.5 * tt) + 3.0, 2.0 * np.cos(0.5 * tt), -0.3]
            u.ref_acc[:] = [-np.cos(0.5 * tt), -np.sin(0.5 * tt), 0.0]
            assert lib.st3m_onboard_uplink(ob, ctypes.byref(u))
            last_up = u
        if i < 300 or i % 10 != 0:
            continue
        fresh = n_periods == 0
        n_periods += 1
        q_c = (_f * 4)()
        lib.st3m_onboard_track_prepare(tr, ob, now, fresh, q_c)
        gyro = rng.normal(0, 0.3, size=3).astype(np.float32)
        cmd = np.concatenate([rng.uniform(0.2, 0.8, 3), rng.uniform(lo, hi, 2)]).astype(np.float32)
        obs_c = np.zeros(OBS2_DIM, dtype=np.float32)
        lib.st3m_onboard_track_observe(tr, q_c, gyro.ctypes.data_as(_fp), cmd.ctypes.data_as(_fp), lo, hi,
                                       obs_c.ctypes.data_as(_fp))  # fmt: skip
        # Python: the same filter state and preview, the ground controller's memory and builder
        o = NavOutput()
        lib.st3m_nav_output(ob, ctypes.byref(o))
        q = np.array(o.q, dtype=np.float64)
        R = rotmat(q[None, :])
        p = np.array(o.p, dtype=np.float32).astype(np.float64)[None, :]
        f32 = lambda a: np.asarray(a, dtype=np.float32).astype(np.float64)  # noqa: E731
        dt = min(max((now - last_up.t_ref_us) * 1e-6, 0.0), 0.5)
        ref = f32(f32(last_up.ref_pos) + f32(last_up.ref_vel) * dt + 0.5 * f32(last_up.ref_acc) * dt * dt)[
            None
        ]
        if fresh:
            vel0 = f32(f32(last_up.ref_vel) + f32(last_up.ref_acc) * dt)[None]
            pm.reset(slice(None), ref, np.array([np.arctan2(R[0, 1, 0], R[0, 0, 0])]), vel0)
        track_update(pm, ref, p, 0.01)
        d = np.abs(np.array([*cm.ref, *cm.v, *cm.a, cm.psi, *cm.integral]) -
                   np.concatenate([pm.ref[0], pm.v[0], pm.a[0], pm.psi, pm.integral[0]]))  # fmt: skip
        worst_mem = max(worst_mem, float(d.max()))
        v_body = (R[0].T @ np.array(o.v, dtype=np.float64))[None]
        prev = amap.to_action(cmd.astype(np.float64)[None])
        obs_py = build_observation_track(R, v_body, gyro[None].astype(np.float64), p, pm, prev)[0]
        worst_obs = max(worst_obs, float(np.abs(obs_c - obs_py).max()))
    assert n_periods > 300
    assert abs(cm.psi) > 0.3 and abs(cm.integral[0]) > 0.1  # it turned and integrated: every term lives
    assert worst_mem < 1e-4, worst_mem  # the f32 preview and psi (atan2f) against float64
    assert worst_obs < 1e-4, worst_obs
