"""The round-trip meter: known answers, u16 wrap, loss, duplicates."""

from __future__ import annotations

import math

import pytest

from st3m.link.rtt import RttMeter, seq_diff16


def _fly(meter: RttMeter, n: int, delay_ticks: int, seq0: int = 0, t0: int = 0, drop=()):
    """Telemetry every 10 ms; command k answers telemetry k and is applied ``delay_ticks`` frames later."""
    got = []
    for k in range(n):
        t = t0 + k * 10_000
        j = k - delay_ticks  # the last command applied by now
        lcs = (seq0 + j) & 0xFFFF if j >= 0 else 0xFFFF
        while j in drop:  # dropped commands are never applied: the previous one shows
            j -= 1
            lcs = (seq0 + j) & 0xFFFF
        r = meter.telemetry(k & 0xFFFF, t & 0xFFFFFFFF, lcs)
        if r is not None:
            got.append(r)
        meter.sent((seq0 + k) & 0xFFFF, t & 0xFFFFFFFF)
    return got


def test_constant_delay_known_answer() -> None:
    m = RttMeter()
    got = _fly(m, 100, 6)
    assert set(got) == {60_000}
    f = m.figures()
    assert f.rtt_ms == pytest.approx(60.0)
    assert f.jitter_ms == pytest.approx(0.0)
    assert f.max_ms == pytest.approx(60.0)
    assert f.unacked == 0.0 and f.down_loss == 0.0
    assert m.horizon_us() == 60_000


def test_seq_and_clock_wrap() -> None:
    m = RttMeter()
    got = _fly(m, 200, 3, seq0=0xFFFF - 50, t0=0xFFFFFFFF - 500_000)
    assert len(got) == 197 and set(got) == {30_000}


def test_lost_commands_counted_and_no_wrong_sample() -> None:
    m = RttMeter()
    got = _fly(m, 100, 4, drop={10, 11, 50})
    assert set(got) == {40_000}  # a repeated acknowledgment of command 9 gives no sample
    f = m.figures()
    acked_or_lost = m.acked + m.expired
    assert m.expired == 3
    assert f.unacked == pytest.approx(3 / acked_or_lost)


def test_duplicate_telemetry_gives_one_sample() -> None:
    m = RttMeter()
    m.sent(5, 1_000)
    assert m.telemetry(0, 21_000, 5) == 20_000
    assert m.telemetry(0, 21_000, 5) is None
    assert m.telemetry(1, 31_000, 5) is None
    assert m.samples == 1


def test_foreign_ack_ignored() -> None:
    m = RttMeter()
    m.sent(5, 1_000)
    assert m.telemetry(0, 11_000, 77) is None  # an ARM frame's seq, or someone else's
    assert m.telemetry(1, 21_000, 5) == 20_000


def test_downlink_loss_from_telemetry_gaps() -> None:
    m = RttMeter()
    for s in [0, 1, 2, 5, 6, 6, 4, 7]:  # 3 and 4 lost (4 arrives late: not counted twice), 6 repeated
        m.telemetry(s, s * 10_000, 0)
    f = m.figures()
    assert m.tel_frames == 8 and m.tel_missing == 2
    assert f.down_loss == pytest.approx(2 / 8)


def test_unanswered_commands_expire() -> None:
    m = RttMeter(max_age_us=100_000)
    m.sent(1, 0)
    m.telemetry(0, 200_000, 0)
    assert m.expired == 1
    assert m.telemetry(1, 210_000, 1) is None


def test_jitter_is_the_std() -> None:
    m = RttMeter()
    for k, d in enumerate([20_000, 40_000, 20_000, 40_000]):
        m.sent(k, k * 100_000)
        m.telemetry(k, k * 100_000 + d, k)
    f = m.figures()
    assert f.rtt_ms == pytest.approx(30.0)
    assert f.jitter_ms == pytest.approx(10.0)
    assert f.max_ms == pytest.approx(40.0)


def test_no_sample_figures_and_text() -> None:
    f = RttMeter().figures()
    assert math.isnan(f.rtt_ms)
    assert f.text().startswith("rtt --")


def test_seq_diff16() -> None:
    assert seq_diff16(0, 0xFFFF) == 1
    assert seq_diff16(0xFFFF, 0) == -1
    assert seq_diff16(10, 5) == 5


def test_uplink_loss_from_status() -> None:
    m = RttMeter()
    for _ in range(10):
        m.frame_out()
    m.status(8)  # the baseline
    for _ in range(100):
        m.frame_out()
    m.status(8 + 95)
    assert m.figures().up_loss == pytest.approx(0.05)
    assert "loss up 5.0%" in m.figures().text()
