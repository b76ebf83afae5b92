"""The A2C training loop: jitted rollouts of vmapped envs, a pluggable reward, the update, seeds as a vmapped axis; CLI.

    python -m sgd_jax.train --task ant_target --method dense --preset default [--seeds 3] [--run-dir DIR] [--resume]

`make_train(cfg, env, reward_fn)` returns pure jitted functions (`TrainFns`): one A2C update is a `lax.scan` rollout
of `a2c.unroll_length` steps of `a2c.num_envs` envs (`envs_mjx.wrappers.wrap_for_training`: episode limit and real
resets), the method's `reward_fn(reward_params, transition)` applied to the whole unroll inside the jit, and
`sgd_jax.a2c.update`; a chunk is `updates_per_chunk` updates in one `lax.scan`, vmapped over seeds. The host loop
(`sgd_jax.loop.run`) does everything impure: logs, checkpoints, evaluation, progress, resumption.

Units: env steps are control steps summed over envs and seeds (`--total-steps` counts them that way too, so
`--seeds 3 --total-steps 3000000` trains each seed for 1M steps). Episode statistics (success rate, sparse and dense
return, length, the last value of every task metric) are over the episodes that finished in the chunk, read from
`info["final_metrics"]`, pooled over seeds (`per_seed` lists them by seed).
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import functools
import inspect
import json
import sys
import textwrap
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State
from brax.envs.wrappers.training import VmapWrapper
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from sgd_jax import a2c, loop, rewards
from sgd_jax.a2c import A2CConfig
from sgd_jax.networks import ActorCritic, NetworkConfig, make_network

PRESETS = ("tiny", "default", "paper")
RESET_MODES = ("fresh", "pool")
#: XLA options that halve CPU compile times for slower code: for programs that run once (init) or briefly (tiny).
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


# --------------------------------------------------------------------------------------------------------------
# Typed data


@struct.dataclass
class Transition:
    """One rollout step of every env; leaves `[B, ...]` (`[T, B, ...]` once scanned)."""

    obs: jax.Array
    """s_t `[B, *obs_shape]`."""
    action: jax.Array
    """The action the env received `[B, A]` (int32 `[B]` for discrete actions)."""
    raw_action: jax.Array
    """The policy's raw sample (pre-tanh for a squashed Gaussian; the action itself otherwise)."""
    reward: jax.Array
    """The task's sparse reward `[B]` (+1 on reaching the goal)."""
    done: jax.Array
    """`[B]` 1.0 where the episode ended at this step (termination or time limit)."""
    truncation: jax.Array
    """`[B]` 1.0 where it ended by the time limit only (bootstrap the value of `next_obs`)."""
    next_obs: jax.Array
    """s'_t `[B, *obs_shape]`: the real next observation, `info["final_obs"]` (never the next episode's first)."""
    info: dict
    """The step's metrics `name -> [B]` (`info["final_metrics"]`: e.g. dense_reward, success)."""


@struct.dataclass
class EpisodeTotals:
    """Running sums of the episodes in progress, `[B]` per env."""

    sparse_return: jax.Array
    dense_return: jax.Array
    length: jax.Array


@struct.dataclass
class TrainState:
    """Everything one seed's training needs to continue exactly (seeds stack it on a leading axis `[S]`)."""

    params: Any
    opt_state: Any
    obs_stats: a2c.RunningStats
    env_state: State
    """The batched, wrapped env state `[B, ...]`."""
    episode: EpisodeTotals
    key: jax.Array
    """Raw PRNG key `[2]` uint32."""
    update_step: jax.Array
    """A2C updates done, int32 `[]`."""


@struct.dataclass
class _RolloutCarry:
    env_state: State
    episode: EpisodeTotals


@struct.dataclass
class EpisodeEnds:
    """Per step `[B]`: the finished episode's totals where `done`, else 0."""

    sparse_return: jax.Array
    dense_return: jax.Array
    length: jax.Array


@struct.dataclass
class EvalResult:
    """Episodes of the policy from fresh starts, one per env `[N]`; `record` holds steps `[L, N, ...]` if asked."""

    success: jax.Array
    sparse_return: jax.Array
    dense_return: jax.Array
    length: jax.Array
    final: dict
    """The metrics of each episode's last step, `name -> [N]`."""
    record: dict | None = None
    """obs `[L, N, *obs]`, action, xy `[L, N, 2]`, alive `[L, N]`, ring `[L, N]` and qpos `[L, N, nq]` where the
    task has them."""


# --------------------------------------------------------------------------------------------------------------
# Config


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run (the A2C and network settings are nested)."""

    task: str = "ant_target"
    """Task name: one of envs_mjx.list_tasks(), or the test-only point_mass (sgd_jax.testing)."""
    method: str = "dense"
    """Training reward: a name registered in sgd_jax.rewards.REWARDS (sparse, dense, ...)."""
    preset: str = "default"
    """Size preset the other fields start from: tiny (tests), default (a CPU, minutes), paper (a GPU)."""
    seeds: int = 1
    """Independent seeds, trained together as a vmapped axis of one compiled program."""
    seed: int = 0
    """Base PRNG seed (seed i of --seeds uses a key split from it)."""
    total_steps: int = 2_000_000
    """Env steps to train, summed over envs and seeds (rounded up to whole chunks)."""
    updates_per_chunk: int = 20
    """A2C updates per jitted chunk (one metrics line, one progress tick)."""
    checkpoint_every: int = 10
    """Checkpoint every this many chunks (and at the end, and at a new best)."""
    keep_checkpoints: int = 3
    """Latest checkpoints kept (the best one is kept besides)."""
    best_metric: str = "auto"
    """Metrics-line key whose best value's checkpoint is kept: "auto" (dense_return for the dense method, else the
    task's sparse return), "" for none, prefix "-" to minimise."""
    eval_every: int = 0
    """Evaluate the deterministic policy every this many chunks (0: never)."""
    eval_episodes: int = 16
    """Episodes per seed of each evaluation."""
    reset_mode: str = "fresh"
    """How finished envs restart: "fresh" (a new reset per env) or "pool" (from a pool of pre-drawn starts)."""
    pool_size: int = 256
    """Starts in the pool (reset_mode pool)."""
    pool_refresh: int = 4
    """Pool starts redrawn per step (reset_mode pool)."""
    time_limit: float = 0.0
    """Stop, with a checkpoint, after the first chunk that ends this many seconds into the run (0: no limit);
    --resume continues it exactly."""
    devices: int = 0
    """Devices the env batch is sharded over (the first N of jax.devices(); 0: all). a2c.num_envs is the global
    env count per seed and must divide by it; parameters are replicated and the compiler averages the gradients."""
    fast_compile: bool = False
    """Compile with XLA's backend optimisations off: about half the compile time, slower steps (tests, tiny runs)."""
    a2c: A2CConfig = dataclasses.field(default_factory=A2CConfig)
    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)
    env: dict = dataclasses.field(default_factory=dict)
    """Overrides of the task's config fields (--env.FIELD VALUE)."""
    reward: dict = dataclasses.field(default_factory=dict)
    """Keyword options of the method's reward factory (--reward-kw KEY=VALUE)."""

    @property
    def best_metric_key(self) -> str | None:
        """`best_metric` resolved ("auto" by method; None when empty)."""
        if self.best_metric == "auto":
            return "dense_return" if self.method == "dense" else "return"
        return self.best_metric or None

    @property
    def units_per_chunk(self) -> int:
        """Env steps one chunk advances: updates x unroll x envs x seeds."""
        return self.updates_per_chunk * self.a2c.unroll_length * self.a2c.num_envs * self.seeds

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting (tasks and methods included)."""
        for name in (
            "seeds",
            "total_steps",
            "updates_per_chunk",
            "checkpoint_every",
            "keep_checkpoints",
            "eval_episodes",
            "pool_size",
            "pool_refresh",
        ):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be >= 0, got {self.eval_every}")
        if not self.time_limit >= 0:
            raise ValueError(f"time_limit must be >= 0 seconds, got {self.time_limit}")
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {self.preset!r}")
        if self.reset_mode not in RESET_MODES:
            raise ValueError(f"reset_mode must be one of {RESET_MODES}, got {self.reset_mode!r}")
        if self.reset_mode == "pool" and self.pool_refresh > self.pool_size:
            raise ValueError(f"pool_refresh ({self.pool_refresh}) must be <= pool_size ({self.pool_size})")
        if self.task not in all_tasks():
            raise ValueError(f"task {self.task!r} is unknown; valid tasks: {', '.join(all_tasks())}")
        if self.method not in rewards.REWARDS:
            raise ValueError(f"method {self.method!r} is not registered; valid methods: {', '.join(rewards.REWARDS)}")
        self.a2c.validate("a2c")
        self.network.validate("network")
        available = jax.device_count()
        if not 0 <= self.devices <= available:
            raise ValueError(f"devices must be in [0, {available}] (0: all {available} devices), got {self.devices}")
        devices = self.num_devices
        if self.a2c.num_envs % devices:
            raise ValueError(
                f"a2c.num_envs ({self.a2c.num_envs}) must be divisible by the device count ({devices}); "
                f"use a multiple of {devices} or pass --devices"
            )

    @property
    def num_devices(self) -> int:
        """The devices the run uses: `devices`, or all of them when 0."""
        return self.devices or jax.device_count()

    def layout(self) -> dict:
        """How the batch is spread: devices used, envs per device (per seed), global envs and batch per update."""
        n = self.num_devices
        return {
            "devices": n,
            "device_kind": jax.devices()[0].device_kind,
            "envs_per_device": self.a2c.num_envs // n,
            "envs_global": self.a2c.num_envs * self.seeds,
            "batch_per_update_global": self.a2c.num_envs * self.a2c.unroll_length * self.seeds,
        }

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """The inverse of `to_dict` (tuples restored from JSON lists)."""
        d = dict(d)
        a2c_cfg = _from_fields(A2CConfig, d.pop("a2c", {}))
        net_cfg = _from_fields(NetworkConfig, d.pop("network", {}))
        return _from_fields(cls, d, a2c=a2c_cfg, network=net_cfg)


def _from_fields(cls: type, values: dict, **extra: Any) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name in values:
            v = values[f.name]
            kwargs[f.name] = tuple(v) if isinstance(v, list) and _is_tuple(hints[f.name]) else v
    unknown = sorted(set(values) - {f.name for f in dataclasses.fields(cls)})
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    return cls(**kwargs, **extra)


def _is_tuple(tp: Any) -> bool:
    return typing.get_origin(tp) is tuple


def preset_overrides(preset: str, task: str) -> dict[str, dict]:
    """The fields a preset sets, by section: "train" (TrainConfig), "a2c", "network", "env" (the task's config).

    tiny: tests (seconds on a CPU). default: a CPU in minutes (the README's ant_target dense run). paper: the
    paper's scale for one GPU (100M env steps a seed, A3C's n-step returns).
    """
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    if preset == "tiny":
        return {
            "train": {
                "total_steps": 800,
                "updates_per_chunk": 5,
                "checkpoint_every": 2,
                "eval_episodes": 4,
                "fast_compile": True,
            },
            "a2c": {"num_envs": 8, "unroll_length": 5, "learning_rate": 3e-3},
            "network": {"policy_hidden_sizes": (32, 32), "value_hidden_sizes": (32, 32)},
            "env": {},
        }
    # Gaussian policies (the Ant tasks) learn best here without an entropy bonus; ball_maze's categorical keeps A3C's.
    entropy = {} if task == "ball_maze" else {"entropy_coef": 0.0}
    if preset == "default":
        return {
            "train": {"total_steps": 1_000_000, "updates_per_chunk": 20, "checkpoint_every": 10, "eval_every": 0},
            "a2c": {"num_envs": 64, "unroll_length": 5, **entropy},
            "network": {},
            "env": {},
        }
    env = {"obs_type": "pixels"} if task == "ball_maze" else {}
    return {
        "train": {
            "total_steps": 100_000_000,
            "updates_per_chunk": 50,
            "checkpoint_every": 20,
            "eval_every": 20,
            "eval_episodes": 64,
            "reset_mode": "pool",
            "pool_size": 1024,
            "pool_refresh": 16,
        },
        "a2c": {"num_envs": 2048, "unroll_length": 5, "gae_lambda": 1.0, **entropy},
        "network": {"policy_hidden_sizes": (256, 256), "value_hidden_sizes": (256, 256)},
        "env": env,
    }


def make_config(task: str, method: str, preset: str = "default", **sections: dict) -> TrainConfig:
    """The preset's config for (task, method) with overrides: `train={...}, a2c={...}, network={...}, env={...}`.

    Unknown field names raise ValueError naming them. The result is validated.
    """
    unknown = sorted(set(sections) - {"train", "a2c", "network", "env", "reward"})
    if unknown:
        raise ValueError(f"unknown config section(s) {unknown}: use train, a2c, network, env or reward")
    base = preset_overrides(preset, task)
    a2c_cfg = _replace_checked(A2CConfig(), {**base["a2c"], **sections.get("a2c", {})}, "a2c")
    net_cfg = _replace_checked(NetworkConfig(), {**base["network"], **sections.get("network", {})}, "network")
    train = {**base["train"], **sections.get("train", {})}
    env = {**base["env"], **sections.get("env", {})}
    cfg = _replace_checked(
        TrainConfig(
            task=task,
            method=method,
            preset=preset,
            a2c=a2c_cfg,
            network=net_cfg,
            env=env,
            reward=dict(sections.get("reward", {})),
        ),
        train,
        "",
    )
    cfg.validate()
    return cfg


def _replace_checked(cfg: Any, overrides: dict, section: str) -> Any:
    names = {f.name for f in dataclasses.fields(cfg)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        where = f"{section}." if section else ""
        raise ValueError(f"unknown config field(s) {', '.join(where + u for u in unknown)}")
    return dataclasses.replace(cfg, **overrides)


# --------------------------------------------------------------------------------------------------------------
# Tasks


def all_tasks() -> list[str]:
    """The tasks the trainer knows: envs_mjx's and the test-only ones of sgd_jax.testing."""
    import envs_mjx
    from sgd_jax import testing

    return sorted(set(envs_mjx.list_tasks()) | set(testing.TASKS))


def task_config_class(task: str) -> type:
    """The config dataclass of `task` (for --env.FIELD flags)."""
    from sgd_jax import testing

    if task in testing.TASKS:
        return testing.TASKS[task][1]
    import envs_mjx

    return type(envs_mjx.default_config(task))


def make_env(task: str, overrides: dict | None = None) -> Any:
    """The unbatched task `task` with config `overrides` (raises ValueError for unknown tasks or fields)."""
    from sgd_jax import testing

    overrides = dict(overrides or {})
    if task in testing.TASKS:
        return testing.make(task, **overrides)
    import envs_mjx

    if task not in envs_mjx.list_tasks():
        raise ValueError(f"task {task!r} is unknown; valid tasks: {', '.join(all_tasks())}")
    return envs_mjx.make(task, **overrides)


def wrap_env(cfg: TrainConfig, env: Any) -> Any:
    """The training stack of `env`: vmap over envs, episode limit, real resets (`wrap_for_training`)."""
    from envs_mjx.wrappers import wrap_for_training

    return wrap_for_training(env, reset_mode=cfg.reset_mode, pool_size=cfg.pool_size, pool_refresh=cfg.pool_refresh)


def obs_spec(env: Any) -> jax.ShapeDtypeStruct:
    """Shape and dtype of one observation of the unbatched `env` (by `jax.eval_shape`: nothing runs)."""
    return jax.eval_shape(env.reset, jax.ShapeDtypeStruct((2,), jnp.uint32)).obs


# --------------------------------------------------------------------------------------------------------------
# The jitted functions


@dataclasses.dataclass(frozen=True)
class _Static:
    """What the traced functions need besides arrays (passed with functools.partial, never hashed)."""

    cfg: TrainConfig
    env: Any
    """The wrapped, batched training env."""
    network: ActorCritic
    optimizer: Any
    reward_fn: Callable
    obs: jax.ShapeDtypeStruct
    """Shape and dtype of one observation."""
    shardings: Any = None
    """Per-leaf shardings of the seed-stacked TrainState on many devices, else None."""


def _env_step(
    carry: _RolloutCarry, key: jax.Array, *, params: Any, obs_stats: a2c.RunningStats, static: _Static
) -> tuple[_RolloutCarry, tuple[Transition, EpisodeEnds]]:
    """One step of every env: sample from the policy, step, record the transition and finished episodes."""
    state = carry.env_state
    output = a2c.forward(static.network, params, obs_stats, state.obs, static.cfg.a2c)
    action, raw_action = output.dist.sample(key)
    nxt = static.env.step(state, action)
    info = dict(nxt.info["final_metrics"])
    transition = Transition(
        obs=state.obs,
        action=action,
        raw_action=raw_action,
        reward=nxt.reward,
        done=nxt.done,
        truncation=nxt.info["truncation"],
        next_obs=nxt.info["final_obs"],
        info=info,
    )
    ep = carry.episode
    dense = info.get("dense_reward", jnp.zeros_like(nxt.reward))
    totals = EpisodeTotals(
        sparse_return=ep.sparse_return + nxt.reward, dense_return=ep.dense_return + dense, length=ep.length + 1
    )
    ended = nxt.done > 0
    ends = EpisodeEnds(
        sparse_return=jnp.where(ended, totals.sparse_return, 0.0),
        dense_return=jnp.where(ended, totals.dense_return, 0.0),
        length=jnp.where(ended, totals.length, 0),
    )
    episode = jax.tree.map(lambda x: jnp.where(ended, jnp.zeros_like(x), x), totals)
    return _RolloutCarry(env_state=nxt, episode=episode), (transition, ends)


def rollout(state: TrainState, key: jax.Array, *, static: _Static) -> tuple[TrainState, Transition, EpisodeEnds]:
    """`a2c.unroll_length` steps of the policy in every env (one seed). Returns leaves `[T, B, ...]`."""
    step = functools.partial(_env_step, params=state.params, obs_stats=state.obs_stats, static=static)
    carry = _RolloutCarry(env_state=state.env_state, episode=state.episode)
    keys = jax.random.split(key, static.cfg.a2c.unroll_length)
    carry, (transitions, ends) = jax.lax.scan(step, carry, keys)
    return state.replace(env_state=carry.env_state, episode=carry.episode), transitions, ends


def _episode_metrics(tr: Transition, ends: EpisodeEnds) -> dict[str, jax.Array]:
    """Sums over the finished episodes of an unroll `[T, B]` ("episodes", "sum/...") and per-step means ("step/...")."""
    done = tr.done.astype(jnp.float32)
    out = {
        "episodes": jnp.sum(done),
        "sum/return": jnp.sum(ends.sparse_return),
        "sum/dense_return": jnp.sum(ends.dense_return),
        "sum/length": jnp.sum(ends.length.astype(jnp.float32)),
    }
    for name, value in tr.info.items():
        if value.shape == done.shape:
            out[f"sum/final/{name}"] = jnp.sum(done * value)
            out[f"step/{name}"] = jnp.mean(value)
    return out


def update(state: TrainState, reward_params: Any, *, static: _Static) -> tuple[TrainState, dict[str, jax.Array]]:
    """One A2C update of one seed: rollout, the method's reward on the whole unroll, the gradient step."""
    key, rollout_key, loss_key = jax.random.split(state.key, 3)
    state, tr, ends = rollout(state, rollout_key, static=static)
    reward = static.reward_fn(reward_params, tr).astype(jnp.float32)
    if reward.shape != tr.reward.shape:
        raise ValueError(f"reward_fn must return one reward per step {tr.reward.shape}, got {reward.shape}")
    done = tr.done.astype(jnp.float32)
    batch = a2c.Batch(
        obs=tr.obs,
        next_obs=tr.next_obs,
        raw_action=tr.raw_action,
        reward=reward,
        termination=done * (1.0 - tr.truncation.astype(jnp.float32)),
        done=done,
    )
    learned = a2c.Learned(params=state.params, opt_state=state.opt_state, obs_stats=state.obs_stats)
    learned, metrics = a2c.update(
        learned, batch, loss_key, network=static.network, optimizer=static.optimizer, cfg=static.cfg.a2c
    )
    metrics = {**metrics, **_episode_metrics(tr, ends), "reward_mean": jnp.mean(reward)}
    state = state.replace(
        params=learned.params,
        opt_state=learned.opt_state,
        obs_stats=learned.obs_stats,
        key=key,
        update_step=state.update_step + 1,
    )
    return state, metrics


def _chunk_body(state: TrainState, _: None, *, reward_params: Any, static: _Static):
    return update(state, reward_params, static=static)


def _is_summed(name: str) -> bool:
    return name == "episodes" or name.startswith("sum/")


def chunk(state: TrainState, reward_params: Any, *, static: _Static) -> tuple[TrainState, dict[str, jax.Array]]:
    """`updates_per_chunk` updates of one seed in one `lax.scan`; episode sums are summed, the rest averaged."""
    body = functools.partial(_chunk_body, reward_params=reward_params, static=static)
    state, metrics = jax.lax.scan(body, state, None, length=static.cfg.updates_per_chunk)
    return state, {k: jnp.sum(v, 0) if _is_summed(k) else jnp.mean(v, 0) for k, v in metrics.items()}


def _seeds_chunk(state: TrainState, reward_params: Any, *, static: _Static):
    state, metrics = jax.vmap(functools.partial(chunk, static=static), in_axes=(0, None))(state, reward_params)
    if static.shardings is not None:
        state = jax.lax.with_sharding_constraint(state, static.shardings)
    return state, metrics


def fresh_policy(
    params_key: jax.Array, init_params: Any, *, static: _Static, obs: jax.ShapeDtypeStruct
) -> tuple[Any, a2c.RunningStats]:
    """(params, obs_stats) of a fresh seed: `init_params` or the network's initialisation, and an empty normaliser
    (per-feature for vector observations, one scalar for images)."""
    if init_params is None:
        init_params = static.network.init(params_key, jnp.zeros(obs.shape, obs.dtype))
    return init_params, a2c.init_stats(obs.shape if len(obs.shape) == 1 else (1,))


def init_state(key: jax.Array, init_params: Any, *, static: _Static, obs: jax.ShapeDtypeStruct) -> TrainState:
    """A fresh state of one seed (`init_params`, if not None, replaces the network's random initialisation)."""
    params_key, env_key, run_key = jax.random.split(key, 3)
    init_params, obs_stats = fresh_policy(params_key, init_params, static=static, obs=obs)
    env_state = static.env.reset(jax.random.split(env_key, static.cfg.a2c.num_envs))
    zeros = jnp.zeros((static.cfg.a2c.num_envs,), jnp.float32)
    return TrainState(
        params=init_params,
        opt_state=static.optimizer.init(init_params),
        obs_stats=obs_stats,
        env_state=env_state,
        episode=EpisodeTotals(sparse_return=zeros, dense_return=zeros, length=jnp.zeros_like(zeros, jnp.int32)),
        key=run_key,
        update_step=jnp.zeros((), jnp.int32),
    )


def _seeds_init(key: jax.Array, init_params: Any, *, static: _Static, obs: jax.ShapeDtypeStruct) -> TrainState:
    keys = jax.random.split(key, static.cfg.seeds)
    state = jax.vmap(functools.partial(init_state, static=static, obs=obs), in_axes=(0, None))(keys, init_params)
    if static.shardings is not None:
        state = jax.lax.with_sharding_constraint(state, static.shardings)
    return state


# -- evaluation rollouts (no auto-reset: one episode per env) ---------------------------------------------------


@struct.dataclass
class _EvalCarry:
    state: State
    alive: jax.Array
    success: jax.Array
    sparse_return: jax.Array
    dense_return: jax.Array
    length: jax.Array
    final: dict


def _eval_step(
    carry: _EvalCarry, key: jax.Array, *, params, obs_stats, static: _Static, task, deterministic: bool, record: bool
):
    """One step of every evaluation env; finished envs keep stepping but count no more."""
    state = carry.state
    output = a2c.forward(static.network, params, obs_stats, state.obs, static.cfg.a2c)
    action = output.dist.mode() if deterministic else output.dist.sample(key)[0]
    nxt = task.step(state, action)
    alive = carry.alive
    live = alive.astype(jnp.float32)
    dense = nxt.metrics.get("dense_reward", jnp.zeros_like(nxt.reward))
    new = _EvalCarry(
        state=nxt,
        alive=alive & (nxt.done == 0),
        success=carry.success | (alive & (nxt.metrics.get("success", nxt.reward) > 0)),
        sparse_return=carry.sparse_return + live * nxt.reward,
        dense_return=carry.dense_return + live * dense,
        length=carry.length + alive.astype(jnp.int32),
        final=jax.tree.map(lambda n, o: jnp.where(alive, n, o), dict(nxt.metrics), carry.final),
    )
    if not record:
        return new, None
    rec = {"obs": state.obs, "action": action, "xy": task.env.planar_position(state), "alive": alive}
    if "ring" in state.info:
        rec["ring"] = state.info["ring"]
    if hasattr(state.pipeline_state, "qpos"):  # MuJoCo tasks: lets a video replay the episode
        rec["qpos"] = state.pipeline_state.qpos
    return new, rec


def policy_rollout(
    params, obs_stats, key, *, static: _Static, num_episodes: int, deterministic: bool = True, record: bool = False
) -> EvalResult:
    """`num_episodes` episodes of one seed's policy (mode, or sampled), each at most `episode_length` steps."""
    task = VmapWrapper(static.env.unwrapped)
    reset_key, step_key = jax.random.split(key)
    state = task.reset(jax.random.split(reset_key, num_episodes))
    zeros = jnp.zeros((num_episodes,), jnp.float32)
    carry = _EvalCarry(
        state=state,
        alive=jnp.ones((num_episodes,), bool),
        success=jnp.zeros((num_episodes,), bool),
        sparse_return=zeros,
        dense_return=zeros,
        length=jnp.zeros((num_episodes,), jnp.int32),
        final=dict(state.metrics),
    )
    body = functools.partial(
        _eval_step,
        params=params,
        obs_stats=obs_stats,
        static=static,
        task=task,
        deterministic=deterministic,
        record=record,
    )
    steps = static.env.unwrapped.config.episode_length
    carry, rec = jax.lax.scan(body, carry, jax.random.split(step_key, steps))
    return EvalResult(
        success=carry.success,
        sparse_return=carry.sparse_return,
        dense_return=carry.dense_return,
        length=carry.length,
        final=carry.final,
        record=rec,
    )


def summarise_eval(result: EvalResult) -> dict[str, float]:
    """Success rate, mean returns and length over all evaluated episodes (seeds pooled)."""
    r = jax.device_get(result)
    out = {
        "success_rate": float(np.mean(r.success)),
        "return": float(np.mean(r.sparse_return)),
        "dense_return": float(np.mean(r.dense_return)),
        "episode_length": float(np.mean(r.length)),
        "episodes": int(np.size(r.success)),
    }
    out.update({f"final/{k}": float(np.mean(v)) for k, v in r.final.items() if np.ndim(v) == np.ndim(r.success)})
    return out


# -- host-side summary of chunk metrics -------------------------------------------------------------------------

_RENAMED = {
    "sum/return": "return",
    "sum/dense_return": "dense_return",
    "sum/length": "episode_length",
    "sum/final/success": "success_rate",
}
_PER_SEED = ("success_rate", "return", "dense_return")


def summarise_chunk(state: Any, metrics: dict) -> dict:
    """Host metrics of one chunk (`metrics`: name -> numpy `[S]`): episode ratios pooled over seeds, the rest
    averaged over seeds; with several seeds `per_seed` holds each seed's success rate and returns."""
    del state
    episodes = np.asarray(metrics["episodes"], np.float64)
    total = float(episodes.sum())
    line: dict[str, Any] = {"episodes": int(total)}
    per_seed: dict[str, list] = {}
    for name, value in metrics.items():
        value = np.asarray(value, np.float64)
        if name == "episodes":
            continue
        if name.startswith("sum/"):
            key = _RENAMED.get(name, name[len("sum/") :])
            line[key] = float(value.sum() / total) if total > 0 else None
            if key in _PER_SEED and value.size > 1:
                per_seed[key] = [float(v / e) if e > 0 else None for v, e in zip(value, episodes, strict=True)]
        else:
            line[name] = float(value.mean())
    if per_seed:
        line["per_seed"] = per_seed
    return line


# -- the bundle ---------------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrainFns:
    """The jitted functions of one training setup. States carry a leading seeds axis `[S]` unless noted."""

    cfg: TrainConfig
    static: _Static
    init: Callable[[jax.Array], TrainState]
    """key -> seed-stacked TrainState (init_params, if given, for every seed)."""
    chunk: Callable[[TrainState, Any], tuple[TrainState, dict]]
    """(state, reward_params) -> (state, metrics name -> [S]); donates `state`."""
    update: Callable[[TrainState, Any], tuple[TrainState, dict]]
    """(one seed's state, reward_params) -> (state, scalar metrics)."""
    rollout: Callable[[TrainState, jax.Array], tuple[TrainState, Transition, EpisodeEnds]]
    """(one seed's state, key) -> (state, transitions [T, B, ...], episode ends [T, B])."""
    evaluate_fn: Callable[[Any, Any, jax.Array], EvalResult]
    """(params [S], obs_stats [S], keys [S, 2]) -> EvalResult [S, N] of `eval_episodes` deterministic episodes."""

    @property
    def units_per_chunk(self) -> int:
        return self.cfg.units_per_chunk

    def policy_template(self) -> tuple[Any, a2c.RunningStats]:
        """Abstract (params, obs_stats) of one seed (shapes and dtypes), traced from the network and the normaliser
        alone: no env reset, so loading a policy costs no trace of the batched training state."""
        fresh = functools.partial(fresh_policy, init_params=None, static=self.static, obs=self.static.obs)
        return jax.eval_shape(fresh, jax.ShapeDtypeStruct((2,), jnp.uint32))

    def evaluate(self, state: TrainState) -> dict[str, float]:
        """Host-side: the deterministic policy of every seed, `eval_episodes` fresh episodes each, summarised."""
        keys = jax.random.split(jax.random.PRNGKey(self.cfg.seed + 7919), self.cfg.seeds)
        return summarise_eval(self.evaluate_fn(state.params, state.obs_stats, keys))

    def learner(self, reward_params: Any = None) -> loop.Learner:
        """The `sgd_jax.loop.Learner` of this setup with the method's `reward_params` (an argument of the jit)."""
        return loop.Learner(
            name=f"a2c:{self.cfg.task}:{self.cfg.method}",
            init=self.init,
            chunk=_BoundChunk(chunk=self.chunk, reward_params=reward_params, shardings=self.static.shardings),
            units_per_chunk=self.units_per_chunk,
            unit_name="env_steps",
            host_metrics=summarise_chunk,
        )


@dataclasses.dataclass(frozen=True)
class _Init:
    """`key -> TrainState`: the jitted init, or the pure one when traced (`jax.eval_shape` of a resume's template:
    a jit compiled with `compiler_options` cannot be nested in another trace)."""

    pure: Callable
    compiled: Callable
    init_params: Any

    def __call__(self, key: jax.Array) -> TrainState:
        if isinstance(key, jax.core.Tracer):
            return self.pure(key, self.init_params)
        return self.compiled(key, self.init_params)


@dataclasses.dataclass(frozen=True)
class _BoundChunk:
    """`state -> chunk(state, reward_params)`, positional (so every call hits the same compiled program)."""

    chunk: Callable
    reward_params: Any
    shardings: Any = None

    def __call__(self, state: TrainState) -> tuple[TrainState, dict]:
        if self.shardings is not None:  # e.g. a state restored from a checkpoint onto one device
            state = jax.device_put(state, self.shardings)
        return self.chunk(state, self.reward_params)


def _state_shardings(abstract: TrainState, num_envs: int, devices: list) -> Any:
    """Env-batched leaves `[S, B, ...]` sharded over `devices` along B; everything else replicated."""
    mesh = Mesh(np.array(devices), ("envs",))

    def one(leaf):
        if len(leaf.shape) >= 2 and leaf.shape[1] == num_envs:
            return NamedSharding(mesh, PartitionSpec(None, "envs"))
        return NamedSharding(mesh, PartitionSpec())

    return jax.tree.map(one, abstract)


def make_train(cfg: TrainConfig, env: Any, reward_fn: Callable, init_params: Any = None) -> TrainFns:
    """The jitted training functions for `env` (unbatched task) and `reward_fn(reward_params, transition)`.

    Validates everything before compiling (ValueError naming the field): config sizes, task/method names, the
    network against the observations (a pixel task needs the conv torso), num_envs against the device count.
    `init_params`, if given, replace the network's random initialisation (e.g. behaviour-cloned parameters).
    """
    cfg.validate()
    obs = obs_spec(env)
    num_actions = getattr(env, "num_actions", None)
    network = make_network(
        cfg.network, obs_shape=tuple(obs.shape), action_size=env.action_size, num_actions=num_actions
    )
    static = _Static(
        cfg=cfg,
        env=wrap_env(cfg, env),
        network=network,
        optimizer=a2c.make_optimizer(cfg.a2c),
        reward_fn=reward_fn,
        obs=obs,
    )
    if init_params is not None:
        expected = jax.eval_shape(network.init, jax.ShapeDtypeStruct((2,), jnp.uint32), jnp.zeros(obs.shape, obs.dtype))
        got = jax.tree.map(lambda x: jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x)), init_params)
        if jax.tree.structure(expected) != jax.tree.structure(got) or jax.tree.leaves(expected) != jax.tree.leaves(got):
            raise ValueError("init_params do not match the network's parameters (structure, shapes or dtypes)")
    init = functools.partial(_seeds_init, static=static, obs=obs)
    if cfg.num_devices > 1:
        abstract = jax.eval_shape(init, jax.ShapeDtypeStruct((2,), jnp.uint32), init_params)
        devices = jax.devices()[: cfg.num_devices]
        static = dataclasses.replace(static, shardings=_state_shardings(abstract, cfg.a2c.num_envs, devices))
        init = functools.partial(_seeds_init, static=static, obs=obs)
    jit_init = jax.jit(init, compiler_options=FAST_COMPILE)  # runs once
    eval_one = functools.partial(policy_rollout, static=static, num_episodes=cfg.eval_episodes)
    jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE if cfg.fast_compile else None)
    return TrainFns(
        cfg=cfg,
        static=static,
        init=_Init(pure=init, compiled=jit_init, init_params=init_params),
        chunk=jit(functools.partial(_seeds_chunk, static=static), donate_argnums=0),
        update=jit(functools.partial(update, static=static)),
        rollout=jit(functools.partial(rollout, static=static)),
        evaluate_fn=jit(jax.vmap(eval_one)),
    )


# --------------------------------------------------------------------------------------------------------------
# Library entry points


def build(cfg: TrainConfig, init_params: Any = None) -> tuple[TrainFns, Any]:
    """The env, reward and jitted functions of `cfg`: returns (TrainFns, reward_params)."""
    cfg.validate()
    env = make_env(cfg.task, cfg.env)
    reward_fn, reward_params = rewards.make_reward(cfg.method, cfg, env, **cfg.reward)
    return make_train(cfg, env, reward_fn, init_params), reward_params


RUN_LENGTH_FIELDS = ("total_steps", "devices", "time_limit")
"""TrainConfig fields that say how long and where a run trains, not what it trains: left out of a run's config.json
(a resumed run may train longer, on other devices) and of an exported policy's .json (its env steps are in `meta`)."""


def run_config(cfg: TrainConfig) -> dict:
    """What config.json holds: the TrainConfig without the `RUN_LENGTH_FIELDS` (a resumed run may train longer, on
    other devices), the task's full config, and under "runtime" (not compared at a resume) the batch layout."""
    d = cfg.to_dict()
    for name in RUN_LENGTH_FIELDS:
        d.pop(name)
    env = make_env(cfg.task, cfg.env)
    return {"train": d, "task_config": dataclasses.asdict(env.config), "runtime": cfg.layout()}


def train(
    cfg: TrainConfig, run_dir: str | Path, *, resume: bool = False, progress: bool = True, init_params: Any = None
) -> loop.RunResult:
    """Trains `cfg` through `sgd_jax.loop.run` into `run_dir` (config.json, metrics.jsonl, tb/, checkpoints/)."""
    fns, reward_params = build(cfg, init_params)
    return loop.run(
        fns.learner(reward_params),
        run_dir=run_dir,
        total_units=cfg.total_steps,
        config=run_config(cfg),
        resume=resume,
        seed=cfg.seed,
        checkpoint_every=cfg.checkpoint_every,
        keep_checkpoints=cfg.keep_checkpoints,
        best_metric=cfg.best_metric_key,
        progress=progress,
        eval_fn=fns.evaluate if cfg.eval_every else None,
        eval_every=cfg.eval_every,
        time_limit_s=cfg.time_limit,
    )


def load_run_config(run_dir: str | Path) -> TrainConfig:
    """The TrainConfig a run directory was trained with (from its config.json)."""
    data = json.loads((Path(run_dir) / "config.json").read_text(encoding="utf-8"))
    train_dict = dict(data["train"])
    train_dict.setdefault("total_steps", TrainConfig.total_steps)
    return TrainConfig.from_dict(train_dict)


# --------------------------------------------------------------------------------------------------------------
# CLI: argparse built from the config dataclasses' field docstrings


def field_docs(cls: type) -> dict[str, str]:
    """The attribute docstrings (the string literal under each field) of a dataclass and its bases."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, nxt in zip(body, body[1:], strict=False):
            is_doc = isinstance(nxt, ast.Expr) and isinstance(getattr(nxt.value, "value", None), str)
            if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and is_doc:
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected a boolean (true/false), got {text!r}")


def _scalar_parser(tp: Any) -> Callable[[str], Any]:
    if tp is bool:
        return _parse_bool
    if tp in (int, float, str):
        return tp
    raise TypeError(f"no parser for {tp}")


def _value_parser(tp: Any) -> Callable[[str], Any] | None:
    """A parser of one CLI value for annotation `tp` (None for fields the CLI does not expose)."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        args = typing.get_args(tp)
        item = _scalar_parser(args[0])
        return lambda text: tuple(item(p) for p in text.replace(" ", "").split(",") if p)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _value_parser(args[0]) if len(args) == 1 else None
    try:
        return _scalar_parser(tp)
    except TypeError:
        return None


def add_dataclass_args(
    parser: argparse.ArgumentParser, cls: type, prefix: str, *, skip: tuple[str, ...] = (), title: str | None = None
) -> None:
    """One `--{prefix}FIELD` flag per field of `cls` (underscores or dashes), help from its docstring."""
    group = parser.add_argument_group(title or cls.__name__)
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        parse = _value_parser(hints[f.name])
        if f.name in skip or parse is None:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        flags = dict.fromkeys([f"--{prefix}{f.name.replace('_', '-')}", f"--{prefix}{f.name}"])
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        group.add_argument(
            *flags,
            dest=f"{prefix}{f.name}",
            type=parse,
            default=argparse.SUPPRESS,
            metavar=type(default).__name__.upper() if default is not None else "VALUE",
            help=f"{docs.get(f.name, '')} (default {shown})".replace("%", "%%"),
        )


def _reward_kw(text: str) -> tuple[str, Any]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    key, value = text.split("=", 1)
    try:
        return key, json.loads(value)
    except json.JSONDecodeError:
        return key, value


def build_parser(task: str | None) -> argparse.ArgumentParser:
    """The train CLI's parser (the task's --env.FIELD flags when `task` is known)."""
    parser = argparse.ArgumentParser(
        prog="python -m sgd_jax.train",
        description="Train A2C on an sgd-jax task with a registered reward method. Presets set sizes; every field "
        "below overrides them.",
    )
    parser.add_argument("--run-dir", default=None, help="run directory (default runs/TASK-METHOD-PRESET)")
    parser.add_argument("--resume", action="store_true", help="continue the run in --run-dir from its last checkpoint")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument(
        "--reward-kw",
        type=_reward_kw,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option of the method's reward factory (JSON values), repeatable",
    )
    add_dataclass_args(parser, TrainConfig, "", title="run (TrainConfig)")
    add_dataclass_args(parser, A2CConfig, "a2c.", title="a2c (A2CConfig)")
    add_dataclass_args(parser, NetworkConfig, "network.", title="network (NetworkConfig)")
    if task is not None and task in all_tasks():
        add_dataclass_args(parser, task_config_class(task), "env.", title=f"env ({task} config)")
    return parser


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The TrainConfig of parsed CLI arguments: the preset, then every given flag."""
    values = vars(args)
    sections: dict[str, dict] = {"train": {}, "a2c": {}, "network": {}, "env": {}}
    for key, value in values.items():
        if key in ("run_dir", "resume", "quiet", "reward_kw", "task", "method", "preset"):
            continue
        section, _, name = key.rpartition(".")
        sections[section or "train"][name] = value
    sections["reward"] = dict(values.get("reward_kw", []))
    task = values.get("task", TrainConfig.task)
    method = values.get("method", TrainConfig.method)
    return make_config(task, method, values.get("preset", TrainConfig.preset), **sections)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2 for a bad config, before anything compiles)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--task", default=None)
    known, _ = pre.parse_known_args(argv)
    parser = build_parser(known.task)
    args = parser.parse_args(argv)
    try:
        cfg = config_from_args(args)
        run_dir = Path(args.run_dir or f"runs/{cfg.task}-{cfg.method}-{cfg.preset}")
        result = train(cfg, run_dir, resume=args.resume, progress=not args.quiet)
    except (ValueError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    keys = ("units", "episodes", "success_rate", "return", "dense_return", "episode_length")
    summary = {k: result.metrics.get(k) for k in keys}
    info = {"run_dir": str(result.run_dir), "chunks": result.chunks, "stopped_early": result.stopped_early, **summary}
    print(json.dumps(info), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
