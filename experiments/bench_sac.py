"""Benchmark: pearl-fluid's SAC (both variants) against stable-baselines3's SAC on Pendulum-v1.

All three learners run in the same process on one torch thread, with the same networks
(two hidden layers of 256 for policy and critics), batch size 256, Adam 3e-4, discount 0.99,
tau 0.005, one gradient update per environment step after 100 uniformly random warm-up steps
(SB3's defaults), and time-limit truncations not treated as terminal. They advance in
round-robin chunks of environment steps, so a change in machine load hits all of them alike.

Printed per learner:
- eval return: deterministic policy, mean +- std over ``--eval-episodes`` episodes (seeded);
- updates/s: gradient updates per second of time spent inside the update during training
  (replay sampling included, environment stepping and acting excluded), and its ratio to SB3;
- interleaved: after training, the median rate over 20 alternating blocks of 25 updates per
  learner on its final buffer (the figure least sensitive to drifting machine load);
- cpu-time: the same blocks timed by the thread's CPU time instead of the wall clock (time the
  thread waits while other processes run is not counted: the figure to compare under load);
- MFLOP/update: matrix-multiply work of one update, counted by
  ``torch.utils.flop_counter.FlopCounterMode`` (forward + backward matmuls; element-wise work
  and the optimizer are not counted);
- peak share: MFLOP/update x interleaved updates/s divided by this machine's measured single-thread
  matrix-multiply rate (256 x 256 x 256 float32, best of several runs): how close the update
  gets to the ceiling set by its matrix work.

Rows ``pf ... bf16`` are the same learners with ``AgentConfig(matmul_dtype="bfloat16")``: the
update's matrix products in bf16 under ``torch.autocast`` (float32 weights, optimizer and
losses), which CPUs with AMX / AVX-512 BF16 run several times faster. Their peak share is still
against the float32 peak, so it can exceed 100 %. ``--no-bf16`` skips them.

The variants: ``pf v_target`` is PEARL's SAC (V target network, reward scale 5 = entropy
temperature 0.2, policy mean/std regularizers 1e-3); ``pf twin_auto`` is SAC v2 like SB3
(twin target critics, automatic temperature, reward scale 1, no regularizers); ``pf crossq``
is CrossQ on the same settings (batch-renormalised critics, no target networks).

Absolute rates depend on the machine and its load (the 2-core CI box is shared); ratios are
measured in the same run.

Usage:
    python experiments/bench_sac.py                  # 10,000 steps, 10 eval episodes
    python experiments/bench_sac.py --quick          # 2,000 steps, 3 eval episodes
    python experiments/bench_sac.py --figure docs/figures/algorithms/bench_sac_pendulum.png
    python experiments/bench_sac.py --steps 20000 --seed 1 --device cuda
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
from pearl_fluid.data.buffer import MultiTaskReplayBuffer

ENV_ID = "Pendulum-v1"
HIDDEN = (256, 256)
BATCH = 256
LEARNING_STARTS = 100
CHUNK = 500  # environment steps per learner per round-robin turn
SPEED_ROUNDS = 20  # interleaved speed phase: rounds of SPEED_BLOCK updates per learner
SPEED_BLOCK = 25


def matmul_rate(device: torch.device, n: int = 256, reps: int = 200, runs: int = 5) -> float:
    """Best-of-``runs`` float32 matmul rate (FLOP/s) of an (n x n) @ (n x n) product."""
    a = torch.randn(n, n, device=device)
    b = torch.randn(n, n, device=device)
    best = 0.0
    for _ in range(runs):
        for _ in range(10):
            a @ b
        if device.type == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for _ in range(reps):
            a @ b
        if device.type == "cuda":
            torch.cuda.synchronize()
        best = max(best, 2.0 * n**3 * reps / (time.perf_counter() - t0))
    return best


class PFLearner:
    """pearl-fluid SAC (``latent_dim = 0``) with its own env loop, advanced chunk by chunk."""

    def __init__(self, name: str, cfg: AgentConfig, steps: int, seed: int, device: str) -> None:
        self.name = name
        self.env = gym.make(ENV_ID)
        obs_dim = self.env.observation_space.shape[0]
        act_dim = self.env.action_space.shape[0]
        self.high = self.env.action_space.high.astype(np.float32)
        self.agent = PEARLAgent(obs_dim, act_dim, cfg, device=device)
        self.buffer = MultiTaskReplayBuffer(1, obs_dim, act_dim, capacity_per_task=steps)
        self.rng = np.random.default_rng(seed)
        self.obs, _ = self.env.reset(seed=seed)
        self.env.action_space.seed(seed)
        self.steps_done = 0
        self.episode_returns: list[float] = []
        self._ep_return = 0.0
        self.updates = 0
        self.update_time = 0.0
        self.device = torch.device(device)

    def run(self, n_steps: int) -> None:
        for _ in range(n_steps):
            if self.steps_done < LEARNING_STARTS:
                act = self.rng.uniform(-1.0, 1.0, self.high.shape).astype(np.float32)
            else:
                act = self.agent.act(self.obs[None], None, deterministic=False)[0]
            nxt, rew, term, trunc, _ = self.env.step(act * self.high)
            self.buffer.add(0, self.obs[None], act[None], [rew], nxt[None], [term])
            self.obs = nxt
            self._ep_return += float(rew)
            if term or trunc:
                self.obs, _ = self.env.reset()
                self.episode_returns.append(self._ep_return)
                self._ep_return = 0.0
            self.steps_done += 1
            if self.steps_done > LEARNING_STARTS:
                t0 = time.perf_counter()
                self.update_once()
                if self.device.type == "cuda":
                    torch.cuda.synchronize()
                self.update_time += time.perf_counter() - t0
                self.updates += 1

    def update_once(self) -> None:
        batch = self.buffer.sample([0], BATCH, self.rng, device=self.device)
        self.agent.update(batch, None)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return self.agent.act(obs[None], None, deterministic=True)[0] * self.high


class SB3Learner:
    """stable-baselines3 SAC with its ``train()`` timed, advanced with ``learn`` in chunks."""

    def __init__(self, steps: int, seed: int, device: str) -> None:
        from stable_baselines3 import SAC

        outer = self

        class TimedSAC(SAC):
            def train(self, gradient_steps: int, batch_size: int = 64) -> None:
                t0 = time.perf_counter()
                super().train(gradient_steps, batch_size)
                if outer.device.type == "cuda":
                    torch.cuda.synchronize()
                outer.update_time += time.perf_counter() - t0
                outer.updates += gradient_steps

        self.name = "sb3 SAC"
        self.device = torch.device(device)
        self.updates = 0
        self.update_time = 0.0
        self.model = TimedSAC(
            "MlpPolicy",
            gym.make(ENV_ID),
            learning_rate=3e-4,
            buffer_size=steps,
            learning_starts=LEARNING_STARTS,
            batch_size=BATCH,
            tau=0.005,
            gamma=0.99,
            train_freq=1,
            gradient_steps=1,
            policy_kwargs={"net_arch": list(HIDDEN)},
            seed=seed,
            device=device,
            verbose=0,
        )

    def run(self, n_steps: int) -> None:
        self.model.learn(n_steps, reset_num_timesteps=False, progress_bar=False)

    @property
    def episode_returns(self) -> list[float]:
        # SB3's Monitor keeps the last 100 episodes (all of them for <= 20,000 steps).
        return [float(e["r"]) for e in self.model.ep_info_buffer]

    def update_once(self) -> None:
        self.model.train(1, BATCH)

    def predict(self, obs: np.ndarray) -> np.ndarray:
        return self.model.predict(obs, deterministic=True)[0]


def evaluate(learner, episodes: int, seed: int) -> tuple[float, float]:
    """Deterministic return, mean and std over ``episodes`` seeded episodes."""
    env = gym.make(ENV_ID)
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        total, done = 0.0, False
        while not done:
            obs, rew, term, trunc, _ = env.step(learner.predict(obs))
            total += float(rew)
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns)), float(np.std(returns))


def interleaved_rates(
    learners, rounds: int, block: int, device: torch.device
) -> tuple[list[float], list[float]]:
    """Median updates/s of each learner over ``rounds`` alternating blocks of ``block`` updates
    on its final replay buffer: the speed comparison least sensitive to drifting load.

    Returns:
        ``(wall, cpu)``: per learner, the median rate by wall-clock time and by this thread's
        CPU time (``time.thread_time``, which does not count time the thread spent descheduled
        by other processes: the figure to compare on a loaded machine).
    """
    rates: list[list[float]] = [[] for _ in learners]
    cpu_rates: list[list[float]] = [[] for _ in learners]
    for _ in range(rounds):
        for i, lr in enumerate(learners):
            t0, c0 = time.perf_counter(), time.thread_time()
            for _ in range(block):
                lr.update_once()
            if device.type == "cuda":
                torch.cuda.synchronize()
            rates[i].append(block / (time.perf_counter() - t0))
            cpu_rates[i].append(block / max(time.thread_time() - c0, 1e-9))
    return [float(np.median(r)) for r in rates], [float(np.median(r)) for r in cpu_rates]


def count_flops(learner) -> float:
    """Matmul FLOPs of one update (needs a filled replay buffer)."""
    with FlopCounterMode(display=False) as counter:
        learner.update_once()
    return float(counter.get_total_flops())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=10_000, help="environment steps each")
    parser.add_argument("--quick", action="store_true", help="2,000 steps, 3 eval episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--device", default="cpu", help="torch device: cpu or cuda")
    parser.add_argument("--figure", type=Path, help="write the training curves to this PNG")
    parser.add_argument(
        "--no-bf16", action="store_true", help="skip the bf16 mixed-precision rows (pf ... bf16)"
    )
    args = parser.parse_args()
    if args.quick:
        args.steps, args.eval_episodes = 2_000, 3
    if args.steps <= LEARNING_STARTS:
        parser.error(f"--steps must exceed the {LEARNING_STARTS} warm-up steps")
    torch.set_num_threads(1)
    device = torch.device(args.device)
    peak = matmul_rate(device)

    common = {"latent_dim": 0, "hidden_sizes": HIDDEN, "seed": args.seed}
    learners = [
        SB3Learner(args.steps, args.seed, args.device),
        PFLearner(
            "pf v_target",
            AgentConfig(sac_variant="v_target", **common),
            args.steps,
            args.seed,
            args.device,
        ),
        PFLearner(
            "pf twin_auto",
            AgentConfig(
                sac_variant="twin_target_auto_alpha",
                reward_scale=1.0,
                policy_mean_reg=0.0,
                policy_std_reg=0.0,
                **common,
            ),
            args.steps,
            args.seed,
            args.device,
        ),
        PFLearner(
            "pf crossq",
            AgentConfig(
                sac_variant="crossq",
                reward_scale=1.0,
                policy_mean_reg=0.0,
                policy_std_reg=0.0,
                **common,
            ),
            args.steps,
            args.seed,
            args.device,
        ),
    ]
    if not args.no_bf16:
        # Mixed precision (AgentConfig.matmul_dtype): bf16 products, float32 weights and losses.
        for lr in list(learners[1:]):
            cfg = dataclasses.replace(lr.agent.cfg, matmul_dtype="bfloat16")
            learners.append(PFLearner(f"{lr.name} bf16", cfg, args.steps, args.seed, args.device))
    wall = {lr.name: 0.0 for lr in learners}
    done = 0
    while done < args.steps:
        n = min(CHUNK, args.steps - done)
        for lr in learners:
            t0 = time.perf_counter()
            lr.run(n)
            wall[lr.name] += time.perf_counter() - t0
        done += n
        print(f"  {done}/{args.steps} steps", file=sys.stderr, flush=True)
    peak = max(peak, matmul_rate(device))

    rows = []
    for lr in learners:
        mean, std = evaluate(lr, args.eval_episodes, seed=10_000 + args.seed)
        rows.append((lr, mean, std, lr.updates / lr.update_time, count_flops(lr)))
    speeds, cpu_speeds = interleaved_rates(learners, SPEED_ROUNDS, SPEED_BLOCK, device)
    sb3_rate, sb3_speed, sb3_cpu = rows[0][3], speeds[0], cpu_speeds[0]
    print(
        f"\n{ENV_ID}, {args.steps} steps, seed {args.seed}, device {device}, 1 torch thread, "
        f"matmul peak {peak / 1e9:.1f} GFLOP/s (256^3 float32)"
    )
    header = (
        f"{'learner':<19} {'eval return':>16} {'updates/s':>10} {'vs SB3':>7} "
        f"{'interleaved':>11} {'vs SB3':>7} {'cpu-time':>8} {'vs SB3':>7} "
        f"{'MFLOP/update':>13} {'peak share':>11} {'wall s':>8}"
    )
    print(header)
    print("-" * len(header))
    for (lr, mean, std, rate, flops), speed, cpu in zip(rows, speeds, cpu_speeds):
        print(
            f"{lr.name:<19} {mean:>8.1f} +- {std:<5.1f} {rate:>10.1f} {rate / sb3_rate:>6.2f}x "
            f"{speed:>11.1f} {speed / sb3_speed:>6.2f}x {cpu:>8.1f} {cpu / sb3_cpu:>6.2f}x "
            f"{flops / 1e6:>13.1f} {flops * speed / peak:>10.0%} {wall[lr.name]:>8.1f}"
        )
    if args.figure is not None:
        plot_curves(learners, args.figure)
        print(f"training curves: {args.figure}")


def plot_curves(learners, path: Path) -> None:
    """Training episode returns (200-step episodes) against environment steps, one line each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=110)
    for lr in learners:
        ret = np.asarray(lr.episode_returns)
        steps = 200 * np.arange(1, ret.size + 1)
        ax.plot(steps, ret, label=lr.name, lw=1.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("training episode return")
    ax.set_title(f"{ENV_ID}: SAC training episodes (stochastic policy)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    main()
