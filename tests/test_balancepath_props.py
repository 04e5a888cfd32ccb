"""BalancePath: the paper's Eq. 1 constraints hold for random trajectories (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from st3m.errors import St3mError
from st3m.planning.balancepath import BalanceConfig, BalancePlanner, balance_path, eq1_quantities
from st3m.planning.trajectories import Trajectory, builtin


@st.composite
def trajectories(draw):
    """Random waypoints joined by straight segments at random times: steps, jumps, sharp turns."""
    m = draw(st.integers(2, 7))
    dts = draw(st.lists(st.floats(0.01, 6.0), min_size=m - 1, max_size=m - 1))
    pts = draw(st.lists(st.tuples(*[st.floats(-30, 30)] * 3), min_size=m, max_size=m))
    t = np.concatenate([[0.0], np.cumsum(dts)])
    return Trajectory("random", t, np.array(pts))


@st.composite
def configs(draw):
    period = draw(st.sampled_from([0.05, 0.1, 0.2, 0.5]))
    eps1 = draw(st.floats(0.05, 0.75 * 9.80665 * period))
    return BalanceConfig(
        K_m=draw(st.floats(0.5, 15.0)),
        eps1_m_s=eps1,
        eps2_rad_s=draw(st.floats(0.1, 5.0)),
        period_s=period,
        lead_s=draw(st.floats(0.0, 2.0)),
        settle_max_s=10.0,
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(traj=trajectories(), cfg=configs())
def test_eq1_constraints_hold(traj, cfg):
    L = balance_path(traj, cfg)
    q = eq1_quantities(L.pos, cfg.period_s)
    tol = 1e-9
    assert np.all(q["spacing"] <= cfg.K_m + tol)
    assert np.all(q["dv"] <= cfg.eps1_m_s + 1e-7)
    assert np.all(q["dw"] <= cfg.eps2_rad_s + 1e-7)
    assert np.all(np.isfinite(L.pos))
    assert np.all(np.diff(L.tau) > 0)
    assert np.allclose(L.pos[0], traj.start)


@settings(max_examples=30, deadline=None)
@given(traj=trajectories())
def test_targets_reach_the_end(traj):
    cfg = BalanceConfig(settle_max_s=60.0)
    L = balance_path(traj, cfg)
    assert np.linalg.norm(L.pos[-1] - traj.end) < 0.05


def test_lead_is_the_tradeoff_knob():
    tr = builtin("transition")
    lag = {}
    for lead in (0.0, 0.6):
        L = balance_path(tr, BalanceConfig(lead_s=lead))
        # how far the targets run ahead of the reference at the same time during cruise
        cruise = (L.tau > 18) & (L.tau < 24)
        lag[lead] = np.mean(L.pos[cruise, 0] - tr.at(L.tau[cruise])[:, 0])
    assert abs(lag[0.0]) < 0.5
    assert 6.0 < lag[0.6] < 8.0  # 0.6 s ahead at 12 m/s


def test_lead_is_limited_by_K():
    tr = builtin("transition")
    L = balance_path(tr, BalanceConfig(lead_s=5.0, K_m=4.0))
    cruise = (L.tau > 18) & (L.tau < 24)
    ahead = L.pos[cruise, 0] - tr.at(L.tau[cruise])[:, 0]
    assert np.max(ahead) <= 4.0 + 0.2


def test_planner_gates_on_progress():
    tr = builtin("transition")
    pl = BalancePlanner.plan(tr, BalanceConfig(K_m=5.0, gate=0.5))
    stuck = np.zeros((2, 3))  # vehicle 1 stays on the ground; vehicle 0 follows its target
    pos = stuck.copy()
    for k in range(5000):
        tgt, done = pl.target(k * 0.01, pos)
        pos[0] = tgt[0]
        pos[1] = 0.0
    assert done[0] and not done[1]
    assert np.linalg.norm(tgt[1] - pos[1]) <= 5.0 + 1e-9  # never further than K from the vehicle
    # a single vehicle can be passed as (3,)
    pl.reset()
    t1, d1 = pl.target(0.0, np.zeros(3))
    assert t1.shape == (3,) and not d1


def test_config_validation():
    with pytest.raises(St3mError, match="eps1_m_s / period_s"):
        BalanceConfig(eps1_m_s=5.0, period_s=0.1)
    with pytest.raises(St3mError, match="K_m"):
        BalanceConfig(K_m=0.0)


def test_a_too_large_turn_per_target_is_refused_not_planned_as_nan():
    # eps2 * period / 2 beyond pi/2: the sine bounding the thrust direction's turn falls (and beyond pi
    # turns negative: every target NaN); refused with how to fix it
    for eps2, period in ((70.0, 0.1), (4.0, 2.0), (31.5, 0.1)):
        with pytest.raises(St3mError, match="lower eps2_rad_s or period_s"):
            BalanceConfig(eps2_rad_s=eps2, period_s=period, eps1_m_s=0.5 * period)
    cfg = BalanceConfig(eps2_rad_s=31.0, period_s=0.1)  # just inside: planned, finite
    assert np.isfinite(balance_path(builtin("steps"), cfg).pos).all()
