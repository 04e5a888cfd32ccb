"""Radio-like impairments: burst-loss statistics, jitter, FIFO delivery, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.simdevice.impair import Channel, Impairments
from st3m.simdevice.radio import BurstState, GilbertElliott, Jitter, delivery_time


def _runs(lost: np.ndarray) -> np.ndarray:
    """Lengths of the runs of consecutive True in ``lost``."""
    x = np.concatenate([[0], lost.astype(np.int8), [0]])
    d = np.diff(x)
    return np.flatnonzero(d == -1) - np.flatnonzero(d == 1)


def test_from_mean_known_answer() -> None:
    ge = GilbertElliott.from_mean(0.05, 4.0)
    assert ge.p_bg == pytest.approx(0.25)
    assert ge.p_gb == pytest.approx(0.05 * 0.25 / 0.95)
    assert ge.mean_loss == pytest.approx(0.05)
    assert ge.mean_burst_frames == pytest.approx(4.0)


def test_burst_statistics_match_the_chain() -> None:
    ge = GilbertElliott.from_mean(0.05, 4.0)
    st = BurstState(ge, np.random.default_rng(1))
    lost = np.array([st.lost() for _ in range(200_000)])
    assert lost.mean() == pytest.approx(0.05, abs=0.005)
    runs = _runs(lost)
    assert runs.mean() == pytest.approx(4.0, rel=0.06)
    # geometric burst lengths: P(len = 1) = p_bg
    assert (runs == 1).mean() == pytest.approx(0.25, abs=0.02)


def test_independent_loss_is_not_bursty() -> None:
    ge = GilbertElliott.from_mean(0.05, 1.0)  # p_bg = 1: every bad state lasts one frame
    st = BurstState(ge, np.random.default_rng(2))
    lost = np.array([st.lost() for _ in range(100_000)])
    assert lost.mean() == pytest.approx(0.05, abs=0.004)
    assert _runs(lost).mean() == pytest.approx(1 / 0.95, rel=0.05)  # Bernoulli runs: 1 / (1 - p)


def test_same_seed_same_losses() -> None:
    ge = GilbertElliott.from_mean(0.1, 5.0)
    a = BurstState(ge, np.random.default_rng(7))
    b = BurstState(ge, np.random.default_rng(7))
    assert [a.lost() for _ in range(500)] == [b.lost() for _ in range(500)]


def test_jitter_mean_and_no_early_frames() -> None:
    j = Jitter(30_000, 10_000)
    rng = np.random.default_rng(3)
    d = np.array([j.delay_us(rng) for _ in range(50_000)])
    assert d.min() >= 30_000
    assert d.mean() == pytest.approx(40_000, rel=0.02)
    assert Jitter(30_000, 0).delay_us(rng) == 30_000


def test_fifo_delivery() -> None:
    assert delivery_time(100, 50, None) == 150
    assert delivery_time(100, 50, 400) == 400  # held up by the frame in front
    assert delivery_time(100, 50, 120) == 150


def test_channel_with_jitter_keeps_order_and_reports_due_time() -> None:
    ch = Channel(Impairments(latency_us=20_000, jitter_us=20_000), np.random.default_rng(4))
    dues = []
    for k in range(200):
        (fate,) = ch.push(bytes([k % 255 + 1, 0]), k * 10_000)
        dues.append(fate.due_us)
        assert fate.due_us >= k * 10_000 + 20_000
    assert dues == sorted(dues)
    out = ch.pop_due(10**9)
    assert out == b"".join(bytes([k % 255 + 1, 0]) for k in range(200))


def test_channel_burst_loss_mean() -> None:
    ch = Channel(Impairments(burst_loss=0.05, burst_len=4.0), np.random.default_rng(5))
    fates = [ch.push(b"\x05\x00", k)[0] for k in range(40_000)]
    lost = np.array([f.dropped for f in fates])
    assert lost.mean() == pytest.approx(0.05, abs=0.008)
    assert _runs(lost).mean() == pytest.approx(4.0, rel=0.12)
    assert ch.counters()["frames_dropped"] == int(lost.sum())


def test_no_impairment_draws_nothing() -> None:
    rng = np.random.default_rng(6)
    ch = Channel(Impairments(latency_us=5000), rng)
    ch.push(b"\x01\x00", 0)
    assert rng.random() == np.random.default_rng(6).random()


@pytest.mark.parametrize(
    "kw",
    [
        {"jitter_us": -1},
        {"burst_loss": 1.0},
        {"burst_loss": -0.1},
        {"burst_loss": 0.05, "burst_len": 0.5},
        {"burst_loss": 0.9, "burst_len": 1.0},
    ],
)
def test_bad_impairments_refused(kw) -> None:
    with pytest.raises(St3mError):
        Impairments(**kw)


def test_bad_chain_refused() -> None:
    with pytest.raises(St3mError, match="must end"):
        GilbertElliott(p_gb=0.1, p_bg=0.0)
