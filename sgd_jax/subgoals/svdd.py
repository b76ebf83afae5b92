"""Out-of-set utility u_psi (the paper's out-of-set augmentation): Deep SVDD (Ruff et al., ICML 2018) on the states.

``u_psi(s) = ||f_psi(s) - c||^2`` (:func:`score`), trained by minimising ``mean ||f_psi(s) - c||^2 + lambda ||psi||^2``
over the trajectory set's states (the paper's one-class objective). As Deep SVDD requires, ``f_psi`` has no bias
terms and only unbounded activations (ReLU), so it cannot map every input onto ``c`` by setting its weights to zero;
``c`` is the mean of ``f_psi`` over the training states at initialisation, with components ``|c_i| < center_eps``
pushed to ``+-center_eps`` (0.1), and is then fixed. The threshold ``delta`` of ``eq:1classextreward`` is the
``quantile`` (0.99) of the training states' scores, recomputed after every chunk.

Architecture: the classifier's trunk shape (bias-free MLP ``in -> 200 -> 200 -> 128`` for states, the A3C conv torso
for images) followed by a bias-free linear map to ``rep_dim`` (32) outputs. It is a *separate* network, trained on its
own, not a head on pi_phi's trunk (the authors' code adds ``0.01 *`` an SVDD term to the classifier's loss). Why:
the classifier's features are pulled apart by cross-entropy and CASL and change at every relabelling, so a shared
trunk makes ``c`` (fixed at initialisation) stale and trades the two objectives against each other with a magic
weight; a separate network keeps pi_phi's objective exactly ``eq:cent`` + CASL, gives u_psi the clean Deep SVDD
setting, and can be retrained (or its ``delta`` changed) without touching the sub-goals. It costs one more small run
through the same training loop (:func:`make_learner` returns a :class:`sgd_jax.loop.Learner`), and one training
path, :func:`fit` (:func:`train` from a trajectory set; ``python -m sgd_jax.subgoals`` calls :func:`fit`).

Weight decay is L2 added to the gradients before Adam (PyTorch ``Adam(weight_decay)``, as Ruff et al.'s code uses).
States are used raw (as pi_phi sees them) unless ``standardize`` is set, which standardises each input feature by the
training states' mean and standard deviation, fixed, part of :class:`SVDDModel`. (A bias-free ReLU net is positively
homogeneous, so a standardised input at the data's mean maps to ``f = 0``, at distance ``||c||`` from ``c``: fine for
data that does not surround its own mean, e.g. paths, but worth knowing.)

Rendered observations: every function that takes the training states takes an ``obs_fn``
(:class:`sgd_jax.data.observations.ObsTransform`, or None): the states stay as the set stores them (``[S, 6]`` for
ball_maze) and each minibatch, and each ``eval_batch`` of the whole-set scores, is rendered on the device before f_psi
sees it (``--obs pixels``); f_psi, c, ``mean`` and ``std`` are those of the rendered frames, so the saved model scores
the env's own frames. ``standardize`` is refused there (the moments of every rendered frame are not computed).

Importing this module does nothing.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from sgd_jax import data as tj
from sgd_jax import loop
from sgd_jax.core import config as core_config
from sgd_jax.core.keys import raw_key
from sgd_jax.data.observations import ObsTransform
from sgd_jax.subgoals.config import check_sizes
from sgd_jax.subgoals.networks import ConvTorso, MLPTorso, is_image, normalized_gaussian, uses_space_to_depth
from sgd_jax.subgoals.training import host_loop_chunk, l2_adam, uses_host_loop

__all__ = [
    "PRESETS",
    "SVDDConfig",
    "SVDDModel",
    "SVDDNet",
    "SVDDState",
    "center_from_outputs",
    "fit",
    "init_state",
    "make_learner",
    "make_network",
    "prepare_states",
    "score",
    "score_all",
    "svdd_loss",
    "train",
    "train_chunk",
]


@dataclasses.dataclass(frozen=True)
class SVDDConfig:
    """Deep SVDD training (see the module docstring and :data:`PRESETS`).

    Attributes:
      network: ``"auto"`` (MLP for ``[obs_dim]`` states, conv net for ``[H, W, C]`` images), ``"mlp"`` or ``"conv"``.
      hidden: the MLP's hidden widths (bias-free, ReLU).
      conv_fc: the conv torso's fully connected width.
      space_to_depth: the conv torso's strided convolutions in their space-to-depth form (the same model, another
        program; :class:`sgd_jax.subgoals.networks.ConvTorso`); None: on every backend but the CPU
        (:func:`sgd_jax.subgoals.networks.uses_space_to_depth`).
      rep_dim: m, the output dimension of f_psi (and of c).
      batch_size: states per SGD iteration (drawn uniformly with replacement).
      learning_rate: Adam's step size.
      weight_decay: lambda, L2 added to the gradients (PyTorch ``Adam(weight_decay)`` semantics).
      iterations: SGD iterations to train.
      iterations_per_chunk: SGD iterations per jitted chunk (``delta`` is recomputed after each).
      quantile: delta is this quantile of the training states' scores.
      center_eps: components of c smaller than this in magnitude are pushed to +-center_eps.
      standardize: standardise the input features by the training states' mean and std (fixed).
      eval_batch: states per forward pass when scoring the whole set.
      host_loop: a chunk as a host loop of one jitted step rather than one ``lax.scan``; None: only for the conv net
        on the CPU backend (see :attr:`sgd_jax.subgoals.config.SubgoalConfig.host_loop`).
    """

    network: str = "auto"
    hidden: tuple[int, ...] = (200, 200, 128)
    conv_fc: int = 256
    space_to_depth: bool | None = None
    rep_dim: int = 32
    batch_size: int = 512
    learning_rate: float = 1e-4
    weight_decay: float = 1e-6
    iterations: int = 20000
    iterations_per_chunk: int = 2000
    quantile: float = 0.99
    center_eps: float = 0.1
    standardize: bool = False
    eval_batch: int = 4096
    host_loop: bool | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.network not in ("auto", "mlp", "conv"):
            raise ValueError(f"network must be 'auto', 'mlp' or 'conv', got {self.network!r}")
        if not 0.0 < self.quantile <= 1.0:
            raise ValueError(f"quantile must be in (0, 1], got {self.quantile}")
        if min(self.rep_dim, self.batch_size, self.iterations, self.iterations_per_chunk, self.eval_batch) < 1:
            raise ValueError(f"sizes must be positive: {self}")
        check_sizes(hidden=self.hidden, conv_fc=self.conv_fc, prefix="svdd.")
        if not self.learning_rate > 0:
            raise ValueError(f"svdd.learning_rate must be > 0, got {self.learning_rate}")
        if not (self.weight_decay >= 0 and self.center_eps >= 0):
            got = f"{self.weight_decay}, {self.center_eps}"
            raise ValueError(f"svdd.weight_decay and svdd.center_eps must be >= 0, got {got}")

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SVDDConfig:
        """The preset ``name`` (``tiny``, ``default``, ``paper``) with ``overrides`` applied.

        :func:`sgd_jax.core.config.preset` of :data:`PRESETS`: an unknown name or field raises ValueError.
        """
        return core_config.preset(PRESETS, name, **overrides)


PRESETS: dict[str, SVDDConfig] = {
    "tiny": SVDDConfig(
        hidden=(64, 64, 32), rep_dim=16, batch_size=256, learning_rate=1e-3, iterations=600, iterations_per_chunk=200
    ),
    "default": SVDDConfig(learning_rate=3e-4, iterations=4000, iterations_per_chunk=1000),
    "paper": SVDDConfig(),
}


class SVDDNet(nn.Module):
    """f_psi: ``[..., *obs_shape] -> [..., rep_dim]``, bias-free, ReLU (the classifier's trunk shape + a linear map)."""

    rep_dim: int = 32
    conv: bool = False
    hidden: tuple[int, ...] = (200, 200, 128)
    conv_fc: int = 256
    space_to_depth: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        if self.conv:
            x, init = ConvTorso(self.conv_fc, self.space_to_depth)(obs), nn.initializers.xavier_uniform()
        else:
            x, init = MLPTorso(self.hidden)(obs), normalized_gaussian()
        return nn.Dense(self.rep_dim, use_bias=False, kernel_init=init)(x)


def make_network(cfg: SVDDConfig, obs_shape: Sequence[int]) -> SVDDNet:
    """f_psi for per-step observations of shape ``obs_shape``."""
    conv = is_image(obs_shape, cfg.network)
    s2d = uses_space_to_depth(cfg.space_to_depth)
    return SVDDNet(cfg.rep_dim, conv=conv, hidden=cfg.hidden, conv_fc=cfg.conv_fc, space_to_depth=s2d)


@struct.dataclass
class SVDDModel:
    """What scoring needs (the ``"svdd"`` entry of the shaped rewards' ``reward_params``).

    Attributes:
      params: f_psi's flax variables. center: c ``[rep_dim]``. mean, std: ``[*obs_shape]`` input standardisation
        (0 and 1 when ``standardize`` is off).
    """

    params: Any
    center: jax.Array
    mean: jax.Array
    std: jax.Array


def score(model: SVDDModel, network: SVDDNet, obs: jax.Array) -> jax.Array:
    """u_psi(s) = ``||f_psi(s) - c||^2``: ``[..., *obs_shape] -> [...]`` (pure, jittable)."""
    f = network.apply(model.params, (obs - model.mean) / model.std)
    return jnp.sum(jnp.square(f - model.center), axis=-1)


def _inputs(states: jax.Array, obs_fn: ObsTransform | None) -> jax.Array:
    """f_psi's inputs of stored ``states`` ``[..., *stored_shape]``: ``obs_fn`` of them, or themselves."""
    return states if obs_fn is None else obs_fn(states)


def _per_pass(eval_batch: int, obs_fn: ObsTransform | None) -> int:
    return eval_batch if obs_fn is None else min(eval_batch, obs_fn.rows_per_pass)


def score_all(
    model: SVDDModel, network: SVDDNet, states: jax.Array, eval_batch: int, obs_fn: ObsTransform | None = None
) -> jax.Array:
    """Scores ``[S]`` of ``states`` ``[S, *stored_shape]`` (rendered by ``obs_fn`` where given), ``eval_batch``
    states per forward pass (at most ``obs_fn.rows_per_pass``)."""
    batch = min(_per_pass(eval_batch, obs_fn), states.shape[0])
    return jax.lax.map(lambda s: score(model, network, _inputs(s, obs_fn)), states, batch_size=batch)


def center_from_outputs(outputs: jax.Array, eps: float) -> jax.Array:
    """c: the mean of ``outputs`` ``[S, m]``; components with ``|c_i| < eps`` set to ``-eps`` (negative) or ``+eps``."""
    c = jnp.mean(outputs, axis=0)
    return jnp.where(jnp.abs(c) < eps, jnp.where(c < 0, -eps, eps), c).astype(jnp.float32)


def svdd_loss(params: Any, model: SVDDModel, network: SVDDNet, obs: jax.Array) -> jax.Array:
    """``mean ||f_psi(s) - c||^2`` over ``obs`` ``[B, *obs_shape]`` (weight decay is in the optimiser)."""
    return jnp.mean(score(model.replace(params=params), network, obs))


@struct.dataclass
class SVDDState:
    """A Deep SVDD run (a pytree, checkpointed by the loop).

    Attributes:
      step: int32 ``[]``. model: :class:`SVDDModel`. opt_state: Adam's state over ``model.params``.
      key: uint32 ``[2]``. delta: float32 ``[]``, the ``quantile`` of the training states' scores.
    """

    step: jax.Array
    model: SVDDModel
    opt_state: Any
    key: jax.Array
    delta: jax.Array


def make_optimizer(cfg: SVDDConfig) -> optax.GradientTransformation:
    """Adam with L2 weight decay added to the gradients (PyTorch semantics)."""
    return l2_adam(cfg.learning_rate, cfg.weight_decay)


def prepare_states(
    tset: tj.TrajectorySet, cfg: SVDDConfig | None = None, obs_fn: ObsTransform | None = None
) -> jax.Array:
    """The set's states ``[S, *stored_shape]`` on device (validated: non-empty, finite, and with ``cfg``, taken by its
    network, rendered by ``obs_fn`` where given: :func:`sgd_jax.subgoals.networks.is_image`)."""
    if tset.num_trajectories == 0 or tset.total_steps == 0:
        raise ValueError("empty trajectory set: no states to fit the one-class model to")
    obs = np.asarray(tset.fields["obs"])
    if obs_fn is not None and tuple(obs.shape[1:]) != obs_fn.stored_shape:
        raise ValueError(
            f"the set's observations are {tuple(obs.shape[1:])}, {obs_fn.kind} renders {obs_fn.stored_shape}"
        )
    if cfg is not None:
        is_image(obs.shape[1:] if obs_fn is None else obs_fn.shape, cfg.network)
        if cfg.standardize and obs_fn is not None:
            raise ValueError("svdd.standardize takes the stored observations as they are; not with --obs pixels")
    if obs.dtype.kind == "f" and not np.isfinite(obs).all():
        row = int(np.argmin(np.isfinite(obs.reshape(obs.shape[0], -1)).all(axis=1)))
        raise ValueError(f"non-finite (NaN or inf) state at row {row} of the set's concatenated obs")
    return jnp.asarray(obs)


def init_state(
    key: jax.Array,
    states: jax.Array,
    *,
    network: SVDDNet,
    optimizer: optax.GradientTransformation,
    cfg: SVDDConfig,
    obs_fn: ObsTransform | None = None,
) -> SVDDState:
    """Initial f_psi; c from its outputs on all ``states`` ``[S, *stored_shape]`` (rendered by ``obs_fn`` where
    given); delta at initialisation."""
    k_params, k_run = jax.random.split(raw_key(key))
    obs_shape = states.shape[1:] if obs_fn is None else obs_fn.shape
    if cfg.standardize and obs_fn is None:
        mean = jnp.mean(states, axis=0)
        std = jnp.std(states, axis=0)
        std = jnp.where(std > 1e-6, std, 1.0)
    else:
        mean, std = jnp.zeros(obs_shape, jnp.float32), jnp.ones(obs_shape, jnp.float32)
    params = network.init(k_params, _inputs(states[:1], obs_fn))
    model = SVDDModel(params=params, center=jnp.zeros((cfg.rep_dim,), jnp.float32), mean=mean, std=std)
    outputs = jax.lax.map(
        lambda s: network.apply(params, (_inputs(s, obs_fn) - mean) / std),
        states,
        batch_size=min(_per_pass(cfg.eval_batch, obs_fn), states.shape[0]),
    )
    model = model.replace(center=center_from_outputs(outputs, cfg.center_eps))
    delta = jnp.quantile(score_all(model, network, states, cfg.eval_batch, obs_fn), cfg.quantile)
    return SVDDState(
        step=jnp.int32(0), model=model, opt_state=optimizer.init(params), key=k_run, delta=delta.astype(jnp.float32)
    )


def _sgd_step(
    state: SVDDState,
    states: jax.Array,
    network: SVDDNet,
    optimizer: optax.GradientTransformation,
    cfg: SVDDConfig,
    obs_fn: ObsTransform | None = None,
) -> tuple[SVDDState, jax.Array]:
    key, k_batch = jax.random.split(state.key)
    idx = jax.random.randint(k_batch, (cfg.batch_size,), 0, states.shape[0])
    batch = _inputs(states[idx], obs_fn)
    loss, grads = jax.value_and_grad(svdd_loss)(state.model.params, state.model, network, batch)
    updates, opt_state = optimizer.update(grads, state.opt_state, state.model.params)
    model = state.model.replace(params=optax.apply_updates(state.model.params, updates))
    return state.replace(step=state.step + 1, model=model, opt_state=opt_state, key=key), loss


def _finish_chunk(
    state: SVDDState,
    losses: jax.Array,
    states: jax.Array,
    *,
    network: SVDDNet,
    cfg: SVDDConfig,
    obs_fn: ObsTransform | None = None,
) -> tuple[SVDDState, dict[str, jax.Array]]:
    """delta recomputed over all ``states``; the chunk's metrics (``loss`` ``[K]``, ``delta``, ``score_mean``)."""
    scores = score_all(state.model, network, states, cfg.eval_batch, obs_fn)
    delta = jnp.quantile(scores, cfg.quantile).astype(jnp.float32)
    return state.replace(delta=delta), {"loss": losses, "delta": delta, "score_mean": jnp.mean(scores)}


def train_chunk(
    state: SVDDState,
    states: jax.Array,
    *,
    network: SVDDNet,
    optimizer: optax.GradientTransformation,
    cfg: SVDDConfig,
    obs_fn: ObsTransform | None = None,
) -> tuple[SVDDState, dict[str, jax.Array]]:
    """``iterations_per_chunk`` SGD iterations (``lax.scan``), then delta recomputed over all ``states``."""

    def body(carry: SVDDState, _: None) -> tuple[SVDDState, jax.Array]:
        return _sgd_step(carry, states, network, optimizer, cfg, obs_fn)

    state, losses = jax.lax.scan(body, state, None, length=cfg.iterations_per_chunk)
    return _finish_chunk(state, losses, states, network=network, cfg=cfg, obs_fn=obs_fn)


def make_learner(states: jax.Array, cfg: SVDDConfig, obs_fn: ObsTransform | None = None) -> loop.Learner:
    """The Deep SVDD learner for the one training loop (:func:`sgd_jax.loop.run`); ``states`` ``[S, *stored_shape]``,
    f_psi's inputs ``obs_fn(states)`` where ``obs_fn`` is given."""
    network = make_network(cfg, states.shape[1:] if obs_fn is None else obs_fn.shape)
    optimizer = make_optimizer(cfg)
    fixed = {"network": network, "cfg": cfg, "obs_fn": obs_fn}
    init_jit = jax.jit(functools.partial(init_state, optimizer=optimizer, **fixed))
    if uses_host_loop(cfg.host_loop, network.conv):  # (see SVDDConfig.host_loop)
        step_jit = jax.jit(functools.partial(_sgd_step, optimizer=optimizer, **fixed))
        finish_jit = jax.jit(functools.partial(_finish_chunk, **fixed))
        steps = host_loop_chunk(step_jit, cfg.iterations_per_chunk)

        def chunk_jit(state: SVDDState, states: jax.Array) -> tuple[SVDDState, dict[str, jax.Array]]:
            state, losses = steps(state, states)
            return finish_jit(state, losses, states)
    else:
        chunk_jit = jax.jit(functools.partial(train_chunk, optimizer=optimizer, **fixed))

    def init(key: jax.Array) -> SVDDState:
        return init_jit(key, states)

    def chunk(state: SVDDState) -> tuple[SVDDState, dict[str, jax.Array]]:
        return chunk_jit(state, states)

    return loop.Learner(
        name="svdd", init=init, chunk=chunk, units_per_chunk=cfg.iterations_per_chunk, unit_name="iterations"
    )


def fit(
    states: jax.Array,
    cfg: SVDDConfig,
    *,
    run_dir: str | Path,
    resume: bool = False,
    seed: int = 0,
    progress: bool = True,
    obs_fn: ObsTransform | None = None,
) -> SVDDState:
    """Fits u_psi to ``states`` ``[S, *stored_shape]`` (:func:`prepare_states`; rendered by ``obs_fn`` where given)
    through :func:`sgd_jax.loop.run`.

    The one Deep SVDD training path: ``run_dir`` is a run directory of its own (``config.json`` holds the config,
    the number of states, the seed and, with ``obs_fn``, what it renders).
    """
    config = {"svdd": dataclasses.asdict(cfg), "num_states": int(states.shape[0]), "seed": seed}
    if obs_fn is not None:
        config["obs"] = obs_fn.describe()
    result = loop.run(
        make_learner(states, cfg, obs_fn),
        run_dir=run_dir,
        total_units=cfg.iterations,
        config=config,
        config_defaults={"svdd.space_to_depth": None},  # added since: a run recorded before it resumes
        resume=resume,
        seed=seed,
        progress=progress,
    )
    return result.state


def train(
    tset: tj.TrajectorySet,
    cfg: SVDDConfig,
    *,
    run_dir: str | Path,
    resume: bool = False,
    seed: int = 0,
    progress: bool = True,
    obs_fn: ObsTransform | None = None,
) -> SVDDState:
    """Fits u_psi to ``tset``'s states: :func:`fit` of :func:`prepare_states` (a run directory of its own)."""
    states = prepare_states(tset, cfg, obs_fn)
    return fit(states, cfg, run_dir=run_dir, resume=resume, seed=seed, progress=progress, obs_fn=obs_fn)
