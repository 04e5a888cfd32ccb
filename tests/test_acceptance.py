"""The hover acceptance's criterion on synthetic episodes whose answer is known by construction."""

from __future__ import annotations

import numpy as np

from st3m.eval.acceptance import held
from st3m.flight.world import DT

HOLD = int(round(10.0 / DT))  # 10 s at the control rate


def _episode(*segments: tuple[bool, int]) -> np.ndarray:
    return np.concatenate([np.full(n, v) for v, n in segments])


def test_a_hold_of_10_s_passes_and_9_99_s_fails():
    cases = [
        _episode((False, 300), (True, HOLD), (False, 200)),  # exactly 10 s inside: held
        _episode((False, 300), (True, HOLD - 1), (False, 201)),  # 9.99 s: not held
        # 6 s, out for one step, 6 s: two runs of 6 s, neither long enough
        _episode((True, 600), (False, 1), (True, 600), (False, 299)),
        _episode((True, 1500)),  # inside throughout
        _episode((False, 1500)),  # never inside
    ]
    inside = np.stack(cases, axis=1)
    got = held(inside, np.ones(len(cases), dtype=bool), HOLD)
    assert got.tolist() == [True, False, False, True, False]


def test_a_crash_after_the_hold_fails_the_episode():
    inside = np.stack([_episode((True, HOLD), (False, 500))] * 2, axis=1)
    assert held(inside, np.array([True, False]), HOLD).tolist() == [True, False]
