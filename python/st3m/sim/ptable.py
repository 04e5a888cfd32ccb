"""The physics parameter table: one float64 row per vehicle.

The numba kernel in :mod:`st3m.sim.dynamics` reads every constant from a row
of this table, so a batch of N vehicles can each carry their own mass,
inertia, K_F, ... (domain randomisation edits columns) and the model switches
of :class:`SimOptions` ride along as 0/1 columns. Column indices are module
constants; :func:`build_ptable` is the only place that fills a row.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from st3m.sim.params import G, VehicleParams

__all__ = ["SimOptions", "build_ptable", "NP", "COLUMNS"]  # and the C_* column indices

COLUMNS = (
    "mass", "ixx", "iyy", "izz",
    "k_f", "k_m", "omega_max", "tau_motor", "j_rotor", "spin1", "spin2", "spin3",
    "l1", "l2", "l3", "gear_h",
    "mu_min", "mu_max", "servo_rate",
    "rho", "wing_s", "chord", "span", "cl0", "cl_alpha", "alpha_stall", "cd0", "k_ind",
    "cd_fp", "x_ac", "cm_q", "cl_p", "cn_r", "cda_x", "cda_y", "cda_z",
    "k_ground", "c_ground", "mu_friction",
    "f_motor_lag", "f_servo", "f_drag", "f_wing", "f_ground", "f_gyro", "f_paper",
    "g",
)  # fmt: skip
NP = len(COLUMNS)

# Column indices (numba reads these as compile-time constants).
C_MASS = 0
C_IXX = 1
C_IYY = 2
C_IZZ = 3
C_K_F = 4
C_K_M = 5
C_OMEGA_MAX = 6
C_TAU_MOTOR = 7
C_J_ROTOR = 8
C_SPIN1 = 9
C_SPIN2 = 10
C_SPIN3 = 11
C_L1 = 12
C_L2 = 13
C_L3 = 14
C_GEAR_H = 15
C_MU_MIN = 16
C_MU_MAX = 17
C_SERVO_RATE = 18
C_RHO = 19
C_WING_S = 20
C_CHORD = 21
C_SPAN = 22
C_CL0 = 23
C_CL_ALPHA = 24
C_ALPHA_STALL = 25
C_CD0 = 26
C_K_IND = 27
C_CD_FP = 28
C_X_AC = 29
C_CM_Q = 30
C_CL_P = 31
C_CN_R = 32
C_CDA_X = 33
C_CDA_Y = 34
C_CDA_Z = 35
C_K_GROUND = 36
C_C_GROUND = 37
C_MU_FRICTION = 38
C_F_MOTOR_LAG = 39
C_F_SERVO = 40
C_F_DRAG = 41
C_F_WING = 42
C_F_GROUND = 43
C_F_GYRO = 44
C_F_PAPER = 45
C_G = 46
assert NP == 47


@dataclass(frozen=True)
class SimOptions:
    """Which real-airframe effects the simulation includes.

    The default is the realistic model. :meth:`paper` is the paper's idealised
    model (its rotor force/moment equations, instantaneous actuators, no
    aerodynamics, no gyroscopic terms, no ground), kept for reproduction and
    for the closed-form trim test.
    """

    motor_lag: bool = True
    servo_limits: bool = True
    drag: bool = True
    wing: bool = True
    ground: bool = True
    gyroscopic: bool = True
    paper_rotor_model: bool = False

    @classmethod
    def paper(cls) -> SimOptions:
        return cls(
            motor_lag=False, servo_limits=False, drag=False, wing=False,
            ground=False, gyroscopic=False, paper_rotor_model=True,
        )  # fmt: skip

    @classmethod
    def ideal_physical(cls) -> SimOptions:
        """Correct rigid-body rotor model, but no actuator dynamics, aero or ground."""
        return cls(motor_lag=False, servo_limits=False, drag=False, wing=False,
                   ground=False, gyroscopic=True)  # fmt: skip


def build_ptable(vehicle: VehicleParams, options: SimOptions | None = None, n: int = 1) -> np.ndarray:
    """Return an ``(n, NP)`` float64 table, every row describing ``vehicle``."""
    o = options or SimOptions()
    v = vehicle
    ms, geo, rot, srv, aero, gnd = v.mass, v.geometry, v.rotor, v.servo, v.aero, v.ground
    vals = {
        "mass": ms.mass_kg, "ixx": ms.ixx_kgm2, "iyy": ms.iyy_kgm2, "izz": ms.izz_kgm2,
        "k_f": v.k_f, "k_m": v.k_m, "omega_max": rot.omega_max_rad_s, "tau_motor": rot.motor_tau_s,
        "j_rotor": rot.rotor_inertia_kgm2,
        "spin1": rot.spin_1, "spin2": rot.spin_2, "spin3": rot.spin_3,
        "l1": geo.l1_m, "l2": geo.l2_m, "l3": geo.l3_m, "gear_h": geo.gear_height_m,
        "mu_min": srv.mu_min, "mu_max": srv.mu_max, "servo_rate": srv.rate,
        "rho": aero.air_density_kg_m3, "wing_s": aero.wing_area_m2, "chord": aero.wing_chord_m,
        "span": geo.wing_span_m, "cl0": aero.cl0, "cl_alpha": aero.cl_alpha_per_rad,
        "alpha_stall": np.radians(aero.alpha_stall_deg), "cd0": aero.cd0,
        "k_ind": 1.0 / (np.pi * aero.oswald * v.aspect_ratio),
        "cd_fp": aero.cd_flat_plate, "x_ac": aero.x_ac_m,
        "cm_q": aero.cm_q, "cl_p": aero.cl_p, "cn_r": aero.cn_r,
        "cda_x": aero.body_cda_x_m2, "cda_y": aero.body_cda_y_m2, "cda_z": aero.body_cda_z_m2,
        "k_ground": gnd.stiffness_n_m, "c_ground": gnd.damping_n_s_m, "mu_friction": gnd.friction,
        "f_motor_lag": o.motor_lag, "f_servo": o.servo_limits, "f_drag": o.drag, "f_wing": o.wing,
        "f_ground": o.ground, "f_gyro": o.gyroscopic, "f_paper": o.paper_rotor_model,
        "g": G,
    }  # fmt: skip
    row = np.array([float(vals[c]) for c in COLUMNS], dtype=np.float64)
    return np.tile(row, (n, 1))
