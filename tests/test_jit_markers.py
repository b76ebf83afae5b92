"""The suite's jit markers (tests/conftest.py): what each test runs under."""

import jax
import pytest


def _state():
    return jax.config.jax_disable_jit, jax.config.read("jax_disable_most_optimizations")


def test_an_unmarked_test_runs_eagerly_unoptimised():
    assert _state() == (True, True)


@pytest.mark.jit
def test_a_jit_test_compiles_as_shipped():
    assert _state() == (False, False)
    assert jax.jit(lambda x: x + 1)(1) == 2


@pytest.mark.jit(optimized=False)
def test_an_unoptimised_jit_test_compiles_without_the_passes():
    assert _state() == (False, True)
    assert jax.jit(lambda x: x * 2)(3) == 6
