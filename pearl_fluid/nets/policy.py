"""Tanh-Gaussian policy: a Gaussian over pre-squash actions, squashed into [-1, 1] by tanh.

With ``u ~ N(mu(s), sigma(s)^2)`` and ``a = tanh(u)``, the change of variables gives

    log pi(a | s) = sum_i [ log N(u_i; mu_i, sigma_i) - log(1 - tanh(u_i)^2) ],

and ``log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u))`` is used because it stays finite for
large ``|u|`` where ``1 - tanh(u)^2`` underflows to zero (the formula of SAC's appendix C,
written as in softlearning / CleanRL). The log standard deviation is clamped to
``[LOG_STD_MIN, LOG_STD_MAX] = [-20, 2]`` as in rlkit / oyster.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from pearl_fluid.nets.mlp import MLP, check_dim

LOG_STD_MIN = -20.0
LOG_STD_MAX = 2.0
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
_LOG2 = math.log(2.0)


class PolicyOutput(NamedTuple):
    """One evaluation of the policy on a batch of N inputs.

    Attributes:
        action: squashed action ``tanh(u)`` in [-1, 1], shape (N, A) (the mean action
            ``tanh(mu)`` when deterministic).
        mean: Gaussian mean ``mu`` before squashing, shape (N, A).
        log_std: clamped log standard deviation, shape (N, A).
        log_prob: ``log pi(action | s)`` with the tanh correction, shape (N, 1).
        pre_tanh: the pre-squash sample ``u``, shape (N, A).
    """

    action: torch.Tensor
    mean: torch.Tensor
    log_std: torch.Tensor
    log_prob: torch.Tensor
    pre_tanh: torch.Tensor


def tanh_log_det_jacobian(pre_tanh: torch.Tensor) -> torch.Tensor:
    """``log(1 - tanh(u)^2)`` elementwise, in a form that is finite for any finite ``u``.

    Args:
        pre_tanh: ``u``, any shape.

    Returns:
        Same shape as ``pre_tanh``.
    """
    return 2.0 * (_LOG2 - pre_tanh - F.softplus(-2.0 * pre_tanh))


def tanh_gaussian_log_prob(
    pre_tanh: torch.Tensor, mean: torch.Tensor, log_std: torch.Tensor
) -> torch.Tensor:
    """Log density of ``a = tanh(u)`` for ``u ~ N(mean, exp(log_std)^2)``, summed over actions.

    Args:
        pre_tanh: ``u``, shape (N, A).
        mean: shape (N, A).
        log_std: shape (N, A).

    Returns:
        ``log pi(tanh(u))``, shape (N, 1).
    """
    z = (pre_tanh - mean) * torch.exp(-log_std)
    gauss = -0.5 * z.pow(2) - log_std - _HALF_LOG_2PI
    return (gauss - tanh_log_det_jacobian(pre_tanh)).sum(dim=-1, keepdim=True)


class TanhGaussianPolicy(nn.Module):
    """An MLP trunk with a mean head and a log-std head, sampling squashed Gaussian actions.

    Args:
        in_dim: input width (observation, or observation concatenated with the latent z).
        action_dim: ``A``.
        hidden_sizes: trunk widths (PEARL: 300, 300, 300).
    """

    def __init__(self, in_dim: int, action_dim: int, hidden_sizes: Sequence[int]) -> None:
        super().__init__()
        self.in_dim = check_dim(in_dim, "in_dim")
        self.action_dim = check_dim(action_dim, "action_dim")
        # One output layer of width 2A holds both heads: mean = first A, log-std = last A.
        self.net = MLP(self.in_dim, 2 * self.action_dim, hidden_sizes)

    def forward(
        self,
        x: torch.Tensor,
        deterministic: bool = False,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> PolicyOutput:
        """Sample (reparameterized) or take the mean action.

        Args:
            x: inputs, shape (N, in_dim).
            deterministic: return ``tanh(mean)`` (evaluation) instead of a sample.
            generator: torch generator for the Gaussian noise (``None``: the global one).
            noise: standard normal noise drawn by the caller, shape (N, A); ``None`` draws it
                from ``generator`` (a compiled update passes it, as a graph takes no generator).

        Returns:
            A :class:`PolicyOutput`; ``log_prob`` is that of the returned action.
        """
        if x.dim() != 2 or x.shape[-1] != self.in_dim:
            raise ValueError(
                f"TanhGaussianPolicy expects input (N, {self.in_dim}), got {tuple(x.shape)}"
            )
        out = self.net(x)
        mean, log_std = out.split(self.action_dim, dim=-1)
        log_std = log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)
        if deterministic:
            pre_tanh = mean
            gauss = -log_std - _HALF_LOG_2PI
        else:
            if noise is None:
                noise = torch.randn(
                    mean.shape, generator=generator, device=mean.device, dtype=mean.dtype
                )
            pre_tanh = mean + torch.exp(log_std) * noise
            # (u - mu) / sigma is the noise itself: same value and same gradients as
            # tanh_gaussian_log_prob, with fewer operations in the update's inner loop.
            gauss = -0.5 * noise.pow(2) - log_std - _HALF_LOG_2PI
        log_prob = (gauss - tanh_log_det_jacobian(pre_tanh)).sum(dim=-1, keepdim=True)
        return PolicyOutput(torch.tanh(pre_tanh), mean, log_std, log_prob, pre_tanh)
