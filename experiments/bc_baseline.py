"""Behaviour cloning on every trajectory set, then the `a2c` baseline (BC + sparse reward) from each cloned policy.

    python experiments/bc_baseline.py --out runs/bc_baseline --preset paper --budget 5000000 --seeds 3

For each set (`--names`; default five: the committed experts' ant_target, ant_maze_optimal, ant_maze_suboptimal
and ball_maze_rl sets and the ball_maze MPC set, ball_maze on states; also ball_maze_rl_sampled and
ball_maze_rl_slow, the first RL expert's set, the `ball_maze_rl` of results recorded before 2026-12-24): the set is
recorded if `--sets` lacks it (`python -m sgd_jax.experts sets` / `mpc`; one there under a paper set's name must be
the set that name now means, `sgd_jax.experts.rl.check_paper_set`), a policy is cloned from it
(`sgd_jax.train.pretrain`, 64 evaluation episodes), and A2C trains from that policy on the sparse reward for
`--budget` env steps a seed (`--seeds` seeds as one vmapped program), then its deterministic policy is evaluated (64
episodes a seed).
`--clip-sweep` also clones ant_target with `bc.action_clip` 1e-6 beside the default 1e-3.

Every stage writes its own run directory under OUT/NAME/ and is skipped when complete, and the A2C runs resume
(`--time-limit` bounds one call), so the script can be rerun until done. OUT/summary.json holds every number with the
device it ran on.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np

from sgd_jax import data, train
from sgd_jax.agents.bc import BCConfig
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.experts import mpc, rl
from sgd_jax.train.pretrain import pretrain

STATES = {"obs_type": "state"}
#: set name -> (task, env overrides)
SETS = {
    "ant_target": ("ant_target", {}),
    "ant_maze_optimal": ("ant_maze", {}),
    "ant_maze_suboptimal": ("ant_maze", {}),
    "ball_maze_rl": ("ball_maze", STATES),
    "ball_maze_rl_sampled": ("ball_maze", STATES),
    "ball_maze_rl_slow": ("ball_maze", STATES),
    "ball_maze_mpc": ("ball_maze", STATES),
}
DEFAULT_NAMES = ["ant_target", "ant_maze_optimal", "ant_maze_suboptimal", "ball_maze_rl", "ball_maze_mpc"]


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="results directory (one sub-directory per set)")
    p.add_argument("--sets", default="sets", help="where the trajectory sets are (recorded there when missing)")
    p.add_argument("--names", nargs="+", default=DEFAULT_NAMES, choices=list(SETS), help="sets to run")
    p.add_argument("--preset", default="paper", help="network, BC and A2C sizes (tiny, default, paper)")
    p.add_argument("--budget", type=int, default=5_000_000, help="A2C env steps per seed")
    p.add_argument("--seeds", type=int, default=3, help="A2C seeds (one vmapped program)")
    p.add_argument("--episodes", type=int, default=None, help="trajectories per recorded set (default: the paper's)")
    p.add_argument("--eval-episodes", type=int, default=64, help="evaluation episodes (BC; A2C per seed)")
    p.add_argument("--time-limit", type=float, default=0.0, help="seconds one A2C run may take in this call")
    p.add_argument("--clip-sweep", action="store_true", help="also clone ant_target with bc.action_clip 1e-6")
    p.add_argument("--mpc-preset", default="paper", help="preset of the MPC set when it is recorded")
    p.add_argument("--batch-size", type=int, default=64, help="episodes simulated at once when recording a set")
    p.add_argument(
        "--stages", nargs="+", default=["bc", "a2c"], choices=["bc", "a2c"], help="bc: record + clone; a2c: RL"
    )
    return p.parse_args(argv)


def ensure_set(args: argparse.Namespace, name: str) -> Path:
    path = Path(args.sets) / name
    if (path / data.META_FILE).is_file():
        if name in rl.PAPER_SETS:
            rl.check_paper_set(path, name)  # not a set recorded before its entry changed
        return path
    t0 = time.perf_counter()
    if name == "ball_maze_mpc":
        overrides = {"episodes": args.episodes} if args.episodes else {}
        tset = mpc.generate_mpc_set(mpc.preset(args.mpc_preset, **overrides), jax.random.PRNGKey(0))
        data.save(tset, path)
    else:
        rl.regenerate_sets(args.sets, [name], episodes=args.episodes, batch_size=args.batch_size)
    print(f"[{name}] recorded in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return path


def clone(args: argparse.Namespace, name: str, set_dir: Path, run: Path, **bc_kw) -> dict:
    if (run / "eval.json").is_file():
        return json.loads((run / "eval.json").read_text())
    task, env = SETS[name]
    t0 = time.perf_counter()
    summary = pretrain(
        task,
        set_dir,
        run,
        preset=args.preset,
        bc_cfg=BCConfig.preset(args.preset, **bc_kw),
        env=env,
        eval_episodes=args.eval_episodes,
        resume=run.exists(),
    )
    summary["wall_s"] = time.perf_counter() - t0
    atomic_write_text(run / "eval.json", json.dumps(jsonable(summary), indent=2) + "\n")
    return summary


def a2c(args: argparse.Namespace, name: str, policy: Path, run: Path) -> dict:
    task, env = SETS[name]
    section = {
        "init_policy": str(policy),
        "seeds": args.seeds,
        "total_steps": args.budget * args.seeds,
        "eval_episodes": args.eval_episodes,
        "time_limit": args.time_limit,
    }
    cfg = train.make_config(task, "a2c", args.preset, train=section, env=env)
    t0 = time.perf_counter()
    result = train.train(cfg, run, resume=run.exists(), progress=True)
    wall = time.perf_counter() - t0
    out = {"units": result.units, "complete": result.units >= cfg.total_steps, "wall_s_this_call": wall}
    out["train"] = {k: v for k, v in result.metrics.items() if k.startswith("recent/") or k == "per_seed"}
    cached = run / "final_eval.json"
    if out["complete"] and cached.is_file():  # evaluated once: a rerun reports the same numbers, not a re-evaluation
        out["eval"] = json.loads(cached.read_text())
    elif out["complete"]:
        fns, _ = train.build(cfg)
        keys = jax.random.split(jax.random.PRNGKey(cfg.seed + 7919), cfg.seeds)
        res = jax.device_get(fns.evaluate_fn(result.state.params, result.state.obs_stats, keys))
        out["eval"] = {
            "success_rate_per_seed": np.mean(res.success, axis=1).tolist(),
            "discounted_return_per_seed": np.mean(res.discounted_return, axis=1).tolist(),
            "episode_length_per_seed": np.mean(res.length, axis=1).tolist(),
            **train.summarise_eval(res),
        }
        atomic_write_text(cached, json.dumps(jsonable(out["eval"]), indent=2) + "\n")
    return out


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary_path = out / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    summary["device"] = jax.devices()[0].device_kind
    summary["settings"] = {k: v for k, v in vars(args).items() if k != "out"}
    for name in args.names:
        entry = summary.setdefault("sets", {}).setdefault(name, {})
        if "bc" in args.stages:
            set_dir = ensure_set(args, name)
            entry["set"] = {k: v for k, v in data.summary(data.load(set_dir)).items() if k != "fields"}
            entry["bc"] = clone(args, name, set_dir, out / name / "bc")
            if name == "ant_target" and args.clip_sweep:
                entry["bc_clip_1e-6"] = clone(args, name, set_dir, out / name / "bc_clip1e-6", action_clip=1e-6)
            atomic_write_text(summary_path, json.dumps(jsonable(summary), indent=2) + "\n")
            print(json.dumps({name: {"bc": entry["bc"]["eval"]}}), flush=True)
        if "a2c" in args.stages:
            entry["a2c"] = a2c(args, name, out / name / "bc", out / name / "a2c")
            atomic_write_text(summary_path, json.dumps(jsonable(summary), indent=2) + "\n")
            print(json.dumps({name: {"a2c": entry["a2c"].get("eval")}}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
