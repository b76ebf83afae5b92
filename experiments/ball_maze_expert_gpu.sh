#!/bin/bash
# Issue 17's faster ball_maze expert, on one GPU, within one job of limited length, continued by rerunning it:
#   1. the committed ball_maze_ft policy trained on (dense reward) at a shorter horizon, discount 0.97, where the
#      sparse terminal reward is worth 0.97^T: each step saved pays, and a lower entropy cost
#      (OUT/run, `python -m sgd_jax.experts train ... --resume` when OUT/run exists);
#   2. its latest checkpoint exported (OUT/ball_maze_fast.{msgpack,json}: its mode and sampled evaluations);
#   3. 400 successful trajectories drawn from it, actions sampled as A3C acts (OUT/set_sampled), and 400 of its mode
#      (OUT/set_mode); OUT/summary.json puts their mean lengths beside the MPC set's (MPC_SET, when recorded).
# Usage: experiments/ball_maze_expert_gpu.sh [OUT (runs/bm_expert_fast)] [SECONDS_FOR_THIS_JOB (540)]
# Settings through the environment: BMX_ENVS (2048), BMX_DISCOUNT (0.97), BMX_ENTROPY (0.003), BMX_INIT (ball_maze_ft),
#   BMX_STEPS (total env steps, 2000000000: the time limit stops it first), BMX_EPISODES (400), BMX_FLAGS (more
#   `experts train` flags), MPC_SET (sets/ball_maze_mpc).
# A smoke run on a CPU: BMX_ENVS=8 BMX_STEPS=4000 BMX_EPISODES=4 BMX_FLAGS="--eval-episodes 2" \
#   experiments/ball_maze_expert_gpu.sh runs/bmx_smoke 600
set -u
O=${1:-runs/bm_expert_fast}; LIMIT=${2:-540}
PY=${PY:-python3}; END=$(( $(date +%s) + LIMIT ))
ENVS=${BMX_ENVS:-2048}; EPISODES=${BMX_EPISODES:-400}; MPC=${MPC_SET:-sets/ball_maze_mpc}
mkdir -p "$O/logs"
left() { echo $(( END - $(date +%s) )); }
# the rollouts and export keep 150 s aside: the training stops (and checkpoints) that much before the job's end
T=$(( $(left) - 150 )); [ $T -ge 1 ] || { echo "error: no time left for training" >&2; exit 124; }
RESUME=""; [ -f "$O/run/config.json" ] && RESUME=--resume
$PY -m sgd_jax.experts train --task ball_maze --preset default --init-policy "${BMX_INIT:-ball_maze_ft}" \
  --a2c.num-envs $ENVS --a2c.discount "${BMX_DISCOUNT:-0.97}" --a2c.entropy-coef "${BMX_ENTROPY:-0.003}" \
  --a2c.value-warmup-updates 20 --total-steps "${BMX_STEPS:-2000000000}" --eval-every 20 --eval-episodes 64 \
  --time-limit $T --run-dir "$O/run" $RESUME ${BMX_FLAGS:-} > "$O/logs/train.log" 2>&1 \
  || { echo "error: training failed: $O/logs/train.log" >&2; tail -5 "$O/logs/train.log" >&2; exit 1; }
$PY -m sgd_jax.experts export --run-dir "$O/run" --out "$O/ball_maze_fast" --overwrite > "$O/logs/export.log" 2>&1 \
  || { echo "error: export failed: $O/logs/export.log" >&2; exit 1; }
for kind in sampled mode; do
  flag=""; [ $kind = sampled ] && flag=--sample
  $PY -m sgd_jax.experts rollout --policy "$O/ball_maze_fast.msgpack" --episodes $EPISODES $flag --successful-only \
    --batch-size $EPISODES --out "$O/set_$kind" --overwrite > "$O/logs/rollout_$kind.log" 2>&1 \
    || echo "rollout ($kind) failed: $O/logs/rollout_$kind.log" >&2
done
$PY - "$O" "$MPC" <<'EOF'
import json, sys
from pathlib import Path
out, mpc = Path(sys.argv[1]), Path(sys.argv[2])
def gen(path):
    meta = path / "meta.json"
    return json.loads(meta.read_text())["generator"] if meta.exists() else None
policy = json.loads((out / "ball_maze_fast.json").read_text())["meta"]
summary = {"env_steps": policy["env_steps"], "eval_mode": policy["eval"], "eval_sampled": policy.get("eval_sampled")}
for kind in ("sampled", "mode"):
    g = gen(out / f"set_{kind}")
    summary[f"set_{kind}"] = g and {k: g.get(k) for k in ("mean_length", "policy_success_rate", "episodes_attempted")}
g = gen(mpc)
summary["mpc_set"] = g and {"path": str(mpc), "mean_length": g.get("mean_length"), "success_rate": g.get("success_rate")}
(out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
print(json.dumps({k: summary[k] for k in ("env_steps", "set_sampled", "set_mode", "mpc_set")}))
EOF
