"""Actor-critic networks for A2C: MLP or A3C-conv torsos, bounded Gaussian or categorical policies (flax linen).

>>> net = make_network(NetworkConfig(), obs_shape=(29,), action_size=8, num_actions=None)
>>> params = net.init(key, jnp.zeros((29,)))
>>> out = net.apply(params, obs)          # obs [..., 29] -> NetworkOutput(dist [...], value [...])
>>> env_action, raw = out.dist.sample(key)

Policies are flax.struct dataclasses with pure methods, so code that samples, scores or takes the mode never asks
which kind it holds:

* `TanhGaussian`: a diagonal Gaussian over a raw action `u`, squashed to the action range [-1, 1] by `tanh`; its
  log-probability includes the change of variables, `log N(u) - sum log(1 - tanh(u)^2)`.
* `ClippedGaussian`: a diagonal Gaussian whose sample is clipped to [-1, 1] before the env sees it; scored on the
  unclipped sample (the usual "clipped" policy of A2C/PPO implementations).
* `Categorical`: logits over `num_actions` discrete actions (ball_maze: 5), int32 actions.

Every policy stores the *raw* sample (`u`, or the int action) for the loss, and the env action beside it.
The state-independent log standard deviation of the Gaussians is a learned parameter (`log_std`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from sgd_jax.core.conv import A3C_CONV_LAYERS, conv_stack, uses_space_to_depth

TORSOS = ("auto", "mlp", "conv")
SQUASHES = ("tanh", "clip")
ACTIVATIONS = {"tanh": nn.tanh, "relu": nn.relu, "swish": nn.swish, "elu": nn.elu}
LOG_STD_RANGE = (-5.0, 2.0)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """The actor-critic's architecture."""

    torso: str = "auto"
    """"mlp" (state observations), "conv" (the A3C torso for uint8 [84, 84, 3] pixels: conv 16 8x8 stride 4,
    conv 32 4x4 stride 2, fc 256, shared by the policy and value heads) or "auto" (conv for images, else mlp)."""
    policy_hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the policy MLP (mlp torso)."""
    value_hidden_sizes: tuple[int, ...] = (64, 64)
    """Hidden widths of the value MLP (mlp torso; the policy and value MLPs share nothing)."""
    activation: str = "tanh"
    """Activation of the MLP hidden layers: tanh, relu, swish or elu (the conv torso always uses relu)."""
    squash: str = "tanh"
    """How a continuous action is bounded to [-1, 1]: "tanh" (squashed, exact log-prob) or "clip"."""
    init_log_std: float = -1.0
    """Initial log standard deviation of the Gaussian policy (state-independent, learned)."""
    space_to_depth: bool | None = None
    """Run the conv torso's strided convolutions as stride-1 convolutions of pixel blocks
    (`sgd_jax.core.conv.space_to_depth_conv`): the same parameters and the same function, summed in another order, so
    a policy saved with either setting loads and acts under the other. None: on every backend but the CPU (where it is
    slower; `sgd_jax.core.conv.uses_space_to_depth`)."""

    def validate(self, prefix: str = "network") -> None:
        """Raises ValueError naming the field (`network.FIELD`) of an impossible setting."""
        if self.torso not in TORSOS:
            raise ValueError(f"{prefix}.torso must be one of {TORSOS}, got {self.torso!r}")
        if self.squash not in SQUASHES:
            raise ValueError(f"{prefix}.squash must be one of {SQUASHES}, got {self.squash!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"{prefix}.activation must be one of {tuple(ACTIVATIONS)}, got {self.activation!r}")
        for name in ("policy_hidden_sizes", "value_hidden_sizes"):
            sizes = getattr(self, name)
            if not sizes or any(int(s) <= 0 for s in sizes):
                raise ValueError(f"{prefix}.{name} must be a non-empty list of positive widths, got {sizes}")
        lo, hi = LOG_STD_RANGE
        if not lo <= self.init_log_std <= hi:
            raise ValueError(f"{prefix}.init_log_std must be in [{lo}, {hi}], got {self.init_log_std}")


# --------------------------------------------------------------------------------------------------------------
# Policies (distributions): pure methods, leading batch dims `[...]` anywhere.


@struct.dataclass
class Categorical:
    """A categorical policy over `num_actions` actions. logits `[..., num_actions]`; actions int32 `[...]`."""

    logits: jax.Array

    def sample(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Returns (env action, raw action), both int32 `[...]` (the same array)."""
        action = jax.random.categorical(key, self.logits).astype(jnp.int32)
        return action, action

    def mode(self) -> jax.Array:
        """The most likely action, int32 `[...]`."""
        return jnp.argmax(self.logits, axis=-1).astype(jnp.int32)

    def log_prob(self, raw_action: jax.Array) -> jax.Array:
        """log pi(a | s) `[...]` of int actions `[...]`."""
        logp = jax.nn.log_softmax(self.logits)
        return jnp.take_along_axis(logp, raw_action[..., None].astype(jnp.int32), axis=-1)[..., 0]

    def entropy(self, key: jax.Array | None = None) -> jax.Array:
        """Exact entropy `[...]` (`key` unused)."""
        del key
        logp = jax.nn.log_softmax(self.logits)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def _gaussian_log_prob(mean: jax.Array, log_std: jax.Array, u: jax.Array) -> jax.Array:
    z = (u - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * jnp.square(z) - log_std - _HALF_LOG_2PI, axis=-1)


def _gaussian_entropy(mean: jax.Array, log_std: jax.Array) -> jax.Array:
    return jnp.sum(jnp.broadcast_to(log_std + 0.5 + _HALF_LOG_2PI, mean.shape), axis=-1)


def _log_one_minus_tanh_sq(u: jax.Array) -> jax.Array:
    """log(1 - tanh(u)^2) without cancellation: 2 (log 2 - u - softplus(-2u))."""
    return 2.0 * (math.log(2.0) - u - jax.nn.softplus(-2.0 * u))


@struct.dataclass
class TanhGaussian:
    """Diagonal Gaussian over raw actions `u` `[..., A]`, env action `tanh(u)` in (-1, 1)."""

    mean: jax.Array
    log_std: jax.Array

    def sample(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Returns (env action tanh(u), raw u), both `[..., A]`."""
        u = self.mean + jnp.exp(self.log_std) * jax.random.normal(key, self.mean.shape, self.mean.dtype)
        return jnp.tanh(u), u

    def mode(self) -> jax.Array:
        """tanh(mean) `[..., A]` (the deterministic policy)."""
        return jnp.tanh(self.mean)

    def log_prob(self, raw_action: jax.Array) -> jax.Array:
        """log pi(tanh(u) | s) `[...]` of raw actions u `[..., A]`, with the tanh change of variables."""
        return _gaussian_log_prob(self.mean, self.log_std, raw_action) - jnp.sum(
            _log_one_minus_tanh_sq(raw_action), axis=-1
        )

    def entropy(self, key: jax.Array) -> jax.Array:
        """One-sample estimate `[...]`: H(u) + E[sum log(1 - tanh(u)^2)] (reparameterised, so it has gradients)."""
        _, u = self.sample(key)
        return _gaussian_entropy(self.mean, self.log_std) + jnp.sum(_log_one_minus_tanh_sq(u), axis=-1)


@struct.dataclass
class ClippedGaussian:
    """Diagonal Gaussian over raw actions `u` `[..., A]`, env action `clip(u, -1, 1)`."""

    mean: jax.Array
    log_std: jax.Array

    def sample(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """Returns (env action clip(u), raw u), both `[..., A]`."""
        u = self.mean + jnp.exp(self.log_std) * jax.random.normal(key, self.mean.shape, self.mean.dtype)
        return jnp.clip(u, -1.0, 1.0), u

    def mode(self) -> jax.Array:
        """clip(mean) `[..., A]`."""
        return jnp.clip(self.mean, -1.0, 1.0)

    def log_prob(self, raw_action: jax.Array) -> jax.Array:
        """log N(u; mean, std) `[...]` of the unclipped sample u `[..., A]`."""
        return _gaussian_log_prob(self.mean, self.log_std, raw_action)

    def entropy(self, key: jax.Array | None = None) -> jax.Array:
        """Exact Gaussian entropy `[...]` (`key` unused)."""
        del key
        return _gaussian_entropy(self.mean, self.log_std)


Policy = Categorical | TanhGaussian | ClippedGaussian


@struct.dataclass
class NetworkOutput:
    """What the actor-critic gives for observations with leading dims `[...]`."""

    dist: Policy
    """The policy pi(. | s), batched `[...]`."""
    value: jax.Array
    """The state value V(s) `[...]`."""


# --------------------------------------------------------------------------------------------------------------
# Modules


def _dense(features: int, scale: float) -> nn.Dense:
    return nn.Dense(features, kernel_init=nn.initializers.orthogonal(scale), bias_init=nn.initializers.zeros)


class MLP(nn.Module):
    """Hidden layers `[..., in] -> [..., sizes[-1]]` with orthogonal init (gain sqrt 2)."""

    sizes: Sequence[int]
    activation: str = "tanh"

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        act = ACTIVATIONS[self.activation]
        for size in self.sizes:
            x = act(_dense(int(size), math.sqrt(2.0))(x))
        return x


class A3CTorso(nn.Module):
    """The A3C torso: uint8 images `[..., 84, 84, 3]` -> features `[..., 256]`.

    conv 16 8x8 stride 4 -> conv 32 4x4 stride 2 -> fc 256, ReLU after each (VALID padding: 20x20x16, 9x9x32).
    Pixels are scaled to [0, 1] here, so no observation normaliser is applied to images.
    """

    space_to_depth: bool = False
    """Each conv whose stride divides its kernel and input sides (both at 84 x 84) as `BlockConv`: same parameters."""

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        lead = x.shape[:-3]
        x = x.reshape((-1,) + x.shape[-3:]).astype(jnp.float32) / 255.0
        init = nn.initializers.orthogonal(math.sqrt(2.0))
        x = conv_stack(x, A3C_CONV_LAYERS, kernel_init=init, use_bias=True, space_to_depth=self.space_to_depth)
        x = x.reshape(x.shape[0], -1)
        x = nn.relu(_dense(256, math.sqrt(2.0))(x))
        return x.reshape(lead + (256,))


class ActorCritic(nn.Module):
    """Policy and value: observations `[..., *obs_shape]` -> `NetworkOutput` with leading dims `[...]`.

    Attributes:
      config: the architecture.
      obs_ndim: 1 for state vectors `[obs_dim]`, 3 for images `[H, W, C]`.
      action_size: continuous action width A (ignored when `num_actions` is set).
      num_actions: number of discrete actions (categorical policy), or None for a Gaussian policy.
    """

    config: NetworkConfig
    obs_ndim: int
    action_size: int
    num_actions: int | None = None

    def _policy_head(self, features: jax.Array) -> Policy:
        if self.num_actions is not None:
            return Categorical(logits=_dense(self.num_actions, 0.01)(features))
        mean = _dense(self.action_size, 0.01)(features)
        log_std = self.param("log_std", nn.initializers.constant(self.config.init_log_std), (self.action_size,))
        log_std = jnp.broadcast_to(jnp.clip(log_std, *LOG_STD_RANGE), mean.shape)
        cls = TanhGaussian if self.config.squash == "tanh" else ClippedGaussian
        return cls(mean=mean, log_std=log_std)

    @nn.compact
    def __call__(self, obs: jax.Array) -> NetworkOutput:
        cfg = self.config
        if resolve_torso(cfg, self.obs_ndim) == "conv":
            features = A3CTorso(uses_space_to_depth(cfg.space_to_depth))(obs)
            policy_features, value_features = features, features
        else:
            policy_features = MLP(cfg.policy_hidden_sizes, cfg.activation, name="policy_mlp")(obs)
            value_features = MLP(cfg.value_hidden_sizes, cfg.activation, name="value_mlp")(obs)
        # The policy head first, then the value head: flax names them Dense_0 and Dense_1 in this order, and
        # `param_labels` (the value warm-up) reads the value's parameters by those names (VALUE_MODULES).
        dist = self._policy_head(policy_features)
        value = _dense(1, 1.0)(value_features)[..., 0]
        return NetworkOutput(dist=dist, value=value)


#: The top-level modules of `ActorCritic`'s parameters that only the value reads: the value MLP and the value head
#: (flax names the heads in creation order: the policy head `Dense_0`, the value head `Dense_1`).
VALUE_MODULES = ("value_mlp", "Dense_1")


def param_labels(params: Any) -> Any:
    """The tree of `params` (`{"params": {module: ...}}`, as `ActorCritic.init` returns) with each leaf labelled
    "value" (it only changes the value) or "policy" (everything else: the policy MLP and head, `log_std`, and the
    conv torso the two heads share)."""
    return {
        coll: {
            name: jax.tree.map(lambda _, n=name: "value" if n in VALUE_MODULES else "policy", sub)
            for name, sub in tree.items()
        }
        for coll, tree in params.items()
    }


def resolve_torso(cfg: NetworkConfig, obs_ndim: int) -> str:
    """The torso `cfg.torso` means for observations of `obs_ndim` dims ("auto": conv for images, else mlp)."""
    if cfg.torso == "auto":
        return "conv" if obs_ndim == 3 else "mlp"
    return cfg.torso


def make_network(
    cfg: NetworkConfig, *, obs_shape: tuple[int, ...], action_size: int, num_actions: int | None
) -> ActorCritic:
    """Builds the actor-critic for one observation `obs_shape` and raises ValueError naming the field if it can't.

    A pixel observation needs the conv torso; the conv torso needs `[84, 84, C]`-like images (any H, W >= 36).
    """
    cfg.validate()
    obs_ndim = len(obs_shape)
    if obs_ndim not in (1, 3):
        raise ValueError(f"observations must be vectors [obs_dim] or images [H, W, C], got shape {obs_shape}")
    torso = resolve_torso(cfg, obs_ndim)
    if obs_ndim == 3 and torso == "mlp":
        raise ValueError(
            f"network.torso='mlp' cannot take pixel observations of shape {obs_shape}: use 'conv' or 'auto'"
        )
    if obs_ndim == 1 and torso == "conv":
        raise ValueError(f"network.torso='conv' needs image observations [H, W, C], got shape {obs_shape}")
    if obs_ndim == 3 and min(obs_shape[:2]) < 36:
        raise ValueError(f"network.torso='conv' needs images of at least 36x36 pixels, got shape {obs_shape}")
    if num_actions is None and action_size <= 0:
        raise ValueError(f"a continuous-action task needs action_size > 0, got {action_size}")
    return ActorCritic(config=cfg, obs_ndim=obs_ndim, action_size=int(action_size), num_actions=num_actions)
