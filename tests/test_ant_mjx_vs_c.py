"""MJX against MuJoCo C on the Ant tasks, in float64 (a subprocess each; its own file so that it runs beside
tests/test_ant.py under `pytest -n 2`)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

#: ant_maze alone: its model is ant_target's ant (the same bodies, actuators, floor contacts and solver options) plus
#: the maze's walls, and its rollout starts beside the middle wall, so one comparison covers the floor and the walls
#: (each task costs two float64 compiles, about 100 s on a 2-core CPU)
TASKS = ["ant_maze"]


def _compare(task: str, tmp_path: Path, steps: int = 200) -> dict:
    """Runs tests/mjx_vs_c.py in a float64 subprocess at 50 and at 4 line-search iterations."""
    out = tmp_path / f"{task}.json"
    # compiled without XLA's optimisation passes (the comparison is of the arithmetic, which they do not change)
    env = dict(os.environ, JAX_ENABLE_X64="1", JAX_PLATFORMS="cpu", JAX_DISABLE_MOST_OPTIMIZATIONS="1")
    script = Path(__file__).with_name("mjx_vs_c.py")
    subprocess.run([sys.executable, str(script), task, "50,4", str(steps), str(out)],
                   check=True, env=env, capture_output=True)  # fmt: skip
    return json.loads(out.read_text())


@pytest.mark.parametrize("task", TASKS)
def test_mjx_matches_mujoco_c_in_float64(task, tmp_path):
    """One physics step at a time from identical states, 200 steps of random controls (float64, in a subprocess).

    With the line search allowed to converge (50 iterations) the two agree to round-off. At the shipped settings
    (1 Newton iteration, 4 line-search steps) both stop the line search early at different points; the one-step
    gap stays below 5e-3 in qpos (m, rad), under a tenth of what the ant moves in one 0.01 s physics step at its
    usual 0.5-1 m/s, so the physics is the same.
    """
    results = _compare(task, tmp_path)
    exact, shipped = results["50"], results["4"]
    assert exact["dtype"] == "float64" and all(exact["same_options"].values())
    assert exact["max_qpos_gap"] <= 1e-10 and exact["max_qvel_gap"] <= 1e-8
    assert all(shipped["same_options"].values())
    assert shipped["max_qpos_gap"] <= 5e-3
    if task == "ant_maze":  # the rollout really pressed the ant against a wall
        assert exact["min_wall_contact_dist"] is not None and exact["min_wall_contact_dist"] < 0
