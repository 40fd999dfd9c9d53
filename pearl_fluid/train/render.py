"""``pearl-fluid-render``: an MP4 of a trained policy, or of a reference controller.

With ``checkpoint=<run dir or file>``, the policy adapts to task ``render.task_index`` of
``render.split`` with the meta-test protocol for ``render.num_episodes`` trajectories, and the
last (most adapted) trajectory is filmed. With ``render.controller=<name>``, a hand-written
controller of ``pearl_fluid.envs.controllers`` drives the env for one episode instead.
"""

from __future__ import annotations

import importlib
import inspect
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from pearl_fluid.envs.video import write_video
from pearl_fluid.train.factories import init_runtime, make_family


def _task(cfg: DictConfig, family: Any) -> Any:
    split = cfg.render.split
    seed = cfg.task.test_seed if split == "test" else cfg.task.train_seed
    return family.sample(int(cfg.render.task_index) + 1, split, int(seed))[-1]


def _controller_factory(name: str) -> Any:
    """The factory of controller ``name`` in ``pearl_fluid.envs.controllers``."""
    module = importlib.import_module("pearl_fluid.envs.controllers")
    available = getattr(module, "CONTROLLERS", None)
    if isinstance(available, dict):
        if name not in available:
            raise ValueError(
                f"render.controller={name!r} is unknown; available: {', '.join(sorted(available))}"
            )
        factory = available[name]
    else:
        factory = getattr(module, name, None)
        if factory is None or not callable(factory):
            raise ValueError(f"render.controller={name!r} is not in pearl_fluid.envs.controllers")
    return factory


def _controller(factory: Any, env: Any, task: Any) -> Any:
    """Instantiate a controller for ``env`` (passing ``env``/``task`` where it takes them)."""
    params = inspect.signature(factory).parameters
    open_kwargs = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
    kwargs = {k: v for k, v in (("env", env), ("task", task)) if k in params or open_kwargs}
    return factory(**kwargs)


def _mpc(cfg: DictConfig, family: Any, task: Any) -> tuple[Any, Any]:
    """The BallLift env with planning envs and its MPC, from ``render.mpc``."""
    from pearl_fluid.envs.ball_lift_spec import BallLiftConfig
    from pearl_fluid.envs.mpc import MPCConfig, MPCController, make_mpc_env

    if not isinstance(getattr(family, "config", None), BallLiftConfig):
        raise ValueError(
            f"render.controller=mpc plans in clones of the BallLift simulator; task "
            f"{cfg.task.name or cfg.task._target_!r} is not ball_lift (use task=ball_lift)"
        )
    mpc = MPCConfig(**dict(cfg.render.mpc))
    env = make_mpc_env(family.check_task(task), family.config, mpc)
    return env, MPCController(env, config=mpc)


def _act(controller: Any, obs: Any, info: dict) -> np.ndarray:
    for method in ("act", "__call__"):
        fn = getattr(controller, method, None)
        if callable(fn):
            n_args = len(inspect.signature(fn).parameters)
            return np.asarray(fn(obs, info) if n_args >= 2 else fn(obs), dtype=np.float32)
    raise TypeError(f"controller {controller!r} has neither act(obs) nor __call__(obs)")


def render(cfg: DictConfig, init_taichi: bool = False) -> dict[str, Any]:
    """Write the MP4 and return its path.

    Args:
        cfg: the composed config (``checkpoint`` or ``render.controller``; ``run_dir`` or
            Hydra's output dir receives the video).
        init_taichi: initialise Taichi if the task needs the simulator (entry points).

    Returns:
        ``{"video_mp4", "run_dir", "source", "returns"}``.

    Raises:
        ValueError: neither or both of ``checkpoint`` and ``render.controller`` given, or an
            unknown controller; CheckpointError for a bad checkpoint.
    """
    from pearl_fluid.train.evaluation import horizon_of
    from pearl_fluid.train.logging import resolve_run_dir
    from pearl_fluid.train.meta_test import build_agent, load_for_eval
    from pearl_fluid.train.rollout import adapt

    if (cfg.checkpoint is None) == (cfg.render.controller is None):
        raise ValueError(
            "pearl-fluid-render needs exactly one of checkpoint=<run dir or .pt file> "
            "(a trained policy) or render.controller=<name> (a reference controller)"
        )
    run_dir = resolve_run_dir(cfg)
    fps = int(cfg.logger.video_fps)
    if cfg.checkpoint is not None:
        state, run_cfg, family = load_for_eval(cfg, cfg.checkpoint, init_taichi)
        task = _task(run_cfg, family)
        env = family.make_vector_env([task])
        try:
            agent, adapter = build_agent(state, run_cfg, family, env)
            res = adapt(
                env,
                agent,
                adapter,
                [task],
                num_episodes=int(cfg.render.num_episodes),
                num_exp_traj_eval=int(run_cfg.train.num_exp_traj_eval),
                horizon=int(cfg.render.max_steps or horizon_of(run_cfg, family)),
                generator=np.random.default_rng(int(cfg.seed)),
                oracle_fn=(
                    (lambda ts: np.stack([family.oracle_features(t) for t in ts]))
                    if run_cfg.algo.oracle
                    else None
                ),
                deterministic=True,
                render_first=True,
            )
        finally:
            env.close()
        frames, returns = res.frames, res.returns[0].tolist()
        source = f"policy {state['path']}"
    else:
        factory = _controller_factory(str(cfg.render.controller))  # before any compile
        init_runtime(cfg, taichi=None if init_taichi else False)
        family = make_family(cfg)
        task = _task(cfg, family)
        if cfg.render.controller == "mpc":
            env, controller = _mpc(cfg, family, task)
        else:
            env = family.make_env(task)
            controller = None
        try:
            if controller is None:
                controller = _controller(factory, env, task)
            if callable(getattr(controller, "reset", None)):
                controller.reset(int(cfg.seed))
            obs, info = env.reset(seed=int(cfg.seed))
            frames, ret = [env.render()], 0.0
            for _ in range(int(cfg.render.max_steps or horizon_of(cfg, family))):
                obs, r, term, trunc, info = env.step(_act(controller, obs, info))
                frames.append(env.render())
                ret += float(r)
                if term or trunc:
                    break
        finally:
            env.close()
        returns = [ret]
        source = f"controller {cfg.render.controller}"
    run_dir.mkdir(parents=True, exist_ok=True)
    name = "policy" if cfg.checkpoint is not None else f"controller_{cfg.render.controller}"
    path = Path(run_dir) / f"{name}_{cfg.render.split}{int(cfg.render.task_index)}.mp4"
    video = write_video(path, frames, fps)
    return {"video_mp4": str(video), "run_dir": str(run_dir), "source": source, "returns": returns}
