#!/bin/bash
# fig:baselines on one GPU within one job of limited length, continued by rerunning it (every stage and curve
# resumes where it stopped): the MPC set if missing, the stages of both tasks in parallel (one process per task and
# kind), then the 8 curves as 8 processes sharing the GPU, each stopped with a checkpoint before the job's end, then
# the figure. Usage: experiments/fig_baselines_gpu.sh [SECONDS_FOR_THIS_JOB (default 540)] [OUT (runs/fig_baselines)]
# Run it from the directory holding sets/ (the repository root). Extra fig_baselines flags through FB_FLAGS (e.g. FB_FLAGS="--budget ant_target=5000000");
# the tasks through FB_TASKS (default "ball_maze ant_target"; FB_TASKS=ball_maze runs that panel alone).
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
PY=${PY:-python3}; TASKS=${FB_TASKS:-ball_maze ant_target}; LIMIT=${1:-540}; O=${2:-runs/fig_baselines}; END=$(( $(date +%s) + LIMIT ))
mkdir -p $O/logs; t0=$(date +%s)
lap() { echo "[$1] at $(( $(date +%s) - t0 )) s"; }
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the GPU: each takes what it uses
case " $TASKS " in *" ball_maze "*) [ -f sets/ball_maze_mpc/meta.json ] || $PY -m sgd_jax.experts mpc --preset paper --out sets/ball_maze_mpc > $O/logs/set-mpc.log 2>&1;; esac
case " $TASKS " in *" ant_target "*) [ -f sets/ant_target/meta.json ] || $PY -m sgd_jax.experts sets --out sets --names ant_target --batch-size 256 > $O/logs/set-ant.log 2>&1;; esac
lap sets
FB="$PY $HERE/fig_baselines.py --out $O --seeds 3 ${FB_FLAGS:-}"
pids=""
for t in $TASKS; do for k in bc value subgoals; do
  $FB --tasks $t --kinds $k --stages-only > $O/logs/stage-$t-$k.log 2>&1 & pids="$pids $!"
done; done
wait $pids; lap stages; grep -h "stage\|rror" $O/logs/stage-*.log
left=$(( END - $(date +%s) - 50 )); pids=""
for c in ant_target/subgoal ant_target/a2c ant_target/value_reward ant_target/aggrevated \
         ball_maze/subgoal ball_maze/a2c ball_maze/value_reward ball_maze/aggrevated; do
  case " $TASKS " in *" ${c%%/*} "*) ;; *) continue;; esac
  [ $left -gt 60 ] && { $FB --tasks ${c%%/*} --only $c --time-limit $left > $O/logs/curve-${c/\//-}.log 2>&1 & pids="$pids $!"; }
done
[ -n "$pids" ] && wait $pids; lap curves; grep -h '"curve"\|rror' $O/logs/curve-*.log
$FB --tasks $TASKS --plot-only > $O/logs/plot.log 2>&1; lap plot
