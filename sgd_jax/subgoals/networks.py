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
CONV_LAYERS: tuple[tuple[int, int, int], ...] = ((16, 8, 4), (32, 4, 2))


def conv_min_size(layers: Sequence[tuple[int, int, int]] = CONV_LAYERS) -> int:
    """The smallest image height (and width) the conv torso maps to at least one pixel: 20 for 8x8/4 then 4x4/2."""
    size = 1
    for _, kernel, stride in reversed(layers):
        size = (size - 1) * stride + kernel
    return size


def space_to_depth_applies(size: tuple[int, int], kernel: int, stride: int) -> bool:
    """Whether a ``kernel`` x ``kernel`` / ``stride`` VALID convolution of ``size`` (H, W) images can run as its
    space-to-depth form (:func:`space_to_depth_conv`): a stride above 1 dividing the kernel and both sides."""
    return stride > 1 and kernel % stride == 0 and all(d % stride == 0 for d in size)


def uses_space_to_depth(space_to_depth: bool | None) -> bool:
    """Whether the conv torsos run :func:`space_to_depth_conv`: ``space_to_depth``, or if None, on every backend but
    the CPU (an H200, the real pixel ball_maze set: 0.865 -> 0.590 ms a sub-goal iteration; the 2-core CPU: 3.9 ->
    5.2 s; ``benchmarks/README.md``)."""
    return jax.default_backend() != "cpu" if space_to_depth is None else bool(space_to_depth)


def space_to_depth_conv(x: jax.Array, kernel: jax.Array, stride: int) -> jax.Array:
    """The VALID convolution of ``x`` ``[N, H, W, C]`` by ``kernel`` ``[k, k, C, F]`` at ``stride`` s, computed as a
    stride-1 convolution of ``s x s`` pixel blocks: ``x`` as ``[N, H/s, W/s, s s C]`` by the same weights as
    ``[k/s, k/s, s s C, F]``.

    Every output is the same sum of the same products as the strided convolution's (only the summation order
    differs), so it is the same function of the same parameters; a stride-1 convolution over 48 input channels
    (conv 8x8/4 on RGB) suits a GPU's convolution kernels better than a stride-4 one over 3, the forward and
    gradient passes both. Needs :func:`space_to_depth_applies`.
    """
    n, h, w, c = x.shape
    k, f, s = kernel.shape[0], kernel.shape[3], stride
    if not space_to_depth_applies((h, w), k, s) or kernel.shape[:3] != (k, k, c):
        raise ValueError(f"space-to-depth needs a stride > 1 dividing the kernel {kernel.shape} and images {x.shape}")
    blocks = x.reshape(n, h // s, s, w // s, s, c).transpose(0, 1, 3, 2, 4, 5).reshape(n, h // s, w // s, s * s * c)
    weights = kernel.reshape(k // s, s, k // s, s, c, f).transpose(0, 2, 1, 3, 4, 5).reshape(k // s, k // s, -1, f)
    return jax.lax.conv_general_dilated(
        blocks, weights.astype(blocks.dtype), (1, 1), "VALID", dimension_numbers=("NHWC", "HWIO", "NHWC")
    )


class _BlockConv(nn.Module):
    """A bias-free VALID ``kernel`` x ``kernel`` / ``stride`` convolution holding ``nn.Conv``'s parameter (``kernel``
    ``[k, k, C, F]``, same name, shape and init), run by :func:`space_to_depth_conv`."""

    features: int
    kernel: int
    stride: int
    kernel_init: Callable[..., jax.Array]

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        shape = (self.kernel, self.kernel, x.shape[-1], self.features)
        return space_to_depth_conv(x, self.param("kernel", self.kernel_init, shape, jnp.float32), self.stride)


class ConvTorso(nn.Module):
    """Bias-free A3C torso ``[..., H, W, C] -> [..., fc]``: conv 16 8x8/4, conv 32 4x4/2, fc, ReLUs, Xavier init.

    Images are pixel values in [0, 255], of any dtype, scaled by 1/255 whatever their dtype: the env's uint8 frames
    and the trajectory set's float32 copies of them (the format stores obs as float32, unscaled) are the same input.
    ``space_to_depth``: run each strided convolution whose stride divides its kernel and its input's sides (both
    layers at 84 x 84) as :func:`space_to_depth_conv`: the same parameters (names, shapes, init) and the same
    function, summed in another order; a choice of speed, not of model.
    """

    fc: int = 256
    space_to_depth: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        x = x.astype(jnp.float32) / 255.0
        lead = x.shape[:-3]
        x = x.reshape((-1, *x.shape[-3:]))
        init = nn.initializers.xavier_uniform()
        for i, (features, k, s) in enumerate(CONV_LAYERS):
            name = f"Conv_{i}"  # as flax names them (both kinds: a layer of each must not take the same name)
            if self.space_to_depth and space_to_depth_applies(x.shape[1:3], k, s):
                conv = _BlockConv(features, k, s, init, name=name)
            else:
                conv = nn.Conv(
                    features, (k, k), strides=(s, s), padding="VALID", use_bias=False, kernel_init=init, name=name
                )
            x = nn.relu(conv(x))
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
