"""Strided VALID convolutions in their space-to-depth form, shared by the conv torsos of the package (A2C's and V_hat's
`sgd_jax.agents.a2c.networks.A3CTorso`, the sub-goal classifier's and Deep SVDD's
`sgd_jax.subgoals.networks.ConvTorso`).

A ``k x k`` / stride ``s`` convolution whose stride divides its kernel and its input's sides is the stride-1
convolution of ``s x s`` pixel blocks by the same weights rearranged (:func:`space_to_depth_conv`): the same sums of
the same products in another order, so the same function of the same parameters. :class:`BlockConv` holds
``nn.Conv``'s parameters (names, shapes, inits) and runs that form, so a model saved by either loads in the other. On
a GPU a stride-1 convolution over ``s s C`` channels suits the convolution kernels better than a stride-4 one over 3
(an H200, the real pixel ball_maze set: a sub-goal iteration 0.865 -> 0.590 ms, ``benchmarks/README.md``); on the
CPU it is slower, hence :func:`uses_space_to_depth`'s default.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

__all__ = [
    "A3C_CONV_LAYERS",
    "SAME_MODEL_FIELDS",
    "BlockConv",
    "conv_stack",
    "space_to_depth_applies",
    "space_to_depth_conv",
    "uses_space_to_depth",
]

#: The A3C conv torso's layers, (features, kernel size, stride), "VALID" padding: conv 16 8x8/4, conv 32 4x4/2.
A3C_CONV_LAYERS: tuple[tuple[int, int, int], ...] = ((16, 8, 4), (32, 4, 2))

#: Config fields that choose how a model is computed, not the model (`space_to_depth` of `NetworkConfig`,
#: `SubgoalConfig`, `SVDDConfig`): a model saved under one value loads under another, and a pipeline stage's key
#: leaves them out of the configs it covers (stages built before they existed keep their keys).
SAME_MODEL_FIELDS = ("space_to_depth",)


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
    differs), so it is the same function of the same parameters. Needs :func:`space_to_depth_applies`.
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


class BlockConv(nn.Module):
    """A VALID ``kernel`` x ``kernel`` / ``stride`` convolution holding ``nn.Conv``'s parameters (``kernel``
    ``[k, k, C, F]`` and, with ``use_bias``, ``bias`` ``[F]``: same names, shapes and inits), run by
    :func:`space_to_depth_conv`."""

    features: int
    kernel: int
    stride: int
    kernel_init: Callable[..., jax.Array]
    use_bias: bool = False
    bias_init: Callable[..., jax.Array] = nn.initializers.zeros_init()

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        shape = (self.kernel, self.kernel, x.shape[-1], self.features)
        y = space_to_depth_conv(x, self.param("kernel", self.kernel_init, shape, jnp.float32), self.stride)
        if self.use_bias:
            y = y + self.param("bias", self.bias_init, (self.features,), jnp.float32)
        return y


def conv_stack(
    x: jax.Array,
    layers: Sequence[tuple[int, int, int]],
    *,
    kernel_init: Callable[..., jax.Array],
    use_bias: bool,
    space_to_depth: bool,
) -> jax.Array:
    """ReLU(conv) for each (features, kernel, stride) of `layers` on images `x` `[N, H, W, C]`, VALID, named `Conv_i`
    as flax names `nn.Conv` layers (call it inside a module's compact `__call__`: the layers are its submodules).
    With `space_to_depth`, each layer whose stride divides its kernel and its input's sides is a :class:`BlockConv`
    (the same parameters)."""
    for i, (features, k, s) in enumerate(layers):
        name = f"Conv_{i}"  # one name for both kinds: a saved model loads under either setting
        if space_to_depth and space_to_depth_applies(x.shape[1:3], k, s):
            conv = BlockConv(features, k, s, kernel_init, use_bias=use_bias, name=name)
        else:
            conv = nn.Conv(
                features, (k, k), strides=(s, s), padding="VALID", use_bias=use_bias, kernel_init=kernel_init,
                name=name,
            )  # fmt: skip
        x = nn.relu(conv(x))
    return x
