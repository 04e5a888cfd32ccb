"""What a radio does to timing and loss: delay with jitter, and losses that come in bursts.

Two pure, seeded models the sim-device's :class:`~st3m.simdevice.impair.Channel`
applies per frame, each direction on its own:

* :class:`Jitter` - a frame's one-way delay is ``latency + J`` with ``J``
  drawn from an exponential distribution of mean ``jitter_us`` (a serial
  radio never delivers early; it delivers late when it retries, buffers a
  packet or waits for its slot, so the tail is one-sided). A serial link is a
  FIFO: a frame is never delivered before the one in front of it, so a late
  frame holds up the next ones (:func:`delivery_time`). A Bluetooth SPP
  module adds some 25-40 ms to the first packet of each direction and more
  when it retransmits; a SiK telemetry radio's frames wait for their side's
  time-division window. Sources in ``docs/radio-link.md``.
* :class:`GilbertElliott` - the classic two-state burst-loss channel: a
  *good* state that loses a frame with probability ``loss_good`` and a *bad*
  state (a fade, interference, the module re-pairing its piconet) that loses
  one with probability ``loss_bad``; each frame the chain moves good -> bad
  with probability ``p_gb`` and bad -> good with ``p_bg``. The bad state lasts
  ``1 / p_bg`` frames on average (geometric), the long-run share of frames in
  it is ``p_gb / (p_gb + p_bg)``. :meth:`GilbertElliott.from_mean` builds the
  chain from the figures one quotes: a mean loss and a mean burst length.
  Both radios lose frames in runs when the link fades (the vehicle turning
  its antenna away, interference).

Both take a :class:`numpy.random.Generator`: the same seed gives the same
delays and losses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from st3m.errors import St3mError

__all__ = ["Jitter", "GilbertElliott", "BurstState", "delivery_time"]


@dataclass(frozen=True)
class Jitter:
    """One-way delay ``latency_us + Exp(mean jitter_us)``, us of simulation time (module docstring)."""

    latency_us: int = 0
    jitter_us: int = 0

    def __post_init__(self) -> None:
        if self.latency_us < 0:
            raise St3mError(f"--latency-ms must be >= 0, got {self.latency_us / 1000}")
        if self.jitter_us < 0:
            raise St3mError(f"--jitter-ms must be >= 0, got {self.jitter_us / 1000}")

    def delay_us(self, rng: np.random.Generator) -> int:
        """One frame's delay, us (``latency_us`` exactly when there is no jitter; no draw then)."""
        if self.jitter_us == 0:
            return self.latency_us
        return self.latency_us + int(round(rng.exponential(self.jitter_us)))


def delivery_time(t_in_us: int, delay_us: int, last_due_us: int | None) -> int:
    """When a frame entering at ``t_in_us`` with ``delay_us`` leaves a FIFO link (not before the last)."""
    due = t_in_us + delay_us
    return due if last_due_us is None else max(due, last_due_us)


@dataclass(frozen=True)
class GilbertElliott:
    """Two-state burst-loss chain (module docstring); probabilities per frame.

    p_gb: good -> bad transition probability; p_bg: bad -> good (mean burst ``1/p_bg`` frames);
    loss_good / loss_bad: frame loss probability in each state.
    """

    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        for name in ("p_gb", "loss_good", "loss_bad"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise St3mError(f"burst-loss {name} is a probability in [0, 1], got {v}")
        if not 0.0 < self.p_bg <= 1.0:
            raise St3mError(f"burst-loss p_bg must be in (0, 1] (a bad state must end), got {self.p_bg}")

    @classmethod
    def from_mean(cls, loss: float, burst_frames: float) -> GilbertElliott:
        """The chain that loses every frame in the bad state, none in the good, with mean loss ``loss``
        and bursts of ``burst_frames`` frames on average (>= 1).

        Stationary share of bad frames ``pi_b = p_gb / (p_gb + p_bg) = loss`` with ``p_bg = 1 / burst``.
        """
        if not 0.0 <= loss < 1.0:
            raise St3mError(f"--burst-loss is a probability in [0, 1), got {loss}")
        if not (math.isfinite(burst_frames) and burst_frames >= 1.0):
            raise St3mError(f"--burst-len must be >= 1 frame, got {burst_frames}")
        p_bg = 1.0 / burst_frames
        p_gb = loss * p_bg / (1.0 - loss)
        if p_gb > 1.0:
            raise St3mError(
                f"a mean loss of {loss:g} needs bursts longer than {burst_frames:g} frames: raise --burst-len"
            )
        return cls(p_gb=p_gb, p_bg=p_bg, loss_good=0.0, loss_bad=1.0)

    @property
    def active(self) -> bool:
        """Whether this chain can lose anything."""
        return self.loss_good > 0.0 or (self.p_gb > 0.0 and self.loss_bad > 0.0)

    @property
    def bad_share(self) -> float:
        """Long-run fraction of frames in the bad state."""
        s = self.p_gb + self.p_bg
        return self.p_gb / s if s > 0 else 0.0

    @property
    def mean_loss(self) -> float:
        """Long-run fraction of frames lost."""
        b = self.bad_share
        return (1.0 - b) * self.loss_good + b * self.loss_bad

    @property
    def mean_burst_frames(self) -> float:
        """Mean number of consecutive frames spent in the bad state."""
        return 1.0 / self.p_bg


class BurstState:
    """The running state of one :class:`GilbertElliott` chain (starts in the good state)."""

    def __init__(self, model: GilbertElliott, rng: np.random.Generator) -> None:
        self.model = model
        self.rng = rng
        self.bad = False

    def lost(self) -> bool:
        """Advance one frame; True if it is lost. No random draw when the chain cannot lose."""
        m = self.model
        if not m.active:
            return False
        u = self.rng.random(2)
        self.bad = bool(u[0] >= m.p_bg) if self.bad else bool(u[0] < m.p_gb)
        return bool(u[1] < (m.loss_bad if self.bad else m.loss_good))
