"""What `fuse_static=True` (the hip bodies merged into the torso) does to the Ant tasks' MJX physics: one control step
from the same state, fused against the unfused model (`fuse_static=False`), at float32.

    python benchmarks/ant_fuse_parity.py [--envs 16] [--steps 20] [--out FILE.json]

For each task, `--envs` envs reset by both models from the same keys (their observations compared), then stepped
`--steps` times under the same uniform random actions by the unfused model; at each step the fused model takes
the unfused model's state (qpos, qvel and the solver's warm start) and the same action, and the largest |difference| of
the two next observations (29 numbers: positions, then velocities) is recorded, as are the torso positions' alone.
C MuJoCo's double-precision agreement is a test (`tests/test_ant.py`); this is the float32 MJX side, the same on
every device up to its rounding. Writes `results/ant_fuse_parity_<device>.json`.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax
import jax.numpy as jp
import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from _common import default_out, describe_device, write_json  # noqa: E402

import envs_mjx  # noqa: E402


def parity(task: str, envs: int, steps: int) -> dict:
    """One-step differences of `task` fused against its unfused model (see the module docstring)."""
    plain, fused = envs_mjx.make(task, fuse_static=False), envs_mjx.make(task, fuse_static=True)
    keys = jax.random.split(jax.random.PRNGKey(0), envs)
    xa, xb = jax.jit(jax.vmap(plain.reset))(keys), jax.jit(jax.vmap(fused.reset))(keys)
    step_a, step_b = jax.jit(jax.vmap(plain.step)), jax.jit(jax.vmap(fused.step))
    reset_diff = float(jp.abs(xa.obs - xb.obs).max())
    obs_diff, xy_diff = [], []
    for t in range(steps):
        action = jax.random.uniform(jax.random.PRNGKey(t + 1), (envs, 8), minval=-1.0, maxval=1.0)
        ya = step_a(xa, action)
        ps = xa.pipeline_state
        same = xb.pipeline_state.replace(qpos=ps.qpos, qvel=ps.qvel, qacc_warmstart=ps.qacc_warmstart)
        yb = step_b(xb.replace(pipeline_state=same), action)
        obs_diff.append(float(jp.abs(ya.obs - yb.obs).max()))
        xy_diff.append(float(jp.abs(ya.obs[:, :2] - yb.obs[:, :2]).max()))
        xa, xb = ya, yb
    return {
        "bodies": [int(plain.mj_model.nbody), int(fused.mj_model.nbody)],
        "reset_obs_max_abs_diff": reset_diff,
        "one_step_obs_max_abs_diff": max(obs_diff),
        "one_step_obs_median_abs_diff": float(np.median(obs_diff)),
        "one_step_xy_max_abs_diff": max(xy_diff),
        "per_step_obs_max_abs_diff": obs_diff,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["ant_target", "ant_maze"], choices=["ant_target", "ant_maze"])
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--steps", type=int, default=20)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if args.envs < 1 or args.steps < 1:
        p.error("--envs and --steps must be >= 1")
    result = {"benchmark": "ant_fuse_parity", "device": describe_device(), "args": vars(args), "tasks": {}}
    for task in args.tasks:
        result["tasks"][task] = parity(task, args.envs, args.steps)
        row = {k: v for k, v in result["tasks"][task].items() if k != "per_step_obs_max_abs_diff"}
        print(f"{task}: {row}", file=sys.stderr, flush=True)
    write_json(result, args.out or default_out("ant_fuse_parity"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
