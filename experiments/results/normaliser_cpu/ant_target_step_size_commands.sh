set -x
cd /work/main
P=.venv/bin/python
[ -f sets/ant_target/meta.json ] || $P -m sgd_jax.experts sets --out sets --names ant_target
[ -f runs/diag/antbc/policy.msgpack ] || $P -m sgd_jax.pretrain --task ant_target --trajectories sets/ant_target --run-dir runs/diag/antbc --preset default --eval-episodes 32 --quiet
for v in "frozen_lr1e-4 --a2c.learning-rate 1e-4" "frozen_lr3e-5 --a2c.learning-rate 3e-5" "frozen --a2c.learning-rate 3e-4"; do
set -- $v; name=$1; shift
[ -f runs/diag/ant_$name/summary.done ] || { $P -m sgd_jax.train --task ant_target --method a2c --preset default --init-policy runs/diag/antbc --total-steps 320000 --updates-per-chunk 50 --eval-every 2 --eval-episodes 32 --a2c.obs-stats freeze --run-dir runs/diag/ant_$name "$@" && touch runs/diag/ant_$name/summary.done; }
done
