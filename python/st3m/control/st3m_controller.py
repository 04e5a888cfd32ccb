"""The ST3M controller: the learned hover policy chasing BalancePath's targets (paper Alg. 2).

It implements :class:`st3m.control.interface.Controller`. It builds the
observation with :func:`st3m.envs.observation.build_observation` (the one
builder), keeps its own previous action ``S_prev`` via
:meth:`ActionMap.to_action`, and by default adds integral action on the target
(:mod:`st3m.control.target_integral`), damps it with the vehicle's velocity
error (:mod:`st3m.control.target_damping`) and shows the policy the world
turned to face the way the targets move (:mod:`st3m.control.heading`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from st3m.control.heading import DEFAULT_HEADING, HeadingFollow, HeadingReference, yaw_frame
from st3m.control.land import LAND_HEIGHT_M
from st3m.control.land import landed as land_detector
from st3m.control.onnx_policy import OnnxPolicy
from st3m.control.target_damping import DEFAULT_DAMPING, TargetDamping, damped_targets
from st3m.control.target_integral import DEFAULT_INTEGRAL, TargetIntegral, TargetIntegrator
from st3m.envs.observation import build_observation
from st3m.planning.balancepath import PlannerSettings
from st3m.sim.actions import ActionMap
from st3m.sim.frames import rotmat
from st3m.sim.params import VehicleParams
from st3m.sim.plant import FlightState
from st3m.sim.ptable import SimOptions
from st3m.sim.trim import hover_trim

__all__ = ["ST3MController"]


class ST3MController:
    """The learned hover policy chasing the targets (paper Alg. 2, lines 10-14).

    ``policy`` maps (N, 20) float32 observations to (N, 5) *commands* (like
    :class:`st3m.control.onnx_policy.OnnxPolicy.command`). Use
    :meth:`from_onnx` for an exported model and :meth:`from_sb3` for a
    stable-baselines3 model during training (its actions are mapped to
    commands by the vehicle's ActionMap).

    ``integral`` (default :class:`TargetIntegral`) shifts the target the
    policy sees until the vehicle sits on it, removing the steady offset a
    memoryless policy leaves under an unknown steady disturbance.
    ``damping`` (default :class:`TargetDamping`) shifts it against the
    vehicle's velocity error. ``heading`` (default :class:`HeadingFollow`)
    turns the frame the policy sees towards the targets' direction of motion
    (else it stays north, as in training). ``None`` turns any of the three
    off; all three off fly the bare policy. ``dt`` is the control period the
    controller is called at (s).
    """

    # BalancePath for the policy: K is the K the policy was trained with (the paper's 10 m); the lead
    # was chosen blind on the tuning trajectories by `st3m tune-planner` (record: docs/tuning/planner.toml).
    planner = PlannerSettings(K_m=10.0, lead_s=0.38)
    # the land detector (st3m.control.land), as the PID's. Landed, the target integrator's bias is
    # cleared: without it the 6 cm a resting vehicle sits above a ground-level target wound the bias
    # towards 3 m into the ground within a minute.
    land_height_m = LAND_HEIGHT_M

    name = "st3m"

    def __init__(
        self,
        vehicle: VehicleParams,
        policy: Callable[[np.ndarray], np.ndarray],
        options: SimOptions | None = None,
        *,
        integral: TargetIntegral | None = DEFAULT_INTEGRAL,
        heading: HeadingFollow | None = DEFAULT_HEADING,
        dt: float = 0.01,
        damping: TargetDamping | None = DEFAULT_DAMPING,
    ) -> None:
        self.amap = ActionMap.from_vehicle(vehicle)
        self.gear_height_m = vehicle.geometry.gear_height_m
        self.policy = policy
        self.trim_action = self.amap.to_action(hover_trim(vehicle, options).command)
        self.prev_action = np.zeros((0, 5))
        self.integral = integral
        self.integrator = TargetIntegrator(integral, dt) if integral is not None else None
        self.damping = damping
        self.heading = heading
        self.heading_ref = HeadingReference(heading, dt) if heading is not None else None
        self.dt = float(dt)
        self.prev_target: np.ndarray | None = None  # the targets' motion feeds both wrappers

    @classmethod
    def from_onnx(
        cls,
        vehicle: VehicleParams,
        path: str | Path,
        options: SimOptions | None = None,
        *,
        integral: TargetIntegral | None = DEFAULT_INTEGRAL,
        heading: HeadingFollow | None = DEFAULT_HEADING,
        damping: TargetDamping | None = DEFAULT_DAMPING,
    ) -> ST3MController:
        """The controller around an exported ONNX policy at ``path``."""
        pol = OnnxPolicy(path)
        return cls(vehicle, pol.command, options, integral=integral, heading=heading, damping=damping)

    @classmethod
    def from_sb3(
        cls,
        vehicle: VehicleParams,
        model,
        options: SimOptions | None = None,
        *,
        integral: TargetIntegral | None = DEFAULT_INTEGRAL,
        heading: HeadingFollow | None = DEFAULT_HEADING,
        damping: TargetDamping | None = DEFAULT_DAMPING,
    ) -> ST3MController:
        """The controller around a stable-baselines3 model (its actions mapped to commands)."""
        amap = ActionMap.from_vehicle(vehicle)

        def policy(obs: np.ndarray) -> np.ndarray:
            act, _ = model.predict(obs, deterministic=True)
            return amap.to_command(np.asarray(act, dtype=np.float64))

        return cls(vehicle, policy, options, integral=integral, heading=heading, damping=damping)

    def record(self) -> dict[str, dict[str, float] | None]:
        """What wraps the policy, for a flight's record: each wrapper's parameters, or None when off."""
        return {
            "target_integral": asdict(self.integral) if self.integral is not None else None,
            "heading_follow": asdict(self.heading) if self.heading is not None else None,
            "target_damping": asdict(self.damping) if self.damping is not None else None,
        }

    def landed(
        self, targets: np.ndarray, pos: np.ndarray, v_ned: np.ndarray, target_vel: np.ndarray
    ) -> np.ndarray:
        """(N,) True where the vehicle rests on the ground at a ground-level target (the land detector)."""
        return land_detector(targets, pos, v_ned, target_vel, self.gear_height_m, self.land_height_m)

    def reset(self, n: int) -> None:
        # the training episodes start with S_prev = the hover trim action
        self.prev_action = np.tile(self.trim_action, (n, 1))
        if self.integrator is not None:
            self.integrator.reset(n)
        if self.heading_ref is not None:
            self.heading_ref.reset(n)
        self.prev_target = None

    def command(self, state: FlightState, targets: np.ndarray) -> np.ndarray:
        n = state.pos.shape[0]
        if self.prev_action.shape[0] != n:
            self.reset(n)
        raw = targets
        if not (isinstance(raw, np.ndarray) and raw.dtype == np.float64 and raw.shape == (n, 3)):
            raw = np.broadcast_to(np.asarray(targets, dtype=np.float64), (n, 3))
        # the targets' velocity from the last tick (none known on the first)
        vel = np.zeros((n, 3)) if self.prev_target is None else (raw - self.prev_target) / self.dt
        self.prev_target = raw.copy()
        R = rotmat(state.quat)
        v_ned = np.einsum("nij,nj->ni", R, state.vel_body)
        tgt = raw
        if self.integrator is not None:
            tgt = self.integrator(raw, state.pos, vel)
            landed = self.landed(raw, state.pos, v_ned, vel)
            if landed.any():
                self.integrator.bias[landed] = 0.0
                tgt = np.where(landed[:, None], raw, tgt)
        if self.damping is not None:
            tgt = damped_targets(self.damping, tgt, v_ned, vel)
        dp = tgt - state.pos
        if self.heading_ref is not None:
            R, dp = yaw_frame(self.heading_ref(vel), R, dp)
        obs = build_observation(R, state.vel_body, state.omega, dp, self.prev_action)
        cmd = np.asarray(self.policy(obs), dtype=np.float64).reshape(n, 5)
        cmd = np.minimum(np.maximum(cmd, self.amap.command_low), self.amap.command_high)  # = np.clip, cheaper
        self.prev_action = self.amap.to_action(cmd)
        return cmd
