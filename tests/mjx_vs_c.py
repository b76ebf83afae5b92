"""Compares MJX with MuJoCo C one physics step at a time, in float64 (run as a script, with JAX_ENABLE_X64=1).

`python tests/mjx_vs_c.py TASK LS_ITERATIONS[,LS_ITERATIONS...] STEPS OUT.json` rolls the task's model forward
with MJX under random controls; before every step it copies the MJX state (qpos, qvel, ctrl, time,
qacc_warmstart) into a C `MjData`,
runs `mujoco.mj_step` and `mjx.step` from that identical state, and records the largest one-step gaps. The C model
is the env's own `mj_model`, whose solver options are the ones MJX runs (the test checks that too).
"""

import json
import sys

import jax
import jax.numpy as jp
import mujoco
import numpy as np
from mujoco import mjx


def start_state(task: str) -> tuple[np.ndarray, np.ndarray]:
    """The task's reset state (qpos, qvel), the same for every solver setting (the reset runs no physics step)."""
    import envs_mjx

    state = jax.jit(envs_mjx.make(task).reset)(jax.random.PRNGKey(0)).pipeline_state  # unjitted: ~30-60 s
    qpos = np.array(state.qpos)
    qvel = np.array(state.qvel)
    if task == "ant_maze":  # start beside the middle wall, moving into it, so wall contacts are exercised
        qpos[0:2] = (1.0, 0.0)
        qvel[1] = 3.0
    return qpos, qvel


def compare(task: str, ls_iterations: int, steps: int, qpos: np.ndarray, qvel: np.ndarray) -> dict:
    import envs_mjx

    env = envs_mjx.make(task, ls_iterations=ls_iterations)
    m = env.mj_model
    mx = env.sys
    same_options = {
        "solver": int(m.opt.solver) == int(mx.opt.solver),
        "iterations": int(m.opt.iterations) == int(mx.opt.iterations),
        "ls_iterations": int(m.opt.ls_iterations) == int(mx.opt.ls_iterations),
        "timestep": float(m.opt.timestep) == float(mx.opt.timestep),
        "disableflags": int(m.opt.disableflags) == int(mx.opt.disableflags),
    }
    # No separate forward pass: each step (MJX's and C's) starts with its own from qpos, qvel, ctrl; the solver's warm
    # start is zero on both sides for the first step, then copied from MJX.
    d_x = mjx.make_data(mx).replace(qpos=jp.asarray(qpos), qvel=jp.asarray(qvel))
    step = jax.jit(mjx.step)
    d_c = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    gaps_q, gaps_v = [], []
    min_wall_dist = np.inf
    for _ in range(steps):
        ctrl = rng.uniform(-1.0, 1.0, m.nu)
        d_x = d_x.replace(ctrl=jp.asarray(ctrl))
        d_c.qpos[:] = np.asarray(d_x.qpos)
        d_c.qvel[:] = np.asarray(d_x.qvel)
        d_c.ctrl[:] = ctrl
        d_c.time = float(d_x.time)
        d_c.qacc_warmstart[:] = np.asarray(d_x.qacc_warmstart)
        mujoco.mj_step(m, d_c)
        d_x = step(mx, d_x)
        gaps_q.append(float(np.max(np.abs(np.asarray(d_x.qpos) - d_c.qpos))))
        gaps_v.append(float(np.max(np.abs(np.asarray(d_x.qvel) - d_c.qvel))))
        for c in d_c.contact[: d_c.ncon]:
            names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in (c.geom1, c.geom2)}
            if any(n.startswith(("wall", "border")) for n in names):
                min_wall_dist = min(min_wall_dist, float(c.dist))
    result = {
        "task": task,
        "ls_iterations": ls_iterations,
        "steps": steps,
        "dtype": str(d_x.qpos.dtype),
        "same_options": same_options,
        "max_qpos_gap": max(gaps_q),
        "max_qvel_gap": max(gaps_v),
        "median_qpos_gap": float(np.median(gaps_q)),
        "min_wall_contact_dist": None if not np.isfinite(min_wall_dist) else min_wall_dist,
    }
    return result


def main(task: str, ls_iterations: str, steps: int, out: str) -> None:
    assert jax.config.jax_enable_x64, "run with JAX_ENABLE_X64=1"
    qpos, qvel = start_state(task)
    results = {ls: compare(task, int(ls), steps, qpos, qvel) for ls in ls_iterations.split(",")}
    with open(out, "w") as f:
        json.dump(results, f, indent=2)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4])
