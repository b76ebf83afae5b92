"""`python -m sgd_jax.trajectories`: import the authors' states-only folders and Minari datasets, export sets as Minari
datasets, inspect trajectory sets.

    python -m sgd_jax.trajectories import SRC_DIR DST_DIR --task NAME [--pattern GLOB] [--action-dim N] [--overwrite]
    python -m sgd_jax.trajectories import-minari DATASET_DIR OUT --task NAME [--obs-keys K1,K2,...] [--overwrite]
    python -m sgd_jax.trajectories export-minari SET OUT_DIR [--dataset-id (NAMESPACE/)NAME-vN]
    python -m sgd_jax.trajectories info DIR [--min-length N]
    python -m sgd_jax.trajectories subset SET OUT (--first N | --indices I,J,... | --sample N [--seed S]) [--overwrite]

(or `sgd-trajectories ...`). `subset` writes some of a set's trajectories as a set of their own (how many
demonstrations a method needs; a set small enough to commit), recording in its meta's ``extra.subset_of`` the
source's path (as given) and fingerprint and the indices taken. The Minari commands need the optional package
(``pip install -e ".[minari]"``) and read or write local folders only (:mod:`sgd_jax.data.importers.minari`).
Where ``--task`` is one of this project's tasks, the imported observations must have its observation shape. Exit
status 0 on success; 2, after one line `error: ...` on stderr, on a bad set, folder or dataset and on a usage error,
with nothing written; 3 without minari (:mod:`sgd_jax.cli.errors`).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import io
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax.cli.args import seed
from sgd_jax.cli.errors import ArgumentParser, prog, run_command
from sgd_jax.data import fingerprint, import_state_folder, load, save, summary
from sgd_jax.data.importers import export_minari, import_minari

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog=prog("sgd_jax.trajectories", "sgd-trajectories"),
        description="Import, export and inspect sgd-jax trajectory sets.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p_import = sub.add_parser("import", help="import a folder of per-trajectory state .npy files (no actions)")
    p_import.add_argument("src", help="folder of [T_i, obs_dim] .npy state arrays")
    p_import.add_argument("dst", help="trajectory-set directory to write")
    p_import.add_argument("--task", required=True, help="task name to record")
    p_import.add_argument("--pattern", default="*.npy", help="glob pattern inside SRC (default: *.npy)")
    p_import.add_argument("--action-dim", type=int, default=None, help="the task's action width, recorded only")
    p_import.add_argument("--overwrite", action="store_true", help="replace an existing set at DST")
    p_min = sub.add_parser("import-minari", help="import a local Minari dataset's episodes (offline-RL data)")
    p_min.add_argument("dataset", help="the Minari dataset's folder (holding data/metadata.json), or its data/")
    p_min.add_argument("dst", help="trajectory-set directory to write")
    p_min.add_argument("--task", required=True, help="task name to record (one of ours: obs shapes must agree)")
    p_min.add_argument("--obs-keys", default=None, help="Dict observations: keys to concatenate, in order (k1,k2)")
    p_min.add_argument("--overwrite", action="store_true", help="replace an existing set at DST")
    p_mout = sub.add_parser("export-minari", help="write a trajectory set as a Minari dataset (HDF5)")
    p_mout.add_argument("set", help="trajectory-set directory")
    p_mout.add_argument("out", help="the Minari dataset folder to create (it gets data/)")
    p_mout.add_argument("--dataset-id", default=None, help="Minari id (namespace/)name-vN (default: OUT's name)")
    p_sub = sub.add_parser("subset", help="write some of a set's trajectories as a new set (e.g. the first N)")
    p_sub.add_argument("set", help="trajectory-set directory to read")
    p_sub.add_argument("dst", help="trajectory-set directory to write")
    pick = p_sub.add_mutually_exclusive_group(required=True)
    pick.add_argument("--first", type=int, metavar="N", help="the set's first N trajectories")
    pick.add_argument("--indices", metavar="I,J,...", help="these trajectories (0-based), in this order")
    pick.add_argument("--sample", type=int, metavar="N", help="N trajectories drawn without replacement, in order")
    p_sub.add_argument("--seed", type=seed, default=0, help="the draw's seed (--sample; default 0)")
    p_sub.add_argument("--overwrite", action="store_true", help="replace an existing set at DST")
    p_info = sub.add_parser("info", help="validate a set and print its summary as JSON")
    p_info.add_argument("dir", help="trajectory-set directory")
    p_info.add_argument("--min-length", type=int, default=1, help="fail if a trajectory is shorter")
    return parser


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point: ``import SRC DST --task NAME`` and ``info DIR``. Returns the exit status."""
    args = build_parser().parse_args(argv)
    if args.command == "import":
        tset = import_state_folder(args.src, args.task, pattern=args.pattern, action_dim=args.action_dim)
        written = save(tset, args.dst, overwrite=args.overwrite)
        print(json.dumps({"written": str(written), **summary(tset)}, indent=2))
    elif args.command == "import-minari":
        _import_minari(args)
    elif args.command == "subset":
        _subset(args)
    elif args.command == "export-minari":
        tset = load(args.set, require=("obs",))
        print(json.dumps(export_minari(tset, args.out, dataset_id=args.dataset_id), indent=2))
    else:
        tset = load(args.dir, min_length=args.min_length, require=("obs",))
        print(json.dumps(summary(tset), indent=2))
    return 0


def _task_spec(task: str) -> tuple[tuple[int, ...] | None, dict[str, Any] | None]:
    """`task`'s observation shape (envs_mjx's `obs_spec`, nothing run) and actions where it is one of this project's
    tasks; (None, None) for another name. Imports JAX and the task's simulator, and so only here."""
    import envs_mjx

    if task not in envs_mjx.list_tasks():
        return None, None
    from envs_mjx.spec import obs_spec

    # Quiet: MuJoCo's import prints a notice about its optional warp backend, brax warns about its maintenance.
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = envs_mjx.make(task)
    n = getattr(env, "num_actions", None)
    action = {"kind": "discrete", "n": int(n)} if n else {"kind": "continuous", "size": int(env.action_size)}
    return tuple(obs_spec(env).shape), action


def _import_minari(args: Any) -> None:
    dst = Path(args.dst).absolute()
    if (dst.exists() or dst.is_symlink()) and not args.overwrite:
        raise FileExistsError(f"{dst}: already exists (pass --overwrite to replace it)")
    keys = None if args.obs_keys is None else [k.strip() for k in args.obs_keys.split(",")]
    if keys is not None and not all(keys):
        raise ValueError(f"--obs-keys {args.obs_keys!r}: expected comma-separated key names, e.g. observation")
    obs_shape, action = _task_spec(args.task)
    tset = import_minari(args.dataset, args.task, obs_keys=keys, task_obs_shape=obs_shape, task_action=action)
    written = save(tset, dst, overwrite=args.overwrite)
    gen = tset.generator
    record = {k: gen[k] for k in ("dataset_id", "obs_keys", "episodes", "episodes_split", "task_check", "use")}
    print(json.dumps({"written": str(written), **summary(tset), **record, "infos": gen["infos"]}, indent=2))


def subset_indices(
    n: int, *, first: int | None = None, indices: str | None = None, sample: int | None = None, seed: int = 0
) -> list[int]:
    """The trajectories `subset` takes from a set of `n`: the first N, the listed ones, or N drawn without
    replacement by `seed` (kept in the set's order). A count outside 1..n, an index outside 0..n-1, a repeated or
    malformed index is a ValueError naming it."""

    def count(flag: str, k: int) -> int:
        if not 1 <= k <= n:
            raise ValueError(f"{flag} {k}: the set has {n} trajectories, so N must be in 1..{n}")
        return k

    if first is not None:
        return list(range(count("--first", first)))
    if sample is not None:
        rng = np.random.default_rng(seed)
        return sorted(int(i) for i in rng.choice(n, size=count("--sample", sample), replace=False))
    assert indices is not None
    try:
        picked = [int(tok) for tok in indices.split(",")]
    except ValueError:
        raise ValueError(f"--indices {indices!r}: expected comma-separated trajectory numbers, e.g. 0,3,7") from None
    bad = [i for i in picked if not 0 <= i < n]
    if bad:
        raise ValueError(f"--indices: {bad} out of range: the set has {n} trajectories, numbered 0..{n - 1}")
    repeated = sorted({i for i in picked if picked.count(i) > 1})
    if repeated:
        raise ValueError(f"--indices: {repeated} listed more than once")
    return picked


def _subset(args: Any) -> None:
    src = Path(args.set).absolute()
    dst = Path(args.dst).absolute()
    if (dst.exists() or dst.is_symlink()) and not args.overwrite:
        raise FileExistsError(f"{dst}: already exists (pass --overwrite to replace it)")
    if dst == src:
        raise ValueError(f"{dst}: the subset would replace the set it is read from: write it elsewhere")
    tset = load(src)
    picked = subset_indices(tset.num_trajectories, first=args.first, indices=args.indices, sample=args.sample,
                            seed=args.seed)  # fmt: skip
    how = {"first": args.first} if args.first is not None else {}
    if args.sample is not None:
        how = {"sample": args.sample, "seed": args.seed}
    source = {"path": str(args.set), "fingerprint": fingerprint(tset), "num_trajectories": tset.num_trajectories,
              **how, "indices": picked}  # fmt: skip
    part = dataclasses.replace(tset.subset(picked), extra={**tset.extra, "subset_of": source})
    written = save(part, dst, overwrite=args.overwrite)
    print(json.dumps({"written": str(written), **summary(part), "subset_of": source}, indent=2))
