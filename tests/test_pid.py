"""Dual-loop PID: mixer inverts the rotor model, holds hover in still air, recovers from a 1 m offset."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.control.mixer import MixerGeometry, mix
from st3m.control.pid import DEFAULT_GAINS_FILE, DualLoopPID, PIDGains, load_gains, save_gains
from st3m.errors import St3mError
from st3m.flight.world import World
from st3m.sim import dynamics as D
from st3m.sim.params import load_vehicle
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions, build_ptable
from st3m.sim.trim import hover_trim


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def test_mixer_realises_requested_force_and_moments(vehicle):
    geo = MixerGeometry.from_vehicle(vehicle)
    rng = np.random.default_rng(1)
    n = 50
    T = rng.uniform(6, 12, n)
    gam = rng.uniform(-0.8, 0.8, n)
    M = rng.uniform(-1, 1, (n, 3)) * np.array([0.1, 0.1, 0.03])
    cmd = mix(T, gam, M, geo)
    x = D.hover_state(n, (0, 0, -10))
    x[:, 13:16] = cmd[:, :3] * vehicle.rotor.omega_max_rad_s
    x[:, 16:18] = cmd[:, 3:]
    P = build_ptable(vehicle, SimOptions(drag=False, wing=False, ground=False, gyroscopic=False), n)
    fm = D.forces_moments(x, P)
    assert np.allclose(fm[:, 0], T * np.sin(gam), atol=0.08)
    assert np.allclose(fm[:, 2], -T * np.cos(gam), atol=0.08)
    assert np.allclose(fm[:, 3:6], M, atol=0.01)


def test_mixer_at_hover_is_the_trim(vehicle):
    geo = MixerGeometry.from_vehicle(vehicle)
    cmd = mix(np.array([vehicle.weight_n]), np.zeros(1), np.zeros((1, 3)), geo)[0]
    assert np.allclose(cmd, hover_trim(vehicle).command, atol=2e-3)
    pid = DualLoopPID(vehicle)
    assert np.allclose(cmd + pid.trim_correction, hover_trim(vehicle).command)


def _fly_hold(vehicle, start_offset, seconds, gains=None, n=1):
    pid = DualLoopPID(vehicle, gains or load_gains()[0])
    w = World(vehicle, n)
    target = np.array([0.0, 0.0, -10.0])
    w.place(target + start_offset, on_ground=False)
    pid.reset(n)
    tgt = np.tile(target, (n, 1))
    errs = []
    for _ in range(int(seconds / 0.01)):
        w.step(pid.command(FlightState.from_state(w.state), tgt))
        errs.append(np.linalg.norm(w.state[:, 0:3] - target, axis=1))
    return np.array(errs), w.state


def test_holds_hover_in_still_air(vehicle):
    err, x = _fly_hold(vehicle, np.zeros(3), 10.0)
    assert err.max() < 0.02
    assert np.abs(x[:, 10:13]).max() < 0.01


@pytest.mark.parametrize("offset", [(1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (0.58, 0.58, -0.58)])
def test_recovers_from_1m_offset(vehicle, offset):
    err, x = _fly_hold(vehicle, np.array(offset), 8.0)
    assert err[0] > 0.9
    assert err[-300:].max() < 0.05  # settled within 5 cm over the last 3 s
    assert err.max() < 1.5  # no large overshoot


def test_per_vehicle_gains_batch(vehicle):
    g0 = PIDGains()
    g1 = PIDGains(pos_xy_kp=0.3, pos_xy_kd=0.8)
    err, _ = _fly_hold(vehicle, np.array([1.0, 0.0, 0.0]), 2.0, gains=[g0, g1], n=2)
    # the softer gain set is slower to close the same offset
    assert err[-1, 1] > err[-1, 0]


def test_gains_file_roundtrip_and_validation(tmp_path):
    g, prov = load_gains()
    assert "command" in prov and prov["command"].startswith("st3m tune-pid")
    p = tmp_path / "g.toml"
    save_gains(p, g, {"command": "st3m tune-pid --budget 1", "cost": 1.5})
    g2, prov2 = load_gains(p)
    assert g2 == g and prov2["cost"] == 1.5
    p.write_text(DEFAULT_GAINS_FILE.read_text().replace("pos_xy_kp", "pos_xy_kpp"))
    with pytest.raises(St3mError, match="unknown keys"):
        load_gains(p)
    with pytest.raises(St3mError, match="outside its allowed range"):
        PIDGains(att_rp_kp=-1.0)
    with pytest.raises(St3mError, match="not found"):
        load_gains(tmp_path / "none.toml")


def test_tuner_compares_costs_on_the_same_draw_only(vehicle, monkeypatch):
    """Half the draws are easy for every gain set (cost - 50): the search must still keep the gains that
    are better on the draw they share, and choose among its finalists by their mean over the final draws."""
    import st3m.eval.tuning.pid as T

    def quality(kp: float) -> float:
        return abs(kp - 3.0)  # the best position gain is 3

    calls = []

    def fake_costs(vehicle, gains, trajs, randomize, draw, randomization=None):
        kps = [g.pos_xy_kp for g in gains]
        calls.append(kps)
        return np.array([quality(k) for k in kps]) - (50.0 if draw % 2 else 0.0)

    monkeypatch.setattr(T, "_costs", fake_costs)
    g, rep = T.tune_pid(vehicle, budget=64, population=8, seed=3, final_draws=4)
    search, final = calls[: rep["generations"]], calls[rep["generations"] :]
    assert len(final) == 4 and all(f == final[0] for f in final)
    winners = [s[int(np.argmin([quality(k) for k in s]))] for s in search]
    for w, cur in zip(winners, search[1:], strict=False):  # member 0 is the incumbent: the last winner
        assert cur[0] == pytest.approx(w)
    best = int(np.argmin([quality(k) for k in final[0]]))
    assert rep["chosen_finalist"] == best and g.pos_xy_kp == pytest.approx(final[0][best])
    assert rep["cost"] == pytest.approx(min(rep["finalist_costs"]))
    assert all(any(k == pytest.approx(w) for k in final[0]) for w in winners)  # every winner is a finalist


def test_batch_equals_each_vehicle_alone(vehicle):
    """The compiled step indexes each vehicle's own gains and state: a batch of six with six gain
    sets gives what six single-vehicle controllers give, over steps that keep the integrators busy."""
    from dataclasses import replace

    from st3m.sim.frames import quat_from_euler

    rng = np.random.default_rng(0)
    n = 6
    gl = [
        replace(PIDGains(), pos_xy_kp=1.0 + 0.3 * i, att_rp_kp=40.0 + 5 * i, vel_ff=0.1 * i) for i in range(n)
    ]
    batch = DualLoopPID(vehicle, gl)
    alone = [DualLoopPID(vehicle, g) for g in gl]
    for _ in range(60):
        q = quat_from_euler(rng.normal(0, 0.3, n), rng.normal(0, 0.3, n), rng.uniform(-3, 3, n))
        st = FlightState(
            rng.normal(0, 3, (n, 3)) - [0, 0, 2], rng.normal(0, 4, (n, 3)), q, rng.normal(0, 1, (n, 3))
        )
        tgt = rng.normal(0, 3, (n, 3)) - [0, 0, 2]
        got = batch.command(st, tgt)
        for i, pid in enumerate(alone):
            one = FlightState(
                st.pos[i : i + 1], st.vel_body[i : i + 1], st.quat[i : i + 1], st.omega[i : i + 1]
            )
            np.testing.assert_allclose(got[i], pid.command(one, tgt[i : i + 1])[0], rtol=0, atol=1e-12)
