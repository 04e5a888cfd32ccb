"""The land detector the PID and the ST3M controller share: each condition on its own."""

import numpy as np

from st3m.control.land import LAND_HEIGHT_M, landed

GEAR = 0.06  # m


def _one(target_z=0.0, pos_z=-GEAR, speed=0.0, target_vz=0.0):
    target, pos = np.array([[0.0, 0.0, target_z]]), np.array([[1.0, 2.0, pos_z]])
    v, target_v = np.array([[speed, 0.0, 0.0]]), np.array([[0.0, 0.0, target_vz]])
    return bool(landed(target, pos, v, target_v, GEAR)[0])


def test_resting_on_the_gear_at_a_ground_target_is_landed():
    assert _one()
    assert _one(pos_z=-(GEAR + LAND_HEIGHT_M))  # the height margin is inclusive


def test_each_condition_alone_says_not_landed():
    assert not _one(pos_z=-(GEAR + LAND_HEIGHT_M + 0.01))  # the vehicle is up
    assert not _one(target_z=-1.0)  # the target is up
    assert not _one(speed=0.6)  # moving
    assert not _one(target_vz=-0.1)  # the target climbs away (NED: up is negative)
    assert _one(target_vz=0.5)  # a target still descending into the ground does not count as climbing


def test_a_non_finite_velocity_is_never_landed():
    assert not _one(speed=float("nan"))
