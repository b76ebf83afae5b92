"""Sharding the env batch over devices (`--devices`): 1 and 4 forced CPU devices agree on the trivial env."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _eager import xla_flags_with

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.jit
def test_one_and_four_devices_train_the_same_tiny_run():
    env = {
        **os.environ,
        "XLA_FLAGS": xla_flags_with("--xla_force_host_platform_device_count=4"),
        "JAX_PLATFORMS": "cpu",
        "PYTHONPATH": str(ROOT),
    }
    env.pop("JAX_DISABLE_JIT", None)
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tests" / "scale_out_check.py")],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["device_count"] == 4 and out["units"] == [400, 400]
    # The same keys and data: only the reduction order differs between one device and four.
    assert out["max_param_diff"] < 1e-4, out
    assert abs(out["loss_1"] - out["loss_4"]) <= 1e-4 * max(1.0, abs(out["loss_1"])), out
    assert out["info_1"]["placed_on"] == 1 and out["info_4"]["placed_on"] == 4
    assert out["info_4"]["runtime"]["devices"] == 4 and out["info_4"]["runtime"]["envs_per_device"] == 2
    assert out["info_4"]["runtime"]["envs_global"] == 8 and out["info_1"]["runtime"]["envs_per_device"] == 8
    assert "a2c.num_envs (8) must be divisible by the device count (3)" in out["errors"]["3"]
    assert "devices must be in [0, 4]" in out["errors"]["5"]
