set -x
cd /work/main
P=.venv/bin/python
[ -f sets/ant_maze_suboptimal_50/meta.json ] || { mkdir -p sets/amsub && $P -m sgd_jax.experts sets --out sets/amsub --names ant_maze_suboptimal --episodes 50 --batch-size 64 && mv sets/amsub/ant_maze_suboptimal sets/ant_maze_suboptimal_50; }
for lr in 3e-4 3e-5; do
  $P -m sgd_jax.learn --task ant_maze --trajectories sets/ant_maze_suboptimal_50 --n-goals 10 --compare a2c --seeds 2 --budget 256000 --eval-episodes 32 --a2c.learning-rate $lr --run-dir runs/am_cpu/lr$lr
done
