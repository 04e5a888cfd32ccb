"""End to end: the ground station and the sim-device over a pty, through the real protocol (accelerated).

Each flight is a sim-device child process (``st3m sim-device``) and the
ground station (``GroundStation``, in this process or as ``st3m link``).
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from st3m.control.factory import DEFAULT_POLICY, make_controller
from st3m.eval.run import evaluate
from st3m.link.log import read_log
from st3m.link.loop import LinkConfig
from st3m.link.session import fly_sim
from st3m.planning.trajectories import load_trajectory
from st3m.sim.params import load_vehicle
from st3m.simdevice.launch import free_udp_port

pytestmark = pytest.mark.slow  # end-to-end flights through the sim-device and the ground station

TOL = 0.10  # the bound: tracking metrics within 10 % of st3m eval
COMPARED = ("pos_err_mean_m", "pos_err_max_m", "pitch_mean_abs_deg", "pitch_max_abs_deg", "rate_rms_rad_s",
            "time_to_finish_s")  # fmt: skip


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def transition():
    return load_trajectory("transition")


def _truth(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.open()]


def _agree(eval_m: dict, link_m: dict) -> dict[str, float]:
    rel = {}
    for k in COMPARED:
        a, b = eval_m[k], link_m[k]
        assert a is not None and b is not None, (k, a, b)
        rel[k] = abs(b - a) / abs(a)
    return rel


@pytest.mark.parametrize("name", ["pid", "st3m"])
def test_transition_through_link_matches_eval(name, vehicle, transition, tmp_path):
    if name == "st3m" and not DEFAULT_POLICY.is_file():
        pytest.skip(f"no shipped policy at {DEFAULT_POLICY} yet")
    ref, _ = evaluate([make_controller(name, vehicle)], transition, vehicle, seeds=1)
    e = ref[name]["per_seed"][0]
    assert not e["crashed"]
    # The pure simulator's state is exact, so the device's IMU is too (--ideal-imu): this compares
    # the protocol, firmware and ground-station path, not sensor noise (which the randomised
    # evaluation and the impairment tests below cover).
    res, dev = fly_sim(make_controller(name, vehicle), transition, vehicle, tmp_path, seed=0,
                       device_args=["--ideal-imu"])  # fmt: skip
    assert res.reason == "finished", res.events
    assert dev is not None and dev["state"] == "DISARMED"
    assert not res.metrics["crashed"]
    rel = _agree(e, res.metrics)
    assert max(rel.values()) <= TOL, {k: (e[k], res.metrics[k], round(v, 3)) for k, v in rel.items()}
    # every telemetry frame answered by one command, none rejected, nothing lost on a clean link
    assert dev["firmware"]["crc_errors"] == 0 and dev["firmware"]["rejected_commands"] == 0
    assert res.counters["rx_crc_errors"] == 0 and res.counters["bad_commands"] == 0
    meta = next(r for r in read_log(res.log) if r["k"] == "meta")  # the flight records what flew
    if name == "st3m":
        assert meta["target_integral"]["gain_per_s"] > 0 and meta["heading_follow"]["speed_on_m_s"] > 0
    else:
        assert "target_integral" not in meta


def test_link_cut_failsafe_then_reconnect(vehicle, transition, tmp_path):
    # cut at 12 s (accelerating north at 10 m) for 25 s: hold, descend, disarm; then the port comes back
    res, dev = fly_sim(make_controller("pid", vehicle), transition, vehicle, tmp_path, speed=25.0,
                       device_args=["--cut-at", "12", "--cut-for", "25"], tag="cut")  # fmt: skip
    truth = _truth(tmp_path / "cut.truth.jsonl")
    ev = [r for r in truth if r["k"] == "event"]
    cut = next(r for r in ev if r["what"] == "cut_start")
    states = [r for r in ev if r["what"] == "state"]
    hold = next(r for r in states if r["state"] == "FAILSAFE_HOLD")
    assert hold["t_us"] >= cut["t_us"]
    assert hold["last_rx_us"] <= cut["t_us"]
    assert hold["t_us"] - hold["last_rx_us"] <= 110_000, hold
    after = [r["state"] for r in states if r["t_us"] >= hold["t_us"]]
    assert after[:3] == ["FAILSAFE_HOLD", "FAILSAFE_DESCEND", "DISARMED"], after
    landed = next(r for r in truth if r["k"] == "tel" and r["t_us"] >= states[-1]["t_us"])
    assert -landed["pos"][2] < 0.2  # disarmed on the ground (touchdown), not in the air
    # the ground station said so, reopened the port when it came back, and ended the flight
    assert "link_lost" in res.events and "reopened" in res.events
    assert res.events.index("link_lost") < res.events.index("reopened")
    assert res.reason == "vehicle_disarmed"
    assert res.counters["link_losses"] >= 1 and res.counters["reopens"] >= 1


class _CountingController:
    """A controller that counts its calls (the ground station's control periods)."""

    def __init__(self, inner) -> None:
        self.inner, self.calls = inner, 0
        self.name, self.dt, self.planner = inner.name, inner.dt, inner.planner

    def reset(self, n: int) -> None:
        self.inner.reset(n)

    def command(self, state, targets):
        self.calls += 1
        return self.inner.command(state, targets)


def test_corrupted_bytes_both_directions(vehicle, transition, tmp_path):
    ctl = _CountingController(make_controller("pid", vehicle))
    res, dev = fly_sim(ctl, transition, vehicle, tmp_path,
                       device_args=["--corrupt", "0.01", "--seed", "4"], tag="corrupt")  # fmt: skip
    assert res.reason == "finished", res.events
    assert not res.metrics["crashed"]
    # about a tenth of the TELEMETRY frames are lost; the controller still runs every 10 ms period (the
    # lost ones caught up), so its target velocity never sees two periods of motion as one. Without
    # the catch-up this flight's max error was 2.9 m (7-82 m with other gains); with it 0.23 m on an
    # idle machine. On a loaded one the full-speed sim-device also sees late commands (failsafe holds
    # of its own): 1.2-1.6 m measured with two CPU hogs beside the test, hence the bound.
    assert res.counters["caught_up_ticks"] > 50
    ticks = [r for r in read_log(res.log) if r["k"] == "tick"]
    periods = round((ticks[-1]["t"] - ticks[0]["t"]) / 0.01) + 1
    assert abs(ctl.calls - periods) <= 0.01 * periods + 2, (ctl.calls, periods)
    assert res.metrics["pos_err_max_m"] < 2.0
    # errors counted on both sides
    assert dev["downlink"]["bytes_corrupted"] > 0 and dev["uplink"]["bytes_corrupted"] > 0
    assert dev["firmware"]["crc_errors"] + dev["firmware"]["framing_errors"] > 0
    assert res.counters["rx_crc_errors"] + res.counters["rx_framing_errors"] > 0
    # no corrupted command applied: each command the vehicle applied is one the ground station sent
    sent = {}
    for r in read_log(res.log):
        if r["k"] == "tick":
            sent[r["cmd_seq"]] = r["cmd"]
        elif r["k"] == "cmd" and r["type"] == "command":
            sent[r["seq"]] = r["values"]
    f32 = lambda xs: [struct.unpack("<f", struct.pack("<f", x))[0] for x in xs]  # noqa: E731
    applied = [r for r in _truth(tmp_path / "corrupt.truth.jsonl") if r["k"] == "tel" and r["state"] == 1]
    assert len(applied) > 1000
    for r in applied:
        assert r["last_cmd_seq"] in sent, r
        assert f32(sent[r["last_cmd_seq"]]) == f32(r["applied"]), r


def test_policy_with_another_observation_layout_is_refused(tmp_path):
    onnx = pytest.importorskip("onnx")
    src = DEFAULT_POLICY if DEFAULT_POLICY.is_file() else None
    if src is None:
        pytest.importorskip("stable_baselines3")
        import gymnasium as gym
        import numpy as np
        from stable_baselines3 import PPO

        from st3m.envs.observation import OBS_HIGH, OBS_LOW
        from st3m.export.onnx import export_onnx
        from st3m.train.policy import policy_kwargs

        class Spaces(gym.Env):
            observation_space = gym.spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
            action_space = gym.spaces.Box(-1.0, 1.0, (5,), dtype=np.float32)

        m = PPO("MlpPolicy", Spaces(), policy_kwargs=policy_kwargs(), seed=0, device="cpu", n_steps=64)
        src = Path(export_onnx(m, tmp_path / "ok", vehicle=load_vehicle(), run_id="layout-test")["path"])
    model = onnx.load(str(src))
    for p in model.metadata_props:
        if p.key == "st3m.obs_layout":
            p.value = "st3m-obs-v0:quat(4),v_world(3),omega(3),dp(3),prev(5)"
    bad = tmp_path / "bad.onnx"
    onnx.save(model, str(bad))
    port = tmp_path / "no-such-port"  # never opened: the policy is refused first
    cmd = [sys.executable, "-m", "st3m.cli.main", "link", "--port", str(port), "--policy", str(bad), "--yes"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "observation layout" in r.stderr and "cannot open" not in r.stderr


def test_vanished_port_at_start_is_a_clear_error(tmp_path, vehicle, transition):
    from st3m.errors import St3mError
    from st3m.link.loop import GroundStation

    port = tmp_path / "nothing"
    cfg = LinkConfig(port=str(port), position_source=f"udp://127.0.0.1:{free_udp_port()}",
                     yes=True, connect_timeout_s=0.3, status=False, log=tmp_path / "f.jsonl")  # fmt: skip
    gs = GroundStation(cfg, vehicle, make_controller("pid", vehicle), transition)
    t0 = time.monotonic()
    with pytest.raises(St3mError, match="cannot open") as err:
        gs.run()
    waited = time.monotonic() - t0
    # it kept trying for the connect timeout (a port may appear late), then gave up with a clear message
    assert cfg.connect_timeout_s <= waited < cfg.connect_timeout_s + 5.0, waited
    assert str(port) in str(err.value) and "sim-device" in str(err.value)
    end = read_log(cfg.log)[-1]
    assert end["k"] == "end" and end["reason"] == "error" and end["counters"]["commands_sent"] == 0
