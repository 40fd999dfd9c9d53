"""State of one meta-training run and its phases' building blocks (collection, a gradient
step, evaluation, checkpoint payloads), used by :func:`pearl_fluid.train.meta_train.meta_train`.

:class:`TrainingRun` holds the task family and task sets, the batched env, the observation
adapter, the agent, PEARL's two buffers (RL and encoder), the run's NumPy generator and the
:class:`Counters`. Every random draw of training goes through that generator or the agent's own
torch generator, both saved in checkpoints, which is what makes a resume exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig

from pearl_fluid.config import to_yaml
from pearl_fluid.envs.vector import can_render
from pearl_fluid.train import checkpoint as ck_io
from pearl_fluid.train.evaluation import evaluate_adaptation, horizon_of
from pearl_fluid.train.factories import (
    make_adapter,
    make_agent,
    make_buffers,
    make_family,
    oracle_matrix,
    sample_tasks,
)
from pearl_fluid.train.logging import RunLogger
from pearl_fluid.train.rollout import Trajectory, infer_z, run_episodes


@dataclass
class Counters:
    """Progress of a run (saved in checkpoints)."""

    iteration: int = 0  # finished iterations
    env_steps: int = 0  # training environment steps (collection, incl. initial)
    eval_env_steps: int = 0  # environment steps spent on evaluation
    grad_steps: int = 0  # gradient steps of the agent
    nonfinite: int = 0  # trajectories whose simulation went non-finite
    ball_exits: int = 0  # trajectories that ended with the ball out of the box (BallLift)
    dropped_particles: int = 0  # emissions lost to full particle pools while collecting
    initial_done: bool = False  # phase 0 finished
    wall_time_s: float = 0.0  # seconds of wall time over all sessions of this run
    run_id: str = ""  # wandb run id (kept across resumes)


class TrainingRun:
    """Everything one meta-training run holds (built by :func:`meta_train`)."""

    def __init__(self, cfg: DictConfig, rl_buffer: bool = True) -> None:
        """Build the run of ``cfg``; ``rl_buffer=False`` leaves out the RL buffer (the
        collector process of ``train.overlap`` stores nothing but its encoder context)."""
        self.cfg = cfg
        self.family = make_family(cfg)
        self.train_tasks, self.test_tasks = sample_tasks(cfg, self.family)
        self.horizon = horizon_of(cfg, self.family)
        num_envs = int(cfg.train.num_envs or cfg.train.num_tasks_sample)
        first = [self.train_tasks[i % len(self.train_tasks)] for i in range(num_envs)]
        self.env = self.family.make_vector_env(first)
        self.adapter = make_adapter(cfg, self.family, self.env.single_observation_space)
        self.action_dim = int(np.prod(self.env.single_action_space.shape))
        self.agent = make_agent(cfg, self.adapter.dim, self.action_dim)
        self.rl_buffer, self.enc_buffer = make_buffers(
            cfg, len(self.train_tasks), self.adapter.dim, self.action_dim, with_rl=rl_buffer
        )
        self.generator = np.random.default_rng(int(cfg.seed))
        self.counters = Counters()
        self.use_z = self.agent.latent_dim > 0
        self.use_next = bool(cfg.encoder.use_next_obs_in_context)

    def oracle(self, task_ids: Sequence[int]) -> np.ndarray | None:
        """Oracle features (E, P) of training tasks (sac_oracle only), padded to num_envs."""
        if not self.cfg.algo.oracle:
            return None
        ids = list(task_ids) + [task_ids[-1]] * (self.env.num_envs - len(task_ids))
        return oracle_matrix(self.family, [self.train_tasks[i] for i in ids])

    def posterior_z(self, task_ids: Sequence[int], n_envs: int) -> Any:
        """z per env from the posterior of each task's encoder-buffer context (prior if empty)."""
        contexts: list[np.ndarray | None] = [None] * n_envs
        have = [i for i, t in enumerate(task_ids) if self.enc_buffer.size(t) > 0]
        if have:
            ctx = self.enc_buffer.sample_context(
                [task_ids[i] for i in have],
                int(self.cfg.train.embedding_batch_size),
                self.generator,
                include_next_obs=self.use_next,
            ).numpy()
            for j, i in enumerate(have):
                contexts[i] = ctx[j]
        return infer_z(self.agent, contexts)

    def collect(
        self,
        task_ids: Sequence[int],
        num_steps: int,
        update_posterior: bool,
        add_to_enc_buffer: bool,
        logger: RunLogger | None,
        random_actions: bool = False,
        keep_fields: bool = False,
        sink: Callable[[int, Trajectory, bool], None] | None = None,
    ) -> tuple[list[tuple[int, Trajectory]], list[float]]:
        """Collect ``num_steps`` transitions on each task (chunks of ``num_envs`` tasks).

        Args:
            task_ids: training-task indices.
            num_steps: steps per task (whole trajectories, the last one cut to fit).
            update_posterior: re-infer z from the encoder buffer every ``update_post_train``
                trajectories (else z ~ prior throughout); the first trajectories use the prior
                unless ``train.posterior_from_start``.
            add_to_enc_buffer: also store the data in the encoder buffer.
            logger: progress bar sink.
            random_actions: uniform random actions (auto-encoder warm-up).
            keep_fields: return trajectories with their raw fields and do NOT store them
                (the caller stores them once the auto-encoder is trained).
            sink: called as ``sink(task, trajectory, add_to_enc_buffer)`` for each finished
                trajectory instead of :meth:`store` (the collector process of
                ``train.overlap`` records them for the learner).

        Returns:
            (kept (task id, trajectory) pairs when ``keep_fields``, returns of all trajectories).
        """
        if num_steps <= 0:
            return [], []
        n = self.env.num_envs
        store = self.store if sink is None else sink
        every = int(self.cfg.train.update_post_train)
        kept: list[tuple[int, Trajectory]] = []
        returns: list[float] = []
        for start in range(0, len(task_ids), n):
            ids = list(task_ids[start : start + n])
            m = len(ids)
            for i, t in enumerate(ids):
                self.env.set_task(i, self.train_tasks[t])
            oracle = self.oracle(ids)
            remaining = np.array([num_steps] * m + [0] * (n - m))
            z = None
            if self.use_z:
                from_start = update_posterior and self.cfg.train.posterior_from_start
                z = self.posterior_z(ids, n) if from_start else infer_z(self.agent, [None] * n)
            n_traj = 0
            while remaining.any():
                if self.use_z and n_traj > 0:
                    if update_posterior and n_traj % every == 0:
                        z = self.posterior_z(ids, n)
                    elif not update_posterior:
                        z = infer_z(self.agent, [None] * n)  # fresh prior sample per trajectory
                trajs = run_episodes(
                    self.env,
                    self.agent,
                    self.adapter,
                    z,
                    max_steps=np.minimum(remaining, self.horizon),
                    seeds=self.generator.integers(0, 2**31 - 1, size=n),
                    oracle=oracle,
                    random_actions=self.generator if random_actions else None,
                    keep_fields=keep_fields,
                )
                steps = 0
                for i in range(m):
                    tr = trajs[i]
                    if len(tr) == 0:
                        continue
                    remaining[i] -= len(tr)
                    steps += len(tr)
                    returns.append(tr.ret)
                    self.counters.nonfinite += int(tr.nonfinite)
                    self.counters.ball_exits += int(tr.ball_left_box)
                    self.counters.dropped_particles += int(tr.dropped_particles)
                    if keep_fields:
                        kept.append((ids[i], tr))
                    else:
                        store(ids[i], tr, add_to_enc_buffer)
                n_traj += 1
                self.counters.env_steps += steps
                if logger is not None:
                    logger.advance(steps, {"itr": self.counters.iteration})
        return kept, returns

    def collect_iteration(
        self,
        logger: RunLogger | None,
        sink: Callable[[int, Trajectory, bool], None] | None = None,
    ) -> tuple[list[int], list[float], list[float]]:
        """Phase 1 of an iteration: draw ``num_tasks_sample`` training tasks, clear their
        encoder buffers, then the prior, posterior and extra-RL collections.

        Args:
            logger: progress bar sink.
            sink: see :meth:`collect` (``None`` = store into this run's buffers).

        Returns:
            (the task ids collected on, returns of the prior-z trajectories, returns of the
            posterior-z trajectories).
        """
        tr = self.cfg.train
        n_tasks, k = len(self.train_tasks), int(tr.num_tasks_sample)
        ids = self.generator.choice(n_tasks, k, replace=k > n_tasks).tolist()
        ids = list(dict.fromkeys(ids))  # a task drawn twice is collected once
        for t in ids:
            self.enc_buffer.clear(t)
        _, r_prior = self.collect(ids, int(tr.num_steps_prior), False, True, logger, sink=sink)
        _, r_post = self.collect(ids, int(tr.num_steps_posterior), True, True, logger, sink=sink)
        _, r_extra = self.collect(
            ids, int(tr.num_extra_rl_steps_posterior), True, False, logger, sink=sink
        )
        return ids, r_prior, r_post + r_extra

    def store(self, task: int, tr: Trajectory, add_to_enc_buffer: bool) -> None:
        """Add a trajectory to the RL buffer (and the encoder buffer) of ``task``."""
        data = (tr.obs, tr.actions, tr.rewards, tr.next_obs, tr.terminals)
        self.rl_buffer.add(task, *data)
        if add_to_enc_buffer:
            self.enc_buffer.add(task, *data)

    def initial_collection(self, logger: RunLogger | None) -> dict[str, float]:
        """Phase 0 (see the module docstring). Returns auto-encoder metrics, if trained."""
        cfg = self.cfg
        ids = list(range(len(self.train_tasks)))
        steps = int(cfg.train.num_initial_steps)
        metrics: dict[str, float] = {}
        if self.adapter.needs_ae:
            per_task = min(steps, max(1, math.ceil(cfg.ae.max_fields / len(ids))))
            kept, _ = self.collect(
                ids, per_task, False, True, logger, random_actions=True, keep_fields=True
            )
            fields = np.concatenate([tr.fields for _, tr in kept]).astype(np.float32)
            if len(fields) > cfg.ae.max_fields:
                pick = self.generator.choice(len(fields), int(cfg.ae.max_fields), replace=False)
                fields = fields[np.sort(pick)]
            metrics = self.adapter.fit(fields, self.generator)
            for task, tr in kept:
                orc = self.oracle([task])
                tr.encode(self.adapter, None if orc is None else orc[0])
                self.store(task, tr, add_to_enc_buffer=True)
            steps -= per_task
        self.collect(ids, steps, False, True, logger)
        return metrics

    def train_step(self) -> dict[str, float]:
        """One gradient step on a meta-batch of training tasks (oyster: with replacement); with
        ``algo.n_step > 1`` the RL batch holds n-step returns (the context stays one-step)."""
        cfg = self.cfg.train
        ids = self.generator.integers(0, len(self.train_tasks), size=int(cfg.meta_batch)).tolist()
        device = self.agent.device
        a = self.agent.cfg
        batch = self.rl_buffer.sample(
            ids, int(cfg.batch_size), self.generator, device, n_step=a.n_step, discount=a.discount
        )
        context = None
        if self.use_z:
            context = self.enc_buffer.sample_context(
                ids,
                int(cfg.embedding_batch_size),
                self.generator,
                device=device,
                include_next_obs=self.use_next,
            )
        return self.agent.update(batch, context)

    def evaluate(self, tasks: Sequence[Any], seed: int, split: str, **kw: Any) -> dict[str, Any]:
        """The meta-test protocol on ``tasks`` (isolated random state).

        ``render=True`` keeps the frames of the filmed trajectory; on a family whose env cannot
        render (no ``render()``, or one that returns no frame) the frames stay empty and a
        one-line note says the video is skipped.
        """
        tr = self.cfg.train
        render = bool(kw.pop("render", False))
        if render and not can_render(self.env):
            render = False
            self._note_no_video("its env has no render()")
        res = evaluate_adaptation(
            self.env,
            self.agent,
            self.adapter,
            self.family,
            tasks,
            num_episodes=int(kw.pop("num_episodes", tr.num_eval_episodes)),
            num_exp_traj_eval=int(kw.pop("num_exp_traj_eval", tr.num_exp_traj_eval)),
            horizon=self.horizon,
            seed=seed,
            oracle=bool(self.cfg.algo.oracle),
            split=split,
            render=render,
            **kw,
        )
        if res["frames"] and not all(isinstance(f, np.ndarray) for f in res["frames"]):
            res["frames"] = []
            self._note_no_video("its env's render() returned no frame")
        self.counters.eval_env_steps += res["env_steps"]
        self.counters.nonfinite += res["nonfinite"]
        self.counters.ball_exits += res["ball_exits"]
        return res

    def _note_no_video(self, why: str) -> None:
        name = self.cfg.task.name or self.cfg.task._target_
        print(f"[pearl-fluid] no evaluation video: task family {name} {why}", flush=True)

    # ------------------------------------------------------------------------- checkpoints
    def payload(self, full: bool, collector: dict[str, Any] | None = None) -> dict[str, Any]:
        """Checkpoint content; ``full`` adds buffers and RNG (for resume), and ``collector``
        the state of the collector process (``train.overlap``)."""
        out: dict[str, Any] = {
            "kind": "full" if full else "agent",
            "config": to_yaml(self.cfg),
            "state": asdict(self.counters),
            "agent": self.agent.state_dict(),
            "adapter": self.adapter.state_dict(),
        }
        if full:
            out["rl_buffer"] = self.rl_buffer.state_dict()
            out["enc_buffer"] = self.enc_buffer.state_dict()
            out["rng"] = ck_io.rng_state(self.generator)
            if collector is not None:
                out["collector"] = collector
        return out

    def save(self, run_dir: Path, collector: dict[str, Any] | None = None) -> None:
        """Write ``checkpoints/last.pt`` (full, with ``collector`` when given) and
        ``checkpoints/agent.pt`` atomically."""
        ck_io.save_checkpoint(run_dir / "checkpoints" / ck_io.LAST, self.payload(True, collector))
        ck_io.save_checkpoint(run_dir / "checkpoints" / ck_io.AGENT, self.payload(False))

    def restore(self, state: dict[str, Any]) -> None:
        """Load a full checkpoint into this run."""
        if state.get("kind") != "full":
            raise ck_io.CheckpointError(
                f"{state['path']} holds only the agent (kind={state.get('kind')!r}); "
                "resume needs checkpoints/last.pt"
            )
        self.agent.load_state_dict(state["agent"])
        self.adapter.load_state_dict(state["adapter"])
        self.rl_buffer.load_state_dict(state["rl_buffer"])
        self.enc_buffer.load_state_dict(state["enc_buffer"])
        self.generator = ck_io.restore_rng(state["rng"])
        self.counters = Counters(**state["state"])
