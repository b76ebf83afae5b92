"""V_hat: a value function regressed on a trajectory set's discounted sparse returns, the value baselines' expert.

The paper's baselines (Experiments, "Baselines"): "we use D to fit a value function to the sparse terminal-only
reward of the original MDP and use it as the expert value function", for AggreVaTeD (Sun, Venkatraman, Gordon,
Boots, Bagnell, "Deeply AggreVaTeD", ICML 2017) and value-based reward shaping (Ng, Harada, Russell 1999), "equivalent
to K = infinity in THOR" (Sun, Bagnell, Boots, "Truncated Horizon Policy Search", ICLR 2018). THOR's experiments
learn their cost-to-go oracle V_e from the expert's demonstrations alone (by TD) and give it to the learner only
through the reshaped reward; we fit V_hat the way the paper says, by regression on each state's observed return,
and the methods of `sgd_jax.methods.value_rewards` use it the same way.

Targets (`sgd_jax.agents.bc.value_targets`, the ones behaviour cloning fits its critic to): the state at step t
(0-based) of a successful trajectory of T steps has gamma^(T-1-t), the +1 of its last step discounted; **every state
of an unsuccessful trajectory has 0**, the sparse return that trajectory collected: along it the sparse MDP paid
nothing, so 0 is its value there (a failure by the time limit included: the set does not say whether the goal would
have followed). V_hat therefore estimates the demonstrator's own value V^{pi_e} (averaged, from similar states, over
its successes and failures), not the optimal value. An MPC-layout set's last row (the state reached, no action of
its own: `sgd_jax.data.has_final_row`) is no step of the trajectory and is dropped, as in behaviour cloning. gamma is
the discount of the RL run that will use V_hat (`a2c.discount`); it is saved with the model, and the methods refuse a
model of another gamma.

The network: an MLP (`hidden_sizes`, `activation`; `()` is a linear value function) on state observations
normalised by the training split's mean and variance (fixed, saved with the model), or the A3C conv torso on images
(scaled to [0, 1] inside it; `space_to_depth` chooses how its convolutions run, not the model); a linear head.
Non-finite observations (a failed physics state) have V_hat = 0.

Training mirrors behaviour cloning: the trajectories are split by trajectory with `bc.split_trajectories` (the same
seed and `val_fraction` hold out the same trajectories as `python -m sgd_jax.pretrain`); each chunk of
`iterations_per_chunk` Adam steps on 0.5 (target - V_hat)^2 ends with the held-out loss, mean absolute error, and
the error at the trajectories' first states (`val/start_mae`); the best held-out parameters are kept, and the run
stops when the held-out loss has not improved for `patience` chunks.

`error_by_step` reports the held-out error by time step from the trajectories' starts, in bins that double in width
(step 0, 1, 2-3, 4-7, ...): the paper blames the baselines' failure on V_hat's large errors at the start states,
where the targets vary most (gamma^(T-1) over the set's lengths T, or 0 after a failure); `target_std` of a bin is
the spread of its targets, the error a regressor that cannot tell its states apart cannot beat.

Pixels: V_hat of a pixel env (`obs_type="pixels"`) on a set of the task's states learns from the frames the env
would show at the set's states, rendered on the device batch by batch (`ValueData.obs_fn`,
`sgd_jax.data.observations`); the model then takes the env's frames (the reward reads the newest of a frame stack).

The model on disk is `sgd_jax.agents.value_model`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from sgd_jax import data, loop
from sgd_jax.agents import fitting
from sgd_jax.agents.a2c import RunningStats, init_stats, normalize, update_stats
from sgd_jax.agents.a2c.networks import ACTIVATIONS, MLP, A3CTorso
from sgd_jax.agents.bc import check_splits, value_targets
from sgd_jax.core.config import preset as lookup_preset
from sgd_jax.core.conv import uses_space_to_depth
from sgd_jax.core.keys import raw_key
from sgd_jax.data.observations import ObsTransform


@dataclasses.dataclass(frozen=True)
class ValueConfig:
    """V_hat's network and its regression (see the module docstring and `PRESETS`)."""

    hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the value MLP (state observations; () is linear; images use the A3C conv torso)."""
    activation: str = "tanh"
    """Activation of the hidden layers: tanh, relu, swish or elu."""
    normalize_observations: bool = True
    """Normalise state observations by the training split's mean and variance (saved with the model)."""
    obs_clip: float = 10.0
    """Normalised observations are clipped to [-obs_clip, obs_clip]."""
    iterations: int = 20_000
    """Adam iterations at most (the run stops earlier when the held-out loss stops improving)."""
    iterations_per_chunk: int = 500
    """Iterations between two held-out evaluations (one metrics line, one checkpoint)."""
    batch_size: int = 256
    """States per iteration, drawn uniformly from the training split."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    max_grad_norm: float = 1.0
    """Gradients are clipped to this global norm (0: no clipping)."""
    val_fraction: float = 0.1
    """Share of the trajectories held out (at least one), split by trajectory as behaviour cloning splits them."""
    patience: int = 5
    """Stop after this many chunks without a lower held-out loss."""
    eval_batch: int = 8192
    """States per forward pass when evaluating or predicting a whole split."""
    space_to_depth: bool | None = None
    """Run the conv torso's strided convolutions (images) as stride-1 convolutions of pixel blocks
    (`sgd_jax.core.conv.space_to_depth_conv`): the same parameters and the same function, summed in another order, so
    a model saved under either setting loads under the other. None: on every backend but the CPU (where it is slower;
    `sgd_jax.core.conv.uses_space_to_depth`)."""

    def validate(self) -> None:
        """Raises ValueError naming the field (`value.FIELD`) of an impossible setting."""
        for name in ("iterations", "iterations_per_chunk", "batch_size", "patience", "eval_batch"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"value.{name} must be positive, got {getattr(self, name)}")
        if any(int(s) <= 0 for s in self.hidden_sizes):
            raise ValueError(f"value.hidden_sizes must be positive widths (or empty), got {self.hidden_sizes}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"value.activation must be one of {tuple(ACTIVATIONS)}, got {self.activation!r}")
        if not self.learning_rate > 0 or not self.obs_clip > 0:
            raise ValueError("value.learning_rate and value.obs_clip must be positive")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"value.val_fraction must be in (0, 1), got {self.val_fraction}")
        if self.max_grad_norm < 0:
            raise ValueError(f"value.max_grad_norm must be >= 0, got {self.max_grad_norm}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> ValueConfig:
        """The preset `name` (tiny, default, paper) with `overrides` applied and validated."""
        cfg = lookup_preset(PRESETS, name, what="value preset", **overrides)
        cfg.validate()
        return cfg


PRESETS: dict[str, ValueConfig] = {
    "tiny": ValueConfig(hidden_sizes=(32, 32), iterations=300, iterations_per_chunk=50, batch_size=64, patience=3),
    "default": ValueConfig(),
    "paper": ValueConfig(hidden_sizes=(256, 256), iterations=50_000, iterations_per_chunk=1000, batch_size=1024),
}


# --------------------------------------------------------------------------------------------------------------
# The network


class ValueNet(nn.Module):
    """V_hat: observations `[..., *obs_shape]` (already normalised) -> values `[...]`.

    Attributes:
      hidden_sizes: the MLP's widths (state vectors). activation: its activation. obs_ndim: 1 (vectors) or 3 (images).
      space_to_depth: the conv torso's convolutions in their space-to-depth form (images; the same parameters).
    """

    hidden_sizes: tuple[int, ...]
    activation: str
    obs_ndim: int
    space_to_depth: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        if self.obs_ndim == 3:
            features = A3CTorso(self.space_to_depth)(obs)
        else:
            features = MLP(self.hidden_sizes, self.activation, name="value_mlp")(obs)
        head = nn.Dense(1, kernel_init=nn.initializers.orthogonal(1.0), bias_init=nn.initializers.zeros)
        return head(features)[..., 0]


def make_network(cfg: ValueConfig, obs_shape: tuple[int, ...]) -> ValueNet:
    """V_hat's network for one observation `obs_shape` (vectors `[D]` or images `[H, W, C]`)."""
    cfg.validate()
    if len(obs_shape) not in (1, 3):
        raise ValueError(f"V_hat takes observations [obs_dim] or images [H, W, C], got shape {tuple(obs_shape)}")
    if len(obs_shape) == 3 and min(obs_shape[:2]) < 36:
        raise ValueError(f"V_hat's conv torso needs images of at least 36x36 pixels, got shape {tuple(obs_shape)}")
    return ValueNet(
        hidden_sizes=tuple(int(s) for s in cfg.hidden_sizes),
        activation=cfg.activation,
        obs_ndim=len(obs_shape),
        space_to_depth=uses_space_to_depth(cfg.space_to_depth),
    )


def fit_statistics(obs: jax.Array, cfg: ValueConfig) -> RunningStats:
    """The normaliser statistics of observations `[N, *obs_shape]` (empty, one scalar, for images)."""
    stats = init_stats(obs.shape[1:] if obs.ndim == 2 else (1,))
    if cfg.normalize_observations and obs.ndim == 2 and jnp.issubdtype(obs.dtype, jnp.floating):
        stats = update_stats(stats, obs)
    return stats


def value_of(network: ValueNet, params: Any, obs_stats: RunningStats, obs: jax.Array, cfg: ValueConfig) -> jax.Array:
    """V_hat of raw observations `[..., *obs_shape]` -> `[...]` (normalised as fitted; non-finite states get 0)."""
    k = network.obs_ndim
    lead = obs.shape[: obs.ndim - k]
    if jnp.issubdtype(obs.dtype, jnp.floating):
        finite = jnp.all(jnp.isfinite(obs.reshape(lead + (-1,))), axis=-1)
        obs = jnp.where(finite.reshape(lead + (1,) * k), obs, jnp.zeros_like(obs))
        if cfg.normalize_observations and k == 1:
            obs = normalize(obs_stats, obs, cfg.obs_clip)
    else:
        finite = jnp.ones(lead, bool)
    return jnp.where(finite, network.apply(params, obs), 0.0)


# --------------------------------------------------------------------------------------------------------------
# Data


@struct.dataclass
class ValueData:
    """(observation, target, time step) rows of one split, on device."""

    obs: jax.Array
    """`[N, *obs_shape]` as the set stores them."""
    target: jax.Array
    """The discounted sparse return from each state `[N]` (0 along an unsuccessful trajectory)."""
    step: jax.Array
    """int32 `[N]`: the state's time step t from its trajectory's start (0 at the first state)."""
    obs_fn: ObsTransform | None = struct.field(pytree_node=False, default=None)
    """What renders V_hat's observations from `obs` (frames from states), or None (`obs` are V_hat's). Static."""

    def inputs(self) -> jax.Array:
        """V_hat's observations of these rows `[N, *obs_shape]`: `obs_fn(obs)`, or `obs`."""
        return self.obs if self.obs_fn is None else self.obs_fn(self.obs)

    def rows_per_pass(self, eval_batch: int) -> int:
        """Rows per forward pass over the whole split: `eval_batch`, at most `obs_fn.rows_per_pass`."""
        return eval_batch if self.obs_fn is None else min(eval_batch, self.obs_fn.rows_per_pass)


def trajectory_rows(tset: data.TrajectorySet, discount: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per trajectory, its rows that are steps (an MPC set's final row dropped) and their targets (`value_targets`)."""
    drop = 1 if data.has_final_row(tset) else 0
    offsets, lengths = tset.offsets, np.asarray(tset.lengths)
    rows = [np.arange(o, o + n - drop) for o, n in zip(offsets[:-1], lengths, strict=True)]
    return rows, value_targets(tset, discount)


def prepare(
    tset: data.TrajectorySet, *, discount: float, cfg: ValueConfig, seed: int, obs_fn: ObsTransform | None = None
) -> tuple[ValueData, ValueData, dict[str, Any]]:
    """The training and held-out splits of `tset`, and what was done (counts, split, targets, what the observations
    are) as JSON values. `obs_fn`: V_hat's frames are rendered from the set's states (`ValueData.obs_fn`)."""
    if not 0.0 <= discount <= 1.0:
        raise ValueError(f"the discount must be in [0, 1], got {discount}")
    rows, targets = trajectory_rows(tset, discount)
    train_idx, val_idx = check_splits(tset, cfg.val_fraction, seed, "V_hat")  # BC's split and check (same rows)

    def split(indices: np.ndarray) -> ValueData:
        return ValueData(
            obs=jnp.asarray(tset.fields["obs"][np.concatenate([rows[i] for i in indices])]),
            target=jnp.asarray(np.concatenate([targets[i] for i in indices])),
            step=jnp.asarray(np.concatenate([np.arange(len(rows[i]), dtype=np.int32) for i in indices])),
            obs_fn=obs_fn,
        )

    success = tset.success if tset.success is not None else [True] * tset.num_trajectories
    info = {
        "trajectories": {"train": len(train_idx), "val": len(val_idx), "successful": int(np.sum(success))},
        "states": {"train": int(sum(len(rows[i]) for i in train_idx)), "val": int(sum(len(rows[i]) for i in val_idx))},
        "val_trajectories": [int(i) for i in val_idx],
        "final_row_dropped": data.has_final_row(tset),
        "start_targets": _moments(np.asarray([t[0] for t in targets if len(t)], np.float64)),
        "obs": obs_description(tset, obs_fn),
    }
    return split(train_idx), split(val_idx), info


def obs_description(tset: data.TrajectorySet, obs_fn: ObsTransform | None) -> dict[str, Any]:
    """What V_hat's observations are (saved with the model): `obs_fn.describe()`, or the set's own."""
    if obs_fn is not None:
        return obs_fn.describe()
    return {"type": "pixels" if tset.fields["obs"].ndim == 4 else "state", "rendered_from": None}


def _moments(x: np.ndarray) -> dict[str, float | None]:
    return {"mean": float(x.mean()) if x.size else None, "std": float(x.std()) if x.size else None}


# --------------------------------------------------------------------------------------------------------------
# The regression and its learner


#: A V_hat run's state (`sgd_jax.agents.fitting.FitState`).
ValueState = fitting.FitState


def make_optimizer(cfg: ValueConfig) -> optax.GradientTransformation:
    return fitting.make_optimizer(cfg.learning_rate, cfg.max_grad_norm)


def init_state(key: jax.Array, train: ValueData, *, network: ValueNet, optimizer: Any, cfg: ValueConfig) -> ValueState:
    """Fresh parameters and the training split's normaliser statistics (none for rendered frames)."""
    k_params, k_run = jax.random.split(raw_key(key))
    shape = train.obs.shape[1:] if train.obs_fn is None else train.obs_fn.shape
    params = network.init(k_params, jnp.zeros(shape, jnp.float32))
    stats = fit_statistics(train.obs, cfg) if train.obs_fn is None else init_stats((1,))
    return fitting.fresh_state(params, optimizer, stats, k_run)


def loss(
    params: Any, obs_stats: RunningStats, batch: ValueData, *, network: ValueNet, cfg: ValueConfig
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """mean 0.5 (target - V_hat)^2 of `batch`, and its mean absolute error."""
    error = value_of(network, params, obs_stats, batch.inputs(), cfg) - batch.target
    total = 0.5 * jnp.mean(jnp.square(error))
    return total, {"loss": total, "mae": jnp.mean(jnp.abs(error))}


def evaluate_split(
    params: Any, obs_stats: RunningStats, split: ValueData, *, network: ValueNet, cfg: ValueConfig
) -> dict[str, jax.Array]:
    """Exact held-out loss, mean absolute error, and the error at the first states (`start_mae`, `start_rmse`)."""
    blocks, mask, n = fitting.split_blocks(split, split.rows_per_pass(cfg.eval_batch))

    def one(block_and_mask: tuple[ValueData, jax.Array]) -> dict[str, jax.Array]:
        block, m = block_and_mask
        error = value_of(network, params, obs_stats, block.inputs(), cfg) - block.target
        start = m * (block.step == 0)
        return {
            "sq": jnp.sum(m * jnp.square(error)),
            "abs": jnp.sum(m * jnp.abs(error)),
            "start_sq": jnp.sum(start * jnp.square(error)),
            "start_abs": jnp.sum(start * jnp.abs(error)),
            "starts": jnp.sum(start),
        }

    sums = jax.tree.map(jnp.sum, jax.lax.map(one, (blocks, mask)))
    starts = jnp.maximum(sums["starts"], 1.0)
    return {
        "loss": 0.5 * sums["sq"] / n,
        "mae": sums["abs"] / n,
        "start_mae": sums["start_abs"] / starts,
        "start_rmse": jnp.sqrt(sums["start_sq"] / starts),
    }


def train_chunk(
    state: ValueState, train: ValueData, val: ValueData, *, network: ValueNet, optimizer: Any, cfg: ValueConfig
) -> tuple[ValueState, dict[str, jax.Array]]:
    """`iterations_per_chunk` Adam steps, then the held-out evaluation and the keep-the-best update."""
    loss_fn = functools.partial(loss, network=network, cfg=cfg)
    body = functools.partial(
        fitting.sgd_step, train=train, loss_fn=loss_fn, optimizer=optimizer, batch_size=cfg.batch_size
    )
    state, metrics = jax.lax.scan(body, state, None, length=cfg.iterations_per_chunk)
    held_out = evaluate_split(state.params, state.obs_stats, val, network=network, cfg=cfg)
    return fitting.keep_best(state, held_out, metrics)


def make_learner(train: ValueData, val: ValueData, *, network: ValueNet, cfg: ValueConfig) -> loop.Learner:
    """The V_hat learner for `sgd_jax.loop.run`: units are iterations; stops after `patience` bad chunks."""
    cfg.validate()
    optimizer = make_optimizer(cfg)
    init = jax.jit(functools.partial(init_state, network=network, optimizer=optimizer, cfg=cfg))
    chunk = jax.jit(functools.partial(train_chunk, network=network, optimizer=optimizer, cfg=cfg))
    return fitting.make_learner(
        "value",
        lambda key: init(key, train),
        lambda state: chunk(state, train, val),
        units_per_chunk=cfg.iterations_per_chunk,
        patience=cfg.patience,
    )


# --------------------------------------------------------------------------------------------------------------
# Host-side: predictions and the error by time step


def predict(
    network: ValueNet, params: Any, obs_stats: RunningStats, obs: Any, cfg: ValueConfig,
    obs_fn: ObsTransform | None = None,
) -> np.ndarray:  # fmt: skip
    """V_hat of observations `[N, *obs_shape]` (`[N, *obs_fn.stored_shape]`, rendered, with `obs_fn`) as float64
    `[N]`, `cfg.eval_batch` states per jitted call (at most `obs_fn.rows_per_pass`)."""

    def fn(params: Any, obs_stats: RunningStats, block: jax.Array) -> jax.Array:
        return value_of(network, params, obs_stats, block if obs_fn is None else obs_fn(block), cfg)

    fn = jax.jit(fn)
    n, step = int(obs.shape[0]), cfg.eval_batch if obs_fn is None else min(cfg.eval_batch, obs_fn.rows_per_pass)
    parts = [np.asarray(fn(params, obs_stats, obs[i : i + step])) for i in range(0, n, step)]
    return np.concatenate(parts).astype(np.float64) if parts else np.zeros((0,), np.float64)


def _summary(error: np.ndarray, target: np.ndarray) -> dict[str, float | int]:
    return {
        "states": int(error.size),
        "mae": float(np.mean(np.abs(error))),
        "rmse": float(np.sqrt(np.mean(np.square(error)))),
        "bias": float(np.mean(error)),
        "target_mean": float(np.mean(target)),
        "target_std": float(np.std(target)),
        "prediction_mean": float(np.mean(error + target)),
    }


def error_by_step(prediction: Any, target: Any, step: Any) -> dict[str, Any]:
    """V_hat's error (prediction - target) over all states ("overall"), at the first states ("start") and by time
    step from the start in bins of doubling width ("by_step": steps [0, 0], [1, 1], [2, 3], [4, 7], ...; each with
    its state count, MAE, RMSE, bias, and its targets' mean and spread). Empty bins are left out."""
    prediction, target = np.asarray(prediction, np.float64), np.asarray(target, np.float64)
    step = np.asarray(step, np.int64)
    if not prediction.shape == target.shape == step.shape or prediction.ndim != 1:
        raise ValueError("prediction, target and step must all be [N]")
    if not prediction.size:
        return {"overall": None, "start": None, "by_step": []}
    error = prediction - target
    top = int(step.max())
    edges = [0] + [2**k for k in range(int(math.log2(top)) + 2 if top > 0 else 1)]
    bins = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        mask = (step >= lo) & (step < hi)
        if mask.any():
            bins.append({"steps": [lo, hi - 1], **_summary(error[mask], target[mask])})
    start = step == 0
    return {
        "overall": _summary(error, target),
        "start": _summary(error[start], target[start]) if start.any() else None,
        "by_step": bins,
    }
