#!/bin/bash
# The paper's figures on one GPU within one job of limited length, continued by rerunning it (every stage and curve
# resumes where it stopped): the trajectory sets they need if missing, the stages (one process per figure, task and
# stage kind, in parallel; a stage two curves or two figures share is built once, the others wait for it), then
# every curve as its own process sharing the GPU, each stopped with a checkpoint before the job's end, then each
# figure (OUT/fig_FIGURE.{json,png}).
# Usage: experiments/fig_gpu.sh FIGURE[,FIGURE...] [SECONDS_FOR_THIS_JOB (default 540)] [OUT (default runs/fig_FIGURE)]
#   FIGURE: baselines | subgoals | oncl | expert_comp (experiments/fig_FIGURE.py). Several, comma-separated, share one
#   OUT and its stages (e.g. baselines,subgoals: both ball_maze panels from one BC policy); their curves must have
#   distinct TASK/CURVE names (oncl and baselines both have ball_maze/subgoal, from other sets: refused).
# Run it from the directory holding sets/ (the repository root). The tasks through FIG_TASKS (default per figure:
# baselines, subgoals, oncl "ball_maze ant_target"; expert_comp "ball_maze"; ant_maze, 50M env steps a seed, only when
# named, e.g. FIG_TASKS=ant_maze); extra flags of the runners through FIG_FLAGS (e.g. FIG_FLAGS="--budget ant_target=5000000";
# a set named there, e.g. FIG_FLAGS="--set ball_maze=experiments/data/ball_maze_mpc48", is used instead of recording one).
# The curves stop FIG_PLOT_S seconds before the job's end, left for the plots (default 50; 150 with oncl, whose plot
# rolls out every ball_maze curve's final-ring episodes, 2000 steps each under the mode when it never succeeds: one
# 440 s job on an H200 ran out of its 50 s there).
set -u
HERE=$(cd "$(dirname "$0")" && pwd)
FIGS=${1:?usage: experiments/fig_gpu.sh FIGURE[,FIGURE...] [SECONDS] [OUT]}; LIMIT=${2:-540}; O=${3:-runs/fig_${FIGS//,/+}}
FIGS=${FIGS//,/ }; set -- $FIGS; MANY=$(( $# > 1 ))
defaults() { case $1 in baselines|subgoals|oncl) echo "ball_maze ant_target";; expert_comp) echo "ball_maze";;
  *) echo "error: FIGURE must be one of baselines subgoals oncl expert_comp, got '$1'" >&2; exit 2;; esac; }
for F in $FIGS; do defaults $F > /dev/null || exit 2; done
PY=${PY:-python3}; END=$(( $(date +%s) + LIMIT ))
mkdir -p $O/logs; t0=$(date +%s)
lap() { echo "[$1] at $(( $(date +%s) - t0 )) s"; }
export XLA_PYTHON_CLIENT_PREALLOCATE=false  # several processes share the GPU: each takes what it uses
tasks() { echo ${FIG_TASKS:-$(defaults $1)}; }
has() { case " $(tasks $1) " in *" $2 "*) return 0;; esac; return 1; }
run() { echo "$PY $HERE/fig_$1.py --out $O --seeds 3 ${FIG_FLAGS:-}"; }
tag() { [ $MANY = 1 ] && echo "$1-"; }
# the sets each figure's tasks read (experiments/fig_FIGURE.py)
need=""
for F in $FIGS; do
  has $F ant_target && need="$need ant_target"
  if has $F ball_maze; then
    case $F in baselines|subgoals) need="$need ball_maze_mpc";; oncl) need="$need ball_maze_rl";;
      expert_comp) need="$need ball_maze_rl ball_maze_mpc";; esac
  fi
  if has $F ant_maze; then
    case $F in expert_comp) need="$need ant_maze_optimal ant_maze_suboptimal";; *) need="$need ant_maze_suboptimal";; esac
  fi
done
need=$(echo $need | tr ' ' '\n' | sort -u)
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
# every figure's curves (the runner's own list: only its TASK/CURVE lines, an import may print to stdout)
all=""
for F in $FIGS; do
  for c in $($(run $F) --tasks $(tasks $F) --list-curves 2>/dev/null | grep -E '^[a-z_]+/[a-z0-9_]+$'); do
    case " $all " in *" $c "*) echo "error: two figures of $FIGS have the curve $c: run them into separate OUTs" >&2; exit 2;; esac
    all="$all $c"; eval "curves_$F=\"\${curves_$F:-} $c\""
  done
  eval "cs=\${curves_$F:-}"; [ -n "$cs" ] || { echo "error: fig_$F.py lists no curve for the tasks $(tasks $F)" >&2; exit 2; }
done
# the stages: one process per figure, task and stage kind, the kinds and tasks in parallel, one kind's stages one
# after another (a stage two curves or figures share is built once, the others wait for it and reuse it). One process
# per curve and kind put 27 at once on the card for baselines,subgoals on ball_maze: BC took 124 s there, 44 s alone.
pids=""
for F in $FIGS; do eval "cs=\${curves_$F:-}"; for t in $(for c in $cs; do echo ${c%%/*}; done | sort -u); do
  for k in bc value subgoals; do
    $(run $F) --tasks $t --kinds $k --stages-only > $O/logs/stage-$(tag $F)$t-$k.log 2>&1 & pids="$pids $!"
  done
done; done
wait $pids; lap stages; grep -h "stage .* built\|rror" $O/logs/stage-*.log
PLOT_S=${FIG_PLOT_S:-50}; case " $FIGS " in *" oncl "*) PLOT_S=${FIG_PLOT_S:-150};; esac
left=$(( END - $(date +%s) - PLOT_S )); pids=""
for F in $FIGS; do eval "cs=\${curves_$F:-}"; for c in $cs; do
  [ $left -gt 60 ] && { $(run $F) --tasks ${c%%/*} --only $c --time-limit $left > $O/logs/curve-$(tag $F)${c/\//-}.log 2>&1 & pids="$pids $!"; }
done; done
[ -n "$pids" ] && wait $pids; lap curves; grep -h '"curve"\|rror' $O/logs/curve-*.log
for F in $FIGS; do $(run $F) --tasks $(tasks $F) --plot-only > $O/logs/plot$( [ $MANY = 1 ] && echo "-$F").log 2>&1; done; lap plot
