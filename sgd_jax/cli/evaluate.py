"""Evaluation of a trained run: success rate and returns of its policy from a checkpoint, and a rollout video.

    python -m sgd_jax.evaluate --run-dir DIR [--episodes N] [--step S|best] [--sample] [--video FILE.mp4]

(or `sgd-evaluate ...`).
Loads the latest checkpoint (or `--step`), rebuilds the run's env and networks from its config.json, runs
`--episodes` fresh episodes per seed with the deterministic policy (its mode; `--sample` samples instead), writes
`DIR/eval/eval_<step>.json` and prints a summary to stderr.

Video (`--video`): one episode of seed 0 (`sgd_jax.train.evaluate.render_video`: the task's own frames, else
MuJoCo's OpenGL renderer, `MUJOCO_GL=egl` by default, `osmesa` for software rendering). If no OpenGL context can be
created, the video part alone fails with one line `error: ...` and exit status 3 (the evaluation JSON is still
written); an mp4 needs mediapy or imageio with ffmpeg (`pip install -e ".[video]"`), else the frames are written as
PNGs. A bad run directory or flag is one line `error: ...`, exit status 2 (`sgd_jax.cli.errors`).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from sgd_jax.cli.args import seed
from sgd_jax.cli.errors import EXIT_ENVIRONMENT, EXIT_INPUT, ArgumentParser, InputError, prog, run_command

__all__ = ["EXIT_BAD_ARGS", "EXIT_NO_VIDEO", "build_parser", "main"]

EXIT_BAD_ARGS, EXIT_NO_VIDEO = EXIT_INPUT, EXIT_ENVIRONMENT


def build_parser() -> argparse.ArgumentParser:
    """The evaluate CLI's parser."""
    parser = ArgumentParser(prog=prog("sgd_jax.evaluate", "sgd-evaluate"), description=__doc__.split("\n")[0])
    parser.add_argument("--run-dir", required=True, help="the run directory (config.json, checkpoints/)")
    parser.add_argument(
        "--episodes", type=int, default=None, help="episodes per seed (default: the run's eval_episodes)"
    )
    parser.add_argument("--step", default=None, help="checkpoint step, 'latest' (default) or 'best'")
    parser.add_argument("--sample", action="store_true", help="sample actions instead of the policy's mode")
    parser.add_argument("--seed", type=seed, default=0, help="PRNG seed of the evaluation episodes")
    parser.add_argument("--video", default=None, help="also render one episode to this file (e.g. out.mp4)")
    return parser


@run_command
def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; returns the exit status (2: bad input; 3: only the video failed, `sgd_jax.cli.errors`)."""
    args = build_parser().parse_args(argv)
    os.environ.setdefault("MUJOCO_GL", "egl")  # before MuJoCo is first imported; osmesa for software GL
    # Deferred: MuJoCo (imported by brax and the tasks) reads MUJOCO_GL when first imported, so set it first.
    from sgd_jax.train.evaluate import evaluate_state, load_run, render_video

    if args.episodes is not None and args.episodes <= 0:
        raise InputError(f"--episodes must be positive, got {args.episodes}")
    cfg, fns, state, step = load_run(args.run_dir, args.step)
    episodes = args.episodes or cfg.eval_episodes
    summary = evaluate_state(fns, state, episodes, deterministic=not args.sample, seed=args.seed)
    report = {
        "run_dir": str(Path(args.run_dir).absolute()),
        "step": step,
        "episodes_per_seed": episodes,
        "deterministic": not args.sample,
        "seed": args.seed,
        **summary,
    }
    out = Path(args.run_dir) / "eval" / f"eval_{step}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(
        f"{cfg.task}/{cfg.method} step {step}: success {summary['success_rate']:.3f}, return {summary['return']:.4g}, "
        f"dense return {summary['dense_return']:.4g}, length {summary['episode_length']:.1f} over "
        f"{summary['episodes']} episodes; wrote {out}",
        file=sys.stderr,
    )
    if args.video:  # a VideoError (an EnvironmentProblem) is exit status 3, after the JSON above
        print(render_video(fns, state, args.video, deterministic=not args.sample, seed=args.seed), file=sys.stderr)
    return 0
