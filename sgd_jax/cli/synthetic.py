"""`python -m sgd_jax.synthetic --out DIR [--kind paths|ant_like] [--trajectories N] [--regions K] [--seed S]`.

(or `sgd-synthetic ...`). Writes a synthetic trajectory set (:mod:`sgd_jax.data.synthetic`). Exit status 0 on
success; 2, after one line `error: ...` on stderr, on a bad configuration, an existing target without
``--overwrite`` or a usage error (:mod:`sgd_jax.cli.errors`).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Sequence

from sgd_jax.cli.args import seed
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.data import save
from sgd_jax.data.synthetic import PathConfig, ant_like, paths

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(
        prog=prog("sgd_jax.synthetic", "sgd-synthetic"), description="Writes a synthetic trajectory set."
    )
    p.add_argument("--out", required=True, help="trajectory-set directory to write")
    p.add_argument("--kind", choices=("paths", "ant_like"), default="paths", help="paths: 2-D; ant_like: obs dim 29")
    p.add_argument("--trajectories", type=int, default=None, help="number of trajectories (default: the kind's)")
    p.add_argument("--regions", type=int, default=None, help="number of true regions (sub-goals)")
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--overwrite", action="store_true")
    return p


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """`python -m sgd_jax.synthetic --out DIR [--kind paths|ant_like] [--trajectories N] [--seed S]`."""
    args = build_parser().parse_args(argv)
    changes = {"n_trajectories": args.trajectories, "n_regions": args.regions}
    changes = {k: v for k, v in changes.items() if v is not None}
    if args.kind == "paths":
        tset = paths(dataclasses.replace(PathConfig(), **changes), seed=args.seed)
    else:
        tset = ant_like(**changes, seed=args.seed)
    out = save(tset, args.out, overwrite=args.overwrite)
    print(f"wrote {tset.num_trajectories} trajectories ({tset.total_steps} states) to {out}", file=sys.stderr)
    return 0
