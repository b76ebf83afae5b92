#!/usr/bin/env bash
# Trains the dense-reward A2C experts (paper preset: one GPU) and exports their policies, small enough to commit.
#
#   experiments/train_experts.sh [RUNS_DIR] [POLICY_DIR]        # defaults: runs/experts sgd_jax/experts/params
#
# Then `python -m sgd_jax.experts sets --out sets` records the paper's trajectory sets from the exported policies
# (any machine, minutes). Environment variables:
#   TASKS        tasks to train (default "ant_target ant_maze ball_maze")
#   PRESET       size preset (default paper)
#   LIMIT_<TASK> wall-clock allowance in seconds per task, e.g. LIMIT_ANT_MAZE=600 (default 0: the preset's steps);
#                a stopped run continues with `python -m sgd_jax.experts train ... --resume`
#   EARLY        tasks whose early checkpoints are exported too, as candidates for the sub-optimal set
#                (default "ant_maze"; written as POLICY_DIR/TASK_stepN)
#   EARLY_STEPS  for each of these env-step counts, the last checkpoint at or before it is exported
#                (default "10000000 20000000 30000000")
set -euo pipefail
RUNS=${1:-runs/experts}
POLICIES=${2:-sgd_jax/experts/params}
TASKS=${TASKS:-"ant_target ant_maze ball_maze"}
PRESET=${PRESET:-paper}
EARLY=${EARLY:-ant_maze}
EARLY_STEPS=${EARLY_STEPS:-"10000000 20000000 30000000"}
mkdir -p "$RUNS" "$POLICIES"
for task in $TASKS; do
  limit_var="LIMIT_${task^^}"
  limit=${!limit_var:-0}
  run="$RUNS/$task"
  keep=3
  if [[ " $EARLY " == *" $task "* ]]; then keep=1000; fi
  echo "== $task: training (preset $PRESET, time limit ${limit}s)" >&2
  python -m sgd_jax.experts train --task "$task" --preset "$PRESET" --run-dir "$run" \
    --time-limit "$limit" --keep-checkpoints "$keep"
  echo "== $task: exporting the latest checkpoint" >&2
  python -m sgd_jax.experts export --run-dir "$run" --out "$POLICIES/$task" --overwrite
  if [[ " $EARLY " == *" $task "* ]]; then
    saved=$(ls "$run/checkpoints" | grep -E '^[0-9]+$' | sort -n)
    for want in $EARLY_STEPS; do
      step=$(echo "$saved" | awk -v w="$want" '$1 <= w' | tail -n 1)
      if [ -z "$step" ]; then continue; fi
      echo "== $task: exporting early checkpoint $step" >&2
      python -m sgd_jax.experts export --run-dir "$run" --checkpoint "$step" --out "$POLICIES/${task}_step$step" \
        --overwrite
    done
  fi
done
