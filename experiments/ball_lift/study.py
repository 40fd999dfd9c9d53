"""BallLift study: every controller on the same four groups of unseen simulators, with rliable.

The groups (``GROUPS``; ``--tasks`` simulators each, 16 by default, the same for every
controller):

- ``inside``: new draws inside the training ranges (split ``train`` with task seed 5000, which
  no training set uses);
- ``outside``: the held-out split, at least one parameter outside the ranges (split ``test``,
  task seed 1000, the runs' own ``task.test_seed``);
- ``jelly``: the unseen material, every numeric parameter inside the ranges;
- ``finer``: the ``inside`` simulators on a solver grid twice as fine (``n_grid`` 96 against
  the preset's 48, four times the particles) with the observation grid unchanged: transfer
  across resolution, and whether a controller survives the display preset.

Parts:

``meta-test RUN_DIR ...``
    For each run, group and repeat r = 0 .. ``--repeats`` - 1, ``pearl-fluid-test`` with
    evaluation seed r (its reset seeds and z draws) into ``RUN_DIR/study/<group>/r<r>/``: K =
    ``--episodes`` trajectories per simulator. A finished repeat is skipped, so an interrupted
    part resumes where it stopped.
``controllers --out DIR [--only NAME ...]``
    The reference controllers on the same simulators, one episode per simulator and repeat,
    into ``DIR/<group>/<controller>.json`` (``study_controllers.py``): ``random`` and ``pd``
    by default; ``mpc_oracle`` and ``mpc_fair`` (the ceilings table's planners, minutes per
    episode) when named, resuming at the next episode after an interruption.
``report RUN_DIR ... [--controllers DIR] [--scores FILE ...] [--figures DIR] [--json FILE]``
    Per group and controller: the IQM of the normalised return (return / (11 x horizon)) of
    the last trajectory with its 95 % stratified-bootstrap interval over runs (scores averaged
    over the repeats), the same of the first trajectory (PEARL's prior z), the IQM under the
    seed's reward, the mean share of steps within 5 cm of the target, the ball-exit rate, and
    per-task paired differences (PEARL minus each baseline, on the same simulators), and,
    where an MPC row is there, each controller's IQM as a fraction of the MPC's. Figures:
    ``study_iqm.png`` (IQM with intervals, one panel per group) and ``study_profiles.png``
    (performance profiles); every caption states its runs, tasks and interval.
``scores RUN_DIR ... [--controllers DIR] --out FILE``
    Store the per-simulator scores of runs and controllers (each (repeats, tasks) array the
    report reads) in a JSON file, one entry per run and group, replacing an entry of the same
    name. ``report --scores FILE`` reads them back beside run directories, so a study can
    grow over sessions whose run directories are gone, its data in the repository.

Usage::

    python experiments/ball_lift/study.py meta-test RUNS/pearl_s0 RUNS/sac_s0 ...
    python experiments/ball_lift/study.py controllers --out outputs/study_controllers
    python experiments/ball_lift/study.py report RUNS/* --controllers outputs/study_controllers \\
        --figures docs/figures/results/study --json docs/figures/results/study/study.json
    python experiments/ball_lift/study.py scores RUNS/pearl_s1 --out SCORES.json
    python experiments/ball_lift/study.py report --scores SCORES.json
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time
from collections import defaultdict
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from experiments.ball_lift import stats, study_controllers
from experiments.ball_lift.common import write_json

#: Per group: (split, task seed, family parameters merged over the run's ``task.params``).
GROUPS: dict[str, tuple[str, int, dict[str, Any]]] = {
    "inside": ("train", 5000, {}),
    "outside": ("test", 1000, {}),
    "jelly": ("test", 1000, {"test_jelly_prob": 1.0, "test_outer_prob": 0.0}),
    "finer": ("train", 5000, {"solver": {"n_grid": 96, "max_particles": 16384}}),
}
#: The reward's bound per step, w_c + w_v (BallLiftConfig defaults).
MAX_REWARD_PER_STEP = 11.0


def _overrides(prefix: str, params: Mapping[str, Any]) -> list[str]:
    """Hydra ``+key=value`` overrides of a nested mapping under ``prefix``."""
    out = []
    for key, value in params.items():
        if isinstance(value, Mapping):
            out += _overrides(f"{prefix}.{key}", value)
        else:
            out.append(f"+{prefix}.{key}={value}")
    return out


def meta_test_commands(
    run: Path, groups: Sequence[str], repeats: int, tasks: int, episodes: int, test_cmd: str
) -> list[tuple[Path, list[str]]]:
    """(output dir, command) of every repeat of every group not yet written for ``run``."""
    jobs = []
    for group in groups:
        split, task_seed, params = GROUPS[group]
        for r in range(repeats):
            out = run / "study" / group / f"r{r}"
            if (out / "meta_test.json").exists():
                continue
            cmd = [
                test_cmd,
                f"checkpoint={run}",
                f"run_dir={out}",
                f"meta_test.split={split}",
                f"meta_test.seed={task_seed}",
                f"meta_test.num_tasks={tasks}",
                f"meta_test.num_episodes={episodes}",
                f"seed={r}",
                "logger.video=false",
                "logger.plots=false",
                "sim.cpu_max_num_threads=1",
                *_overrides("meta_test.task_params", params),
            ]
            jobs.append((out, cmd))
    return jobs


def run_meta_tests(args: argparse.Namespace) -> None:
    root = Path(__file__).resolve().parents[2]
    test_cmd = os.environ.get("PEARL_FLUID_TEST", str(root / ".venv" / "bin" / "pearl-fluid-test"))
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    for run in map(Path, args.runs):
        if not (run / "checkpoints").is_dir():
            raise SystemExit(f"{run} holds no checkpoints/: not a training run")
        for out, cmd in meta_test_commands(
            run, args.groups, args.repeats, args.tasks, args.episodes, test_cmd
        ):
            print(f"[study] {run.name}: {out.relative_to(run)}", flush=True)
            subprocess.run(cmd, check=True, env=env)


def run_controllers(args: argparse.Namespace) -> None:
    study_controllers.run_controllers(args, GROUPS)


def _horizon(run: Path) -> int:
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    return int(cfg["task"].get("max_episode_steps") or 250)


def load_runs(runs: Sequence[Path], groups: Sequence[str]) -> dict[str, dict[str, list]]:
    """group -> controller -> per run: dict of (repeats, tasks) arrays of the last and the
    first trajectory (``last``, ``first``, ``seed_last``, ``within``, ``exited``)."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        cap = MAX_REWARD_PER_STEP * _horizon(run)
        for group in groups:
            reps = sorted((run / "study" / group).glob("r*/meta_test.json"))
            if not reps:
                continue
            res = [json.loads(p.read_text()) for p in reps]
            algo = res[0]["algo"]
            last = np.array([[t["returns"][-1] for t in r["per_task"]] for r in res]) / cap
            first = np.array([[t["returns"][0] for t in r["per_task"]] for r in res]) / cap
            lengths = np.array([[t["lengths"][-1] for t in r["per_task"]] for r in res])
            seed_ret = [[t["metrics"]["reward_seed"][-1] for t in r["per_task"]] for r in res]
            within = [[t["metrics"]["within_5cm"][-1] for t in r["per_task"]] for r in res]
            exited = [[t["exited"][-1] for t in r["per_task"]] for r in res]
            out[group][algo].append(
                {
                    "last": last,
                    "first": first,
                    "seed_last": np.array(seed_ret) / cap,
                    "within": np.array(within) / np.maximum(lengths, 1),
                    "exited": np.array(exited, dtype=float),
                }
            )
    return out


def load_controllers(directory: Path, groups: Sequence[str], horizon: int) -> dict:
    """Same layout as ``load_runs``: one 'run' per repeat of each reference controller."""
    return study_controllers.load_controllers(directory, groups, MAX_REWARD_PER_STEP * horizon)


SCORE_KEYS = ("last", "first", "seed_last", "within", "exited")


def _run_meta(run: Path) -> dict[str, Any]:
    """What identifies a training run in a scores file: its name, algorithm, seed and budget."""
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    summary = run / "summary.json"
    steps = json.loads(summary.read_text()).get("env_steps") if summary.exists() else None
    return {
        "algo": (cfg.get("algo") or {}).get("name"),
        "seed": cfg.get("seed"),
        "iterations": (cfg.get("train") or {}).get("num_iterations"),
        "env_steps": steps,
    }


def save_scores(
    path: Path, data: Mapping[str, Mapping[str, list]], names: Mapping[int, str], meta: Mapping
) -> int:
    """Merge every (group, controller, run) of ``data`` into the scores file at ``path``.

    Args:
        path: the JSON file (created if missing).
        data: as :func:`load_runs` returns.
        names: ``id(run entry) -> name`` of each run entry (a run dir's name, or
            ``<controller>_r<repeat>`` for a reference controller).
        meta: ``name -> dict`` stored with the entry (algorithm, seed, budget).

    Returns:
        The number of entries written.
    """
    entries = json.loads(path.read_text())["entries"] if path.exists() else []
    new = []
    for group, ctrls in data.items():
        for controller, runs in ctrls.items():
            for run in runs:
                name = names[id(run)]
                new.append(
                    {
                        "group": group,
                        "controller": controller,
                        "name": name,
                        **dict(meta.get(name, {})),
                        "scores": {k: np.asarray(run[k]).tolist() for k in SCORE_KEYS},
                    }
                )
    replaced = {(e["group"], e["name"]) for e in new}
    kept = [e for e in entries if (e["group"], e["name"]) not in replaced]
    # One entry per line, so that adding or replacing a run changes only its own lines.
    stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.gmtime())
    lines = ",\n".join(json.dumps(e, default=float) for e in kept + new)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f'{{"written_utc": "{stamp}", "entries": [\n{lines}\n]}}\n')
    return len(new)


def load_scores(paths: Sequence[Path], groups: Sequence[str]) -> dict[str, dict[str, list]]:
    """The entries of scores files in the layout of :func:`load_runs`."""
    out: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for path in paths:
        for e in json.loads(Path(path).read_text())["entries"]:
            if e["group"] in groups:
                arrays = {k: np.asarray(e["scores"][k], dtype=float) for k in SCORE_KEYS}
                out[e["group"]][e["controller"]].append(arrays)
    return out


def run_scores(args: argparse.Namespace) -> None:
    runs = [Path(r) for r in args.runs]
    data: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    names: dict[int, str] = {}
    meta: dict[str, dict[str, Any]] = {}
    for run in runs:
        for group, ctrls in load_runs([run], args.groups).items():
            for controller, entries in ctrls.items():
                for entry in entries:
                    names[id(entry)] = run.name
                    data[group][controller].append(entry)
        meta[run.name] = _run_meta(run)
    if args.controllers:
        loaded = load_controllers(Path(args.controllers), args.groups, args.horizon)
        for group, ctrls in loaded.items():
            for controller, entries in ctrls.items():
                for r, entry in enumerate(entries):
                    names[id(entry)] = f"{controller}_r{r}"
                    meta[f"{controller}_r{r}"] = {"algo": controller, "repeat": r}
                    data[group][controller].append(entry)
    if not names:
        raise SystemExit("no study results found (run the meta-test part first)")
    n = save_scores(Path(args.out), data, names, meta)
    print(f"[study] {n} entries written to {args.out}")


def score_matrix(runs: list[dict[str, np.ndarray]], key: str) -> np.ndarray:
    """(runs, tasks): each run's score per task, averaged over its repeats."""
    return np.stack([r[key].mean(axis=0) for r in runs])


def summarize(data: Mapping[str, Mapping[str, list]], reps: int = 2000) -> dict[str, Any]:
    """Per group: per controller the IQMs with intervals and the means; paired differences of
    PEARL against every other controller on the same tasks."""
    report: dict[str, Any] = {}
    for group, ctrls in data.items():
        tasks = {score_matrix(runs, "last").shape[1] for runs in ctrls.values()}
        if len(tasks) != 1:
            raise SystemExit(f"group {group}: controllers ran on different task counts {tasks}")
        rows = {}
        for key in ("last", "first", "seed_last"):
            est = stats.interval_estimates(
                {c: score_matrix(r, key) for c, r in ctrls.items()}, reps=reps
            )
            for c in ctrls:
                rows.setdefault(c, {})[key] = est[c]["iqm"]
        for c, runs in ctrls.items():
            rows[c]["runs"] = len(runs)
            rows[c]["within"] = float(score_matrix(runs, "within").mean())
            rows[c]["exited"] = float(score_matrix(runs, "exited").mean())
        paired = {}
        if "pearl" in ctrls:
            for other in ctrls:
                if other != "pearl":
                    m, lo, hi, _ = stats.paired_differences(
                        score_matrix(ctrls["pearl"], "last"), score_matrix(ctrls[other], "last")
                    )
                    paired[other] = (m, lo, hi)
        # The share of each ceiling reached, IQM over IQM on the same simulators.
        ceilings = {}
        for mpc in (c for c in study_controllers.MPC if c in rows):
            ceiling = rows[mpc]["last"][0]
            ceilings[mpc] = {
                c: (float(row["last"][0] / ceiling) if ceiling > 0 else float("nan"))
                for c, row in rows.items()
                if c != mpc
            }
        scores = {c: score_matrix(r, "last") for c, r in ctrls.items()}
        report[group] = {
            "tasks": tasks.pop(),
            "controllers": rows,
            "paired_pearl_minus": paired,
            "fraction_of_ceiling": ceilings,
            "caption": stats.caption(scores),
        }
    return report


def _pct(t: Sequence[float], runs: int) -> str:
    """Point with its interval; a single run has none (the bootstrap resamples runs)."""
    if runs < 2:
        return f"{100 * t[0]:.1f} % (1 run)"
    return f"{100 * t[0]:.1f} % [{100 * t[1]:.1f}, {100 * t[2]:.1f}]"


#: Row order and names of the summary table: learners, then ceilings, then references.
TABLE_ROWS = {
    "pearl": "PEARL",
    "sac": "`sac`",
    "sac_oracle": "`sac_oracle`",
    "mpc_oracle": "MPC oracle",
    "mpc_fair": "MPC fair",
    "pd": "PD",
    "random": "random",
}


def summary_table(report: Mapping[str, Any]) -> str:
    """One markdown table of every group and controller (docs/results.md's summary): runs x
    simulators, the IQM return with its interval, the IQM under the seed's reward, the share
    of steps within 5 cm, the exit rate and the share of the MPC oracle's IQM."""
    lines = [
        "| group | controller | runs x simulators | IQM return (95 % CI) | IQM, seed's reward "
        "| within 5 cm | ball exits | of the MPC oracle's IQM |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for group, g in report.items():
        rows = g["controllers"]
        shares = g.get("fraction_of_ceiling", {}).get("mpc_oracle", {})
        order = [c for c in TABLE_ROWS if c in rows] + [c for c in rows if c not in TABLE_ROWS]
        for c in order:
            row, n = rows[c], rows[c]["runs"]
            share = f"{100 * shares[c]:.0f} %" if c in shares else "-"
            lines.append(
                f"| {group} | {TABLE_ROWS.get(c, c)} | {n} x {g['tasks']} | {_pct(row['last'], n)} "
                f"| {100 * row['seed_last'][0]:.1f} % | {100 * row['within']:.1f} % "
                f"| {100 * row['exited']:.0f} % | {share} |"
            )
    return "\n".join(lines)


def print_report(report: Mapping[str, Any]) -> None:
    for group, g in report.items():
        print(f"\n### {group}: {GROUPS[group][0]} split, {g['tasks']} simulators ({g['caption']})")
        print("\n| controller | runs | IQM return, last k | IQM return, k = 1 | IQM, seed's reward "
              "| within 5 cm | ball exits |")  # fmt: skip
        print("|---|---|---|---|---|---|---|")
        for c, row in g["controllers"].items():
            n = row["runs"]
            print(f"| {c} | {n} | {_pct(row['last'], n)} | {_pct(row['first'], n)} | "
                  f"{_pct(row['seed_last'], n)} | {100 * row['within']:.1f} % | "
                  f"{100 * row['exited']:.0f} % |")  # fmt: skip
        for other, (m, lo, hi) in g["paired_pearl_minus"].items():
            # An interval over tasks: valid with one run per controller too.
            print(f"\nPEARL minus {other}, per task: {100 * m:+.1f} [{100 * lo:+.1f}, "
                  f"{100 * hi:+.1f}] points of the maximum")  # fmt: skip
        for mpc, shares in g.get("fraction_of_ceiling", {}).items():
            listed = ", ".join(f"{c} {100 * v:.0f} %" for c, v in shares.items())
            print(f"\nIQM as a share of {mpc}'s on these simulators: {listed}")


def plot(data: Mapping[str, Mapping[str, list]], report: Mapping[str, Any], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    groups = list(report)
    fig, axes = plt.subplots(1, len(groups), figsize=(3.4 * len(groups), 3.6), squeeze=False)
    for ax, group in zip(axes[0], groups):
        rows = report[group]["controllers"]
        names = list(rows)
        pts = np.array([rows[c]["last"] for c in names]) * 100
        ax.barh(names, pts[:, 0], xerr=[pts[:, 0] - pts[:, 1], pts[:, 2] - pts[:, 0]],
                color="tab:blue", alpha=0.7, capsize=3)  # fmt: skip
        ax.set_xlim(0, 100)
        ax.set_xlabel("IQM return, % of the maximum")
        ax.set_title(f"{group}\n{textwrap.fill(report[group]['caption'], 42)}", fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "study_iqm.png", dpi=120)
    plt.close(fig)
    taus = np.linspace(0, 1, 51)
    fig, axes = plt.subplots(1, len(groups), figsize=(3.4 * len(groups), 3.6), squeeze=False)
    for ax, group in zip(axes[0], groups):
        scores = {c: score_matrix(r, "last") for c, r in data[group].items()}
        for c, (prof, band) in stats.performance_profiles(scores, taus).items():
            ax.plot(taus * 100, prof, label=c)
            ax.fill_between(taus * 100, band[0], band[1], alpha=0.2)
        ax.set_xlabel("return tau, % of the maximum")
        ax.set_ylabel("fraction of runs x tasks > tau")
        ax.set_title(f"{group}\n{textwrap.fill(report[group]['caption'], 42)}", fontsize=7)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "study_profiles.png", dpi=120)
    plt.close(fig)


def run_report(args: argparse.Namespace) -> None:
    runs = [Path(r) for r in args.runs]
    data = load_runs(runs, args.groups)
    for group, ctrls in load_scores([Path(p) for p in args.scores or []], args.groups).items():
        for controller, entries in ctrls.items():
            data[group][controller].extend(entries)
    if args.controllers:
        for group, ctrls in load_controllers(
            Path(args.controllers), args.groups, args.horizon
        ).items():
            data[group].update(ctrls)
    if not data:
        raise SystemExit("no study results found (run the meta-test part first)")
    report = summarize(data)
    print_report(report)
    print("\n### Summary\n\n" + summary_table(report))
    if args.figures:
        plot(data, report, Path(args.figures))
    if args.json:
        write_json(
            args.json,
            {"groups": report, "runs": [r.name for r in runs], "scores": args.scores or []},
        )


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("part", choices=("meta-test", "controllers", "report", "scores"))
    p.add_argument("runs", nargs="*", help="training run directories")
    p.add_argument("--groups", nargs="+", default=list(GROUPS), choices=list(GROUPS))
    p.add_argument("--tasks", type=int, default=16, help="simulators per group")
    p.add_argument("--repeats", type=int, default=3, help="episodes per k and simulator")
    p.add_argument("--episodes", type=int, default=3, help="K trajectories per simulator")
    p.add_argument("--horizon", type=int, default=250, help="steps per episode (controllers)")
    p.add_argument("--batch", type=int, default=4, help="controllers: envs per solver")
    p.add_argument("--out", help="controllers: output directory; scores: the scores file")
    p.add_argument(
        "--only",
        nargs="+",
        choices=study_controllers.ALL,
        help="controllers: these (default: random pd; the MPC rows when named)",
    )
    p.add_argument("--controllers", help="report: the controllers part's output directory")
    p.add_argument("--figures", help="report: directory of the figures")
    p.add_argument("--json", help="report: write every number here")
    p.add_argument("--scores", nargs="+", help="report: scores files to read beside the runs")
    args = p.parse_args(argv)
    for name in ("tasks", "repeats", "episodes", "horizon", "batch"):
        if getattr(args, name) < 1:
            p.error(f"--{name} must be >= 1")
    if args.part == "report" and not (args.runs or args.controllers or args.scores):
        p.error("report needs run directories, --controllers or --scores")
    if args.part in ("meta-test", "scores") and not args.runs and not args.controllers:
        p.error(f"{args.part} needs run directories")
    if args.part == "scores" and not args.out:
        p.error("scores needs --out (the scores file)")
    if args.part == "controllers" and not args.out:
        p.error("controllers needs --out")
    parts = {
        "meta-test": run_meta_tests,
        "controllers": run_controllers,
        "report": run_report,
        "scores": run_scores,
    }
    parts[args.part](args)


if __name__ == "__main__":
    main()
