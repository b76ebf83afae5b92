"""The learners' observations made from a set's stored ones on the device, batch by batch (:class:`ObsTransform`).

A trajectory set stores states (its ``obs`` field, float32 by the format's rule); a learner that must see what a
pixel policy sees (ball_maze's ``[84, 84, 3]`` uint8 frames, ``obs_type="pixels"``) gets them through an
:class:`ObsTransform`: a pure, jittable map ``[..., *stored_shape] -> [..., *shape]`` applied to each minibatch and,
``frames_per_pass`` frames at a time, to the whole-set forward passes (sub-goal relabelling, Deep SVDD's threshold,
the held-out evaluations). The set itself stays state-only; nothing is rendered to the host or to disk.

Why render and not store frames (measured on the 2-core CPU this was written on, jax 0.10, ball_maze defaults,
``benchmarks``-style median of 5 jitted calls, 10 trajectories x 50 steps = 500 frames): rendering the 500 frames
from their states takes 4.5 ms; the conv classifier's forward pass on them 117 ms and its training step (CE + CASL,
forward and backward) 367 ms, so rendering is ~1% of a sub-goal iteration; copying the same 500 frames as uint8
from host memory to the device takes 4.7 ms, as long as rendering them. Storing them instead, as uint8, would take
21,168 bytes a frame: 3.4 GB for the 400-trajectory RL set (159,867 states), ~0.7 GB for the 400-trajectory MPC set
(~33k states at its 82 steps a trajectory), and the padded ``[N, T_max]`` copy a sub-goal run holds on the device
8.3 GB for the RL set (400 x 976); as float32 (the format's rule today) four times that. Rendering costs no memory
and no format version, and is as fast as reading stored frames would be.

Which tasks can render is :data:`RENDERERS` (a plain dict: ``task -> renderer(env) -> (state_shape, frame_fn)``,
``frame_fn`` mapping one stored state to one frame, pure and vmappable); ball_maze renders
``BallMaze.render_state_obs(obs)`` (its states are x, y, vx, vy, tilt_x, tilt_y, board frame: the frame is a
function of the ball's x, y alone), exactly the frame its ``obs_type="pixels"`` env gives at that state.
:func:`for_env` is what every learner asks: given the set's stored per-step shape and the env whose observations
the learner must take, no transform (they agree), the renderer (the env gives frames, the set holds the task's
states), or a ValueError naming both sides; :func:`for_set` is the same for a learner without an env of its own
(sub-goal discovery, Deep SVDD: ``--obs pixels`` makes the set's task with ``obs_type="pixels"``).
:meth:`ObsTransform.stacked` renders a frame stack (stored states concatenated on their last axis, newest last) into
the stack of frames, as ``envs_mjx.wrappers.FrameStackWrapper`` stacks them. :meth:`ObsTransform.describe` is what a
model saves so that its reward renders or reads the same.

Importing this module does nothing (the tasks are imported when a renderer is built); it needs JAX, unlike the rest
of :mod:`sgd_jax.data`, and is imported on its own (``from sgd_jax.data import observations``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "FRAMES_PER_PASS",
    "OBS_TYPES",
    "RENDERERS",
    "ObsTransform",
    "check_obs_type",
    "for_env",
    "for_set",
    "pixel_transform",
    "require_renderer",
]

#: What ``--obs`` takes: the set's states as stored, or frames rendered from them.
OBS_TYPES: tuple[str, ...] = ("state", "pixels")
#: Frames rendered per forward pass over a whole set (the relabelling, Deep SVDD's scores): ~0.2 GB of float32
#: input to the conv torso per pass at 84 x 84 x 3, whatever the set's lengths.
FRAMES_PER_PASS = 2048


def _ball_maze(env: Any) -> tuple[tuple[int, ...], Callable[[jax.Array], jax.Array]]:
    from envs_mjx.board import OBS_NAMES  # ("x", "y", "vx", "vy", "tilt_x", "tilt_y")

    return (len(OBS_NAMES),), env.render_state_obs


#: task -> ``renderer(env) -> (state_shape, frame_fn)``: ``frame_fn`` maps one stored state ``[*state_shape]`` to the
#: frame ``env`` (the task made with its render options) shows there. A plain dict: register a task's by assignment.
RENDERERS: dict[str, Callable[[Any], tuple[tuple[int, ...], Callable[[jax.Array], jax.Array]]]] = {
    "ball_maze": _ball_maze,
}


def check_obs_type(obs: str) -> str:
    """``obs`` if it is one of :data:`OBS_TYPES`, else a ValueError naming them."""
    if obs not in OBS_TYPES:
        raise ValueError(f"--obs must be one of {OBS_TYPES}, got {obs!r}")
    return obs


def require_renderer(task: str) -> None:
    """A ValueError naming the problem unless ``task``'s pixel frames can be rendered from its stored states."""
    if task not in RENDERERS:
        raise ValueError(
            f"--obs pixels: task {task!r} cannot render pixel observations from its stored states (no renderer in "
            f"sgd_jax.data.observations.RENDERERS; tasks that can: {', '.join(sorted(RENDERERS))})"
        )


@dataclasses.dataclass(frozen=True, eq=False)
class ObsTransform:
    """A pure map from stored observations to the learner's: ``[..., *stored_shape] -> [..., *shape]`` (``dtype``).

    Attributes:
      kind: what it makes (``"pixels"``).
      task: the task whose renderer it is. env: the task's config overrides it renders with (JSON values).
      stored_shape: one stored observation's shape (``(6,)``, ``(6 k,)`` for a stack of k).
      shape: one output observation's shape (``(84, 84, 3)``, ``(84, 84, 3 k)``). dtype: its dtype (uint8).
      frame_fn: one stored observation ``[*stored_shape]`` -> one output ``[*shape]`` (pure, vmappable).
      frame_stack: the number of frames one observation stacks (1: a single frame).
      frames_per_pass: frames rendered per forward pass over a whole set (:data:`FRAMES_PER_PASS`).
    """

    kind: str
    task: str
    env: Mapping[str, Any]
    stored_shape: tuple[int, ...]
    shape: tuple[int, ...]
    dtype: Any
    frame_fn: Callable[[jax.Array], jax.Array]
    frame_stack: int = 1
    frames_per_pass: int = FRAMES_PER_PASS

    def __call__(self, obs: jax.Array) -> jax.Array:
        """``obs`` ``[..., *stored_shape]`` -> ``[..., *shape]``; ValueError if ``obs`` does not end in
        ``stored_shape``."""
        k = len(self.stored_shape)
        if tuple(obs.shape[obs.ndim - k :]) != self.stored_shape or obs.ndim < k:
            raise ValueError(
                f"{self.kind} of {self.task}: observations of shape {tuple(obs.shape)} do not end in the stored "
                f"{self.stored_shape}"
            )
        lead = tuple(obs.shape[: obs.ndim - k])
        flat = jnp.asarray(obs).reshape((-1, *self.stored_shape))
        return jax.vmap(self.frame_fn)(flat).reshape((*lead, *self.shape))

    @property
    def rows_per_pass(self) -> int:
        """Observations per forward pass over a whole set: ``frames_per_pass`` frames (at least one observation)."""
        return max(1, self.frames_per_pass // self.frame_stack)

    def stacked(self, k: int) -> ObsTransform:
        """The transform of stacks of ``k`` stored observations (``[k d]``, concatenated on the last axis, newest
        last) into stacks of ``k`` frames (``[H, W, k C]``, newest last on the channel axis), as
        ``envs_mjx.wrappers.FrameStackWrapper`` stacks the env's frames. ``self`` for k = 1."""
        if k < 1:
            raise ValueError(f"frame_stack must be >= 1, got {k}")
        if k == 1:
            return self
        if self.frame_stack != 1 or len(self.stored_shape) != 1:
            raise ValueError("stacked() takes a single-frame transform of vector states")
        (d,), one = self.stored_shape, self.frame_fn
        height, width, channels = self.shape

        def frame_fn(stack: jax.Array) -> jax.Array:
            frames = jax.vmap(one)(stack.reshape(k, d))  # [k, H, W, C], oldest first
            return jnp.moveaxis(frames, 0, 2).reshape(height, width, k * channels)

        return dataclasses.replace(
            self, stored_shape=(k * d,), shape=(height, width, k * channels), frame_fn=frame_fn, frame_stack=k
        )

    def describe(self) -> dict[str, Any]:
        """What a model trained through this transform saves (JSON values)."""
        return {
            "type": self.kind,
            "rendered_from": "state",
            "task": self.task,
            "env": dict(self.env),
            "stored_shape": list(self.stored_shape),
            "shape": list(self.shape),
            "frame_stack": self.frame_stack,
        }


def pixel_transform(task: str, env: Any, env_options: Mapping[str, Any] | None = None) -> ObsTransform:
    """The single-frame renderer of ``task`` made from ``env`` (the task, made with the render options
    ``env_options``, which the transform records); ValueError naming the task if it cannot render."""
    require_renderer(task)
    state_shape, frame_fn = RENDERERS[task](env)
    out = jax.eval_shape(frame_fn, jax.ShapeDtypeStruct(state_shape, jnp.float32))
    return ObsTransform(
        kind="pixels",
        task=task,
        env=dict(env_options or {}),
        stored_shape=tuple(state_shape),
        shape=tuple(out.shape),
        dtype=np.dtype(out.dtype),
        frame_fn=frame_fn,
    )


def for_env(
    stored_shape: Sequence[int], task: str, env: Any, env_options: Mapping[str, Any] | None = None
) -> ObsTransform | None:
    """How a learner that must take ``env``'s observations reads a set of ``task`` storing ``stored_shape``.

    None: the set holds them already (the shapes agree). The renderer (:func:`pixel_transform`): ``env`` gives
    image frames ``[H, W, C]`` and the set holds the task's states. Otherwise a ValueError naming both sides.
    """
    from envs_mjx.spec import obs_spec

    stored, want = tuple(int(d) for d in stored_shape), tuple(obs_spec(env).shape)
    if stored == want:
        return None
    hint = "(set the env's options with --env.FIELD, e.g. --env.obs_type state)"
    sides = f"the set's observations are {stored}, the task's env gives {want}"
    if len(want) != 3 or len(stored) != 1:
        raise ValueError(f"{sides} {hint}")
    if task not in RENDERERS:
        raise ValueError(
            f"{sides}, and {task!r} cannot render its frames from the stored states (no renderer in "
            f"sgd_jax.data.observations.RENDERERS; tasks that can: {', '.join(sorted(RENDERERS))}) {hint}"
        )
    transform = pixel_transform(task, env, env_options)
    if transform.stored_shape != stored:
        raise ValueError(
            f"the set's observations are {stored}, not {task}'s states {transform.stored_shape}: the env's "
            f"{want} frames cannot be rendered from them {hint}"
        )
    if transform.shape != want:
        raise ValueError(f"{task}'s renderer gives frames {transform.shape}, its env {want}")
    return transform


def for_set(tset: Any, obs: str, env_options: Mapping[str, Any] | None = None) -> ObsTransform | None:
    """What a learner without an env of its own (sub-goal discovery, Deep SVDD) reads ``tset`` (a
    :class:`sgd_jax.data.TrajectorySet`) through under ``--obs obs``: None for ``"state"`` (the set's observations as
    stored); for ``"pixels"``, :func:`for_env` of the set's task made with ``env_options`` and ``obs_type="pixels"``
    (None again when the set holds those frames already). A ValueError naming the problem otherwise (a task that
    cannot render, stored observations that are not its states)."""
    if check_obs_type(obs) == "state":
        return None
    require_renderer(tset.task)
    import envs_mjx

    options = {**dict(env_options or {}), "obs_type": "pixels"}
    env = envs_mjx.make(tset.task, **options)
    return for_env(tset.fields["obs"].shape[1:], tset.task, env, options)
