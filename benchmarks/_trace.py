"""What the device ran during one call: jax's profiler trace of it, summed by kernel name (`kernel_summary`).

A benchmark's spans say how long a jitted call takes; this says what it spent the time on, without TensorBoard:
the call runs once under `jax.profiler.trace` into a temporary directory, the trace (`*.xplane.pb`) is read back with
`jax.profiler.ProfileData`, and every event of every line of the device planes (`/device:GPU:0`: its streams'
kernels and copies, the XLA op and module lines) is summed by name: how many there were and their total time. On a
machine without a device plane (a CPU backend) the host plane's XLA client threads stand in (`tf_XLA...` lines:
the CPU thunks), so the summary is never silently empty.

    from _trace import kernel_summary
    summary = kernel_summary(jitted_fn, args, top=20)   # call it once before: the traced call must not compile

The events of one line can nest (a module's line holds the module, the ops line its ops), so the lines are kept
apart: read a kernel line's `total_ms` against the call's wall time, not the lines' sum.
"""

from __future__ import annotations

import collections
import glob
import os
import tempfile
import time
from collections.abc import Callable
from typing import Any

import jax

__all__ = ["kernel_summary", "summarize_profile"]


def _lines_of(profile: Any) -> list[tuple[str, Any]]:
    """(plane/line name, line) for the device planes' lines, or the host's XLA client lines without a device."""
    device = [(p.name, p) for p in profile.planes if p.name.startswith("/device:")]
    if device:
        return [(f"{name}/{line.name}", line) for name, plane in device for line in plane.lines]
    host = profile.find_plane_with_name("/host:CPU")
    if host is None:
        return []
    return [(f"/host:CPU/{line.name}", line) for line in host.lines if "XLA" in line.name]


def summarize_profile(profile: Any, top: int = 25) -> dict[str, Any]:
    """Per line of `profile` (a `jax.profiler.ProfileData`): the number of events, their total time and the `top`
    names by total time (each with its count and total, ms)."""
    lines = {}
    for name, line in _lines_of(profile):
        count: collections.Counter[str] = collections.Counter()
        total_ns: collections.Counter[str] = collections.Counter()
        for event in line.events:
            if event.name.startswith("end: "):  # the CPU client's markers of an op's end
                continue
            count[event.name] += 1
            total_ns[event.name] += float(event.duration_ns)
        if not count:
            continue
        ranked = sorted(total_ns, key=lambda n: (-total_ns[n], n))[:top]
        lines[name] = {
            "events": int(sum(count.values())),
            "distinct": len(count),
            "total_ms": sum(total_ns.values()) / 1e6,
            "top": [{"name": n, "count": count[n], "total_ms": total_ns[n] / 1e6} for n in ranked],
        }
    return lines


def kernel_summary(fn: Callable[..., Any], args: tuple, top: int = 25) -> dict[str, Any]:
    """Runs `fn(*args)` once under the profiler (block until ready) and returns `{"wall_s", "lines"}`:
    the call's wall time under tracing and :func:`summarize_profile` of its trace. Call `fn` once before, so the
    traced call does not compile."""
    with tempfile.TemporaryDirectory() as tmp:
        with jax.profiler.trace(tmp):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            wall = time.perf_counter() - t0
        files = glob.glob(os.path.join(tmp, "**", "*.xplane.pb"), recursive=True)
        if not files:
            raise RuntimeError(f"jax.profiler.trace wrote no *.xplane.pb under {tmp}")
        profile = jax.profiler.ProfileData.from_file(files[0])
        return {"wall_s": wall, "lines": summarize_profile(profile, top)}
