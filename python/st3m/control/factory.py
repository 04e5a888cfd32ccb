"""One factory from a controller's name to a controller: ``make_controller("pid" | "st3m", ...)``.

The evaluation, the ground station, the demo, the sim-device's benchmarks
and the tuners all build their controllers here, so ``--controller st3m``
means the same wrapped policy everywhere.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from st3m.control.heading import DEFAULT_HEADING, HeadingFollow
from st3m.control.interface import Controller
from st3m.control.latency import latency_from_run_config, latency_from_toml
from st3m.control.onnx_policy import OnnxPolicy
from st3m.control.pid import DEFAULT_GAINS_FILE, DualLoopPID, load_gains
from st3m.control.st3m_controller import ST3MController
from st3m.control.target_damping import DEFAULT_DAMPING, TargetDamping
from st3m.control.target_integral import DEFAULT_INTEGRAL, TargetIntegral
from st3m.control.track import TrackController
from st3m.errors import St3mError, St3mWarning
from st3m.paths import SHIPPED_POLICY, SHIPPED_TRACK_POLICY
from st3m.sim.params import VehicleParams

__all__ = ["make_controller", "DEFAULT_POLICY", "DEFAULT_TRACK_POLICY", "CONTROLLER_NAMES"]

DEFAULT_POLICY = SHIPPED_POLICY  # package data: the installed policy, wherever st3m is run from
DEFAULT_TRACK_POLICY = SHIPPED_TRACK_POLICY  # package data: the tracking policy (observation v2)
CONTROLLER_NAMES = ("st3m", "pid", "track")


def make_controller(
    name: str,
    vehicle: VehicleParams,
    *,
    policy: str | Path | None = None,
    gains: str | Path | None = None,
    integral: TargetIntegral | None = DEFAULT_INTEGRAL,
    heading: HeadingFollow | None = DEFAULT_HEADING,
    damping: TargetDamping | None = DEFAULT_DAMPING,
) -> Controller:
    """The controller called ``name``.

    Args:
        name: ``"pid"``, ``"st3m"`` or ``"track"``.
        vehicle: the airframe it flies.
        policy: ST3M and track: the ONNX policy file (default :data:`DEFAULT_POLICY`, for track
            :data:`DEFAULT_TRACK_POLICY`).
        gains: PID only: the gains file (default: the committed ``control/pid_gains.toml``).
        integral: ST3M only: the target integrator (None: off).
        heading: ST3M only: the heading follow (None: off).
        damping: ST3M only: the velocity damping on the target (None: off).
    """
    if name == "pid":
        g, _ = load_gains(gains)
        pid = DualLoopPID(vehicle, g)
        pid.latency = latency_from_toml(gains if gains is not None else DEFAULT_GAINS_FILE)
        return pid
    if name == "st3m":
        p = Path(policy) if policy is not None else DEFAULT_POLICY
        if not p.is_file():
            raise St3mError(
                f"no ST3M policy at {p}: train one (`st3m train`) and export it (`st3m export`), "
                "pass --policy FILE, or evaluate the baseline alone with --controller pid"
            )
        why = OnnxPolicy(p).vehicle_mismatch(vehicle)  # warn, not refuse: a tweaked file may be meant
        if why:
            warnings.warn(why, St3mWarning, stacklevel=2)
        ctrl = ST3MController.from_onnx(vehicle, p, integral=integral, heading=heading, damping=damping)
        ctrl.latency = latency_from_run_config(p)
        return ctrl
    if name == "track":
        p = Path(policy) if policy is not None else DEFAULT_TRACK_POLICY
        if not p.is_file():
            raise St3mError(
                f"no track policy at {p}: train one (`st3m train --task track`) and export it "
                "(`st3m export --onnx --model RUN`), or pass --policy FILE"
            )
        why = OnnxPolicy(p, expected_layout=None).vehicle_mismatch(vehicle)
        if why:
            warnings.warn(why, St3mWarning, stacklevel=2)
        track = TrackController.from_onnx(vehicle, p)
        track.latency = latency_from_run_config(p)
        return track
    raise St3mError(f"unknown controller {name!r}; use st3m, pid, track or both")
