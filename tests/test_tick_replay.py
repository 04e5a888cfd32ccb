"""The ground station's control stage gives the same commands as before its hot path was sped up.

``tests/data/tick_replay.npz`` holds a recorded sequence: four windows (take-off, the acceleration to
12 m/s, the braking, the touchdown) of the estimated states a ``st3m link --controller track`` flight
of the transition through the sim-device fed its controller, and the commands the control stage of
commit a318109 (before the per-tick speed-ups of issue 17) gave on them, for each controller. The
replay (:func:`st3m.link.replay.replay_commands`) is the supervisor's stage: BalancePath's targets,
the catch-up over the gaps between the windows, the controller.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.errors import St3mError
from st3m.export.onnx import PARITY_TOL
from st3m.link.replay import RecordedTicks, load_ticks, replay_commands
from st3m.planning.trajectories import load_trajectory

DATA = Path(__file__).parent / "data" / "tick_replay.npz"
# The learned controllers' policy may run outside onnxruntime within the export's parity tolerance;
# the PID's arithmetic is float64 throughout.
TOL = {"track": PARITY_TOL, "st3m": PARITY_TOL, "pid": 1e-9}


@pytest.fixture(scope="module")
def recorded():
    d = np.load(DATA)
    ticks = RecordedTicks(d["t"], d["pos"], d["vel_body"], d["quat"], d["omega"])
    return ticks, {k[4:]: d[k] for k in d.files if k.startswith("cmd_")}


@pytest.mark.parametrize("name", ["track", "st3m", "pid"])
def test_same_commands_as_before(name, vehicle, recorded):
    ticks, want = recorded
    got, cpu_us = replay_commands(make_controller(name, vehicle), load_trajectory("transition"), ticks)
    assert got.shape == want[name].shape == (1600, 5)
    assert np.all(np.isfinite(got)) and np.all(cpu_us >= 0)
    err = np.abs(got - want[name])
    assert err.max() <= TOL[name], f"{name}: tick {int(err.max(axis=1).argmax())} differs by {err.max():.3g}"


def test_replay_tells_controllers_apart(vehicle, recorded):
    """The comparison can fail: the ST3M controller without its velocity damping is another controller."""
    ticks, want = recorded
    ctrl = make_controller("st3m", vehicle, damping=None)
    got, _ = replay_commands(ctrl, load_trajectory("transition"), ticks)
    assert np.abs(got - want["st3m"]).max() > 100 * PARITY_TOL


def test_load_ticks_refuses_a_file_without_ticks(tmp_path):
    p = tmp_path / "x.jsonl"
    p.write_text('{"k":"meta"}\n')
    with pytest.raises(St3mError, match="no commanded tick records"):
        load_ticks(p)


def test_recorded_ticks_check_shapes():
    with pytest.raises(St3mError, match="quat has shape"):
        RecordedTicks(np.zeros(2), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)), np.zeros((2, 3)))
