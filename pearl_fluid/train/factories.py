"""Factories: every object of a run built from its own config section (``make_*``).

The observation adapter that ``make_adapter`` builds is in ``obs_adapter.py``. Runtime set-up
(torch threads, seeds, Taichi) lives in :func:`init_runtime`, called by entry points; nothing
here initialises Taichi at import.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.algos import settings
from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.data.buffer import MultiTaskReplayBuffer
from pearl_fluid.tasks import TaskFamily, TaskParams, make_task_family
from pearl_fluid.train.obs_adapter import ObsAdapter


def init_runtime(
    cfg: DictConfig, taichi: bool | None = None, family: TaskFamily | None = None
) -> None:
    """Seed Python, NumPy and torch, set torch threads, and initialise Taichi if needed.

    Args:
        cfg: the run config (``seed``, ``train.torch_threads``, ``sim``, ``task``).
        taichi: force (True) or skip (False) ``ti.init``; None = ask the task family
            (``TaskFamily.requires_sim``).
        family: the run's family, when the caller has built it already (else it is built from
            ``cfg.task`` to be asked).
    """
    torch.set_num_threads(int(cfg.train.torch_threads))
    random.seed(cfg.seed)
    np.random.seed(cfg.seed % 2**32)  # noqa: NPY002 - third-party code may use the legacy RNG
    torch.manual_seed(cfg.seed)
    if taichi is None:
        taichi = bool((family if family is not None else make_family(cfg)).requires_sim)
    if taichi:
        from pearl_fluid.sim.runtime import init_taichi

        init_taichi(
            arch=str(cfg.sim.arch),
            threads=int(cfg.sim.cpu_max_num_threads or 0),
            seed=int(cfg.seed),
            debug=bool(cfg.sim.debug),
            default_fp=str(cfg.sim.default_fp),
        )


def make_family(cfg: DictConfig) -> TaskFamily:
    """The task family of ``cfg.task`` (by registered ``name`` or by ``_target_``).

    Args:
        cfg: the run config.

    Returns:
        The family; ``cfg.sim.solver`` overrides are passed as ``solver=`` when non-empty.
    """
    spec: dict[str, Any] = dict(OmegaConf.to_container(cfg.task.params, resolve=True))
    if cfg.task._target_ is not None:
        spec["_target_"] = cfg.task._target_
    else:
        spec["name"] = cfg.task.name
    if cfg.task.max_episode_steps is not None:
        spec["max_episode_steps"] = int(cfg.task.max_episode_steps)
    if cfg.sim.solver:
        spec["solver"] = OmegaConf.to_container(cfg.sim.solver, resolve=True)
    return make_task_family(spec)


def sample_tasks(cfg: DictConfig, family: TaskFamily) -> tuple[list[TaskParams], list[TaskParams]]:
    """The fixed training and held-out task sets of a run.

    Args:
        cfg: the run config (``task.num_*_tasks``, ``task.*_seed``).
        family: the task family.

    Returns:
        (train tasks, test tasks); independent of the run's ``seed`` so seeds compare
        on the same tasks.
    """
    train = family.sample(int(cfg.task.num_train_tasks), "train", int(cfg.task.train_seed))
    test = family.sample(int(cfg.task.num_test_tasks), "test", int(cfg.task.test_seed))
    return train, test


def make_adapter(cfg: DictConfig, family: TaskFamily, space: spaces.Space) -> ObsAdapter:
    """The observation adapter of a run (oracle features for ``algo=sac_oracle``).

    Args:
        cfg: the run config.
        family: the task family (its ``oracle_dim``).
        space: single-env observation space.

    Returns:
        The adapter.
    """
    oracle_dim = int(family.oracle_dim) if cfg.algo.oracle else 0
    ae_cfg = OmegaConf.to_container(cfg.ae, resolve=True)
    return ObsAdapter(space, oracle_dim=oracle_dim, ae_cfg=ae_cfg, device=cfg.device)


def oracle_matrix(family: TaskFamily, tasks: Sequence[TaskParams]) -> np.ndarray:
    """Oracle features of ``tasks`` stacked: (len(tasks), oracle_dim) float32."""
    return np.stack([np.asarray(family.oracle_features(t), dtype=np.float32) for t in tasks])


def agent_config(cfg: DictConfig) -> AgentConfig:
    """The RL core's ``AgentConfig`` from the ``algo`` and ``encoder`` sections.

    Every agent setting is read from its config key (``pearl_fluid.algos.settings``).

    Args:
        cfg: the run config; ``algo.use_context=false`` (sac, sac_oracle) forces latent_dim 0
            (and so no encoder).

    Returns:
        The agent config (seeded with ``cfg.seed``).
    """
    values = settings.from_config(cfg)
    if not cfg.algo.use_context:
        values.update(latent_dim=0, encoder_precision_rank=0)
    return AgentConfig(**values, seed=int(cfg.seed))


def make_agent(cfg: DictConfig, obs_dim: int, action_dim: int) -> PEARLAgent:
    """The learner (PEARL, or SAC with latent_dim 0) on ``cfg.device``.

    Args:
        cfg: the run config.
        obs_dim: D, adapted observation width.
        action_dim: A.

    Returns:
        The agent.
    """
    return PEARLAgent(obs_dim, action_dim, agent_config(cfg), device=cfg.device)


def make_buffers(
    cfg: DictConfig, num_tasks: int, obs_dim: int, action_dim: int, with_rl: bool = True
) -> tuple[MultiTaskReplayBuffer | None, MultiTaskReplayBuffer]:
    """PEARL's two buffers over the training tasks: the RL buffer and the encoder buffer.

    Args:
        cfg: the run config (``train.replay_buffer_size`` per task).
        num_tasks: number of training tasks.
        obs_dim: D.
        action_dim: A.
        with_rl: build the RL buffer (``False`` = ``None`` in its place: the collector
            process of ``train.overlap`` needs only the encoder buffer).

    Returns:
        (RL buffer, encoder buffer).
    """
    cap = int(cfg.train.replay_buffer_size)
    return (
        MultiTaskReplayBuffer(num_tasks, obs_dim, action_dim, cap) if with_rl else None,
        MultiTaskReplayBuffer(num_tasks, obs_dim, action_dim, cap),
    )
