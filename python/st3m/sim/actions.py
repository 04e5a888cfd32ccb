"""The action mapping: policy actions in [-1, 1] <-> actuator commands.

This is the one place the mapping lives (see ARCHITECTURE.md). The env, the
PID baseline, the ONNX/C exporter (which bakes it into the graph) and the
firmware's range checks all read it from here, so they agree.

Action ``a`` (5,): ``[Omega_1, Omega_2, Omega_3, mu_1, mu_2]`` as in the paper,
each in [-1, 1]. Command ``c`` (5,): ``throttle_1..3`` as fractions of
``omega_max`` in [0, 1] and ``tilt_1..2`` in rad within the servo travel - the
units of the protocol's COMMAND message::

    throttle_i = (a_i + 1) / 2
    tilt_j     = mu_min + (a_j + 1) / 2 * (mu_max - mu_min)

With the default vehicle (thrust/weight 4, rotors equally loaded) the hover
throttle is 0.5 and the hover tilt 0 deg, so a = 0 is close to hover.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from st3m.sim.params import VehicleParams

__all__ = ["ActionMap", "ACTION_NAMES", "COMMAND_NAMES", "COMMAND_UNITS"]

ACTION_NAMES = ("omega_1", "omega_2", "omega_3", "mu_1", "mu_2")
COMMAND_NAMES = ("throttle_1", "throttle_2", "throttle_3", "tilt_1", "tilt_2")
COMMAND_UNITS = ("fraction", "fraction", "fraction", "rad", "rad")


@dataclass(frozen=True)
class ActionMap:
    """Affine map ``command = offset + scale * clip(action, -1, 1)``."""

    mu_min: float  # rad
    mu_max: float  # rad

    @classmethod
    def from_vehicle(cls, vehicle: VehicleParams) -> ActionMap:
        return cls(mu_min=vehicle.servo.mu_min, mu_max=vehicle.servo.mu_max)

    @cached_property  # (computed once: the env maps an action each step)
    def scale(self) -> np.ndarray:
        half = 0.5 * (self.mu_max - self.mu_min)
        return _frozen([0.5, 0.5, 0.5, half, half])

    @cached_property
    def offset(self) -> np.ndarray:
        mid = 0.5 * (self.mu_max + self.mu_min)
        return _frozen([0.5, 0.5, 0.5, mid, mid])

    @cached_property  # read-only, shared (the ground station clips a command with them each tick)
    def command_low(self) -> np.ndarray:
        return _frozen([0.0, 0.0, 0.0, self.mu_min, self.mu_min])

    @cached_property
    def command_high(self) -> np.ndarray:
        return _frozen([1.0, 1.0, 1.0, self.mu_max, self.mu_max])

    def to_command(self, action: np.ndarray) -> np.ndarray:
        """(…, 5) actions -> (…, 5) commands; actions are clipped to [-1, 1] first."""
        # minimum/maximum: np.clip's dispatch costs more than the arithmetic on a (1, 5) action
        return self.offset + self.scale * np.minimum(np.maximum(action, -1.0), 1.0)

    def to_action(self, command: np.ndarray) -> np.ndarray:
        """Inverse map (…, 5) commands -> actions (clipped to [-1, 1])."""
        return np.minimum(np.maximum((np.asarray(command) - self.offset) / self.scale, -1.0), 1.0)


def _frozen(values: list[float]) -> np.ndarray:
    """A read-only float64 array (the cached scale and offset are shared by every caller)."""
    a = np.array(values, dtype=np.float64)
    a.setflags(write=False)
    return a
