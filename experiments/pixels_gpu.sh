#!/bin/bash
# BiMGame as the paper runs it, on one GPU, within one job of limited length, continued by rerunning it: 84x84
# frames end to end, the policy seeing a stack of frames.
#   1. the 400-trajectory MPC set (sets/ball_maze_mpc), recorded when missing;
#   2. pixel A2C's env-steps/s with the frame stack, beside the raw pixel env, on the same card
#      (benchmarks/train_throughput.py: OUT/throughput.json), once;
#   3. the state sub-goal model of the same set and schedule (experiments/fig_visualization.py: OUT/vis/), once:
#      its NMI / best-match against the rings, beside the pixel model's of step 4;
#   4. python -m sgd_jax.learn on pixels with the frame stack: sub-goals + u_psi on the frames rendered from the set's
#      states, BC of stacked frames, V_hat on frames, then every method from that clone (OUT/learn/summary.json).
#      Each RL run trains at most PIX_RL_SECONDS in a call (default: what the job has left, shared between the runs
#      still to train); a rerun continues every stage and run where it stopped.
# Usage: experiments/pixels_gpu.sh [OUT (default runs/pixels)] [SECONDS_FOR_THIS_JOB (default 540)]
# Run it from the repository root. Settings through the environment (defaults: the paper's scale):
#   PIX_SET (sets/ball_maze_mpc), PIX_PRESET (paper), PIX_SUBGOAL_PRESET (paper), PIX_ENVS (2048), PIX_STACK (4),
#   PIX_BUDGET (env steps a seed, 10000000), PIX_SEEDS (1), PIX_MAIN (learn's --method, subgoal_svdd), PIX_METHODS
#   ("subgoal a2c value_reward aggrevated", beside PIX_MAIN; "" for PIX_MAIN alone), PIX_THROUGHPUT_STEPS (4000000;
#   0 skips step 2), PIX_VIS (1; 0 skips step 3), PIX_EVAL_EPISODES (64), PIX_FLAGS (more learn flags, e.g.
#   "--a2c.learning-rate 3e-5"). One method on its own, from the stages it needs only (aggrevated: BC and V_hat):
#   PIX_MAIN=aggrevated PIX_METHODS= PIX_THROUGHPUT_STEPS=0 PIX_VIS=0 experiments/pixels_gpu.sh runs/pixels_agg.
#   A smoke run on a CPU: PIX_SET=experiments/data/ball_maze_mpc48 PIX_PRESET=tiny
#   PIX_SUBGOAL_PRESET=tiny PIX_ENVS=8 PIX_BUDGET=400 PIX_THROUGHPUT_STEPS=800 PIX_EVAL_EPISODES=2 PIX_OBS=state
#   (PIX_OBS=state: the same steps on states, since the conv nets' sub-goal learning takes hours on a CPU).
set -u
O=${1:-runs/pixels}; LIMIT=${2:-540}
PY=${PY:-python3}; END=$(( $(date +%s) + LIMIT )); t0=$(date +%s)
SET=${PIX_SET:-sets/ball_maze_mpc}; PRESET=${PIX_PRESET:-paper}; SGP=${PIX_SUBGOAL_PRESET:-paper}
ENVS=${PIX_ENVS:-2048}; STACK=${PIX_STACK:-4}; BUDGET=${PIX_BUDGET:-10000000}; SEEDS=${PIX_SEEDS:-1}
MAIN=${PIX_MAIN:-subgoal_svdd}; METHODS=${PIX_METHODS-subgoal a2c value_reward aggrevated}; TSTEPS=${PIX_THROUGHPUT_STEPS:-4000000}
EPISODES=${PIX_EVAL_EPISODES:-64}; OBS=${PIX_OBS:-pixels}
mkdir -p "$O/logs"
lap() { echo "[$1] at $(( $(date +%s) - t0 )) s"; }
left() { echo $(( END - $(date +%s) )); }
# bounded MARGIN CMD...: CMD under what the job has left less MARGIN seconds (TERM, then KILL 20 s later); skipped
# (rc 124) when nothing is left, since `timeout 0` would mean no limit at all
bounded() { local t=$(( $(left) - $1 )); shift; [ $t -ge 1 ] || return 124; timeout -k 20 $t "$@"; }
if [ ! -f "$SET/meta.json" ]; then
  bounded 60 $PY -m sgd_jax.experts mpc --preset paper --out "$SET" > "$O/logs/set.log" 2>&1 \
    || { echo "error: recording $SET failed or ran out of time: $O/logs/set.log" >&2; exit 1; }
fi
lap set
if [ "$TSTEPS" != 0 ] && [ ! -f "$O/throughput.json" ]; then
  bounded 60 $PY benchmarks/train_throughput.py --task ball_maze --frame-stack $STACK --obs $OBS --num-envs $ENVS \
    --unroll 20 --steps $TSTEPS --contenders raw,a2c_loop --out "$O/throughput.json" > "$O/logs/throughput.log" 2>&1 \
    || echo "throughput: stopped or failed (rc $?): $O/logs/throughput.log" >&2
fi
lap throughput
if [ "${PIX_VIS:-1}" != 0 ] && [ ! -f "$O/vis/fig_visualization.json" ]; then
  bounded 60 $PY experiments/fig_visualization.py --out "$O/vis" --tasks ball_maze --set "ball_maze=$SET" \
    --subgoal-preset $SGP --obs state > "$O/logs/vis.log" 2>&1 || echo "vis: stopped or failed (rc $?): $O/logs/vis.log" >&2
fi
lap vis
# the RL runs still to train share what is left (the stages come first on a first call: half of it for them)
n=$(( $(echo $METHODS | wc -w) + 1 )); done_runs=0
for m in $MAIN $METHODS; do
  [ -f "$O/learn/rl-$m/metrics.jsonl" ] && $PY -c "import sys;from sgd_jax.pipeline.curves import is_complete;sys.exit(0 if is_complete('$O/learn/rl-$m', $BUDGET * $SEEDS) else 1)" 2>/dev/null && done_runs=$(( done_runs + 1 ))
done
todo=$(( n - done_runs )); [ $todo -lt 1 ] && todo=1
# each run's share keeps 60 s aside for its compile and final evaluation
budget_s=$(( $(left) - 60 )); [ -f "$O/learn/summary.json" ] || [ -d "$O/learn/rl-$MAIN" ] || budget_s=$(( budget_s / 2 ))
PER=${PIX_RL_SECONDS:-$(( budget_s / todo - 60 ))}; [ $PER -lt 1 ] && PER=1
RESUME=""; [ -f "$O/learn/learn.json" ] && RESUME=--resume
bounded 30 $PY -m sgd_jax.learn --task ball_maze --env.obs_type $OBS --frame-stack $STACK \
  --trajectories "$SET" --n-goals 4 --preset $PRESET --subgoal-preset $SGP --method $MAIN ${METHODS:+--compare $METHODS} \
  --budget $BUDGET --seeds $SEEDS --eval-episodes $EPISODES --a2c.num-envs $ENVS --a2c.unroll-length 20 \
  --a2c.value-warmup-updates 100 --time-limit $PER --run-dir "$O/learn" $RESUME ${PIX_FLAGS:-} \
  > "$O/logs/learn.log" 2>&1
rc=$?
[ $rc = 0 ] || echo "learn: stopped or failed (rc $rc; 124: out of time, rerun to continue): $O/logs/learn.log" >&2
lap learn
grep -h "stage .* built\|stage .* reused\|success rate\|stopped at\|rror" "$O/logs/learn.log"
# 0: every method trained to its budget and evaluated (OUT/learn/summary.json); otherwise learn's status
exit $rc
