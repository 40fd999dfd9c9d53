"""BallLift study, part 1: the conv auto-encoder of the velocity field vs mean-field and PCA.

1. Collect observed fields (``obs["field"]``: vx, vy, mass on the 32 x 32 grid, normalised as
   the env documents) from rollouts of the random and the PD controller on ``--n-train``
   training simulators and ``--n-test`` held-out simulators of the ``ball_lift`` family (one
   batched solver, ``--steps`` steps per controller, every ``--stride``-th field kept).
2. Train ``pearl_fluid.nets.ConvAutoEncoder`` (latent ``--latent``) with
   ``pearl_fluid.algos.ae_train.train_autoencoder`` on the TRAINING fields only (its own
   seeded 10 % validation split, channel standardisation fitted on its training part).
3. Report the reconstruction MSE on the HELD-OUT simulators' fields, in the standardised units
   the AE is trained in (each channel divided by its training standard deviation), against two
   baselines with the same code size: the mean field (per-pixel mean of the training fields,
   a code of size 0) and PCA with ``--latent`` components fitted on the training fields.
   Also per channel, and on the training simulators' validation split.
4. Write ``ae_reconstruction.png`` (a held-out field: rows vx, vy, mass; columns original, AE,
   PCA: the seed's Figure 5), ``ae_curve.png`` (MSE per epoch) and ``autoencoder.json``.

Usage (the numbers in docs/results_history.md)::

    python experiments/ball_lift/autoencoder.py

Single-threaded (Taichi and torch), about 10 minutes on one core of the 2-core machine.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

HERE = str(Path(__file__).resolve().parent)
if HERE not in sys.path:  # common.py sits next to this file
    sys.path.insert(0, HERE)

from common import init_taichi, machine, make_family, task_sets, write_json  # noqa: E402

CHANNELS = ("vx", "vy", "mass")


def collect_fields(family: Any, sets: dict, steps: int, stride: int, seed: int) -> dict:
    """Fields from random and PD rollouts, train and held-out tasks in one batch.

    Returns:
        ``{"train": (N_tr, 3, H, W) float32, "test": (N_te, 3, H, W) float32}``.
    """
    from pearl_fluid.envs.controllers import PDController, RandomController

    tasks = sets["train"] + sets["test"]
    n_train = len(sets["train"])
    venv = family.make_vector_env(tasks)
    n = venv.num_envs
    out: dict[str, list[np.ndarray]] = {"train": [], "test": []}
    for k, name in enumerate(("random", "pd")):
        ctrls = [
            RandomController(seed=seed + i) if name == "random" else PDController(venv, index=i)
            for i in range(n)
        ]
        obs, infos = venv.reset(seed=seed + 1000 * k)
        for t in range(steps):
            a = np.stack([c.act({"state": obs["state"][i]}, infos[i]) for i, c in enumerate(ctrls)])
            obs, _, term, trunc, infos = venv.step(a)
            if t % stride == 0:
                out["train"].append(obs["field"][:n_train].copy())
                out["test"].append(obs["field"][n_train:].copy())
            if np.any(term | trunc):
                for i in np.flatnonzero(term | trunc):
                    venv.reset_env(int(i), seed=seed + 1000 * k + 100 + t)
                if t + 1 < steps:
                    obs, infos = venv_observe(venv)
    venv.close()
    return {k: np.concatenate(v, 0).astype(np.float32) for k, v in out.items()}


def venv_observe(venv: Any) -> tuple[dict, list]:
    """The current batched observation after per-env resets (no step)."""
    from pearl_fluid.envs.ball_lift_core import step_info

    obs = venv.sim.observe()
    batch = {"field": obs["field"], "state": obs["state"]}
    return batch, [step_info(obs, e, venv.sim, 0) for e in range(venv.num_envs)]


def pca_fit(x: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(mean (D,), components (k, D)) of the rows of ``x`` (N, D)."""
    mean = x.mean(0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
    return mean, vt[:k]


def pca_reconstruct(x: np.ndarray, mean: np.ndarray, comps: np.ndarray) -> np.ndarray:
    """Project rows of ``x`` (N, D) on the components and back."""
    return (x - mean) @ comps.T @ comps + mean


def mse_per_channel(a: np.ndarray, b: np.ndarray) -> list[float]:
    """Mean squared difference per channel of two (N, C, H, W) arrays."""
    return [float(np.mean((a[:, c] - b[:, c]) ** 2)) for c in range(a.shape[1])]


def plot_reconstruction(orig: np.ndarray, ae: np.ndarray, pca: np.ndarray, path: Path) -> Path:
    """Rows vx, vy, mass; columns original, AE, PCA (standardised units, shared colour scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 3, figsize=(7.5, 7.0), dpi=100)
    for c, chan in enumerate(CHANNELS):
        lim = float(np.abs(orig[c]).max()) or 1.0
        cmap, lo = ("viridis", 0.0) if chan == "mass" else ("RdBu_r", -lim)
        for j, (img, title) in enumerate(((orig, "original"), (ae, "auto-encoder"), (pca, "PCA"))):
            ax = axes[c, j]
            im = ax.imshow(img[c], origin="lower", cmap=cmap, vmin=lo, vmax=lim)
            ax.set_xticks([])
            ax.set_yticks([])
            if c == 0:
                ax.set_title(title, fontsize=10)
            if j == 0:
                ax.set_ylabel(chan)
        fig.colorbar(im, ax=axes[c].tolist(), shrink=0.8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_curve(hist: dict, path: Path) -> Path:
    """Train / validation MSE per epoch (standardised units)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.0, 3.0), dpi=100)
    ep = np.arange(1, len(hist["train_mse_history"]) + 1)
    ax.plot(ep, hist["train_mse_history"], label="train")
    ax.plot(ep, hist["val_mse_history"], label="validation (train sims)")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (standardised)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """Run the study (module docstring); returns the JSON payload."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--n-train", type=int, default=8, help="training simulators")
    p.add_argument("--n-test", type=int, default=4, help="held-out simulators")
    p.add_argument("--task-seed", type=int, default=0)
    p.add_argument("--seed", type=int, default=200, help="reset seed of env 0")
    p.add_argument("--steps", type=int, default=150, help="steps per controller")
    p.add_argument("--stride", type=int, default=1, help="keep every stride-th field")
    p.add_argument("--latent", type=int, default=16)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--out-dir", default="docs/figures/results")
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    for name in ("n_train", "n_test", "steps", "stride", "latent", "epochs", "batch_size"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")

    import torch

    from pearl_fluid.algos.ae_train import AETrainConfig, train_autoencoder
    from pearl_fluid.nets.autoencoder import ConvAutoEncoder

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    t_start = time.perf_counter()
    init_taichi("cpu", args.threads)
    family = make_family(args.steps)
    sets = task_sets(family, max(args.n_train, args.n_test), args.task_seed)
    sets = {"train": sets["train"][: args.n_train], "test": sets["test"][: args.n_test]}
    fields = collect_fields(family, sets, args.steps, args.stride, args.seed)
    t_collect = time.perf_counter() - t_start
    tr, te = fields["train"], fields["test"]
    print(f"fields: {tr.shape[0]} train, {te.shape[0]} held-out ({t_collect:.0f} s)", flush=True)

    model = ConvAutoEncoder(3, tr.shape[2:], latent_dim=args.latent)
    cfg = AETrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr)
    t0 = time.perf_counter()
    hist = train_autoencoder(model, tr, cfg, np.random.default_rng(args.seed))
    t_train = time.perf_counter() - t0
    print(f"AE trained ({t_train:.0f} s): val MSE {hist['val_mse']:.4f}", flush=True)

    # Everything is compared in the AE's standardised units (its train-split mean and std).
    mean_c = model.input_mean.numpy()[None, :, None, None]
    std_c = model.input_std.numpy()[None, :, None, None]
    trn, ten = (tr - mean_c) / std_c, (te - mean_c) / std_c
    with torch.no_grad():
        rec = model(torch.as_tensor(te)).numpy()
    ae_n = (rec - mean_c) / std_c
    mean_field = trn.mean(0, keepdims=True)
    mu, comps = pca_fit(trn.reshape(len(trn), -1), args.latent)
    pca_n = pca_reconstruct(ten.reshape(len(ten), -1), mu, comps).reshape(ten.shape)
    results = {
        "autoencoder": mse_per_channel(ten, ae_n),
        "pca": mse_per_channel(ten, pca_n),
        "mean_field": mse_per_channel(ten, np.broadcast_to(mean_field, ten.shape)),
    }
    table = {k: {"mse": float(np.mean(v)), "per_channel": v} for k, v in results.items()}
    lines = [
        f"| model | code size | held-out MSE | {' | '.join(CHANNELS)} |",
        "|---|---|---|---|---|---|",
    ]
    for k, size in (("autoencoder", args.latent), ("pca", args.latent), ("mean_field", 0)):
        per = " | ".join(f"{v:.4f}" for v in table[k]["per_channel"])
        lines.append(f"| {k} | {size} | {table[k]['mse']:.4f} | {per} |")
    md = "\n".join(lines)
    print(md)

    out = Path(args.out_dir)
    # The held-out field with the most fluid mass in view: the jet is clearly visible.
    idx = int(np.argmax(te[:, 2].sum((1, 2))))
    png = plot_reconstruction(ten[idx], ae_n[idx], pca_n[idx], out / "ae_reconstruction.png")
    curve = plot_curve(hist, out / "ae_curve.png")
    wall = time.perf_counter() - t_start
    payload = {
        "command": "python experiments/ball_lift/autoencoder.py " + " ".join(argv or sys.argv[1:]),
        "args": vars(args),
        "machine": machine(),
        "wall_s": round(wall, 1),
        "collect_s": round(t_collect, 1),
        "train_s": round(t_train, 1),
        "n_fields": {"train": int(tr.shape[0]), "test": int(te.shape[0])},
        "tasks": {k: [t.as_dict() for t in v] for k, v in sets.items()},
        "ae_history": hist,
        "held_out": table,
        "table": md,
        "figure_index": idx,
        "figures": [str(png), str(curve)],
    }
    write_json(out / "autoencoder.json", payload)
    print(f"wrote {png}, {curve}, {out / 'autoencoder.json'}; wall {wall:.0f} s")
    return payload


if __name__ == "__main__":
    main()
