#!/usr/bin/env bash
# The ant_maze step-size check's setting (experiments/results/ant_maze_step_size_cpu/run.sh: 50 trajectories of the
# sub-optimal expert, `learn` with ours + a2c, 2 seeds x 256k at the default preset) at the preset's step size, with
# the critic learning alone for the first 100 of the 800 updates a seed (RESULTS.md, "A critic that learns first").
set -x
cd "$(dirname "$0")/../../.."  # the repository root
P=.venv/bin/python
[ -f sets/ant_maze_suboptimal_50/meta.json ] || { mkdir -p sets/amsub && $P -m sgd_jax.experts sets --out sets/amsub --names ant_maze_suboptimal --episodes 50 --batch-size 64 && mv sets/amsub/ant_maze_suboptimal sets/ant_maze_suboptimal_50; }
$P -m sgd_jax.learn --task ant_maze --trajectories sets/ant_maze_suboptimal_50 --n-goals 10 --compare a2c --seeds 2 --budget 256000 --eval-episodes 32 --a2c.value-warmup-updates 100 --run-dir runs/am_cpu/wu100_lr3e-4
