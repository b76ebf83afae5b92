"""Compare the two terminal potentials of the sub-goal reward (`terminal_potential`: goal_partition vs zero).

With Phi = 0 at every terminal (Ng et al.'s condition for policy invariance) finishing from the last sub-goal pays
gamma * 0 - (n_g - 1) at once, so an agent that has learnt to climb the sub-goals may learn to hover short of the
goal; "goal_partition" makes the goal its own partition (Phi = n_g on success, 0 on a failure terminal). This trains
the `subgoal` method (sparse task reward + the shaped reward) once with each, from the same sub-goal model, the same
seeds and config, and reports success rate and episode length over training.

    python experiments/terminal_potential.py --task point_mass --out runs/terminal_potential   # CPU, minutes
    python experiments/terminal_potential.py --task ball_maze --trajectories SET --preset paper --out DIR  # GPU

Without `--trajectories` the set comes from a dense-reward expert trained, exported and rolled out here first
(`python -m sgd_jax.experts`); without `--model-dir` the sub-goal model is learnt from the set
(`python -m sgd_jax.subgoals`). Writes OUT/comparison.json (final metrics per option and per seed, and the curves).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path


def sh(*args: str) -> None:
    print("$", " ".join(args), file=sys.stderr, flush=True)
    subprocess.run([sys.executable, "-m", *args], check=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="point_mass")
    p.add_argument("--out", required=True, help="output directory (runs and comparison.json)")
    p.add_argument("--trajectories", default=None, help="a trajectory set (default: an expert's, made here)")
    p.add_argument("--model-dir", default=None, help="a python -m sgd_jax.subgoals run (default: learnt here)")
    p.add_argument("--episodes", type=int, default=100, help="trajectories of the expert set made here")
    p.add_argument("--n-goals", type=int, default=4, help="n_g")
    p.add_argument("--subgoal-preset", default="tiny", help="python -m sgd_jax.subgoals preset")
    p.add_argument("--preset", default="default", help="training preset of the compared runs")
    p.add_argument("--seeds", type=int, default=3, help="seeds per option (vmapped)")
    p.add_argument("--total-steps", type=int, default=None, help="env steps per run (summed over seeds)")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tset = args.trajectories
    if tset is None:
        expert = out / "expert"
        if not (expert / "config.json").exists():
            sh("sgd_jax.experts", "train", "--task", args.task, "--preset", args.preset, "--run-dir", str(expert))
        tset = str(out / "expert_set")
        if not Path(tset).exists():
            sh("sgd_jax.experts", "rollout", "--run-dir", str(expert), "--episodes", str(args.episodes), "--out", tset)
    model = args.model_dir
    if model is None:
        model = str(out / "subgoals")
        if not (Path(model) / "config.json").exists():
            sh(
                "sgd_jax.subgoals",
                "--trajectories",
                tset,
                "--n-goals",
                str(args.n_goals),
                "--run-dir",
                model,
                "--preset",
                args.subgoal_preset,
                "--quiet",
            )
    from sgd_jax import loop

    report: dict = {"task": args.task, "trajectories": tset, "model_dir": model, "seeds": args.seeds, "options": {}}
    for option in ("goal_partition", "zero", "sparse_only"):
        run = out / ("sparse" if option == "sparse_only" else f"subgoal-{option}")
        if not (run / "config.json").exists():
            cmd = [
                "sgd_jax.train",
                "--task",
                args.task,
                "--preset",
                args.preset,
                "--seeds",
                str(args.seeds),
                "--run-dir",
                str(run),
                "--quiet",
            ]
            if option == "sparse_only":  # the reference: the task's sparse reward alone, same config and seeds
                cmd += ["--method", "sparse"]
            else:
                cmd += [
                    "--method",
                    "subgoal",
                    "--reward-kw",
                    f"model_dir={json.dumps(model)}",
                    "--reward-kw",
                    f"terminal_potential={json.dumps(option)}",
                ]
            if args.total_steps:
                cmd += ["--total-steps", str(args.total_steps)]
            sh(*cmd)
        lines = loop.read_metrics(run)
        tail = lines[-max(1, len(lines) // 10) :]  # the last tenth of training

        def mean(key, rows=tail):
            vals = [r[key] for r in rows if r.get(key) is not None]
            return sum(vals) / len(vals) if vals else None

        report["options"][option] = {
            "run_dir": str(run),
            "final_tenth": {k: mean(k) for k in ("success_rate", "return", "episode_length", "dense_return")},
            "final_per_seed": lines[-1].get("per_seed", {}),
            "curve": [{k: r.get(k) for k in ("units", "success_rate", "episode_length")} for r in lines],
        }
    (out / "comparison.json").write_text(json.dumps(report, indent=2) + "\n")
    for option, rep in report["options"].items():
        print(option, json.dumps(rep["final_tenth"]), file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
