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
#   EARLY        tasks whose earlier checkpoints are exported too, as candidates for the sub-optimal set
#                (default "ant_maze"; written as RUNS_DIR/TASK/candidates/TASK_stepN, each with its evaluation in
#                its .json: copy the chosen one to POLICY_DIR/TASK_early.{msgpack,json})
#   EARLY_STEPS  "all" (default: every checkpoint kept) or env-step counts: for each, the last checkpoint at or
#                before it
set -euo pipefail
RUNS=${1:-runs/experts}
POLICIES=${2:-sgd_jax/experts/params}
TASKS=${TASKS:-"ant_target ant_maze ball_maze"}
PRESET=${PRESET:-paper}
EARLY=${EARLY:-ant_maze}
EARLY_STEPS=${EARLY_STEPS:-all}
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
  if [[ " $EARLY " == *" $task "* ]]; then
    if [ "$EARLY_STEPS" = all ]; then
      picked=all
    else
      saved=$(ls "$run/checkpoints" | grep -E '^[0-9]+$' | sort -n)
      picked=$(for want in $EARLY_STEPS; do echo "$saved" | awk -v w="$want" '$1 <= w' | tail -n 1; done | sort -un)
    fi
    echo "== $task: exporting the latest and earlier checkpoints ($(echo $picked)) to $run/candidates" >&2
    # One process, so the evaluation compiles once; $picked unquoted: one argument per step.
    # shellcheck disable=SC2086
    python -m sgd_jax.experts export --run-dir "$run" --checkpoint $picked latest \
      --out "$run/candidates/$task" --overwrite > /dev/null
    latest=$(ls "$run/checkpoints" | grep -E '^[0-9]+$' | sort -n | tail -n 1)
    cp "$run/candidates/${task}_step$latest.msgpack" "$POLICIES/$task.msgpack"
    cp "$run/candidates/${task}_step$latest.json" "$POLICIES/$task.json"
  else
    echo "== $task: exporting the latest checkpoint" >&2
    python -m sgd_jax.experts export --run-dir "$run" --out "$POLICIES/$task" --overwrite
  fi
done
