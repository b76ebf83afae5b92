"""Helpers the benchmark scripts share: device and package description, timing, JSON output."""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax

from sgd_jax.core.atomic import atomic_write_text

PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "brax", "flax", "optax", "orbax-checkpoint", "numpy")


def describe_device() -> dict[str, Any]:
    """The card (or CPU) JAX runs on, and the versions of the packages that matter."""
    dev = jax.devices()[0]
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "backend": jax.default_backend(),
        "device_kind": dev.device_kind,
        "device_count": jax.device_count(),
        "python": platform.python_version(),
        "versions": versions,
        "xla_flags": os.environ.get("XLA_FLAGS"),  # a run under other XLA flags says so
    }


def time_calls(fn: Callable[[Any], Any], arg: Any, repeats: int) -> dict[str, Any]:
    """Times `arg = fn(arg)` chains: the first call (compile + run), the second (a recompile shows here), then the
    median of `repeats` more. `fn` must return a pytree whose leaves can be blocked on."""
    t0 = time.perf_counter()
    arg = jax.block_until_ready(fn(arg))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    arg = jax.block_until_ready(fn(arg))
    second = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        arg = jax.block_until_ready(fn(arg))
        times.append(time.perf_counter() - t0)
    return {"first_call_s": first, "second_call_s": second, "median_s": statistics.median(times), "times_s": times}


def write_json(result: dict[str, Any], out: str | Path) -> Path:
    """Writes `result` as JSON through a temporary file renamed into place (a run killed mid-write leaves the
    previous file whole), and says so on stderr (never stdout: importing MJX may print there)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, json.dumps(result, indent=2) + "\n")
    print(f"wrote {out}", file=sys.stderr)
    return out


def device_tag() -> str:
    """The card's name as result files spell it (`NVIDIA_H100_80GB_HBM3`, `cpu`)."""
    return jax.devices()[0].device_kind.replace(" ", "_").replace("/", "_")


def default_out(name: str) -> Path:
    return Path(__file__).parent / "results" / f"{name}_{device_tag()}.json"


# -- compile counting -----------------------------------------------------------------------------------------------

#: jax's monitoring events of one compilation (named in `jax._src.dispatch`): tracing to a jaxpr, lowering to MLIR,
#: and XLA's backend compile. The last fires once per executable built (a persistent-cache hit included, briefly).
TRACE_EVENT = "/jax/core/compile/jaxpr_trace_duration"
LOWER_EVENT = "/jax/core/compile/jaxpr_to_mlir_module_duration"
BACKEND_COMPILE_EVENT = "/jax/core/compile/backend_compile_duration"
_COMPILE_EVENTS = {TRACE_EVENT: "traces", LOWER_EVENT: "lowerings", BACKEND_COMPILE_EVENT: "backend_compiles"}
_ACTIVE_LOGS: list[CompileLog] = []
_LISTENING = False


def _on_duration(event: str, duration: float, **kwargs: Any) -> None:
    kind = _COMPILE_EVENTS.get(event)
    if kind is None:
        return
    for log in _ACTIVE_LOGS:
        log.add(kind, duration, str(kwargs.get("fun_name", "?")))


class CompileLog:
    """Counts jax's compile events (`TRACE_EVENT`, `LOWER_EVENT`, `BACKEND_COMPILE_EVENT`) inside `with`, in spans.

    `cut()` closes the span since the previous cut (or since `with`) and returns its counts:
    `{"backend_compiles": n, "traces": n, "lowerings": n, "compile_s": s, "compiled": {fun name: n}}`, `compile_s`
    the seconds of the three kinds summed; `total` holds the same since `with`. A timed span with
    `backend_compiles == 0` built no executable: it ran programs compiled before it. One listener is registered per
    process (`jax.monitoring`), on first use; logs may nest.
    """

    def __init__(self) -> None:
        self._span = self._fresh()
        self.total = self._fresh()

    @staticmethod
    def _fresh() -> dict[str, Any]:
        return {"backend_compiles": 0, "traces": 0, "lowerings": 0, "compile_s": 0.0, "compiled": {}}

    def add(self, kind: str, duration: float, name: str) -> None:
        """Counts one event of `kind` ("traces", "lowerings", "backend_compiles") in the open span and the total."""
        for span in (self._span, self.total):
            span[kind] += 1
            span["compile_s"] += float(duration)
            if kind == "backend_compiles":
                span["compiled"][name] = span["compiled"].get(name, 0) + 1

    def __enter__(self) -> CompileLog:
        global _LISTENING
        if not _LISTENING:
            jax.monitoring.register_event_duration_secs_listener(_on_duration)
            _LISTENING = True
        _ACTIVE_LOGS.append(self)
        return self

    def __exit__(self, *exc: Any) -> None:
        _ACTIVE_LOGS.remove(self)

    def cut(self) -> dict[str, Any]:
        span, self._span = self._span, self._fresh()
        return span
