#!/usr/bin/env bash
# BallLift study, part 4: the two selectable meta-test groups of one finished run.
#   experiments/ball_lift/meta_test_groups.sh RUN_DIR [extra pearl-fluid-test overrides ...]
# writes RUN_DIR/meta_test_inside/ (new draws inside the training ranges: split=train with a
# task seed the training set never used) and RUN_DIR/meta_test_jelly/ (the unseen material:
# jelly jets, every numeric parameter inside the training ranges). The third group,
# extrapolation, is the run's own final meta-test (RUN_DIR/meta_test.json). The numbers in
# docs/results.md used: meta_test.num_tasks=8 meta_test.num_episodes=3 (40 - 100 s per group
# on the 2-core CPU). One thread, one at a
# time (the 2-core machine is shared); an existing output dir is refused by pearl-fluid-test.
set -euo pipefail
if [[ $# -lt 1 || ! -d "$1/checkpoints" ]]; then
    echo "usage: $0 RUN_DIR [overrides ...] (RUN_DIR must hold checkpoints/)" >&2
    exit 2
fi
run=$1
shift
root=$(cd "$(dirname "$0")/../.." && pwd)
test_cmd=${PEARL_FLUID_TEST:-$root/.venv/bin/pearl-fluid-test}
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
"$test_cmd" checkpoint="$run" run_dir="$run/meta_test_inside" meta_test.split=train \
    meta_test.seed=5000 logger.video=false "$@"
"$test_cmd" checkpoint="$run" run_dir="$run/meta_test_jelly" meta_test.split=test \
    +meta_test.task_params.test_jelly_prob=1.0 +meta_test.task_params.test_outer_prob=0.0 \
    logger.video=false "$@"
