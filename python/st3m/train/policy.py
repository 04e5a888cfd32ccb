"""The policy network shape shared by training and export.

stable-baselines3 ``MlpPolicy`` with separate 64-64 tanh MLPs for actor and
critic, a state-independent Gaussian log-std, no output squashing and no
``VecNormalize`` (the observation is already scaled by
:func:`st3m.envs.observation.build_observation`). The deterministic action is
``action_net(policy_net(obs))``, clipped to [-1, 1] and mapped to actuator
commands by :class:`st3m.sim.actions.ActionMap`; the exporter bakes in both.
"""

from __future__ import annotations

__all__ = ["policy_kwargs", "HIDDEN"]

HIDDEN = (64, 64)


def policy_kwargs() -> dict:
    import torch

    return {
        "net_arch": {"pi": list(HIDDEN), "vf": list(HIDDEN)},
        "activation_fn": torch.nn.Tanh,
        "log_std_init": -2.0,
        "ortho_init": True,
    }
