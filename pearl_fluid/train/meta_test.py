"""Meta-test: load a trained agent and adapt online to unseen simulators (no gradient steps).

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
import yaml
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.config import validate
from pearl_fluid.tasks import TaskFamily, TaskParams
from pearl_fluid.train import checkpoint as ckpt_io
from pearl_fluid.train.factories import (
    ObsAdapter,
    init_runtime,
    make_adapter,
    make_agent,
    make_family,
    oracle_matrix,
)
from pearl_fluid.train.logging import write_json
from pearl_fluid.train.plots import adaptation_curve, write_video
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
        out of the box), ``frames`` (list, maybe empty).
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


def _run_config(saved_yaml: str, cfg: DictConfig) -> DictConfig:
    """The checkpoint's config with the current ``meta_test``/``render``/``logger``/``seed``.

    ``meta_test.task_params`` (if any) is merged over the checkpoint's ``task.params``: the same
    trained agent meets a changed family (e.g. an unseen material), everything else unchanged.
    """
    from pearl_fluid.config import Config

    base = OmegaConf.merge(OmegaConf.structured(Config), yaml.safe_load(saved_yaml))
    for key in ("meta_test", "render", "logger", "seed", "device", "checkpoint", "run_dir"):
        base[key] = cfg[key]
    overrides = cfg.meta_test.get("task_params") or {}
    if overrides:
        base.task.params = OmegaConf.merge(base.task.params, overrides)
    return base


def load_for_eval(
    cfg: DictConfig, checkpoint: str | Path | None, init_taichi: bool = False
) -> tuple[dict[str, Any], DictConfig, TaskFamily]:
    """Load a checkpoint for evaluation and rebuild its run config and task family.

    Args:
        cfg: the current config (its ``meta_test``, ``render``, ``logger``, ``seed``,
            ``device`` win over the checkpoint's).
        checkpoint: run directory or file (default ``cfg.checkpoint``).
        init_taichi: initialise Taichi when the checkpoint's task needs the simulator.

    Returns:
        (checkpoint payload, run config, task family).

    Raises:
        ValueError / CheckpointError: no checkpoint given, missing, foreign or pickled.
    """
    source = checkpoint if checkpoint is not None else cfg.checkpoint
    if source is None:
        raise ValueError("a checkpoint is needed: pass checkpoint=<run dir or .pt file>")
    file = ckpt_io.resolve_checkpoint(source, ckpt_io.AGENT)
    state = ckpt_io.load_checkpoint(file, map_location=cfg.device)
    run_cfg = _run_config(state["config"], cfg)
    init_runtime(run_cfg, taichi=None if init_taichi else False)
    return state, run_cfg, make_family(run_cfg)


def build_agent(
    state: dict[str, Any], run_cfg: DictConfig, family: TaskFamily, env: Any
) -> tuple[Any, ObsAdapter]:
    """The checkpoint's agent and observation adapter for ``env``'s spaces."""
    adapter = make_adapter(run_cfg, family, env.single_observation_space)
    adapter.load_state_dict(state["adapter"])
    action_dim = int(np.prod(env.single_action_space.shape))
    agent = make_agent(run_cfg, adapter.dim, action_dim)
    agent.load_state_dict(state["agent"])
    return agent, adapter


def meta_test(
    cfg: DictConfig, checkpoint: str | Path | None = None, init_taichi: bool = False
) -> dict[str, Any]:
    """Load a checkpoint and run the adaptation protocol on unseen tasks.

    Args:
        cfg: composed config; ``meta_test.*`` sets the protocol, ``run_dir`` (or Hydra's
            output dir) receives the results. Task, algorithm and network settings come from
            the checkpoint's own config.
        checkpoint: run directory or checkpoint file (default ``cfg.checkpoint``).
        init_taichi: initialise Taichi when the checkpoint's task needs the simulator
            (entry points; tests use their session fixture instead).

    Returns:
        The results (``return_by_episode``, ``return_prior``, ``return_posterior``,
        ``protocol``, ``per_task`` ...) plus ``run_dir`` and output paths.

    Raises:
        CheckpointError: missing, foreign or pickled checkpoint.
        ValueError: invalid config.
    """
    from pearl_fluid.train.meta_train import resolve_run_dir

    validate(cfg)
    state, run_cfg, family = load_for_eval(cfg, checkpoint, init_taichi)
    file = state["path"]
    run_dir = resolve_run_dir(cfg)
    if (run_dir / "meta_test.json").exists():
        raise ValueError(f"{run_dir} already holds a meta-test result; choose another run_dir")
    run_dir.mkdir(parents=True, exist_ok=True)
    mt = cfg.meta_test
    split = mt.split
    n_tasks = int(mt.num_tasks or run_cfg.task.num_test_tasks)
    seed = mt.seed
    if seed is None:
        seed = run_cfg.task.test_seed if split == "test" else run_cfg.task.train_seed
    tasks = family.sample(n_tasks, split, int(seed))
    horizon = horizon_of(run_cfg, family)
    num_envs = min(n_tasks, int(run_cfg.train.num_envs or run_cfg.train.num_tasks_sample))
    env = family.make_vector_env(tasks[:num_envs])
    try:
        agent, adapter = build_agent(state, run_cfg, family, env)
        num_exp = mt.num_exp_traj_eval
        if num_exp is None:
            num_exp = run_cfg.train.num_exp_traj_eval
        res = evaluate_adaptation(
            env,
            agent,
            adapter,
            family,
            tasks,
            num_episodes=int(mt.num_episodes),
            num_exp_traj_eval=int(num_exp),
            horizon=horizon,
            seed=int(cfg.seed),
            oracle=bool(run_cfg.algo.oracle),
            deterministic=bool(mt.deterministic),
            split=split,
            render=bool(cfg.logger.video),
        )
    finally:
        env.close()
    frames = res.pop("frames")
    out: dict[str, Any] = {
        "algo": run_cfg.algo.name,
        "task": run_cfg.task.name or run_cfg.task._target_,
        "checkpoint": str(file),
        "iteration": int(state["state"]["iteration"]),
        "split": split,
        "task_params": OmegaConf.to_container(cfg.meta_test.task_params, resolve=True),
        **res,
    }
    out["per_task"] = [
        {"task_id": t.id, "params": t.as_dict(), "returns": r}
        for t, r in zip(tasks, res["returns"])
    ]
    out["run_dir"] = str(run_dir)
    out["tasks_csv"] = str(write_task_rows(run_dir / "meta_test_tasks.csv", tasks, res["returns"]))
    if cfg.logger.plots:
        out["adaptation_png"] = str(
            adaptation_curve({out["algo"]: res}, run_dir / "adaptation.png", title=out["task"])
        )
    if frames:
        out["video"] = str(
            write_video(frames, run_dir / "meta_test_episode.mp4", cfg.logger.video_fps)
        )
    write_json(run_dir / "meta_test.json", out)
    return out
