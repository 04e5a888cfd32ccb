"""Generate ``st3m_vehicle_config.h``: the vehicle constants the firmware core needs.

The firmware's defaults (ESC and servo calibration, tilt limits, hover tilt and
throttle, failsafe descent throttle and time, failsafe attitude-loop gains) are
generated from the vehicle file, never typed into C by hand
(``shared/ARCHITECTURE.md``: one truth for each number). The same values feed
the host binding through :func:`config_values`, so a vehicle file passed at run
time configures the simulated device exactly as a regenerated header would
configure a Teensy build.

The hover throttle and tilt come from the trim solver
(:func:`hover_setpoints`: ``st3m.sim.trim.hover_trim(vehicle, SimOptions())``).
The firmware has one hover throttle and one hover tilt (the failsafe levels
the airframe with per-axis corrections around them, yaw left free), so the
trim's three throttles and two tilts are reduced to their means, rounded to
:data:`TRIM_DECIMALS` decimals so the header does not change with the last bits of
the solver. For the shipped vehicle the trim's rear tilts are -/+2.3 deg (they
cancel the rotors' drag torque in yaw); their mean is 0, so the failsafe hold
does not balance yaw and the airframe may turn slowly while it levels.

Regenerate the committed header (the Teensy build includes it)::

    st3m firmware-config                    # or: python -m st3m.firmware.config_header
    st3m firmware-config --check            # exit 1 if the committed header is stale

Attitude-loop gains (failsafe levelling, see ``st3m_level.h``) are a PD design
on the rigid body: thrust per rotor ``T = T_max t^2`` (throttle is a fraction
of ``omega_max``, thrust ``K_F omega^2``), so near hover one unit of throttle
changes a rotor's thrust by ``k = 2 T_max t_hover`` N. Roll: ``I_xx phi'' =
l3 k u_roll``; pitch: ``I_yy theta'' = (l1 + l2) k u_pitch`` (the mixer's front
rotor takes ``u_pitch``, each rear rotor ``-u_pitch / 2``). With
``b = arm k / I`` the gains ``kp = wn^2 / b`` and ``kd = 2 zeta wn / b`` place
both axes at ``wn`` rad/s with damping ``zeta``.

Failsafe vertical-speed loop (``st3m_vz.h``): the hold keeps 0 m/s, the descent
sinks at :data:`FAILSAFE_DESCENT_RATE_M_S`, a PI on the IMU-only vertical speed
around the hover throttle. Near hover ``d(vertical acceleration)/d(throttle)
= b = 2 g / t_hover`` (thrust grows with the square of the throttle), so
``kp = 2 zeta wn / b`` and ``ki = wn^2 / b`` place the loop at
:data:`VZ_WN_RAD_S`, :data:`VZ_ZETA`. The descent's time limit is at least
long enough to come down from :data:`FAILSAFE_MAX_ALTITUDE_M` at that rate
with 50 % margin: ``max(failsafe_descend_max_s, 1.5 * 30 m / rate)``, so the
vehicle file's value is a floor (a limit shorter than the descent would stop
the motors in the air).
"""

from __future__ import annotations

import argparse
import math
import re
from pathlib import Path

from st3m.errors import St3mError
from st3m.paths import FIRMWARE_DIR
from st3m.sim.params import G, VehicleParams, load_vehicle

__all__ = [
    "HEADER_PATH",
    "TRIM_DECIMALS",
    "hover_setpoints",
    "stale_reason",
    "LEVEL_WN_RAD_S",
    "LEVEL_ZETA",
    "LEVEL_MAX_CORRECTION",
    "VZ_WN_RAD_S",
    "VZ_ZETA",
    "FAILSAFE_DESCENT_RATE_M_S",
    "FAILSAFE_MAX_ALTITUDE_M",
    "config_values",
    "generate",
    "generated_args",
    "write_header",
    "main",
]

HEADER_PATH = FIRMWARE_DIR / "lib" / "st3m_core" / "src" / "st3m_vehicle_config.h"

LEVEL_WN_RAD_S = 6.0  # natural frequency of the failsafe levelling loop, rad/s (motor lag 30 ms)
LEVEL_ZETA = 0.7  # its damping ratio
LEVEL_MAX_CORRECTION = 0.25  # throttle authority of the levelling loop on each axis
TRIM_DECIMALS = 6  # hover throttle / tilt (rad) as written to the header
VZ_WN_RAD_S = 1.5  # natural frequency of the failsafe vertical-speed loop, rad/s
VZ_ZETA = 0.9  # its damping ratio
FAILSAFE_DESCENT_RATE_M_S = 1.0  # failsafe sink rate, m/s (touchdown goal: <= 1.5 m/s)
FAILSAFE_MAX_ALTITUDE_M = 30.0  # highest link loss the descent time limit is sized for, m


def hover_setpoints(vehicle: VehicleParams) -> tuple[float, float]:
    """(hover_throttle, hover_tilt_rad) for the firmware: the means of the hover trim's
    three throttles and two tilts (``hover_trim(vehicle, SimOptions())``), rounded to
    :data:`TRIM_DECIMALS` decimals."""
    import numpy as np

    from st3m.sim.ptable import SimOptions
    from st3m.sim.trim import hover_trim

    t = hover_trim(vehicle, SimOptions())
    return (
        round(float(np.mean(t.throttle)), TRIM_DECIMALS) + 0.0,
        round(float(np.mean(t.mu)), TRIM_DECIMALS) + 0.0,  # + 0.0: never -0.0
    )


# (name, unit / meaning); the C macro is ST3M_VC_<NAME upper>
_FIELDS: tuple[tuple[str, str], ...] = (
    ("esc_min_us", "ESC pulse at throttle 0, standard-PWM us"),
    ("esc_max_us", "ESC pulse at throttle 1, standard-PWM us"),
    ("servo_center_us_1", "right tilt servo pulse at tilt 0, us"),
    ("servo_center_us_2", "left tilt servo pulse at tilt 0, us"),
    ("servo_us_per_rad_1", "right tilt servo slope, us/rad (sign = direction)"),
    ("servo_us_per_rad_2", "left tilt servo slope, us/rad (sign = direction)"),
    ("servo_min_us", "servo pulse travel limit, us"),
    ("servo_max_us", "servo pulse travel limit, us"),
    ("tilt_min_rad", "tilt travel lower limit, rad"),
    ("tilt_max_rad", "tilt travel upper limit, rad"),
    ("hover_tilt_rad", "tilt while disarmed and in failsafe, rad (trim)"),
    ("hover_throttle", "failsafe hold throttle, fraction (trim)"),
    ("descent_throttle", "failsafe descent throttle, fraction"),
    ("descend_max_us", "longest FAILSAFE_DESCEND before the motors stop, us"),
    ("level_kp_roll", "levelling loop, throttle per rad of roll"),
    ("level_kd_roll", "levelling loop, throttle per rad/s of roll rate"),
    ("level_kp_pitch", "levelling loop, throttle per rad of pitch"),
    ("level_kd_pitch", "levelling loop, throttle per rad/s of pitch rate"),
    ("level_max_correction", "levelling loop authority per axis, throttle"),
    ("descent_rate_m_s", "failsafe descent sink rate, m/s (IMU vertical-speed loop)"),
    ("vz_kp", "vertical-speed loop, throttle per m/s"),
    ("vz_ki", "vertical-speed loop, throttle per m"),
    ("gear_height_m", "CG above the ground resting on the gear, m (on-board resting height)"),
)
_INT_FIELDS = frozenset({"descend_max_us"})


def config_values(vehicle: VehicleParams, hover_throttle: float, hover_tilt: float) -> dict[str, float | int]:
    """The firmware's vehicle-derived defaults, by field name (see ``_FIELDS``).

    ``hover_throttle`` is a fraction in (0, 1); ``hover_tilt`` in rad within the
    vehicle's tilt travel. Raises :class:`St3mError` otherwise.
    """
    if not (math.isfinite(hover_throttle) and 0.0 < hover_throttle < 1.0):
        raise St3mError(
            f"hover_throttle must be a fraction in (0, 1), got {hover_throttle!r}; "
            "take it from the trim solver (st3m.sim.trim)"
        )
    sv = vehicle.servo
    if not (math.isfinite(hover_tilt) and sv.mu_min <= hover_tilt <= sv.mu_max):
        raise St3mError(
            f"hover_tilt {hover_tilt!r} rad is outside the tilt travel "
            f"{sv.mu_min:.4f}..{sv.mu_max:.4f} rad (servo.mu_min_deg/mu_max_deg)"
        )
    fw = vehicle.firmware
    for k in (1, 2):
        c = getattr(fw, f"servo_center_us_{k}")
        s = getattr(fw, f"servo_us_per_rad_{k}")
        pulse = c + s * hover_tilt
        if not fw.servo_min_us <= pulse <= fw.servo_max_us:
            raise St3mError(
                f"hover tilt {hover_tilt:.4f} rad needs servo {k} at {pulse:.1f} us, outside "
                f"firmware.servo_min_us..servo_max_us ({fw.servo_min_us}..{fw.servo_max_us})"
            )
    g = vehicle.geometry
    k_thrust = 2.0 * vehicle.max_thrust_per_rotor_n * hover_throttle  # N per unit throttle
    b_roll = g.l3_m * k_thrust / vehicle.mass.ixx_kgm2
    b_pitch = (g.l1_m + g.l2_m) * k_thrust / vehicle.mass.iyy_kgm2
    wn, zeta = LEVEL_WN_RAD_S, LEVEL_ZETA
    b_vz = 2.0 * G / hover_throttle  # vertical acceleration per unit throttle, m/s^2
    descend_max_s = max(fw.failsafe_descend_max_s, 1.5 * FAILSAFE_MAX_ALTITUDE_M / FAILSAFE_DESCENT_RATE_M_S)
    return {
        "esc_min_us": fw.esc_min_us,
        "esc_max_us": fw.esc_max_us,
        "servo_center_us_1": fw.servo_center_us_1,
        "servo_center_us_2": fw.servo_center_us_2,
        "servo_us_per_rad_1": fw.servo_us_per_rad_1,
        "servo_us_per_rad_2": fw.servo_us_per_rad_2,
        "servo_min_us": fw.servo_min_us,
        "servo_max_us": fw.servo_max_us,
        "tilt_min_rad": sv.mu_min,
        "tilt_max_rad": sv.mu_max,
        "hover_tilt_rad": float(hover_tilt),
        "hover_throttle": float(hover_throttle),
        "descent_throttle": fw.descent_throttle_ratio * hover_throttle,
        "descend_max_us": round(descend_max_s * 1e6),
        "level_kp_roll": wn * wn / b_roll,
        "level_kd_roll": 2.0 * zeta * wn / b_roll,
        "level_kp_pitch": wn * wn / b_pitch,
        "level_kd_pitch": 2.0 * zeta * wn / b_pitch,
        "level_max_correction": LEVEL_MAX_CORRECTION,
        "descent_rate_m_s": FAILSAFE_DESCENT_RATE_M_S,
        "vz_kp": 2.0 * VZ_ZETA * VZ_WN_RAD_S / b_vz,
        "vz_ki": VZ_WN_RAD_S * VZ_WN_RAD_S / b_vz,
        "gear_height_m": g.gear_height_m,
    }


def _c_float(v: float) -> str:
    s = f"{v:.9g}"  # float32 round-trips through 9 significant digits
    if not any(ch in s for ch in ".e"):
        s += ".0"
    return s + "f"


def generate(
    vehicle: VehicleParams, hover_throttle: float | None = None, hover_tilt: float | None = None
) -> str:
    """Text of ``st3m_vehicle_config.h`` for ``vehicle``; hover values from the trim unless given."""
    if hover_throttle is None or hover_tilt is None:
        h, mu = hover_setpoints(vehicle)
        hover_throttle = h if hover_throttle is None else hover_throttle
        hover_tilt = mu if hover_tilt is None else hover_tilt
    vals = config_values(vehicle, hover_throttle, hover_tilt)
    name = vehicle.name.replace("*/", "* /").replace("\\", "/").replace('"', "'")
    lines = [
        "/* st3m_vehicle_config.h: GENERATED by python/st3m/firmware/config_header.py.",
        " * Do not edit; regenerate with `st3m firmware-config` after editing the vehicle file.",
        f" * vehicle: {name}, sha256 {vehicle.sha256}",
        " * hover throttle / tilt: means of hover_trim(vehicle, SimOptions()) unless overridden",
        f" * generate(vehicle, hover_throttle={float(hover_throttle)!r}, hover_tilt={float(hover_tilt)!r})",
        " */",
        "#ifndef ST3M_VEHICLE_CONFIG_H",
        "#define ST3M_VEHICLE_CONFIG_H",
        "",
        f'#define ST3M_VC_VEHICLE_NAME "{name}"',
    ]
    for field, doc in _FIELDS:
        v = vals[field]
        text = f"{int(v)}u" if field in _INT_FIELDS else _c_float(float(v))
        lines.append(f"#define ST3M_VC_{field.upper():<24} {text:<16} /* {doc} */")
    lines += ["", "#endif /* ST3M_VEHICLE_CONFIG_H */", ""]
    return "\n".join(lines)


_ARGS_RE = re.compile(r"generate\(vehicle, hover_throttle=([^,]+), hover_tilt=([^)]+)\)")


def generated_args(text: str) -> tuple[float, float]:
    """The (hover_throttle, hover_tilt) a generated header was made with."""
    m = _ARGS_RE.search(text)
    try:
        if m is None:
            raise ValueError
        return float(m.group(1)), float(m.group(2))
    except ValueError:
        raise St3mError(
            "not a generated st3m_vehicle_config.h (no readable generate(...) line); "
            "regenerate it with `st3m firmware-config`"
        ) from None


def write_header(
    vehicle: VehicleParams,
    hover_throttle: float | None = None,
    hover_tilt: float | None = None,
    path: Path | None = None,
) -> Path:
    out = Path(path) if path is not None else HEADER_PATH
    out.write_text(generate(vehicle, hover_throttle, hover_tilt), encoding="utf-8")
    return out


def stale_reason(vehicle: VehicleParams, path: Path | None = None) -> str | None:
    """Why the header at ``path`` is not what :func:`generate` writes for ``vehicle`` now (None: fresh)."""
    p = Path(path) if path is not None else HEADER_PATH
    if not p.is_file():
        return f"{p} does not exist"
    text = p.read_text(encoding="utf-8")
    try:
        h, mu = generated_args(text)
    except St3mError as exc:
        return str(exc)
    want_h, want_mu = hover_setpoints(vehicle)
    tol = 0.5 * 10.0**-TRIM_DECIMALS + 1e-12
    if abs(h - want_h) > tol or abs(mu - want_mu) > tol:
        return (
            f"{p} has hover_throttle={h!r}, hover_tilt={mu!r}; the trim of the vehicle gives "
            f"{want_h!r}, {want_mu!r}"
        )
    if generate(vehicle, h, mu) != text:
        return f"{p} differs from what the vehicle file {vehicle.name!r} generates"
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m st3m.firmware.config_header", description=__doc__)
    ap.add_argument("--vehicle", default=None, help="vehicle TOML (default: the shipped one)")
    ap.add_argument("--hover-throttle", type=float, default=None, help="override the trim throttle, 0..1")
    ap.add_argument("--hover-tilt", type=float, default=None, help="override the trim tilt, rad")
    ap.add_argument("--out", default=None, help=f"output path (default: {HEADER_PATH})")
    a = ap.parse_args(argv)
    try:
        p = write_header(load_vehicle(a.vehicle), a.hover_throttle, a.hover_tilt, a.out)
    except St3mError as exc:
        ap.exit(2, f"error: {exc}\n")
    print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
