"""Controllers' latency ranges, the pre-arm link check and the latency sweep's pure parts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.control.latency import LatencyRange, latency_from_run_config, latency_from_toml, parse_latency
from st3m.control.pid import PIDGains, gains_toml
from st3m.errors import St3mError
from st3m.link.latency_sweep import Radio, parse_modes, summarise
from st3m.link.prearm import PrearmLimits, link_reasons
from st3m.sim.params import load_vehicle

RANGE = LatencyRange((0.0, 30.0), (("ground", 30.0), ("ground+predictor", 100.0)), "bench")


def test_shipped_controllers_carry_their_range() -> None:
    v = load_vehicle()
    for name in ("pid", "st3m"):
        lat = make_controller(name, v).latency
        assert isinstance(lat, LatencyRange)
        assert lat.trained_ms[0] == 0 and lat.trained_ms[1] > 0
        assert lat.holds("ground") is not None


def test_gains_file_round_trip(tmp_path) -> None:
    text = gains_toml(PIDGains(), {"command": "x"}, {"trained_round_trip_ms": [0, 120],
                      "holds_round_trip_ms": {"ground": 40, "ground+predictor": 100}})  # fmt: skip
    p = tmp_path / "g.toml"
    p.write_text(text)
    lat = latency_from_toml(p)
    assert lat.trained_ms == (0.0, 120.0)
    assert lat.holds("ground+predictor") == 100.0 and lat.holds("onboard") is None


def test_run_config(tmp_path) -> None:
    (tmp_path / "run_config.json").write_text(json.dumps({"latency": {"trained_round_trip_ms": [0, 30]}}))
    assert latency_from_run_config(tmp_path / "policy.onnx").trained_ms == (0.0, 30.0)
    assert latency_from_run_config(tmp_path / "none" / "policy.onnx") is None


@pytest.mark.parametrize(
    "table",
    [[], {"trained_round_trip_ms": [30, 0]}, {"trained_round_trip_ms": [0]},
     {"trained_round_trip_ms": [0, 30], "holds_round_trip_ms": {"ground": -1}}],
)  # fmt: skip
def test_bad_tables_refused(table) -> None:
    with pytest.raises(St3mError):
        parse_latency(table, "here")


def test_prearm_passes_within_range() -> None:
    assert link_reasons(25.0, 3.0, 50, RANGE, "ground", "pid") == []
    assert link_reasons(90.0, 3.0, 50, RANGE, "ground+predictor", "pid") == []


def test_prearm_refuses_with_the_fix() -> None:
    (r,) = link_reasons(80.0, 12.0, 50, RANGE, "ground", "pid")
    assert r.key == "link_latency"
    assert "80 ms" in r.reason and "30 ms" in r.reason and "--predict" in r.reason
    assert "\n" not in r.reason
    (r,) = link_reasons(150.0, 12.0, 50, RANGE, "ground+predictor", "pid")
    assert "shorten the link" in r.reason
    on_board = LatencyRange((0.0, 30.0), (("ground", 30.0), ("onboard", 300.0)), "bench")
    (r,) = link_reasons(150.0, 12.0, 50, on_board, "ground", "pid")
    assert "--mode onboard (holds 300 ms" in r.reason and "onboard_controller must be pid" in r.reason


def test_prearm_waits_for_samples_and_can_be_off() -> None:
    assert link_reasons(500.0, 0.0, 3, RANGE, "ground", "pid") == []  # too few samples to judge
    assert link_reasons(500.0, 0.0, 50, None, "ground", "pid") == []  # no range: not checked
    assert link_reasons(500.0, 0.0, 50, RANGE, "ground", "pid", PrearmLimits(check_latency=False)) == []


def test_radio_device_args() -> None:
    r = Radio(100.0, 20.0, 0.05, 4.0, 0.01)
    assert r.device_args() == ["--latency-ms", "40", "--jitter-ms", "10", "--burst-loss", "0.05",
                               "--burst-len", "4", "--corrupt", "0.01"]  # fmt: skip
    assert Radio(10.0, 20.0, 0, 4, 0).device_args() == ["--latency-ms", "0", "--jitter-ms", "5"]
    with pytest.raises(St3mError):
        Radio(-1.0)


def test_modes() -> None:
    assert [m.name for m in parse_modes("ground, ground+predictor")] == ["ground", "ground+predictor"]
    assert parse_modes("ground+predictor")[0].predict
    assert parse_modes("onboard")[0].link_mode == "onboard" and not parse_modes("onboard")[0].predict
    with pytest.raises(St3mError, match="choose from"):
        parse_modes("sideways")
    with pytest.raises(St3mError):
        parse_modes("")


def _cell(ok: bool, rtt: float, err: float) -> dict:
    return {"ok": ok, "rtt_ms": rtt, "failed": [] if ok else ["transition seed 0: inverted"],
            "trajectories": {"transition": {"pos_err_mean_m": err, "pos_err_max_m": 2 * err,
                                            "rtt_measured_ms": rtt}}}  # fmt: skip


def test_recommended_mode_per_controller() -> None:
    from st3m.link.latency_sweep import RECOMMENDED_MODES, resolve_mode

    (m,) = parse_modes("recommended")
    assert resolve_mode(m, "st3m").link_mode == "onboard"
    assert resolve_mode(m, "pid").link_mode == "onboard"  # the PID's C port (st3m_pid) flies on board
    assert resolve_mode(m, "track").link_mode == "onboard"  # it flies on board through the radio
    assert resolve_mode(parse_modes("ground")[0], "st3m").name == "ground"  # a named mode stays
    assert set(RECOMMENDED_MODES) == {"st3m", "pid", "track"}
    with pytest.raises(St3mError, match="recommended"):
        parse_modes("best")


def test_summary_largest_held_and_ratio() -> None:
    rows = [{"controller": "pid", "mode": "ground", "reference": _cell(True, 0, 0.2),
             "cells": [_cell(True, 40, 0.25), _cell(True, 80, 0.3), _cell(False, 100, 2.0)]}]  # fmt: skip
    (s,) = summarise(rows)
    assert s["max_rtt_ms"] == 80
    assert s["first_failure"]["rtt_ms"] == 100
    assert s["trajectories"]["transition"]["ratio"] == pytest.approx(1.5)
    rows[0]["cells"] = [_cell(False, 40, 1.0)]
    (s,) = summarise(rows)
    assert s["max_rtt_ms"] is None and s["trajectories"]["transition"]["ratio"] is None


class _Hover:
    name = "hover"
    dt = 0.01

    def __init__(self, vehicle, latency) -> None:
        from st3m.sim.trim import hover_trim

        self.cmd = np.asarray(hover_trim(vehicle).command, dtype=np.float64)
        self.latency = latency

    def reset(self, n: int) -> None:
        pass

    def command(self, state, targets):
        return self.cmd.copy()


def _wait_phase(delay_frames: int, frames: int = 40):
    """A vehicle at rest that applies each COMMAND ``delay_frames`` telemetry frames after it was sent."""
    from st3m.link.position import PositionSample
    from st3m.link.supervisor import Supervisor, SupervisorConfig
    from st3m.planning.balancepath import BalanceConfig
    from st3m.planning.trajectories import Trajectory
    from st3m.protocol.messages import Command, Telemetry

    v = load_vehicle()
    traj = Trajectory("hop", np.arange(3) * 3.0, np.array([(0, 0, 0), (0, 0, -3), (0, 0, 0)], float), True)
    sup = Supervisor(
        SupervisorConfig(yes=True, attitude="onboard"), v, _Hover(v, RANGE), traj, BalanceConfig(lead_s=0.0)
    )
    gear = v.geometry.gear_height_m
    sent: list[int] = []
    for k in range(frames):
        lcs = sent[k - delay_frames] if k - delay_frames >= 0 else 0xFFFF
        tel = Telemetry(
            1_000_000 + 10_000 * k, (0.0, 0.0, -9.80665), (0.0, 0.0, 0.0), (1.0, 0, 0, 0), lcs, 0, 0
        )
        s = PositionSample(k, tel.time_us, True, np.array([0.0, 0.0, -gear]), np.zeros(3), 0.0)
        out = sup.on_telemetry(k, tel, s, 0.01)
        sent.append(next(f.seq for f in out.frames if isinstance(f.msg, Command)))
    return sup


def test_supervisor_refuses_a_slow_link_before_arming() -> None:
    from st3m.link.supervisor import Phase

    sup = _wait_phase(8)
    assert sup.rtt.figures().rtt_ms == pytest.approx(80.0)
    assert sup.phase is Phase.WAIT
    assert [r.key for r in sup.refusals] == ["link_latency"]


def test_supervisor_arms_on_a_fast_link() -> None:
    from st3m.link.supervisor import Phase

    sup = _wait_phase(2)
    assert sup.rtt.figures().rtt_ms == pytest.approx(20.0)
    assert sup.phase is Phase.ARM


def test_sweep_skips_controllers_without_an_onboard_version(monkeypatch) -> None:
    import st3m.link.latency_sweep as ls
    from st3m.link.latency_sweep import sweep

    monkeypatch.setattr(ls, "ONBOARD_CONTROLLERS", ("st3m", "pid"))  # as if track had no C version

    said: list[str] = []
    rows = sweep(
        ["track"], parse_modes("onboard"), ["transition"], [100.0], [0], Radio(), progress=said.append
    )
    assert rows == [] and said == ["track onboard: skipped (no on-board version)"]


def test_flight_line_says_the_verdict_and_figures() -> None:
    from st3m.link.latency_sweep import flight_line

    f = {"controller": "st3m", "mode": "onboard", "trajectory": "transition", "seed": 3,
         "radio": {"rtt_ms": 100.0}, "ok": True, "crash": "", "reason": "finished",
         "pos_err_mean_m": 0.8312, "pos_err_max_m": 3.04, "link": {"rtt_ms": 130.0}}  # fmt: skip
    assert flight_line(f) == (
        "st3m onboard transition seed 3 rtt 100 ms: ok, mean 0.83 max 3.04 m (measured rtt 130 ms)"
    )
    bad = {**f, "ok": False, "crash": "inverted", "pos_err_mean_m": None, "link": None}
    assert flight_line(bad) == "st3m onboard transition seed 3 rtt 100 ms: FAILED inverted"
    slow = {**bad, "lockstep_timeouts": 7}
    assert flight_line(slow).endswith("FAILED inverted [7 lockstep time-outs: the machine lagged]")
