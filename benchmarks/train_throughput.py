"""Training throughput of sgd-jax's A2C against brax PPO and the raw env, same task, env count and unroll, one run.

Five env-steps/s figures, each after its compilation (reported apart), side by side:

* `raw`: uniformly random actions through the same training wrappers (`envs_mjx.wrappers.wrap_for_training`, the
  same reset mode), structured as our chunk is (`updates_per_chunk` x `unroll` steps in one jitted scan): the
  ceiling of any learner on this env;
* `a2c_rollout`: the chunk's acting alone (policy forward, sampling, env step, transition record; no update);
* `a2c_chunk`: our jitted A2C chunk alone (`sgd_jax.train.make_train(...).chunk`), called back to back;
* `a2c_loop`: the real loop (`sgd_jax.loop.run`: metrics to the host every chunk, metrics.jsonl, TensorBoard, a
  final checkpoint), the median of its per-chunk units/s after the first chunk;
* `brax_ppo`: brax 0.14.2's PPO (through the labelled shim `benchmarks/_brax_compat.py`, brax issue 671) on the
  same env object, env count and unroll length, its networks and batch layout as brax's ant example (batch = envs / 2,
  32 minibatches, 4 updates a batch; brax's own `AutoResetWrapper`), evaluations off; its `training/sps` of the
  second of two training epochs (the first includes compilation).

For a fair comparison our A2C uses brax PPO's network sizes here (policy 32x4, value 256x5, swish).

    python benchmarks/train_throughput.py --task ant_target --num-envs 4096 --steps 20000000          # one GPU
    python benchmarks/train_throughput.py --task ant_target --num-envs 64 --steps 32000               # a CPU
    python benchmarks/train_throughput.py ... --contenders raw,a2c_chunk                           # a subset

Writes a JSON (`--out`, default `benchmarks/results/train_throughput_<device>_<task>_<envs>.json`: device name,
versions, settings, every rate and ratio, and `time_per_million_env_steps_s`: the chunk's time split into env,
acting, learning update and host loop, by differences of the measured rates) and prints a table to stderr.
After each contender the ones finished so far go to `NAME.partial.json` beside `NAME.json` (`"complete": false`):
a run stopped part way keeps them and leaves an earlier `NAME.json` alone. The end writes `NAME.json` (`"complete":
true`) and removes the partial file.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _brax_compat  # noqa: E402
from _common import device_tag, write_json  # noqa: E402

from sgd_jax import loop, train  # noqa: E402

BRAX_POLICY, BRAX_VALUE = (32, 32, 32, 32), (256, 256, 256, 256, 256)


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


def _versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "flax", "optax", "orbax-checkpoint", "brax", "mujoco", "mujoco-mjx"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def _timed_calls(fn, state, n_calls: int):
    """(seconds of the first call, seconds per later call (mean), final state) of `state = fn(state)`."""
    t0 = time.perf_counter()
    state = jax.block_until_ready(fn(state))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(n_calls):
        state = fn(state)
    jax.block_until_ready(state)
    return first, (time.perf_counter() - t0) / max(n_calls, 1), state


# -- raw random rollout ---------------------------------------------------------------------------------------------


def _random_step(carry, _, *, env, num_actions, action_size):
    state, key = carry
    key, sub = jax.random.split(key)
    batch = state.obs.shape[0]
    if num_actions is not None:
        action = jax.random.randint(sub, (batch,), 0, num_actions, jnp.int32)
    else:
        action = jax.random.uniform(sub, (batch, action_size), minval=-1.0, maxval=1.0)
    return (env.step(state, action), key), None


def _random_chunk(carry, *, env, steps, num_actions, action_size):
    body = functools.partial(_random_step, env=env, num_actions=num_actions, action_size=action_size)
    carry, _ = jax.lax.scan(body, carry, None, length=steps)
    return carry


def bench_raw(cfg: train.TrainConfig, task, n_calls: int) -> dict:
    env = train.wrap_env(cfg, task)
    steps = cfg.updates_per_chunk * cfg.a2c.unroll_length
    fn = jax.jit(
        functools.partial(
            _random_chunk,
            env=env,
            steps=steps,
            num_actions=getattr(task, "num_actions", None),
            action_size=task.action_size,
        )
    )
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(jax.jit(env.reset)(jax.random.split(key, cfg.a2c.num_envs)))
    reset_s = time.perf_counter() - t0
    first, per_call, _ = _timed_calls(fn, (state, key), n_calls)
    units = steps * cfg.a2c.num_envs
    return {
        "env_steps_per_s": units / per_call,
        "compile_s": first - per_call,
        "reset_compile_s": reset_s,
        "calls": n_calls,
        "env_steps_per_call": units,
    }


# -- our A2C ----------------------------------------------------------------------------------------------------------


def bench_a2c_chunk(cfg: train.TrainConfig, n_calls: int, fns: tuple | None = None) -> dict:
    """Our jitted chunk called back to back (`fns`: an already built `(TrainFns, reward_params)` of `cfg`)."""
    fns, reward_params = fns or train.build(cfg)
    t0 = time.perf_counter()
    state = jax.block_until_ready(fns.init(jax.random.PRNGKey(0)))
    init_s = time.perf_counter() - t0
    first, per_call, _ = _timed_calls(lambda s: fns.chunk(s, reward_params)[0], state, n_calls)
    return {
        "env_steps_per_s": fns.units_per_chunk / per_call,
        "compile_s": first - per_call,
        "init_s": init_s,
        "calls": n_calls,
        "env_steps_per_call": fns.units_per_chunk,
        "recompiled": fns.chunk._cache_size() != 1,
    }


def _rollout_chunk(state, key, *, fns, updates):
    """`updates` policy rollouts (one seed, no update): the chunk without its learning step."""

    def body(carry, k):
        carry, _, _ = train.rollout(carry, k, static=fns.static)
        return carry, None

    state, _ = jax.lax.scan(body, state, jax.random.split(key, updates))
    return state


def bench_a2c_rollout(cfg: train.TrainConfig, n_calls: int) -> dict:
    """The chunk's acting part alone: policy forward + sampling + env step + transition record, no update."""
    fns, _ = train.build(cfg)
    state = jax.tree.map(lambda x: x[0], jax.block_until_ready(fns.init(jax.random.PRNGKey(0))))
    fn = jax.jit(functools.partial(_rollout_chunk, fns=fns, updates=cfg.updates_per_chunk))
    key = jax.random.PRNGKey(1)
    first, per_call, _ = _timed_calls(lambda s: fn(s, key), state, n_calls)
    return {"env_steps_per_s": fns.units_per_chunk / per_call, "compile_s": first - per_call, "calls": n_calls}


def bench_a2c_loop(cfg: train.TrainConfig, n_chunks: int) -> dict:
    cfg = dataclasses.replace(cfg, total_steps=cfg.units_per_chunk * n_chunks, checkpoint_every=10**9, best_metric="")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = train.train(cfg, Path(tmp) / "run", progress=False)
        wall = time.perf_counter() - t0
        lines = loop.read_metrics(result.run_dir)
    rates = [line["units_per_s"] for line in lines[1:]]
    return {
        "env_steps_per_s": statistics.median(rates) if rates else math.nan,
        "chunks": len(lines),
        "first_chunk_s": lines[0]["wall_time"],
        "wall_s_incl_compile_and_io": wall,
        "env_steps": result.units,
    }


# -- brax PPO -------------------------------------------------------------------------------------------------------


def bench_brax_ppo(task, num_envs: int, unroll: int, steps: int) -> dict:
    _brax_compat.install()
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.agents.ppo import train as ppo

    batch, minibatches = max(num_envs // 2, 1), 32
    per_step = batch * unroll * minibatches
    epochs = 2
    num_timesteps = max(steps, per_step) * epochs
    progress: list[tuple[int, dict]] = []
    network_factory = functools.partial(
        ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=BRAX_POLICY, value_hidden_layer_sizes=BRAX_VALUE
    )
    t0 = time.perf_counter()
    ppo.train(
        environment=task,
        num_timesteps=num_timesteps,
        num_evals=epochs + 1,
        run_evals=False,
        episode_length=task.config.episode_length,
        num_envs=num_envs,
        unroll_length=unroll,
        batch_size=batch,
        num_minibatches=minibatches,
        num_updates_per_batch=4,
        normalize_observations=True,
        learning_rate=3e-4,
        entropy_cost=1e-2,
        discounting=0.97,
        reward_scaling=10.0,
        network_factory=network_factory,
        progress_fn=lambda s, m: progress.append((s, jax.device_get(m))),
        seed=0,
    )
    wall = time.perf_counter() - t0
    sps = [float(m["training/sps"]) for _, m in progress if "training/sps" in m]
    return {
        "env_steps_per_s": sps[-1] if sps else math.nan,
        "first_epoch_sps_incl_compile": sps[0] if sps else None,
        "env_steps": progress[-1][0] if progress else 0,
        "wall_s_incl_compile": wall,
        "batch_size": batch,
        "num_minibatches": minibatches,
        "num_updates_per_batch": 4,
        "env_steps_per_training_step": per_step,
    }


# -- CLI ------------------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="ant_target", help="task (envs_mjx.list_tasks() or point_mass)")
    parser.add_argument("--num-envs", type=int, default=4096, help="parallel envs (one seed)")
    parser.add_argument("--unroll", type=int, default=5, help="unroll length (A2C and PPO)")
    parser.add_argument("--updates-per-chunk", type=int, default=20, help="A2C updates per jitted chunk")
    parser.add_argument("--steps", type=int, default=20_000_000, help="env steps measured per contender (at least)")
    parser.add_argument("--reset-mode", default="pool", choices=train.RESET_MODES, help="our wrappers' reset mode")
    parser.add_argument(
        "--contenders", default="raw,a2c_rollout,a2c_chunk,a2c_loop,brax_ppo", help="comma-separated subset to run"
    )
    parser.add_argument("--out", default=None, help="output JSON path")
    args = parser.parse_args(argv)

    cfg = train.make_config(
        args.task,
        "dense",
        "default",
        train={
            "updates_per_chunk": args.updates_per_chunk,
            "reset_mode": args.reset_mode,
            "pool_size": 1024,
            "pool_refresh": 16,
        },
        a2c={"num_envs": args.num_envs, "unroll_length": args.unroll},
        network={"policy_hidden_sizes": BRAX_POLICY, "value_hidden_sizes": BRAX_VALUE, "activation": "swish"},
    )
    task = train.make_env(cfg.task, cfg.env)
    n_calls = max(1, math.ceil(args.steps / cfg.units_per_chunk))
    device = jax.devices()[0]
    result = {
        "device": getattr(device, "device_kind", str(device)),
        "backend": jax.default_backend(),
        "device_count": jax.device_count(),
        "versions": _versions(),
        "task": args.task,
        "num_envs": args.num_envs,
        "unroll_length": args.unroll,
        "updates_per_chunk": args.updates_per_chunk,
        "reset_mode": args.reset_mode,
        "steps_requested": args.steps,
    }
    log(f"device {result['device']} ({result['backend']}), {args.task}, {args.num_envs} envs, unroll {args.unroll}")
    runners = {
        "raw": lambda: bench_raw(cfg, task, n_calls),
        "a2c_rollout": lambda: bench_a2c_rollout(cfg, n_calls),
        "a2c_chunk": lambda: bench_a2c_chunk(cfg, n_calls),
        "a2c_loop": lambda: bench_a2c_loop(cfg, n_calls + 1),
        "brax_ppo": lambda: bench_brax_ppo(task, args.num_envs, args.unroll, args.steps),
    }
    contenders = args.contenders.split(",")
    for name in contenders:
        if name not in runners:
            parser.error(f"unknown contender {name!r}; choose from {', '.join(runners)}")
    out = Path(
        args.out
        or Path(__file__).resolve().parent
        / "results"
        / f"train_throughput_{device_tag()}_{args.task}_{args.num_envs}.json"
    )
    partial = out.with_name(out.stem + ".partial.json")
    result["contenders_requested"] = contenders
    for name in contenders:
        result[name] = runners[name]()
        log(f"{name:>10}: {result[name]['env_steps_per_s']:>12,.0f} env-steps/s")
        # After every contender, so that a run stopped part way keeps what it measured, beside (never over) `out`.
        write_json({**result, "complete": False}, partial)
    rates = {name: result[name]["env_steps_per_s"] for name in runners if name in result}
    result["ratios"] = {
        f"{a}_over_{b}": rates[a] / rates[b]
        for a in ("a2c_loop", "a2c_chunk")
        for b in ("raw", "brax_ppo")
        if a in rates and b in rates
    }
    if {"raw", "a2c_rollout", "a2c_chunk", "a2c_loop"} <= set(rates):
        # Where a chunk's time goes, from the measured rates (seconds per million env steps).
        per_m = {name: 1e6 / rates[name] for name in ("raw", "a2c_rollout", "a2c_chunk", "a2c_loop")}
        result["time_per_million_env_steps_s"] = {
            "env_and_wrappers": per_m["raw"],
            "policy_acting": per_m["a2c_rollout"] - per_m["raw"],
            "learning_update": per_m["a2c_chunk"] - per_m["a2c_rollout"],
            "host_loop": per_m["a2c_loop"] - per_m["a2c_chunk"],
            "total": per_m["a2c_loop"],
        }
        log(json.dumps(result["time_per_million_env_steps_s"], indent=1))
    log(json.dumps(result["ratios"], indent=1))
    write_json({**result, "complete": True}, out)
    partial.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
