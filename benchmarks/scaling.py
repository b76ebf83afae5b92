"""Scaling of training throughput with the number of devices: the same A2C chunk at 1, 2, 4, 8 devices.

For each device count N (those of 1, 2, 4, 8 that exist, or `--devices`), the env batch is `--envs-per-device` x N
(the global batch grows with N, the per-device work stays fixed), sharded over the first N devices through
`TrainConfig.devices` (`jax.sharding`: envs split along their leading axis, parameters replicated, gradients
averaged by the compiler). Reports env-steps/s of the jitted chunk (called back to back after compilation) and of the
real loop (`sgd_jax.loop.run`: host metrics every chunk), and the efficiency rate_N / (N x rate_1).

    python benchmarks/scaling.py --task ant_target --envs-per-device 4096             # a multi-GPU host
    python benchmarks/scaling.py --task point_mass --envs-per-device 64 --devices 1 2 4   # CPU, forced devices:
    #   XLA_FLAGS=--xla_force_host_platform_device_count=4 JAX_PLATFORMS=cpu

Writes a JSON (`--out`, default `benchmarks/results/scaling_<device>_<task>.json`) and prints a table to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
from pathlib import Path

import jax

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import default_out, describe_device, write_json  # noqa: E402
from train_throughput import bench_a2c_chunk  # noqa: E402

from sgd_jax import loop, train  # noqa: E402


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


def bench_chunk(cfg: train.TrainConfig, calls: int) -> dict:
    """env-steps/s of `calls` back-to-back chunks after the compiling one (train_throughput's measurement), and on
    how many devices the env state ended up."""
    fns, reward_params = train.build(cfg)
    row = bench_a2c_chunk(cfg, calls, fns=(fns, reward_params))
    state = fns.init(jax.random.PRNGKey(0))
    row["devices_holding_env_state"] = len(
        {d.id for x in jax.tree.leaves(state.env_state) for d in x.sharding.device_set}
    )
    return row


def bench_loop(cfg: train.TrainConfig, chunks: int) -> dict:
    """Median per-chunk env-steps/s of the real loop after its first chunk (metrics to the host every chunk)."""
    cfg = dataclasses.replace(cfg, total_steps=cfg.units_per_chunk * chunks, checkpoint_every=10**9, best_metric="")
    with tempfile.TemporaryDirectory() as tmp:
        result = train.train(cfg, Path(tmp) / "run", progress=False)
        lines = loop.read_metrics(result.run_dir)
    rates = [line["units_per_s"] for line in lines[1:]]
    return {"env_steps_per_s": statistics.median(rates) if rates else float("nan"), "chunks": len(lines)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="ant_target", help="task (envs_mjx.list_tasks() or point_mass)")
    p.add_argument("--envs-per-device", type=int, default=4096, help="envs per device (the global batch grows)")
    p.add_argument("--devices", type=int, nargs="+", default=None, help="device counts (default 1 2 4 8 that exist)")
    p.add_argument("--unroll", type=int, default=5, help="A2C unroll length")
    p.add_argument("--updates-per-chunk", type=int, default=20, help="A2C updates per jitted chunk")
    p.add_argument("--calls", type=int, default=10, help="timed chunk calls per device count")
    p.add_argument("--loop-chunks", type=int, default=6, help="chunks of the real loop per device count (0: skip)")
    p.add_argument("--reset-mode", default="pool", choices=train.RESET_MODES, help="the wrappers' reset mode")
    p.add_argument("--out", default=None, help="output JSON path")
    args = p.parse_args(argv)
    available = jax.device_count()
    counts = args.devices or [n for n in (1, 2, 4, 8) if n <= available]
    bad = [n for n in counts if not 1 <= n <= available]
    if bad or args.envs_per_device <= 0 or args.calls <= 0 or args.loop_chunks < 0:
        p.error(f"device counts must be in [1, {available}] (got {counts}); sizes must be positive")
    if 1 not in counts:
        counts = [1, *counts]
    rows = []
    for n in sorted(set(counts)):
        cfg = train.make_config(
            args.task,
            "dense",
            "default",
            train={
                "devices": n,
                "updates_per_chunk": args.updates_per_chunk,
                "reset_mode": args.reset_mode,
                "eval_every": 0,
            },
            a2c={"num_envs": args.envs_per_device * n, "unroll_length": args.unroll},
        )
        log(f"{n} device(s), {cfg.a2c.num_envs} envs ...")
        row = {"devices": n, "num_envs": cfg.a2c.num_envs, "chunk": bench_chunk(cfg, args.calls)}
        if args.loop_chunks:
            row["loop"] = bench_loop(cfg, args.loop_chunks)
        rows.append(row)
    base = rows[0]["chunk"]["env_steps_per_s"]
    for row in rows:
        row["chunk"]["efficiency"] = row["chunk"]["env_steps_per_s"] / (row["devices"] * base)
        if "loop" in row:
            loop_base = rows[0]["loop"]["env_steps_per_s"]
            row["loop"]["efficiency"] = row["loop"]["env_steps_per_s"] / (row["devices"] * loop_base)
    result = {
        **describe_device(),
        "benchmark": "scaling",
        "task": args.task,
        "settings": {k: v for k, v in vars(args).items() if k != "out"},
        "rows": rows,
        "goal": ">= 0.9 x linear env throughput at 4096 envs per device",
    }
    log(f"{'devices':>7} {'envs':>7} {'chunk steps/s':>14} {'eff':>5} {'loop steps/s':>13} {'eff':>5}")
    for row in rows:
        loop_rate = row.get("loop", {}).get("env_steps_per_s", float("nan"))
        loop_eff = row.get("loop", {}).get("efficiency", float("nan"))
        log(
            f"{row['devices']:>7} {row['num_envs']:>7} {row['chunk']['env_steps_per_s']:>14,.0f} "
            f"{row['chunk']['efficiency']:>5.2f} {loop_rate:>13,.0f} {loop_eff:>5.2f}"
        )
    write_json(result, args.out or default_out(f"scaling_{args.task}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
