"""`eager()`: runs a block op by op (jit disabled), as the suite's unjitted tests do.

With jit disabled JAX still compiles every primitive it dispatches, once per shape and dtype (an unjitted Ant reset
compiles about 1,200 of them, most of its ~60 s on a 2-core CPU). Inside `eager()` those compile with XLA's
optimisation passes off (`jax_disable_most_optimizations`): a single primitive gains nothing from them. Whole
jitted programs (jit-marked tests) compile as the project ships them. The flag is not part of JAX's cache keys, so a
primitive first dispatched inside `eager()` keeps that executable when dispatched op by op elsewhere in the process.
"""

import contextlib
import os

import jax


@contextlib.contextmanager
def unoptimized(disable_jit: bool = False):
    """jit disabled or enabled (`disable_jit`), XLA's optimisation passes off (`jax_disable_most_optimizations`)."""
    previous = jax.config.read("jax_disable_most_optimizations")
    jax.config.update("jax_disable_most_optimizations", True)
    try:
        with jax.disable_jit(disable_jit):
            yield
    finally:
        jax.config.update("jax_disable_most_optimizations", previous)


def eager():
    return unoptimized(disable_jit=True)


def xla_flags_with(*flags: str) -> str:
    """`XLA_FLAGS` for a subprocess: this process's (the suite's own, `tests/conftest.py`) with `flags` added."""
    return " ".join(filter(None, (os.environ.get("XLA_FLAGS", ""), *flags)))
