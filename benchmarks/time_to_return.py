"""Wall time to a success rate (and, on request, a dense return): our A2C (method dense) against brax PPO on the same
dense reward, one run.

Both trainers learn the task's dense shaping signal `metrics["dense_reward"]`: our A2C through its `dense` method,
brax PPO through `_brax_compat.DenseReward` (that metric handed over as `state.reward`). Our A2C is the one
`benchmarks/train_throughput.py` times (brax PPO's network sizes, pool resets, unroll 5, default preset); brax PPO
has brax's ant example's settings (`_brax_compat.PPOSettings`). Same env count and unroll length for both.

One shared evaluator (`Evaluator`) scores both, at about `--evals` evenly spaced points of `--steps` env steps and
before the first update: the same `--eval-episodes` episodes of the same task object (no auto-reset, each up to the
task's episode length), from the same starts (reset keys from `--eval-seed`, the same at every evaluation), each
trainer acting with its deterministic policy (its action distribution's mode: tanh of the Gaussian's mean, for both);
an episode's score is its summed `metrics["dense_reward"]` up to and including the step that ends it, and a point's
return is the mean over the episodes. Our A2C is evaluated every few chunks of its jitted chunk (no host loop), brax
PPO after each of its training epochs (`policy_params_fn`).

Clocks: `wall_s_incl_compile` is the time since the trainer started (its env, networks, reset and compilation
included), the evaluations themselves left out; `wall_s_excl_compile` subtracts the seconds of the compile events
(`_common.CompileLog`: tracing, lowering, XLA compiles) that fell outside the evaluations. The time to a target is
that of the first eval point whose return reaches it (`null` if none did: the curve is in the JSON to read others).
An eval point also holds the share of its episodes in which the task's `metrics["success"]` was set
(`success_rate`), and the time to each `--success-targets` rate is timed the same way: on ant_target that is the
measure to read, since a standing ant collects the healthy reward for the 500 steps (a return of about 500) while
one that reaches the target ends its episode early with less; `--targets` (dense returns) is empty by default.

    python benchmarks/time_to_return.py --num-envs 4096 --steps 5000000 --evals 5           # one GPU
    python benchmarks/time_to_return.py --num-envs 16 --steps 4000 --evals 2 --eval-episodes 4 --episode-length 50

Writes a JSON (`--out`, default `benchmarks/results/time_to_return_<device>_<task>_<envs>.json`): the card and
versions, the settings, every eval point of both trainers and the time to each `--success-targets` rate and
`--targets` return.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.wrappers.training import VmapWrapper

sys.path.insert(0, str(Path(__file__).resolve().parent))

import _brax_compat  # noqa: E402
from _brax_compat import PPOSettings  # noqa: E402
from _common import CompileLog, describe_device, device_tag, write_json  # noqa: E402
from train_throughput import a2c_config, log  # noqa: E402

from envs_mjx.spec import step_metrics  # noqa: E402
from sgd_jax import train  # noqa: E402
from sgd_jax.agents import a2c  # noqa: E402

# -- the shared evaluator -------------------------------------------------------------------------------------------


def _episode_scores(params: Any, *, act: Callable, task: Any, episodes: int, seed: int) -> dict[str, jax.Array]:
    """`act(params, obs [N, obs]) -> actions [N, A]`'s episodes: `{"return": summed metrics["dense_reward"],
    "success": 1 where metrics["success"] was set at a step of the episode}`, each `[episodes]` (the second only
    for a task that reports success)."""
    env = VmapWrapper(task)
    state = env.reset(jax.random.split(jax.random.PRNGKey(seed), episodes))
    has_success = "success" in step_metrics(task)

    def step(carry, _):
        state, alive, total, success = carry
        nxt = env.step(state, act(params, state.obs))
        total = total + alive * nxt.metrics["dense_reward"]
        if has_success:
            success = jnp.maximum(success, alive * (nxt.metrics["success"] > 0))
        return (nxt, alive * (1.0 - nxt.done), total, success), None

    zeros = jnp.zeros((episodes,), jnp.float32)
    init = (state, 1.0 + zeros, zeros, zeros)
    carry, _ = jax.lax.scan(step, init, None, length=task.config.episode_length)
    return {"return": carry[2], **({"success": carry[3]} if has_success else {})}


@dataclasses.dataclass(frozen=True)
class Evaluator:
    """One evaluation protocol for every trainer (module docstring): `episodes` episodes of the unbatched `task`
    from the reset keys of `seed`. `evaluator(act, params)` -> `{"return": dense returns [episodes], "success":
    [episodes] of 0/1}` (numpy; "success" only for a task that reports it); `act` must be the same object at every
    call of a trainer (one compile per trainer)."""

    task: Any
    episodes: int
    seed: int = 0
    _compiled: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def __call__(self, act: Callable, params: Any) -> dict[str, np.ndarray]:
        fn = self._compiled.get(act)
        if fn is None:
            fn = jax.jit(
                functools.partial(_episode_scores, act=act, task=self.task, episodes=self.episodes, seed=self.seed)
            )
            self._compiled[act] = fn
        return {k: np.asarray(v) for k, v in jax.device_get(fn(params)).items()}


def _a2c_act(params: Any, obs: jax.Array, *, network: Any, cfg: a2c.A2CConfig) -> jax.Array:
    """Our policy's mode; `params` = (network params, observation statistics) of one seed."""
    return a2c.forward(network, params[0], params[1], obs, cfg).dist.mode()


def _brax_act(params: Any, obs: jax.Array, *, make_policy: Callable) -> jax.Array:
    """brax PPO's deterministic action (its policy's mode); `params` = brax's (normalizer, policy, value)."""
    return make_policy(params, deterministic=True)(obs, jax.random.PRNGKey(0))[0]


# -- one trainer's curve --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Curve:
    """One trainer's eval points on a clock that leaves the evaluations out (`record` after its work is done)."""

    evaluator: Evaluator
    compiles: CompileLog
    start: float = dataclasses.field(default_factory=time.perf_counter)
    eval_s: float = 0.0
    train_compile_s: float = 0.0
    points: list = dataclasses.field(default_factory=list)

    def record(self, env_steps: int, act: Callable, params: Any) -> None:
        now = time.perf_counter()
        train_span = self.compiles.cut()
        self.train_compile_s += train_span["compile_s"]
        wall = now - self.start - self.eval_s
        scores = self.evaluator(act, params)
        returns = scores["return"]
        eval_span = self.compiles.cut()
        eval_s = time.perf_counter() - now
        self.eval_s += eval_s
        point = {
            "env_steps": int(env_steps),
            "wall_s_incl_compile": wall,
            "wall_s_excl_compile": wall - self.train_compile_s,
            "return": float(np.mean(returns)),
            "return_min": float(np.min(returns)),
            "return_max": float(np.max(returns)),
            "success_rate": float(np.mean(scores["success"])) if "success" in scores else None,
            "train_compile_s": self.train_compile_s,
            "train_backend_compiles_since_last": train_span["backend_compiles"],
            "eval_s": eval_s,
            "eval_backend_compiles": eval_span["backend_compiles"],
        }
        self.points.append(point)
        log(
            f"  {env_steps:>12,} env steps  {wall:8.1f} s ({point['wall_s_excl_compile']:7.1f} s without compiling)"
            f"  return {point['return']:8.2f}"
            + ("" if point["success_rate"] is None else f"  success {point['success_rate']:.3f}")
        )

    def summary(self, targets: list[float], success_targets: list[float]) -> dict:
        keys = ("env_steps", "wall_s_incl_compile", "wall_s_excl_compile", "return", "success_rate")

        def first(metric: str, target: float) -> dict | None:
            hit = next((p for p in self.points if p[metric] is not None and p[metric] >= target), None)
            return None if hit is None else {k: hit[k] for k in keys}

        return {
            "points": self.points,
            "time_to_target": {f"{t:g}": first("return", t) for t in targets},
            "time_to_success": {f"{t:g}": first("success_rate", t) for t in success_targets},
            "eval_s_total": self.eval_s,
        }


#: (dense returns, success rates) to time
Targets = tuple[list[float], list[float]]


# -- the trainers ---------------------------------------------------------------------------------------------------


def run_a2c(cfg: train.TrainConfig, evaluator: Evaluator, *, steps: int, evals: int, targets: Targets) -> dict:
    """Our jitted chunk back to back, evaluated every `round(chunks / evals)` chunks (and after the last)."""
    n_chunks = max(1, math.ceil(steps / cfg.units_per_chunk))
    every = max(1, round(n_chunks / evals))
    with CompileLog() as compiles:
        curve = Curve(evaluator, compiles)
        fns, reward_params = train.build(cfg)
        act = functools.partial(_a2c_act, network=fns.static.network, cfg=cfg.a2c)

        def seed0(state: train.TrainState) -> tuple[Any, Any]:
            return jax.tree.map(lambda x: x[0], (state.params, state.obs_stats))

        state = jax.block_until_ready(fns.init(jax.random.PRNGKey(cfg.seed)))
        curve.record(0, act, seed0(state))
        for k in range(1, n_chunks + 1):
            state, _ = fns.chunk(state, reward_params)
            if k % every == 0 or k == n_chunks:
                curve.record(k * cfg.units_per_chunk, act, seed0(jax.block_until_ready(state)))
    summary = curve.summary(*targets)
    return {"env_steps_per_chunk": cfg.units_per_chunk, "chunks": n_chunks, "eval_every_chunks": every, **summary}


def run_brax_ppo(
    task: Any, settings: PPOSettings, evaluator: Evaluator, *, steps: int, evals: int, targets: Targets
) -> dict:
    """brax PPO on `DenseReward(task)` in `evals` epochs of `round(steps / evals)` env steps (whole training steps),
    evaluated before training and after each epoch."""
    per_step = settings.env_steps_per_training_step
    per_epoch = max(1, round(steps / evals / per_step)) * per_step
    acts: dict[int, Callable] = {}
    with CompileLog() as compiles:
        curve = Curve(evaluator, compiles)

        def on_params(step: int, make_policy: Callable, params: Any) -> None:
            act = acts.setdefault(id(make_policy), functools.partial(_brax_act, make_policy=make_policy))
            curve.record(step, act, jax.block_until_ready(params))

        _brax_compat.train_ppo(
            _brax_compat.DenseReward(task),
            settings,
            num_timesteps=per_epoch * evals,
            num_evals=evals + 1,
            episode_length=task.config.episode_length,
            progress_fn=lambda *_: None,
            policy_params_fn=on_params,
        )
    summary = curve.summary(*targets)
    return {"env_steps_per_epoch": per_epoch, "epochs": evals, "settings": settings.to_dict(), **summary}


# -- CLI ------------------------------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="ant_target", help="a task with metrics['dense_reward']")
    parser.add_argument("--num-envs", type=int, default=4096, help="parallel envs of each trainer (one seed)")
    parser.add_argument("--unroll", type=int, default=5, help="unroll length (A2C and PPO)")
    parser.add_argument("--updates-per-chunk", type=int, default=20, help="A2C updates per jitted chunk")
    parser.add_argument("--steps", type=int, default=5_000_000, help="env steps each trainer trains (about)")
    parser.add_argument("--evals", type=int, default=5, help="evaluations of each trainer after the initial one")
    parser.add_argument("--eval-episodes", type=int, default=128, help="episodes of every evaluation")
    parser.add_argument("--eval-seed", type=int, default=0, help="the evaluation episodes' reset keys")
    parser.add_argument("--episode-length", type=int, default=None, help="the task's episode length (its own)")
    parser.add_argument(
        "--targets", default="", help="dense returns to time, comma-separated (ant_target: a standing ant scores ~500)"
    )
    parser.add_argument(
        "--success-targets", default="0.5,0.8,0.9", help="success rates to time, comma-separated (the paper's metric)"
    )
    parser.add_argument("--trainers", default="a2c,brax_ppo", help="comma-separated subset, in this order")
    parser.add_argument("--out", default=None, help="output JSON path")
    args = parser.parse_args(argv)
    targets = [float(t) for t in args.targets.split(",") if t.strip()]
    success_targets = [float(t) for t in args.success_targets.split(",") if t.strip()]
    trainers = args.trainers.split(",")
    if not set(trainers) <= {"a2c", "brax_ppo"} or args.evals < 1:
        parser.error("--trainers takes a2c and/or brax_ppo; --evals must be >= 1")

    env = {} if args.episode_length is None else {"episode_length": args.episode_length}
    cfg = a2c_config(args.task, args.num_envs, args.unroll, args.updates_per_chunk, "pool", env)
    task = train.make_env(cfg.task, cfg.env)
    if "dense_reward" not in step_metrics(task):
        parser.error(f"{args.task} reports no metrics['dense_reward']")
    settings = PPOSettings(num_envs=args.num_envs, unroll_length=args.unroll)
    evaluator = Evaluator(task, args.eval_episodes, args.eval_seed)
    result = {
        **describe_device(),
        "task": args.task,
        "episode_length": task.config.episode_length,
        "num_envs": args.num_envs,
        "unroll_length": args.unroll,
        "steps_requested": args.steps,
        "evals": args.evals,
        "evaluator": {
            "episodes": args.eval_episodes,
            "seed": args.eval_seed,
            "policy": "deterministic (the action distribution's mode)",
            "score": "summed metrics['dense_reward'] until the episode ends or its length",
            "success": "1 if metrics['success'] was set at a step of the episode",
        },
        "targets": targets,
        "success_targets": success_targets,
        "a2c_config": cfg.to_dict(),
    }
    log(f"device {result['device_kind']}, {args.task}, {args.num_envs} envs, {args.steps:,} env steps a trainer")
    name = f"time_to_return_{device_tag()}_{args.task}_{args.num_envs}.json"
    out = Path(args.out or Path(__file__).resolve().parent / "results" / name)
    partial = out.with_name(out.stem + ".partial.json")
    both = (targets, success_targets)
    for name in trainers:
        log(name)
        if name == "a2c":
            result[name] = run_a2c(cfg, evaluator, steps=args.steps, evals=args.evals, targets=both)
        else:
            result[name] = run_brax_ppo(task, settings, evaluator, steps=args.steps, evals=args.evals, targets=both)
        write_json({**result, "complete": False}, partial)
    for what, field, values in (
        ("dense return", "time_to_target", targets),
        ("success", "time_to_success", success_targets),
    ):
        for target in values:
            key = f"{target:g}"
            reached = {name: result[name][field][key] for name in trainers}
            said = [f"{n} {'not reached' if r is None else format(r['wall_s_incl_compile'], '.1f') + ' s'}"
                    for n, r in reached.items()]  # fmt: skip
            log(f"time to {what} {key} (compilation included): {', '.join(said)}")
    write_json({**result, "complete": True}, out)
    partial.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
