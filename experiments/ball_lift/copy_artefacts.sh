#!/usr/bin/env bash
# Copy the small artefacts of finished BallLift runs into docs/figures/results/runs/<variant>_s<seed>/
# (config, metrics, summary, meta-test JSON and per-task CSV, plots, evaluation MP4, and the
# meta_test_inside/ and meta_test_jelly/ groups when present; never checkpoints or wandb dirs).
#   experiments/ball_lift/copy_artefacts.sh RUN_DIR [RUN_DIR ...]
set -euo pipefail
root=$(cd "$(dirname "$0")/../.." && pwd)
for run in "$@"; do
    [[ -f $run/summary.json ]] || { echo "$run: no summary.json (not a finished run)" >&2; exit 2; }
    # <variant>_s<seed>, the label of compare.py: pearl-old for PEARL without
    # train.posterior_from_start (the old collection schedule), else the algorithm.
    name=$(cd "$root/experiments/ball_lift" && "$root/.venv/bin/python" -c '
import json, sys
from pathlib import Path
from compare import variant
run = Path(sys.argv[1])
s = json.loads((run / "summary.json").read_text())
print(variant(run, s) + "_s" + str(s["seed"]))' "$run")
    dest=$root/docs/figures/results/runs/$name
    mkdir -p "$dest"
    for f in config.yaml metrics.csv summary.json meta_test.json meta_test_tasks.csv \
        adaptation.png learning_curve.png eval_episode.mp4; do
        [[ -f $run/$f ]] && cp "$run/$f" "$dest/"
    done
    for g in meta_test_inside meta_test_jelly; do
        if [[ -d $run/$g ]]; then
            mkdir -p "$dest/$g"
            for f in meta_test.json meta_test_tasks.csv adaptation.png; do
                [[ -f $run/$g/$f ]] && cp "$run/$g/$f" "$dest/$g/"
            done
        fi
    done
    echo "$run -> $dest"
done
