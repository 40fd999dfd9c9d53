"""Batched rollouts: one trajectory per environment of a ``BatchedEnv``, in lock-step.

:func:`run_episodes` is the only place that steps environments. Each env runs one episode
(until terminated, truncated, or its own step budget), all envs in one batched ``step`` call per
control step, with one z per env held fixed for the whole trajectory (PEARL samples z per
trajectory). An env that finishes early is reset and stepped along with the others, its extra
data discarded, because a ``BatchedEnv`` steps every env at once and has no autoreset.

:func:`adapt` is PEARL's online adaptation protocol (meta-test, and evaluation during
meta-training): on each task, each of the first ``num_exp_traj_eval`` trajectories uses a fresh
z drawn from the prior (as oyster, which resamples z after every trajectory); after that, before
every trajectory, z is drawn from the posterior inferred from *all* the context collected on
that task so far. No gradient step is taken.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from pearl_fluid.algos.pearl import PEARLAgent
from pearl_fluid.envs.vector import BatchedEnv
from pearl_fluid.train.obs_adapter import ObsAdapter


@dataclass
class Trajectory:
    """One episode of one env (T steps), observations already adapted.

    Attributes:
        obs: (T, D) float32 adapted observations.
        actions: (T, A) float32 actions in [-1, 1].
        rewards: (T,) float32.
        next_obs: (T, D) float32.
        terminals: (T,) bool, True only where the env *terminated* (not truncated).
        fields: (T, C, H, W) float16 raw fields when requested (auto-encoder training).
        raw_obs: T raw observations (and ``raw_next_obs``) while the adapter cannot encode
            yet (before the auto-encoder is trained); ``obs`` is then (T, 0) until
            :meth:`encode` fills it.
        nonfinite: the simulation went non-finite during the episode.
        ball_left_box: the episode ended because the ball left the box (BallLift's open
            sides; ``info["ball_left_box"]``).
        dropped_particles: emissions the env's particle pool could not take during the
            episode (``info["dropped_particles"]``; 0 for envs without a pool).
        metrics: sums over the episode's steps of the env's ``episode_metrics`` info entries
            (e.g. BallLift's steps within 5 cm of the target); empty when it has none.
        frames: rendered RGB frames (T+1, H, W, 3) when rendering, else empty.
    """

    obs: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_obs: np.ndarray
    terminals: np.ndarray
    fields: np.ndarray | None = None
    raw_obs: list[Any] | None = None
    raw_next_obs: list[Any] | None = None
    nonfinite: bool = False
    ball_left_box: bool = False
    dropped_particles: int = 0
    metrics: dict[str, float] = field(default_factory=dict)
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def ret(self) -> float:
        """Undiscounted return (sum of rewards)."""
        return float(self.rewards.sum())

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    def encode(self, adapter: ObsAdapter, oracle: np.ndarray | None = None) -> None:
        """Fill ``obs``/``next_obs`` from the raw observations with a now-trained adapter.

        Args:
            adapter: the observation adapter.
            oracle: (P,) oracle features of this trajectory's task, or None.
        """
        if self.raw_obs is None:
            return
        steps = len(self)
        orc = None if oracle is None else np.repeat(np.asarray(oracle)[None], steps, axis=0)
        self.obs = adapter(_stack(self.raw_obs), orc) if steps else self.obs
        self.next_obs = adapter(_stack(self.raw_next_obs), orc) if steps else self.next_obs
        self.raw_obs = self.raw_next_obs = None

    def context(self, use_next_obs: bool) -> np.ndarray:
        """Context rows (T, D + A + 1 [+ D]), buffer order ``[obs, action, reward(, s')]``."""
        parts = [self.obs, self.actions, self.rewards[:, None]]
        if use_next_obs:
            parts.append(self.next_obs)
        return np.concatenate(parts, axis=1).astype(np.float32)


def _take(obs: Any, i: int) -> Any:
    """Copy of env ``i``'s observation (a copy: the batch arrays are reused on resets)."""
    if isinstance(obs, dict):
        return {k: np.array(v[i]) for k, v in obs.items()}
    return np.array(obs[i])


def _stack(items: Sequence[Any]) -> Any:
    if isinstance(items[0], dict):
        return {k: np.stack([it[k] for it in items]) for k in items[0]}
    return np.stack(items)


def _put(obs: Any, i: int, value: Any) -> None:
    if isinstance(obs, dict):
        for k in obs:
            obs[k][i] = value[k]
    else:
        obs[i] = value


def run_episodes(
    env: BatchedEnv,
    agent: PEARLAgent | None,
    adapter: ObsAdapter,
    z: torch.Tensor | None,
    max_steps: Sequence[int],
    seeds: Sequence[int],
    oracle: np.ndarray | None = None,
    deterministic: bool = False,
    random_actions: np.random.Generator | None = None,
    keep_fields: bool = False,
    render_env: int | None = None,
) -> list[Trajectory]:
    """Run one episode in each env of ``env`` (all in lock-step) and return the trajectories.

    Args:
        env: the batched env; its envs must already hold their tasks (``set_task``).
        agent: the learner (None only with ``random_actions``).
        adapter: observation adapter (agent-side observation).
        z: (E, L) latent per env, or None for agents without context.
        max_steps: per-env step budget of this episode (0 = env sits this one out).
        seeds: per-env reset seeds.
        oracle: (E, P) oracle features appended by the adapter (sac_oracle).
        deterministic: mean policy actions (evaluation).
        random_actions: draw uniform actions in [-1, 1] from this generator instead of the
            policy (initial field collection before the auto-encoder exists).
        keep_fields: also return the raw ``"field"`` observations (Dict spaces).
        render_env: index of an env whose frames are rendered every step.

    Returns:
        E trajectories (empty ones for envs with a budget of 0).
    """
    n = env.num_envs
    budget = np.asarray(max_steps, dtype=np.int64)
    if budget.shape != (n,):
        raise ValueError(f"max_steps must have {n} entries, got {budget.shape}")
    encode = not adapter.needs_ae
    obs, _ = env.reset(seed=[int(s) for s in seeds])
    cur = adapter(obs, oracle) if encode else None
    bufs: list[dict[str, list]] = [
        {k: [] for k in ("obs", "actions", "rewards", "next_obs", "terminals", "fields", "raw")}
        for _ in range(n)
    ]
    active = budget > 0
    nonfinite = np.zeros(n, dtype=bool)
    left_box = np.zeros(n, dtype=bool)
    dropped = np.zeros(n, dtype=np.int64)  # cumulative per episode, as the env reports it
    metric_keys = tuple(getattr(env, "episode_metrics", ()))
    sums = np.zeros((n, len(metric_keys)))
    frames: list[np.ndarray] = []
    if render_env is not None and active[render_env]:
        frames.append(env.render(render_env))
    action_dim = int(np.prod(env.single_action_space.shape))
    t = 0
    while active.any():
        if random_actions is not None:
            actions = random_actions.uniform(-1.0, 1.0, size=(n, action_dim)).astype(np.float32)
        else:
            actions = agent.act(cur, z, deterministic=deterministic)
        next_obs, rewards, terminated, truncated, infos = env.step(actions)
        nxt = adapter(next_obs, oracle) if encode else None
        t += 1
        for i in np.flatnonzero(active):
            b = bufs[i]
            if encode:
                b["obs"].append(cur[i])
                b["next_obs"].append(nxt[i])
            else:
                b["raw"].append((_take(obs, i), _take(next_obs, i)))
            if keep_fields:
                b["fields"].append(np.asarray(obs["field"][i], dtype=np.float16))
            b["actions"].append(actions[i])
            b["rewards"].append(rewards[i])
            b["terminals"].append(bool(terminated[i]))
            nonfinite[i] |= bool(infos[i].get("nonfinite", False))
            left_box[i] |= bool(infos[i].get("ball_left_box", False))
            dropped[i] = max(dropped[i], int(infos[i].get("dropped_particles", 0)))
            for j, key in enumerate(metric_keys):
                sums[i, j] += float(infos[i][key])
        if render_env is not None and active[render_env]:
            frames.append(env.render(render_env))
        done = terminated | truncated | (t >= budget)
        active = active & ~done
        if active.any():
            # Keep finished envs steppable (no autoreset); their data are discarded.
            for i in np.flatnonzero(terminated | truncated):
                o, _ = env.reset_env(int(i), seed=int(seeds[i]))
                _put(next_obs, int(i), o)
            if encode:
                nxt = adapter(next_obs, oracle)
        obs, cur = next_obs, nxt
    out = []
    width = adapter.dim if encode else 0  # raw observations are encoded later
    for i, b in enumerate(bufs):
        steps = len(b["rewards"])
        out.append(
            Trajectory(
                obs=np.asarray(b["obs"], dtype=np.float32).reshape(steps, width),
                actions=np.asarray(b["actions"], dtype=np.float32).reshape(steps, action_dim),
                rewards=np.asarray(b["rewards"], dtype=np.float32).reshape(steps),
                next_obs=np.asarray(b["next_obs"], dtype=np.float32).reshape(steps, width),
                terminals=np.asarray(b["terminals"], dtype=bool).reshape(steps),
                fields=np.asarray(b["fields"]) if keep_fields and steps else None,
                raw_obs=None if encode else [r[0] for r in b["raw"]],
                raw_next_obs=None if encode else [r[1] for r in b["raw"]],
                nonfinite=bool(nonfinite[i]),
                ball_left_box=bool(left_box[i]),
                dropped_particles=int(dropped[i]),
                metrics={key: float(sums[i, j]) for j, key in enumerate(metric_keys)},
                frames=frames if i == render_env else [],
            )
        )
    return out


def infer_z(
    agent: PEARLAgent, contexts: Sequence[np.ndarray | None], deterministic: bool = False
) -> torch.Tensor:
    """Sample z per task from the posterior of its context (the prior where it has none).

    Args:
        agent: the learner (latent_dim > 0).
        contexts: per task, (N_i, C) context rows or None / empty.
        deterministic: take the posterior mean.

    Returns:
        (T, L) latents.
    """
    prior = agent.prior(len(contexts))
    means, variances = prior.mean.clone(), prior.var.clone()
    # Full-covariance posteriors (encoder precision_rank > 0) also carry a square root of the
    # covariance; the prior's is diag(sqrt(var)).
    scales = torch.diag_embed(prior.var.sqrt()) if agent.cfg.encoder_precision_rank else None
    lengths = {len(c) for c in contexts if c is not None and len(c)}
    have = [i for i, c in enumerate(contexts) if c is not None and len(c)]
    if len(lengths) == 1:  # same length: one batched encoder call
        groups = [(have, np.stack([contexts[i] for i in have]))]
    else:
        groups = [([i], contexts[i][None]) for i in have]
    for rows, ctx in groups:
        post = agent.infer_posterior(torch.from_numpy(ctx))
        means[rows], variances[rows] = post.mean, post.var
        if scales is not None:
            scales[rows] = post.scale
    posterior = type(prior)(means, variances, scales)
    return agent.sample_z(posterior, deterministic=deterministic)


@dataclass
class AdaptationResult:
    """Returns of PEARL's online adaptation protocol.

    Attributes:
        returns: (num_tasks, K) return of trajectory k on each task.
        nonfinite: number of trajectories whose simulation went non-finite.
        ball_exits: number of trajectories that ended with the ball out of the box.
        env_steps: environment steps taken.
        frames: frames of the rendered trajectory (if any).
        lengths: (num_tasks, K) steps each trajectory lasted.
        exited: (num_tasks, K) the trajectory ended with the ball out of the box.
        metrics: per ``env.episode_metrics`` entry, its (num_tasks, K) sums over each
            trajectory's steps.
    """

    returns: np.ndarray
    nonfinite: int
    env_steps: int
    frames: list[np.ndarray]
    ball_exits: int = 0
    lengths: np.ndarray | None = None
    exited: np.ndarray | None = None
    metrics: dict[str, np.ndarray] = field(default_factory=dict)


def adapt(
    env: BatchedEnv,
    agent: PEARLAgent,
    adapter: ObsAdapter,
    tasks: Sequence[Any],
    num_episodes: int,
    num_exp_traj_eval: int,
    horizon: int,
    generator: np.random.Generator,
    oracle_fn: Callable[[Sequence[Any]], np.ndarray] | None = None,
    deterministic: bool = True,
    render_first: bool = False,
) -> AdaptationResult:
    """PEARL's online adaptation on ``tasks`` (module docstring), in chunks of ``num_envs``.

    Args:
        env: batched env (its tasks are overwritten).
        agent: the learner.
        adapter: observation adapter.
        tasks: the tasks to adapt to.
        num_episodes: K trajectories per task.
        num_exp_traj_eval: trajectories with a fresh prior z each before inference starts.
        horizon: steps per trajectory.
        generator: NumPy generator for the reset seeds.
        oracle_fn: tasks -> (T, P) oracle features (sac_oracle), else None.
        deterministic: mean policy actions.
        render_first: render the last trajectory of the first task.

    Returns:
        The returns (num_tasks, K) and counters.
    """
    use_z = agent.latent_dim > 0
    use_next = bool(agent.cfg.use_next_obs_in_context)
    returns = np.zeros((len(tasks), num_episodes), dtype=np.float64)
    lengths = np.zeros((len(tasks), num_episodes), dtype=np.int64)
    exited = np.zeros((len(tasks), num_episodes), dtype=bool)
    metrics = {
        key: np.zeros((len(tasks), num_episodes)) for key in getattr(env, "episode_metrics", ())
    }
    nonfinite = steps = exits = 0
    frames: list[np.ndarray] = []
    n = env.num_envs
    for start in range(0, len(tasks), n):
        chunk = list(tasks[start : start + n])
        m = len(chunk)
        for i, task in enumerate(chunk):
            env.set_task(i, task)
        oracle = None
        if oracle_fn is not None:
            oracle = oracle_fn(chunk + [chunk[-1]] * (n - m))
        contexts: list[np.ndarray | None] = [None] * n
        z = None
        for k in range(num_episodes):
            if use_z:
                # A fresh prior z for every exploration trajectory (oyster resamples z after each
                # trajectory): with one shared z the deterministic policy would repeat the same
                # path and the extra exploration trajectories would add no information.
                z = infer_z(agent, contexts if k >= num_exp_traj_eval else [None] * n)
            render = 0 if (render_first and start == 0 and k == num_episodes - 1) else None
            trajs = run_episodes(
                env,
                agent,
                adapter,
                z,
                max_steps=[horizon] * m + [0] * (n - m),
                seeds=generator.integers(0, 2**31 - 1, size=n),
                oracle=oracle,
                deterministic=deterministic,
                render_env=render,
            )
            for i in range(m):
                tr = trajs[i]
                returns[start + i, k] = tr.ret
                lengths[start + i, k] = len(tr)
                exited[start + i, k] = tr.ball_left_box
                for key, total in tr.metrics.items():
                    metrics[key][start + i, k] = total
                nonfinite += int(tr.nonfinite)
                exits += int(tr.ball_left_box)
                steps += len(tr)
                rows = tr.context(use_next)
                contexts[i] = rows if contexts[i] is None else np.concatenate([contexts[i], rows])
            if render is not None:
                frames = trajs[0].frames
    return AdaptationResult(
        returns=returns,
        nonfinite=nonfinite,
        env_steps=steps,
        frames=frames,
        ball_exits=exits,
        lengths=lengths,
        exited=exited,
        metrics=metrics,
    )
