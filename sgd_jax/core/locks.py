"""One process at a time on a run directory or a stage: an advisory lock per (purpose, absolute path).

Two processes training into one run directory would interleave its checkpoints and metrics; two building one stage
would share its run directory. :func:`exclusive` holds an exclusive ``flock`` for the duration of a ``with`` block:
either it fails at once naming the path (``wait=False``: a run directory already in use is the user's mistake), or
it waits for the holder to finish (``wait=True``: a second process wanting the same stage waits, then finds it built).

The lock files live in the temporary directory (``sgd_jax-locks-UID/``, one file per key), not beside the path, so a
run that cannot start still leaves nothing behind, and a lock dies with its process (the kernel releases it): there
is no stale lock to remove. It guards the processes of one user on one machine that share a temporary directory
(``TMPDIR``); processes on two machines sharing a network file system are not covered. On a system without
``fcntl`` (Windows) it guards nothing.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

from sgd_jax.core.errors import InputError

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Linux or macOS
    fcntl = None  # type: ignore[assignment]

__all__ = ["exclusive", "lock_file"]


def lock_file(purpose: str, path: str | os.PathLike[str]) -> Path:
    """The lock file of (`purpose`, the absolute `path`): a name in the temporary directory, the directory created."""
    key = hashlib.sha256(f"{purpose}\0{Path(path).absolute()}".encode()).hexdigest()[:24]
    uid = os.getuid() if hasattr(os, "getuid") else 0
    root = Path(tempfile.gettempdir()) / f"sgd_jax-locks-{uid}"
    root.mkdir(mode=0o700, exist_ok=True)
    return root / f"{purpose}-{key}.lock"


@contextlib.contextmanager
def exclusive(purpose: str, path: str | os.PathLike[str], *, wait: bool, what: str) -> Iterator[None]:
    """Holds the lock of (`purpose`, `path`) inside the block. Held by another process: with `wait`, a line on stderr
    and a wait until it is released; without, an :class:`InputError` naming `what` and `path`."""
    if fcntl is None:  # pragma: no cover
        yield
        return
    with open(lock_file(purpose, path), "a") as f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if not wait:
                raise InputError(
                    f"{what} {path} is in use by another process (wait for it to end, or use another directory)"
                ) from None
            print(f"waiting for another process to finish {what} {path}", file=sys.stderr, flush=True)
            fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
