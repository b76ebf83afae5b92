#!/bin/bash
# One of the paper's figures on one GPU within one job of limited length, continued by rerunning it (every stage and
# curve resumes where it stopped): the trajectory sets it needs if missing, the stages (one process per task and
# kind, in parallel), then every curve as its own process sharing the GPU, each stopped with a checkpoint before the
# job's end, then the figure (OUT/fig_FIGURE.{json,png}).
# Usage: experiments/fig_gpu.sh FIGURE [SECONDS_FOR_THIS_JOB (default 540)] [OUT (default runs/fig_FIGURE)]
#   FIGURE: baselines | subgoals | oncl | expert_comp (experiments/fig_FIGURE.py)
# Run it from the directory holding sets/ (the repository root). The tasks through FIG_TASKS (default per figure:
# baselines, subgoals, oncl "ball_maze ant_target"; expert_comp "ball_maze"; ant_maze, 50M env steps a seed, only when
# named, e.g. FIG_TASKS=ant_maze); extra flags of the runner through FIG_FLAGS (e.g. FIG_FLAGS="--budget ant_target=5000000";
# a set named there, e.g. FIG_FLAGS="--set ball_maze=experiments/data/ball_maze_mpc48", is used instead of recording one).
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
FIG=${1:?usage: experiments/fig_gpu.sh FIGURE [SECONDS] [OUT]}; LIMIT=${2:-540}; O=${3:-runs/fig_$FIG}
case $FIG in
  baselines|subgoals|oncl) DEFAULT="ball_maze ant_target";;
  expert_comp) DEFAULT="ball_maze";;
  *) echo "error: FIGURE must be one of baselines subgoals oncl expert_comp, got '$FIG'" >&2; exit 2;;
esac
PY=${PY:-python3}; TASKS=${FIG_TASKS:-$DEFAULT}; END=$(( $(date +%s) + LIMIT ))
mkdir -p $O/logs; t0=$(date +%s)
lap() { echo "[$1] at $(( $(date +%s) - t0 )) s"; }
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the GPU: each takes what it uses
has() { case " $TASKS " in *" $1 "*) return 0;; esac; return 1; }
# the sets each figure's tasks read (experiments/fig_FIGURE.py)
need=""
has ant_target && need="$need ant_target"
if has ball_maze; then
  case $FIG in baselines|subgoals) need="$need ball_maze_mpc";; oncl) need="$need ball_maze_rl";;
    expert_comp) need="$need ball_maze_rl ball_maze_mpc";; esac
fi
if has ant_maze; then
  case $FIG in expert_comp) need="$need ant_maze_optimal ant_maze_suboptimal";; *) need="$need ant_maze_suboptimal";; esac
fi
# a set given by `--set KEY=DIR` in FIG_FLAGS (KEY a task or a set's name) is not recorded
given=""; set -- ${FIG_FLAGS:-}
while [ $# -gt 0 ]; do [ "$1" = --set ] && [ $# -gt 1 ] && { given="$given ${2%%=*}"; shift; }; shift; done
for s in $need; do
  [ -f sets/$s/meta.json ] && continue
  case $s in ball_maze*) t=ball_maze;; ant_maze*) t=ant_maze;; *) t=$s;; esac
  case " $given " in *" $s "*|*" $t "*) continue;; esac
  if [ $s = ball_maze_mpc ]; then $PY -m sgd_jax.experts mpc --preset paper --out sets/ball_maze_mpc > $O/logs/set-mpc.log 2>&1
  else $PY -m sgd_jax.experts sets --out sets --names $s --batch-size 256 > $O/logs/set-$s.log 2>&1; fi
done
lap sets
RUN="$PY $HERE/fig_$FIG.py --out $O --seeds 3 ${FIG_FLAGS:-}"
pids=""
for t in $TASKS; do for k in bc value subgoals; do
  $RUN --tasks $t --kinds $k --stages-only > $O/logs/stage-$t-$k.log 2>&1 & pids="$pids $!"
done; done
wait $pids; lap stages; grep -h "stage\|rror" $O/logs/stage-*.log
if [ $FIG = baselines ]; then
  curves=""; for t in ant_target ball_maze ant_maze point_mass; do has $t && for m in subgoal a2c value_reward aggrevated; do curves="$curves $t/$m"; done; done
else  # the runner's own list (only its TASK/CURVE lines: an import may print to stdout)
  curves=$($RUN --tasks $TASKS --list-curves 2>/dev/null | grep -E '^[a-z_]+/[a-z0-9_]+$')
fi
left=$(( END - $(date +%s) - 50 )); pids=""
for c in $curves; do
  [ $left -gt 60 ] && { $RUN --tasks ${c%%/*} --only $c --time-limit $left > $O/logs/curve-${c/\//-}.log 2>&1 & pids="$pids $!"; }
done
[ -n "$pids" ] && wait $pids; lap curves; grep -h '"curve"\|rror' $O/logs/curve-*.log
$RUN --tasks $TASKS --plot-only > $O/logs/plot.log 2>&1; lap plot
