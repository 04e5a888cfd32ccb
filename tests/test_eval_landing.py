"""The evaluation's landing (st3m.eval.landing): the ground station's sink and land detector, in the sim."""

from __future__ import annotations

import numpy as np
import pytest

from st3m.control.factory import make_controller
from st3m.eval.landing import EvalLanding
from st3m.eval.sim import fly
from st3m.planning.trajectories import Trajectory

GEAR = 0.06


def _hop(end_in_air: bool) -> Trajectory:
    pts = [(0, 0, 0), (0, 0, -3), (2, 0, -3)] + ([] if end_in_air else [(2, 0, 0), (2, 0, 0)])
    return Trajectory("hop", np.arange(len(pts)) * 3.0, np.array(pts, float), start_on_ground=True)


def test_the_target_follows_the_landing_reference_after_the_plan():
    land = EvalLanding(np.array([2.0, 0.0, 0.0]), np.array([0.4, 0.4, 0.4, 0.1, 0.1]), GEAR, 2, 0.01)
    tg = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    out = land.target(10.0, tg, np.array([True, False]))
    assert out[1].tolist() == tg[1].tolist()  # not done: the plan's target
    later = land.target(10.0 + 2.0, tg, np.array([True, False]))
    # a ground-ending plan: no hover at the ground, 2 s at 0.3 m/s below the estimated ground
    assert later[0].tolist() == pytest.approx([2.0, 0.0, 0.6], abs=0.02)
    assert land.target(100.0, tg, np.array([True, True]))[0, 2] == pytest.approx(1.5)  # the floor


@pytest.mark.parametrize("controller", ["pid", "st3m"])
@pytest.mark.parametrize("end_in_air", [False, True])
def test_each_flight_ends_disarmed_on_the_gear(vehicle, controller, end_in_air):
    log = fly(
        make_controller(controller, vehicle), _hop(end_in_air), vehicle, n=2, randomize=True, landing=True
    )
    assert log.landed_step is not None and (log.landed_step >= 0).all(), log.landed_step
    assert (log.crash_step < 0).all(), log.crash_reason
    h = -log.pos[:, :, 2] - GEAR
    for i, k in enumerate(log.landed_step):
        assert h[k, i] < 0.02  # on the gear when the detector said LANDED
        assert np.all(log.command[k:, i, 0:3] == 0.0)  # motors stopped from then on
        kc = (
            np.flatnonzero(h[:, i] > 0.3)[-1]
            + np.flatnonzero(h[np.flatnonzero(h[:, i] > 0.3)[-1] :, i] <= 0.05)[0]
        )
        assert log.vel[kc, i, 2] < 1.5  # the touchdown
        kd = int(np.argmax(log.planner_done[:, i]))  # the plan's end: the landing phase begins
        assert kc <= k and 0.3 <= (k - max(kc, kd)) * 0.01 < 3.0  # the probe (0.3 s) after both
    assert h[: log.landed_step.min()].max() > 2.5  # it flew


def test_without_landing_nothing_changes(vehicle):
    log = fly(make_controller("pid", vehicle), _hop(False), vehicle, n=1)
    assert log.landed_step is None
