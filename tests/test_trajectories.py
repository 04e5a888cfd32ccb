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
        ("t,x,y,z\n0,0,0,0\n", "at least two rows"),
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


@pytest.mark.parametrize(
    "text, needle",
    [
        # 1e300 m: before, a numpy ValueError deep in BalancePath
        ("t,x,y,z\n0,0,0,-5\n10,1e300,0,-5\n", "beyond 10000 m"),
        ("t,x,y,z\n0,0,0,-5\n10,0,-10001,-5\n", "data row 3"),
        # 100 000 s: before, minutes of flight and gigabytes of logs
        ("t,x,y,z\n0,0,0,-5\n100000,0,0,-5\n", "longer than the 3600 s"),
        ("t,x,y,z\n0,0,0,-5\n10,0,0,0.5\n", "below the ground"),
        ("t,x,y,z\n0,0,0,-5\n1,150,0,-5\n", "moves 150.0 m within 1 s"),
        # 150 m over 0.7 s between rows 3 and 4: some 1 s window holds it all
        ("t,x,y,z\n0,0,0,-5\n0.5,0,0,-5\n1.2,150,0,-5\n9,150,0,-5\n", "data rows 3-5"),
    ],
)
def test_out_of_bounds_csv_is_refused_with_the_fix(tmp_path, text, needle):
    p = tmp_path / "far.csv"
    p.write_text(text)
    with pytest.raises(St3mError) as ei:
        Trajectory.from_csv(p)
    assert needle in str(ei.value) and str(p) in str(ei.value)


def test_limits_are_the_documented_ones(tmp_path):
    # exactly at each limit is accepted: 1 h, 10 km, 100 m within 1 s, z = 0 (ground level)
    p = tmp_path / "edge.csv"
    p.write_text("t,x,y,z\n0,0,0,-20\n1,100,0,-20\n3600,10000,0,-10000\n3601,10000,0,0\n")
    with pytest.raises(St3mError, match="longer than"):
        Trajectory.from_csv(p)
    p.write_text("t,x,y,z\n0,0,0,-20\n1,100,0,-20\n3600,10000,0,-10000\n")
    tr = Trajectory.from_csv(p)
    assert tr.duration == 3600.0 and not tr.start_on_ground


def test_true_steps_are_not_a_speed(tmp_path):
    # the built-in steps jump 4 m between two samples 0.01 s apart, and must stay loadable from CSV
    tr = builtin("steps")
    p = tmp_path / "steps.csv"
    tr.to_csv(p)
    assert np.allclose(Trajectory.from_csv(p).pos, tr.pos, atol=1e-6)


def test_csv_with_a_utf8_bom_loads(tmp_path):
    # Excel's "CSV UTF-8": before, the header's first cell was '\ufefft' and t was "missing"
    p = tmp_path / "excel.csv"
    p.write_bytes(b"\xef\xbb\xbft,x,y,z\r\n0,0,0,-5\r\n2,1,0,-5\r\n")
    tr = Trajectory.from_csv(p)
    assert np.allclose(tr.t, [0, 2]) and np.allclose(tr.at(1.0), [0.5, 0, -5])


@pytest.mark.parametrize("name", [*BUILTIN, *ST3M_TUNING])
def test_csv_roundtrip_keeps_start_on_ground(tmp_path, name):
    tr = builtin(name)
    p = tmp_path / f"{name}.csv"
    tr.to_csv(p)
    back = Trajectory.from_csv(p)
    assert back.start_on_ground == tr.start_on_ground
    assert back.start_on_ground == (name in ("transition", "tune-transition", "tune-cruise"))


@pytest.mark.parametrize("z0, on_ground", [(0.0, True), (-0.01, True), (-0.02, False), (-10.0, False)])
def test_csv_starts_on_the_ground_at_ground_level(tmp_path, z0, on_ground):
    p = tmp_path / "g.csv"
    p.write_text(f"t,x,y,z\n0,0,0,{z0}\n5,0,0,-10\n")
    assert Trajectory.from_csv(p).start_on_ground is on_ground


def test_to_csv_refuses_a_flag_the_csv_cannot_carry(tmp_path):
    tr = Trajectory(
        "odd", np.array([0.0, 1.0]), np.array([[0, 0, -10.0], [0, 0, -10.0]]), start_on_ground=True
    )
    with pytest.raises(St3mError, match="start_on_ground=True"):
        tr.to_csv(tmp_path / "odd.csv")
    assert not (tmp_path / "odd.csv").exists()


@pytest.mark.slow
def test_transition_flown_from_its_csv_scores_as_the_builtin(tmp_path):
    # before, the CSV copy started in hover at ground level instead of resting on the gear
    from st3m.control.factory import make_controller
    from st3m.eval.run import evaluate
    from st3m.sim.params import load_vehicle

    v = load_vehicle()
    tr = builtin("transition")
    tr.to_csv(tmp_path / "transition.csv")
    back = load_trajectory(tmp_path / "transition.csv")
    a, _ = evaluate([make_controller("pid", v)], tr, v, seeds=1)
    b, _ = evaluate([make_controller("pid", v)], back, v, seeds=1)
    for k in ("pitch_mean_abs_deg", "pos_err_max_m", "pos_err_mean_m", "time_to_finish_s"):
        assert b["pid"][k] == pytest.approx(a["pid"][k], rel=1e-5), k
