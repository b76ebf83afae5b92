"""The MJCF in `envs_mjx/assets/*.xml`, edited through `mujoco.MjSpec`, compiles to the very `MjModel` the MJCF strings
did (issue 14, "MJCF in files").

`tests/data/mjmodel_digests.json` holds, for every task and a few non-default configs (`CASES`), a sha256 of every
array, byte string and scalar of the compiled `env.sys.mj_model` (its `opt`, `vis` and `stat` fields included) and of
the task attributes derived from it. It was recorded by this file (`python tests/test_mjcf_assets.py --record`) from
the string-MJCF code, before the models moved; each test rebuilds one case from the asset files and compares the
digests one by one, naming the first that differs. Only building the envs is run here (no reset, no step).

Equal arrays are what "the move changes nothing" means: the physics, the observations and so the committed expert
policies' evaluations depend on the model only through these arrays.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tomllib
from collections import Counter
from pathlib import Path

import mujoco
import numpy as np
import pytest

import envs_mjx

ROOT = Path(__file__).resolve().parents[1]
DIGESTS = Path(__file__).with_name("data") / "mjmodel_digests.json"
ASSETS = ROOT / "envs_mjx" / "assets"

#: case name -> (task, config overrides): every task's default (the Ant's with the hips separate, below) and the
#: non-default settings that reach the MJCF.
#: The Ant cases keep `fuse_static=False`: the string MJCF had the hip bodies separate (the default merges them since,
#: `tests/test_ant.py` checks that model against this one).
CASES: dict[str, tuple[str, dict]] = {
    "ant_target": ("ant_target", {"fuse_static": False}),
    "ant_target_solver": (
        "ant_target",
        {"solver_iterations": 3, "ls_iterations": 7, "radius": 4.0, "success_radius": 0.3, "fuse_static": False},
    ),
    "ant_maze": ("ant_maze", {"fuse_static": False}),
    "ant_maze_boxes": ("ant_maze", {"wall_collision": "boxes", "fuse_static": False}),
    "ant_maze_big_cells": (
        "ant_maze",
        {
            "cell_size": 3.0,
            "wall_condim": 3,
            "max_wall_contacts": 0,
            "wall_height": 1.5,
            "success_radius": 0.7,
            "fuse_static": False,
        },
    ),
    "ball_maze": ("ball_maze", {}),
    "ball_maze_box": ("ball_maze", {"wall_shape": "box"}),
    "ball_maze_options": (
        "ball_maze",
        {
            "max_wall_contacts": 0,
            "wall_condim": 3,
            "floor_friction": 0.8,
            "ball_damping": 0.01,
            "physics_substeps": 4,
            "control_dt": 0.05,
            "solver_iterations": 2,
            "ls_iterations": 6,
            "wall_tolerance": 0.001,
            "gate_clearance": 1.3,
            "obs_type": "pixels",
            "image_size": 64,
            "view_half_width": 0.11,
        },
    ),
}

#: Task attributes derived from the model's construction, beside the MjModel itself: arrays, then plain values.
TASK_ARRAYS = ("wall_boxes", "centre_line", "goal", "background")
TASK_VALUES = ("num_wall_geoms", "path_length", "segments", "gates")


def _hash(value) -> str:
    """A short sha256 of one value: arrays by dtype, shape and bytes; everything else by its (exact) repr."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        data = f"{a.dtype.str}{a.shape}".encode() + a.tobytes()
    elif isinstance(value, bytes):
        data = value
    else:
        data = repr(value).encode()
    return hashlib.sha256(data).hexdigest()[:16]


def _struct_fields(obj, prefix: str) -> dict[str, str]:
    """Digests of the array and scalar fields of an MjOption / MjVisual / MjStatistic (sub-structs recursed)."""
    out = {}
    for name in sorted(dir(obj)):
        if name.startswith("_"):
            continue
        value = getattr(obj, name)
        if isinstance(value, (np.ndarray, int, float, bool)):
            out[f"{prefix}.{name}"] = _hash(value)
        elif not callable(value) and not isinstance(value, type):
            out.update(_struct_fields(value, f"{prefix}.{name}"))
    return out


def model_digests(model: mujoco.MjModel) -> dict[str, str]:
    """Digests of every array, byte string and scalar of `model`, and of its `opt`, `vis` and `stat` fields."""
    out = {}
    for name in sorted(dir(model)):
        if name.startswith("_"):
            continue
        value = getattr(model, name)
        if isinstance(value, (np.ndarray, bytes, int, float, bool)):
            out[f"mj_model.{name}"] = _hash(value)
        elif name in ("opt", "vis", "stat"):
            out.update(_struct_fields(value, f"mj_model.{name}"))
    return out


def env_digests(task: str, overrides: dict) -> dict[str, str]:
    """The digests of one case: its compiled `sys.mj_model` and its derived task attributes."""
    env = envs_mjx.make(task, **overrides)
    out = model_digests(env.sys.mj_model)
    for name in TASK_ARRAYS + TASK_VALUES:
        if hasattr(env, name):
            value = getattr(env, name)
            out[f"task.{name}"] = _hash(np.asarray(value) if name in TASK_ARRAYS else value)
    return out


def _first_difference(recorded: dict[str, str], now: dict[str, str]) -> str | None:
    for key in sorted(set(recorded) | set(now)):
        if recorded.get(key) != now.get(key):
            return f"{key}: recorded {recorded.get(key)}, rebuilt {now.get(key)}"
    return None


@pytest.fixture(scope="module")
def recorded() -> dict:
    return json.loads(DIGESTS.read_text())


def recorded_digests(recorded: dict, case: str) -> dict[str, str]:
    """One case's digests: the file's `common` ones with the case's own over them (null: the case lacks the key)."""
    merged = {**recorded["common"], **recorded["cases"][case]["digests"]}
    return {k: v for k, v in merged.items() if v is not None}


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_model_unchanged(case, recorded):
    task, overrides = CASES[case]
    assert recorded["cases"][case]["task"] == task and recorded["cases"][case]["overrides"] == overrides
    assert recorded["mujoco"] == mujoco.__version__, "digests were recorded with another MuJoCo; re-record them"
    now = env_digests(task, overrides)
    diff = _first_difference(recorded_digests(recorded, case), now)
    assert diff is None, f"{case}: the compiled model differs from the string MJCF's, first at {diff}"


def test_assets_are_models_and_packaged():
    """Each asset compiles on its own (so it opens in MuJoCo's viewer), and pyproject ships them."""
    files = sorted(ASSETS.glob("*.xml"))
    assert {f.name for f in files} >= {"ant.xml", "ball_maze.xml"}
    for f in files:
        assert mujoco.MjModel.from_xml_path(str(f)).nbody > 1
    pyproject = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "assets/*.xml" in pyproject["tool"]["setuptools"]["package-data"]["envs_mjx"]


def _record(source: str) -> None:
    """Writes `DIGESTS`: per key the digest most cases share (`common`), and per case the digests that differ."""
    every = {case: env_digests(task, overrides) for case, (task, overrides) in CASES.items()}
    keys = sorted(set().union(*every.values()))
    common = {k: Counter(d.get(k) for d in every.values()).most_common(1)[0][0] for k in keys}
    cases = {
        case: {
            "task": task,
            "overrides": overrides,
            "digests": {k: every[case].get(k) for k in keys if every[case].get(k) != common[k]},
        }
        for case, (task, overrides) in CASES.items()
    }
    kept = json.loads(DIGESTS.read_text()).get("note") if DIGESTS.exists() else None
    doc = {
        **({"note": kept} if kept else {}),
        "produced_by": source,
        "mujoco": mujoco.__version__,
        "digest": "sha256, first 16 hex digits: tests/test_mjcf_assets.py (_hash, model_digests, env_digests); a "
        "case's digests are `common` with its own over them (null: the case has no such key)",
        "common": common,
        "cases": cases,
    }
    DIGESTS.parent.mkdir(exist_ok=True)
    DIGESTS.write_text(json.dumps(doc, indent=1) + "\n")


if __name__ == "__main__":
    if sys.argv[1:2] != ["--record"] or len(sys.argv) != 3:
        sys.exit("usage: python tests/test_mjcf_assets.py --record 'which code produced them'")
    _record(sys.argv[2])
