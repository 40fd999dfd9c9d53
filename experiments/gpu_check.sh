#!/usr/bin/env bash
# The GPU check of pearl-fluid, in at most 8 minutes on one CUDA GPU: the CUDA tests, the
# three benchmarks on CUDA, and a 3-iteration BallLift meta-training run at the GPU preset.
# Every step has its own time limit, so one hung step cannot eat the others' time; the
# summary table (step, exit status, seconds, last line of output) goes to the terminal and to
# $OUT_DIR/summary.md, each step's full output to $OUT_DIR/<step>.log.
#
#   experiments/gpu_check.sh                 # uses .venv/bin/python (make setup with a CUDA torch)
#   PYTHON=python OUT_DIR=outputs/gpu experiments/gpu_check.sh
set -uo pipefail
cd "$(dirname "$0")/.."
PYTHON=${PYTHON:-.venv/bin/python}
OUT_DIR=${OUT_DIR:-outputs/gpu_check}
mkdir -p "$OUT_DIR"
SUMMARY="$OUT_DIR/summary.md"

{
  echo "# pearl-fluid GPU check ($(date -u '+%Y-%m-%d %H:%M UTC'), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown))"
  echo
  echo '```'
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>&1 | head -2
  "$PYTHON" -c "import torch; print('torch', torch.__version__, 'cuda', torch.cuda.is_available())" 2>&1 | tail -1
  echo '```'
  echo
  echo "| step | exit | seconds | last line |"
  echo "|---|---|---|---|"
} > "$SUMMARY"

step() {  # step NAME LIMIT_S COMMAND...
  local name=$1 limit=$2
  shift 2
  local t0=$SECONDS
  timeout "$limit" "$@" > "$OUT_DIR/$name.log" 2>&1
  local rc=$?
  local last
  last=$(grep -v '^\s*$' "$OUT_DIR/$name.log" | tail -1 | tr '|' '/' | cut -c1-160)
  echo "| $name | $rc$([ "$rc" = 124 ] && echo ' (time limit)') | $((SECONDS - t0)) | $last |" >> "$SUMMARY"
  return "$rc"
}

# Taichi falls back to the CPU when it finds no CUDA: the solver benchmarks would then time the
# CPU under a CUDA label, so they run only once this step has seen the CUDA backend itself.
step taichi_cuda 30 "$PYTHON" -c "
from pearl_fluid.sim.runtime import init_taichi, taichi_arch
init_taichi('cuda')
print('taichi arch', taichi_arch())
raise SystemExit(0 if taichi_arch() == 'cuda' else 1)"
taichi_rc=$?
step cuda_tests 80 "$PYTHON" -m pytest -m gpu -q -p no:cacheprovider
if [ "$taichi_rc" = 0 ]; then
  step bench_solver 70 "$PYTHON" experiments/bench_solver.py --arch cuda --quick
  step bench_solver_3d 60 "$PYTHON" experiments/bench_solver.py --arch cuda --quick --dim 3 \
    --envs 1 8
  step bench_env 70 "$PYTHON" experiments/bench_env.py --arch cuda --quick
else
  echo "| bench_solver, bench_solver_3d, bench_env | skipped | 0 | Taichi has no CUDA backend here |" >> "$SUMMARY"
fi
step bench_sac 70 "$PYTHON" experiments/bench_sac.py --device cuda --quick
step train_gpu_preset 100 "$PYTHON" -c "from pearl_fluid.cli import train_main; train_main()" \
  experiment=ball_lift_gpu \
  train.num_iterations=3 train.eval_every=3 train.checkpoint_every=3 logger.mode=disabled \
  logger.video=false logger.progress=false "run_dir=$OUT_DIR/train_gpu_preset"

if [ -f "$OUT_DIR/train_gpu_preset/metrics.csv" ]; then
  {
    echo
    echo "GPU preset, seconds per phase (metrics.csv of the 3-iteration run):"
    echo '```'
    "$PYTHON" - "$OUT_DIR/train_gpu_preset/metrics.csv" <<'EOF'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
keys = [k for k in rows[0] if k.startswith("time/") or k.startswith("rate/")]
print("iteration " + " ".join(keys))
for r in rows:
    print(r["iteration"] + " " + " ".join(r.get(k) or "-" for k in keys))
EOF
    echo '```'
  } >> "$SUMMARY"
fi
cat "$SUMMARY"
