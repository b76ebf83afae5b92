"""Test configuration: the whole suite runs with jit disabled, as the project asks.

A test that needs jit (long rollouts, training, jitted-vs-unjitted agreement) marks itself ``@pytest.mark.jit``; the
autouse fixture below then re-enables jit for that test only, and such a test runs its long unjitted parts (a whole
env step) inside ``_eager.eager()``. ``@pytest.mark.jit(optimized=False)`` also turns XLA's optimisation passes off
(``jax_disable_most_optimizations``), for a test of what a few steps of a large program do rather than of the
program as shipped: on a 2-core CPU a test took 15-60% less (the tiny Ant CLI run's chunk compiled in 23 s against
57 s, the three-figure point_mass test ran 111 s against 170 s); a test whose jitted code then runs long can take
more (the ball_maze wall-crossing rollout, 8 -> 23 s), so the mark is kept where it measured faster. The flag is not
in jit's cache key, so a jitted function keeps the executable of its first compile. Every other test runs inside
``eager()`` as a whole (jit off, primitives compiled without XLA's optimisation passes: see ``tests/_eager.py``).

Jitted programs that took over a second to compile are kept in a persistent compilation cache shared by the run's
processes (both `pytest -n 2` workers; removed when the run ends): the suite compiles many programs twice (a run
and its resumption, a figure and its rerun, the same tiny training in several files), and a cached executable is
the same binary, so nothing a test sees changes. ``SGD_JAX_TEST_XLA_CACHE=0`` turns it off.
"""

import os
import shutil
import tempfile
from pathlib import Path

import jax
import pytest
from _eager import eager, unoptimized, xla_flags_with

# XLA's CPU code generator with its older, direct LLVM emitters instead of the MLIR fusion emitters, set before
# the backend starts (it reads XLA_FLAGS then), so the test processes and every subprocess they start inherit it:
# the same programs, compiled in less time on a 2-core CPU (an unjitted ant reset, ~1,200 primitives: 99 -> 56 s; a
# jitted vmapped ant step 19 -> 16 s), the same results to float rounding. ``SGD_JAX_TEST_FUSION_EMITTERS=1`` keeps
# XLA's default.
_FLAG = "--xla_cpu_use_fusion_emitters=false"
if os.environ.get("SGD_JAX_TEST_FUSION_EMITTERS", "0") != "1" and "xla_cpu_use_fusion_emitters" not in os.environ.get(
    "XLA_FLAGS", ""
):
    os.environ["XLA_FLAGS"] = xla_flags_with(_FLAG)

jax.config.update("jax_disable_jit", True)


def _xla_cache_dir() -> Path | None:
    if os.environ.get("SGD_JAX_TEST_XLA_CACHE", "1") == "0":
        return None
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid{os.getpid()}"  # one per run, shared by its workers
    return Path(tempfile.gettempdir()) / f"sgd-jax-tests-xla-{run}"


_XLA_CACHE = _xla_cache_dir()
if _XLA_CACHE is not None:
    jax.config.update("jax_compilation_cache_dir", str(_XLA_CACHE))


def pytest_sessionfinish(session):
    if _XLA_CACHE is not None and "PYTEST_XDIST_WORKER" not in os.environ:  # the controller, or a plain run
        shutil.rmtree(_XLA_CACHE, ignore_errors=True)


@pytest.fixture(autouse=True)
def _jit_for_marked_tests(request):
    marker = request.node.get_closest_marker("jit")
    if marker is not None:
        if marker.kwargs.get("optimized", True):
            with jax.disable_jit(False):
                yield
        else:  # a test of what a program does, not of how XLA compiles it: compiled without the optimisation passes
            with unoptimized(disable_jit=False):
                yield
    else:
        with eager():
            yield
