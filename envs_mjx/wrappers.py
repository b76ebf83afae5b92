"""Training wrappers for sgd-jax tasks: vmap + episode limit (brax's) and *real* resets that keep the last observation.

brax's `AutoResetWrapper` sends a finished env back to the state cached at the first reset (so every episode of
that env starts at the same point) and overwrites `obs` with that state's (so the episode's real last observation
is lost). `RealResetWrapper` replaces it:

* each new episode starts from a freshly drawn start, in one of two modes:
  - `"fresh"`: a new `reset(key)` for every env at every step, selected where the episode ended (exact; costs
    about one extra reset per env-step, vmapped);
  - `"pool"`: a pool of `pool_size` pre-drawn starts; a finished env takes a random entry and `pool_refresh`
    entries are redrawn every step (cheap: `pool_refresh` resets per step instead of `num_envs`);
* on the step where an episode ends, `info["final_obs"]` holds its real last observation (elsewhere it equals
  `obs`), and `info["final_metrics"]` its last metrics, so rewards and statistics never see the next episode's
  first state;
* keys stay raw `jax.random.PRNGKey` arrays (brax's wrappers read `rng.shape[:-1]`).

`FrameStackWrapper` (on top, `frame_stack=k`) gives a policy the last k observations, newest last on the channel
axis, so a single frame's missing velocity can be seen; it restarts with the first frame at every reset.

`wrap_for_training(env, num_envs=...)` builds the whole stack: VmapWrapper -> EpisodeWrapper -> RealResetWrapper
[-> FrameStackWrapper].
"""

from __future__ import annotations

import jax
import jax.numpy as jp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

RESET_MODES = ("fresh", "pool")


def _where_done(done: jax.Array, new, old):
    """Per-env select over a batched pytree: `new` where `done` `[B]`, else `old` (leaves `[B, ...]`)."""

    def pick(x, y):
        if x.ndim == 0 or x.shape[0] != done.shape[0]:
            return y
        d = jp.reshape(done, (done.shape[0],) + (1,) * (x.ndim - 1))
        return jp.where(d, x, y)

    return jax.tree.map(pick, new, old)


class RealResetWrapper(Wrapper):
    """Resets each finished env to a freshly drawn start and keeps the episode's real last observation.

    Wraps a *batched* env (after `VmapWrapper` and `EpisodeWrapper`), like brax's `AutoResetWrapper` it replaces.
    State additions (all batched over envs `[B, ...]`):
      info["reset_key"]   `[B, 2]` uint32: per-env key for the next start (fresh mode);
      info["final_obs"]   like `obs`: the observation the step really reached (pre-reset) where `done`;
      info["final_metrics"] like `metrics`, likewise;
      info["final_info"]  the task's own info entries (e.g. ball_maze's "ring") as the step reached them; the
                          entries themselves restart with the new episode, like `obs`;
      info["pool"], info["pool_key"]: the start pool `[P, ...]` and its key `[2]` (pool mode; not batched).
    """

    def __init__(self, env: Env, mode: str = "fresh", pool_size: int = 256, pool_refresh: int = 4):
        super().__init__(env)
        if mode not in RESET_MODES:
            raise ValueError(f"reset mode must be one of {RESET_MODES}, got {mode!r}")
        if mode == "pool" and not (0 < pool_refresh <= pool_size):
            raise ValueError(f"pool mode needs 0 < pool_refresh <= pool_size, got {pool_refresh}, {pool_size}")
        self.mode = mode
        self.pool_size = pool_size
        self.pool_refresh = pool_refresh
        self._unbatched = env.unwrapped

    def _task_info_keys(self, rng: jax.Array) -> list[str]:
        """The keys of the unwrapped task's own `info` (what its reset returns), found without running it."""
        return list(jax.eval_shape(self._unbatched.reset, rng[0]).info)

    def _draw(self, keys: jax.Array) -> State:
        """Fresh starts of the unwrapped task for keys `[K, 2]` (leaves `[K, ...]`)."""
        return jax.vmap(self._unbatched.reset)(keys)

    def reset(self, rng: jax.Array) -> State:
        """`rng` `[B, 2]`: one raw key per env."""
        keys = jax.vmap(jax.random.split)(rng)  # [B, 2, 2]
        state = self.env.reset(keys[:, 0])
        info = dict(state.info)
        info["reset_key"] = keys[:, 1]
        info["final_obs"] = state.obs
        info["final_metrics"] = dict(state.metrics)
        info["final_info"] = {k: info[k] for k in self._task_info_keys(rng)}
        if self.mode == "pool":
            pool_key, draw_key = jax.random.split(keys[0, 1])
            pool = self._draw(jax.random.split(draw_key, self.pool_size))
            info["pool"] = {"pipeline_state": pool.pipeline_state, "obs": pool.obs, "info": pool.info}
            info["pool_key"] = pool_key
        return state.replace(info=info)

    def step(self, state: State, action: jax.Array) -> State:
        info = dict(state.info)  # never mutate the caller's dict
        pool_info = {k: info.pop(k) for k in ("pool", "pool_key") if k in info}  # unbatched: keep out of vmap
        if "steps" in info:  # restart the episode counter of envs that finished last step
            info["steps"] = jp.where(state.done, jp.zeros_like(info["steps"]), info["steps"])
        state = state.replace(done=jp.zeros_like(state.done), info=info)
        state = self.env.step(state, action)
        done = state.done.astype(bool)
        info = dict(state.info)
        info["final_obs"] = state.obs
        info["final_metrics"] = dict(state.metrics)
        if self.mode == "fresh":
            keys = jax.vmap(jax.random.split)(info["reset_key"])  # [B, 2, 2]
            fresh = self._draw(keys[:, 0])
            start_ps, start_obs, start_info = fresh.pipeline_state, fresh.obs, fresh.info
            info["reset_key"] = jp.where(done[:, None], keys[:, 1], info["reset_key"])
        else:
            pool_key = pool_info["pool_key"]
            pick_key, refresh_key, slot_key, next_key = jax.random.split(pool_key, 4)
            pool = pool_info["pool"]
            idx = jax.random.randint(pick_key, done.shape, 0, self.pool_size)
            start_ps = jax.tree.map(lambda p: p[idx], pool["pipeline_state"])
            start_obs = pool["obs"][idx]
            start_info = jax.tree.map(lambda p: p[idx], pool["info"])
            new = self._draw(jax.random.split(refresh_key, self.pool_refresh))
            slots = jax.random.choice(slot_key, self.pool_size, (self.pool_refresh,), replace=False)
            info["pool"] = jax.tree.map(
                lambda p, n: p.at[slots].set(n),
                pool,
                {"pipeline_state": new.pipeline_state, "obs": new.obs, "info": new.info},
            )
            info["pool_key"] = next_key
        pipeline_state = _where_done(done, start_ps, state.pipeline_state)
        obs = _where_done(done, start_obs, state.obs)
        info["final_info"] = {k: info[k] for k in start_info}
        for k, v in start_info.items():  # the task's own info (e.g. ball_maze's ring) restarts with the episode
            info[k] = _where_done(done, v, info[k])
        return state.replace(pipeline_state=pipeline_state, obs=obs, info=info)


def stack_frames(first: jax.Array, k: int) -> jax.Array:
    """`first` `[..., C]` repeated k times on the last axis: `[..., k C]` (the stack at a reset)."""
    return jp.concatenate([first] * k, axis=-1)


def push_frame(stack: jax.Array, frame: jax.Array) -> jax.Array:
    """`stack` `[..., k C]` with its oldest frame dropped and `frame` `[..., C]` appended (newest last)."""
    return jp.concatenate([stack[..., frame.shape[-1] :], frame], axis=-1)


class FrameStackWrapper(Wrapper):
    """The last `k` observations of each env, concatenated on the last (channel) axis, newest last.

    Wraps the batched training stack (after `RealResetWrapper`). At a reset, and on the step where an episode ends
    (the new episode's first observation), the stack is that first observation repeated k times: no frame of the
    old episode reaches the new one. `info["final_obs"]` is the stack the ending step really reached (the old
    episode's last k - 1 observations and its real last one). The env below sees its own newest observation.
    """

    def __init__(self, env: Env, k: int):
        super().__init__(env)
        if k < 1:
            raise ValueError(f"frame_stack must be >= 1, got {k}")
        self.k = k

    def reset(self, rng: jax.Array) -> State:
        state = self.env.reset(rng)
        stack = stack_frames(state.obs, self.k)
        return state.replace(obs=stack, info={**state.info, "final_obs": stack})

    def step(self, state: State, action: jax.Array) -> State:
        prev = state.obs
        frame_size = prev.shape[-1] // self.k
        state = self.env.step(state.replace(obs=prev[..., prev.shape[-1] - frame_size :]), action)
        done = state.done.astype(bool)
        final = push_frame(prev, state.info["final_obs"])
        stack = _where_done(done, stack_frames(state.obs, self.k), push_frame(prev, state.obs))
        return state.replace(obs=stack, info={**state.info, "final_obs": final})


def wrap_for_training(
    env: Env,
    *,
    episode_length: int | None = None,
    action_repeat: int = 1,
    reset_mode: str = "fresh",
    pool_size: int = 256,
    pool_refresh: int = 4,
    frame_stack: int = 1,
) -> Wrapper:
    """The training stack: `VmapWrapper` -> `EpisodeWrapper` (time limit, `info["truncation"]`) -> `RealResetWrapper`
    (-> `FrameStackWrapper` when `frame_stack` > 1).

    `reset(keys)` takes one raw key per env, `[num_envs, 2]` (e.g. `jax.random.split(key, num_envs)`).
    `episode_length` defaults to the task config's.
    """
    if episode_length is None:
        episode_length = env.unwrapped.config.episode_length
    if episode_length <= 0:
        raise ValueError(f"episode_length must be positive, got {episode_length}")
    wrapped = VmapWrapper(env)
    wrapped = EpisodeWrapper(wrapped, episode_length, action_repeat)
    wrapped = RealResetWrapper(wrapped, mode=reset_mode, pool_size=pool_size, pool_refresh=pool_refresh)
    return FrameStackWrapper(wrapped, frame_stack) if frame_stack > 1 else wrapped
