"""Trajectories: built-ins are continuous and sensible; bad CSV files give clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.errors import St3mError
from st3m.planning.trajectories import BUILTIN, ST3M_TUNING, TUNING, Trajectory, builtin, load_trajectory


@pytest.mark.parametrize("name", [*BUILTIN, *ST3M_TUNING])
def test_builtin_shapes_and_monotonic_time(name):
    tr = builtin(name)
    assert tr.pos.shape == (tr.t.size, 3)
    assert np.all(np.diff(tr.t) > 0)
    assert tr.t[0] == 0.0


def test_transition_is_the_paper_mission():
    tr = builtin("transition")
    assert tr.start_on_ground
    assert np.allclose(tr.start, 0.0) and abs(tr.end[2]) < 1e-9  # on the ground at both ends
    v = tr.velocity(tr.t)
    assert abs(np.max(v[:, 0]) - 12.0) < 0.05  # cruise speed
    assert np.isclose(-np.min(tr.pos[:, 2]), 10.0)  # 10 m altitude
    # C1 at the sample level: no velocity jumps (accelerations below 4 m/s^2)
    a = np.diff(v, axis=0) / np.diff(tr.t)[:, None]
    assert np.max(np.abs(a)) < 4.0


def test_steps_are_true_steps():
    tr = builtin("steps")
    jumps = np.linalg.norm(np.diff(tr.pos, axis=0), axis=1)
    assert np.sum(jumps > 1.0) == 4


def test_tuning_differs_from_evaluation():
    assert not set(ST3M_TUNING) & set(BUILTIN) and set(TUNING) < set(ST3M_TUNING)
    for a in ST3M_TUNING.values():
        for b in BUILTIN.values():
            ta, tb = a(), b()
            assert ta.t.size != tb.t.size or not np.allclose(ta.pos, tb.pos)


def test_csv_roundtrip(tmp_path):
    tr = builtin("climb-turn")
    p = tmp_path / "ct.csv"
    tr.to_csv(p)
    back = load_trajectory(p)
    assert np.allclose(back.pos, tr.pos, atol=1e-6)
    assert np.allclose(back.t, tr.t, atol=1e-6)


def test_csv_extra_columns_and_shifted_time(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text("yaw,z,t,x,y\n0,-1,5,0,0\n0,-2,6,1,0\n")
    tr = Trajectory.from_csv(p)
    assert np.allclose(tr.t, [0, 1]) and np.allclose(tr.pos[1], [1, 0, -2])
    assert np.allclose(tr.at(0.5), [0.5, 0, -1.5])


@pytest.mark.parametrize(
    "text, needle",
    [
        ("t,x,y\n0,0,0\n1,1,1\n", "missing column(s) z"),
        ("time,x,y,z\n0,0,0,0\n1,1,1,1\n", "missing column(s) t"),
        ("t,x,y,z\n0,0,0,0\n1,nan,0,0\n", "NaN"),
        ("t,x,y,z\n0,0,0,0\n2,0,0,0\n1,0,0,0\n", "not strictly increasing"),
        ("t,x,y,z\n0,0,0,0\n0,1,0,0\n", "not strictly increasing"),
        ("t,x,y,z\n0,0,0,0\n1,a,0,0\n", "not a number"),
        ("t,x,y,z\n0,0,0,0\n", "at least 2 samples"),
        ("", "empty file"),
    ],
)
def test_bad_csv_errors(tmp_path, text, needle):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(St3mError, match=None) as ei:
        Trajectory.from_csv(p)
    assert needle in str(ei.value)
    assert str(p) in str(ei.value) or "bad" in str(ei.value)


def test_missing_file_and_unknown_name(tmp_path):
    with pytest.raises(St3mError, match="not found"):
        load_trajectory(tmp_path / "nope.csv")
    with pytest.raises(St3mError, match="built-ins"):
        load_trajectory("no-such-trajectory")
