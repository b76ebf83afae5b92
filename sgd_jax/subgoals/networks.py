"""The bias-free networks of the package: the torsos, pi_phi (:class:`SubgoalNet`) and its batched forward pass.

Both the classifier pi_phi and Deep SVDD's f_psi (:mod:`sgd_jax.subgoals.svdd`) build on :class:`MLPTorso` (states)
or :class:`ConvTorso` (images). Both are bias-free (Deep SVDD needs it) with the authors' inits, except pi_phi's MLP
with ``SubgoalConfig.bias`` (a bias-free ReLU MLP's argmax is constant along rays from the origin, see the config;
the biases are ``MLPTorso_0/Dense_i/bias``, zero-initialised); :func:`standardize` is the optional input
standardisation (``SubgoalConfig.standardize``); A2C's conv torso
(:mod:`sgd_jax.agents.a2c.networks`: biases, orthogonal init) differs on purpose. The flax module and parameter names
(``MLPTorso_0/Dense_0``, ``ConvTorso_0/Conv_0``, ``Dense_0``, ...) are what saved models hold: keep them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from sgd_jax.core.conv import (
    A3C_CONV_LAYERS,
    conv_stack,
    space_to_depth_applies,
    space_to_depth_conv,
    uses_space_to_depth,
)
from sgd_jax.data.observations import ObsTransform
from sgd_jax.subgoals.config import SubgoalConfig

__all__ = [
    "ConvTorso",
    "MLPTorso",
    "CONV_LAYERS",
    "SubgoalNet",
    "conv_min_size",
    "is_image",
    "make_network",
    "normalized_gaussian",
    "predict_logits",
    "space_to_depth_applies",
    "space_to_depth_conv",
    "standardize",
    "uses_space_to_depth",
]


def normalized_gaussian(gain: float = math.sqrt(2.0)) -> Callable[..., jax.Array]:
    """Kernel init ``[in, out]``: Gaussian with each output unit's incoming weights rescaled to l2 norm ``gain``.

    The authors' MLP init (PyTorch rows of ``[out, in]`` normalised, times the ReLU gain ``sqrt(2)``).
    """

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        w = jax.random.normal(key, shape, dtype)
        return w * (gain / jnp.sqrt(jnp.sum(w * w, axis=0, keepdims=True)))

    return init


class MLPTorso(nn.Module):
    """ReLU MLP ``[..., obs_dim] -> [..., hidden[-1]]`` (the authors' ``in -> 200 -> 200 -> 128``), bias-free unless
    ``bias`` (zero-initialised biases on every layer)."""

    hidden: tuple[int, ...] = (200, 200, 128)
    bias: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for width in self.hidden:
            x = nn.relu(nn.Dense(width, use_bias=self.bias, kernel_init=normalized_gaussian())(x))
        return x


#: The conv torso's layers: (features, kernel size, stride), "VALID" padding.
CONV_LAYERS: tuple[tuple[int, int, int], ...] = A3C_CONV_LAYERS


def conv_min_size(layers: Sequence[tuple[int, int, int]] = CONV_LAYERS) -> int:
    """The smallest image height (and width) the conv torso maps to at least one pixel: 20 for 8x8/4 then 4x4/2."""
    size = 1
    for _, kernel, stride in reversed(layers):
        size = (size - 1) * stride + kernel
    return size


class ConvTorso(nn.Module):
    """Bias-free A3C torso ``[..., H, W, C] -> [..., fc]``: conv 16 8x8/4, conv 32 4x4/2, fc, ReLUs, Xavier init.

    Images are pixel values in [0, 255], of any dtype, scaled by 1/255 whatever their dtype: the env's uint8 frames
    and the trajectory set's float32 copies of them (the format stores obs as float32, unscaled) are the same input.
    ``space_to_depth``: run each strided convolution whose stride divides its kernel and its input's sides (both
    layers at 84 x 84) as :func:`sgd_jax.core.conv.space_to_depth_conv`: the same parameters (names, shapes, init)
    and the same function, summed in another order; a choice of speed, not of model.
    """

    fc: int = 256
    space_to_depth: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = x.astype(jnp.float32) / 255.0
        lead = x.shape[:-3]
        x = x.reshape((-1, *x.shape[-3:]))
        init = nn.initializers.xavier_uniform()
        x = conv_stack(x, CONV_LAYERS, kernel_init=init, use_bias=False, space_to_depth=self.space_to_depth)
        x = nn.relu(nn.Dense(self.fc, use_bias=False, kernel_init=init)(x.reshape((x.shape[0], -1))))
        return x.reshape((*lead, self.fc))


class SubgoalNet(nn.Module):
    """pi_phi: states ``[..., *obs_shape]`` -> (logits ``[..., n_goals]``, features ``[..., d]``).

    ``features`` is the last hidden layer (CASL's X); ``logits`` a bias-free linear map of it.
    """

    n_goals: int
    conv: bool = False
    hidden: tuple[int, ...] = (200, 200, 128)
    conv_fc: int = 256
    bias: bool = False
    space_to_depth: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
        if self.conv:
            features = ConvTorso(self.conv_fc, self.space_to_depth)(obs)
            init = nn.initializers.xavier_uniform()
        else:
            features = MLPTorso(self.hidden, self.bias)(obs)
            init = normalized_gaussian()
        logits = nn.Dense(self.n_goals, use_bias=False, kernel_init=init)(features)
        return logits, features


def is_image(obs_shape: Sequence[int], network: str = "auto") -> bool:
    """Whether ``obs_shape`` (per-step) takes the conv net under ``network``; raises ValueError if neither fits, or
    the images are smaller than the conv torso takes (:func:`conv_min_size`)."""
    rank = len(obs_shape)
    conv = network == "conv" or (network == "auto" and rank == 3)
    if (conv and rank != 3) or (not conv and rank != 1):
        raise ValueError(
            f"observations of per-step shape {tuple(obs_shape)} do not fit network={network!r} "
            "(the MLP takes [obs_dim] states, the conv net [H, W, C] images)"
        )
    least = conv_min_size()
    if conv and min(obs_shape[:2]) < least:
        layers = ", then ".join(f"{k}x{k} stride {s}" for _, k, s in CONV_LAYERS)
        raise ValueError(
            f"images of per-step shape {tuple(obs_shape)} are smaller than the conv torso takes ({layers}, no "
            f"padding: at least {least}x{least} pixels)"
        )
    if min(obs_shape, default=0) < 1:
        raise ValueError(f"observations of per-step shape {tuple(obs_shape)} are empty")
    return conv


def make_network(cfg: SubgoalConfig, obs_shape: Sequence[int]) -> SubgoalNet:
    """The classifier for per-step observations of shape ``obs_shape`` (biases only on the MLP, with ``cfg.bias``)."""
    conv = is_image(obs_shape, cfg.network)
    return SubgoalNet(
        cfg.n_goals,
        conv=conv,
        hidden=cfg.hidden,
        conv_fc=cfg.conv_fc,
        bias=cfg.bias and not conv,
        space_to_depth=uses_space_to_depth(cfg.space_to_depth),
    )


def standardize(obs: jax.Array, mean: jax.Array | None, std: jax.Array | None) -> jax.Array:
    """The classifier's input: ``(obs - mean) / std`` (``[..., *obs_shape]``, float32), or ``obs`` unchanged when the
    statistics are None (a model trained without ``standardize``, or saved before it existed)."""
    if mean is None or std is None:
        return obs
    return (jnp.asarray(obs, jnp.float32) - mean) / std


def predict_logits(
    params: Any, network: SubgoalNet, obs: jax.Array, eval_batch: int = 32, obs_fn: ObsTransform | None = None
) -> jax.Array:
    """Logits ``[N, T, n_g]`` of ``obs`` ``[N, T, *obs_shape]``, ``eval_batch`` trajectories per forward pass.

    With ``obs_fn`` (:class:`sgd_jax.data.observations.ObsTransform`), ``obs`` is ``[N, T, *stored_shape]`` and
    pi_phi sees ``obs_fn(obs)``, rendered ``obs_fn.frames_per_pass`` steps at a time (padding included), whatever
    the trajectories' lengths.
    """
    if obs_fn is None:
        return jax.lax.map(lambda o: network.apply(params, o)[0], obs, batch_size=min(eval_batch, obs.shape[0]))
    n, t = obs.shape[:2]
    flat = obs.reshape((n * t, *obs.shape[2:]))
    logits = jax.lax.map(
        lambda o: network.apply(params, obs_fn(o))[0], flat, batch_size=min(obs_fn.rows_per_pass, n * t)
    )
    return logits.reshape((n, t, -1))
