"""The evaluation protocol: online adaptation to simulators without gradient steps.

Used by meta-training (periodic and final evaluations) and by meta-test (a saved agent on
held-out simulators, ``meta_test.py``).

Protocol (PEARL, Rakelly et al. 2019, Sec. 6 / oyster's ``collect_paths``): on each task,
trajectories k = 1..num_exp_traj_eval each use a fresh z drawn from the prior N(0, I); before
each later trajectory, z is drawn from the posterior q(z | c) of *all* transitions collected on
that task so far. The policy acts deterministically (its mean action) unless
``meta_test.deterministic`` is false; z is always sampled (posterior sampling is PEARL's
exploration). Reported:

- ``return_by_episode``: return of trajectory k averaged over tasks, k = 1..K;
- ``return_prior``: mean return of the prior trajectories (k <= num_exp_traj_eval; k = 1 when 0);
- ``return_posterior``: mean return of the last trajectory (k = K, most context);
- per-task rows (task id, parameters, return of each k) in ``meta_test_tasks.csv``.

For ``algo=sac``/``sac_oracle`` (no latent) the same protocol runs; every k is then the same
policy, which makes the three algorithms directly comparable.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig

from pearl_fluid.tasks import TaskFamily, TaskParams
from pearl_fluid.train.factories import oracle_matrix
from pearl_fluid.train.obs_adapter import ObsAdapter
from pearl_fluid.train.rollout import adapt

PROTOCOL = (
    "PEARL online adaptation: trajectories 1..{p} each with a fresh z ~ prior N(0, I); before each "
    "later trajectory z ~ q(z | all context collected on the task so far); {d} policy; no "
    "gradient steps; {n} {split} tasks x {k} trajectories of {h} steps"
)


def horizon_of(cfg: DictConfig, family: TaskFamily) -> int:
    """Steps per trajectory: ``task.max_episode_steps`` or the family's own horizon."""
    return int(cfg.task.max_episode_steps or family.max_episode_steps)


def summarize_returns(returns: np.ndarray, num_exp_traj_eval: int) -> dict[str, Any]:
    """Protocol summary of a (tasks, K) return matrix.

    Args:
        returns: (num_tasks, K) return of trajectory k on each task.
        num_exp_traj_eval: trajectories with the prior z.

    Returns:
        ``return_by_episode`` and its std over tasks (K,), ``return_prior`` (mean over the
        prior trajectories, k = 1 when none), ``return_posterior`` (mean of trajectory K).
    """
    r = np.asarray(returns, dtype=np.float64)
    p = max(1, min(int(num_exp_traj_eval), r.shape[1]))
    return {
        "return_by_episode": r.mean(axis=0).tolist(),
        "return_by_episode_std": r.std(axis=0).tolist(),
        "return_prior": float(r[:, :p].mean()),
        "return_posterior": float(r[:, -1].mean()),
    }


def evaluate_adaptation(
    env: Any,
    agent: Any,
    adapter: ObsAdapter,
    family: TaskFamily,
    tasks: Sequence[TaskParams],
    num_episodes: int,
    num_exp_traj_eval: int,
    horizon: int,
    seed: int,
    oracle: bool,
    deterministic: bool = True,
    split: str = "test",
    render: bool = False,
) -> dict[str, Any]:
    """Run the adaptation protocol and summarise it.

    Random state is isolated: the reset seeds and the agent's sampling use generators derived
    from ``seed`` only, and torch's global RNG is restored afterwards, so evaluating never
    changes what a training run does next.

    Args:
        env: batched env (tasks are overwritten).
        agent: the learner.
        adapter: observation adapter.
        family: task family (oracle features).
        tasks: tasks to adapt to.
        num_episodes: K.
        num_exp_traj_eval: prior trajectories.
        horizon: steps per trajectory.
        seed: evaluation seed.
        oracle: append oracle features (sac_oracle).
        deterministic: mean policy actions.
        split: name of the task split (for the protocol line).
        render: keep the frames of the last trajectory on the first task.

    Returns:
        ``return_by_episode`` (K,), ``return_by_episode_std`` (K,), ``return_prior``,
        ``return_posterior``, ``returns`` (tasks, K), ``protocol``, ``num_exp_traj_eval``,
        ``env_steps``, ``nonfinite``, ``ball_exits`` (trajectories that ended with the ball
        out of the box), ``lengths`` and ``exited`` (tasks, K), ``metrics`` (per entry of
        the env's ``episode_metrics``, its (tasks, K) per-trajectory sums), ``frames`` (list,
        maybe empty).
    """
    saved_gen = agent.generator
    eval_gen = torch.Generator(device=agent.device)
    eval_gen.manual_seed(int(seed) + 7919)
    agent.generator = eval_gen
    try:
        with torch.random.fork_rng(devices=[]):
            res = adapt(
                env,
                agent,
                adapter,
                tasks,
                num_episodes=num_episodes,
                num_exp_traj_eval=num_exp_traj_eval,
                horizon=horizon,
                generator=np.random.default_rng([int(seed), 0xE7A1]),
                oracle_fn=(lambda ts: oracle_matrix(family, ts)) if oracle else None,
                deterministic=deterministic,
                render_first=render,
            )
    finally:
        agent.generator = saved_gen
    return {
        **summarize_returns(res.returns, num_exp_traj_eval),
        "returns": res.returns.tolist(),
        "num_exp_traj_eval": int(num_exp_traj_eval),
        "protocol": PROTOCOL.format(
            p=num_exp_traj_eval,
            d="deterministic" if deterministic else "stochastic",
            n=len(tasks),
            split=split,
            k=num_episodes,
            h=horizon,
        ),
        "env_steps": int(res.env_steps),
        "nonfinite": int(res.nonfinite),
        "ball_exits": int(res.ball_exits),
        "lengths": res.lengths.tolist(),
        "exited": res.exited.tolist(),
        "metrics": {key: value.tolist() for key, value in res.metrics.items()},
        "frames": res.frames,
    }


def write_task_rows(path: str | Path, tasks: Sequence[TaskParams], returns: np.ndarray) -> Path:
    """Per-task meta-test rows: task id, parameters, return of each trajectory k.

    Args:
        path: CSV destination.
        tasks: the tasks (rows).
        returns: (len(tasks), K) returns.

    Returns:
        The CSV path.
    """
    returns = np.asarray(returns)
    keys = sorted({k for t in tasks for k in t})
    path = Path(path)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task_id", *keys, *[f"return_k{k + 1}" for k in range(returns.shape[1])]])
        for t, row in zip(tasks, returns):
            w.writerow([t.id, *[t.get(k, "") for k in keys], *[f"{v:.6g}" for v in row]])
    return path
