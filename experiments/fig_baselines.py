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
GPU, each its own curves; a stage two of them need is built by one while the others wait; `--plot-only` at the end
writes the figure; `experiments/fig_gpu.sh baselines` does all of it in one job, and `--list-curves` prints the
TASK/METHOD names). `--budget` is per seed; a small one (`--budget ball_maze=2000 --preset tiny`) makes a CPU smoke
test.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sgd_jax import data, train
from sgd_jax.pipeline import curves, figures, stages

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
    figures.add_common_args(p, list(TASKS), ["ball_maze", "ant_target", "ant_maze"])
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    figures.add_run_args(p)
    figures.add_mode_args(p, "TASK/METHOD")
    p.add_argument("--list-curves", action="store_true", help="print the TASK/METHOD of each curve of --tasks, exit")
    return p.parse_args(argv)


def budgets(args: argparse.Namespace) -> dict[str, int]:
    return figures.budgets(args, {task: spec["budget"] for task, spec in TASKS.items()})


def task_env(args: argparse.Namespace, task: str) -> dict:
    """The task's env options (on the pixel env with ``--pixels``, `figures.task_env`)."""
    return figures.task_env(args, task, TASKS[task]["env"])


def stage_settings(args: argparse.Namespace, task: str) -> dict[str, dict]:
    env = task_env(args, task)
    return {
        "bc": figures.bc_settings(args, task, env),
        "value": figures.value_settings(args, task, env),
        "subgoals": figures.subgoal_settings(args, TASKS[task]["n_goals"], svdd=False, env=env),
    }


def task_stages(args: argparse.Namespace, task: str, set_dir: Path) -> dict[str, stages.StageResult]:
    kinds = set(args.kinds) if args.kinds else stages.needed_kinds(args.methods)
    wanted_stages = {kind: (kind, s) for kind, s in stage_settings(args, task).items() if kind in kinds}
    return figures.ensure_stages(args, task, set_dir, wanted_stages)


def curve_config(args: argparse.Namespace, task: str, method: str, budget: int, st: dict) -> train.TrainConfig:
    kind = stages.METHOD_STAGE.get(method)
    model = st[kind].path if kind else None
    return figures.curve_config(args, task, method, budget, task_env(args, task), st["bc"].path, model)


def wanted(args: argparse.Namespace, task: str, method: str) -> bool:
    return args.only is None or f"{task}/{method}" in args.only


def run_task(args: argparse.Namespace, task: str, set_dir: Path, budget: int) -> None:
    st = task_stages(args, task, set_dir)
    if args.stages_only:
        return
    for method in args.methods:
        if wanted(args, task, method):
            cfg = curve_config(args, task, method, budget, st)
            figures.run_curve(figures.curve_dir(args, task, method), f"{task}/{method}", cfg)


def summarise_task(args: argparse.Namespace, task: str, set_dir: Path, budget: int) -> dict:
    tset = data.load(set_dir)
    summary = figures.set_summary(set_dir, tset)
    discount = train.make_config(task, "a2c", args.preset, env=task_env(args, task), a2c=figures.a2c_fields(args))
    discount = discount.a2c.discount
    out = {
        "set": summary,
        "expert": curves.expert_line(tset, discount),
        "bc": figures.bc_eval(args, stage_settings(args, task)["bc"], summary["fingerprint"]),  # every curve's start
        "budget_env_steps_per_seed": budget,
        "env": task_env(args, task),
        "methods": {},
    }
    for method in args.methods:
        out["methods"][method] = figures.summarise_curve(figures.curve_dir(args, task, method), budget)
    return out


def plot(result: dict, path: Path) -> None:
    rows = []
    for task, res in result["tasks"].items():
        obs = res["env"].get("obs_type", "")
        rows.append({
            "title": f"{task}{' (' + obs + ')' if obs else ''}",
            "curves": [(LABELS[m], entry, res.get("bc")) for m, entry in res["methods"].items()],
            "lines": [("expert (the set's sampled policy)", res["expert"], "--")],
        })  # fmt: skip
    figures.plot_rows(rows, path, f"fig:baselines, mean +- std over seeds, on {result['device']}")


def main(argv: list[str] | None = None) -> int:
    import jax

    args = parse(argv)
    figures.a2c_fields(args)  # a bad --a2c: an error before anything is written
    figures.check_frame_stack(args)
    if args.list_curves:
        print("\n".join(f"{task}/{method}" for task in args.tasks for method in args.methods))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    budget = budgets(args)
    set_dirs = {task: Path(args.sets) / spec["set"] for task, spec in TASKS.items()}
    set_dirs.update({task: Path(d) for task, d in figures.pairs(args.set, "--set", TASKS).items()})
    figures.check_sets(set_dirs, args.tasks)
    if not args.plot_only:
        for task in args.tasks:
            run_task(args, task, set_dirs[task], budget[task])
    if args.stages_only or args.only:  # with --only, other processes may still train: `--plot-only` writes the figure
        return 0
    settings = {
        k: v for k, v in vars(args).items() if k not in ("out", "only", "plot_only", "stages_only", "list_curves")
    }
    result = {"figure": "fig:baselines", "device": jax.devices()[0].device_kind, "settings": settings, "tasks": {}}
    for task in args.tasks:
        result["tasks"][task] = summarise_task(args, task, set_dirs[task], budget[task])
    figures.write_figure(out, "fig_baselines", result, plot)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
