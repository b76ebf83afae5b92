"""The committed Ant experts evaluated in the model they were trained in (``fuse_static=False``) and in
``fuse_static=True`` (the default since this check; the same episodes).

``AntConfig.fuse_static`` compiles the Ant with MuJoCo's ``fusestatic`` (the four jointless hip bodies merged into
the torso: the same rigid bodies, a shallower tree; ``benchmarks/README.md``): C MuJoCo gives the same trajectory to
1e-9, MJX in float32 differs in the last digits, so trajectories part after a while. Before such a model becomes the
default, the issue asks that the committed policies be re-evaluated in it. For each committed Ant policy this
rolls out the same ``--episodes`` starts (one key) under the policy's mode and with sampled actions, in each model,
and writes the success rates and mean lengths to a JSON (``--out``)::

    python experiments/ant_fuse_static_experts.py --episodes 128 \
        --out experiments/results/ant_fuse_static_experts_cpu/experts.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import jax
import numpy as np

from sgd_jax.experts import rl
from sgd_jax.train.policy import load_policy

POLICIES = ("ant_target", "ant_maze", "ant_maze_early")


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--policies", nargs="+", default=list(POLICIES))
    p.add_argument("--episodes", type=int, default=128)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    rows = []
    out = Path(args.out)
    for name in args.policies:
        base = load_policy(name)
        for fuse in (False, True):
            env = {**dict(base.cfg.env), "fuse_static": fuse}
            policy = dataclasses.replace(base, cfg=dataclasses.replace(base.cfg, env=env))
            for deterministic in (True, False):
                t0 = time.perf_counter()
                tset = rl.rollout_policy(
                    policy, args.episodes, jax.random.PRNGKey(args.seed), deterministic=deterministic
                )
                row = {
                    "policy": name,
                    "fuse_static": fuse,
                    "actions": "mode" if deterministic else "sampled",
                    "episodes": tset.num_trajectories,
                    "success_rate": float(np.mean(tset.success)),
                    "mean_length": float(np.mean(tset.lengths)),
                    "seconds": time.perf_counter() - t0,
                }
                rows.append(row)
                print(json.dumps(row), file=sys.stderr, flush=True)
                result = {
                    "experiment": "ant_fuse_static_experts",
                    "backend": jax.default_backend(),
                    "device": jax.devices()[0].device_kind,
                    "jax": jax.__version__,
                    "python": platform.python_version(),
                    "argv": sys.argv[1:] if argv is None else argv,
                    "rows": rows,
                }
                out.parent.mkdir(parents=True, exist_ok=True)
                out.write_text(json.dumps(result, indent=2) + "\n")  # after every row: a cut run keeps its rows


if __name__ == "__main__":
    main()
