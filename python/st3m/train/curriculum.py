"""The progressive curriculum of Stage I (paper Sec. IV-C, Algorithm 2 lines 3-6).

Training starts at k = 0 (a fixed target) and raises k by 1 each time the
mean episode return over the last ``window`` episodes *started at the
current k* crosses the threshold, until k = K. An episode still in flight when
k is raised began at the previous level: it is not counted for the new one
(with 128 vehicles and a window of 100, the first 100 episodes to finish after
a raise almost all began before it, so counting them judged level k + 1 on
level k's episodes).

The threshold, on our reward scale
----------------------------------
The paper raises k "when the cumulative reward reaches 700", on its own,
unpublished reward scale. We express it as a fraction of what a perfect
episode scores: a vehicle that sits exactly on the target, level and still,
earns ``r* = exp(0) + 0.5 + 0.5 + 1 = 3.0`` per step (see
:mod:`st3m.envs.reward`), so an episode of T steps scores ``T r*`` (3,000 at
T = 1000). Reading the paper's 700 as 70 % of
a 1,000-point maximum, 70 % is the natural start; we use 65 %
(``0.65 T r*`` = 1,950 at T = 1000): with a moving target part of every cycle
is spent flying to the next one, where the reward is lower by construction.
Measured (``st3m train --timesteps 5000000``, seed 0, threshold 70 %, before
the precision term was added to the reward): the policy passed k = 0..8
within 2.8 M steps, then sat at k = 9 with a mean return of 66-68 % for 2 M
more steps - 70 % stalls the last level without making the policy better;
65 % lets it reach K (the shipped run reaches k = 10 after about 4 M steps).
These runs, the shipped one included, counted every finished episode for the
current level, most of them begun at the previous one (the shipped run's
k rose about every 100 k steps from k = 1 on, about one episode length of
128 vehicles); counted by the level they started at, a run today raises k
later, so its schedule differs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from st3m.envs.reward import MAX_STEP_REWARD

__all__ = ["Curriculum", "default_threshold"]


def default_threshold(max_steps: int, fraction: float = 0.65) -> float:
    """Return threshold ``fraction * T * r*`` (see the module docstring)."""
    return fraction * max_steps * MAX_STEP_REWARD


@dataclass
class Curriculum:
    """State machine for k. Feed it finished episodes; it says when to raise k."""

    k_max: int
    threshold: float
    window: int = 100
    k: int = 0
    history: list[tuple[int, int]] = field(default_factory=list)  # (timestep, new k)
    _returns: deque = field(default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        if self.k_max < 0:
            raise ValueError("k_max must be >= 0")
        if not 0 <= self.k <= self.k_max:
            raise ValueError(f"k={self.k} outside 0..{self.k_max}")
        self._returns = deque(maxlen=self.window)

    @property
    def done(self) -> bool:
        return self.k >= self.k_max

    @property
    def mean_return(self) -> float | None:
        return sum(self._returns) / len(self._returns) if self._returns else None

    def add_episode(self, episode_return: float, k_start: float) -> bool:
        """Count a finished episode that started at level ``k_start``; returns whether it was counted
        (only episodes that started at the current k are)."""
        if k_start != self.k:
            return False
        self._returns.append(float(episode_return))
        return True

    def maybe_advance(self, timestep: int) -> bool:
        """Raise k by one if the window is full and its mean crosses the threshold."""
        if self.done or len(self._returns) < self.window:
            return False
        if self.mean_return < self.threshold:  # type: ignore[operator]
            return False
        self.k += 1
        self.history.append((int(timestep), self.k))
        self._returns.clear()  # the next level is judged on episodes started at it only
        return True

    def state_dict(self) -> dict:
        return {"k": self.k, "k_max": self.k_max, "threshold": self.threshold,
                "window": self.window, "history": self.history}  # fmt: skip

    @classmethod
    def from_state_dict(cls, d: dict) -> Curriculum:
        c = cls(k_max=d["k_max"], threshold=d["threshold"], window=d["window"], k=d["k"])
        c.history = [tuple(h) for h in d["history"]]
        return c
