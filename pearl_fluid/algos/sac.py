"""Soft actor-critic on latent-conditioned networks, in two variants behind one switch.

- ``"v_target"`` (PEARL / the seed, oyster's ``_take_step``): twin Q regressed on
  ``s_r r + gamma (1 - d) V_bar(s', z)``; V regressed on ``min Q - log pi``; the policy
  minimises ``log pi - min Q`` plus mean / log-std regularizers. The temperature is fixed to
  one: the reward scale ``s_r`` sets the balance between reward and entropy. Only V has a
  Polyak-averaged target.
- ``"twin_target_auto_alpha"`` (SAC v2, Haarnoja et al. 2018b): twin Polyak-averaged target Q,
  ``y = s_r r + gamma (1 - d) (min Q_bar(s', a') - alpha log pi(a' | s'))``, no V network, and
  ``alpha`` tuned so the policy entropy tracks ``H_target = -A``.
- ``"crossq"`` (CrossQ, Bhatt et al. ICLR 2024): SAC v2 without target networks. The twin Q
  networks batch-renormalise their input and hidden layers, and ``Q(s, a)`` and ``Q(s', a')``
  are one forward pass over the joined batch, so both are normalised with the same
  statistics; the target is the (detached) second half, ``y = s_r r + gamma (1 - d)
  (min Q(s', a') - alpha log pi(a' | s'))``. The policy loss reads the critics with their
  running statistics. Kept from SAC v2 here: one policy step per critic step and the
  optimizer's defaults (CrossQ delays the policy by 3 and uses Adam's beta_1 = 0.5).

:func:`sac_losses` evaluates every loss of one step at the same parameters, with gradient
isolation built in (each loss reaches only its own network): the caller sums them and takes
ONE backward pass and one optimizer step. This is what makes the update cheap; it differs from
oyster/SB3 only in that the policy and V losses see the critics *before* this step's critic
update rather than after it (as in the original softlearning SAC, which evaluates all losses
in one graph).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import torch
from torch import nn

from pearl_fluid.algos import losses
from pearl_fluid.algos.settings import SAC_VARIANTS
from pearl_fluid.nets.batch_renorm import D_MAX, R_MAX
from pearl_fluid.nets.critics import TwinQNetwork, VNetwork
from pearl_fluid.nets.policy import TanhGaussianPolicy


def polyak_update(
    target: Iterable[torch.Tensor], online: Iterable[torch.Tensor], tau: float
) -> None:
    """In place ``target <- (1 - tau) target + tau online`` for every pair of tensors.

    Args:
        target: target-network tensors (parameters), modified in place.
        online: online-network tensors, same shapes, in the same order.
        tau: averaging rate in (0, 1].

    Raises:
        ValueError: ``tau`` outside (0, 1], or the two lists differ in length.
    """
    if not 0.0 < tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {tau}")
    target = list(target)
    online = list(online)
    if len(target) != len(online):
        raise ValueError(f"polyak_update: {len(target)} target vs {len(online)} online tensors")
    lerp_targets(target, online, tau)


def lerp_targets(
    target: Sequence[torch.Tensor], online: Sequence[torch.Tensor], tau: float
) -> None:
    """:func:`polyak_update` without its checks, for a caller that validated ``tau`` and paired
    the tensors once (the agent's update, every gradient step).

    A loop of ``Tensor.lerp_`` (a fused multi-tensor ``torch._foreach_lerp_`` saves about
    7 us per update for the V target network, well under 1 %: not worth a private API).
    """
    with torch.no_grad():
        for t, o in zip(target, online):
            t.lerp_(o, tau)


#: CrossQ: updates with the batch-renormalisation clips closed (r_max = 1, d_max = 0, i.e.
#: batch norm) while the running statistics settle; at momentum 0.01 they follow the data
#: within a few hundred updates, so 5000 leaves them settled before the clips open.
RENORM_WARMUP_UPDATES = 5000


def renorm_limits(num_updates: int) -> tuple[float, float]:
    """(r_max, d_max) of CrossQ's critics after ``num_updates`` updates: batch norm during
    the warm-up, then Ioffe's and CrossQ's limits (3, 5)."""
    return (1.0, 0.0) if num_updates < RENORM_WARMUP_UPDATES else (R_MAX, D_MAX)


class SACNetworks(nn.Module):
    """The networks of one SAC learner (latent-conditioned when ``latent_dim > 0``).

    Attributes:
        policy: :class:`TanhGaussianPolicy` on ``[s, z]``.
        qf: :class:`TwinQNetwork` ``Q_{1,2}(s, a, z)``.
        qf_target: Polyak copy of ``qf`` (``"twin_target_auto_alpha"`` only, else ``None``;
            ``"crossq"`` has no target network).
        vf: :class:`VNetwork` ``V(s, z)`` (``"v_target"`` only, else ``None``).
        vf_target: Polyak copy of ``vf`` (``"v_target"`` only, else ``None``).
        log_alpha: learnable log temperature (``"twin_target_auto_alpha"`` and ``"crossq"``,
            else ``None``).

    Args:
        obs_dim: ``D``.
        action_dim: ``A``.
        latent_dim: ``L`` (0 = plain SAC).
        hidden_sizes: hidden widths of policy, Q and V networks.
        variant: one of :data:`SAC_VARIANTS`.
        init_alpha: initial temperature of the auto-tuned variant.
        critic_layer_norm: LayerNorm after each hidden linear layer of the Q and V networks
            (and their targets); the policy has none. Not with ``"crossq"``, whose critics
            are batch-renormalised.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        latent_dim: int,
        hidden_sizes: Sequence[int],
        variant: str = "v_target",
        init_alpha: float = 1.0,
        critic_layer_norm: bool = False,
    ) -> None:
        super().__init__()
        if variant not in SAC_VARIANTS:
            raise ValueError(f"sac_variant must be one of {SAC_VARIANTS}, got {variant!r}")
        if not init_alpha > 0:
            raise ValueError(f"init_alpha must be > 0, got {init_alpha}")
        if variant == "crossq" and critic_layer_norm:
            raise ValueError("critic_layer_norm does not apply to crossq (batch-renormalised)")
        self.variant = variant
        self.policy = TanhGaussianPolicy(obs_dim + latent_dim, action_dim, hidden_sizes)
        ln = bool(critic_layer_norm)
        self.qf = TwinQNetwork(
            obs_dim,
            action_dim,
            latent_dim,
            hidden_sizes,
            layer_norm=ln,
            batch_renorm=variant == "crossq",
        )
        self.qf_target: TwinQNetwork | None = None
        self.vf: VNetwork | None = None
        self.vf_target: VNetwork | None = None
        self.log_alpha: nn.Parameter | None = None
        if variant == "v_target":
            self.vf = VNetwork(obs_dim, latent_dim, hidden_sizes, layer_norm=ln)
            self.vf_target = VNetwork(obs_dim, latent_dim, hidden_sizes, layer_norm=ln)
            self.vf_target.load_state_dict(self.vf.state_dict())
            self.vf_target.requires_grad_(False)
        elif variant == "crossq":
            self.log_alpha = nn.Parameter(torch.tensor(float(init_alpha)).log())
        else:
            self.qf_target = TwinQNetwork(
                obs_dim, action_dim, latent_dim, hidden_sizes, layer_norm=ln
            )
            self.qf_target.load_state_dict(self.qf.state_dict())
            self.qf_target.requires_grad_(False)
            self.log_alpha = nn.Parameter(torch.tensor(float(init_alpha)).log())

    def target_pairs(self) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
        """(target parameters, online parameters) for :func:`polyak_update`."""
        if self.variant == "v_target":
            return list(self.vf_target.parameters()), list(self.vf.parameters())
        if self.variant == "crossq":
            return [], []
        return list(self.qf_target.parameters()), list(self.qf.parameters())


def _cat(x: torch.Tensor, z: torch.Tensor | None) -> torch.Tensor:
    return x if z is None else torch.cat((x, z), dim=-1)


def sac_losses(
    nets: SACNetworks,
    obs: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    next_obs: torch.Tensor,
    terminals: torch.Tensor,
    z: torch.Tensor | None,
    discount: float,
    reward_scale: float,
    target_entropy: float,
    policy_mean_reg: float = 0.0,
    policy_std_reg: float = 0.0,
    policy_pre_activation_reg: float = 0.0,
    generator: torch.Generator | None = None,
    pi_noise: torch.Tensor | None = None,
    next_pi_noise: torch.Tensor | None = None,
    discounts: torch.Tensor | None = None,
) -> tuple[dict[str, torch.Tensor], losses.Metrics]:
    """All SAC losses of one step, each reaching only its own network.

    Gradient routing: the critic loss reaches ``qf`` and, through ``z``, the context encoder;
    the policy loss reaches only ``policy`` (the critics are evaluated with detached weights
    and the policy sees a detached ``z``); the value loss only ``vf``; the temperature loss
    only ``log_alpha``. Targets are computed without gradient.

    Args:
        nets: the learner's networks.
        obs: shape (N, D).
        actions: shape (N, A).
        rewards: shape (N, 1) (unscaled).
        next_obs: shape (N, D).
        terminals: shape (N, 1).
        z: latent per transition with its graph to the encoder, shape (N, L), or ``None``.
        discount: ``gamma``.
        reward_scale: ``s_r``.
        target_entropy: ``H_target`` (auto-alpha variant).
        policy_mean_reg: weight of ``mean(mu^2)``.
        policy_std_reg: weight of ``mean(log sigma^2)``.
        policy_pre_activation_reg: weight of ``mean(sum u^2)``.
        generator: torch generator for the policy's noise (drawn for the next action first).
        pi_noise: the policy sample's standard normal noise, shape (N, A); ``None`` draws it
            from ``generator``.
        next_pi_noise: the same for the next action (auto-alpha variant), shape (N, A).
        discounts: per-row bootstrap discount ``gamma^m`` of an n-step batch (``rewards`` the
            m-step discounted sums, ``next_obs`` the state m steps ahead), shape (N, 1);
            ``None`` = ``discount`` (one-step).

    Returns:
        ``(losses, metrics)``: ``losses`` maps ``"qf"``, ``"policy"`` and ``"vf"`` or
        ``"alpha"`` to scalar tensors whose sum is the step's objective.
    """
    z_d = None if z is None else z.detach()
    obs_zd = _cat(obs, z_d)
    metrics: losses.Metrics = {}
    out: dict[str, torch.Tensor] = {}
    auto_alpha = nets.variant in ("twin_target_auto_alpha", "crossq")
    alpha = nets.log_alpha.detach().exp() if auto_alpha else 1.0

    # Critic prediction and its (constant) target. The critic loss is the only one through
    # which z (and so the encoder) receives gradient.
    gamma = discount if discounts is None else discounts
    if nets.variant == "crossq":
        with torch.no_grad():
            nxt = nets.policy(_cat(next_obs, z_d), generator=generator, noise=next_pi_noise)
        # One pass over [s; s'] so both halves share the batch-renormalisation statistics.
        n = obs.shape[0]
        both = nets.qf(
            torch.cat((obs, next_obs)),
            torch.cat((actions, nxt.action)),
            None if z is None else torch.cat((z, z_d)),
        )
        q_pred = both[:, :n]
        y = losses.twin_target_backup(
            rewards, terminals, both[:, n:].detach(), nxt.log_prob, alpha, gamma, reward_scale
        )
    else:
        with torch.no_grad():
            if auto_alpha:
                nxt = nets.policy(_cat(next_obs, z_d), generator=generator, noise=next_pi_noise)
                next_q = nets.qf_target(next_obs, nxt.action, z_d)
                y = losses.twin_target_backup(
                    rewards, terminals, next_q, nxt.log_prob, alpha, gamma, reward_scale
                )
            else:
                next_v = nets.vf_target(next_obs, z_d)
                y = losses.value_target_backup(rewards, terminals, next_v, gamma, reward_scale)
        q_pred = nets.qf(obs, actions, z)
    out["qf"], m = losses.twin_q_loss(q_pred, y)
    metrics.update(m)

    # Policy: critics with detached weights, so only the policy gets this gradient (and the
    # backward runs only the minimizing critic of each row).
    pi = nets.policy(obs_zd, generator=generator, noise=pi_noise)
    min_q_new = nets.qf.min_q(obs, pi.action, z_d)
    out["policy"], m = losses.policy_loss(
        pi.log_prob,
        min_q_new,
        alpha,
        pi.mean,
        pi.log_std,
        pi.pre_tanh,
        policy_mean_reg,
        policy_std_reg,
        policy_pre_activation_reg,
    )
    metrics.update(m)

    if auto_alpha:
        out["alpha"], m = losses.alpha_loss(nets.log_alpha, pi.log_prob, target_entropy)
        metrics.update(m)
        metrics["policy/alpha"] = alpha
    else:
        out["vf"], m = losses.value_loss(nets.vf(obs, z_d), min_q_new, pi.log_prob)
        metrics.update(m)
    return out, metrics
