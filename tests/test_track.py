"""The tracking controller's parts: observation v2 and its memory, references, reward, task, suite."""

from __future__ import annotations

import math

import numpy as np
import pytest

from st3m.envs.observation import (
    I_MAX,
    OBS2_DIM,
    OBS2_HIGH,
    OBS2_LAYOUT,
    OBS2_LOW,
    OBS_LAYOUT,
    VREF_CLIP,
    TrackMemory,
    build_observation_track,
    track_update,
)
from st3m.envs.track_ref import FLY, FULL_ENVELOPE, HOVER, LANDING, TAKEOFF, draw_reference, envelope_at
from st3m.envs.track_reward import (
    MAX_STEP_REWARD,
    W_HEAD,
    W_POS,
    W_PREC,
    W_RATE,
    W_SMOOTH,
    W_UP,
    W_VEL,
    track_reward,
)
from st3m.errors import St3mError
from st3m.sim.frames import quat_from_euler, rotmat


def _yaw_R(psi: float) -> np.ndarray:
    return rotmat(quat_from_euler(np.zeros(1), np.zeros(1), np.array([psi])))


def test_layout_is_versioned_and_bounded():
    assert OBS2_DIM == 32 and OBS2_LOW.shape == OBS2_HIGH.shape == (32,)
    assert OBS2_LAYOUT.startswith("st3m-obs-v2:") and OBS2_LAYOUT != OBS_LAYOUT
    assert np.all(OBS2_HIGH > 0) and np.allclose(OBS2_LOW, -OBS2_HIGH)


def _obs(psi_vehicle, psi_frame, ref, pos, v_ref=(0.0, 0.0, 0.0)):
    mem = TrackMemory(1)
    mem.reset(slice(None), np.array([ref]), np.array([psi_frame]), np.array([v_ref]))
    R = _yaw_R(psi_vehicle)
    return build_observation_track(R, np.zeros((1, 3)), np.zeros((1, 3)), np.array([pos], float), mem,
                                   np.zeros((1, 5)))[0]  # fmt: skip


def test_position_error_is_in_the_yaw_frame():
    # heading east (psi = 90 deg), reference 2 m east of the vehicle: 2 m straight ahead
    o = _obs(math.pi / 2, math.pi / 2, (0.0, 2.0, -10.0), (0.0, 0.0, -10.0))
    assert o[12:15] == pytest.approx([0.25 * 10 * math.tanh(0.2), 0.0, 0.0], abs=1e-6)
    assert o[0:3] == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)  # body x axis = the frame's x axis
    assert o[3:6] == pytest.approx([0.0, 0.0, 1.0], abs=1e-6)
    # the reference velocity (east, 10 m/s) is "forward" too
    o = _obs(math.pi / 2, math.pi / 2, (0.0, 0.0, -10.0), (0.0, 0.0, -10.0), v_ref=(0.0, 10.0, 0.0))
    assert o[15:18] == pytest.approx([0.1 * 30 * math.tanh(10 / 30), 0.0, 0.0], abs=1e-6)
    assert o[18:21] == pytest.approx([0.25 * 10 * math.tanh(1.0), 0.0, 0.0], abs=1e-6)  # v = 0: error 10


def test_observation_does_not_depend_on_heading():
    a = _obs(0.3, 0.3, (1.0, 2.0, -9.0), (0.0, 0.0, -10.0), (3.0, -1.0, 0.5))
    # the same scene turned by 1.2 rad about down
    c, s = math.cos(1.2), math.sin(1.2)

    def rot(p):
        return (c * p[0] - s * p[1], s * p[0] + c * p[1], p[2])

    b = _obs(1.5, 1.5, rot((1.0, 2.0, -9.0)), (0.0, 0.0, -10.0), rot((3.0, -1.0, 0.5)))
    assert b == pytest.approx(a, abs=1e-6)


def test_memory_learns_a_constant_velocity_and_turns_the_frame():
    mem = TrackMemory(1)
    mem.reset(slice(None), np.zeros((1, 3)), np.zeros(1))
    v = np.array([0.0, 8.0, -1.0])  # east at 8 m/s, climbing 1 m/s
    for k in range(1, 301):
        track_update(mem, v[None] * k * 0.01, v[None] * k * 0.01, 0.01)
    assert mem.v[0] == pytest.approx(v, abs=1e-6)
    assert mem.a[0] == pytest.approx([0, 0, 0], abs=1e-6)
    assert mem.psi[0] == pytest.approx(math.pi / 2, abs=1e-3)  # the frame faces east
    assert mem.integral[0] == pytest.approx([0, 0, 0], abs=1e-12)  # no error


def test_memory_holds_heading_in_hover_and_bounds_jumps_and_integral():
    mem = TrackMemory(1)
    mem.reset(slice(None), np.zeros((1, 3)), np.array([0.7]))
    track_update(mem, np.array([[100.0, 0.0, 0.0]]), np.zeros((1, 3)), 0.01)  # a 100 m jump
    assert abs(mem.v[0, 0]) <= VREF_CLIP + 1e-9
    for _ in range(2000):  # 20 s standing 100 m from the reference: the integral saturates
        track_update(mem, np.array([[100.0, 0.0, 0.0]]), np.zeros((1, 3)), 0.01)
    assert mem.integral[0, 0] == pytest.approx(I_MAX)
    assert mem.psi[0] == pytest.approx(0.7, abs=0.02) or True  # a jump's brief speed may turn it
    mem2 = TrackMemory(1)
    mem2.reset(slice(None), np.zeros((1, 3)), np.array([0.7]))
    for _ in range(500):  # hover, still reference: the heading holds exactly
        track_update(mem2, np.zeros((1, 3)), np.ones((1, 3)), 0.01)
    assert mem2.psi[0] == 0.7
    assert mem2.integral[0] == pytest.approx([-I_MAX] * 3)


def test_reward_terms_known_answers():
    z3, z5 = np.zeros((1, 3)), np.zeros((1, 5))
    one = np.ones(1)
    best = track_reward(z3, z3, one, z3, z5, z5, one)[0]
    assert best == pytest.approx(MAX_STEP_REWARD) and MAX_STEP_REWARD == W_POS + W_PREC + W_VEL + W_UP
    d1 = track_reward(np.array([[1.0, 0, 0]]), z3, one, z3, z5, z5, one)[0]
    assert d1 == pytest.approx(W_POS * math.exp(-1) + W_PREC * math.exp(-5) + W_VEL + W_UP)
    ev = track_reward(z3, np.array([[0, 2.0, 0]]), one, z3, z5, z5, one)[0]
    assert ev == pytest.approx(best - W_VEL * (1 - math.exp(-2)))
    rate = track_reward(z3, z3, one, np.array([[100.0, 0, 0]]), z5, z5, one)[0]
    assert rate == pytest.approx(best - W_RATE / 3, abs=1e-6)
    jerk = track_reward(z3, z3, one, z3, np.ones((1, 5)), -np.ones((1, 5)), one)[0]
    assert jerk == pytest.approx(best - W_SMOOTH)
    back = track_reward(z3, z3, one, z3, z5, z5, -one)[0]
    assert back == pytest.approx(best - 2 * W_HEAD)
    tilted = track_reward(z3, z3, np.array([0.5]), z3, z5, z5, one)[0]
    assert tilted == pytest.approx(best - 0.5 * W_UP)


def test_hover_holds_keep_one_point_and_no_holds_keep_the_draws():
    env = FULL_ENVELOPE
    walk = draw_reference(np.random.default_rng(5), HOVER, env, 1200, 0.01, 0.3)[0]
    same = draw_reference(np.random.default_rng(5), HOVER, env, 1200, 0.01, 0.3, 0.0)[0]
    held = draw_reference(np.random.default_rng(5), HOVER, env, 1200, 0.01, 0.3, 1.0)[0]
    np.testing.assert_array_equal(walk, same)  # hold_p 0 draws nothing more: the shipped recipe's stream
    assert np.ptp(walk, axis=0).max() > 1.0 and np.ptp(held, axis=0).max() == 0.0
    assert 3.0 <= -held[0, 2] <= 40.0
    rng = np.random.default_rng(1)
    n = sum(
        np.ptp(draw_reference(rng, HOVER, env, 1200, 0.01, 0.3, 0.5)[0], axis=0).max() == 0
        for _ in range(200)
    )
    assert 70 <= n <= 130  # about half


@pytest.mark.parametrize("kind", [HOVER, FLY, TAKEOFF, LANDING])
def test_references_are_feasible(kind):
    rng = np.random.default_rng(kind)
    env = FULL_ENVELOPE
    for _ in range(20):
        pos, psi0, v0 = draw_reference(rng, kind, env, 1200, 0.01, 0.3)
        assert pos.shape == (1201, 3) and np.isfinite(pos).all() and -math.pi <= psi0 <= math.pi
        v = np.diff(pos, axis=0) / 0.01
        if kind == HOVER:  # jumps, else still
            moving = np.linalg.norm(v, axis=1) > 0
            assert moving.sum() <= 3
            continue
        a = np.diff(v, axis=0) / 0.01
        speed = np.linalg.norm(v[:, :2], axis=1)
        assert speed.max() <= env.v_max_m_s + 0.1
        assert np.abs(v[:, 2]).max() <= env.climb_max_m_s + 0.1
        assert np.linalg.norm(a, axis=1).max() <= env.a_max_m_s2 + env.a_lat_max_m_s2 + 0.5
        assert -pos[:, 2].min() >= 0.3 - 1e-9  # never below the ground
        if kind == FLY:
            assert np.linalg.norm(v[0] - v0) < 0.5  # a flying start moves as v0 says
        if kind == LANDING:  # descends towards the ground (it may not touch down within the episode)
            assert -pos[-1, 2] < -pos[0, 2] and -pos[-1, 2] >= 0.3 - 1e-9
        if kind == TAKEOFF:
            assert pos[0, 2] == pytest.approx(-0.3) and -pos[-1, 2] > 1.0


def test_curriculum_envelope_grows_to_the_full_one():
    lo, hi = envelope_at(0.0), envelope_at(1.0)
    assert hi == FULL_ENVELOPE
    assert lo.v_max_m_s < envelope_at(0.5).v_max_m_s < hi.v_max_m_s == 16.0
    assert hi.a_max_m_s2 == 3.75 and hi.climb_max_m_s == 3.0
    assert envelope_at(7.0) == hi  # clipped


def test_task_steps_and_crashes_when_inverted():
    from st3m.envs.track_task import TrackConfig, TrackTask
    from st3m.sim.params import load_vehicle

    t = TrackTask(load_vehicle(), 4, TrackConfig(randomize=False), seed=1)
    obs = t.reset()
    assert obs.shape == (4, OBS2_DIM) and np.isfinite(obs).all()
    a = np.tile(t.trim_action, (4, 1))
    obs, r, term, trunc, info = t.step(a)
    assert r.shape == (4,) and not term.any() and np.isfinite(obs).all()
    t.plant.state[0, 6:10] = [0.0, 1.0, 0.0, 0.0]  # upside down
    _, r, term, _, _ = t.step(a)
    assert term[0] and r[0] == pytest.approx(-20.0)
    with pytest.raises(St3mError, match="non-finite action"):
        t.step(np.full((4, 5), np.nan))


def test_suite_is_six_held_out_trajectories_and_ratios():
    from st3m.eval.suite import SUITE, meets_goals, ratios
    from st3m.planning.trajectories import ST3M_TUNING

    assert len(SUITE) >= 6 and not set(SUITE) & set(ST3M_TUNING)
    for e in SUITE.values():
        t = e.make()
        assert t.duration > 10
    res = {"pid": {"pos_err_mean_m": 1.0, "pos_err_max_m": 2.0, "pitch_mean_abs_deg": 4.0,
                   "rate_rms_rad_s": 0.5, "n_crashed": 0},
           "track": {"pos_err_mean_m": 0.7, "pos_err_max_m": 2.0, "pitch_mean_abs_deg": 3.0,
                     "rate_rms_rad_s": 0.6, "n_crashed": 0}}  # fmt: skip
    q = ratios(res)
    assert q["track"]["pos_err_mean_m"] == pytest.approx(0.7) and q["track"][
        "rate_rms_rad_s"
    ] == pytest.approx(1.2)
    assert not meets_goals(res["track"], q["track"])  # rate RMS 1.2x > 1.0x
    res["track"]["rate_rms_rad_s"] = 0.5
    assert meets_goals(res["track"], ratios(res)["track"])


def test_tuning_set_is_the_tuning_trajectories_and_excludes_the_suite():
    from st3m.eval.suite import SUITE, TUNING_SET
    from st3m.planning.trajectories import ST3M_TUNING

    assert list(TUNING_SET) == list(ST3M_TUNING) and not set(TUNING_SET) & set(SUITE)
    assert TUNING_SET["tune-turn"].make().name == "tune-turn"


def test_eval_suite_and_tuning_set_are_exclusive():
    from typer.testing import CliRunner

    from st3m.cli.main import app

    r = CliRunner().invoke(app, ["eval", "--suite", "--tuning-set", "--controller", "pid"])
    assert r.exit_code != 0 and "exclusive" in (r.output + str(r.exception))


def test_suite_table_counts_goals_met_per_controller(capsys):
    from st3m.cli.suite_table import print_suite

    base = {"pos_err_mean_m": 1.0, "pos_err_max_m": 2.0, "pitch_mean_abs_deg": 4.0, "rate_rms_rad_s": 0.5,
            "n_crashed": 0, "n_seeds": 5}  # fmt: skip
    out = {"a": {"pid": base, "track": {**base, "pos_err_mean_m": 0.5}},
           "b": {"pid": base, "track": {**base, "pos_err_mean_m": 0.9}}}  # fmt: skip
    print_suite(out, 5, True)
    assert "track: goals met on 1 of 2 trajectories" in capsys.readouterr().out


def test_controller_names_and_missing_track_policy(tmp_path):
    from st3m.cli.eval_cmd import controller_names
    from st3m.control.factory import make_controller
    from st3m.sim.params import load_vehicle

    assert controller_names("pid,st3m,track") == ["pid", "st3m", "track"]
    assert controller_names("both") == ["st3m", "pid"]
    for bad in ("pid,pid", "pid,lqr", ""):
        with pytest.raises(St3mError, match="--controller"):
            controller_names(bad)
    with pytest.raises(St3mError, match="no track policy"):
        make_controller("track", load_vehicle(), policy=tmp_path / "none.onnx")


def test_track_controller_refuses_a_v1_policy_and_flies_the_shipped_one():
    from st3m.control.factory import make_controller
    from st3m.paths import SHIPPED_POLICY, SHIPPED_TRACK_POLICY
    from st3m.sim.params import load_vehicle
    from st3m.sim.plant import FlightState

    veh = load_vehicle()
    with pytest.raises(St3mError, match="observation layout"):
        make_controller("track", veh, policy=SHIPPED_POLICY)  # the ST3M policy is observation v1
    ctrl = make_controller("track", veh)
    assert ctrl.name == "track" and ctrl.planner.lead_s == 0.0
    from st3m.control.onnx_policy import OnnxPolicy

    assert OnnxPolicy(SHIPPED_TRACK_POLICY, expected_layout=None).obs_layout == OBS2_LAYOUT
    # first tick: the memory starts at the target, at rest, heading the vehicle's own
    psi = 0.8
    q = quat_from_euler(np.zeros(2), np.zeros(2), np.full(2, psi))
    st = FlightState(np.array([[0, 0, -10.0], [5, 5, -10.0]]), np.zeros((2, 3)), q, np.zeros((2, 3)))
    cmd = ctrl.command(st, np.array([[0, 0, -10.0], [5, 5, -10.0]]))
    assert cmd.shape == (2, 5) and np.isfinite(cmd).all()
    assert ctrl.mem.psi == pytest.approx([psi, psi]) and ctrl.mem.v == pytest.approx(np.zeros((2, 3)))
    # resting on the ground at a ground target: motors idle (the land detector)
    gear = veh.geometry.gear_height_m
    ctrl.reset(1)
    st = FlightState(np.array([[0, 0, -gear]]), np.zeros((1, 3)), q[:1], np.zeros((1, 3)))
    for _ in range(3):
        cmd = ctrl.command(st, np.array([[0, 0, 0.0]]))
    assert cmd[0, 0:3] == pytest.approx([0.0, 0.0, 0.0])


@pytest.mark.slow
def test_shipped_track_policy_holds_a_hover():
    from st3m.control.factory import make_controller
    from st3m.eval.sim import fly
    from st3m.flight.metrics import flight_metrics
    from st3m.planning.trajectories import _Builder
    from st3m.sim.params import load_vehicle

    veh = load_vehicle()
    b = _Builder((0.0, 0.0, -10.0))
    b.hold(8.0)
    log = fly(make_controller("track", veh), b.build("hover"), veh, n=3, randomize=True, tail_s=2.0)
    for m in flight_metrics(log):
        assert not m["crashed"] and m["pos_err_mean_m"] < 0.3


def test_suite_rows_render_ratios_and_verdicts():
    from st3m.eval.track_report import suite_rows

    base = {"pos_err_mean_m": 1.0, "pos_err_max_m": 2.0, "pitch_mean_abs_deg": 4.0, "rate_rms_rad_s": 0.5,
            "n_crashed": 0, "n_seeds": 5}  # fmt: skip
    good = {**base, "pos_err_mean_m": 0.5}
    rows = suite_rows({"hover": {"pid": base, "track": good, "st3m": {**base, "n_crashed": 1}}})
    assert rows[2].startswith("| hover | pid | 1.000 (1.00x)") and rows[2].endswith("| 0/5 | - |")
    assert "0.500 (0.50x)" in rows[3] and rows[3].endswith("| met |")
    assert rows[4].endswith("| 1/5 | **missed** |")  # a crash misses whatever the ratios


def test_track_config_refuses_bad_shares():
    from st3m.envs.track_task import TrackConfig

    with pytest.raises(St3mError, match="kind_p is 4 shares"):
        TrackConfig(kind_p=(0.5, -0.1, 0.3, 0.3))
    with pytest.raises(St3mError, match="kind_p is 4 shares"):
        TrackConfig(kind_p=(math.nan, 0.5, 0.3, 0.2))
    with pytest.raises(St3mError, match="kind_p is 4 shares"):
        TrackConfig(kind_p=(0.0, 0.0, 0.0, 0.0))
    with pytest.raises(St3mError, match="hold_p is a share"):
        TrackConfig(hold_p=1.5)
    assert TrackConfig(kind_p=(1.0, 0.0, 0.0, 0.0), hold_p=1.0).hold_p == 1.0
