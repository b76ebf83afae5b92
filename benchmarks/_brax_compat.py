"""SHIM (benchmarks only): brax 0.14.2's training agents call `jax.device_put_replicated`, which jax removed.

brax issue 671: `brax.training.agents.{ppo,sac,apg}.train` and `brax.training.pmap.bcast_local_devices` call
`jax.device_put_replicated(x, devices)`; current jax raises AttributeError. The fix is on brax's main branch but
unreleased. `install()` defines the missing function with `jax.device_put` and a `NamedSharding` (one copy of each
leaf per device, stacked on a new leading axis, as the removed function did), only if jax lacks it.

Used by `benchmarks/train_throughput.py` to run brax PPO as the reference; nothing in `sgd_jax` imports it.
`tests/test_train_cli.py::test_brax_shim_still_needed` fails the day brax releases the fix: then delete this file.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def device_put_replicated(x: Any, devices: Sequence[jax.Device]) -> Any:
    """Each leaf of `x` stacked `len(devices)` times on a new leading axis, one slice per device."""
    devices = list(devices)
    sharding = NamedSharding(Mesh(np.array(devices), ("replica",)), PartitionSpec("replica"))

    def put(leaf: Any) -> jax.Array:
        leaf = jnp.asarray(leaf)
        return jax.device_put(jnp.broadcast_to(leaf[None], (len(devices),) + leaf.shape), sharding)

    return jax.tree.map(put, x)


def install() -> bool:
    """Defines `jax.device_put_replicated` if jax lacks it; returns whether it did."""
    if hasattr(jax, "device_put_replicated"):
        return False
    jax.device_put_replicated = device_put_replicated
    return True
