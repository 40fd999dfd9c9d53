"""What PEARL's posterior knows on ``point_goal``: a diagnostic of a trained checkpoint.

Runs PEARL's online adaptation protocol (``pearl_fluid.train.rollout``: trajectory 1 with
z ~ prior, then z from the posterior of all context so far, deterministic actions) on the
training and held-out goals of a checkpoint, records the posterior after every trajectory, and
prints, for k = 1..K trajectories of context:

- the return of trajectory k (z sampled, PEARL's protocol) and, in a second pass, with z set to
  the posterior *mean* (a diagnostic protocol: if it scores much better, z samples are noisy);
- the mean posterior variance and the mean distance between sampled z and the mean;
- a linear probe goal ~ posterior mean (fitted on the training goals, R^2 on held-out goals),
  and the probe's mean angular error (rad): how much of the goal the posterior encodes;
- where trajectory K ends against the goal (m), and a nonlinear (MLP) probe of the goal from
  the posterior mean that picks z for trajectory K: does z hold the goal and the policy miss
  it, or does z not hold it;
- the first trajectory's spread: the angle of the prior trajectory's end point over tasks
  (an exploration check: prior samples should send the robot to different parts of the arc).

Usage (2-core CPU; 10-20 s for an 80 + 20 task checkpoint)::

    OMP_NUM_THREADS=1 .venv/bin/python experiments/point_goal/diagnose.py outputs/pg/pearl \
        --oracle outputs/pg/sac_oracle
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np
import torch

from pearl_fluid.config import compose
from pearl_fluid.train.factories import oracle_matrix
from pearl_fluid.train.meta_test import build_agent, load_for_eval
from pearl_fluid.train.rollout import run_episodes


def adapt_with_posteriors(
    run_cfg: Any, family: Any, state: dict, tasks: list, k_max: int, seed: int, use_mean: bool
) -> dict[str, np.ndarray]:
    """PEARL's adaptation protocol on ``tasks``, recording posteriors.

    Args:
        run_cfg: the checkpoint's run config.
        family: its task family.
        state: the checkpoint payload.
        tasks: tasks to adapt to (all step in one batched env).
        k_max: trajectories per task.
        seed: evaluation seed (reset seeds, z samples).
        use_mean: act on the posterior mean instead of a sample (diagnostic protocol).

    Returns:
        ``returns`` (T, K); ``means``, ``vars`` (T, K, L): posterior after k trajectories
        (index k-1, i.e. the one that picks z for trajectory k + 1); ``z_dev`` (T, K): |z -
        mean| of the z used for trajectory k; ``end`` (T, K, 2): final position (m).
    """
    env = family.make_vector_env(tasks)
    agent, adapter = build_agent(state, run_cfg, family, env)
    agent.generator.manual_seed(seed + 7919)
    rng = np.random.default_rng([seed, 0xE7A1])
    n = len(tasks)
    horizon = int(run_cfg.task.max_episode_steps or family.max_episode_steps)
    use_next = bool(agent.cfg.use_next_obs_in_context)
    out = {
        "returns": np.zeros((n, k_max)),
        "means": np.zeros((n, k_max, agent.latent_dim)),
        "vars": np.zeros((n, k_max, agent.latent_dim)),
        "z_dev": np.zeros((n, k_max)),
        "end": np.zeros((n, k_max, 2)),
    }
    post = agent.prior(n)
    ctx: np.ndarray | None = None
    with torch.random.fork_rng(devices=[]):
        for k in range(k_max):
            z = agent.sample_z(post, deterministic=use_mean and k > 0)
            out["z_dev"][:, k] = (z - post.mean).norm(dim=1).numpy()
            trajs = run_episodes(
                env,
                agent,
                adapter,
                z,
                [horizon] * n,
                rng.integers(0, 2**31 - 1, size=n),
                deterministic=True,
            )
            rows = np.stack([tr.context(use_next) for tr in trajs])  # (T, H, C)
            ctx = rows if ctx is None else np.concatenate([ctx, rows], axis=1)
            post = agent.infer_posterior(torch.from_numpy(ctx))
            out["returns"][:, k] = [tr.ret for tr in trajs]
            out["end"][:, k] = [tr.next_obs[-1, :2] for tr in trajs]
            out["means"][:, k] = post.mean.numpy()
            out["vars"][:, k] = post.var.numpy()
    env.close()
    return out


def prior_context_returns(
    run_cfg: Any, family: Any, state: dict, tasks: list, k_max: int, seed: int
) -> np.ndarray:
    """Return of one trajectory acting on the posterior of m *prior* trajectories only.

    Trajectories 1..k_max - 1 each use a fresh z ~ prior (the exploration data the encoder
    is trained on); for m = 1..k_max - 1 one more trajectory then acts on z ~ q(z | first m
    prior trajectories). Compared with the protocol (whose context also holds the posterior
    trajectories), this tells whether posterior-trajectory context misleads the encoder.

    Returns:
        (T, k_max - 1) returns, column m - 1 for m prior trajectories of context.
    """
    env = family.make_vector_env(tasks)
    agent, adapter = build_agent(state, run_cfg, family, env)
    agent.generator.manual_seed(seed + 7919)
    rng = np.random.default_rng([seed, 0xE7A1])
    n = len(tasks)
    horizon = int(run_cfg.task.max_episode_steps or family.max_episode_steps)
    use_next = bool(agent.cfg.use_next_obs_in_context)
    out = np.zeros((n, k_max - 1))
    with torch.random.fork_rng(devices=[]):
        ctx = []
        for _ in range(k_max - 1):
            z = agent.sample_z(agent.prior(n))
            trajs = run_episodes(
                env,
                agent,
                adapter,
                z,
                [horizon] * n,
                rng.integers(0, 2**31 - 1, size=n),
                deterministic=True,
            )
            ctx.append(np.stack([tr.context(use_next) for tr in trajs]))
        for m in range(1, k_max):
            post = agent.infer_posterior(torch.from_numpy(np.concatenate(ctx[:m], axis=1)))
            trajs = run_episodes(
                env,
                agent,
                adapter,
                agent.sample_z(post),
                [horizon] * n,
                rng.integers(0, 2**31 - 1, size=n),
                deterministic=True,
            )
            out[:, m - 1] = [tr.ret for tr in trajs]
    env.close()
    return out


def oracle_end_points(run_dir: str, seeds: list[int]) -> str:
    """Return and end-point error (m) of a ``sac_oracle`` checkpoint on its held-out goals."""
    cfg = compose(["experiment=point_goal", f"checkpoint={run_dir}"])
    state, run_cfg, family = load_for_eval(cfg, run_dir)
    test = family.sample(int(run_cfg.task.num_test_tasks), "test", int(run_cfg.task.test_seed))
    goals = np.array([[t.as_dict()["goal_x"], t.as_dict()["goal_y"]] for t in test])
    env = family.make_vector_env(test)
    agent, adapter = build_agent(state, run_cfg, family, env)
    horizon = int(run_cfg.task.max_episode_steps or family.max_episode_steps)
    rets, miss = [], []
    for seed in seeds:
        rng = np.random.default_rng([seed, 0xE7A1])
        trajs = run_episodes(
            env,
            agent,
            adapter,
            None,
            [horizon] * len(test),
            rng.integers(0, 2**31 - 1, size=len(test)),
            oracle=oracle_matrix(family, test),
            deterministic=True,
        )
        rets += [tr.ret for tr in trajs]
        ends = np.stack([tr.next_obs[-1, :2] for tr in trajs])
        miss += list(np.linalg.norm(ends - goals, axis=1))
    env.close()
    return f"held-out return {np.mean(rets):.2f}, end point to the goal {np.mean(miss):.3f} m"


def mlp_probe(
    train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray
) -> tuple[float, float]:
    """A 128 x 2 ReLU MLP probe y ~ f(x) (Adam, 4,000 full-batch steps, seed 0).

    The linear probe understates what a nonlinear policy can read from z; this one bounds it
    from the other side: on the training goals it is scored in-sample (it may memorise them),
    so a small training error says z *separates* those goals, while the held-out error says
    how well z interpolates to the unseen arcs.

    Returns:
        (mean goal error on the fitting set, mean goal error on the test set), in m.
    """
    xs, ys = (torch.as_tensor(a, dtype=torch.float32) for a in (train_x, train_y))
    xt, yt = (torch.as_tensor(a, dtype=torch.float32) for a in (test_x, test_y))
    with torch.random.fork_rng(devices=[]):  # seeded init, the caller's RNG untouched
        torch.manual_seed(0)
        net = torch.nn.Sequential(
            torch.nn.Linear(xs.shape[1], 128), torch.nn.ReLU(),
            torch.nn.Linear(128, 128), torch.nn.ReLU(), torch.nn.Linear(128, 2),
        )  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    for _ in range(4000):
        loss = (net(xs) - ys).pow(2).sum(1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        fit, test = ((net(x) - y).norm(dim=1).mean() for x, y in ((xs, ys), (xt, yt)))
    return float(fit), float(test)


def probe(train_x: np.ndarray, train_y: np.ndarray, test_x: np.ndarray, test_y: np.ndarray):
    """Least-squares linear probe y ~ [x, 1] fitted on train, scored on test.

    Args:
        train_x: (N, L) posterior means; train_y: (N, 2) goals (m).
        test_x: (M, L); test_y: (M, 2).

    Returns:
        (R^2 on test, pooled over both coordinates; mean angular error on test, rad).
    """
    a = np.hstack([train_x, np.ones((len(train_x), 1))])
    w, *_ = np.linalg.lstsq(a, train_y, rcond=None)
    pred = np.hstack([test_x, np.ones((len(test_x), 1))]) @ w
    r2 = 1.0 - ((pred - test_y) ** 2).sum() / ((test_y - test_y.mean(0)) ** 2).sum()
    ang = np.abs(np.arctan2(pred[:, 1], pred[:, 0]) - np.arctan2(test_y[:, 1], test_y[:, 0]))
    return float(r2), float(np.minimum(ang, 2 * math.pi - ang).mean())


def main() -> None:
    """Print the diagnostic table of one checkpoint."""
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("checkpoint", help="run directory of a point_goal PEARL run")
    p.add_argument("--k", type=int, default=8, help="trajectories per task")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="evaluation seeds")
    p.add_argument("--oracle", default=None, help="a sac_oracle run: also print its end points")
    args = p.parse_args()
    torch.set_num_threads(1)
    cfg = compose(["experiment=point_goal", f"checkpoint={args.checkpoint}"])
    state, run_cfg, family = load_for_eval(cfg, args.checkpoint)
    n_train = int(run_cfg.task.num_train_tasks)
    train = family.sample(n_train, "train", int(run_cfg.task.train_seed))
    test = family.sample(int(run_cfg.task.num_test_tasks), "test", int(run_cfg.task.test_seed))
    goals = np.array([[t.as_dict()["goal_x"], t.as_dict()["goal_y"]] for t in train + test])
    res = {
        m: [
            adapt_with_posteriors(run_cfg, family, state, train + test, args.k, s, m)
            for s in args.seeds
        ]
        for m in (False, True)
    }
    cat = {m: {k: np.concatenate([r[k] for r in rs]) for k in rs[0]} for m, rs in res.items()}
    g = np.concatenate([goals] * len(args.seeds))
    is_test = np.concatenate([np.arange(len(goals)) >= n_train] * len(args.seeds))
    s, d = cat[False], cat[True]
    print(
        f"checkpoint {args.checkpoint}; {n_train} train / {len(test)} held-out goals; "
        f"eval seeds {args.seeds}"
    )
    print(
        "k | held-out return: z sampled  z = mean | train: sampled | post var | |z-mean| | "
        "probe R^2 (test) | probe angle err (rad)"
    )
    for k in range(args.k):
        r2, ang = probe(s["means"][~is_test, k], g[~is_test], s["means"][is_test, k], g[is_test])
        print(
            f"{k + 1} | {s['returns'][is_test, k].mean():8.2f} "
            f"{d['returns'][is_test, k].mean():8.2f}"
            f" | {s['returns'][~is_test, k].mean():8.2f} | {s['vars'][:, k].mean():.4f} | "
            f"{s['z_dev'][:, k].mean():.3f} | {r2:6.3f} | {ang:.3f}"
        )
    # Where trajectory K ends against where the goal is: the policy's precision, which the
    # oracle's (a few mm) bounds from below; next to it what a nonlinear probe reads from z.
    miss = np.linalg.norm(s["end"][:, -1] - g, axis=1)
    fit_err, test_err = mlp_probe(s["means"][~is_test, -2], g[~is_test],
                                  s["means"][is_test, -2], g[is_test])  # fmt: skip
    print(
        f"end point of trajectory {args.k} to the goal (m): train {miss[~is_test].mean():.3f}, "
        f"held-out {miss[is_test].mean():.3f}; MLP probe goal ~ posterior mean after "
        f"{args.k - 1} trajectories (m): train (in-sample) {fit_err:.3f}, held-out {test_err:.3f}"
    )
    if args.oracle:
        print(f"sac_oracle {args.oracle}: " + oracle_end_points(args.oracle, args.seeds))
    pc = np.concatenate(
        [
            prior_context_returns(run_cfg, family, state, train + test, args.k, sd)
            for sd in args.seeds
        ]
    )
    print("posterior of m prior-z trajectories only (fresh prior z each), then one trajectory:")
    for m in range(1, args.k):
        print(
            f"  m={m}: held-out {pc[is_test, m - 1].mean():8.2f} | train "
            f"{pc[~is_test, m - 1].mean():8.2f}"
        )
    end = s["end"][:, 0]
    ang0 = np.arctan2(end[:, 1], end[:, 0])
    print(
        f"prior trajectory end points: |p| mean {np.linalg.norm(end, axis=1).mean():.2f} m, "
        f"angle mean {ang0.mean():.2f} rad, std {ang0.std():.2f} rad, "
        f"range [{ang0.min():.2f}, {ang0.max():.2f}]"
    )


if __name__ == "__main__":
    main()
