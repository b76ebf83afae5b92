"""Reading the project's files and directories: every failure names the path and what it should have been.

Every JSON or msgpack file the project reads (a run's config.json, a sub-goal model's model.json and model.msgpack,
an exported policy's .json and .msgpack) goes through :func:`read_json` or :func:`read_msgpack`; a file that is
missing, unreadable or does not parse raises :class:`InputFileError`, a ValueError whose message is the path, what
kind of file it should have been and why it is not one::

    RUN/config.json: not a valid training-run config (JSON error at line 1 column 35: Expecting value)

Every reader that takes a directory checks its kind first (:func:`require_dir`), so a directory of the wrong kind is
refused with what it is and what the command takes ("RUN is a sub-goal run, not a training run; evaluate takes a
training run directory") instead of failing on a missing key. The kinds (:func:`dir_kind`) are told apart by the
files each writes:

* a sub-goal run (``python -m sgd_jax.subgoals``): ``model.json``, ``labels.npy`` or ``history.json``, or a
  config.json with ``"subgoals"``;
* a training run (``python -m sgd_jax.train``, the experts): a config.json with ``"train"``;
* a Deep SVDD run (a sub-goal run's ``svdd/``): a config.json with ``"svdd"``;
* a trajectory set: ``meta.json``.

Standard library only (flax's msgpack decoder is imported when a msgpack file is read).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = [
    "SUBGOAL_RUN",
    "SVDD_RUN",
    "TRAINING_RUN",
    "TRAJECTORY_SET",
    "InputFileError",
    "dir_kind",
    "read_json",
    "read_msgpack",
    "require_dir",
]

TRAINING_RUN, SUBGOAL_RUN, SVDD_RUN, TRAJECTORY_SET = "training run", "sub-goal run", "Deep SVDD run", "trajectory set"
MISSING, NOT_A_DIR, EMPTY, OTHER = "missing", "file", "empty directory", "unrecognised"

#: Files only a sub-goal run writes (its model and outputs).
SUBGOAL_MARKERS = ("model.json", "labels.npy", "history.json")
#: The config.json section that marks each kind of run.
CONFIG_SECTIONS = {"train": TRAINING_RUN, "subgoals": SUBGOAL_RUN, "svdd": SVDD_RUN}


class InputFileError(ValueError):
    """A file or directory given to the project is missing, unreadable or not of the kind expected.

    Attributes:
      path: the offending path. problem: what is wrong with it (the message is ``"{path}: {problem}"``).
    """

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path, self.problem = str(path), problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[Any, ...]:
        return (type(self), (self.path, self.problem))


def _article(kind: str) -> str:
    return f"an {kind}" if kind[:1].lower() in "aeiou" else f"a {kind}"


def _read_bytes(path: Path, kind: str) -> bytes:
    if not path.exists():
        raise InputFileError(path, f"no such file (expected {_article(kind)})")
    if path.is_dir():
        raise InputFileError(path, f"is a directory (expected {_article(kind)} file)")
    try:
        return path.read_bytes()
    except OSError as exc:
        raise InputFileError(path, f"cannot read the {kind} ({exc.strerror or exc})") from None


def read_json(path: str | os.PathLike[str], kind: str, *, want_object: bool = True) -> Any:
    """The parsed JSON of ``path``, a ``kind`` file (e.g. ``"training-run config"``); a JSON object by default.

    Raises :class:`InputFileError` naming ``path`` and ``kind``: missing, unreadable, not UTF-8, not JSON (with the
    line and column), or (``want_object``) not a JSON object.
    """
    path = Path(path)
    raw = _read_bytes(path, kind)
    try:
        value = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputFileError(path, f"not a valid {kind} (not UTF-8 text: byte {exc.start})") from None
    except json.JSONDecodeError as exc:
        detail = f"JSON error at line {exc.lineno} column {exc.colno}: {exc.msg}"
        raise InputFileError(path, f"not a valid {kind} ({detail})") from None
    except RecursionError:
        raise InputFileError(path, f"not a valid {kind} (JSON nested too deeply to read)") from None
    if want_object and not isinstance(value, dict):
        raise InputFileError(path, f"not a valid {kind} (expected a JSON object, got {type(value).__name__})")
    return value


def read_msgpack(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """The decoded flax msgpack of ``path`` (a dict of arrays), a ``kind`` file (e.g. ``"sub-goal model's
    parameters"``); raises :class:`InputFileError` naming both when it is missing, unreadable or does not decode."""
    from flax import serialization  # deferred: core imports no JAX until a parameter file is read

    path = Path(path)
    raw = _read_bytes(path, kind)
    try:
        value = serialization.msgpack_restore(raw)
    except Exception as exc:  # noqa: BLE001 - msgpack raises many types (ExtraData, UnpackValueError, ...)
        raise InputFileError(path, f"not a valid {kind} (msgpack: {type(exc).__name__}: {exc})") from None
    if not isinstance(value, dict):
        raise InputFileError(path, f"not a valid {kind} (expected a msgpack map, got {type(value).__name__})")
    return value


def dir_kind(path: str | os.PathLike[str], *, config_kind: str = "run config") -> str:
    """What ``path`` is: one of the kinds of the module docstring, or ``missing``, ``file`` (not a directory),
    ``empty directory`` or ``unrecognised``. A config.json that does not parse raises :class:`InputFileError`
    (naming it as a ``config_kind``)."""
    path = Path(path)
    if not path.exists():
        return MISSING
    if not path.is_dir():
        return NOT_A_DIR
    if not any(path.iterdir()):
        return EMPTY
    if any((path / name).exists() for name in SUBGOAL_MARKERS):
        return SUBGOAL_RUN
    if (path / "config.json").is_file():
        config = read_json(path / "config.json", config_kind)
        return next((kind for key, kind in CONFIG_SECTIONS.items() if key in config), OTHER)
    if (path / "meta.json").is_file():
        return TRAJECTORY_SET
    return OTHER


def require_dir(
    path: str | os.PathLike[str], want: str, *, user: str, config_kind: str = "run config", hint: str = ""
) -> Path:
    """``path`` if it is a ``want`` directory (see :func:`dir_kind`), else :class:`InputFileError` saying what it is
    and that ``user`` (a command, or an option like ``--reward-kw model_dir=``) takes a ``want`` directory.

    ``hint`` (e.g. how to make one) is appended to the message.
    """
    path = Path(path)
    kind = dir_kind(path, config_kind=config_kind)
    if kind == want:
        return path
    takes = f"{user} takes {_article(want)} directory" + (f" ({hint})" if hint else "")
    if kind == MISSING:
        raise InputFileError(path, f"no such directory; {takes}")
    if kind == OTHER:
        why = "its config.json names no kind of run" if (path / "config.json").is_file() else "no config.json"
        raise InputFileError(path, f"not {_article(want)} ({why}); {takes}")
    raise InputFileError(path, f"is {_article(kind)}, not {_article(want)}; {takes}")
