"""The pytrees of a sub-goal run: the padded set on device (:class:`SubgoalData`, built by :func:`prepare_data`),
the run's state (:class:`SubgoalState`) and its relabelling history (:class:`RelabelHistory`)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from sgd_jax import data as tj
from sgd_jax.data.observations import ObsTransform
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.networks import is_image, standardize

__all__ = ["RelabelHistory", "SubgoalData", "SubgoalState", "obs_statistics", "prepare_data"]


@struct.dataclass
class SubgoalData:
    """The padded trajectory set, held on device.

    Attributes:
      obs: ``[N, T_max, *stored_shape]``: the set's states, standardised by ``obs_mean`` and ``obs_std`` when they
        are set (zeros on padding); the classifier's inputs are ``inputs(obs)``. mask: bool ``[N, T_max]``.
        lengths: int32 ``[N]``.
      obs_mean, obs_std: float32 ``[*obs_shape]``, the standardisation (``SubgoalConfig.standardize``), or None.
      obs_fn: the :class:`sgd_jax.data.observations.ObsTransform` that renders the classifier's inputs from ``obs``
        on the device, batch by batch (``--obs pixels``), or None (the stored observations are the inputs). Static.
    """

    obs: jax.Array
    mask: jax.Array
    lengths: jax.Array
    obs_mean: jax.Array | None = None
    obs_std: jax.Array | None = None
    obs_fn: ObsTransform | None = struct.field(pytree_node=False, default=None)

    @property
    def input_shape(self) -> tuple[int, ...]:
        """One classifier input's shape: ``obs_fn.shape``, or the stored one."""
        return tuple(self.obs.shape[2:]) if self.obs_fn is None else self.obs_fn.shape

    def inputs(self, obs: jax.Array) -> jax.Array:
        """The classifier's inputs ``[..., *input_shape]`` of stored ``obs`` ``[..., *stored_shape]``."""
        return obs if self.obs_fn is None else self.obs_fn(obs)


@struct.dataclass
class RelabelHistory:
    """One entry per relabelling round r (``-1`` / NaN where it has not run).

    Attributes:
      iteration: int32 ``[R]``: the SGD iteration after which round r ran.
      changed: float32 ``[R]``: fraction of the set's states whose label changed.
      loss: float32 ``[R]``: mean training loss over the chunk before round r.
      accuracy: float32 ``[R]``: argmax pi_phi vs the labels it was trained on (the previous ones), over the set.
      accuracy_new: float32 ``[R]``: argmax pi_phi vs the new (DTW) labels.
      cost: float32 ``[R]``: the DTW path cost per state, averaged over the set.
    """

    iteration: jax.Array
    changed: jax.Array
    loss: jax.Array
    accuracy: jax.Array
    accuracy_new: jax.Array
    cost: jax.Array

    @classmethod
    def empty(cls, rounds: int) -> RelabelHistory:
        nan = jnp.full((rounds,), jnp.nan, jnp.float32)
        return cls(jnp.full((rounds,), -1, jnp.int32), nan, nan, nan, nan, nan)


@struct.dataclass
class SubgoalState:
    """Everything a sub-goal run carries (a pytree; checkpointed whole by the loop).

    Attributes:
      step: int32 ``[]``: SGD iterations done.
      params: the classifier's flax variables.
      opt_state: the optimiser's state.
      labels: int32 ``[N, T_max]``: the current sub-goal labels, ``-1`` on padding.
      key: uint32 ``[2]``: the PRNG key for minibatches.
      rounds: int32 ``[]``: relabellings done.
      done: bool ``[]``: converged (or ``max_rounds`` reached): no more relabelling.
      stop_at: int32 ``[]``: the iteration to stop at (``max_iterations``, then last relabel + ``final_iterations``).
      history: :class:`RelabelHistory`.
    """

    step: jax.Array
    params: Any
    opt_state: Any
    labels: jax.Array
    key: jax.Array
    rounds: jax.Array
    done: jax.Array
    stop_at: jax.Array
    history: RelabelHistory


def check_batch(num_trajectories: int, cfg: SubgoalConfig) -> None:
    """The learner draws ``batch_size`` distinct trajectories a step: a ValueError for a set with fewer (cheap, so a
    caller can check before it writes anything)."""
    if num_trajectories < cfg.batch_size:
        raise ValueError(
            f"the set has {num_trajectories} trajectories, fewer than batch_size = {cfg.batch_size} (the sub-goal "
            "learner draws that many distinct trajectories a step): use more trajectories or a smaller batch_size "
            "(`python -m sgd_jax.subgoals --batch-size N`)"
        )


def prepare_data(tset: tj.TrajectorySet, cfg: SubgoalConfig, obs_fn: ObsTransform | None = None) -> SubgoalData:
    """Validates ``tset`` for sub-goal learning and pads its ``obs`` onto the device (``obs_fn``: what renders the
    classifier's inputs from them, :class:`SubgoalData`; None: the stored observations are the inputs).

    Raises:
      ValueError: an empty set, a trajectory shorter than ``n_goals`` (naming it), non-finite states (naming the
        trajectory and step), fewer trajectories than ``batch_size``, stored observations ``obs_fn`` does not take,
        or inputs the network cannot take.
    """
    n = tset.num_trajectories
    if n == 0 or tset.total_steps == 0:
        raise ValueError("empty trajectory set: nothing to learn sub-goals from")
    if "obs" not in tset.fields:
        raise ValueError(f"the trajectory set has no 'obs' field (fields: {sorted(tset.fields)})")
    shortest = int(np.argmin(tset.lengths))
    if int(tset.lengths[shortest]) < cfg.n_goals:
        raise ValueError(
            f"n_goals = {cfg.n_goals} is more than trajectory {shortest}'s length {int(tset.lengths[shortest])} "
            "(every state gets one sub-goal and every sub-goal is used, so each trajectory needs T >= n_goals)"
        )
    check_batch(n, cfg)
    obs = tset.fields["obs"]
    if obs_fn is not None and tuple(obs.shape[1:]) != obs_fn.stored_shape:
        raise ValueError(
            f"the set's observations are {tuple(obs.shape[1:])}; {obs_fn.kind} of {obs_fn.task} renders its states "
            f"{obs_fn.stored_shape}"
        )
    is_image(obs.shape[1:] if obs_fn is None else obs_fn.shape, cfg.network)
    if obs.dtype.kind == "f":
        finite = np.isfinite(obs.reshape(obs.shape[0], -1)).all(axis=1)
        if not finite.all():
            row = int(np.argmin(finite))
            i = int(np.searchsorted(tset.offsets, row, side="right") - 1)
            raise ValueError(f"non-finite (NaN or inf) state in trajectory {i} at step {row - int(tset.offsets[i])}")
    batch = tj.padded(tset, fields=["obs"])
    obs, mask = jnp.asarray(batch.data["obs"]), jnp.asarray(batch.mask)
    mean = std = None
    if cfg.standardize and obs_fn is None and not is_image(obs.shape[2:], cfg.network):
        mean, std = obs_statistics(tset.fields["obs"])
        obs = jnp.where(mask.reshape(*mask.shape, *(1,) * (obs.ndim - 2)), standardize(obs, mean, std), 0.0)
    lengths = jnp.asarray(batch.lengths, jnp.int32)
    return SubgoalData(obs=obs, mask=mask, lengths=lengths, obs_mean=mean, obs_std=std, obs_fn=obs_fn)


def obs_statistics(states: np.ndarray) -> tuple[jax.Array, jax.Array]:
    """Per-feature mean and standard deviation (float32 ``[*obs_shape]``) of ``states`` ``[S, *obs_shape]``, the real
    steps only (computed in float64); a feature with std below 1e-6 (constant) gets std 1."""
    x = np.asarray(states, np.float64)
    mean, std = x.mean(axis=0), x.std(axis=0)
    std = np.where(std > 1e-6, std, 1.0)
    return jnp.asarray(mean, jnp.float32), jnp.asarray(std, jnp.float32)
