"""Vehicle parameters: frozen dataclasses with units, loaded from a TOML file.

A vehicle is a TOML file (``st3m/vehicles/default.toml`` is the paper's
airframe; copy and edit it). Each section maps to one frozen dataclass below;
field names carry their unit (``mass_kg``, ``l1_m``, ``mu_max_deg``). Values
derived from others (``k_f``, ``k_m``, ``mu_min`` in radians, the inertia
matrix) are properties, never fields filled in later.

Loading is all-or-nothing: a missing key, an unknown key (a typo), a wrong
type, a negative mass or an impossible geometry raises
:class:`~st3m.errors.St3mError` naming the file and the key, and nothing is
returned half-loaded.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import tomllib
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, get_type_hints

from st3m.errors import St3mError
from st3m.paths import VEHICLES_DIR

__all__ = [
    "G",
    "MassProps",
    "Geometry",
    "Rotors",
    "Servos",
    "Aero",
    "Ground",
    "Imu",
    "Battery",
    "FirmwareCal",
    "VehicleParams",
    "DEFAULT_VEHICLE",
    "ESC_MAX_PULSE_US",
    "load_vehicle",
]

G = 9.80665  # m/s^2, standard gravity
DEFAULT_VEHICLE = VEHICLES_DIR / "default.toml"
# Longest ESC pulse, standard-PWM us: the 400 Hz frame (2500 us) less 250 us of low
# time. The firmware core checks the same bound (ST3M_FW_ESC_MAX_PULSE_US in st3m_fw.h).
ESC_MAX_PULSE_US = 2250.0


def _require(cond: bool, key: str, why: str) -> None:
    if not cond:
        raise ValueError(f"{key}: {why}")


@dataclass(frozen=True)
class MassProps:
    mass_kg: float
    ixx_kgm2: float
    iyy_kgm2: float
    izz_kgm2: float

    def __post_init__(self) -> None:
        _require(self.mass_kg > 0, "mass_kg", f"must be > 0 kg, got {self.mass_kg}")
        for k in ("ixx_kgm2", "iyy_kgm2", "izz_kgm2"):
            _require(getattr(self, k) > 0, k, f"must be > 0 kg m^2, got {getattr(self, k)}")
        i = (self.ixx_kgm2, self.iyy_kgm2, self.izz_kgm2)
        # principal moments of a real body obey the triangle inequality
        _require(
            i[0] + i[1] >= i[2] and i[1] + i[2] >= i[0] and i[0] + i[2] >= i[1],
            "ixx_kgm2/iyy_kgm2/izz_kgm2",
            f"violate the triangle inequality (each <= sum of the other two): {i}",
        )


@dataclass(frozen=True)
class Geometry:
    body_length_m: float
    wing_span_m: float
    l1_m: float
    l2_m: float
    l3_m: float
    gear_height_m: float

    def __post_init__(self) -> None:
        for k in ("body_length_m", "wing_span_m", "l1_m", "l2_m", "l3_m", "gear_height_m"):
            _require(getattr(self, k) > 0, k, f"must be > 0 m, got {getattr(self, k)}")
        _require(
            self.l1_m + self.l2_m <= self.body_length_m,
            "l1_m + l2_m",
            f"rotors {self.l1_m + self.l2_m:.3f} m apart do not fit a body of "
            f"{self.body_length_m} m (body_length_m)",
        )
        _require(
            self.l3_m <= self.wing_span_m / 2,
            "l3_m",
            f"lateral rotor offset {self.l3_m} m exceeds half the wing span {self.wing_span_m / 2} m",
        )


@dataclass(frozen=True)
class Rotors:
    thrust_to_weight: float
    omega_max_rad_s: float
    k_m_over_k_f_m: float
    motor_tau_s: float
    rotor_inertia_kgm2: float
    spin_1: int
    spin_2: int
    spin_3: int

    def __post_init__(self) -> None:
        _require(self.thrust_to_weight > 1, "thrust_to_weight", "must be > 1 or it cannot hover")
        _require(self.omega_max_rad_s > 0, "omega_max_rad_s", "must be > 0 rad/s")
        _require(self.k_m_over_k_f_m >= 0, "k_m_over_k_f_m", "must be >= 0 m")
        _require(self.motor_tau_s > 0, "motor_tau_s", "must be > 0 s")
        _require(self.rotor_inertia_kgm2 >= 0, "rotor_inertia_kgm2", "must be >= 0 kg m^2")
        for k in ("spin_1", "spin_2", "spin_3"):
            _require(getattr(self, k) in (-1, 1), k, "must be +1 or -1")

    @property
    def spins(self) -> tuple[int, int, int]:
        return (self.spin_1, self.spin_2, self.spin_3)


@dataclass(frozen=True)
class Servos:
    mu_min_deg: float
    mu_max_deg: float
    rate_deg_s: float
    hover_mu_deg: float

    def __post_init__(self) -> None:
        _require(self.mu_min_deg < self.mu_max_deg, "mu_min_deg", "must be < mu_max_deg")
        _require(
            -180 <= self.mu_min_deg and self.mu_max_deg <= 180,
            "mu_min_deg/mu_max_deg",
            "tilt travel must stay within -180..180 deg",
        )
        _require(self.rate_deg_s > 0, "rate_deg_s", "must be > 0 deg/s")
        _require(
            self.mu_min_deg <= self.hover_mu_deg <= self.mu_max_deg,
            "hover_mu_deg",
            "must lie within mu_min_deg..mu_max_deg",
        )

    @property
    def mu_min(self) -> float:
        """Tilt travel lower limit, rad."""
        return math.radians(self.mu_min_deg)

    @property
    def mu_max(self) -> float:
        """Tilt travel upper limit, rad."""
        return math.radians(self.mu_max_deg)

    @property
    def rate(self) -> float:
        """Servo slew rate, rad/s."""
        return math.radians(self.rate_deg_s)

    @property
    def hover_mu(self) -> float:
        return math.radians(self.hover_mu_deg)


@dataclass(frozen=True)
class Aero:
    air_density_kg_m3: float
    wing_area_m2: float
    wing_chord_m: float
    cl0: float
    cl_alpha_per_rad: float
    alpha_stall_deg: float
    cd0: float
    oswald: float
    cd_flat_plate: float
    x_ac_m: float
    cm_q: float
    cl_p: float
    cn_r: float
    body_cda_x_m2: float
    body_cda_y_m2: float
    body_cda_z_m2: float

    def __post_init__(self) -> None:
        for k in ("air_density_kg_m3", "wing_area_m2", "wing_chord_m", "oswald"):
            _require(getattr(self, k) > 0, k, "must be > 0")
        for k in ("cd0", "cd_flat_plate", "body_cda_x_m2", "body_cda_y_m2", "body_cda_z_m2"):
            _require(getattr(self, k) >= 0, k, "must be >= 0")
        _require(0 < self.alpha_stall_deg < 45, "alpha_stall_deg", "must be in (0, 45) deg")
        _require(self.oswald <= 1.0, "oswald", "span efficiency must be <= 1")


@dataclass(frozen=True)
class Ground:
    stiffness_n_m: float
    damping_n_s_m: float
    friction: float

    def __post_init__(self) -> None:
        _require(self.stiffness_n_m > 0, "stiffness_n_m", "must be > 0 N/m")
        _require(self.damping_n_s_m >= 0, "damping_n_s_m", "must be >= 0 N s/m")
        _require(self.friction >= 0, "friction", "must be >= 0")


@dataclass(frozen=True)
class Imu:
    accel_noise_m_s2: float
    gyro_noise_rad_s: float
    accel_bias_m_s2: float
    gyro_bias_rad_s: float

    def __post_init__(self) -> None:
        for f in fields(self):
            _require(getattr(self, f.name) >= 0, f.name, "must be >= 0")


@dataclass(frozen=True)
class Battery:
    cells: int
    capacity_mah: float
    hover_current_a: float
    cruise_current_a: float
    cruise_speed_m_s: float

    def __post_init__(self) -> None:
        _require(self.cells > 0, "cells", "must be > 0")
        for k in ("capacity_mah", "hover_current_a", "cruise_current_a", "cruise_speed_m_s"):
            _require(getattr(self, k) > 0, k, "must be > 0")


@dataclass(frozen=True)
class FirmwareCal:
    esc_min_us: float
    esc_max_us: float
    servo_center_us_1: float
    servo_center_us_2: float
    servo_us_per_rad_1: float
    servo_us_per_rad_2: float
    servo_min_us: float
    servo_max_us: float
    descent_throttle_ratio: float
    failsafe_descend_max_s: float

    def __post_init__(self) -> None:
        _require(
            500 <= self.esc_min_us < self.esc_max_us <= ESC_MAX_PULSE_US,
            "esc_min_us/esc_max_us",
            f"need 500 <= esc_min_us < esc_max_us <= {ESC_MAX_PULSE_US:g} (the 400 Hz ESC frame is 2500 us "
            "and the ESC needs low time between pulses)",
        )
        _require(
            500 <= self.servo_min_us < self.servo_max_us <= 2500,
            "servo_min_us/servo_max_us",
            "need 500 <= servo_min_us < servo_max_us <= 2500",
        )
        for k in ("servo_center_us_1", "servo_center_us_2"):
            v = getattr(self, k)
            _require(self.servo_min_us <= v <= self.servo_max_us, k, "must lie in servo_min_us..max")
        for k in ("servo_us_per_rad_1", "servo_us_per_rad_2"):
            _require(getattr(self, k) != 0, k, "must be non-zero (sign sets the direction)")
        _require(
            0 < self.descent_throttle_ratio < 1,
            "descent_throttle_ratio",
            "must be in (0, 1): a fraction of the hover throttle",
        )
        _require(self.failsafe_descend_max_s > 0, "failsafe_descend_max_s", "must be > 0 s")


_SECTIONS: dict[str, type] = {
    "mass": MassProps,
    "geometry": Geometry,
    "rotor": Rotors,
    "servo": Servos,
    "aero": Aero,
    "ground": Ground,
    "imu": Imu,
    "battery": Battery,
    "firmware": FirmwareCal,
}


@dataclass(frozen=True)
class VehicleParams:
    """All constants of one airframe. Units are in the field names."""

    name: str
    mass: MassProps
    geometry: Geometry
    rotor: Rotors
    servo: Servos
    aero: Aero
    ground: Ground
    imu: Imu
    battery: Battery
    firmware: FirmwareCal
    source: str = "<memory>"
    sha256: str = ""

    # ---- derived (properties, never stored) ------------------------------
    @property
    def m(self) -> float:
        return self.mass.mass_kg

    @property
    def weight_n(self) -> float:
        return self.mass.mass_kg * G

    @property
    def k_f(self) -> float:
        """Thrust constant K_F, N s^2/rad^2: thrust_to_weight * m g / (3 omega_max^2)."""
        r = self.rotor
        return r.thrust_to_weight * self.weight_n / (3.0 * r.omega_max_rad_s**2)

    @property
    def k_m(self) -> float:
        """Reaction-torque constant K_M, N m s^2/rad^2."""
        return self.rotor.k_m_over_k_f_m * self.k_f

    @property
    def max_thrust_per_rotor_n(self) -> float:
        return self.k_f * self.rotor.omega_max_rad_s**2

    @property
    def aspect_ratio(self) -> float:
        return self.geometry.wing_span_m**2 / self.aero.wing_area_m2

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"vehicle": {"name": self.name}}
        for sec in _SECTIONS:
            d[sec] = dataclasses.asdict(getattr(self, sec))
        d["derived"] = {
            "k_f_n_s2_rad2": self.k_f,
            "k_m_nm_s2_rad2": self.k_m,
            "max_thrust_per_rotor_n": self.max_thrust_per_rotor_n,
            "weight_n": self.weight_n,
            "aspect_ratio": self.aspect_ratio,
        }
        d["source"] = {"file": self.source, "sha256": self.sha256}
        return d


def _build_section(cls: type, table: Any, sec: str, where: str) -> Any:
    if not isinstance(table, dict):
        raise St3mError(f"{where}: [{sec}] must be a table, got {type(table).__name__}")
    hints = get_type_hints(cls)
    names = [f.name for f in fields(cls)]
    unknown = sorted(set(table) - set(names))
    if unknown:
        raise St3mError(
            f"{where}: unknown key(s) {', '.join(f'{sec}.{k}' for k in unknown)}; "
            f"expected keys of [{sec}]: {', '.join(names)}"
        )
    values: dict[str, Any] = {}
    for name in names:
        if name not in table:
            raise St3mError(f"{where}: missing key {sec}.{name} (see {DEFAULT_VEHICLE} for an example)")
        v = table[name]
        want = hints[name]
        if want is float:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise St3mError(f"{where}: {sec}.{name} must be a number, got {v!r}")
            v = float(v)
            if not math.isfinite(v):
                raise St3mError(f"{where}: {sec}.{name} must be finite, got {v!r}")
        elif want is int:
            if isinstance(v, bool) or not isinstance(v, int):
                raise St3mError(f"{where}: {sec}.{name} must be an integer, got {v!r}")
        values[name] = v
    try:
        return cls(**values)
    except ValueError as exc:
        raise St3mError(f"{where}: {sec}.{exc}") from None


def vehicle_from_dict(data: dict[str, Any], where: str = "<memory>", sha256: str = "") -> VehicleParams:
    """Build and validate :class:`VehicleParams` from a parsed TOML document."""
    expected = {"vehicle", *_SECTIONS}
    unknown = sorted(set(data) - expected)
    if unknown:
        raise St3mError(f"{where}: unknown section(s) {unknown}; expected {sorted(expected)}")
    for sec in sorted(expected):
        if sec not in data:
            raise St3mError(f"{where}: missing section [{sec}]")
    veh = data["vehicle"]
    if not isinstance(veh, dict) or not isinstance(veh.get("name"), str) or not veh["name"]:
        raise St3mError(f"{where}: vehicle.name must be a non-empty string")
    if set(veh) - {"name"}:
        raise St3mError(f"{where}: unknown key(s) in [vehicle]: {sorted(set(veh) - {'name'})}")
    parts = {sec: _build_section(cls, data[sec], sec, where) for sec, cls in _SECTIONS.items()}
    params = VehicleParams(name=veh["name"], source=where, sha256=sha256, **parts)
    # cross-section checks
    _check_derived(params, where)
    g = params.geometry
    if params.rotor.rotor_inertia_kgm2 > params.mass.izz_kgm2:
        raise St3mError(f"{where}: rotor.rotor_inertia_kgm2 exceeds the airframe's izz_kgm2")
    if g.gear_height_m > g.body_length_m:
        raise St3mError(f"{where}: geometry.gear_height_m is taller than the body is long")
    return params


def _check_derived(params: VehicleParams, where: str) -> None:
    """Derived constants must be finite and positive: each input can be finite and yet their
    combination overflow (mass_kg = 1e308 weighs inf N) or vanish (omega_max_rad_s = 1e-300 squares to 0)."""
    r = params.rotor
    try:
        values = (params.weight_n, params.k_f, params.max_thrust_per_rotor_n)
    except (ZeroDivisionError, OverflowError):
        values = (math.nan,)
    if not all(math.isfinite(v) and v > 0 for v in values) or not math.isfinite(params.k_m):
        raise St3mError(
            f"{where}: mass.mass_kg = {params.m}, rotor.omega_max_rad_s = {r.omega_max_rad_s} and "
            f"rotor.thrust_to_weight = {r.thrust_to_weight} give no finite, positive weight and thrust "
            "constant k_f = thrust_to_weight * m g / (3 omega_max^2); give SI values of a real airframe "
            f"(the default, {DEFAULT_VEHICLE}: mass_kg = 1.0, omega_max_rad_s = 2600.0, "
            "thrust_to_weight = 4.0)"
        )


def load_vehicle(path: str | Path | None = None) -> VehicleParams:
    """Load and validate a vehicle file (the shipped default when ``path`` is None)."""
    p = Path(path) if path is not None else DEFAULT_VEHICLE
    if not p.is_file():
        raise St3mError(f"vehicle file {p} not found (the default is {DEFAULT_VEHICLE})")
    raw = p.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise St3mError(f"{p}: not valid TOML: {exc}") from None
    return vehicle_from_dict(data, where=str(p), sha256=hashlib.sha256(raw).hexdigest())
