"""Test configuration: the whole suite runs with jit disabled, as the project asks.

A test that needs jit (long rollouts, training, jitted-vs-unjitted agreement) marks itself ``@pytest.mark.jit``; the
autouse fixture below then re-enables jit for that test only, and such a test runs its long unjitted parts (a whole
env step) inside ``_eager.eager()``. Every other test runs inside ``eager()`` as a whole (jit off, primitives
compiled without XLA's optimisation passes: see ``tests/_eager.py``).
"""

import jax
import pytest
from _eager import eager

jax.config.update("jax_disable_jit", True)


@pytest.fixture(autouse=True)
def _jit_for_marked_tests(request):
    if request.node.get_closest_marker("jit") is not None:
        with jax.disable_jit(False):
            yield
    else:
        with eager():
            yield
