"""What every layer shares: atomic writes, the one reader of JSON and msgpack files (naming the path on failure),
JSON values, configs and presets, key helpers, `Transition`, the conv torsos' space-to-depth convolutions.

The bottom layer of sgd_jax: it imports no other sgd_jax package (checked by the import contracts in pyproject).
Its names are loaded on first use (PEP 562), so importing `sgd_jax.core.atomic` or `sgd_jax.core.config` (and with
them `sgd_jax.data`'s command line) does not import JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

_WHERE = {
    "atomic_write": "atomic",
    "atomic_write_bytes": "atomic",
    "atomic_write_text": "atomic",
    "A3C_CONV_LAYERS": "conv",
    "BlockConv": "conv",
    "conv_stack": "conv",
    "SAME_MODEL_FIELDS": "conv",
    "space_to_depth_applies": "conv",
    "space_to_depth_conv": "conv",
    "uses_space_to_depth": "conv",
    "InputFileError": "files",
    "read_json": "files",
    "read_msgpack": "files",
    "require_dir": "files",
    "PRESETS": "config",
    "from_fields": "config",
    "preset": "config",
    "replace_checked": "config",
    "jsonable": "jsonable",
    "raw_key": "keys",
    "RewardFactory": "types",
    "RewardFn": "types",
    "Transition": "types",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'sgd_jax.core' has no attribute {name!r}")
    return getattr(importlib.import_module(f"sgd_jax.core.{_WHERE[name]}"), name)
