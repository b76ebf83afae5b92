"""Sub-goal discovery (the paper's Algorithm 1): train pi_phi on equipartition labels, then alternate learning and DTW.

Trains through :func:`sgd_jax.loop.run` (``config.json``, ``metrics.jsonl``, ``tb/``, ``checkpoints/`` in the run
directory; :func:`sgd_jax.subgoals.make_learner`), then writes there ``labels.npy`` and ``predictions.npy`` (int32
``[sum T]``, concatenated like the set's fields: the final DTW labels and argmax pi_phi), ``history.json`` (per
relabelling: fraction changed, loss, accuracy), ``scores.json`` (:func:`sgd_jax.subgoals.score_subgoals`: NMI /
best-match accuracy against the set's ``ring`` or ``region`` field where it has one, monotonicity of argmax pi_phi
along the trajectories), the paper's ``fig:visualization`` (printed Fig. 7) as ``subgoals.png`` (states on the x-y
plane, field ``xy``, coloured by sub-goal; skipped with a note without ``xy``), a Deep SVDD run in ``svdd/``
(:func:`sgd_jax.subgoals.svdd.fit`) and ``model.json`` + ``model.msgpack`` (:func:`sgd_jax.subgoals.save_model`:
what :mod:`sgd_jax.methods.subgoal_rewards` loads)::

    python -m sgd_jax.subgoals --trajectories DIR --n-goals 15 --run-dir DIR [--resume] [--preset tiny|default|paper]
        [--iterations N] [--seed S] [--no-svdd] [--obs state|pixels] [--quiet] [--FIELD V (SubgoalConfig)]
        [--svdd.FIELD V (SVDDConfig)]

``--obs pixels`` (ball_maze): pi_phi and u_psi learn from the ``[84, 84, 3]`` frames the task's ``obs_type=pixels``
env shows at the set's states, rendered on the device batch by batch (:mod:`sgd_jax.data.observations`; the set
stays state-only), with the conv torso; model.json records it, and the sub-goal reward then reads a pixel env's
frames (the newest of a frame stack) or renders a state env's.

(or `sgd-subgoals ...`). The preset sets the schedule; every ``--FIELD`` (:class:`SubgoalConfig`, ``--n-goals``
among them, 15 unless given) and ``--svdd.FIELD`` (:class:`sgd_jax.subgoals.svdd.SVDDConfig`) flag overrides it.
A bad input is one line ``error: ...``, exit status 2, with nothing written (:mod:`sgd_jax.cli.errors`).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

from sgd_jax import data as tj
from sgd_jax.cli.args import add_dataclass_args, given_fields, seed
from sgd_jax.cli.errors import ArgumentParser, InputError, prog, run_command
from sgd_jax.data import observations
from sgd_jax.subgoals import svdd
from sgd_jax.subgoals.config import PRESETS, SubgoalConfig
from sgd_jax.subgoals.discover import discover

__all__ = ["build_parser", "main"]

#: --n-goals when not given, whatever the preset (the command's documented default).
N_GOALS = 15


def build_parser() -> argparse.ArgumentParser:
    """The sub-goal CLI's parser: its own flags, then the generated SubgoalConfig and ``--svdd.`` ones."""
    p = ArgumentParser(prog=prog("sgd_jax.subgoals", "sgd-subgoals"), description=__doc__.split("\n")[0])
    p.add_argument("--trajectories", required=True, help="trajectory-set directory (sgd_jax.trajectories format)")
    p.add_argument("--run-dir", required=True, help="run directory (config, metrics, checkpoints, outputs)")
    p.add_argument("--resume", action="store_true", help="resume the run in --run-dir from its last checkpoint")
    p.add_argument("--preset", choices=sorted(PRESETS), default="default", help="schedule preset (default: default)")
    p.add_argument("--iterations", type=int, default=None, help="stop after N SGD iterations at most")
    p.add_argument("--seed", type=seed, default=0, help="PRNG seed (default 0)")
    p.add_argument("--no-svdd", action="store_true", help="skip training the Deep SVDD utility u_psi")
    p.add_argument(
        "--obs",
        choices=observations.OBS_TYPES,
        default="state",
        help="state: the set's observations as stored (default); pixels: frames rendered from its states",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    title = "sub-goals (SubgoalConfig: the preset's values unless given)"
    add_dataclass_args(p, SubgoalConfig, "", title=title, defaults={"n_goals": N_GOALS})
    add_dataclass_args(p, svdd.SVDDConfig, "svdd.", title="Deep SVDD (SVDDConfig: the preset's values unless given)")
    return p


def _inputs(
    args: argparse.Namespace,
) -> tuple[SubgoalConfig, svdd.SVDDConfig | None, tj.TrajectorySet, observations.ObsTransform | None]:
    """The configs, the set and its obs transform; ValueError / OSError if bad (the set's own checks are
    `discover`'s)."""
    if args.iterations is not None and args.iterations < 1:
        raise ValueError(f"--iterations must be >= 1, got {args.iterations}")
    svdd_fields = given_fields(args, svdd.SVDDConfig, "svdd.")
    if args.no_svdd and svdd_fields:
        raise InputError(f"--no-svdd skips Deep SVDD, yet --svdd.{next(iter(svdd_fields))} was given")
    cfg = SubgoalConfig.preset(args.preset, **given_fields(args, SubgoalConfig))
    svdd_cfg = None if args.no_svdd else svdd.SVDDConfig.preset(args.preset, **svdd_fields)
    tset = tj.load(args.trajectories, require=("obs",))
    return cfg, svdd_cfg, tset, observations.for_set(tset, args.obs)


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point (see the module docstring). Returns the exit status: 0, or 2 with a message on bad input.

    Every input is validated before anything is written: a bad set (missing, empty, NaN states, a trajectory
    shorter than ``--n-goals``) or a run directory that already holds a run (without ``--resume``) writes nothing.
    """
    args = build_parser().parse_args(argv)
    cfg, svdd_cfg, tset, obs_fn = _inputs(args)
    out = discover(
        tset,
        args.run_dir,
        cfg,
        svdd_cfg,
        trajectories=args.trajectories,
        preset=args.preset,
        iterations=args.iterations,
        seed=args.seed,
        resume=args.resume,
        progress=not args.quiet,
        obs_fn=obs_fn,
    )
    print(json.dumps(out, indent=2))
    return 0
