"""Evaluation rollouts (no auto-reset: one episode per env) of one seed's policy, and their summary."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from brax.envs.base import State
from brax.envs.wrappers.training import VmapWrapper
from flax import struct

from envs_mjx.wrappers import push_frame, stack_frames
from sgd_jax.agents import a2c
from sgd_jax.train.state import EvalResult
from sgd_jax.train.steps import Static


@struct.dataclass
class _EvalCarry:
    state: State
    alive: jax.Array
    success: jax.Array
    sparse_return: jax.Array
    dense_return: jax.Array
    length: jax.Array
    final: dict
    discounted_return: jax.Array
    discount: jax.Array
    frames: jax.Array
    """What the policy sees: the last `frame_stack` observations (`state.obs` itself without a stack)."""


def _eval_step(
    carry: _EvalCarry, key: jax.Array, *, params, obs_stats, static: Static, task, deterministic: bool, record: bool
):
    """One step of every evaluation env; finished envs keep stepping but count no more."""
    state = carry.state
    output = a2c.forward(static.network, params, obs_stats, carry.frames, static.cfg.a2c)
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
        discounted_return=carry.discounted_return + live * carry.discount * nxt.reward,
        discount=carry.discount * static.cfg.a2c.discount,
        frames=push_frame(carry.frames, nxt.obs) if static.cfg.frame_stack > 1 else nxt.obs,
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
    params, obs_stats, key, *, static: Static, num_episodes: int, deterministic: bool = True, record: bool = False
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
        discounted_return=zeros,
        discount=jnp.ones((num_episodes,), jnp.float32),
        frames=stack_frames(state.obs, static.cfg.frame_stack),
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
        discounted_return=carry.discounted_return,
    )


def summarise_eval(result: EvalResult) -> dict[str, float]:
    """Success rate, mean returns and length over all evaluated episodes (seeds pooled)."""
    r = jax.device_get(result)
    out = {
        "success_rate": float(np.mean(r.success)),
        "return": float(np.mean(r.sparse_return)),
        "dense_return": float(np.mean(r.dense_return)),
        "discounted_return": float(np.mean(r.discounted_return)),
        "episode_length": float(np.mean(r.length)),
        "episodes": int(np.size(r.success)),
    }
    out.update({f"final/{k}": float(np.mean(v)) for k, v in r.final.items() if np.ndim(v) == np.ndim(r.success)})
    return out
