"""Meta-test: load a trained agent and adapt online to unseen simulators.

The protocol and its summary are in ``evaluation.py``; here are loading a run (its config,
checkpoint and agent) and the ``pearl-fluid-test`` entry point, which writes the per-task
rows, the adaptation curve and videos into the run directory.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.config import validate
from pearl_fluid.envs.vector import can_render
from pearl_fluid.envs.video import write_video
from pearl_fluid.tasks import TaskFamily
from pearl_fluid.train import checkpoint as ckpt_io
from pearl_fluid.train.checkpoint import parse_saved_config
from pearl_fluid.train.evaluation import (
    evaluate_adaptation,
    horizon_of,
    write_task_rows,
)
from pearl_fluid.train.factories import (
    init_runtime,
    make_adapter,
    make_agent,
    make_family,
)
from pearl_fluid.train.logging import resolve_run_dir, write_json
from pearl_fluid.train.obs_adapter import ObsAdapter
from pearl_fluid.train.plots import adaptation_curve

# What an evaluation of a checkpoint takes from the current command line; the rest (task,
# algorithm, networks, training) is the checkpoint's own. The simulator's runtime (backend,
# threads, debug mode) is the machine's, not the checkpoint's.
EVAL_KEYS = ("meta_test", "render", "logger", "seed", "device", "checkpoint", "run_dir")
SIM_RUNTIME_KEYS = ("arch", "cpu_max_num_threads", "debug")


def check_eval_overrides(overrides: list[str], command: str) -> None:
    """Refuse command-line overrides an evaluation of a checkpoint would silently ignore.

    Args:
        overrides: Hydra's task overrides (``key=value``, ``+key=value``, ``group=option``).
        command: the entry point's name, for the message.

    Raises:
        ValueError: naming the first ignored override and what to use instead.
    """
    allowed = EVAL_KEYS + tuple(f"sim.{k}" for k in SIM_RUNTIME_KEYS)
    for item in overrides:
        key = item.split("=", 1)[0].lstrip("~+")
        if key.split(".")[0] in ("hydra", "experiment", "debug"):
            continue
        if key in allowed or key.split(".")[0] in EVAL_KEYS:
            continue
        raise ValueError(
            f"{command} takes the task, algorithm, networks and simulator from the "
            f"checkpoint, so the override {item!r} would be ignored; change the simulators "
            "under test with meta_test.task_params.<name>=... (e.g. "
            "'+meta_test.task_params.ranges.sound_speed=[10,12]'), or train a new run"
        )


def _run_config(saved_yaml: str, cfg: DictConfig, source: str = "the checkpoint") -> DictConfig:
    """The checkpoint's config with the current ``meta_test``/``render``/``logger``/``seed``
    and simulator runtime (``sim.arch``, ``sim.cpu_max_num_threads``, ``sim.debug``).

    ``meta_test.task_params`` (if any) is merged over the checkpoint's ``task.params``: the same
    trained agent meets a changed family (e.g. an unseen material), everything else unchanged.
    """
    from pearl_fluid.config import Config

    base = OmegaConf.merge(OmegaConf.structured(Config), parse_saved_config(saved_yaml, source))
    for key in EVAL_KEYS:
        base[key] = cfg[key]
    for key in SIM_RUNTIME_KEYS:
        base.sim[key] = cfg.sim[key]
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
    run_cfg = _run_config(state["config"], cfg, state["path"])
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
            render=bool(cfg.logger.video) and can_render(env),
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
        {
            "task_id": t.id,
            "params": t.as_dict(),
            "returns": res["returns"][i],
            "lengths": res["lengths"][i],
            "exited": res["exited"][i],
            "metrics": {key: value[i] for key, value in res["metrics"].items()},
        }
        for i, t in enumerate(tasks)
    ]
    out["run_dir"] = str(run_dir)
    out["tasks_csv"] = str(write_task_rows(run_dir / "meta_test_tasks.csv", tasks, res["returns"]))
    if cfg.logger.plots:
        out["adaptation_png"] = str(
            adaptation_curve({out["algo"]: res}, run_dir / "adaptation.png", title=out["task"])
        )
    if frames:
        out["video"] = str(
            write_video(run_dir / "meta_test_episode.mp4", frames, cfg.logger.video_fps)
        )
    write_json(run_dir / "meta_test.json", out)
    return out
