"""Compare finished BallLift meta-training runs: tables and two figures for docs/results_history.md.

Reads each run directory's ``summary.json`` (its final meta-test on the held-out simulators:
the **outside** group, at least one parameter outside the training ranges), the meta-tests of
the other groups when they exist (``<run>/meta_test_inside/meta_test.json``: new draws inside
the training ranges; ``<run>/meta_test_jelly/meta_test.json``: the unseen material; both
written by ``pearl-fluid-test``, commands in experiments/ball_lift/README.md) and
``metrics.csv`` (periodic evaluation during training). Prints:

1. per run: algorithm and seed, env and gradient steps, wall time, the outside group's return
   by trajectory k = 1..K, after adaptation (k = K) as a share of the maximum return (11 per
   step) and as a multiple of the random-action reference;
2. per algorithm and group: the number of seeds, the mean over seeds of the return before
   inference (k = 1, z from the prior for PEARL) and after (k = K), the spread of the latter
   over seeds (sample std, and min - max), its share of the maximum and the multiple of
   random (``--random-inside`` / ``--random``: the train / held-out means of
   ``experiments/ball_lift/controllers.py``, measured on other simulators: indicative);
3. release 0.1.0's learning targets on the inside group (PEARL >= 90 % of the maximum,
   >= 1.5 x random, above ``sac`` by more than the seed spread, within 10 % of ``sac_oracle``),
   each marked met / not met.

``--figures DIR`` draws ``meta_learning_curves.png`` (held-out evaluation return after
adaptation against env steps, one colour per algorithm, one line per seed) and
``meta_adaptation.png`` (one panel per group: return against k, mean over seeds, the band
min - max over seeds). ``--json FILE`` writes every number.

Usage::

    python experiments/ball_lift/compare.py RUN_DIR [RUN_DIR ...] --figures docs/figures/results
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from pearl_fluid.train.logging import read_metrics

#: The reward's bound per step: w_c + w_v = 10 + 1 (BallLiftConfig defaults).
MAX_REWARD_PER_STEP = 11.0
#: Meta-test groups: name -> (sub-directory of the run with ``meta_test.json``, or None for the
#: run's own final meta-test in ``summary.json``; description).
GROUPS = {
    "inside": ("meta_test_inside", "inside the training ranges (split=train, new draws)"),
    "outside": (None, "held-out split (>= 1 parameter outside the ranges)"),
    "jelly": ("meta_test_jelly", "unseen material (jelly, parameters inside the ranges)"),
}
#: Algorithm variants in table order. ``pearl-old`` is PEARL trained before
#: ``train.posterior_from_start`` existed (or with it false): with the preset's one-trajectory
#: posterior phase it never collected data with an inferred z.
ALGOS = ("pearl", "pearl-old", "sac", "sac_oracle")
COLORS = {"pearl": "tab:blue", "pearl-old": "tab:purple", "sac": "tab:orange",
          "sac_oracle": "tab:green"}  # fmt: skip
#: Colours of the other variants (dashed, see ``variant_styles``), none of them in ``COLORS``.
EXTRA_COLORS = ("tab:red", "tab:brown", "tab:olive", "tab:cyan", "tab:pink", "tab:gray")
#: What the variant names are relative to: release 0.1.0's first CPU preset (2026-12-13).
#: Fixed on purpose, so that a run keeps its name in docs/results_history.md
#: when the preset moves on (a KL weight of 1.0 makes its PEARL runs ``pearl-kl1``).
REFERENCE = {"kl_lambda": 0.1, "num_train_steps_per_itr": 500, "num_iterations": 25}
#: The budget part of a variant name; a PEARL variant is held against the baselines with it.
BUDGET_SUFFIX = re.compile(r"(-upd\d+)?(-it\d+)?$")
#: The observation part of a variant name (the AE ablation): state only, pooled raw field.
OBSERVATION_SUFFIXES = ("-state", "-pool")


def _observation(name: str) -> str:
    """``-state`` / ``-pool`` for an AE-ablation variant, else ``""`` (the AE latent)."""
    base = BUDGET_SUFFIX.sub("", name)
    return next((o for o in OBSERVATION_SUFFIXES if base.endswith(o)), "")


def variant(run_dir: Path, summary: dict[str, Any]) -> str:
    """The algorithm variant of a run: its ``algo``, ``pearl-old`` for the old schedule, and a
    suffix per change from ``REFERENCE`` (``-kl<lambda>`` for another KL weight, ``-state`` without
    the field, ``-pool`` for the pooled raw field, ``-upd<N>`` for another number of gradient
    steps per iteration, ``-it<N>`` for a budget other than the first preset's 25 iterations, e.g.
    ``-it60`` for the 60-iteration CPU preset)."""
    algo = str(summary["algo"])
    cfg = yaml.safe_load((run_dir / "config.yaml").read_text())
    name = algo
    if algo == "pearl":
        if not cfg.get("train", {}).get("posterior_from_start", False):
            name = "pearl-old"
        kl = float(cfg["algo"]["kl_lambda"])
        if kl != REFERENCE["kl_lambda"]:
            name += f"-kl{kl:g}"
    ae = cfg.get("ae", {})
    if not ae.get("enabled", True):
        name += "-state"
    elif ae.get("mode", "conv") == "pool":
        name += "-pool"
    updates = int(cfg["train"]["num_train_steps_per_itr"])
    if updates != REFERENCE["num_train_steps_per_itr"]:
        name += f"-upd{updates}"
    iterations = int(cfg["train"]["num_iterations"])
    if iterations != REFERENCE["num_iterations"]:
        name += f"-it{iterations}"
    return name


def load_run(run_dir: Path) -> dict[str, Any]:
    """The summary, metrics rows and meta-test results (by group) of one finished run."""
    summary_path = run_dir / "summary.json"
    if not summary_path.is_file():
        raise FileNotFoundError(f"{run_dir} has no summary.json (not a finished run?)")
    summary = json.loads(summary_path.read_text())
    if "meta_test" not in summary:
        raise ValueError(f"{summary_path} has no meta_test entry")
    groups = {}
    for name, (sub, _) in GROUPS.items():
        if sub is None:
            groups[name] = summary["meta_test"]
        elif (run_dir / sub / "meta_test.json").is_file():
            groups[name] = json.loads((run_dir / sub / "meta_test.json").read_text())
    return {
        "summary": summary,
        "variant": variant(run_dir, summary),
        "rows": read_metrics(run_dir / "metrics.csv"),
        "groups": groups,
    }


def group_stats(runs: dict[str, dict], max_return: float, randoms: dict) -> list[dict]:
    """Per algorithm and group: seeds, before / after means, spread over seeds."""
    out = []
    by_algo: dict[str, list[dict]] = defaultdict(list)
    for run in runs.values():
        by_algo[run["variant"]].append(run)
    for algo in sorted(by_algo, key=lambda a: ALGOS.index(a) if a in ALGOS else 99):
        for group in GROUPS:
            have = [r for r in by_algo[algo] if group in r["groups"]]
            if not have:
                continue
            before = np.array([r["groups"][group]["return_by_episode"][0] for r in have])
            after = np.array([r["groups"][group]["return_posterior"] for r in have])
            n_tasks = {len(r["groups"][group].get("returns", [])) for r in have}
            k = {len(r["groups"][group]["return_by_episode"]) for r in have}
            rnd = randoms.get(group)
            out.append(
                {
                    "algo": algo,
                    "group": group,
                    "seeds": [int(r["summary"]["seed"]) for r in have],
                    "tasks": sorted(n_tasks),
                    "K": sorted(k),
                    "before_mean": float(before.mean()),
                    "after_mean": float(after.mean()),
                    "after_std": float(after.std(ddof=1)) if len(after) > 1 else None,
                    "after_min": float(after.min()),
                    "after_max": float(after.max()),
                    "after_by_seed": after.tolist(),
                    "share_of_max": float(after.mean() / max_return),
                    "x_random": None if rnd is None else float(after.mean() / rnd),
                }
            )
    return out


def targets(stats: list[dict], max_return: float, random_inside: float) -> list[dict]:
    """Issue 7's learning targets on the inside group, for each PEARL variant present, against
    the baselines of the same budget (``pearl-kl1-it60`` against ``sac-it60``) and, where they
    were run, the same observation (``pearl-kl1-state-upd2000`` against ``sac-state-upd2000``,
    else ``sac-upd2000``)."""
    names = sorted({r["algo"] for r in stats if r["algo"].startswith("pearl")})
    out = []
    for name in names:
        out += _targets_of(name, stats, max_return, random_inside)
    return out


def _targets_of(name: str, stats: list[dict], max_return: float, random_inside: float) -> list:
    s = {(r["algo"], r["group"]): r for r in stats}
    budget = BUDGET_SUFFIX.search(name).group(0)
    # the baselines with the same observation (-state, -pool) where they were run, else the
    # preset's (AE latent)
    obs = _observation(name)
    present = {r["algo"] for r in stats}
    sac, oracle = (
        a + obs + budget if a + obs + budget in present else a + budget
        for a in ("sac", "sac_oracle")
    )
    p, b, o = (s.get((a, "inside")) for a in (name, sac, oracle))
    if p is None:
        return []
    rows = [
        ("PEARL >= 90 % of the maximum", p["after_mean"] >= 0.9 * max_return,
         f"{p['share_of_max']:.1%}"),
        ("PEARL >= 1.5 x random", p["after_mean"] >= 1.5 * random_inside,
         f"{p['after_mean'] / random_inside:.2f} x"),
    ]  # fmt: skip
    if b is not None:
        gap = p["after_mean"] - b["after_mean"]
        if p["after_std"] is None or b["after_std"] is None:
            # one seed on either side: no spread to hold the gap against, so no verdict
            rows.append((f"PEARL above {sac} by more than the seed spread", None,
                         f"{gap:+.0f}, one seed: no spread"))  # fmt: skip
        else:
            spread = max(p["after_std"], b["after_std"])
            rows.append((f"PEARL above {sac} by more than the seed spread", gap > spread,
                         f"{gap:+.0f} vs spread {spread:.0f}"))  # fmt: skip
    if o is not None:
        rows.append(
            (f"PEARL within 10 % of {oracle}", p["after_mean"] >= 0.9 * o["after_mean"],
             f"{p['after_mean'] / o['after_mean']:.2f} x {oracle}")
        )  # fmt: skip
    return [
        {"target": t.replace("PEARL", name), "met": None if m is None else bool(m), "value": v}
        for t, m, v in rows
    ]


def _fmt(x: float | None, spec: str = ".0f") -> str:
    return "n/a" if x is None else format(x, spec)


def markdown_stats(stats: list[dict]) -> str:
    """The per-algorithm, per-group rows as a Markdown table (docs/results_history.md)."""
    lines = [
        "| algorithm | group | seeds | before (k = 1) | after (k = K) | std over seeds | "
        "min - max | % of max | x random |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in stats:
        lines.append(
            f"| {r['algo']} | {r['group']} | {', '.join(map(str, r['seeds']))} | "
            f"{r['before_mean']:.0f} | **{r['after_mean']:.0f}** | {_fmt(r['after_std'])} | "
            f"{r['after_min']:.0f} - {r['after_max']:.0f} | {r['share_of_max']:.1%} | "
            f"{_fmt(r['x_random'], '.2f')} |"
        )
    return "\n".join(lines)


def variant_styles(variants: set[str]) -> dict[str, tuple[str, str]]:
    """(colour, line style) per variant, shared by both figures so a variant looks alike in each.

    A variant's family is its name without the budget suffix and the KL weight (``pearl``,
    ``pearl-old``, ``sac``, ``sac_oracle``); the AE ablations (``-state``, ``-pool``) are drawn
    dashed. The shortest non-ablation variant of each family takes the family's colour from
    ``COLORS`` and a solid line, so a figure of one preset's runs (``pearl-kl1-upd2000-it60``,
    ``sac-upd2000-it60``, ...) reads like the first preset's; every other variant takes an
    ``EXTRA_COLORS`` colour in name order, dashed."""
    styles: dict[str, tuple[str, str]] = {}
    taken: set[str] = set()

    def family(v: str) -> str:
        return re.sub(r"-kl[\d.e+-]+", "", BUDGET_SUFFIX.sub("", v))

    for v in sorted((v for v in variants if not _observation(v)), key=lambda v: (len(v), v)):
        if family(v) in COLORS and family(v) not in taken:
            taken.add(family(v))
            styles[v] = (COLORS[family(v)], "-")
    for i, v in enumerate(sorted(v for v in variants if v not in styles)):
        styles[v] = (EXTRA_COLORS[i % len(EXTRA_COLORS)], "--")
    return styles


def plot_learning(runs: dict[str, dict], path: Path) -> Path:
    """Held-out evaluation return after adaptation vs env steps, colour = algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), dpi=110)
    styles = ("-", "--", ":", "-.")
    colors = {v: c for v, (c, _) in variant_styles({r["variant"] for r in runs.values()}).items()}
    for label, run in runs.items():
        s = run["summary"]
        key = "eval/test_return_posterior"
        pts = [(r["env_steps"], r[key]) for r in run["rows"] if r.get(key) is not None]
        if pts:
            x, y = zip(*pts)
            ax.plot(x, y, marker="o", markersize=3, label=label, color=colors[run["variant"]],
                    ls=styles[int(s["seed"]) % len(styles)])  # fmt: skip
    ax.set_xlabel("environment steps")
    ax.set_ylabel("held-out return, after adaptation")
    ax.set_title("BallLift meta-training (CPU preset), 4 held-out tasks x 2 episodes", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def plot_adaptation(runs: dict[str, dict], path: Path, randoms: dict[str, float]) -> Path:
    """Return vs trajectory k per group: mean over seeds, band = min - max over seeds.

    ``randoms``: group -> random-action reference return, drawn as a dotted line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [g for g in GROUPS if any(g in r["groups"] for r in runs.values())]
    fig, axes = plt.subplots(1, len(groups), figsize=(3.6 * len(groups), 3.4), dpi=110,
                             sharey=True, squeeze=False)  # fmt: skip
    # Every variant present, the preset's algorithms first.
    present = {r["variant"] for r in runs.values()}
    styles = variant_styles(present)
    variants = sorted(present, key=lambda v: (ALGOS.index(v) if v in ALGOS else len(ALGOS), v))
    for ax, group in zip(axes[0], groups):
        for algo in variants:
            ys = [
                np.asarray(r["groups"][group]["return_by_episode"], dtype=float)
                for r in runs.values()
                if r["variant"] == algo and group in r["groups"]
            ]
            if not ys or len({len(y) for y in ys}) != 1:
                continue
            y = np.stack(ys)
            k = np.arange(1, y.shape[1] + 1)
            color, ls = styles[algo]
            ax.plot(k, y.mean(0), marker="o", color=color, ls=ls, label=f"{algo} ({len(ys)})")
            if len(ys) > 1:
                ax.fill_between(k, y.min(0), y.max(0), color=color, alpha=0.15)
        if group in randoms:
            ax.axhline(randoms[group], color="grey", ls=":", lw=1.2, label="random (other sims)")
        ax.axvspan(0.5, 1.5, color="grey", alpha=0.12)
        k_max = max(
            len(r["groups"][group]["return_by_episode"])
            for r in runs.values()
            if group in r["groups"]
        )
        ax.set_xticks(range(1, k_max + 1))
        ax.set_title(GROUPS[group][1], fontsize=8)
        ax.set_xlabel("trajectory k on the new task (k = 1: z ~ prior)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("meta-test return (mean over seeds)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="finished run directories")
    parser.add_argument("--horizon", type=int, default=250, help="steps per episode")
    parser.add_argument(
        "--random", type=float, default=482.0, help="held-out return of random actions"
    )
    parser.add_argument(
        "--random-inside", type=float, default=372.0, help="train-split return of random actions"
    )
    parser.add_argument("--figures", type=Path, default=None, help="write the PNGs here")
    parser.add_argument("--json", type=Path, default=None, help="write every number here")
    args = parser.parse_args()
    if args.horizon < 1 or args.random <= 0 or args.random_inside <= 0:
        parser.error("--horizon must be >= 1 and the random references > 0")
    runs = {}
    for d in args.runs:
        run = load_run(d)
        s = run["summary"]
        runs[f"{run['variant']} s{s['seed']}"] = run
    max_return = MAX_REWARD_PER_STEP * args.horizon
    w = max(22, *(len(label) for label in runs))  # the label column fits the longest name
    header = (
        f"{'run':<{w}} {'env steps':>9} {'grad steps':>10} {'wall min':>8} "
        f"{'meta-test by k (held-out)':>28} {'% of max':>8} {'x random':>8} {'groups':>20}"
    )
    print(header)
    print("-" * len(header))
    for label, run in runs.items():
        s, mt = run["summary"], run["summary"]["meta_test"]
        by_k = " / ".join(f"{r:.0f}" for r in mt["return_by_episode"])
        after = mt["return_posterior"]
        print(
            f"{label:<{w}} {s['env_steps']:>9} {s['grad_steps']:>10} "
            f"{s['wall_time_s'] / 60:>8.1f} {by_k:>28} {after / max_return:>8.1%} "
            f"{after / args.random:>8.2f} {','.join(run['groups']):>20}"
        )
    randoms = {"inside": args.random_inside, "outside": args.random}
    stats = group_stats(runs, max_return, randoms)
    print()
    wa = max(18, *(len(r["algo"]) for r in stats)) if stats else 18
    print(
        f"{'algo':<{wa}} {'group':<8} {'seeds':<8} {'before k=1':>10} {'after k=K':>10} "
        f"{'std seeds':>9} {'min - max':>11} {'% of max':>8} {'x random':>8}"
    )
    for r in stats:
        print(
            f"{r['algo']:<{wa}} {r['group']:<8} {','.join(map(str, r['seeds'])):<8} "
            f"{r['before_mean']:>10.0f} {r['after_mean']:>10.0f} {_fmt(r['after_std']):>9} "
            f"{r['after_min']:>5.0f}-{r['after_max']:<5.0f} {r['share_of_max']:>8.1%} "
            f"{_fmt(r['x_random'], '.2f'):>8}"
        )
    print()
    print(markdown_stats(stats))
    checks = targets(stats, max_return, args.random_inside)
    if checks:
        print("\nrelease 0.1.0 targets (inside group):")
        for c in checks:
            verdict = {True: "met    ", False: "NOT met", None: "n/a    "}[c["met"]]
            print(f"  {verdict}  {c['target']}: {c['value']}")
    figures = {}
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        figures["curves"] = str(plot_learning(runs, args.figures / "meta_learning_curves.png"))
        figures["adapt"] = str(plot_adaptation(runs, args.figures / "meta_adaptation.png", randoms))
        print(f"figures: {figures['curves']}, {figures['adapt']}")
    if args.json is not None:
        payload = {
            "command": "python experiments/ball_lift/compare.py " + " ".join(sys.argv[1:]),
            "max_return": max_return,
            "random": randoms,
            "runs": {
                k: {
                    "run_dir": str(d),
                    "wall_time_s": r["summary"]["wall_time_s"],
                    "groups": {
                        g: {
                            "return_by_episode": m["return_by_episode"],
                            "return_posterior": m["return_posterior"],
                            "protocol": m.get("protocol"),
                        }
                        for g, m in r["groups"].items()
                    },
                }
                for (k, r), d in zip(runs.items(), args.runs)
            },
            "stats": stats,
            "targets": checks,
            "figures": figures,
        }
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(payload, indent=2))
        print(f"json: {args.json}")


if __name__ == "__main__":
    main()
