"""The track controller (``--controller track``): the learned tracking policy, nothing around it.

It implements :class:`st3m.control.interface.Controller`. Each tick it gives the observation
builder's memory (:class:`st3m.envs.observation.TrackMemory`: reference velocity and acceleration
from the reference positions, heading, bounded error integral) the new target, builds observation
v2 (:func:`st3m.envs.observation.build_observation_track`) and runs the exported policy: the
exported ONNX plus the builder is the whole controller, exactly what was trained (no target
integrator, damping or heading follow outside it). BalancePath puts its targets on the reference
(lead 0, as for the PID): the policy knows where the reference goes, so it needs no lead.

The one rule outside the network is the land detector both other controllers use
(:mod:`st3m.control.land`): resting at a ground target, the motors idle and the integral clears.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from st3m.control.land import LAND_HEIGHT_M
from st3m.control.land import landed as land_detector
from st3m.control.onnx_policy import OnnxPolicy
from st3m.envs.observation import OBS2_LAYOUT, TrackMemory, build_observation_track, track_update
from st3m.planning.balancepath import PlannerSettings
from st3m.sim.actions import ActionMap
from st3m.sim.frames import rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import hover_trim

__all__ = ["TrackController"]


class TrackController:
    """The tracking policy flying BalancePath's targets (lead 0).

    ``policy`` maps (N, 32) float32 observations v2 to (N, 5) commands (like
    :meth:`st3m.control.onnx_policy.OnnxPolicy.command`); :meth:`from_onnx` loads an exported model,
    :meth:`from_sb3` wraps a stable-baselines3 model. ``dt``: the control period, s.
    """

    planner = PlannerSettings(lead_s=0.0)
    land_height_m = LAND_HEIGHT_M
    name = "track"

    def __init__(self, vehicle: VehicleParams, policy: Callable[[np.ndarray], np.ndarray],
                 options: SimOptions | None = None, *, dt: float = 0.01) -> None:  # fmt: skip
        self.amap = ActionMap.from_vehicle(vehicle)
        self.gear_height_m = vehicle.geometry.gear_height_m
        self.policy = policy
        self.trim = hover_trim(vehicle, options)
        self.trim_action = self.amap.to_action(self.trim.command)
        self.dt = float(dt)
        self.mem = TrackMemory(0)
        self.prev_action = np.zeros((0, 5))
        self.started = False

    @classmethod
    def from_onnx(cls, vehicle: VehicleParams, path: str | Path, options: SimOptions | None = None,
                  threads: int = 1) -> TrackController:  # fmt: skip
        """The controller around an exported track policy (refuses one of another layout)."""
        pol = OnnxPolicy(path, expected_layout=OBS2_LAYOUT, threads=threads)
        return cls(vehicle, pol.command, options)

    @classmethod
    def from_sb3(cls, vehicle: VehicleParams, model, options: SimOptions | None = None) -> TrackController:
        """The controller around a stable-baselines3 model (its actions mapped to commands)."""
        amap = ActionMap.from_vehicle(vehicle)

        def policy(obs: np.ndarray) -> np.ndarray:
            act, _ = model.predict(obs, deterministic=True)
            return amap.to_command(np.asarray(act, dtype=np.float64))

        return cls(vehicle, policy, options)

    def reset(self, n: int) -> None:
        self.mem = TrackMemory(n)
        self.prev_action = np.tile(self.trim_action, (n, 1))
        self.started = False

    def command(self, state: FlightState, targets: np.ndarray) -> np.ndarray:
        n = state.pos.shape[0]
        if self.prev_action.shape[0] != n:
            self.reset(n)
        tgt = targets
        if not (isinstance(tgt, np.ndarray) and tgt.dtype == np.float64 and tgt.shape == (n, 3)):
            tgt = np.broadcast_to(np.asarray(targets, dtype=np.float64), (n, 3))
        R = rotmat(state.quat)
        if not self.started:  # the first target: at rest, heading the vehicle's own
            self.mem.reset(slice(None), tgt, np.arctan2(R[:, 1, 0], R[:, 0, 0]))
            self.started = True
        track_update(self.mem, tgt, state.pos, self.dt)
        obs = build_observation_track(R, state.vel_body, state.omega, state.pos, self.mem, self.prev_action)
        cmd = np.asarray(self.policy(obs), dtype=np.float64).reshape(n, 5)
        cmd = np.minimum(np.maximum(cmd, self.amap.command_low), self.amap.command_high)  # = np.clip, cheaper
        self.prev_action = self.amap.to_action(cmd)
        v_ned = np.einsum("nij,nj->ni", R, state.vel_body)
        landed = land_detector(tgt, state.pos, v_ned, self.mem.v, self.gear_height_m, self.land_height_m)
        if landed.any():
            cmd[landed, 0:3] = 0.0
            cmd[landed, 3:5] = self.trim.command[3:5]
            self.mem.integral[landed] = 0.0
        return cmd
