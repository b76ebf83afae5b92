"""The run directory's records: config.json (compared on resume), metrics.jsonl, TensorBoard scalars, progress lines."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.files import InputFileError, read_json
from sgd_jax.core.jsonable import jsonable

#: Metrics shown on the progress line when a learner reports them.
PROGRESS_KEYS = (
    "success_rate",
    "discounted_return",
    "dense_return",
    "episode_length",
    "eval/success_rate",
    "loss",
    "labels_changed",
)
#: Where a line has `recent/episodes`, the keys above are shown from the recent-episodes window (`recent/KEY`), so
#: long episodes do not blank the line when none finishes in a chunk.
RECENT = "recent/"


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def config_diff(old: Mapping[str, Any], new: Mapping[str, Any]) -> list[str]:
    """Dotted keys whose values differ between two (nested) configs, missing keys included."""
    a, b = flatten(jsonable(old)), flatten(jsonable(new))
    return sorted(k for k in set(a) | set(b) if a.get(k, "<missing>") != b.get(k, "<missing>"))


def read_metrics(run_dir: str | os.PathLike[str]) -> list[dict]:
    """The parsed lines of a run's metrics.jsonl (a torn last line is skipped)."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists():
        return []
    lines = []
    for raw in path.read_text(encoding="utf-8").splitlines():
        try:
            lines.append(json.loads(raw))
        except json.JSONDecodeError:
            break
    return lines


def truncate_metrics(path: Path, chunks: int) -> None:
    """Keeps the first `chunks` chunks' lines of metrics.jsonl (what the restored checkpoint had written)."""
    kept = [line for line in read_metrics(path.parent) if line.get("chunk", math.inf) <= chunks]
    atomic_write_text(path, "".join(json.dumps(line) + "\n" for line in kept))


RUNTIME_KEY = "runtime"
"""The config.json section that describes where a run runs (devices, batch layout): rewritten, never compared, when
a run resumes."""


def check_run_dir(run_dir: Path, config: dict, resume: bool, defaults: Mapping[str, Any] | None = None) -> dict | None:
    """Checks that `run_dir` can take this run, writing nothing; returns its config.json on a resume (None if none).

    Raises ValueError for a file in its place, a config.json that does not parse or (on resume) differs from
    `config` outside its runtime section, and FileExistsError for a fresh run into a directory that holds one.
    `defaults` (dotted keys of `config`, as `config_diff` names them): a key the old config.json lacks whose value
    in `config` is its value here (a setting added to the code since the run started, at the value that trains as
    the run did) is not a difference. Only values that reproduce the code's behaviour before the setting existed
    belong in `defaults` (usually its default; for a default changed since, the old value).
    """
    if run_dir.exists() and not run_dir.is_dir():
        raise InputFileError(run_dir, "is a file, not a run directory")
    cfg_path = run_dir / "config.json"
    if resume and cfg_path.exists():
        old = read_json(cfg_path, "run config")
        diff = [k for k in config_diff(old, config) if not k.startswith(RUNTIME_KEY + ".")]
        if defaults and diff:
            was, now = flatten(jsonable(old)), flatten(jsonable(config))
            diff = [k for k in diff if not (k not in was and k in defaults and now.get(k) == defaults[k])]
        if diff:
            raise ValueError(
                f"{run_dir}: cannot resume, the config differs from the run's config.json in: {', '.join(diff)}"
            )
        return old
    if not resume and any((run_dir / name).exists() for name in ("config.json", "metrics.jsonl", "checkpoints")):
        raise FileExistsError(f"{run_dir}: already holds a run; resume it (--resume) or choose another run dir")
    return None


def write_run_config(run_dir: Path, config: dict, old: dict | None) -> None:
    """Creates `run_dir` and writes config.json; on a resume (`old`, what `check_run_dir` read) only a changed
    runtime section is rewritten."""
    text = json.dumps(jsonable(config), indent=2, sort_keys=True) + "\n"
    if old is not None:
        if old.get(RUNTIME_KEY) != jsonable(config.get(RUNTIME_KEY)):  # e.g. resumed on other devices
            atomic_write_text(run_dir / "config.json", text)
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_dir / "config.json", text)


def log_scalars(writer: Any, line: dict, step: int) -> None:
    for key, value in flatten(line).items():
        if key in ("chunk", "units") or isinstance(value, bool) or not isinstance(value, (int, float)):
            continue
        if math.isfinite(value):
            writer.add_scalar(key, value, step)


def _human(x: float) -> str:
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.2f}{unit}"
    return f"{x:.0f}"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = int(seconds)
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h}h{m:02d}m" if h else f"{m}m{s:02d}s"


def progress_line(name: str, unit: str, line: dict, total: int, rate: float | None, best_metric: str | None) -> str:
    """One progress line; `rate` None for a process's first chunk (its time includes compilation)."""
    units = line["units"]
    parts = [f"[{name}] {_human(units)}/{_human(total)} {unit} ({100.0 * units / max(total, 1):.1f}%)"]
    parts.append(f"{_human(rate)} {unit}/s" if rate else "(first chunk: compiled)")
    keys = list(PROGRESS_KEYS) + ([best_metric.lstrip("-")] if best_metric else [])
    recent = isinstance(line.get(RECENT + "episodes"), int)
    if recent:
        parts.append(f"last {line[RECENT + 'episodes']} episodes:")
    for key in dict.fromkeys(keys):
        value = line.get(RECENT + key, line.get(key)) if recent else line.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            parts.append(f"{key} {value:.4g}")
    eta = max(total - units, 0) / rate if rate else math.inf  # the last chunk may overshoot the total
    parts.append(f"ETA {_duration(eta)}")
    return "  ".join(parts)
