"""The paper's `fig:baselines`: ours (the sub-goal reward without u_psi, eq:extreward) against `value_reward`,
`aggrevated` and `a2c` (BC + sparse), every method starting from the same behaviour-cloned policy.

    python experiments/fig_baselines.py --out runs/fig_baselines [--tasks ball_maze ant_target ant_maze]
        [--budget TASK=STEPS ...] [--seeds 3] [--time-limit SECONDS] [--only TASK/METHOD ...]
        [--stages-only | --plot-only] [--set TASK=DIR ...]

Per task (:data:`TASKS`: its trajectory set, its env options, n_g and its default budget in env steps per seed),
the stages every curve needs are computed once and reused (`sgd_jax.pipeline.stages`, keyed by the set's
fingerprint and the stage's settings, under OUT/stages/): the BC policy, V_hat and the sub-goal model. Each curve is
one training run (`--seeds` seeds as one vmapped program) in OUT/curves/TASK-METHOD/, evaluated every `--eval-every`
chunks (`--eval-episodes` deterministic episodes a seed). Rerunning the script continues every unfinished curve
(`--time-limit` bounds each curve's training in this call, so one job may stop and the next go on) and skips the
finished ones. At the end (or with `--plot-only`) it writes OUT/fig_baselines.json (every point, mean +- std over
seeds and per seed, final values, env steps and wall time to first reach 50% success, the expert's line, the
budget, the card) and OUT/fig_baselines.png (a row per task: success rate and discounted return against env steps).

`--only ball_maze/subgoal ...` trains those curves alone and writes no figure (several processes may then share one
GPU, each its own curves, once the stages exist: run `--stages-only` first, and `--plot-only` at the end;
`experiments/fig_baselines_gpu.sh` does all of it in one job). `--budget` is per seed; a small one (`--budget
ball_maze=2000 --preset tiny`) makes a CPU smoke test.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from sgd_jax import data, train
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.pipeline import curves, stages

#: task -> its set (relative to --sets), env options, n_g, default budget (env steps per seed)
TASKS = {
    "ball_maze": {"set": "ball_maze_mpc", "env": {"obs_type": "state"}, "n_goals": 4, "budget": 10_000_000},
    "ant_target": {"set": "ant_target", "env": {}, "n_goals": 10, "budget": 10_000_000},
    "ant_maze": {"set": "ant_maze_suboptimal", "env": {}, "n_goals": 15, "budget": 50_000_000},
    "point_mass": {"set": "point_mass", "env": {}, "n_goals": 3, "budget": 20_000},
}
#: the methods of the figure (each reads the stage `stages.METHOD_STAGE` names for it; a2c: the sparse reward alone)
METHODS = ("subgoal", "value_reward", "aggrevated", "a2c")
LABELS = {"subgoal": "ours (no u_psi)", "value_reward": "ValueReward", "aggrevated": "AggreVaTeD", "a2c": "A2C (BC)"}


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="results directory (stages/, curves/, the figure and its JSON)")
    p.add_argument("--tasks", nargs="+", default=["ball_maze", "ant_target", "ant_maze"], choices=list(TASKS))
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--sets", default="sets", help="where the tasks' trajectory sets are")
    p.add_argument("--set", action="append", default=[], metavar="TASK=DIR", help="another set for a task")
    p.add_argument("--budget", action="append", default=[], metavar="[TASK=]STEPS", help="env steps per seed")
    p.add_argument("--preset", default="paper", help="network, BC, V_hat and A2C sizes (tiny, default, paper)")
    p.add_argument("--subgoal-preset", default="default", help="sub-goal discovery schedule (tiny, default, paper)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--eval-every", type=int, default=2, help="chunks between evaluations")
    p.add_argument("--eval-episodes", type=int, default=64, help="deterministic episodes a seed per evaluation")
    p.add_argument("--time-limit", type=float, default=0.0, help="seconds each curve may train in this call")
    p.add_argument("--only", nargs="+", default=None, metavar="TASK/METHOD", help="train these curves only")
    p.add_argument("--kinds", nargs="+", default=None, choices=list(stages.KINDS), help="stages to compute (default: "
                   "those the methods need; one process per kind may build a task's stages in parallel)")  # fmt: skip
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--stages-only", action="store_true", help="compute the stages, train nothing")
    mode.add_argument("--plot-only", action="store_true", help="write the figure from the curves as they are")
    return p.parse_args(argv)


def _pairs(items: list[str], what: str) -> dict[str, str]:
    out = {}
    for item in items:
        task, sep, value = item.partition("=")
        if not sep or task not in TASKS:
            raise SystemExit(f"error: {what} {item!r}: expected TASK=VALUE with TASK one of {sorted(TASKS)}")
        out[task] = value
    return out


def budgets(args: argparse.Namespace) -> dict[str, int]:
    plain = [b for b in args.budget if "=" not in b]
    out = {task: int(plain[-1]) if plain else spec["budget"] for task, spec in TASKS.items()}
    out.update({task: int(v) for task, v in _pairs([b for b in args.budget if "=" in b], "--budget").items()})
    for task, steps in out.items():
        if steps <= 0:
            raise SystemExit(f"error: --budget for {task} must be positive, got {steps}")
    return out


def stage_settings(args: argparse.Namespace, task: str) -> dict[str, dict]:
    spec = TASKS[task]
    common = {"task": task, "preset": args.preset, "env": spec["env"], "seed": 0}
    return {
        "bc": {**common, "eval_episodes": args.eval_episodes},
        "value": common,
        "subgoals": {"preset": args.subgoal_preset, "n_goals": spec["n_goals"], "svdd": False, "seed": 0},
    }


def task_stages(args: argparse.Namespace, task: str, set_dir: Path) -> dict[str, stages.StageResult]:
    tset = data.load(set_dir)
    root = Path(args.out) / "stages"
    kinds = set(args.kinds) if args.kinds else stages.needed_kinds(args.methods)
    out = {}
    for kind, settings in stage_settings(args, task).items():
        if kind in kinds:
            t0 = time.perf_counter()
            out[kind] = stages.ensure(root, kind, set_dir, settings, tset=tset)
            state = "built" if out[kind].built else "reused"
            print(f"[{task}] stage {kind} {state}: {out[kind].path} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return out


def curve_config(args: argparse.Namespace, task: str, method: str, budget: int, st: dict) -> train.TrainConfig:
    kind = stages.METHOD_STAGE.get(method)
    reward = {"model_dir": str(st[kind].path)} if kind else {}
    section = {
        "init_policy": str(st["bc"].path),
        "seeds": args.seeds,
        "total_steps": budget * args.seeds,
        "eval_every": args.eval_every,
        "eval_episodes": args.eval_episodes,
        "time_limit": args.time_limit,
    }
    return train.make_config(task, method, args.preset, train=section, env=TASKS[task]["env"], reward=reward)


def wanted(args: argparse.Namespace, task: str, method: str) -> bool:
    return args.only is None or f"{task}/{method}" in args.only


def run_task(args: argparse.Namespace, task: str, set_dir: Path, budget: int) -> None:
    st = task_stages(args, task, set_dir)
    if args.stages_only:
        return
    for method in args.methods:
        if not wanted(args, task, method):
            continue
        cfg = curve_config(args, task, method, budget, st)
        status = curves.run_curve(Path(args.out) / "curves" / f"{task}-{method}", cfg)
        print(json.dumps({"curve": f"{task}/{method}", **status}), flush=True)


def _set_summary(tset: data.TrajectorySet) -> dict:
    return {k: v for k, v in data.summary(tset).items() if k != "fields"}


def summarise_task(args: argparse.Namespace, task: str, set_dir: Path, budget: int) -> dict:
    tset = data.load(set_dir)
    root = Path(args.out) / "stages"
    fp = data.fingerprint(tset)
    settings = stage_settings(args, task)
    bc_dir = stages.stage_dir(root, "bc", settings["bc"], fp)
    record = bc_dir / stages.STAGE_FILE
    bc = json.loads(record.read_text())["result"].get("eval") if record.is_file() else None
    discount = train.make_config(task, "a2c", args.preset, env=TASKS[task]["env"]).a2c.discount
    out = {
        "set": {"path": str(set_dir), "fingerprint": fp, **_set_summary(tset)},
        "expert": curves.expert_line(tset, discount),
        "bc": None if bc is None else {k: bc[k] for k in curves.METRICS},  # the BC policy: every curve's start
        "budget_env_steps_per_seed": budget,
        "env": TASKS[task]["env"],
        "methods": {},
    }
    for method in args.methods:
        run = Path(args.out) / "curves" / f"{task}-{method}"
        if not (run / "config.json").is_file():
            out["methods"][method] = {"status": "not run"}
            continue
        seeds = train.load_run_config(run).seeds
        curve = curves.read_curve(run, seeds)
        final = {k: {"mean": curve[k]["mean"][-1], "std": curve[k]["std"][-1]} for k in curves.METRICS} if curve[
            "env_steps"] else None  # fmt: skip
        out["methods"][method] = {
            "status": "complete" if curves.is_complete(run, budget * seeds) else "partial",
            "run_dir": str(run),
            "seeds": seeds,
            "final": final,
            "first_50pct_success": curves.first_reaching(curve, 0.5),
            "curve": curve,
        }
    return out


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = list(result["tasks"])
    fig, axes = plt.subplots(len(tasks), 2, figsize=(11, 3.6 * len(tasks)), squeeze=False)
    for row, task in enumerate(tasks):
        res = result["tasks"][task]
        for col, key in enumerate(("success_rate", "discounted_return")):
            ax = axes[row][col]
            for method, entry in res["methods"].items():
                curve = entry.get("curve")
                if not curve or not curve["env_steps"]:
                    continue
                x = [0] + curve["env_steps"]
                start = [res["bc"][key]] if res.get("bc") and key in res["bc"] else [float("nan")]
                mean = start + curve[key]["mean"]
                std = [0.0] + curve[key]["std"]
                lo = [m - s for m, s in zip(mean, std, strict=True)]
                hi = [m + s for m, s in zip(mean, std, strict=True)]
                (line,) = ax.plot(x, mean, label=f"{LABELS[method]} ({entry['status']})")
                ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2)
                if key == "success_rate":  # the sampled policy as it trains (recent episodes, seeds pooled)
                    train_sr = [float("nan") if v is None else v for v in curve["train_success_rate"]]
                    ax.plot(curve["env_steps"], train_sr, ls=":", color=line.get_color())
            ax.axhline(res["expert"][key], color="k", ls="--", lw=1, label="expert (the set's sampled policy)")
            obs = res["env"].get("obs_type", "")
            what = key.replace("_", " ") + (" (solid: mode; dotted: sampled, in training)" if col == 0 else " (mode)")
            ax.set_title(f"{task}{' (' + obs + ')' if obs else ''}: {what}", fontsize=9)
            ax.set_xlabel("env steps per seed")
            ax.grid(alpha=0.3)
            if col == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"fig:baselines, mean +- std over seeds, on {result['device']}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    import jax

    args = parse(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    budget = budgets(args)
    set_dirs = {task: Path(args.sets) / spec["set"] for task, spec in TASKS.items()}
    set_dirs.update({task: Path(d) for task, d in _pairs(args.set, "--set").items()})
    for task in args.tasks:
        if not (set_dirs[task] / data.META_FILE).is_file():
            raise SystemExit(f"error: {task}'s trajectory set {set_dirs[task]} does not exist (see the README's sets)")
    if not args.plot_only:
        for task in args.tasks:
            run_task(args, task, set_dirs[task], budget[task])
    if args.stages_only or args.only:  # with --only, other processes may still train: `--plot-only` writes the figure
        return 0
    settings = {k: v for k, v in vars(args).items() if k not in ("out", "only", "plot_only", "stages_only")}
    result = {"figure": "fig:baselines", "device": jax.devices()[0].device_kind, "settings": settings, "tasks": {}}
    for task in args.tasks:
        result["tasks"][task] = summarise_task(args, task, set_dirs[task], budget[task])
    atomic_write_text(out / "fig_baselines.json", json.dumps(jsonable(result), indent=2) + "\n")
    plot(result, out / "fig_baselines.png")
    print(f"wrote {out / 'fig_baselines.json'} and {out / 'fig_baselines.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
