"""Benchmark: PEARL meta-updates per second, the working tree against a git revision.

One update is what the trainer's ``train_step`` does (``pearl_fluid/train/run.py``): draw
``meta_batch`` task ids, sample an RL batch from the RL buffer and a context from the encoder
buffer of those tasks, and call ``PEARLAgent.update`` (all losses, one backward, Adam, Polyak).
The sizes are those of the BallLift CPU preset (``conf/experiment/ball_lift_cpu.yaml``, read
from the working tree): 128 x 128 policy, critics and context encoder, latent 5, meta-batch
8 tasks x 128 transitions, context 64 transitions with next observations, KL weight 1, 16
training tasks with 10,000-transition rings, and the preset's adapted observation of 27
features (11 of ball and tube state + a 16-dim field code).

Each side (the working tree and ``--rev``, checked out once as a detached worktree in the
system's temp dir) runs in its own worker subprocess whose ``PYTHONPATH`` is that side's
source tree (``experiments/revisions.py``). A worker builds the agent and both buffers, fills
them with the same synthetic transitions (seeded NumPy: 4,000 RL transitions and 250 encoder
transitions per task, about the buffers' state half-way through a preset run), warms up, and
then times blocks of updates on request. The parent alternates the blocks between the sides
(the order flips every round), so a change in machine load hits both alike, and prints the
median over rounds of updates/s by wall clock and by the worker thread's CPU time (which does
not count time the thread sat descheduled behind other processes), and their ratio.

Every worker runs torch on one thread. Absolute rates depend on the machine and its load;
compare the ratio of the same run.

``--compile`` turns on ``algo.compile`` (``torch.compile`` of the update's losses) on the
working-tree side only; the revision stays eager. The first warm-up update, which compiles, is
timed on its own and reported; the timed blocks start after the warm-up.

Usage:
    python experiments/bench_train.py                      # against 7a214ec
    python experiments/bench_train.py --rev HEAD~3 --rounds 30 --block 50
    python experiments/bench_train.py --quick              # 6 rounds of 20 updates
    python experiments/bench_train.py --compile            # compiled working tree vs eager rev
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PRESET = ROOT / "conf" / "experiment" / "ball_lift_cpu.yaml"
OBS_DIM = 27  # BallLift state (11) + the preset's auto-encoder code (ae.latent_dim 16)
ACTION_DIM = 2
RL_FILL = 4000  # RL transitions per task in the synthetic buffers
ENC_FILL = 250  # encoder-buffer transitions per task (one prior-z episode)
WARMUP = 30  # untimed updates per worker before the first block


# ------------------------------------------------------------------------------------ worker
def preset_sizes() -> dict:
    """The learner's sizes from the preset (the working tree's YAML), as plain values."""
    import yaml

    cfg = yaml.safe_load(PRESET.read_text())
    algo, enc, train, task = cfg["algo"], cfg["encoder"], cfg["train"], cfg["task"]
    return {
        "hidden_sizes": [int(h) for h in algo["hidden_sizes"]],
        "kl_lambda": float(algo["kl_lambda"]),
        "latent_dim": int(enc["latent_dim"]),
        "encoder_hidden_sizes": [int(h) for h in enc["hidden_sizes"]],
        "use_next_obs_in_context": bool(enc["use_next_obs_in_context"]),
        "meta_batch": int(train["meta_batch"]),
        "batch_size": int(train["batch_size"]),
        "embedding_batch_size": int(train["embedding_batch_size"]),
        "capacity": int(train["replay_buffer_size"]),
        "num_tasks": int(task["num_train_tasks"]),
    }


def build(sizes: dict, seed: int, compile_update: bool = False):
    """The agent and buffers of whatever ``pearl_fluid`` is importable, filled with synthetic
    transitions; returns a function doing one trainer update."""
    import numpy as np

    from pearl_fluid.algos.pearl import AgentConfig, PEARLAgent
    from pearl_fluid.data.buffer import MultiTaskReplayBuffer

    s = sizes
    # Only a tree that has the field gets it, so an older revision builds as it always did.
    extra = {"compile": True} if compile_update else {}
    cfg = AgentConfig(
        latent_dim=s["latent_dim"],
        hidden_sizes=tuple(s["hidden_sizes"]),
        encoder_hidden_sizes=tuple(s["encoder_hidden_sizes"]),
        kl_lambda=s["kl_lambda"],
        use_next_obs_in_context=s["use_next_obs_in_context"],
        seed=seed,
        **extra,
    )
    agent = PEARLAgent(OBS_DIM, ACTION_DIM, cfg)
    rl = MultiTaskReplayBuffer(s["num_tasks"], OBS_DIM, ACTION_DIM, s["capacity"])
    enc = MultiTaskReplayBuffer(s["num_tasks"], OBS_DIM, ACTION_DIM, s["capacity"])
    data = np.random.default_rng(seed)
    for buf, n in ((rl, RL_FILL), (enc, ENC_FILL)):
        for task in range(s["num_tasks"]):
            obs = data.normal(size=(n + 1, OBS_DIM)).astype(np.float32)
            buf.add(
                task,
                obs[:-1],
                data.uniform(-1, 1, size=(n, ACTION_DIM)).astype(np.float32),
                data.uniform(0, 11, size=n).astype(np.float32),
                obs[1:],
                data.random(n) < 0.004,
            )
    gen = np.random.default_rng(seed + 1)

    def train_step() -> None:  # as pearl_fluid.train.run.Run.train_step
        ids = gen.integers(0, s["num_tasks"], size=s["meta_batch"]).tolist()
        batch = rl.sample(ids, s["batch_size"], gen, device="cpu")
        context = enc.sample_context(
            ids,
            s["embedding_batch_size"],
            gen,
            device="cpu",
            include_next_obs=s["use_next_obs_in_context"],
        )
        agent.update(batch, context)

    return train_step


def worker(sizes: dict, seed: int, compile_update: bool = False) -> None:
    """Build the learner, then serve timing requests (``revisions.serve``).

    The greeting carries ``source`` (the imported ``pearl_fluid``) and ``first_update`` (the
    first update's wall time: the compile time when compiling); each request ``{"n": N}`` is
    answered with ``{"wall": s, "cpu": s}`` for N updates.
    """
    from revisions import serve, take_stdout

    out = take_stdout()
    import torch

    torch.set_num_threads(1)
    import pearl_fluid

    train_step = build(sizes, seed, compile_update)
    t0 = time.perf_counter()
    train_step()
    first = time.perf_counter() - t0
    for _ in range(WARMUP - 1):
        train_step()

    def timed(request: dict) -> dict:
        t0, c0 = time.perf_counter(), time.thread_time()
        for _ in range(int(request["n"])):
            train_step()
        return {"wall": time.perf_counter() - t0, "cpu": time.thread_time() - c0}

    source = str(Path(pearl_fluid.__file__).parent)
    serve(timed, out, {"source": source, "first_update": first})


# ------------------------------------------------------------------------------------ parent
class Side:
    """One worker process running the learner of the source tree at ``root``."""

    def __init__(
        self, name: str, root: Path, sizes: dict, seed: int, compile_update: bool = False
    ) -> None:
        from revisions import Worker

        self.name = name
        args = ["--worker", json.dumps(sizes), "--seed", str(seed)]
        self.proc = Worker(__file__, root, [*args, *(["--compile"] if compile_update else [])])
        self.source = self.proc.hello["source"]
        self.first_update = float(self.proc.hello["first_update"])
        if Path(self.source).resolve() != (root / "pearl_fluid").resolve():
            raise RuntimeError(f"{name}: worker imported {self.source}, not {root}/pearl_fluid")
        self.wall: list[float] = []
        self.cpu: list[float] = []

    def block(self, n: int) -> None:
        out = self.proc.call({"n": n})
        self.wall.append(n / out["wall"])
        self.cpu.append(n / max(out["cpu"], 1e-9))

    def close(self) -> None:
        self.proc.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rev", default="7a214ec", help="git revision to compare against")
    parser.add_argument("--rounds", type=int, default=20, help="timed blocks per side")
    parser.add_argument("--block", type=int, default=50, help="updates per block")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="6 rounds of 20 updates")
    parser.add_argument(
        "--compile", action="store_true", help="algo.compile on the working-tree side only"
    )
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker is not None:
        worker(json.loads(args.worker), args.seed, args.compile)
        return
    if args.quick:
        args.rounds, args.block = 6, 20
    import numpy as np
    from revisions import checkout, short_rev

    sizes = preset_sizes()
    rev_root, sha = checkout(args.rev), short_rev(args.rev)
    sides = [
        Side(
            "working tree" + (" (compiled)" if args.compile else ""),
            ROOT,
            sizes,
            args.seed,
            args.compile,
        ),
        Side(f"rev {sha}", rev_root, sizes, args.seed),
    ]
    try:
        for r in range(args.rounds):
            for side in sides if r % 2 == 0 else sides[::-1]:
                side.block(args.block)
            print(f"  round {r + 1}/{args.rounds}", file=sys.stderr, flush=True)
    finally:
        for side in sides:
            side.close()
    s = sizes
    print(
        f"\nPEARL updates/s, BallLift CPU preset sizes: hidden {s['hidden_sizes']}, encoder "
        f"{s['encoder_hidden_sizes']}, latent {s['latent_dim']}, meta-batch {s['meta_batch']} x "
        f"{s['batch_size']}, context {s['embedding_batch_size']}, obs {OBS_DIM}, action "
        f"{ACTION_DIM}; 1 torch thread; {args.rounds} interleaved rounds of {args.block} updates"
    )
    for side in sides:
        print(f"{side.name}: first update (compiling, if on) {side.first_update:.1f} s")
    header = f"{'side':<24} {'updates/s (wall)':>17} {'updates/s (cpu)':>16} {'ms/update':>10}"
    print(header)
    print("-" * len(header))
    med = [(float(np.median(x.wall)), float(np.median(x.cpu))) for x in sides]
    for side, (wall, cpu) in zip(sides, med):
        print(f"{side.name:<24} {wall:>17.1f} {cpu:>16.1f} {1e3 / cpu:>10.2f}")
    ratio_wall, ratio_cpu = med[0][0] / med[1][0], med[0][1] / med[1][1]
    print(f"{'ratio':<24} {ratio_wall:>16.2f}x {ratio_cpu:>15.2f}x")


if __name__ == "__main__":
    main()
