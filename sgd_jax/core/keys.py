"""PRNG key helpers."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np


def raw_key(key: jax.Array) -> jax.Array:
    """A raw uint32 ``[2]`` key from a raw or typed key (raw keys checkpoint as plain arrays)."""
    key = jnp.asarray(key)
    return jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key


#: Seeds are whole numbers in [0, MAX_SEED]: `jax.random.PRNGKey` keeps only a seed's low 32 bits without x64 (so
#: 2**32 and 0 would give the same key), and NumPy's generators refuse negative seeds.
MAX_SEED = 2**32 - 1


def check_seed(seed: int, name: str = "seed") -> int:
    """`seed` if it is a whole number in [0, MAX_SEED], else ValueError naming `name`."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"{name} must be a whole number in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)
