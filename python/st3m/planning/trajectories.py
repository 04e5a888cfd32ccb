"""Reference trajectories: time-stamped NED positions, from a CSV file or built in.

A :class:`Trajectory` is the reference ``T`` of the paper's Algorithm 2: arrays
``t`` (M,) in seconds, strictly increasing from 0, and ``pos`` (M, 3) in metres,
NED (x north, y east, z down; altitude = -z), the position of the vehicle's
centre of gravity. Between samples it is interpolated linearly; before the
first sample it is the first point and after the last the last point.

Every trajectory lasts at most :data:`MAX_DURATION_S` (1 h) and keeps every
coordinate within :data:`MAX_COORD_M` (10 km) of the origin.

CSV files have a header with (at least) the columns ``t,x,y,z``; any other
columns are ignored. ``t`` may start at any value (it is shifted to 0). A
UTF-8 byte-order mark (Excel's "CSV UTF-8") is accepted. A CSV reference is
flown as given, so it must also be flyable: never below the ground
(``z <= 0``; ground level is ``z = 0``, the vehicle's centre of gravity then
stands ``gear_height_m`` higher) and never faster than :data:`MAX_SPEED_M_S`
(100 m/s): within any 1 s the reference moves at most 100 m (true steps, as in
``steps``, are fine). A CSV trajectory whose first point is at ground level
(``z >= -GROUND_START_M``, within 1 cm of 0) starts on the ground at rest with
the motors stopped, as the built-in ``transition`` does; any other starts in
hover at its first point. :meth:`Trajectory.to_csv` writes trajectories that
follow this rule, so a CSV round trip keeps ``start_on_ground``.

Built-in evaluation trajectories (:data:`BUILTIN`)
------------------------------------------------------
``transition``
    The paper's mission (Fig. 7): on the ground at rest for 1 s, take off to
    10 m in 5 s, hover 3 s, accelerate north to the cruise speed
    ``CRUISE_SPEED_M_S`` = 12 m/s in 6 s, cruise 10 s (120 m), decelerate in
    6 s, hover 3 s, land in 8 s, rest 2 s. 44 s, 192 m north. Every move is a
    quintic smoothstep (zero velocity and acceleration at both ends) in
    position (take-off, landing) or in speed (acceleration, deceleration), so
    the reference is C2. 12 m/s is below the wing's stall speed (about 13.5
    m/s at the default vehicle's C_L,max) and reached with peak accelerations
    of 3.75 m/s^2: a speed a hover-chasing policy, trained on targets up to
    K = 10 m away, can plausibly follow; the airframe's 25 m/s fixed-wing
    cruise (Table I) is not what the paper's simulation flies either.
``steps``
    Step moves between hover points at 10 m: 4 m north, 4 m east and 2 m up,
    back west and down, back south (true steps: the position jumps), held
    6 s each. Starts in hover.
``climb-turn``
    From hover at 10 m, accelerate north to 8 m/s, fly a 270 deg right turn
    of radius 25 m while climbing at 1 m/s, then decelerate to hover.

Tuning trajectories (:data:`TUNING`, for ``st3m tune-pid``; never evaluated)
---------------------------------------------------------------------------
``tune-transition`` (15 m altitude, 9 m/s cruise, shorter phases),
``tune-steps`` (3 m steps at 6 m altitude, a different pattern),
``tune-turn`` (a 180 deg left turn at 6 m/s, radius 15 m, descending).

The ST3M controller's choices (the planner's lead, the target integrator,
the velocity damping, the heading follow, which trained policy ships) are made on
:data:`ST3M_TUNING`: these three plus ``tune-cruise`` (8 m altitude, 12 m/s
cruise for 12 s, shorter phases), because whether a policy holds the
product's cruise speed for long is what a 9 m/s, 5 s cruise does not show.
The PID keeps its own set (``st3m tune-pid``), tuned before it existed.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from st3m.errors import St3mError
from st3m.planning.interp import interp3

__all__ = [
    "Trajectory",
    "BUILTIN",
    "TUNING",
    "ST3M_TUNING",
    "CRUISE_SPEED_M_S",
    "load_trajectory",
    "builtin",
    "smoothstep5",
    "MAX_DURATION_S",
    "MAX_COORD_M",
    "MAX_SPEED_M_S",
    "GROUND_START_M",
]

CRUISE_SPEED_M_S = 12.0
DT_S = 0.01  # sample period of the built-in trajectories
MAX_DURATION_S = 3600.0  # s, longest trajectory (a 1 h reference is already 360 000 control ticks)
MAX_COORD_M = 10_000.0  # m, largest |x|, |y|, |z|
MAX_SPEED_M_S = 100.0  # m/s, fastest CSV reference: at most 100 m within any 1 s
GROUND_START_M = 0.01  # m, a CSV trajectory whose first z is within this of 0 starts on the ground


@dataclass(frozen=True)
class Trajectory:
    """Reference positions over time. ``t`` (M,) s strictly increasing from 0; ``pos`` (M, 3) m NED."""

    name: str
    t: np.ndarray
    pos: np.ndarray
    start_on_ground: bool = False

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=np.float64)
        p = np.asarray(self.pos, dtype=np.float64)
        _validate(t, p, self.name)
        object.__setattr__(self, "t", t - t[0])
        object.__setattr__(self, "pos", p)

    @property
    def duration(self) -> float:
        """s, time of the last sample."""
        return float(self.t[-1])

    @property
    def start(self) -> np.ndarray:
        return self.pos[0].copy()

    @property
    def end(self) -> np.ndarray:
        return self.pos[-1].copy()

    def at(self, t: np.ndarray | float) -> np.ndarray:
        """Positions (..., 3) at times ``t`` (...), linear interpolation, held outside [0, duration]."""
        return interp3(t, self.t, self.pos)  # = np.interp per axis, in one compiled call

    def velocity(self, t: np.ndarray | float) -> np.ndarray:
        """Velocities (..., 3) m/s NED at times ``t``: central differences of the samples, interpolated."""
        v = np.gradient(self.pos, self.t, axis=0) if len(self.t) > 1 else np.zeros_like(self.pos)
        tt = np.asarray(t, dtype=np.float64)
        return np.stack([np.interp(tt, self.t, v[:, i]) for i in range(3)], axis=-1)

    def to_csv(self, path: str | Path) -> None:
        """Write ``t,x,y,z``; the first point's height carries ``start_on_ground`` (module docstring)."""
        if self.start_on_ground != _starts_on_ground(self.pos):
            raise St3mError(
                f"trajectory {self.name}: start_on_ground={self.start_on_ground} with a first point at "
                f"z = {self.pos[0, 2]} m cannot be written as CSV, where a trajectory starts on the ground "
                f"exactly when its first z is within {GROUND_START_M} m of 0; move the first point to the "
                "ground (z = 0) or up, to match the flag"
            )
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t", "x", "y", "z"])
            for ti, p in zip(self.t, self.pos, strict=True):
                w.writerow([f"{ti:.6f}", f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}"])

    @classmethod
    def from_csv(cls, path: str | Path) -> Trajectory:
        """Load ``t,x,y,z`` (s, m NED) from a CSV file with a header row.

        The trajectory starts on the ground when its first point is at ground
        level (``z >= -GROUND_START_M``, within 1 cm of 0), else in hover there.
        Refused with :class:`St3mError` (naming the data row): fewer than 2
        rows, a non-number, NaN or inf, ``t`` not strictly increasing, a
        duration over 1 h, a coordinate beyond 10 km, a point below the ground
        (``z > 0``), or more than 100 m travelled within 1 s.
        """
        p = Path(path)
        if not p.is_file():
            raise St3mError(f"trajectory file {p} not found; give a CSV with columns t,x,y,z or a built-in "
                            f"name ({', '.join(BUILTIN)})")  # fmt: skip
        try:
            with open(p, newline="", encoding="utf-8-sig") as f:  # -sig: Excel's byte-order mark
                rows = list(csv.reader(f))
        except (OSError, UnicodeDecodeError) as exc:
            raise St3mError(f"{p}: cannot read: {exc}") from None
        rows = [r for r in rows if r and any(c.strip() for c in r)]
        if not rows:
            raise St3mError(f"{p}: empty file; expected a header row t,x,y,z and at least two data rows")
        header = [c.strip().lower() for c in rows[0]]
        missing = [c for c in ("t", "x", "y", "z") if c not in header]
        if missing:
            raise St3mError(
                f"{p}: missing column(s) {', '.join(missing)} in the header {rows[0]}; the first row must "
                "name the columns t,x,y,z (seconds, metres NED: x north, y east, z down)"
            )
        if len(rows) < 3:  # the header and at least two samples
            raise St3mError(
                f"{p}: {len(rows) - 1} data row(s) under the header; a trajectory needs at least two rows "
                "t,x,y,z (such as 0,0,0,-5 and 10,0,0,-5 for a 10 s hover at 5 m)"
            )
        idx = [header.index(c) for c in ("t", "x", "y", "z")]
        data = np.empty((len(rows) - 1, 4))
        for i, r in enumerate(rows[1:], start=2):
            for j, k in enumerate(idx):
                try:
                    data[i - 2, j] = float(r[k])
                except (IndexError, ValueError):
                    cell = r[k] if k < len(r) else "<missing>"
                    raise St3mError(f"{p}:{i}: column {'txyz'[j]} is not a number: {cell!r}") from None
        try:
            tr = cls(p.stem, data[:, 0], data[:, 1:4], start_on_ground=_starts_on_ground(data[:, 1:4]))
        except St3mError as exc:
            raise St3mError(f"{p}: {exc}") from None
        _validate_flyable(tr.t, tr.pos, str(p))
        return tr


def _starts_on_ground(pos: np.ndarray) -> bool:
    return bool(pos[0, 2] >= -GROUND_START_M)


def _validate_flyable(t: np.ndarray, p: np.ndarray, name: str) -> None:
    """A CSV reference is flown as given: never below the ground, never faster than MAX_SPEED_M_S."""
    below = p[:, 2] > 1e-6  # (a micrometre of rounding)
    if below.any():
        i = int(np.flatnonzero(below)[0])
        raise St3mError(
            f"{name}: data row {i + 2} has z = {p[i, 2]} m, below the ground; z is down (NED), ground "
            "level is z = 0 and altitude is -z: give heights as negative z (10 m up is z = -10)"
        )
    # The reference is linear between samples and held outside them, so the displacement over a 1 s
    # window [s, s + 1] is largest for a window that starts or ends at a sample: check those.
    for s0 in (t, t - 1.0):
        a = np.stack([np.interp(s0, t, p[:, j]) for j in range(3)], axis=1)
        b = np.stack([np.interp(s0 + 1.0, t, p[:, j]) for j in range(3)], axis=1)
        d = np.linalg.norm(b - a, axis=1)
        if (d > MAX_SPEED_M_S + 1e-9).any():
            i = int(np.argmax(d))
            k0 = max(int(np.searchsorted(t, s0[i], "right")) - 1, 0)
            k1 = min(int(np.searchsorted(t, s0[i] + 1.0)), t.size - 1)
            raise St3mError(
                f"{name}: the reference moves {d[i]:.1f} m within 1 s (data rows {k0 + 2}-{k1 + 2}), "
                f"faster than {MAX_SPEED_M_S:g} m/s; positions are in metres and t in seconds: slow it "
                "down (spread the rows over more time)"
            )


def _validate(t: np.ndarray, p: np.ndarray, name: str) -> None:
    if t.ndim != 1 or p.shape != (t.size, 3):
        raise St3mError(f"trajectory {name}: t must be (M,) and pos (M, 3), got {t.shape} and {p.shape}")
    if t.size < 2:
        raise St3mError(f"trajectory {name}: needs at least 2 samples, got {t.size}")
    bad = ~np.isfinite(t) | ~np.isfinite(p).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise St3mError(
            f"trajectory {name}: sample {i} (data row {i + 2}) is NaN or infinite; every t,x,y,z must be"
            " finite"
        )
    dt = np.diff(t)
    if (dt <= 0).any():
        i = int(np.flatnonzero(dt <= 0)[0])
        raise St3mError(
            f"trajectory {name}: t is not strictly increasing at sample {i + 1} (data row {i + 3}): "
            f"{t[i]} then {t[i + 1]}; sort the rows by t and remove duplicate times"
        )
    duration = t[-1] - t[0]
    if duration > MAX_DURATION_S:
        raise St3mError(
            f"trajectory {name}: lasts {duration:g} s, longer than the {MAX_DURATION_S:g} s (1 h) the "
            "simulator flies; t is in seconds: shorten it or split it into several trajectories"
        )
    far = np.abs(p).max(axis=1) > MAX_COORD_M
    if far.any():
        i = int(np.flatnonzero(far)[0])
        raise St3mError(
            f"trajectory {name}: sample {i} (data row {i + 2}) at {p[i].tolist()} m is beyond "
            f"{MAX_COORD_M:g} m of the origin on some axis; positions are in metres (NED), keep every "
            f"x, y, z within +-{MAX_COORD_M:g} m"
        )


# ---------------------------------------------------------------- builders
def smoothstep5(u: np.ndarray) -> np.ndarray:
    """Quintic 0 -> 1 on u in [0, 1] with zero first and second derivatives at both ends (C2)."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


class _Builder:
    """Appends segments to a sampled trajectory, keeping positions continuous."""

    def __init__(self, start: tuple[float, float, float]) -> None:
        self.t = [0.0]
        self.p = [np.array(start, dtype=np.float64)]

    @property
    def last(self) -> np.ndarray:
        return self.p[-1]

    def _add(self, dur: float, f: Callable[[np.ndarray], np.ndarray]) -> None:
        n = max(1, round(dur / DT_S))
        tau = np.arange(1, n + 1) / n
        t0 = self.t[-1]
        pts = f(tau)
        self.t.extend((t0 + tau * dur).tolist())
        self.p.extend(list(pts))

    def hold(self, dur: float) -> None:
        p0 = self.last.copy()
        self._add(dur, lambda tau: np.repeat(p0[None], tau.size, 0))

    def move(self, dur: float, to: tuple[float, float, float]) -> None:
        """Rest-to-rest quintic move."""
        p0, p1 = self.last.copy(), np.asarray(to, dtype=np.float64)
        self._add(dur, lambda tau: p0 + smoothstep5(tau)[:, None] * (p1 - p0))

    def jump(self, to: tuple[float, float, float], then_hold: float) -> None:
        """A true step: the next sample is already at ``to``."""
        p1 = np.asarray(to, dtype=np.float64)
        self._add(then_hold, lambda tau: np.repeat(p1[None], tau.size, 0))

    def speed_change(self, dur: float, v0: float, v1: float, heading: float, climb: float = 0.0) -> None:
        """Straight line at ``heading`` (rad from north), speed v0 -> v1 by a quintic; climb in m per m."""
        p0 = self.last.copy()
        d = np.array([math.cos(heading), math.sin(heading), -climb])

        def f(tau):
            # integral of v0 + (v1 - v0) s5(tau) over [0, tau] * dur, closed form of the quintic's integral
            i5 = tau**4 * (2.5 - 3.0 * tau + tau * tau)  # int_0^tau s5
            s = dur * (v0 * tau + (v1 - v0) * i5)
            return p0 + s[:, None] * d

        self._add(dur, f)

    def arc(self, speed: float, radius: float, angle: float, heading: float, climb_rate: float) -> float:
        """Constant-speed level arc (angle > 0 turns right), climbing at climb_rate m/s; returns heading."""
        p0 = self.last.copy()
        dur = abs(angle) * radius / speed
        sgn = 1.0 if angle > 0 else -1.0
        # centre to the right (sgn > 0) or left of the current heading
        c = p0[:2] + radius * np.array(
            [math.cos(heading + sgn * math.pi / 2), math.sin(heading + sgn * math.pi / 2)]
        )
        a0 = math.atan2(p0[1] - c[1], p0[0] - c[0])

        def f(tau):
            a = a0 + sgn * tau * abs(angle)
            xy = c[None] + radius * np.stack([np.cos(a), np.sin(a)], 1)
            z = p0[2] - climb_rate * dur * tau
            return np.concatenate([xy, z[:, None]], 1)

        self._add(dur, f)
        return heading + angle

    def build(self, name: str, on_ground: bool = False) -> Trajectory:
        return Trajectory(name, np.array(self.t), np.array(self.p), start_on_ground=on_ground)


def _transition(name="transition", alt=10.0, v=CRUISE_SPEED_M_S, t_acc=6.0, t_cruise=10.0, t_up=5.0,
                t_down=8.0, t_hover=3.0) -> Trajectory:  # fmt: skip
    b = _Builder((0.0, 0.0, 0.0))
    b.hold(1.0)
    b.move(t_up, (0.0, 0.0, -alt))
    b.hold(t_hover)
    b.speed_change(t_acc, 0.0, v, 0.0)
    b.speed_change(t_cruise, v, v, 0.0)
    b.speed_change(t_acc, v, 0.0, 0.0)
    b.hold(t_hover)
    x = b.last
    b.move(t_down, (x[0], x[1], 0.0))
    b.hold(2.0)
    return b.build(name, on_ground=True)


def _steps(name="steps", alt=10.0, d=4.0, dz=2.0, hold=6.0, pattern=None) -> Trajectory:
    b = _Builder((0.0, 0.0, -alt))
    b.hold(2.0)
    pts = pattern or [(d, 0.0, -alt), (d, d, -alt - dz), (0.0, d, -alt), (0.0, 0.0, -alt)]
    for p in pts:
        b.jump(p, hold)
    return b.build(name)


def _climb_turn(name="climb-turn", alt=10.0, v=8.0, radius=25.0, angle=1.5 * math.pi, climb=1.0,
                t_acc=4.0) -> Trajectory:  # fmt: skip
    b = _Builder((0.0, 0.0, -alt))
    b.hold(2.0)
    b.speed_change(t_acc, 0.0, v, 0.0)
    hdg = b.arc(v, radius, angle, 0.0, climb)
    b.speed_change(t_acc, v, 0.0, hdg)
    b.hold(4.0)
    return b.build(name)


BUILTIN: dict[str, Callable[[], Trajectory]] = {
    "transition": _transition,
    "steps": _steps,
    "climb-turn": _climb_turn,
}
TUNING: dict[str, Callable[[], Trajectory]] = {
    "tune-transition": lambda: _transition(
        "tune-transition", alt=15.0, v=9.0, t_acc=4.0, t_cruise=5.0, t_up=4.0, t_down=6.0, t_hover=2.0
    ),  # fmt: skip
    "tune-steps": lambda: _steps(
        "tune-steps",
        alt=6.0,
        hold=4.0,
        pattern=[(0.0, 3.0, -6.0), (3.0, 3.0, -8.0), (3.0, 0.0, -6.0), (0.0, 0.0, -6.0)],
    ),
    "tune-turn": lambda: _climb_turn(
        "tune-turn", alt=12.0, v=6.0, radius=15.0, angle=-math.pi, climb=-0.5, t_acc=3.0
    ),  # fmt: skip
}


ST3M_TUNING: dict[str, Callable[[], Trajectory]] = {
    **TUNING,
    "tune-cruise": lambda: _transition(
        "tune-cruise",
        alt=8.0,
        v=CRUISE_SPEED_M_S,
        t_acc=5.0,
        t_cruise=12.0,
        t_up=4.0,
        t_down=6.0,
        t_hover=2.0,
    ),  # fmt: skip
}


def builtin(name: str) -> Trajectory:
    """A built-in evaluation or tuning trajectory by name."""
    f = BUILTIN.get(name) or ST3M_TUNING.get(name)
    if f is None:
        raise St3mError(f"unknown trajectory {name!r}; built-ins: {', '.join([*BUILTIN, *ST3M_TUNING])}, "
                        "or give a CSV file with columns t,x,y,z")  # fmt: skip
    return f()


def load_trajectory(spec: str | Path) -> Trajectory:
    """A built-in name, or a path to a CSV file (anything ending in .csv or an existing file)."""
    s = str(spec)
    if s in BUILTIN or s in ST3M_TUNING:
        return builtin(s)
    if s.lower().endswith(".csv") or Path(s).exists():
        return Trajectory.from_csv(s)
    return builtin(s)
