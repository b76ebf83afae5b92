"""The jitted functions' bodies: one seed's rollout, its A2C update, a chunk of updates, the fresh state; seeds
as a vmapped axis; and the host-side summary of a chunk's metrics.

Everything traced here takes the run's `Static` (config, wrapped env, network, optimiser, reward function) through
`functools.partial`; `sgd_jax.train.program.make_train` jits them.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State
from flax import struct

from sgd_jax.agents import a2c
from sgd_jax.agents.a2c.networks import ActorCritic
from sgd_jax.core.types import Transition
from sgd_jax.train.config import TrainConfig
from sgd_jax.train.network import empty_stats
from sgd_jax.train.state import RECENT_EPISODES, EpisodeEnds, EpisodeTotals, RecentEpisodes, TrainState


@dataclasses.dataclass(frozen=True)
class Static:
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


@struct.dataclass
class _RolloutCarry:
    env_state: State
    episode: EpisodeTotals


def _env_step(
    carry: _RolloutCarry, key: jax.Array, *, params: Any, obs_stats: a2c.RunningStats, static: Static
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
        sparse_return=ep.sparse_return + nxt.reward,
        dense_return=ep.dense_return + dense,
        length=ep.length + 1,
        discounted_return=ep.discounted_return + ep.discount * nxt.reward,
        discount=ep.discount * static.cfg.a2c.discount,
    )
    ended = nxt.done > 0
    success = info.get("success", nxt.reward)
    ends = EpisodeEnds(
        sparse_return=jnp.where(ended, totals.sparse_return, 0.0),
        dense_return=jnp.where(ended, totals.dense_return, 0.0),
        length=jnp.where(ended, totals.length, 0),
        discounted_return=jnp.where(ended, totals.discounted_return, 0.0),
        success=jnp.where(ended, (success > 0).astype(jnp.float32), 0.0),
    )
    return _RolloutCarry(env_state=nxt, episode=_restart_ended(totals, ended)), (transition, ends)


def fresh_totals(num_envs: int) -> EpisodeTotals:
    """The totals of `num_envs` episodes that have not started (gamma^0 = 1 at their first step)."""
    zeros = jnp.zeros((num_envs,), jnp.float32)
    return EpisodeTotals(
        sparse_return=zeros,
        dense_return=zeros,
        length=jnp.zeros((num_envs,), jnp.int32),
        discounted_return=zeros,
        discount=jnp.ones((num_envs,), jnp.float32),
    )


def _restart_ended(totals: EpisodeTotals, ended: jax.Array) -> EpisodeTotals:
    fresh = fresh_totals(ended.shape[0])
    return jax.tree.map(lambda new, x: jnp.where(ended, new.astype(x.dtype), x), fresh, totals)


def fresh_recent() -> RecentEpisodes:
    zeros = jnp.zeros((RECENT_EPISODES,), jnp.float32)
    return RecentEpisodes(
        success=zeros,
        sparse_return=zeros,
        discounted_return=zeros,
        dense_return=zeros,
        length=zeros,
        count=jnp.zeros((), jnp.int32),
    )


def push_recent(recent: RecentEpisodes, ends: EpisodeEnds, done: jax.Array) -> RecentEpisodes:
    """Appends the episodes that finished in an unroll (`done` `[T, B]`, in time-major order) to the ring buffer.

    Only the last K of them are written, so no slot is written twice (a scatter with repeated indices has no
    defined order)."""
    size = recent.success.shape[0]
    flat = done.reshape(-1) > 0
    position = recent.count + jnp.cumsum(flat.astype(jnp.int32)) - 1
    count = recent.count + jnp.sum(flat.astype(jnp.int32))
    keep = flat & (position >= count - size)
    index = jnp.where(keep, position % size, size)  # size: out of range, dropped

    def put(buf: jax.Array, values: jax.Array) -> jax.Array:
        return buf.at[index].set(values.reshape(-1).astype(buf.dtype), mode="drop")

    return RecentEpisodes(
        success=put(recent.success, ends.success),
        sparse_return=put(recent.sparse_return, ends.sparse_return),
        discounted_return=put(recent.discounted_return, ends.discounted_return),
        dense_return=put(recent.dense_return, ends.dense_return),
        length=put(recent.length, ends.length),
        count=count,
    )


def rollout(state: TrainState, key: jax.Array, *, static: Static) -> tuple[TrainState, Transition, EpisodeEnds]:
    """`a2c.unroll_length` steps of the policy in every env (one seed). Returns leaves `[T, B, ...]`."""
    step = functools.partial(_env_step, params=state.params, obs_stats=state.obs_stats, static=static)
    carry = _RolloutCarry(env_state=state.env_state, episode=state.episode)
    keys = jax.random.split(key, static.cfg.a2c.unroll_length)
    carry, (transitions, ends) = jax.lax.scan(step, carry, keys)
    return state.replace(env_state=carry.env_state, episode=carry.episode), transitions, ends


def newest_frames(tr: Transition, k: int) -> Transition:
    """`tr` with `obs` and `next_obs` cut to their newest frame (the last 1/k of the last axis) when frames are
    stacked (`TrainConfig.frame_stack` = k > 1): what the methods' rewards read; `tr` itself for k = 1."""
    if k == 1:
        return tr
    frame = tr.obs.shape[-1] // k
    return dataclasses.replace(tr, obs=tr.obs[..., -frame:], next_obs=tr.next_obs[..., -frame:])


def _episode_metrics(tr: Transition, ends: EpisodeEnds) -> dict[str, jax.Array]:
    """Sums over the finished episodes of an unroll `[T, B]` ("episodes", "sum/...") and per-step means ("step/...")."""
    done = tr.done.astype(jnp.float32)
    out = {
        "episodes": jnp.sum(done),
        "sum/return": jnp.sum(ends.sparse_return),
        "sum/dense_return": jnp.sum(ends.dense_return),
        "sum/length": jnp.sum(ends.length.astype(jnp.float32)),
        "sum/discounted_return": jnp.sum(ends.discounted_return),
    }
    for name, value in tr.info.items():
        if value.shape == done.shape:
            out[f"sum/final/{name}"] = jnp.sum(done * value)
            out[f"step/{name}"] = jnp.mean(value)
    return out


def update(state: TrainState, reward_params: Any, *, static: Static) -> tuple[TrainState, dict[str, jax.Array]]:
    """One A2C update of one seed: rollout, the method's reward (and its policy advantages, if it has them) on the
    whole unroll, the gradient step."""
    key, rollout_key, loss_key = jax.random.split(state.key, 3)
    state, tr, ends = rollout(state, rollout_key, static=static)
    policy_tr, tr = tr, newest_frames(tr, static.cfg.frame_stack)  # the methods' rewards see the newest frame
    reward = static.reward_fn(reward_params, tr).astype(jnp.float32)
    if reward.shape != tr.reward.shape:
        raise ValueError(f"reward_fn must return one reward per step {tr.reward.shape}, got {reward.shape}")
    done = tr.done.astype(jnp.float32)
    progress, shaping = _reward_diagnostics(static.reward_fn, reward_params, tr, state.progress)
    batch = unroll_batch(policy_tr, tr, reward, _policy_advantage(static.reward_fn, reward_params, tr))
    learned = a2c.Learned(params=state.params, opt_state=state.opt_state, obs_stats=state.obs_stats)
    learned, metrics = a2c.update(
        learned, batch, loss_key, network=static.network, optimizer=static.optimizer, cfg=static.cfg.a2c
    )
    metrics = {**metrics, **_episode_metrics(tr, ends), **shaping, "reward_mean": jnp.mean(reward)}
    state = state.replace(
        params=learned.params,
        opt_state=learned.opt_state,
        obs_stats=learned.obs_stats,
        progress=progress,
        recent=push_recent(state.recent, ends, done),
        key=key,
        update_step=state.update_step + 1,
    )
    return state, metrics


def unroll_batch(
    policy_tr: Transition, tr: Transition, reward: jax.Array, policy_advantage: jax.Array | None = None
) -> a2c.Batch:
    """The `a2c.Batch` of one unroll: observations from `policy_tr` (what the policy saw, frames stacked), actions
    and episode ends from `tr`, the method's `reward` `[T, B]`; a termination is an end that is not a truncation."""
    done = tr.done.astype(jnp.float32)
    return a2c.Batch(
        obs=policy_tr.obs,
        next_obs=policy_tr.next_obs,
        raw_action=tr.raw_action,
        reward=reward,
        termination=done * (1.0 - tr.truncation.astype(jnp.float32)),
        done=done,
        policy_advantage=policy_advantage,
    )


def _policy_advantage(reward_fn: Callable, reward_params: Any, tr: Transition) -> jax.Array | None:
    """The method's advantages for the policy term (`reward_fn.advantage`, see `sgd_jax.core.types`) `[T, B]`, or
    None where the reward_fn has none (A2C's own GAE advantages)."""
    advantage = getattr(reward_fn, "advantage", None)
    if advantage is None:
        return None
    value = advantage(reward_params, tr).astype(jnp.float32)
    if value.shape != tr.reward.shape:
        raise ValueError(f"reward_fn.advantage must return one advantage per step {tr.reward.shape}, got {value.shape}")
    return value


def _episode_max(start: jax.Array, values: jax.Array, done: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Running max of `values` `[T, B]` within each episode from `start` `[B]`: (carry after the unroll, each step's
    running max `[T, B]`); the carry restarts at 0 after a step with `done`."""

    def step(carry: jax.Array, x: tuple[jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
        value, ended = x
        best = jnp.maximum(carry, value)
        return jnp.where(ended > 0, 0.0, best), best

    return jax.lax.scan(step, start, (values.astype(jnp.float32), done))


def _reward_diagnostics(
    reward_fn: Callable, reward_params: Any, tr: Transition, progress: jax.Array
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The method's `reward_fn.diagnostics` (if it has them) as `shaping/NAME` per-step means, and the episodes'
    highest `progress` ("sum/highest_progress" over the finished episodes); returns the new running maximum."""
    diagnostics = getattr(reward_fn, "diagnostics", None)
    if diagnostics is None:
        return progress, {}
    values = diagnostics(reward_params, tr)
    out = {f"shaping/{name}": jnp.mean(v.astype(jnp.float32)) for name, v in values.items()}
    if "progress" in values:
        progress, best = _episode_max(progress, values["progress"], tr.done)
        out["sum/highest_progress"] = jnp.sum(best * tr.done.astype(jnp.float32))
    return progress, out


def _chunk_body(state: TrainState, _: None, *, reward_params: Any, static: Static):
    return update(state, reward_params, static=static)


def _is_summed(name: str) -> bool:
    return name == "episodes" or name.startswith("sum/")


def chunk(state: TrainState, reward_params: Any, *, static: Static) -> tuple[TrainState, dict[str, jax.Array]]:
    """`updates_per_chunk` updates of one seed in one `lax.scan`; episode sums are summed, the rest averaged."""
    body = functools.partial(_chunk_body, reward_params=reward_params, static=static)
    state, metrics = jax.lax.scan(body, state, None, length=static.cfg.updates_per_chunk)
    return state, {k: jnp.sum(v, 0) if _is_summed(k) else jnp.mean(v, 0) for k, v in metrics.items()}


def seeds_chunk(state: TrainState, reward_params: Any, *, static: Static):
    state, metrics = jax.vmap(functools.partial(chunk, static=static), in_axes=(0, None))(state, reward_params)
    if static.shardings is not None:
        state = jax.lax.with_sharding_constraint(state, static.shardings)
    return state, metrics


def fresh_policy(
    params_key: jax.Array, init: tuple[Any, Any], *, static: Static, obs: jax.ShapeDtypeStruct
) -> tuple[Any, a2c.RunningStats]:
    """(params, obs_stats) of a fresh seed from `init = (params or None, obs_stats or None)`: the given ones (a
    saved policy's), else the network's initialisation and an empty normaliser (per-feature for vector
    observations, one scalar for images)."""
    init_params, init_stats = init
    if init_params is None:
        init_params = static.network.init(params_key, jnp.zeros(obs.shape, obs.dtype))
    if init_stats is None:
        init_stats = empty_stats(obs)
    return init_params, init_stats


def init_state(key: jax.Array, init: tuple[Any, Any], *, static: Static, obs: jax.ShapeDtypeStruct) -> TrainState:
    """A fresh state of one seed; `init = (params, obs_stats)`, each None or a saved policy's (see `fresh_policy`)."""
    params_key, env_key, run_key = jax.random.split(key, 3)
    init_params, obs_stats = fresh_policy(params_key, init, static=static, obs=obs)
    env_state = static.env.reset(jax.random.split(env_key, static.cfg.a2c.num_envs))
    return TrainState(
        params=init_params,
        opt_state=static.optimizer.init(init_params),
        obs_stats=obs_stats,
        env_state=env_state,
        episode=fresh_totals(static.cfg.a2c.num_envs),
        progress=jnp.zeros((static.cfg.a2c.num_envs,), jnp.float32),
        recent=fresh_recent(),
        key=run_key,
        update_step=jnp.zeros((), jnp.int32),
    )


def seeds_init(key: jax.Array, init: tuple[Any, Any], *, static: Static, obs: jax.ShapeDtypeStruct) -> TrainState:
    keys = jax.random.split(key, static.cfg.seeds)
    state = jax.vmap(functools.partial(init_state, static=static, obs=obs), in_axes=(0, None))(keys, init)
    if static.shardings is not None:
        state = jax.lax.with_sharding_constraint(state, static.shardings)
    return state


# -- host-side summary of chunk metrics -------------------------------------------------------------------------

_RENAMED = {
    "sum/return": "return",
    "sum/dense_return": "dense_return",
    "sum/length": "episode_length",
    "sum/discounted_return": "discounted_return",
    "sum/final/success": "success_rate",
    "sum/highest_progress": "highest_subgoal",
}
_PER_SEED = ("success_rate", "return", "discounted_return", "dense_return")
_RECENT = {
    "success_rate": "success",
    "return": "sparse_return",
    "discounted_return": "discounted_return",
    "dense_return": "dense_return",
    "episode_length": "length",
}


def summarise_recent(recent: Any) -> dict:
    """The recent-episodes window of every seed (`RecentEpisodes` with a leading seeds axis), pooled:
    "recent/episodes" (how many, at most `RECENT_EPISODES` a seed) and the mean of each statistic over them."""
    recent = jax.device_get(recent)
    count = np.asarray(recent.count).reshape(-1)
    size = np.asarray(recent.success).shape[-1]
    valid = np.arange(size)[None, :] < np.minimum(count, size)[:, None]  # [S, K]
    n = int(valid.sum())
    line: dict[str, Any] = {"recent/episodes": n}
    for key, field in _RECENT.items():
        values = np.asarray(getattr(recent, field), np.float64).reshape(valid.shape)
        line[f"recent/{key}"] = float(values[valid].mean()) if n else None
    return line


def summarise_chunk(state: Any, metrics: dict) -> dict:
    """Host metrics of one chunk (`metrics`: name -> numpy `[S]`): episode ratios pooled over seeds, the rest
    averaged over seeds; with several seeds `per_seed` holds each seed's success rate and returns. With `state`, the
    window of the most recent finished episodes (`recent/...`, `summarise_recent`) besides the chunk's own."""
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
    if state is not None:
        line.update(summarise_recent(state.recent))
    return line
