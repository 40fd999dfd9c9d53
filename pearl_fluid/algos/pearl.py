"""The PEARL agent: a context encoder producing a posterior over z, and SAC on ``[s, z]``.

State is explicit (no hidden ``z`` as in oyster): the caller infers a posterior from a context,
samples ``z`` and passes it to :meth:`PEARLAgent.act`; :meth:`PEARLAgent.update` takes a batch
and the context of the same tasks and does one gradient step of every network::

    posterior = encoder(context)              # (T, L) mean / var, product of Gaussians
    z = posterior.rsample()                    # reparameterized, one z per task
    L = L_Q(z) + L_pi(sg z) + L_V(sg z) [+ L_alpha] + lambda sum_t KL(q(z | c_t) || N(0, I))

(sg = stop-gradient): the encoder learns from the critic loss and the KL term only. With
``latent_dim = 0`` there is no encoder and no context: this is plain (multi-task) SAC.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import torch

from pearl_fluid.algos import losses
from pearl_fluid.algos.sac import SACNetworks, lerp_targets, renorm_limits, sac_losses
from pearl_fluid.algos.settings import ARCHITECTURE_FIELDS, MATMUL_DTYPES, AgentConfig
from pearl_fluid.data.buffer import NStepBatch, TransitionBatch
from pearl_fluid.nets.encoder import GaussianContextEncoder, GaussianPosterior

__all__ = ["ARCHITECTURE_FIELDS", "AgentConfig", "GaussianPosterior", "PEARLAgent"]

logger = logging.getLogger(__name__)

#: ``AgentConfig.matmul_dtype`` -> the autocast dtype of the update's forward (None = off).
AUTOCAST_DTYPES = {
    name: None if name == "float32" else getattr(torch, name) for name in MATMUL_DTYPES
}


def _inductor_keeping_relu_backward(gm: torch.fx.GraphModule, example_inputs: list) -> Any:
    """``torch.compile`` backend: inductor with ReLU's gradient (``threshold_backward``) left as
    one ATen kernel instead of its decomposition.

    Decomposed, the gradient becomes ``where(out <= 0, 0, grad)`` and the partitioner saves the
    bool mask ``out <= 0`` from the forward wherever the backward does not keep ``out`` anyway
    (the policy loss's pass through the critics with detached weights). Inductor's CPU code
    stores and loads such masks at about 13 ns per element on AVX2, against 0.7 ns for ATen:
    with the decomposition the compiled update ran at 0.91x of eager 7a214ec, kept as ATen at
    1.21x (the backward reads the saved float output). This private entry point
    (``compile_fx`` with a decomposition table) is kept for that gain (docs/algorithms.md,
    "Update throughput").

    The compile caches are off for it: their keys do not cover the decomposition table, so a
    graph cached by a default-inductor compile of the same code would be taken instead.
    """
    from torch._inductor.compile_fx import compile_fx
    from torch._inductor.decomposition import select_decomp_table

    keep = {torch.ops.aten.threshold_backward.default, torch.ops.aten.threshold_backward.grad_input}
    table = {op: fn for op, fn in select_decomp_table().items() if op not in keep}
    with torch._functorch.config.patch(enable_autograd_cache=False):
        return compile_fx(
            gm, example_inputs, config_patches={"fx_graph_cache": False}, decompositions=table
        )


@contextlib.contextmanager
def _compiling_outside_ci(active: bool) -> Iterator[None]:
    """Hide the environment variable ``CI`` while a compiled update may compile.

    Inductor asserts against a fallback kernel whose op has a decomposition whenever ``CI`` is
    set (a check meant for PyTorch's own CI), and ReLU's gradient is such a deliberate fallback
    (``_inductor_keeping_relu_backward``). The backward graph compiles at the first backward
    pass, so the forward and the backward both run inside this context.
    """
    ci = os.environ.pop("CI", None) if active else None
    try:
        yield
    finally:
        if ci is not None:
            os.environ["CI"] = ci


def _to_plain(cfg: AgentConfig) -> dict[str, Any]:
    """Config as a dict of ints/floats/strs/bools/lists (safe for ``weights_only`` loading)."""
    d = dataclasses.asdict(cfg)
    for k, v in d.items():
        if isinstance(v, tuple):
            d[k] = list(v)
    return d


class PEARLAgent:
    """PEARL (or, with ``latent_dim = 0``, multi-task SAC) with an explicit latent state.

    Args:
        obs_dim: ``D``, flat observation width.
        action_dim: ``A``; actions live in [-1, 1].
        cfg: hyperparameters (validated here).
        device: torch device of all networks.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        cfg: AgentConfig | None = None,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = AgentConfig() if cfg is None else cfg
        if not isinstance(cfg, AgentConfig):
            raise TypeError(f"cfg must be an AgentConfig, got {type(cfg).__name__}")
        cfg.validate()
        for name, v in (("obs_dim", obs_dim), ("action_dim", action_dim)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be an int >= 1, got {v!r}")
        self.cfg = cfg
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.latent_dim = cfg.latent_dim
        self.device = torch.device(device)
        self.target_entropy = (
            -float(self.action_dim) if cfg.target_entropy is None else float(cfg.target_entropy)
        )
        seed = cfg.seed if cfg.seed is not None else int(torch.randint(0, 2**62, ()).item())
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.nets = SACNetworks(
                self.obs_dim,
                self.action_dim,
                self.latent_dim,
                cfg.hidden_sizes,
                cfg.sac_variant,
                cfg.init_alpha,
                critic_layer_norm=cfg.critic_layer_norm,
            ).to(self.device)
            self.encoder: GaussianContextEncoder | None = None
            if self.latent_dim > 0:
                self.encoder = GaussianContextEncoder(
                    self.context_dim,
                    self.latent_dim,
                    cfg.encoder_hidden_sizes,
                    cfg.use_information_bottleneck,
                    min(cfg.encoder_precision_rank, self.latent_dim),
                ).to(self.device)
        # The agent's own sampling generator (policy noise, z samples): saved in checkpoints.
        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(seed + 1)
        self.num_updates = 0
        self.optimizer = self._make_optimizer()
        # Looked up once: parameters keep their identity (loading copies into them), and
        # walking the modules every update costs more than the Polyak step itself.
        self._target_pairs = self.nets.target_pairs()
        self._params = [p for g in self.optimizer.param_groups for p in g["params"]]
        # Input shapes already checked by act() / update() (each checks a new shape once).
        self._act_shapes: set[tuple] = set()
        self._update_shapes: set[tuple] = set()
        # A compiled function, not compiled modules: state_dict keys stay those of the modules.
        self._loss = self._total_loss
        if cfg.compile:
            self._loss = torch.compile(
                self._total_loss,
                backend=_inductor_keeping_relu_backward,
                dynamic=False,
                fullgraph=True,
            )

    # ---------------------------------------------------------------------------- properties
    @property
    def context_dim(self) -> int:
        """Width ``C`` of one context transition: D + A + 1 (+ D with next observations)."""
        c = self.obs_dim + self.action_dim + 1
        return c + self.obs_dim if self.cfg.use_next_obs_in_context else c

    @property
    def policy(self) -> torch.nn.Module:
        """The tanh-Gaussian policy on ``[s, z]``."""
        return self.nets.policy

    def _make_optimizer(self) -> torch.optim.Optimizer:
        """One Adam over named parameter groups (each with its own learning rate): a single
        ``step()`` per update. Fused on CPU and CUDA when PyTorch supports it."""
        n, cfg = self.nets, self.cfg
        groups = [
            {"name": "policy", "params": list(n.policy.parameters()), "lr": cfg.policy_lr},
            {"name": "qf", "params": list(n.qf.parameters()), "lr": cfg.qf_lr},
        ]
        if n.vf is not None:
            groups.append({"name": "vf", "params": list(n.vf.parameters()), "lr": cfg.vf_lr})
        if n.log_alpha is not None:
            groups.append({"name": "alpha", "params": [n.log_alpha], "lr": cfg.alpha_lr})
        if self.encoder is not None:
            groups.append(
                {"name": "context", "params": list(self.encoder.parameters()), "lr": cfg.context_lr}
            )
        try:
            return torch.optim.Adam(groups, fused=True)
        except (RuntimeError, TypeError, ValueError):  # pragma: no cover - old torch / device
            return torch.optim.Adam(groups, foreach=True)

    # ------------------------------------------------------------------------------ latent z
    def prior(self, n: int) -> GaussianPosterior:
        """The prior over z for ``n`` tasks: N(0, I) (zero variance for the deterministic
        encoder, as oyster).

        Args:
            n: number of tasks.

        Returns:
            Posterior with mean and var of shape (n, L).
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"prior(n): n must be an int >= 1, got {n!r}")
        mean = torch.zeros(int(n), self.latent_dim, device=self.device)
        var = (
            torch.ones_like(mean) if self.cfg.use_information_bottleneck else torch.zeros_like(mean)
        )
        return GaussianPosterior(mean, var)

    def infer_posterior(self, context: torch.Tensor) -> GaussianPosterior:
        """Posterior ``q(z | c)`` for each task's context, without gradient (for rollouts).

        Args:
            context: shape (T, N, C) with C = :attr:`context_dim`, N >= 1.

        Returns:
            Posterior with mean and var of shape (T, L).
        """
        if self.encoder is None:
            raise ValueError("infer_posterior: this agent has latent_dim=0 (no encoder)")
        with torch.no_grad():
            return self.encoder(context.to(self.device, torch.float32))

    def sample_z(self, posterior: GaussianPosterior, deterministic: bool = False) -> torch.Tensor:
        """Draw ``z`` per task (the mean when ``deterministic``).

        Args:
            posterior: mean and var of shape (T, L).
            deterministic: return the posterior mean.

        Returns:
            ``z``, shape (T, L).
        """
        if posterior.mean.shape != posterior.var.shape or posterior.mean.dim() != 2:
            raise ValueError(
                f"posterior mean {tuple(posterior.mean.shape)} and var "
                f"{tuple(posterior.var.shape)} must both be (T, L)"
            )
        if posterior.mean.shape[1] != self.latent_dim:
            raise ValueError(
                f"posterior has latent size {posterior.mean.shape[1]}, agent {self.latent_dim}"
            )
        if deterministic:
            return posterior.mean
        with torch.no_grad():
            return posterior.rsample(self.generator)

    # -------------------------------------------------------------------------------- acting
    def act(
        self, obs: np.ndarray, z: torch.Tensor | None = None, deterministic: bool = False
    ) -> np.ndarray:
        """Actions for a batch of observations (one z per row, or one z for all rows).

        Args:
            obs: shape (B, D).
            z: latent, shape (B, L) or (1, L); ``None`` only when ``latent_dim == 0``.
            deterministic: the mean action ``tanh(mu)`` (evaluation) instead of a sample.

        Returns:
            float32 actions in [-1, 1], shape (B, A).
        """
        obs_t = torch.as_tensor(np.asarray(obs), dtype=torch.float32, device=self.device)
        if z is not None:
            z = z.to(self.device, torch.float32)
        # Shapes are checked once per new pair of shapes, not on every step of a rollout.
        shapes = (obs_t.shape, None if z is None else z.shape)
        if shapes not in self._act_shapes:
            self._check_act(obs_t, z)
            self._act_shapes.add(shapes)
        x = obs_t if self.latent_dim == 0 else torch.cat((obs_t, z.expand(len(obs_t), -1)), -1)
        with torch.no_grad():
            action = self.nets.policy(x, deterministic=deterministic, generator=self.generator)[0]
        return action.cpu().numpy()

    def _check_act(self, obs: torch.Tensor, z: torch.Tensor | None) -> None:
        """Raise ``ValueError`` unless ``obs`` is (B, D) and ``z`` fits it (see :meth:`act`)."""
        if obs.dim() != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(
                f"act(): obs must have shape (B, {self.obs_dim}), got {tuple(obs.shape)}"
            )
        b = obs.shape[0]
        if self.latent_dim == 0:
            if z is not None and z.numel() > 0:
                raise ValueError("act(): this agent has latent_dim=0, pass z=None")
        elif z is None:
            raise ValueError(f"act(): z of shape ({b}, {self.latent_dim}) is required")
        elif z.dim() != 2 or z.shape[1] != self.latent_dim or z.shape[0] not in (1, b):
            raise ValueError(
                f"act(): z must have shape ({b}, {self.latent_dim}) or (1, {self.latent_dim}),"
                f" got {tuple(z.shape)}"
            )

    # ------------------------------------------------------------------------------ learning
    def _check_batch(
        self, batch: TransitionBatch | NStepBatch, context: torch.Tensor | None
    ) -> None:
        """Raise ``ValueError`` unless the batch's fields are (T, B, ...) of this agent's widths
        and the context is (T, N, C) with N >= 1 (``None`` exactly when ``latent_dim == 0``)."""
        if batch.obs.dim() != 3:
            raise ValueError(f"batch.obs must be (T, B, D), got {tuple(batch.obs.shape)}")
        t, b = batch.obs.shape[:2]
        expected = {
            "obs": (t, b, self.obs_dim),
            "actions": (t, b, self.action_dim),
            "rewards": (t, b, 1),
            "next_obs": (t, b, self.obs_dim),
            "terminals": (t, b, 1),
        }
        if isinstance(batch, NStepBatch):
            expected["discounts"] = (t, b, 1)
        for name, shape in expected.items():
            got = tuple(getattr(batch, name).shape)
            if got != shape:
                raise ValueError(f"batch.{name} has shape {got}, expected {shape} (T, B, ...)")
        if self.latent_dim == 0:
            if context is not None:
                raise ValueError("update(): this agent has latent_dim=0, pass context=None")
        else:
            if context is None:
                raise ValueError(f"update(): context of shape ({t}, N, {self.context_dim}) needed")
            if context.dim() != 3 or context.shape[0] != t or context.shape[2] != self.context_dim:
                raise ValueError(
                    f"update(): context must be ({t}, N, {self.context_dim}) for a batch of {t} "
                    f"tasks, got {tuple(context.shape)}"
                )
            if context.shape[1] == 0:
                raise ValueError("update(): context is empty (N = 0)")

    def update(
        self, batch: TransitionBatch | NStepBatch, context: torch.Tensor | None
    ) -> dict[str, float]:
        """One gradient step of every network on a multi-task batch.

        Args:
            batch: transitions of T tasks, tensors (T, B, ...); an :class:`NStepBatch` gives
                the critic target n-step returns with its per-row discounts.
            context: context of the same T tasks, (T, N, C), or ``None`` when
                ``latent_dim == 0``.

        Returns:
            Namespaced metrics as floats: ``losses/qf1``, ``losses/qf2``, ``losses/policy``,
            ``losses/vf`` (v_target) or ``losses/alpha`` and ``policy/alpha`` (auto alpha),
            ``policy/entropy``, ``policy/log_std_mean``, ``q/mean``, ``q/target_mean``, and with
            an encoder ``encoder/kl`` and ``encoder/var_mean`` (bottleneck only) and
            ``encoder/z_mean_abs``.
        """
        if not isinstance(batch, (TransitionBatch, NStepBatch)):
            raise TypeError(
                f"batch must be a TransitionBatch or NStepBatch, got {type(batch).__name__}"
            )
        # Checked once per new combination of shapes, not on every gradient step.
        shapes = (
            type(batch),
            *(x.shape for x in batch),
            None if context is None else context.shape,
        )
        if shapes not in self._update_shapes:
            self._check_batch(batch, context)
            self._update_shapes.add(shapes)
        t, b = batch.obs.shape[:2]
        n = t * b
        dev = self.device
        flat = tuple(x.to(dev, torch.float32).reshape(n, -1) for x in batch)
        noise = self._draw_noise(t, n)
        if self.nets.variant == "crossq":
            self.nets.qf.net.renorm_limits = renorm_limits(self.num_updates)
        autocast_dtype = AUTOCAST_DTYPES[self.cfg.matmul_dtype]
        with _compiling_outside_ci(self.cfg.compile):
            with torch.autocast(
                dev.type, dtype=autocast_dtype or torch.bfloat16, enabled=autocast_dtype is not None
            ):
                total, metrics = self._loss(flat, context, noise, t)
            for p in self._params:  # zero_grad(set_to_none=True) without its bookkeeping
                p.grad = None
            total.backward()
        self.optimizer.step()
        lerp_targets(*self._target_pairs, self.cfg.tau)  # tau validated with the config
        self.num_updates += 1
        # One device->host transfer for all metrics.
        names = list(metrics)
        values = torch.stack([metrics[k].float() for k in names]).tolist()
        return dict(zip(names, values))

    def _draw_noise(self, t: int, n: int) -> tuple[torch.Tensor | None, ...]:
        """The update's standard normal noise from the agent's generator, in the order the
        losses use it: (z's eps (T, L), the next action's (N, A), the action's (N, A)), with
        ``None`` for what this agent does not sample."""
        g, dev = self.generator, self.device
        eps_z = next_pi = None
        if self.encoder is not None and self.cfg.use_information_bottleneck:
            eps_z = torch.randn((t, self.latent_dim), generator=g, device=dev)
        if self.nets.variant in ("twin_target_auto_alpha", "crossq"):
            next_pi = torch.randn((n, self.action_dim), generator=g, device=dev)
        pi = torch.randn((n, self.action_dim), generator=g, device=dev)
        return eps_z, next_pi, pi

    def _total_loss(
        self,
        flat: tuple[torch.Tensor, ...],
        context: torch.Tensor | None,
        noise: tuple[torch.Tensor | None, ...],
        t: int,
    ) -> tuple[torch.Tensor, losses.Metrics]:
        """The summed loss of one update (every network's, plus the KL) and its metrics.

        Args:
            flat: obs, actions, rewards, next_obs, terminals (and the discounts of an n-step
                batch) of the batch, each (T * B, ...).
            context: (T, N, C) or ``None``.
            noise: from :meth:`_draw_noise`.
            t: number of tasks T.
        """
        eps_z, next_pi_noise, pi_noise = noise
        obs, actions, rewards, next_obs, terminals, *discounts = flat
        n = obs.shape[0]
        dev = self.device
        metrics: losses.Metrics = {}
        z_flat = None
        kl_term = None
        if self.encoder is not None:
            posterior = self.encoder(context.to(dev, torch.float32))
            if self.cfg.use_information_bottleneck:
                z = posterior.rsample(eps=eps_z)
                kl_term, m = losses.kl_loss(
                    posterior.mean, posterior.var, self.cfg.kl_lambda, posterior.log_det
                )
                metrics.update(m)
                metrics["encoder/var_mean"] = posterior.var.detach().mean()
            else:
                z = posterior.mean
            metrics["encoder/z_mean_abs"] = z.detach().abs().mean()
            # One z per task, shared by its B transitions.
            z_flat = z.unsqueeze(1).expand(t, n // t, self.latent_dim).reshape(n, self.latent_dim)
        cfg = self.cfg
        loss_terms, m = sac_losses(
            self.nets,
            obs,
            actions,
            rewards,
            next_obs,
            terminals,
            z_flat,
            cfg.discount,
            cfg.reward_scale,
            self.target_entropy,
            cfg.policy_mean_reg,
            cfg.policy_std_reg,
            cfg.policy_pre_activation_reg,
            pi_noise=pi_noise,
            next_pi_noise=next_pi_noise,
            discounts=discounts[0] if discounts else None,
        )
        metrics.update(m)
        total = sum(loss_terms.values())
        if kl_term is not None:
            total = total + kl_term
        return total, metrics

    # ---------------------------------------------------------------------------- checkpoint
    def acting_state(self) -> dict[str, Any]:
        """Copies of the weights that acting reads: the policy's and the encoder's (for a
        collector in another process, ``train.overlap``)."""
        out: dict[str, Any] = {
            "policy": {
                k: v.detach().cpu().clone() for k, v in self.nets.policy.state_dict().items()
            }
        }
        if self.encoder is not None:
            out["encoder"] = {
                k: v.detach().cpu().clone() for k, v in self.encoder.state_dict().items()
            }
        return out

    def load_acting_state(self, state: dict[str, Any]) -> None:
        """Load the weights of :meth:`acting_state` (the critics, the optimizer, the counters and
        the sampling generator stay as they are)."""
        self.nets.policy.load_state_dict(state["policy"])
        if self.encoder is not None:
            self.encoder.load_state_dict(state["encoder"])

    def state_dict(self) -> dict[str, Any]:
        """All networks, targets, the optimizer, the sampling generator and counters, as plain
        tensors / numbers / strings (loadable with ``torch.load(weights_only=True)``)."""
        return {
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "config": _to_plain(self.cfg),
            "nets": self.nets.state_dict(),
            "encoder": None if self.encoder is None else self.encoder.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "num_updates": self.num_updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`.

        Raises:
            ValueError: if the checkpoint comes from a different architecture (names the
                mismatching field or tensor).
        """
        if not isinstance(state, dict):
            raise TypeError(f"agent state must be a dict, got {type(state).__name__}")
        missing = [
            k for k in ("obs_dim", "action_dim", "config", "nets", "optimizer") if k not in state
        ]
        if missing:
            raise ValueError(f"agent state is missing {missing} (not a PEARLAgent checkpoint?)")
        for key, mine in (("obs_dim", self.obs_dim), ("action_dim", self.action_dim)):
            if int(state[key]) != mine:
                raise ValueError(f"checkpoint has {key}={state[key]}, this agent {mine}")
        theirs = state["config"]
        for key, mine in self.cfg.architecture().items():
            # Fields added after a checkpoint was written take their (old-behaviour) default.
            other = theirs.get(key, getattr(AgentConfig, key, None))
            other = [int(x) for x in other] if key.endswith("hidden_sizes") and other else other
            if other != mine:
                raise ValueError(f"checkpoint has {key}={other!r}, this agent {mine!r}")
        try:
            self.nets.load_state_dict(state["nets"])
            if self.encoder is not None:
                self.encoder.load_state_dict(state["encoder"])
            self.optimizer.load_state_dict(state["optimizer"])
        except (RuntimeError, KeyError, ValueError) as err:
            raise ValueError(f"checkpoint does not match this agent's networks: {err}") from err
        if "generator" in state:
            try:
                self.generator.set_state(state["generator"].cpu())
            except RuntimeError:
                # CPU (Mersenne twister) and CUDA (Philox) generator states differ: a checkpoint
                # moved across device types keeps this agent's own sampling stream.
                logger.warning(
                    "PEARLAgent: sampling generator state from another device type not restored"
                )
        self.num_updates = int(state.get("num_updates", 0))
