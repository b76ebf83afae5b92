"""Throughput of ball_maze (env-steps/s) for state and pixel observations at several batch sizes, per variant.

Runs random actions through `jax.vmap(env.step)` (the bare task, "raw") and optionally through the training stack
`envs_mjx.wrappers.wrap_for_training` ("train": time limit and real resets, `--reset-mode`), each as one jitted
`lax.scan` of `--steps` control steps. Reports the median of `--repeats` timed calls (from the third call on: the
first compiles, the second may recompile where a carry's type changed), and the first call (compile + one run)
apart. A *variant* is a set of `BallMazeConfig` overrides (`--variants`, names from `VARIANTS`, or
`name:key=value;key=value` for a custom one).

Writes a JSON (`--out`, default `benchmarks/results/ball_maze_throughput_<device kind>.json`; the layout of
`env_throughput.py`: `device` from `_common.describe_device`, one row per configuration) and prints a table to
stderr (never stdout: `from mujoco import mjx` may print to stdout).

    python benchmarks/ball_maze_throughput.py                                  # GPU: 1024, 4096, 16384 envs
    python benchmarks/ball_maze_throughput.py --sizes 64,256 --steps 20 --variants default,all_contacts  # CPU
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import os
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import default_out, describe_device, time_calls, write_json  # noqa: E402

import envs_mjx  # noqa: E402
from envs_mjx.wrappers import wrap_for_training  # noqa: E402

#: Named variants: BallMazeConfig overrides (obs_type is set per run).
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "all_contacts": {"max_wall_contacts": 0},
    "contacts_2": {"max_wall_contacts": 2},
    "contacts_8": {"max_wall_contacts": 8},
    "coarse_1mm": {"wall_tolerance": 0.001},
    "boxes": {"wall_shape": "box"},
    "boxes_all_contacts": {"wall_shape": "box", "max_wall_contacts": 0},
    "unrolled": {"unroll_substeps": True},
    "full_render": {"render_window": False},
    "ls_8": {"ls_iterations": 8},
}


def log(*args: Any) -> None:
    print(*args, file=sys.stderr, flush=True)


def parse_variant(spec: str) -> tuple[str, dict[str, Any]]:
    """`name` (from VARIANTS) or `name:key=value;key=value` (values as Python literals)."""
    if ":" not in spec:
        if spec not in VARIANTS:
            raise SystemExit(f"unknown variant {spec!r}; known: {', '.join(VARIANTS)}")
        return spec, dict(VARIANTS[spec])
    name, body = spec.split(":", 1)
    overrides = {}
    for item in filter(None, body.split(";")):
        key, value = item.split("=", 1)
        try:
            overrides[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            overrides[key] = value
    return name, overrides


def make_rollout(env, num_envs: int, steps: int, stack: str, reset_mode: str):
    """Jitted `reset(key) -> state` and `run((state, key)) -> (state, key)` over `steps` random-action steps."""
    if stack == "train":
        wrapped = wrap_for_training(env, reset_mode=reset_mode)
        reset_fn, step_fn = wrapped.reset, wrapped.step
    else:
        reset_fn, step_fn = jax.vmap(env.reset), jax.vmap(env.step)

    def reset(key: jax.Array):
        return reset_fn(jax.random.split(key, num_envs))

    def body(carry, _):
        state, key = carry
        key, k_act = jax.random.split(key)
        a = jax.random.randint(k_act, (num_envs,), 0, env.num_actions, dtype=jp.int32)
        return (step_fn(state, a), key), None

    def run(carry):
        return jax.lax.scan(body, carry, None, length=steps)[0]

    return jax.jit(reset), jax.jit(run)


def measure(env, num_envs: int, steps: int, repeats: int, stack: str, reset_mode: str) -> dict[str, Any]:
    """Times one configuration: the reset's and the rollout's first calls (compile) apart from the median rate."""
    reset, run = make_rollout(env, num_envs, steps, stack, reset_mode)
    t0 = time.perf_counter()
    state = jax.block_until_ready(reset(jax.random.PRNGKey(0)))
    reset_s = time.perf_counter() - t0
    timing = time_calls(run, (state, jax.random.PRNGKey(1)), repeats)
    state = jax.block_until_ready(run((state, jax.random.PRNGKey(2))))[0]
    return {
        "num_envs": num_envs,
        "steps_per_call": steps,
        "env_steps_per_s": num_envs * steps / timing["median_s"],
        "best_env_steps_per_s": num_envs * steps / min(timing["times_s"]),
        "compile_s": timing["first_call_s"],
        "reset_first_call_s": reset_s,
        "nan_free": bool(jp.all(jp.isfinite(state.pipeline_state.qpos))),
        **timing,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="1024,4096,16384", help="comma-separated numbers of envs")
    p.add_argument("--steps", type=int, default=100, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=5, help="timed calls per configuration (median reported)")
    p.add_argument("--obs", default="state,pixels", help="comma-separated obs types")
    p.add_argument("--variants", default="default", help="comma-separated variant names or name:key=v;key=v")
    p.add_argument("--stack", default="raw", help="comma-separated: raw (vmap(env.step)), train (wrap_for_training)")
    p.add_argument("--reset-mode", default="fresh", choices=("fresh", "pool"), help="for --stack train")
    p.add_argument("--out", default=None, help="JSON path (default: results/ball_maze_throughput_<kind>.json)")
    args = p.parse_args()

    device = describe_device()
    sizes = [int(s) for s in args.sizes.split(",") if s]
    log(f"{device['backend']} {device['device_kind']}, jax {jax.__version__}; sizes {sizes}, steps {args.steps}")
    results = []
    for spec in args.variants.split(","):
        name, overrides = parse_variant(spec)
        for obs_type in args.obs.split(","):
            env = envs_mjx.make("ball_maze", obs_type=obs_type, **overrides)
            summary = env.contact_summary()
            for stack in args.stack.split(","):
                for n in sizes:
                    r = measure(env, n, args.steps, args.repeats, stack, args.reset_mode)
                    r.update(
                        variant=name,
                        overrides=overrides,
                        obs_type=obs_type,
                        stack=stack,
                        reset_mode=args.reset_mode if stack == "train" else None,
                        contacts=summary,
                    )
                    results.append(r)
                    log(
                        f"{name:<20} {obs_type:<7} {stack:<5} {n:>6} envs: {r['env_steps_per_s']:>12,.0f} env-steps/s"
                        f"  (best {r['best_env_steps_per_s']:,.0f}; compile {r['compile_s']:.1f} s, 2nd call"
                        f" {r['second_call_s']:.2f} s; wall geoms {summary['wall_geoms']}, solver rows"
                        f" {summary['solver_rows']})"
                    )
    record = {
        "benchmark": "ball_maze_throughput",
        "device": device,
        "cpu_count": os.cpu_count(),
        "args": vars(args),
        "config_default": dataclasses.asdict(envs_mjx.default_config("ball_maze")),
        "timed_call": "jit(lax.scan over steps of [random int32 actions -> step_fn]) + block_until_ready",
        "rows": results,
    }
    write_json(record, args.out or default_out("ball_maze_throughput"))


if __name__ == "__main__":
    main()
