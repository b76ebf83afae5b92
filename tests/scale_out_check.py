"""Run by tests/test_scale_out.py in a fresh process with 4 forced CPU devices (XLA_FLAGS must be set before jax
is imported, so this cannot run inside the pytest process). Prints one JSON line."""

import json
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

from sgd_jax import loop, train


def run(devices: int, root: Path) -> tuple[dict, list[dict], dict]:
    cfg = train.make_config(
        "point_mass", "dense", "tiny", train={"devices": devices, "total_steps": 400}, a2c={"num_envs": 8}
    )
    result = train.train(cfg, root / f"d{devices}", progress=False)
    params = jax.tree.map(np.asarray, jax.device_get(result.state.params))
    placed = {d.id for leaf in jax.tree.leaves(result.state.env_state) for d in leaf.sharding.device_set}
    config = json.loads((root / f"d{devices}" / "config.json").read_text())
    return params, loop.read_metrics(root / f"d{devices}"), {"placed_on": len(placed), "runtime": config["runtime"]}


def main() -> int:
    assert jax.device_count() == 4, jax.devices()
    out: dict = {"device_count": jax.device_count()}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        p1, m1, info1 = run(1, root)
        p4, m4, info4 = run(4, root)
        diffs = [float(np.max(np.abs(a - b))) for a, b in zip(jax.tree.leaves(p1), jax.tree.leaves(p4), strict=True)]
        out["max_param_diff"] = max(diffs)
        out["loss_1"], out["loss_4"] = m1[-1]["loss/total"], m4[-1]["loss/total"]
        out["units"] = [m1[-1]["units"], m4[-1]["units"]]
        out["info_1"], out["info_4"] = info1, info4
        errors = {}
        for devices, envs in ((3, 8), (5, 8)):
            try:
                train.make_config("point_mass", "dense", "tiny", train={"devices": devices}, a2c={"num_envs": envs})
            except ValueError as exc:
                errors[str(devices)] = str(exc)
        out["errors"] = errors
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
