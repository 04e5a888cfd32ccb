"""An asymmetric actor-critic for stable-baselines3 PPO: the critic sees more than the actor.

The observation the environment gives is ``[actor part (actor_dim), privileged part]``
(:mod:`st3m.envs.track_privileged`). :class:`AsymmetricActorCriticPolicy` runs

* the actor, ``policy_net`` (Linear/tanh) then ``action_net``, on ``obs[:, :actor_dim]`` only;
* the critic, ``value_net``, on the whole observation.

So the actor is exactly the network :mod:`st3m.export.weights` exports (its first layer takes
``actor_dim`` inputs, the observation layout is unchanged) and the privileged inputs shape only the
value function, which is thrown away after training. ``predict`` (evaluation, the export's parity
reference, :meth:`st3m.control.track.TrackController.from_sb3`) also accepts actor-only
observations of width ``actor_dim``: the privileged part is then zero-filled, which the actor never
reads.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

__all__ = ["AsymmetricActorCriticPolicy", "SplitMlpExtractor"]


def _mlp(n_in: int, hidden: list[int], act: type[torch.nn.Module]) -> tuple[torch.nn.Sequential, int]:
    layers: list[torch.nn.Module] = []
    for h in hidden:
        layers += [torch.nn.Linear(n_in, h), act()]
        n_in = h
    return torch.nn.Sequential(*layers), n_in


class SplitMlpExtractor(torch.nn.Module):
    """SB3's ``MlpExtractor`` interface with the actor reading only the first ``actor_dim`` features.

    ``net_arch``: ``{"pi": [...], "vf": [...]}`` hidden widths; ``feature_dim``: the whole
    observation's width."""

    def __init__(self, feature_dim: int, actor_dim: int, net_arch: dict[str, list[int]],
                 activation_fn: type[torch.nn.Module]) -> None:  # fmt: skip
        super().__init__()
        if not 0 < actor_dim <= feature_dim:
            raise ValueError(f"actor_dim {actor_dim} must be in 1 .. {feature_dim} (the observation width)")
        self.actor_dim = int(actor_dim)
        self.policy_net, self.latent_dim_pi = _mlp(actor_dim, list(net_arch["pi"]), activation_fn)
        self.value_net, self.latent_dim_vf = _mlp(feature_dim, list(net_arch["vf"]), activation_fn)

    def forward(self, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features[..., : self.actor_dim])

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)


class AsymmetricActorCriticPolicy(ActorCriticPolicy):
    """``MlpPolicy`` whose actor sees ``obs[:, :actor_dim]`` and whose critic sees all of ``obs``.

    ``net_arch`` must be a dict ``{"pi": [...], "vf": [...]}``; the features extractor is SB3's
    ``FlattenExtractor`` (the identity on a flat Box), shared, so the split is in the MLPs."""

    def __init__(self, *args: Any, actor_dim: int, **kwargs: Any) -> None:
        self.actor_obs_dim = int(actor_dim)
        kwargs["share_features_extractor"] = True
        super().__init__(*args, **kwargs)

    def _build_mlp_extractor(self) -> None:
        arch = self.net_arch
        if not isinstance(arch, dict):
            raise ValueError("AsymmetricActorCriticPolicy needs net_arch={'pi': [...], 'vf': [...]}")
        self.mlp_extractor = SplitMlpExtractor(
            self.features_dim, self.actor_obs_dim, arch, self.activation_fn
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data["actor_dim"] = self.actor_obs_dim
        data.pop("share_features_extractor", None)
        return data

    def obs_to_tensor(self, observation: Any) -> tuple[Any, bool]:
        """As SB3's, and an actor-only observation (last axis ``actor_dim``) is zero-padded to the
        whole width (the actor never reads the padding; only values would be wrong)."""
        full = int(self.observation_space.shape[0])
        if (
            isinstance(observation, np.ndarray)
            and observation.shape[-1:] == (self.actor_obs_dim,)
            and (full != self.actor_obs_dim)
        ):
            pad = np.zeros((*observation.shape[:-1], full - self.actor_obs_dim), dtype=observation.dtype)
            observation = np.concatenate([observation, pad], axis=-1)
        return super().obs_to_tensor(observation)
