"""CLI of the experts: `python -m sgd_jax.experts {mpc,train,export,rollout,sets} ...` (`--help` on each)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence


def _add_mpc(sub) -> None:
    p = sub.add_parser("mpc", help="ball_maze trajectories from the sampling-based MPC expert")
    p.add_argument("--out", required=True, help="trajectory-set directory to write")
    p.add_argument("--preset", default="default", choices=("tiny", "default", "paper"), help="size preset")
    p.add_argument("--episodes", type=int, default=None, help="number of trajectories (default: the preset's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--samples", type=int, default=None, help="action sequences scored per plan")
    p.add_argument("--horizon", type=int, default=None, help="planning horizon (control steps)")
    p.add_argument("--replan-every", type=int, default=None, help="control steps executed per plan")
    p.add_argument("--max-steps", type=int, default=None, help="episode time limit (control steps)")
    p.add_argument("--batch-episodes", type=int, default=None, help="episodes per vmapped batch (0: all)")
    p.add_argument("--chunk-steps", type=int, default=None, help="control steps per jitted chunk (progress lines)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing set at --out")


def _run_mpc(args: argparse.Namespace) -> int:
    import jax

    from sgd_jax.experts import mpc
    from sgd_jax.trajectories import save, summary

    names = {"episodes", "samples", "horizon", "replan_every", "max_steps", "batch_episodes", "chunk_steps"}
    overrides = {k: v for k, v in vars(args).items() if k in names and v is not None}
    cfg = mpc.preset(args.preset, **overrides)
    print(f"MPC config: {json.dumps(dataclasses.asdict(cfg))}", file=sys.stderr, flush=True)
    tset = mpc.generate_mpc_set(cfg, jax.random.PRNGKey(args.seed))
    written = save(tset, args.out, overwrite=args.overwrite)
    info = {
        "written": str(written),
        **summary(tset),
        "success_rate": tset.generator["success_rate"],
        "mean_length": tset.generator["mean_length"],
        "seconds": tset.generator["seconds"],
    }
    print(json.dumps(info, indent=2), file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Dispatches the expert subcommands; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m sgd_jax.experts", description="Generate expert trajectories.")
    sub = parser.add_subparsers(dest="command", required=True)
    _add_mpc(sub)
    from sgd_jax.experts import rl

    rl.add_cli(sub)
    args = parser.parse_args(argv)
    try:
        if args.command == "mpc":
            return _run_mpc(args)
        if args.command in ("train", "export", "rollout", "sets"):
            return rl.run_cli(args)
    except (ValueError, FileExistsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
