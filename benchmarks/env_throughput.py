"""Env-steps/s of the sgd-jax tasks against brax's own MJX ant, side by side on one device, random actions.

    python benchmarks/env_throughput.py [--batch-sizes 64 1024 4096 16384] [--steps 100] [--out FILE.json]

For each task and batch size it times a jitted `lax.scan` of `--steps` control steps of the vmapped env (the raw
rate, as brax's own benchmarks measure it); at `--stack-batch` envs it also times the full training stack
(`wrap_for_training`: episode limit plus real resets, in "fresh" and "pool" modes) so the cost of drawing fresh
starts is measured apart. Compile time (the first call) is reported apart from the steady-state rate (the median
of `--repeats` calls after a second, warm-up call). The JSON names the card and the package versions.
"""

from __future__ import annotations

import argparse
import sys

import jax
import jax.numpy as jp

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from _common import default_out, describe_device, time_calls, write_json  # noqa: E402


def make_env(name: str):
    """`brax_ant` is brax's own ant (mjx backend); `ball_maze_pixels` is ball_maze with pixel observations."""
    if name == "brax_ant":
        from brax import envs as brax_envs

        return brax_envs.get_environment("ant", backend="mjx")
    import envs_mjx

    if name == "ball_maze_pixels":
        return envs_mjx.make("ball_maze", obs_type="pixels")
    if name == "ball_maze_state":
        return envs_mjx.make("ball_maze", obs_type="state")
    return envs_mjx.make(name)


def random_actions(env, key, batch: int):
    num_actions = getattr(env.unwrapped, "num_actions", None)
    if num_actions:
        return jax.random.randint(key, (batch,), 0, num_actions, dtype=jp.int32)
    return jax.random.uniform(key, (batch, env.action_size), minval=-1.0, maxval=1.0)


def build(env, batch: int, steps: int):
    """Jitted `run(carry) -> carry` over `steps` control steps; carry = (state, key)."""

    def body(carry, _):
        state, key = carry
        key, k_act = jax.random.split(key)
        return (env.step(state, random_actions(env, k_act, batch)), key), None

    @jax.jit
    def run(carry):
        return jax.lax.scan(body, carry, None, length=steps)[0]

    reset = jax.jit(lambda key: env.reset(jax.random.split(key, batch)))
    return reset, run


def measure(name: str, wrapper: str, batch: int, steps: int, repeats: int) -> dict:
    from brax.envs.wrappers.training import VmapWrapper

    from envs_mjx.wrappers import wrap_for_training

    base = make_env(name)
    if wrapper == "raw":
        env = VmapWrapper(base)
    else:
        episode_length = getattr(getattr(base, "config", None), "episode_length", 1000)
        env = wrap_for_training(base, episode_length=episode_length, reset_mode=wrapper)
    reset, run = build(env, batch, steps)
    key = jax.random.PRNGKey(0)
    state = jax.block_until_ready(reset(key))
    timing = time_calls(run, (state, key), repeats)
    rate = batch * steps / timing["median_s"]
    row = {"task": name, "wrapper": wrapper, "num_envs": batch, "steps_per_call": steps,
           "env_steps_per_s": rate, "compile_s": timing["first_call_s"], **timing}  # fmt: skip
    print(f"{name:18s} {wrapper:6s} {batch:6d} envs  {rate:12,.0f} env-steps/s  compile {timing['first_call_s']:.1f} s"
          f"  (2nd call {timing['second_call_s']:.2f} s)", file=sys.stderr, flush=True)  # fmt: skip
    return row


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tasks", nargs="+", default=["brax_ant", "ant_target", "ant_maze"])
    p.add_argument("--batch-sizes", nargs="+", type=int, default=[64, 1024, 4096, 16384])
    p.add_argument("--stack-batch", type=int, default=4096, help="batch size at which the training stack is timed")
    p.add_argument("--stack-modes", nargs="*", default=["fresh", "pool"], help="reset modes of the training stack")
    p.add_argument("--steps", type=int, default=100, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    rows = []
    for name in args.tasks:
        for batch in args.batch_sizes:
            rows.append(measure(name, "raw", batch, args.steps, args.repeats))
        if name != "brax_ant":
            for mode in args.stack_modes:
                rows.append(measure(name, mode, args.stack_batch, args.steps, args.repeats))
    ratios = {}
    for r in rows:
        ref = [b for b in rows if b["task"] == "brax_ant" and b["wrapper"] == "raw" and b["num_envs"] == r["num_envs"]]
        if ref and r["task"] != "brax_ant":
            ratios[f"{r['task']}/{r['wrapper']}/{r['num_envs']}"] = r["env_steps_per_s"] / ref[0]["env_steps_per_s"]
    result = {"benchmark": "env_throughput", "device": describe_device(), "args": vars(args), "rows": rows,
              "ratio_to_brax_ant_raw": ratios}  # fmt: skip
    write_json(result, args.out or default_out("env_throughput"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
