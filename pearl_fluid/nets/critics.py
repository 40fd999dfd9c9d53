"""Critics: twin Q networks ``Q_k(s, a, z)`` with stacked weights, and a V network ``V(s, z)``.

The latent task variable ``z`` (PEARL) is simply concatenated to the input; with
``latent_dim = 0`` the critics are those of plain SAC. ``layer_norm=True`` puts a LayerNorm
after each hidden linear layer, before the ReLU (``algo.critic_layer_norm``);
``batch_renorm=True`` batch-renormalises the twin Q networks' input and hidden layers instead
(CrossQ, ``algo.sac_variant=crossq``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

from pearl_fluid.nets.mlp import MLP, EnsembleMLP, check_dim


def _cat_inputs(parts: Sequence[torch.Tensor | None], name: str) -> torch.Tensor:
    """Concatenate the non-empty parts along the last axis, checking they share the batch."""
    tensors = [p for p in parts if p is not None and p.shape[-1] > 0]
    n = tensors[0].shape[0]
    for t in tensors:
        if t.dim() != 2 or t.shape[0] != n:
            shapes = [tuple(p.shape) for p in parts if p is not None]
            raise ValueError(f"{name}: inputs must be (N, .) with one N, got shapes {shapes}")
    return tensors[0] if len(tensors) == 1 else torch.cat(tensors, dim=-1)


class TwinQNetwork(nn.Module):
    """``K`` (default 2) Q networks ``Q_k(s, a, z)`` evaluated in one batched pass.

    Args:
        obs_dim: ``D``.
        action_dim: ``A``.
        latent_dim: ``L`` (0 for no latent input).
        hidden_sizes: widths of each member's hidden layers.
        num_members: number of Q networks (2 = clipped double Q).
        layer_norm: LayerNorm after each hidden linear layer of every member.
        batch_renorm: batch renormalisation of the input and each hidden layer (CrossQ;
            :class:`EnsembleMLP`); excludes ``layer_norm``.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        latent_dim: int,
        hidden_sizes: Sequence[int],
        num_members: int = 2,
        layer_norm: bool = False,
        batch_renorm: bool = False,
    ) -> None:
        super().__init__()
        self.obs_dim = check_dim(obs_dim, "obs_dim")
        self.action_dim = check_dim(action_dim, "action_dim")
        self.latent_dim = check_dim(latent_dim, "latent_dim", minimum=0)
        self.net = EnsembleMLP(
            num_members,
            self.obs_dim + self.action_dim + self.latent_dim,
            1,
            hidden_sizes,
            layer_norm=layer_norm,
            batch_renorm=batch_renorm,
        )

    @property
    def num_members(self) -> int:
        """Number of Q networks."""
        return self.net.num_members

    def forward(
        self,
        obs: torch.Tensor,
        action: torch.Tensor,
        z: torch.Tensor | None = None,
        detach_params: bool = False,
    ) -> torch.Tensor:
        """All members' Q values.

        Args:
            obs: shape (N, D).
            action: shape (N, A).
            z: latent, shape (N, L), or ``None`` when ``L == 0``.
            detach_params: differentiate to the inputs only (see :class:`EnsembleMLP`).

        Returns:
            Q values, shape (K, N, 1).
        """
        if z is not None and z.requires_grad and not (obs.requires_grad or action.requires_grad):
            # The critic loss: only z (the encoder) needs an input gradient; as its own column
            # block its backward is a (N, L) product instead of one over all D + A + L inputs.
            x = (_cat_inputs((obs, action), "TwinQNetwork"), _cat_inputs((z,), "TwinQNetwork"))
            if x[0].shape[0] != x[1].shape[0]:
                raise ValueError(
                    f"TwinQNetwork: inputs must be (N, .) with one N, got shapes "
                    f"{[tuple(obs.shape), tuple(action.shape), tuple(z.shape)]}"
                )
        else:
            x = _cat_inputs((obs, action, z), "TwinQNetwork")
        return self.net(x, detach_params=detach_params)

    def min_q(
        self, obs: torch.Tensor, action: torch.Tensor, z: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``min_k Q_k(s, a, z)`` with the critic weights as constants (SAC's policy loss).

        That is ``self(obs, action, z, detach_params=True).amin(0)``
        (:meth:`EnsembleMLP.min_detached`).

        Args:
            obs: shape (N, D).
            action: shape (N, A).
            z: latent, shape (N, L), or ``None`` when ``L == 0``.

        Returns:
            Shape (N, 1).
        """
        return self.net.min_detached(_cat_inputs((obs, action, z), "TwinQNetwork"))


class VNetwork(nn.Module):
    """State-value network ``V(s, z)``.

    Args:
        obs_dim: ``D``.
        latent_dim: ``L`` (0 for no latent input).
        hidden_sizes: hidden layer widths.
        layer_norm: LayerNorm after each hidden linear layer.
    """

    def __init__(
        self,
        obs_dim: int,
        latent_dim: int,
        hidden_sizes: Sequence[int],
        layer_norm: bool = False,
    ) -> None:
        super().__init__()
        self.obs_dim = check_dim(obs_dim, "obs_dim")
        self.latent_dim = check_dim(latent_dim, "latent_dim", minimum=0)
        self.net = MLP(self.obs_dim + self.latent_dim, 1, hidden_sizes, layer_norm=layer_norm)

    def forward(self, obs: torch.Tensor, z: torch.Tensor | None = None) -> torch.Tensor:
        """Values.

        Args:
            obs: shape (N, D).
            z: latent, shape (N, L), or ``None`` when ``L == 0``.

        Returns:
            V values, shape (N, 1).
        """
        return self.net(_cat_inputs((obs, z), "VNetwork"))
