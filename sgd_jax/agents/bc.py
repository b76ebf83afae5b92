"""Behaviour cloning: the actor-critic's policy fitted to a trajectory set's (observation, action) pairs.

The paper pre-trains every method on the trajectory set before RL ("we pre-train all the methods using the
trajectory set"). Here pi_theta is the training program's own `ActorCritic` (same module and parameter names, so the
cloned parameters start RL as they are) and the loss is the policy's own negative log-likelihood of the expert's
actions: the categorical policy's cross-entropy over ball_maze's 5 actions; the tanh-Gaussian's log-density of the
raw (pre-tanh) action for the Ant tasks. The sets store *squashed* actions a = tanh(u) (float32, so |u| > ~8.3 is
stored as exactly +-1): the raw target is u = atanh(clip(a, -1 + action_clip, 1 - action_clip)), and `prepare`
reports the share of action components at that clip. A `squash="clip"` policy's env action is clip(u, -1, 1): its
stored actions are used as raw targets directly (a component at +-1 is censored: the plain Gaussian likelihood then
pulls the mean to the boundary, not beyond it).

The critic: with `critic="returns"` (the default) V is fitted at the same time to the set's discounted sparse
return from each state (gamma^(T-1-t) for a successful trajectory of T steps, 0 along a failed one), so RL starts
with a value that matches the sparse task; `critic="fresh"` leaves it at its initialisation. The policy and value
MLPs share no layer, so fitting V does not move the policy.

Pixels: where the policy's env shows frames (ball_maze's `obs_type="pixels"`) and the set stores states, the rows
hold the stored states (stacked like the frames, below) and every minibatch and held-out block is rendered on the
device (`BCData.obs_fn`, `sgd_jax.data.observations`): the policy learns from the frames its env would show at the
set's states, and the set stays state-only.

Observations go through the normaliser the policy will run with: its statistics are the training split's (fixed
during cloning) and travel with the policy. Trajectories are split, by trajectory, into a training and a held-out
set (`val_fraction`); each chunk reports the held-out loss and action error, the best parameters are kept, and
`should_stop` ends the run when the held-out loss has not improved for `patience` chunks.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from sgd_jax import data, loop
from sgd_jax.agents import fitting
from sgd_jax.agents.a2c import A2CConfig, RunningStats, forward, init_stats, update_stats
from sgd_jax.agents.a2c.networks import ActorCritic
from sgd_jax.core.config import preset as lookup_preset
from sgd_jax.core.keys import raw_key
from sgd_jax.data.observations import ObsTransform

CRITICS = ("returns", "fresh")


@dataclasses.dataclass(frozen=True)
class BCConfig:
    """Behaviour cloning (see the module docstring and `PRESETS`)."""

    iterations: int = 20_000
    """SGD iterations at most (the run stops earlier when the held-out loss stops improving)."""
    iterations_per_chunk: int = 500
    """SGD iterations between two held-out evaluations (one metrics line, one checkpoint)."""
    batch_size: int = 256
    """(observation, action) pairs per SGD iteration, drawn uniformly from the training split."""
    learning_rate: float = 1e-3
    """Adam's step size."""
    max_grad_norm: float = 1.0
    """Gradients are clipped to this global norm (0: no clipping)."""
    val_fraction: float = 0.1
    """Share of the trajectories held out (at least one), split by trajectory."""
    patience: int = 5
    """Stop after this many chunks without a lower held-out loss."""
    action_clip: float = 1e-3
    """Stored tanh-squashed actions are clipped to [-1 + action_clip, 1 - action_clip] before atanh."""
    critic: str = "returns"
    """"returns": fit V to the discounted sparse returns of the set; "fresh": leave the critic untrained."""
    value_coef: float = 0.5
    """Weight of the critic's loss 0.5 * (target - V)^2 (with critic="returns")."""
    eval_batch: int = 8192
    """Pairs per forward pass when evaluating the held-out split."""

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting."""
        for name in ("iterations", "iterations_per_chunk", "batch_size", "patience", "eval_batch"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"bc.{name} must be positive, got {getattr(self, name)}")
        if not self.learning_rate > 0:
            raise ValueError(f"bc.learning_rate must be positive, got {self.learning_rate}")
        if not 0.0 < self.val_fraction < 1.0:
            raise ValueError(f"bc.val_fraction must be in (0, 1), got {self.val_fraction}")
        if not 0.0 < self.action_clip < 0.5:
            raise ValueError(f"bc.action_clip must be in (0, 0.5), got {self.action_clip}")
        if self.critic not in CRITICS:
            raise ValueError(f"bc.critic must be one of {CRITICS}, got {self.critic!r}")
        if self.max_grad_norm < 0 or self.value_coef < 0:
            raise ValueError("bc.max_grad_norm and bc.value_coef must be >= 0")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> BCConfig:
        """The preset `name` (tiny, default, paper) with `overrides` applied and validated."""
        cfg = lookup_preset(PRESETS, name, what="BC preset", **overrides)
        cfg.validate()
        return cfg


PRESETS: dict[str, BCConfig] = {
    "tiny": BCConfig(iterations=300, iterations_per_chunk=50, batch_size=64, patience=3),
    "default": BCConfig(),
    "paper": BCConfig(iterations=50_000, iterations_per_chunk=1000, batch_size=1024),
}


# --------------------------------------------------------------------------------------------------------------
# Data


@struct.dataclass
class BCData:
    """(observation, raw action, value target) rows of one split, on device."""

    obs: jax.Array
    """`[N, *stored_shape]` as the set stores them (float32 states, uint8 or float32 frames; stacks of `frame_stack`
    of them on the last axis)."""
    raw_action: jax.Array
    """The policy's raw action `[N, A]` (pre-tanh for a tanh-Gaussian), int32 `[N]` for a categorical policy."""
    value_target: jax.Array
    """Discounted sparse return from each state `[N]`."""
    obs_fn: ObsTransform | None = struct.field(pytree_node=False, default=None)
    """What renders the policy's observations from `obs` (stacks of frames from stacks of states), or None (`obs`
    are the policy's observations). Static: rows sliced from the split keep it."""

    def inputs(self) -> jax.Array:
        """The policy's observations of these rows `[N, *obs_shape]`: `obs_fn(obs)`, or `obs`."""
        return self.obs if self.obs_fn is None else self.obs_fn(self.obs)

    @property
    def input_spec(self) -> jax.ShapeDtypeStruct:
        """One policy observation's shape and dtype."""
        if self.obs_fn is None:
            return jax.ShapeDtypeStruct(self.obs.shape[1:], self.obs.dtype)
        return jax.ShapeDtypeStruct(self.obs_fn.shape, self.obs_fn.dtype)

    def rows_per_pass(self, eval_batch: int) -> int:
        """Rows per forward pass over the whole split: `eval_batch`, at most `obs_fn.rows_per_pass` frames' worth."""
        return eval_batch if self.obs_fn is None else min(eval_batch, self.obs_fn.rows_per_pass)


def _rows_per_trajectory(tset: data.TrajectorySet) -> tuple[list[np.ndarray], list[int]]:
    """Each trajectory's row indices that are (s, a) pairs, and its number of steps T (see `data.has_final_row`)."""
    offsets, lengths = tset.offsets, np.asarray(tset.lengths)
    drop = 1 if data.has_final_row(tset) else 0
    rows = [np.arange(o, o + n - drop) for o, n in zip(offsets[:-1], lengths, strict=True)]
    return rows, [len(r) for r in rows]


def value_targets(tset: data.TrajectorySet, discount: float) -> list[np.ndarray]:
    """Per trajectory, gamma^(T-1-t) at its steps t = 0..T-1 if it succeeded, else zeros (the sparse MDP's value)."""
    _, steps = _rows_per_trajectory(tset)
    success = tset.success if tset.success is not None else [True] * tset.num_trajectories
    return [
        (discount ** np.arange(t - 1, -1, -1, dtype=np.float64)).astype(np.float32) * float(bool(ok))
        for t, ok in zip(steps, success, strict=True)
    ]


def raw_actions(actions: np.ndarray, *, discrete: bool, squash: str, clip: float) -> tuple[np.ndarray, float]:
    """The policy's raw targets for stored env actions, and the share of components at the clip (0 if discrete)."""
    if discrete:
        return np.asarray(actions, np.int32), 0.0
    a = np.asarray(actions, np.float32)
    if squash == "clip":
        return a, float(np.mean(np.abs(a) >= 1.0))
    bound = np.float32(1.0 - clip)
    clipped = np.clip(a, -bound, bound)
    return np.arctanh(clipped.astype(np.float64)).astype(np.float32), float(np.mean(np.abs(a) >= bound))


def split_trajectories(
    n: int, val_fraction: float, seed: int, what: str = "behaviour cloning"
) -> tuple[np.ndarray, np.ndarray]:
    """Trajectory indices (train, held-out), a seeded permutation; at least one of each (`what`: the fit, named in
    the error)."""
    if n < 2:
        raise ValueError(f"{what} holds out whole trajectories: the set needs at least 2, it has {n}")
    order = np.random.default_rng(seed).permutation(n)
    n_val = min(max(1, round(val_fraction * n)), n - 1)
    return np.sort(order[n_val:]), np.sort(order[:n_val])


def check_splits(
    tset: data.TrajectorySet, val_fraction: float, seed: int, what: str = "behaviour cloning"
) -> tuple[np.ndarray, np.ndarray]:
    """`split_trajectories` of `tset`, or ValueError when a split holds no step (one-row trajectories whose row is
    the final state): what BC and V_hat fit on, checked before anything is written (`sgd_jax.pipeline.learn`)."""
    rows, _ = _rows_per_trajectory(tset)
    train_idx, val_idx = split_trajectories(tset.num_trajectories, val_fraction, seed, what)
    for name, indices in (("training", train_idx), ("held-out", val_idx)):
        if not sum(len(rows[i]) for i in indices):
            final = " (each trajectory's last row is its final state, which has no action)"
            lo, hi = int(np.min(tset.lengths)), int(np.max(tset.lengths))
            raise ValueError(
                f"{what} needs a (state, action) step in both splits: the {name} split's {len(indices)} "
                f"trajectories hold none{final if data.has_final_row(tset) else ''}; the set's trajectories are "
                f"{lo}-{hi} rows long"
            )
    return train_idx, val_idx


def stacked_obs(obs: np.ndarray, rows: np.ndarray, k: int) -> np.ndarray:
    """The frame stacks a policy with `frame_stack` k sees at the rows `rows` (one trajectory's, in order) of `obs`:
    the last k observations on the last axis, newest last, the trajectory's first repeated where t < k (as
    `envs_mjx.wrappers.FrameStackWrapper` fills the stack at a reset)."""
    t = np.arange(len(rows))
    return np.concatenate([obs[rows[np.maximum(t - (k - 1 - j), 0)]] for j in range(k)], axis=-1)


def prepare(
    tset: data.TrajectorySet,
    *,
    discrete: bool,
    squash: str,
    discount: float,
    cfg: BCConfig,
    seed: int,
    frame_stack: int = 1,
    obs_fn: ObsTransform | None = None,
) -> tuple[BCData, BCData, dict[str, Any]]:
    """The training and held-out splits of `tset` (observations as stacks of `frame_stack` frames), and what was
    done (counts, clip share, split, what the observations are) as JSON values.

    `obs_fn`: the single-frame renderer of the policy's frames from the set's states
    (`sgd_jax.data.observations.for_env`); the rows then hold stacks of states, and `obs_fn.stacked(frame_stack)`
    renders them into the stacks of frames, batch by batch (a trajectory's first frame repeated where t < k, as the
    env's frame stack starts an episode)."""
    if "action" not in tset.fields:
        raise ValueError("behaviour cloning needs actions: the trajectory set has no 'action' field")
    rows, _ = _rows_per_trajectory(tset)
    targets = value_targets(tset, discount)
    raw, at_clip = raw_actions(tset.fields["action"], discrete=discrete, squash=squash, clip=cfg.action_clip)
    train_idx, val_idx = check_splits(tset, cfg.val_fraction, seed)
    render = None if obs_fn is None else obs_fn.stacked(frame_stack)

    def split(indices: np.ndarray) -> BCData:
        picked = np.concatenate([rows[i] for i in indices])
        obs = tset.fields["obs"]
        if frame_stack > 1:
            stacks = np.concatenate([stacked_obs(obs, rows[i], frame_stack) for i in indices])
        return BCData(
            obs=jnp.asarray(stacks if frame_stack > 1 else obs[picked]),
            raw_action=jnp.asarray(raw[picked]),
            value_target=jnp.asarray(np.concatenate([targets[i] for i in indices])),
            obs_fn=render,
        )

    info = {
        "trajectories": {"train": len(train_idx), "val": len(val_idx)},
        "pairs": {"train": int(sum(len(rows[i]) for i in train_idx)), "val": int(sum(len(rows[i]) for i in val_idx))},
        "val_trajectories": [int(i) for i in val_idx],
        "action_components_at_clip": at_clip,
        "final_row_dropped": data.has_final_row(tset),
        "obs": {"type": "state", "rendered_from": None} if render is None else render.describe(),
    }
    if render is None and tset.fields["obs"].ndim == 4:
        info["obs"]["type"] = "pixels"
    return split(train_idx), split(val_idx), info


def set_statistics(obs: jax.Array, a2c_cfg: A2CConfig) -> RunningStats:
    """The normaliser statistics a policy runs with, from observations `[N, *obs_shape]` (empty for images)."""
    stats = init_stats(obs.shape[1:] if obs.ndim == 2 else (1,))
    if a2c_cfg.normalize_observations and jnp.issubdtype(obs.dtype, jnp.floating) and obs.ndim == 2:
        stats = update_stats(stats, obs)
    return stats


# --------------------------------------------------------------------------------------------------------------
# Losses and the learner


def row_terms(
    params: Any, obs_stats: RunningStats, batch: BCData, *, network: ActorCritic, a2c_cfg: A2CConfig
) -> dict[str, jax.Array]:
    """Per row `[N]`: the policy's NLL of the expert's raw action, the critic's loss and the action error (1 for a
    wrong categorical mode, else the mean |a_mode - a_expert| over components, in env-action units)."""
    out = forward(network, params, obs_stats, batch.inputs(), a2c_cfg)
    mode = out.dist.mode()
    if jnp.issubdtype(mode.dtype, jnp.integer):
        error = (mode != batch.raw_action).astype(jnp.float32)
    else:
        target = jnp.tanh(batch.raw_action) if network.config.squash == "tanh" else batch.raw_action
        error = jnp.mean(jnp.abs(mode - jnp.clip(target, -1.0, 1.0)), axis=-1)
    return {
        "nll": -out.dist.log_prob(batch.raw_action),
        "value_loss": 0.5 * jnp.square(batch.value_target - out.value),
        "action_error": error,
    }


def _total(terms: dict[str, jax.Array], cfg: BCConfig) -> jax.Array:
    return terms["nll"] + (cfg.value_coef * terms["value_loss"] if cfg.critic == "returns" else 0.0)


def losses(
    params: Any, obs_stats: RunningStats, batch: BCData, *, network: ActorCritic, a2c_cfg: A2CConfig, cfg: BCConfig
) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The cloning loss of `batch` (mean NLL + value_coef * mean critic loss) and the mean of each part."""
    terms = {k: jnp.mean(v) for k, v in row_terms(params, obs_stats, batch, network=network, a2c_cfg=a2c_cfg).items()}
    total = _total(terms, cfg)
    return total, {"loss": total, **terms}


#: A cloning run's state (`sgd_jax.agents.fitting.FitState`).
BCState = fitting.FitState


def make_optimizer(cfg: BCConfig) -> optax.GradientTransformation:
    return fitting.make_optimizer(cfg.learning_rate, cfg.max_grad_norm)


def init_state(key: jax.Array, train: BCData, *, network: ActorCritic, optimizer: Any, a2c_cfg: A2CConfig) -> BCState:
    """Fresh parameters (the network's own initialisation) and the training split's normaliser statistics (none for
    rendered frames, which are not normalised)."""
    k_params, k_run = jax.random.split(raw_key(key))
    spec = train.input_spec
    params = network.init(k_params, jnp.zeros(spec.shape, spec.dtype))
    stats = set_statistics(train.obs, a2c_cfg) if train.obs_fn is None else init_stats((1,))
    return fitting.fresh_state(params, optimizer, stats, k_run)


def evaluate_split(
    params: Any, obs_stats: RunningStats, split: BCData, *, network: ActorCritic, a2c_cfg: A2CConfig, cfg: BCConfig
) -> dict[str, jax.Array]:
    """Exact means of the loss and its parts over a whole split, `cfg.eval_batch` rows per forward pass (fewer for
    rendered frames: `BCData.rows_per_pass`)."""
    blocks, mask, n = fitting.split_blocks(split, split.rows_per_pass(cfg.eval_batch))

    def one(block_and_mask: tuple[BCData, jax.Array]) -> dict[str, jax.Array]:
        block, m = block_and_mask
        terms = row_terms(params, obs_stats, block, network=network, a2c_cfg=a2c_cfg)
        return {k: jnp.sum(v * m) for k, v in terms.items()}

    sums = jax.lax.map(one, (blocks, mask))
    means = {k: jnp.sum(v) / n for k, v in sums.items()}
    return {"loss": _total(means, cfg), **means}


def train_chunk(
    state: BCState, train: BCData, val: BCData, *, network: ActorCritic, optimizer: Any, a2c_cfg: A2CConfig,
    cfg: BCConfig,
) -> tuple[BCState, dict[str, jax.Array]]:  # fmt: skip
    """`iterations_per_chunk` SGD iterations, then the held-out evaluation and the keep-the-best update."""
    loss_fn = functools.partial(losses, network=network, a2c_cfg=a2c_cfg, cfg=cfg)
    body = functools.partial(
        fitting.sgd_step, train=train, loss_fn=loss_fn, optimizer=optimizer, batch_size=cfg.batch_size
    )
    state, metrics = jax.lax.scan(body, state, None, length=cfg.iterations_per_chunk)
    held_out = evaluate_split(state.params, state.obs_stats, val, network=network, a2c_cfg=a2c_cfg, cfg=cfg)
    return fitting.keep_best(state, held_out, metrics)


def make_learner(
    train: BCData, val: BCData, *, network: ActorCritic, a2c_cfg: A2CConfig, cfg: BCConfig
) -> loop.Learner:
    """The cloning learner for `sgd_jax.loop.run`: units are SGD iterations; stops after `patience` bad chunks."""
    cfg.validate()
    optimizer = make_optimizer(cfg)
    init = jax.jit(functools.partial(init_state, network=network, optimizer=optimizer, a2c_cfg=a2c_cfg))
    chunk = jax.jit(functools.partial(train_chunk, network=network, optimizer=optimizer, a2c_cfg=a2c_cfg, cfg=cfg))
    return fitting.make_learner(
        "bc",
        lambda key: init(key, train),
        lambda state: chunk(state, train, val),
        units_per_chunk=cfg.iterations_per_chunk,
        patience=cfg.patience,
    )
