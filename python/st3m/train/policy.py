"""The policy network shape shared by training and export (imports torch).

stable-baselines3 ``MlpPolicy`` with separate 64-64 tanh MLPs for actor and
critic, a state-independent Gaussian log-std, no output squashing and no
``VecNormalize`` (the observation is already scaled by
:func:`st3m.envs.observation.build_observation`). The deterministic action is
``action_net(policy_net(obs))``, clipped to [-1, 1] and mapped to actuator
commands by :class:`st3m.sim.actions.ActionMap`; the exporter bakes in both.

The hidden activation is tanh. By default (``tanh_kernel="sigmoid"``) it is
evaluated as ``2 sigmoid(2x) - 1`` (:class:`SigmoidTanh`, the same function
within 2e-7 in float32), because this torch build's CPU ``tanh`` kernel
costs about three times its ``sigmoid`` and the activations were a quarter
of PPO's update time (``st3m bench train`` prints the steps per second).
``tanh_kernel="torch"`` uses ``torch.nn.Tanh``: training follows a
different floating-point path, so a run is reproduced only with the kernel
it was trained with (the shipped run used "torch"). ``SigmoidTanh``
subclasses ``torch.nn.Tanh``, so the exporter, which writes a plain Tanh,
treats both alike.
"""

from __future__ import annotations

import torch

__all__ = ["policy_kwargs", "HIDDEN", "SigmoidTanh", "TANH_KERNELS"]

HIDDEN = (64, 64)


class _SigmoidTanhFn(torch.autograd.Function):
    @staticmethod
    def forward(ctx, x):
        y = torch.sigmoid(2.0 * x).mul_(2.0).sub_(1.0)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx, grad):
        (y,) = ctx.saved_tensors
        return grad * (1.0 - y * y)  # d tanh / dx = 1 - tanh^2


class SigmoidTanh(torch.nn.Tanh):
    """``torch.nn.Tanh`` evaluated as ``2 sigmoid(2x) - 1`` (see the module docstring)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _SigmoidTanhFn.apply(x)


TANH_KERNELS = ("sigmoid", "torch")


def policy_kwargs(tanh_kernel: str = "sigmoid") -> dict:
    if tanh_kernel not in TANH_KERNELS:
        from st3m.errors import St3mError

        raise St3mError(f"unknown tanh kernel {tanh_kernel!r}; use one of {', '.join(TANH_KERNELS)}")
    return {
        "net_arch": {"pi": list(HIDDEN), "vf": list(HIDDEN)},
        "activation_fn": SigmoidTanh if tanh_kernel == "sigmoid" else torch.nn.Tanh,
        "log_std_init": -2.0,
        "ortho_init": True,
    }
