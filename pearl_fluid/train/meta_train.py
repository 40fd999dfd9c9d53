"""Meta-training: PEARL's Algorithm 1 with its collection schedule, in one readable function.

Phases (Rakelly et al. 2019, Algorithm 1; knob names as in oyster, all under ``train.``):

0. *Initial collection*: ``num_initial_steps`` per training task with z ~ prior, into the RL
   and the encoder buffer. For Dict observations with a velocity field, the first part of it
   uses uniform random actions and trains the field auto-encoder on those fields (then frozen,
   before any transition enters a buffer).
1. *Collection*, each iteration, on ``num_tasks_sample`` training tasks: clear the task's
   encoder buffer; ``num_steps_prior`` steps with z ~ prior (both buffers);
   ``num_steps_posterior`` steps with z ~ q(z | encoder-buffer context) (both buffers);
   ``num_extra_rl_steps_posterior`` posterior steps for the RL buffer only. As in oyster, each
   collection call starts with a prior z and re-infers the posterior after every
   ``update_post_train`` trajectories; z is resampled every trajectory. With
   ``posterior_from_start`` a posterior collection infers z before its first trajectory too
   (needed when a phase is a single long trajectory, as on BallLift).
2. *Training*: ``num_train_steps_per_itr`` gradient steps, each on ``meta_batch`` tasks with
   ``batch_size`` RL transitions and ``embedding_batch_size`` context transitions per task.
3. *Evaluation* every ``eval_every`` iterations with the meta-test protocol (see
   ``meta_test``) on training and held-out tasks, with isolated random state.
4. *Checkpoint* every ``checkpoint_every`` iterations and at the end: networks, optimisers,
   both buffers, the auto-encoder, every RNG and the counters, written atomically.

The run ends with a meta-test on held-out tasks, the plots, an MP4 of a deterministic
evaluation episode, and ``summary.json``. Every phase is timed (``time/*`` columns).
"""

from __future__ import annotations

import time
import warnings
from collections import defaultdict
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from pearl_fluid.config import Config, to_yaml, validate
from pearl_fluid.envs.video import write_video
from pearl_fluid.train import checkpoint as ckpt_io
from pearl_fluid.train.collector import OverlappedCollector, ingest
from pearl_fluid.train.evaluation import summarize_returns, write_task_rows
from pearl_fluid.train.factories import init_runtime
from pearl_fluid.train.logging import (
    RunDirLock,
    RunLogger,
    remove_stale_temporaries,
    resolve_run_dir,
    write_json,
)
from pearl_fluid.train.plots import adaptation_curve, learning_curve
from pearl_fluid.train.run import TrainingRun

# Keys that may differ between a run's saved config and the config resuming it: they change
# neither the training data nor the updates (evaluation uses isolated random state).
RESUME_MUTABLE = (
    "train.resume",
    "train.num_iterations",
    "train.checkpoint_every",
    "train.eval_every",
    "train.num_eval_train_tasks",
    "train.num_eval_test_tasks",
    "train.num_eval_episodes",
    "train.num_exp_traj_eval",
    "run_dir",
    "checkpoint",
    "device",
    "logger.",
    "meta_test.",
    "render.",
    "play.",
)


@contextmanager
def _timed(timers: dict[str, float], name: str) -> Iterator[None]:
    t0 = time.perf_counter()
    try:
        yield
    finally:
        timers[name] += time.perf_counter() - t0


def check_resume(state: dict[str, Any], cfg: DictConfig) -> None:
    """Refuse to resume with a config that would change training.

    Args:
        state: the loaded checkpoint.
        cfg: the current config.

    Raises:
        CheckpointError: listing every differing key.
    """
    saved = ckpt_io.flatten(ckpt_io.parse_saved_config(state["config"], state["path"]))
    current = ckpt_io.flatten(OmegaConf.to_container(cfg, resolve=True))
    # Settings added to the schema after the run was written resume at their default (the
    # behaviour the run was trained with).
    defaults = ckpt_io.flatten(OmegaConf.to_container(OmegaConf.structured(Config)))
    for key, value in current.items():
        if key not in saved and key in defaults and value == defaults[key]:
            saved[key] = value
    diff = ckpt_io.config_differences(saved, current, ignore=RESUME_MUTABLE)
    if diff:
        raise ckpt_io.CheckpointError(
            f"cannot resume {state['path']}: the current config differs from the run's saved "
            "config in settings that change training: " + "; ".join(diff) + ". Resume with "
            "the run's own settings (its config.yaml), changing only: "
            + ", ".join(k.rstrip(".") for k in RESUME_MUTABLE)
        )
    done = int(state["state"]["iteration"])
    if int(cfg.train.num_iterations) < done:
        raise ckpt_io.CheckpointError(
            f"cannot resume {state['path']} with train.num_iterations={cfg.train.num_iterations}:"
            f" the run has already done {done} iterations; give at least {done} (the same "
            "number only finishes it: evaluation and summary), or more to extend it"
        )


def planned_env_steps(cfg: DictConfig) -> int:
    """Training environment steps the schedule will take (the progress bar's total)."""
    tr = cfg.train
    per_itr = tr.num_tasks_sample * (
        tr.num_steps_prior + tr.num_steps_posterior + tr.num_extra_rl_steps_posterior
    )
    return int(cfg.task.num_train_tasks * tr.num_initial_steps + tr.num_iterations * per_itr)


def meta_train(cfg: DictConfig) -> dict[str, Any]:
    """Meta-train an agent on ``cfg.task`` with ``cfg.algo`` (module docstring).

    Args:
        cfg: the composed config (see ``pearl_fluid.config.Config``).

    Returns:
        The summary (also written to ``summary.json``): final train/test returns,
        ``meta_test``, ``env_steps``, ``grad_steps``, ``wall_time_s``, ``run_dir`` and paths.

    Raises:
        ValueError: invalid config (before any work or write).
        CheckpointError: resume of a missing, foreign or mismatching checkpoint.
    """
    validate(cfg)
    run_dir = resolve_run_dir(cfg)
    if cfg.train.resume and not run_dir.is_dir():
        ckpt_io.resolve_checkpoint(run_dir, ckpt_io.LAST)  # raises: nothing to resume there
    lock = RunDirLock(run_dir).acquire()
    try:
        return _meta_train(cfg, run_dir)
    finally:
        lock.release()


def _meta_train(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    remove_stale_temporaries(run_dir)  # under the lock: no other writer is alive
    state = None
    checkpointed = (run_dir / "checkpoints" / ckpt_io.LAST).is_file()
    if cfg.train.resume and (checkpointed or not (run_dir / "metrics.csv").exists()):
        state = ckpt_io.load_checkpoint(ckpt_io.resolve_checkpoint(run_dir, ckpt_io.LAST))
        check_resume(state, cfg)
    elif cfg.train.resume:
        # Stopped before its first checkpoint: nothing learned can be restored, so the run
        # starts again; its earlier rows are kept beside the new ones, not overwritten.
        kept = run_dir / f"metrics.before-first-checkpoint.{int(time.time())}.csv"
        (run_dir / "metrics.csv").rename(kept)
        print(
            f"[pearl-fluid] {run_dir} has no checkpoint yet: starting it again ({kept.name} kept)"
        )
    elif (run_dir / "checkpoints").exists() or (run_dir / "metrics.csv").exists():
        hint = "" if checkpointed else " (it stopped before its first checkpoint)"
        raise ValueError(
            f"run directory {run_dir} already holds a run{hint}; continue it with "
            f"train.resume={run_dir} or choose another run_dir"
        )
    t_start = time.perf_counter()
    init_runtime(cfg, taichi=False)
    # Started first: the collector builds its run (and compiles its simulator) during phase 0.
    collector = OverlappedCollector(cfg) if cfg.train.overlap else None
    try:
        run = TrainingRun(cfg)
        if state is not None:
            run.restore(state)
            if collector is not None:
                collector.load_state_dict(state["collector"])
        return _train_loop(cfg, run_dir, run, state, collector, t_start)
    finally:
        if collector is not None:
            collector.close()


def _train_loop(
    cfg: DictConfig,
    run_dir: Path,
    run: TrainingRun,
    state: dict[str, Any] | None,
    collector: OverlappedCollector | None,
    t_start: float,
) -> dict[str, Any]:
    """Phases 0-4 and the final meta-test of a built (and possibly restored) run."""

    def save() -> None:
        run.save(run_dir, None if collector is None else collector.state_dict())

    c, tr = run.counters, cfg.train
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(to_yaml(cfg))
    wall_before = c.wall_time_s
    logger = RunLogger(
        run_dir,
        OmegaConf.to_container(cfg.logger, resolve=True),
        OmegaConf.to_container(cfg, resolve=True),
        total_steps=planned_env_steps(cfg),
        resume_iteration=c.iteration if state is not None else None,
        initial_steps=c.env_steps,
        run_id=c.run_id or None,
    )
    c.run_id = logger.run_id or ""
    print(
        f"[pearl-fluid] run dir {run_dir} | task {cfg.task.name or cfg.task._target_} "
        f"({len(run.train_tasks)} train / {len(run.test_tasks)} test tasks) | algo "
        f"{cfg.algo.name} | buffers {2 * run.rl_buffer.nbytes / 2**20:.1f} MiB"
        + (f" | resumed at iteration {c.iteration}" if state is not None else ""),
        flush=True,
    )
    try:
        # Phase 0: initial collection (and the field auto-encoder).
        if not c.initial_done:
            timers: dict[str, float] = defaultdict(float)
            with _timed(timers, "initial"):
                ae_metrics = run.initial_collection(logger)
            c.initial_done = True
            c.wall_time_s = wall_before + time.perf_counter() - t_start
            logger.log(
                {
                    "iteration": 0,
                    "env_steps": c.env_steps,
                    "grad_steps": 0,
                    "time/initial_s": timers["initial"],
                    **ae_metrics,
                }
            )
            save()
        if collector is not None:
            collector.start(run.adapter.state_dict())
        dropped_warned = 0
        last_saved = c.iteration  # resumed runs start from a checkpoint; fresh ones from phase 0
        for it in range(c.iteration, int(tr.num_iterations)):
            timers = defaultdict(float)
            sums: dict[str, float] = defaultdict(float)
            steps_before, grads_before = c.env_steps, c.grad_steps
            # Phase 1: collection on a sample of training tasks (distinct within an iteration).
            with _timed(timers, "collect"):
                if collector is None:
                    _, r_prior, r_post = run.collect_iteration(logger)
                else:
                    # The weights before this iteration's updates act for the next
                    # iteration's data, collected while the updates run.
                    weights = run.agent.acting_state()
                    if not collector.in_flight:  # the run's first iteration, or a resume
                        collector.request(weights, it)
                    got = collector.receive()
                    collector.request(weights, it)
                    ingest(run, got, logger)
                    r_prior, r_post = got.returns_prior, got.returns_posterior
            # Phase 2: gradient steps on meta-batches of tasks.
            with _timed(timers, "train"):
                for _ in range(int(tr.num_train_steps_per_itr)):
                    for k, v in run.train_step().items():
                        sums[k] += v
                    c.grad_steps += 1
            bad = sorted(k for k, v in sums.items() if not np.isfinite(v))
            if bad:
                # A non-finite loss poisons every network it reaches; the weights are not
                # saved, so the last checkpoint stays the last trustworthy state.
                raise FloatingPointError(
                    f"non-finite {', '.join(bad)} at iteration {it + 1}: training cannot go on "
                    f"(check algo.reward_scale and the learning rates); the last checkpoint in "
                    f"{run_dir / 'checkpoints'} (iteration {last_saved}) is intact"
                )
            n_upd = max(1, c.grad_steps - grads_before)
            row: dict[str, Any] = {
                "iteration": it + 1,
                "env_steps": c.env_steps,
                "grad_steps": c.grad_steps,
                **{k: v / n_upd for k, v in sums.items()},
                "collect/return_prior": np.mean(r_prior) if r_prior else None,
                "collect/return_posterior": np.mean(r_post) if r_post else None,
            }
            collect_s = timers["collect"]
            if collector is not None:
                # time/collect_s is then the learner's wait for the data (and their storing).
                row["collect/policy_iteration"] = got.policy_iteration
                row["time/collector_busy_s"] = collect_s = got.busy_s
            # Phase 3: evaluation with the meta-test protocol (isolated random state).
            if (it + 1) % tr.eval_every == 0 or it + 1 == tr.num_iterations:
                with _timed(timers, "eval"):
                    # Train and held-out tasks in one batched call (they share num_envs).
                    # A family may have fewer tasks than asked for: split by what was taken.
                    train = run.train_tasks[: int(tr.num_eval_train_tasks)]
                    tasks = train + run.test_tasks[: int(tr.num_eval_test_tasks)]
                    k_train = len(train)
                    if tasks:
                        res = run.evaluate(tasks, int(cfg.seed) * 100_003 + it, "train+test")
                        returns = np.asarray(res["returns"])
                        for split, part in (
                            ("train", returns[:k_train]),
                            ("test", returns[k_train:]),
                        ):
                            if len(part):
                                s = summarize_returns(part, int(tr.num_exp_traj_eval))
                                row[f"eval/{split}_return_prior"] = s["return_prior"]
                                row[f"eval/{split}_return_posterior"] = s["return_posterior"]
            c.iteration = it + 1
            if c.dropped_particles > dropped_warned:
                # A full pool silently thins (or kills) the jet: say so, with the knob.
                warnings.warn(
                    f"{c.dropped_particles} particle emissions were dropped so far: the particle "
                    "pool is too small for the jet; raise sim.solver.max_particles",
                    RuntimeWarning,
                    stacklevel=1,
                )
                dropped_warned = c.dropped_particles
            c.wall_time_s = wall_before + time.perf_counter() - t_start
            total = sum(timers.values())
            row.update(
                {
                    "eval_env_steps": c.eval_env_steps,
                    "nonfinite": c.nonfinite,
                    "ball_exits": c.ball_exits,
                    "dropped_particles": c.dropped_particles,
                    **{f"time/{k}_s": v for k, v in timers.items()},
                    "time/iteration_s": total,
                    "time/total_s": c.wall_time_s,
                    "rate/env_steps_per_s": (c.env_steps - steps_before) / max(collect_s, 1e-9),
                    "rate/grad_steps_per_s": (c.grad_steps - grads_before)
                    / max(timers["train"], 1e-9),
                }
            )
            logger.log(row)
            postfix = {"itr": c.iteration}
            if row.get("eval/test_return_posterior") is not None:
                postfix["test_R"] = row["eval/test_return_posterior"]
            logger.advance(0, postfix)
            # Phase 4: checkpoint (atomic), so a kill loses at most the iterations since.
            if c.iteration % tr.checkpoint_every == 0 or c.iteration == tr.num_iterations:
                save()
                last_saved = c.iteration
        if collector is not None:
            collector.close()  # the collection in flight is dropped; its request is saved
        summary = _finish(run, run_dir, logger, t_start, wall_before)
    finally:
        logger.close()
        run.env.close()
    return summary


def _finish(
    run: TrainingRun, run_dir: Path, logger: RunLogger, t_start: float, wall_before: float
) -> dict[str, Any]:
    """Final meta-test on held-out tasks, plots, video, summary.json."""
    cfg, c = run.cfg, run.counters
    mt = cfg.meta_test
    n_test = int(mt.num_tasks or cfg.task.num_test_tasks)
    test_tasks = run.family.sample(n_test, "test", int(cfg.task.test_seed))
    num_exp = (
        mt.num_exp_traj_eval if mt.num_exp_traj_eval is not None else cfg.train.num_exp_traj_eval
    )
    seed = int(cfg.seed) * 100_003 + 99_991
    train_tasks = run.train_tasks[: max(1, int(cfg.train.num_eval_train_tasks))]
    # Held-out tasks first (the video films the first one), train tasks in the same batch.
    both = run.evaluate(
        test_tasks + train_tasks,
        seed,
        "test",
        num_episodes=int(mt.num_episodes),
        num_exp_traj_eval=int(num_exp),
        deterministic=bool(mt.deterministic),
        render=bool(cfg.logger.video),
    )
    frames = both.pop("frames")
    returns = np.asarray(both["returns"])
    final = {
        **both,
        **summarize_returns(returns[:n_test], int(num_exp)),
        "returns": returns[:n_test].tolist(),
        "lengths": both["lengths"][:n_test],
        "exited": both["exited"][:n_test],
        "metrics": {key: value[:n_test] for key, value in both["metrics"].items()},
        "env_steps": int(both["env_steps"] * n_test / len(returns)),
    }
    final["protocol"] = final["protocol"].replace(
        f"{len(returns)} test tasks", f"{n_test} test tasks"
    )
    train_eval = summarize_returns(returns[n_test:], int(num_exp))
    paths: dict[str, str] = {"metrics_csv": str(logger.csv_path)}
    paths["meta_test_tasks_csv"] = str(
        write_task_rows(run_dir / "meta_test_tasks.csv", test_tasks, final["returns"])
    )
    if cfg.logger.plots:
        title = f"{cfg.task.name or cfg.task._target_}: {cfg.algo.name}"
        paths["learning_curve_png"] = str(
            learning_curve(logger.rows, run_dir / "learning_curve.png", title)
        )
        paths["adaptation_png"] = str(
            adaptation_curve({cfg.algo.name: final}, run_dir / "adaptation.png", title)
        )
    if frames:
        paths["video_mp4"] = str(
            write_video(run_dir / "eval_episode.mp4", frames, int(cfg.logger.video_fps))
        )
    c.wall_time_s = wall_before + time.perf_counter() - t_start
    final_meta_test = {k: v for k, v in final.items() if k != "returns"}
    summary = {
        "algo": cfg.algo.name,
        "task": cfg.task.name or cfg.task._target_,
        "seed": int(cfg.seed),
        "iterations": c.iteration,
        "final_train_return": train_eval["return_posterior"],
        "final_test_return": final["return_posterior"],
        "final_test_return_prior": final["return_prior"],
        "meta_test": final_meta_test,
        "env_steps": c.env_steps,
        "eval_env_steps": c.eval_env_steps,
        "grad_steps": c.grad_steps,
        "nonfinite": c.nonfinite,
        "ball_exits": c.ball_exits,
        "dropped_particles": c.dropped_particles,
        "wall_time_s": c.wall_time_s,
        "run_dir": str(run_dir),
        "wandb_dir": str(logger.wandb_dir) if logger.wandb_dir else None,
        **paths,
    }
    logger.summary(summary)
    write_json(run_dir / "meta_test.json", final_meta_test)
    return summary
