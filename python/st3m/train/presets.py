"""Named PPO settings for ``st3m train --preset NAME`` (and timed by ``st3m bench train``).

A preset is a set of :class:`~st3m.train.run.TrainConfig` overrides; fields it does not name keep
TrainConfig's defaults, and options given on the command line win over it. The defaults stay the
shipped recipe's settings: a preset becomes the default only once a whole curriculum trained with it
scores no worse on the tuning set than the shipped recipe's seeds (docs/tuning/st3m_seeds.toml).

``fast``
    Half the epochs of the default (5, not 10) at twice the learning rate (1e-3 decaying to 1e-4), the
    same rollouts (128 vehicles x 64 steps) and minibatches (2048): PPO's update is most of an
    iteration's CPU time (``st3m bench train-profile``), so an iteration costs less, and hover takes
    more steps at the higher rate. Its measured trade is in ``docs/tuning/train_presets.toml``. It has
    not been trained through the whole curriculum and scored on the tuning set, so it is not the
    default.
"""

from __future__ import annotations

from types import MappingProxyType

from st3m.errors import St3mError

__all__ = ["PRESETS", "preset_overrides"]

PRESETS = MappingProxyType(
    {
        "fast": MappingProxyType(
            {
                "n_envs": 128,
                "n_steps": 64,
                "batch_size": 2048,
                "n_epochs": 5,
                "learning_rate": 1e-3,
                "learning_rate_final": 1e-4,
            }  # fmt: skip
        ),
    }
)


def preset_overrides(name: str) -> dict:
    """The TrainConfig overrides of preset ``name`` (a new dict); an unknown name is a St3mError."""
    try:
        return dict(PRESETS[name])
    except KeyError:
        names = ", ".join(sorted(PRESETS))
        raise St3mError(f"unknown training preset {name!r}; use one of {names}") from None
