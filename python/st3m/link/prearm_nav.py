"""Pre-arm checks of the navigation filter: has it converged, and is the source good enough to fly on.

One pure function, :func:`nav_reasons`, of the filter's
:class:`~st3m.link.navstate.NavAccuracy` (None: no filter output yet) and
:class:`NavLimits`; it returns one :class:`~st3m.link.prearm.Refusal` per
failed check (one line, how to fix it), appended to
:func:`st3m.link.prearm.prearm_reasons`'s by the supervisor.

* converged: at least ``min_fused`` position samples fused, the newest
  measured at most ``max_since_fix_s`` ago, and the filter's own 1-sigma
  position (horizontal), velocity and tilt within the limits; the tilt can
  not fall much below the accelerometer bias's share (0.3 m/s^2 is 1.7 deg)
  while the vehicle rests, hence 3 deg;
* source accuracy: the sigma the source reports (or
  :data:`st3m.link.position.DEFAULT_SIGMA`) within what the controllers and
  the trajectories need. The limits are those of the issue-22 goals: a GPS
  of 0.5 m / 0.8 m should still track within 1.5 sigma of the ideal, so the
  defaults allow 2x that (1.0 m horizontal, 1.6 m vertical, 0.5 m/s), and a
  source worse than that is refused by name rather than flown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from st3m.errors import St3mError
from st3m.link.navstate import NavAccuracy
from st3m.link.prearm import Refusal

__all__ = ["NavLimits", "nav_reasons", "accuracy_text"]


@dataclass(frozen=True)
class NavLimits:
    """Limits of the navigation pre-arm checks (units in the names, 1-sigma)."""

    min_fused: int = 20  # position samples (2 s of a 10 Hz GPS)
    max_since_fix_s: float = 0.5
    max_pos_h_m: float = 0.5  # the filter's own horizontal position sigma
    max_vel_m_s: float = 0.2
    max_tilt_deg: float = 3.0
    max_source_h_m: float = 1.0
    max_source_v_m: float = 1.6
    max_source_vel_m_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("max_since_fix_s", "max_pos_h_m", "max_vel_m_s", "max_tilt_deg",
                     "max_source_h_m", "max_source_v_m", "max_source_vel_m_s"):  # fmt: skip
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise St3mError(f"navigation pre-arm limit {name} must be a finite number > 0, got {v!r}")
        if not (isinstance(self.min_fused, int) and self.min_fused >= 1):
            raise St3mError(f"navigation pre-arm min_fused must be an integer >= 1, got {self.min_fused!r}")


def accuracy_text(acc: NavAccuracy | None) -> str:
    """The status line's navigation part: the filter's and the source's horizontal/vertical sigma."""
    if acc is None:
        return "nav -"
    return f"nav {acc.pos_h_m:.2f}/{acc.pos_v_m:.2f} m src {acc.source_h_m:.2f}/{acc.source_v_m:.2f} m"


def nav_reasons(
    acc: NavAccuracy | None, limits: NavLimits | None = None, source: str = "the position source"
):
    """Every failed navigation check (module docstring); empty when the filter may be flown on."""
    lim = limits or NavLimits()
    if acc is None:
        return [
            Refusal(
                "nav_converging",
                "the navigation filter has not started (it first calibrates the gyro on 2 s of "
                "still TELEMETRY): keep the vehicle still",
            )
        ]
    out: list[Refusal] = []
    src_bad = [
        (name, got, top)
        for name, got, top in (
            ("horizontal", acc.source_h_m, lim.max_source_h_m),
            ("vertical", acc.source_v_m, lim.max_source_v_m),
        )
        if not got <= top
    ]
    if acc.source_vel_m_s > lim.max_source_vel_m_s:
        out.append(
            Refusal(
                "source_accuracy",
                f"{source} reports a velocity sigma of {acc.source_vel_m_s:.2f} m/s "
                f"(limit {lim.max_source_vel_m_s:g} m/s): wait for a better fix or use a better source",
            )
        )
    for name, got, top in src_bad:
        out.append(
            Refusal(
                "source_accuracy",
                f"{source} reports a {name} sigma of {got:.2f} m (limit {top:g} m for these "
                "controllers and trajectories): wait for a better fix (sky view, SBAS, RTK) or use "
                "motion capture",
            )
        )
    why = []
    if acc.fused < lim.min_fused:
        why.append(f"{acc.fused}/{lim.min_fused} position samples fused")
    elif not acc.since_fix_s <= lim.max_since_fix_s:
        why.append(f"no position fused for {acc.since_fix_s:.1f} s")
    if not acc.pos_h_m <= lim.max_pos_h_m:
        why.append(f"position sigma {acc.pos_h_m:.2f} m > {lim.max_pos_h_m:g} m")
    if not acc.vel_m_s <= lim.max_vel_m_s:
        why.append(f"velocity sigma {acc.vel_m_s:.2f} m/s > {lim.max_vel_m_s:g} m/s")
    if not acc.tilt_deg <= lim.max_tilt_deg:
        why.append(f"tilt sigma {acc.tilt_deg:.1f} deg > {lim.max_tilt_deg:g} deg")
    if why:
        out.append(
            Refusal(
                "nav_converging",
                "the navigation filter has not converged (" + ", ".join(why) + "): keep it still and wait",
            )
        )
    return out
