"""Training throughput of sgd-jax's A2C against brax PPO and the raw env, same task, env count and unroll, one run.

Env-steps/s figures, each in steady state (compilation reported apart), side by side:

* `raw`: uniformly random actions through the same training wrappers (`envs_mjx.wrappers.wrap_for_training`, the
  same reset mode), structured as our chunk is (`updates_per_chunk` x `unroll` steps in one jitted scan): the
  ceiling of any learner on this env;
* `a2c_rollout`: the chunk's acting alone (policy forward, sampling, env step, transition record; no update);
* `a2c_chunk`: our jitted A2C chunk alone (`sgd_jax.train.make_train(...).chunk`), called back to back;
* `a2c_loop`: the real loop (`sgd_jax.loop.run`: metrics to the host every chunk, metrics.jsonl, TensorBoard, a
  final checkpoint), the median of its per-chunk units/s after the first chunk;
* `brax_ppo`: brax 0.14.2's PPO (`benchmarks/_brax_compat.py`: the shim of brax issue 671, brax's ant example's
  settings) on the same task, trained on the same dense reward as our A2C (`DenseReward`: `metrics["dense_reward"]`
  as its reward), env count and unroll length: batch = envs / 2, 32 minibatches, 4 updates a batch, brax's own
  `AutoResetWrapper`, evaluations off. It runs `--ppo-epochs` training epochs (one jitted call each, `num_evals` =
  epochs + 1) and reports the median `training/sps` of the epochs after the first `--ppo-warmup-epochs` (2: the
  first compiles everything, the second compiles brax's pmapped epoch once more);
* `brax_ppo_ant`: the same PPO on brax's own MJX `ant` (its reward, episodes of 1000 steps): the control, so a
  difference between the two tasks shows beside one between the trainers.

For a fair comparison our A2C uses brax PPO's network sizes here (policy 32x4, value 256x5, swish).

Evidence that no timed span compiled: jax's compile events (`_common.CompileLog`: traces, lowerings and XLA backend
compiles from `jax.monitoring`) counted per span, under `compiles` in each contender: the first call and the timed
calls (raw, a2c_rollout, a2c_chunk), every chunk (a2c_loop: from one chunk call to the next, host work included),
every epoch (brax PPO: from one `progress_fn` call to the next, which contains brax's timed span). `steady_compiles`
sums the backend compiles of the spans a rate is taken from (0 is the claim); `first_span_compiles` > 0 shows that
the counter saw the compilation at all.

`work_per_env_step` states what each learner does with its env steps, from the settings of this run: PPO's minibatch
gradient steps per training step's env steps against our A2C's full-batch steps over as many env steps.

    python benchmarks/train_throughput.py --task ant_target --num-envs 4096 --steps 20000000          # one GPU
    python benchmarks/train_throughput.py --task ant_target --num-envs 16 --steps 8000 --ppo-epochs 4 # a CPU
    python benchmarks/train_throughput.py ... --contenders raw,a2c_chunk                           # a subset
    python benchmarks/train_throughput.py --task ball_maze --obs pixels --frame-stack 4 ...        # pixel A2C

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
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _brax_compat  # noqa: E402
from _brax_compat import BRAX_POLICY, BRAX_VALUE, PPOSettings  # noqa: E402
from _common import CompileLog, device_tag, write_json  # noqa: E402

from sgd_jax import loop, train  # noqa: E402
from sgd_jax.core.conv import uses_space_to_depth  # noqa: E402

#: Contenders whose rate is our A2C's (against which the peers are compared).
OURS = ("a2c_loop", "a2c_chunk")
#: brax PPO contenders.
PEERS = ("brax_ppo", "brax_ppo_ant")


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


def a2c_config(
    task: str, num_envs: int, unroll: int, updates_per_chunk: int, reset_mode: str, env: dict | None = None,
    frame_stack: int = 1, space_to_depth: bool | None = None,
) -> train.TrainConfig:  # fmt: skip
    """Our A2C (method dense, default preset) with brax PPO's network sizes, as this benchmark runs it (`env`:
    overrides of the task's config; `frame_stack`: frames the policy sees; `space_to_depth`: the conv torso's
    `NetworkConfig.space_to_depth`, None its default)."""
    return train.make_config(
        task,
        "dense",
        "default",
        train={
            "updates_per_chunk": updates_per_chunk,
            "reset_mode": reset_mode,
            "pool_size": 1024,
            "pool_refresh": 16,
            "frame_stack": frame_stack,
        },
        a2c={"num_envs": num_envs, "unroll_length": unroll},
        network={
            "policy_hidden_sizes": BRAX_POLICY,
            "value_hidden_sizes": BRAX_VALUE,
            "activation": "swish",
            "space_to_depth": space_to_depth,
        },
        env=dict(env or {}),
    )


def _timed_calls(fn, state, n_calls: int):
    """(seconds of the first call, seconds per later call (mean), final state, compile counts) of `state = fn(state)`;
    the counts (`_common.CompileLog` spans) are of the first call and of the `n_calls` timed ones."""
    with CompileLog() as compiles:
        t0 = time.perf_counter()
        state = jax.block_until_ready(fn(state))
        first = time.perf_counter() - t0
        first_compiles = compiles.cut()
        t0 = time.perf_counter()
        for _ in range(n_calls):
            state = fn(state)
        jax.block_until_ready(state)
        per_call = (time.perf_counter() - t0) / max(n_calls, 1)
        timed = compiles.cut()
    evidence = {"first_call": first_compiles, "timed_calls": timed}
    return first, per_call, state, evidence


def _evidence(spans: dict, first: str, steady: list[dict]) -> dict:
    """The JSON's compile evidence: every span, the first span's backend compiles, the steady spans' sum."""
    return {
        "compiles": spans,
        "first_span_compiles": spans[first]["backend_compiles"] if first in spans else None,
        "steady_compiles": sum(span["backend_compiles"] for span in steady),
    }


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
    with CompileLog() as compiles:
        t0 = time.perf_counter()
        state = jax.block_until_ready(jax.jit(env.reset)(jax.random.split(key, cfg.a2c.num_envs)))
        reset_s = time.perf_counter() - t0
        reset_compiles = compiles.cut()
    first, per_call, _, spans = _timed_calls(fn, (state, key), n_calls)
    units = steps * cfg.a2c.num_envs
    return {
        "env_steps_per_s": units / per_call,
        "compile_s": first - per_call,
        "reset_compile_s": reset_s,
        "calls": n_calls,
        "env_steps_per_call": units,
        **_evidence({"reset": reset_compiles, **spans}, "first_call", [spans["timed_calls"]]),
    }


# -- our A2C ----------------------------------------------------------------------------------------------------------


def bench_a2c_chunk(cfg: train.TrainConfig, n_calls: int, fns: tuple | None = None) -> dict:
    """Our jitted chunk called back to back (`fns`: an already built `(TrainFns, reward_params)` of `cfg`)."""
    fns, reward_params = fns or train.build(cfg)
    with CompileLog() as compiles:
        t0 = time.perf_counter()
        state = jax.block_until_ready(fns.init(jax.random.PRNGKey(0)))
        init_s = time.perf_counter() - t0
        init_compiles = compiles.cut()
    first, per_call, _, spans = _timed_calls(lambda s: fns.chunk(s, reward_params)[0], state, n_calls)
    return {
        "env_steps_per_s": fns.units_per_chunk / per_call,
        "compile_s": first - per_call,
        "init_s": init_s,
        "calls": n_calls,
        "env_steps_per_call": fns.units_per_chunk,
        "recompiled": fns.chunk._cache_size() != 1,
        **_evidence({"init": init_compiles, **spans}, "first_call", [spans["timed_calls"]]),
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
    first, per_call, _, spans = _timed_calls(lambda s: fn(s, key), state, n_calls)
    return {
        "env_steps_per_s": fns.units_per_chunk / per_call,
        "compile_s": first - per_call,
        "calls": n_calls,
        **_evidence(spans, "first_call", [spans["timed_calls"]]),
    }


@dataclasses.dataclass(frozen=True)
class _CutBeforeCall:
    """A learner's chunk that first closes `compiles`' span: each span runs from one chunk call to the next."""

    chunk: Any
    compiles: CompileLog
    spans: list

    def __call__(self, state: Any) -> Any:
        self.spans.append(self.compiles.cut())
        return self.chunk(state)


def bench_a2c_loop(cfg: train.TrainConfig, n_chunks: int) -> dict:
    """`sgd_jax.train.train`'s loop (`loop.run` of the setup's learner), its chunks' compile events counted apart."""
    cfg = dataclasses.replace(cfg, total_steps=cfg.units_per_chunk * n_chunks, checkpoint_every=10**9, best_metric="")
    spans: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp, CompileLog() as compiles:
        t0 = time.perf_counter()
        fns, reward_params = train.build(cfg)
        learner = fns.learner(reward_params)
        learner = dataclasses.replace(learner, chunk=_CutBeforeCall(learner.chunk, compiles, spans))
        result = loop.run(
            learner,
            run_dir=Path(tmp) / "run",
            total_units=cfg.total_steps,
            config=train.run_config(cfg),
            seed=cfg.seed,
            checkpoint_every=cfg.checkpoint_every,
            keep_checkpoints=cfg.keep_checkpoints,
            best_metric=cfg.best_metric_key,
            progress=False,
        )
        spans.append(compiles.cut())
        wall = time.perf_counter() - t0
        lines = loop.read_metrics(result.run_dir)
    rates = [line["units_per_s"] for line in lines[1:]]
    # spans[0]: build and init; spans[k]: chunk k and the host work after it, up to the next chunk's call.
    named = {"build_and_init": spans[0], **{f"chunk_{k}": span for k, span in enumerate(spans[1:], 1)}}
    return {
        "env_steps_per_s": statistics.median(rates) if rates else math.nan,
        "chunks": len(lines),
        "first_chunk_s": lines[0]["wall_time"],
        "wall_s_incl_compile_and_io": wall,
        "env_steps": result.units,
        **_evidence(named, "chunk_1", spans[2:]),
    }


# -- brax PPO -------------------------------------------------------------------------------------------------------


def bench_brax_ppo(env, settings: PPOSettings, *, episode_length: int, steps: int, epochs: int, warmup: int) -> dict:
    """brax PPO for `epochs` epochs, each of at least `steps / (epochs - warmup)` env steps (whole training steps);
    the rate is the median `training/sps` of the epochs after the first `warmup`."""
    per_step = settings.env_steps_per_training_step
    per_epoch = max(1, math.ceil(steps / (epochs - warmup) / per_step)) * per_step
    epoch_log: list[dict] = []
    with CompileLog() as compiles:

        def progress(step: int, metrics: dict) -> None:
            metrics = jax.device_get(metrics)
            epoch_log.append(
                {
                    "env_steps": int(step),
                    "sps": float(metrics["training/sps"]),
                    "walltime_s": float(metrics["training/walltime"]),
                    "compiles": compiles.cut(),
                }
            )

        t0 = time.perf_counter()
        _brax_compat.train_ppo(
            env,
            settings,
            num_timesteps=per_epoch * epochs,
            num_evals=epochs + 1,
            episode_length=episode_length,
            progress_fn=progress,
        )
        wall = time.perf_counter() - t0
    previous = 0.0
    for entry in epoch_log:
        entry["epoch_s"], previous = entry["walltime_s"] - previous, entry["walltime_s"]
    steady = epoch_log[warmup:]
    spans = {f"epoch_{k}": entry["compiles"] for k, entry in enumerate(epoch_log, 1)}
    return {
        "env_steps_per_s": statistics.median(e["sps"] for e in steady) if steady else math.nan,
        "epochs": len(epoch_log),
        "warmup_epochs": warmup,
        "steady_sps": [e["sps"] for e in steady],
        "per_epoch": [{k: v for k, v in e.items() if k != "compiles"} for e in epoch_log],
        "env_steps_per_epoch": per_epoch,
        "env_steps": epoch_log[-1]["env_steps"] if epoch_log else 0,
        "wall_s_incl_compile": wall,
        "episode_length": episode_length,
        "settings": settings.to_dict(),
        **_evidence(spans, "epoch_1", [e["compiles"] for e in steady]),
    }


# -- work per env step ----------------------------------------------------------------------------------------------


def work_per_env_step(cfg: train.TrainConfig, settings: PPOSettings) -> dict:
    """What each learner does with its env steps, from the settings: gradient steps over PPO's training step."""
    a2c_batch = cfg.a2c.num_envs * cfg.a2c.unroll_length
    span = settings.env_steps_per_training_step
    a2c_steps = span // a2c_batch if span % a2c_batch == 0 else span / a2c_batch
    return {
        "env_steps": span,
        "brax_ppo": {
            "gradient_steps": settings.gradient_steps_per_training_step,
            "kind": "minibatch",
            "transitions_per_gradient_step": settings.minibatch_transitions,
            "uses_of_each_transition": settings.num_updates_per_batch,
            "formula": (
                f"num_minibatches {settings.num_minibatches} x num_updates_per_batch "
                f"{settings.num_updates_per_batch} per batch_size {settings.batch_size} x unroll "
                f"{settings.unroll_length} x num_minibatches {settings.num_minibatches} env steps"
            ),
        },
        "a2c": {
            "gradient_steps": a2c_steps,
            "kind": "full batch",
            "transitions_per_gradient_step": a2c_batch,
            "uses_of_each_transition": 1,
            "formula": f"one step per num_envs {cfg.a2c.num_envs} x unroll {cfg.a2c.unroll_length} env steps",
        },
    }


# -- CLI ------------------------------------------------------------------------------------------------------------


def _table(result: dict, names: list[str]) -> str:
    raw = result.get("raw", {}).get("env_steps_per_s")
    rows = [f"{'contender':>13} {'env-steps/s':>13} {'vs raw':>7} {'steady compiles':>16}"]
    for name in names:
        rate = result[name]["env_steps_per_s"]
        against = f"{rate / raw:7.3f}" if raw else f"{'':>7}"
        rows.append(f"{name:>13} {rate:>13,.0f} {against} {result[name]['steady_compiles']:>16}")
    work = result.get("work_per_env_step")
    if work:
        ppo, a2c = work["brax_ppo"], work["a2c"]
        rows.append(
            f"per {work['env_steps']:,} env steps: brax PPO {ppo['gradient_steps']} minibatch gradient steps "
            f"({ppo['transitions_per_gradient_step']:,} transitions each), our A2C {a2c['gradient_steps']:g} "
            f"full-batch steps ({a2c['transitions_per_gradient_step']:,} transitions each)"
        )
    return "\n".join(rows)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="ant_target", help="task (envs_mjx.list_tasks() or point_mass)")
    parser.add_argument("--num-envs", type=int, default=4096, help="parallel envs (one seed)")
    parser.add_argument("--unroll", type=int, default=5, help="unroll length (A2C and PPO)")
    parser.add_argument("--updates-per-chunk", type=int, default=20, help="A2C updates per jitted chunk")
    parser.add_argument("--steps", type=int, default=20_000_000, help="env steps measured per contender (at least)")
    parser.add_argument("--ppo-epochs", type=int, default=6, help="brax PPO training epochs (num_evals - 1; >= 4)")
    parser.add_argument(
        "--ppo-warmup-epochs", type=int, default=2, help="brax PPO epochs left out of its rate (the first ones)"
    )
    parser.add_argument("--reset-mode", default="pool", choices=train.RESET_MODES, help="our wrappers' reset mode")
    parser.add_argument(
        "--contenders",
        default="raw,a2c_rollout,a2c_chunk,a2c_loop,brax_ppo,brax_ppo_ant",
        help="comma-separated subset to run, in this order",
    )
    parser.add_argument("--obs", default=None, help="the task's obs_type (--env.obs_type), e.g. pixels on ball_maze")
    parser.add_argument("--frame-stack", type=int, default=1, help="frames the policy sees (TrainConfig.frame_stack)")
    parser.add_argument(
        "--space-to-depth", default="auto", choices=("auto", "on", "off"),
        help="pixel policies: the conv torso's NetworkConfig.space_to_depth (auto: on but on the CPU)",
    )  # fmt: skip
    parser.add_argument("--out", default=None, help="output JSON path")
    args = parser.parse_args(argv)
    if args.ppo_epochs < 4 or not 0 <= args.ppo_warmup_epochs < args.ppo_epochs:
        parser.error("--ppo-epochs must be >= 4 and --ppo-warmup-epochs in [0, --ppo-epochs)")

    env = {"obs_type": args.obs} if args.obs else {}
    s2d = {"auto": None, "on": True, "off": False}[args.space_to_depth]
    cfg = a2c_config(
        args.task, args.num_envs, args.unroll, args.updates_per_chunk, args.reset_mode, env, args.frame_stack, s2d
    )
    task = train.make_env(cfg.task, cfg.env)
    settings = PPOSettings(num_envs=args.num_envs, unroll_length=args.unroll)
    n_calls = max(1, math.ceil(args.steps / cfg.units_per_chunk))
    device = jax.devices()[0]
    result = {
        "device": getattr(device, "device_kind", str(device)),
        "backend": jax.default_backend(),
        "device_count": jax.device_count(),
        "versions": _versions(),
        "xla_flags": os.environ.get("XLA_FLAGS"),  # a run under other XLA flags (command buffers, ...) says so
        "task": args.task,
        "num_envs": args.num_envs,
        "unroll_length": args.unroll,
        "updates_per_chunk": args.updates_per_chunk,
        "reset_mode": args.reset_mode,
        "env": env,
        "space_to_depth": {"requested": args.space_to_depth, "used": uses_space_to_depth(s2d)},
        "frame_stack": args.frame_stack,
        "steps_requested": args.steps,
        "ppo_epochs": args.ppo_epochs,
        "ppo_warmup_epochs": args.ppo_warmup_epochs,
        "brax_ppo_reward": "metrics['dense_reward'] of the task (the reward our A2C's dense method trains on)",
        "brax_ppo_ant_task": f"brax's own MJX ant, its reward, episodes of {_brax_compat.BRAX_ANT_EPISODE_LENGTH}",
        "work_per_env_step": work_per_env_step(cfg, settings),
    }
    log(f"device {result['device']} ({result['backend']}), {args.task}, {args.num_envs} envs, unroll {args.unroll}")
    ppo = functools.partial(
        bench_brax_ppo, settings=settings, steps=args.steps, epochs=args.ppo_epochs, warmup=args.ppo_warmup_epochs
    )
    runners = {
        "raw": lambda: bench_raw(cfg, task, n_calls),
        "a2c_rollout": lambda: bench_a2c_rollout(cfg, n_calls),
        "a2c_chunk": lambda: bench_a2c_chunk(cfg, n_calls),
        "a2c_loop": lambda: bench_a2c_loop(cfg, n_calls + 1),
        "brax_ppo": lambda: ppo(_brax_compat.DenseReward(task), episode_length=task.config.episode_length),
        "brax_ppo_ant": lambda: ppo(_brax_compat.brax_ant(), episode_length=_brax_compat.BRAX_ANT_EPISODE_LENGTH),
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
        log(
            f"{name:>12}: {result[name]['env_steps_per_s']:>12,.0f} env-steps/s, backend compiles in the timed "
            f"spans {result[name]['steady_compiles']} (first span {result[name]['first_span_compiles']})"
        )
        # After every contender, so that a run stopped part way keeps what it measured, beside (never over) `out`.
        write_json({**result, "complete": False}, partial)
    rates = {name: result[name]["env_steps_per_s"] for name in runners if name in result}
    result["ratios"] = {
        f"{a}_over_{b}": rates[a] / rates[b]
        for a in (*OURS, "brax_ppo")
        for b in ("raw", *PEERS)
        if a in rates and b in rates and a != b
    }
    result["steady_compiles_total"] = sum(result[name]["steady_compiles"] for name in contenders)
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
    log(_table(result, contenders))
    write_json({**result, "complete": True}, out)
    partial.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
