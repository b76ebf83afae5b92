#!/usr/bin/env bash
# The ant_maze step-size check at CPU scale (RESULTS.md, "The step size on ant_maze at CPU scale"): records 50
# trajectories of the sub-optimal expert, then `learn` (ours + a2c, 2 seeds x 256k) at step sizes 3e-4 and 3e-5.
set -x
cd "$(dirname "$0")/../../.."  # the repository root
P=.venv/bin/python
[ -f sets/ant_maze_suboptimal_50/meta.json ] || { mkdir -p sets/amsub && $P -m sgd_jax.experts sets --out sets/amsub --names ant_maze_suboptimal --episodes 50 --batch-size 64 && mv sets/amsub/ant_maze_suboptimal sets/ant_maze_suboptimal_50; }
for lr in 3e-4 3e-5; do
  $P -m sgd_jax.learn --task ant_maze --trajectories sets/ant_maze_suboptimal_50 --n-goals 10 --compare a2c --seeds 2 --budget 256000 --eval-episodes 32 --a2c.learning-rate $lr --run-dir runs/am_cpu/lr$lr
done
