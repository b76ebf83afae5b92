set -x
cd /work/main
P=.venv/bin/python
[ -f runs/diag/bc/policy.msgpack ] || $P -m sgd_jax.pretrain --task ball_maze --trajectories experiments/data/ball_maze_mpc48 --run-dir runs/diag/bc --preset default --eval-episodes 32 --quiet
for v in "lr1e-10 --a2c.learning-rate 1e-10 --a2c.obs-stats refit" "lr1e-10_frozen --a2c.learning-rate 1e-10 --a2c.obs-stats freeze" "base --a2c.obs-stats refit" "frozen --a2c.obs-stats freeze"; do
set -- $v; name=$1; shift
[ -f runs/diag/bm_$name/summary.done ] || { $P -m sgd_jax.train --task ball_maze --method a2c --preset default --init-policy runs/diag/bc --a2c.unroll-length 20 --a2c.gae-lambda 1.0 --total-steps 384000 --updates-per-chunk 25 --eval-every 3 --eval-episodes 32 --run-dir runs/diag/bm_$name "$@" && touch runs/diag/bm_$name/summary.done; }
done
