"""What the figure runners (``experiments/fig_*.py``) share: their command line, budgets and sets, the stages and
curves loop, the summary of a curve, and the JSON and PNG they write.

A figure is panels (one a task), each a few curves; a curve is one method trained from one set's BC policy with one
stage's reward model, in OUT/curves/NAME/ (``sgd_jax.pipeline.curves``), the stages under OUT/stages/
(``sgd_jax.pipeline.stages``, keyed by their settings and the set's fingerprint, so curves of one figure that need
the same stage share it). :func:`add_common_args` is the flags every runner takes; :func:`budgets` and :func:`pairs`
read ``--budget [TASK=]STEPS`` and ``--set KEY=DIR`` with errors that name what is expected; :func:`ensure_stages`,
:func:`curve_config` and :func:`run_curve` train; :func:`summarise_curve` and :func:`bc_eval` read back;
:func:`write_figure` writes the JSON (atomically) and :func:`plot_rows` (``sgd_jax.pipeline.plots``) the PNG.

:func:`run_figure` is the whole runner of a figure given as :class:`Curve` specs per panel (``fig_subgoals``,
``fig_oncl``, ``fig_expert_comp``); ``fig_baselines`` uses the parts directly, its stage settings and curve
directories unchanged.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax import data, train
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.core.values import value_parser
from sgd_jax.pipeline import curves, stages
from sgd_jax.pipeline.plots import plot_rows

__all__ = [
    "Curve",
    "add_common_args",
    "frame_stack",
    "bc_eval",
    "bc_settings",
    "budgets",
    "check_frame_stack",
    "curve_dir",
    "curve_config",
    "ensure_stages",
    "final_distribution",
    "pairs",
    "plot_rows",
    "run_curve",
    "run_figure",
    "set_summary",
    "subgoal_settings",
    "summarise_curve",
    "task_env",
    "write_figure",
]

#: the paper's budgets (env steps per seed) of each task, and the pure-JAX test task's
BUDGETS = {"ball_maze": 10_000_000, "ant_target": 10_000_000, "ant_maze": 50_000_000, "point_mass": 20_000}


def add_common_args(p: argparse.ArgumentParser, tasks: list[str], default_tasks: list[str]) -> None:
    """The flags every figure runner takes (its own, such as fig_baselines' --methods, it adds itself)."""
    p.add_argument("--out", required=True, help="results directory (stages/, curves/, the figure and its JSON)")
    p.add_argument("--tasks", nargs="+", default=default_tasks, choices=tasks)


def add_run_args(p: argparse.ArgumentParser, set_help: str = "another set for a task", set_metavar: str = "TASK=DIR"):
    p.add_argument("--sets", default="sets", help="where the tasks' trajectory sets are")
    p.add_argument("--set", action="append", default=[], metavar=set_metavar, help=set_help)
    p.add_argument("--budget", action="append", default=[], metavar="[TASK=]STEPS", help="env steps per seed")
    p.add_argument("--preset", default="paper", help="network, BC, V_hat and A2C sizes (tiny, default, paper)")
    p.add_argument("--subgoal-preset", default="default", help="sub-goal discovery schedule (tiny, default, paper)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--eval-every", type=int, default=2, help="chunks between evaluations")
    p.add_argument("--eval-episodes", type=int, default=64, help="deterministic episodes a seed per evaluation")
    p.add_argument("--time-limit", type=float, default=0.0, help="seconds each curve may train in this call")
    p.add_argument(
        "--pixels",
        action="store_true",
        help="a task that renders frames from its states (ball_maze) "
        "learns and acts on them: sub-goals, u_psi, V_hat and BC on the frames, RL on the pixel env",
    )
    p.add_argument("--frame-stack", type=int, default=4, help="with --pixels, the frames the policy sees")
    p.add_argument("--a2c", action="append", default=[], metavar="FIELD=VALUE",
                   help="an A2C field of every curve over the preset's (e.g. unroll_length=20 gae_lambda=1.0 as two "
                   "flags); not the observation normaliser's, which the BC stage shares")  # fmt: skip


def add_mode_args(p: argparse.ArgumentParser, only_metavar: str) -> None:
    p.add_argument("--only", nargs="+", default=None, metavar=only_metavar, help="train these curves only")
    p.add_argument("--kinds", nargs="+", default=None, choices=list(stages.KINDS), help="stages to compute (default: "
                   "those the methods need; one process per kind may build a task's stages in parallel)")  # fmt: skip
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--stages-only", action="store_true", help="compute the stages, train nothing")
    mode.add_argument("--plot-only", action="store_true", help="write the figure from the curves as they are")


def pairs(items: list[str], what: str, keys, name: str = "TASK") -> dict[str, str]:
    """``NAME=VALUE`` items as a dict; a SystemExit naming `what` and the valid keys on anything else."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in keys or not value:
            raise SystemExit(f"error: {what} {item!r}: expected {name}=VALUE with {name} one of {sorted(keys)}")
        out[key] = value
    return out


def _typed(name: str, kind: Any, value: str) -> Any:
    parse, metavar = value_parser(kind)
    try:
        return parse(value)
    except (ValueError, argparse.ArgumentTypeError):
        raise SystemExit(f"error: --a2c {name}={value!r}: expected {metavar}") from None


def a2c_fields(args: argparse.Namespace) -> dict[str, Any]:
    """The ``--a2c FIELD=VALUE`` overrides as typed A2C fields; a SystemExit naming a bad field or value."""
    import typing

    from sgd_jax.agents.a2c import A2CConfig

    hints = typing.get_type_hints(A2CConfig)
    names = sorted(f.name for f in dataclasses.fields(A2CConfig) if f.name not in curves.BC_SHARED_A2C)
    out = {}
    for item in args.a2c:
        name, sep, value = item.partition("=")
        name = name.replace("-", "_")
        if name in curves.BC_SHARED_A2C:
            raise SystemExit(f"error: --a2c {name} is shared with the BC stage and cannot be set for the curves alone")
        if not sep or name not in names or not value:
            raise SystemExit(f"error: --a2c {item!r}: expected FIELD=VALUE with FIELD one of {names}")
        out[name] = _typed(name, hints[name], value)
    return out


def _steps(value: str, task: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise SystemExit(f"error: --budget for {task}: {value!r} is not a whole number of env steps") from None


def budgets(args: argparse.Namespace, defaults: Mapping[str, int]) -> dict[str, int]:
    """Env steps per seed of each task: `defaults`, a plain ``--budget STEPS`` for all, ``TASK=STEPS`` for one."""
    plain = [b for b in args.budget if "=" not in b]
    out = {task: _steps(plain[-1], task) if plain else int(steps) for task, steps in defaults.items()}
    out.update({t: _steps(v, t) for t, v in pairs([b for b in args.budget if "=" in b], "--budget", defaults).items()})
    for task, steps in out.items():
        if steps <= 0:
            raise SystemExit(f"error: --budget for {task} must be positive, got {steps}")
    return out


def check_sets(set_dirs: Mapping[str, Path], needed, defaults: Mapping[str, str] | None = None) -> None:
    """Every `needed` set exists; one read from its default place under a paper set's name (`defaults`: key -> the
    set's name, for the keys no ``--set`` gave) is the set that name now means
    (`sgd_jax.experts.rl.check_paper_set`)."""
    from sgd_jax.experts.rl import PAPER_SETS, check_paper_set

    for key in needed:
        if not (Path(set_dirs[key]) / data.META_FILE).is_file():
            raise SystemExit(f"error: {key}'s trajectory set {set_dirs[key]} does not exist (see the README's sets)")
        name = (defaults or {}).get(key)
        if name in PAPER_SETS:
            try:
                check_paper_set(set_dirs[key], name)
            except ValueError as e:
                raise SystemExit(f"error: {key}'s trajectory set {e}") from None


def _on_pixels(args: argparse.Namespace, task: str) -> bool:
    """``--pixels`` was given and the task renders its frames from the set's states (`observations.RENDERERS`)."""
    from sgd_jax.data.observations import RENDERERS

    return bool(getattr(args, "pixels", False)) and task in RENDERERS


def task_env(args: argparse.Namespace, task: str, env: Mapping[str, Any]) -> dict:
    """A panel's env options: `env` (the figure's for `task`), on the pixel env with ``--pixels`` where the task can
    render its frames from the set's states (`sgd_jax.data.observations.RENDERERS`)."""
    return {**env, "obs_type": "pixels"} if _on_pixels(args, task) else dict(env)


def frame_stack(args: argparse.Namespace, env: Mapping[str, Any]) -> int:
    """The policy's frame stack: ``--frame-stack`` on a pixel env, 1 (none) on states."""
    return int(getattr(args, "frame_stack", 1)) if env.get("obs_type") == "pixels" else 1


def curve_dir(args: argparse.Namespace, task: str, name: str) -> Path:
    """Where a curve trains: OUT/curves/TASK-NAME, with ``-pixels`` for a task ``--pixels`` puts on frames (a state
    curve and a pixel curve of one OUT never share a directory, nor are read as each other)."""
    return Path(args.out) / "curves" / f"{task}-{name}{'-pixels' if _on_pixels(args, task) else ''}"


def check_frame_stack(args: argparse.Namespace) -> None:
    """``--frame-stack`` must be a positive count (checked before any stage is built)."""
    if int(getattr(args, "frame_stack", 1)) < 1:
        raise SystemExit(f"error: --frame-stack must be >= 1, got {args.frame_stack}")


def bc_settings(args: argparse.Namespace, task: str, env: Mapping[str, Any]) -> dict:
    """:func:`stages.bc_settings` with the figure's preset, evaluation episodes and (pixels) frame stack."""
    return stages.bc_settings(task, args.preset, env, args.eval_episodes, frame_stack=frame_stack(args, env))


def value_settings(args: argparse.Namespace, task: str, env: Mapping[str, Any]) -> dict:
    """:func:`stages.value_settings` with the figure's preset."""
    return stages.value_settings(task, args.preset, env)


def subgoal_settings(args: argparse.Namespace, n_goals: int, svdd: bool, env: Mapping[str, Any] | None = None) -> dict:
    """:func:`stages.subgoal_settings` with the figure's sub-goal preset."""
    return stages.subgoal_settings(args.subgoal_preset, n_goals, svdd, env)


def ensure_stages(
    args: argparse.Namespace, label: str, set_dir: Path, settings: Mapping[str, tuple[str, dict]], tset=None
) -> dict[str, stages.StageResult]:
    """Each named stage `name -> (kind, settings)` of the set at `set_dir` whose kind `args.kinds` lets through."""
    tset = tset if tset is not None else data.load(set_dir)
    root = Path(args.out) / "stages"
    out = {}
    for name, (kind, stage) in settings.items():
        if args.kinds and kind not in args.kinds:
            continue
        t0 = time.perf_counter()
        out[name] = stages.ensure(root, kind, set_dir, stage, tset=tset)
        state = "built" if out[name].built else "reused"
        print(f"[{label}] stage {name} {state}: {out[name].path} ({time.perf_counter() - t0:.1f} s)", flush=True)
    return out


def curve_config(
    args: argparse.Namespace, task: str, method: str, budget: int, env: Mapping[str, Any], bc: Path, model: Path | None
) -> train.TrainConfig:
    """The training run of one curve (:func:`curves.rl_config`): `method` from the BC policy at `bc`, its reward
    reading `model` (or none), `budget` env steps a seed, the figure's seeds, evaluations and time limit."""
    return curves.rl_config(
        task, method, args.preset, env=dict(env), bc=bc, model=model, seeds=args.seeds,
        total_steps=budget * args.seeds, a2c=a2c_fields(args), eval_every=args.eval_every,
        eval_episodes=args.eval_episodes, time_limit=args.time_limit, frame_stack=frame_stack(args, env),
    )  # fmt: skip


def run_curve(run_dir: Path, name: str, cfg: train.TrainConfig) -> dict:
    status = curves.run_curve(run_dir, cfg)
    print(json.dumps({"curve": name, **status}), flush=True)
    return status


def set_summary(set_dir: Path, tset: data.TrajectorySet) -> dict:
    summary = {k: v for k, v in data.summary(tset).items() if k != "fields"}
    return {"path": str(set_dir), "fingerprint": data.fingerprint(tset), **summary}


def bc_eval(args: argparse.Namespace, settings: dict, fingerprint: str) -> dict | None:
    """The BC stage's evaluation (every curve's start), None while it is not built."""
    record = stages.stage_dir(Path(args.out) / "stages", "bc", settings, fingerprint) / stages.STAGE_FILE
    bc = json.loads(record.read_text())["result"].get("eval") if record.is_file() else None
    return None if bc is None else {k: bc[k] for k in curves.METRICS}


def summarise_curve(run: Path, budget: int) -> dict:
    """A curve as the JSON holds it: status, seeds, final mean +- std, first 50% success, every point."""
    if not (run / "config.json").is_file():
        return {"status": "not run"}
    seeds = train.load_run_config(run).seeds
    curve = curves.read_curve(run, seeds)
    final = {k: {"mean": curve[k]["mean"][-1], "std": curve[k]["std"][-1]} for k in curves.METRICS} if curve[
        "env_steps"] else None  # fmt: skip
    return {
        "status": "complete" if curves.is_complete(run, budget * seeds) else "partial",
        "run_dir": str(run),
        "seeds": seeds,
        "final": final,
        "first_50pct_success": curves.first_reaching(curve, 0.5),
        "curve": curve,
    }


def final_distribution(run: Path, key: str, episodes: int, values: list[int]) -> dict | None:
    """How often each of `values` is the `key` metric of the last step of an episode (e.g. ball_maze's ``ring``)
    under the run's latest checkpoint, `episodes` deterministic episodes a seed: {"step", "episodes", "key",
    "values", "per_seed" [seeds][values] (fractions), "mean", "std"}, and the same over `episodes` episodes of the
    policy's sampled actions under "sampled" (as it trained; on ball_maze the two differ widely). Cached in
    RUN/final_KEY.json per checkpoint step; None without a checkpoint or when the task does not report `key`."""
    from sgd_jax.train import evaluate

    ckpt = run / "checkpoints"
    if not ckpt.is_dir() or not any(ckpt.iterdir()):
        return None
    _, checkpointer = evaluate.open_training_run(run, user="the figure runner")
    try:
        latest = evaluate.resolve_step(checkpointer, None)
    finally:
        checkpointer.close()
    cache = run / f"final_{key}.json"
    if cache.is_file():
        cached = json.loads(cache.read_text())
        if cached.get("step") == latest and cached.get("episodes") == episodes and "sampled" in cached:
            return cached
    import jax

    cfg, fns, state, step = evaluate.load_run(run, latest, user="the figure runner")

    keys = jax.random.split(jax.random.PRNGKey(cfg.seed + 104729), cfg.seeds)
    parts = {}
    for deterministic in (True, False):
        rollout = evaluate.rollout_fn(fns, episodes, deterministic=deterministic)
        result = jax.device_get(rollout(state.params, state.obs_stats, keys))
        if key not in result.final:
            return None
        final = np.asarray(result.final[key])  # [seeds, episodes]
        frac = np.stack([(final == v).mean(axis=1) for v in values], axis=1)  # [seeds, values]
        parts[deterministic] = {"per_seed": frac.tolist(), "mean": frac.mean(axis=0).tolist(),
                                "std": frac.std(axis=0).tolist()}  # fmt: skip
    out = {"step": int(step), "episodes": episodes, "key": key, "values": list(values), **parts[True],
           "sampled": parts[False]}  # fmt: skip
    atomic_write_text(cache, json.dumps(out, indent=2) + "\n")
    return out


def write_figure(out: Path, stem: str, result: dict, plot: Callable[[dict, Path], None]) -> None:
    """OUT/STEM.json (atomically) and OUT/STEM.png."""
    atomic_write_text(out / f"{stem}.json", json.dumps(jsonable(result), indent=2) + "\n")
    plot(result, out / f"{stem}.png")
    print(f"wrote {out / (stem + '.json')} and {out / (stem + '.png')}", file=sys.stderr)


# -- a figure of Curve specs (fig_subgoals, fig_oncl, fig_expert_comp) -------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Curve:
    """One curve of a panel: `method` trained from the BC policy of the set named `set` (a key of the figure's
    sets: ``--set KEY=DIR`` replaces it), its reward from the sub-goal stage of `n_goals` (with u_psi trained when
    `svdd`) or, for the value methods, from V_hat."""

    method: str
    set: str
    label: str
    n_goals: int | None = None
    svdd: bool = True


@dataclasses.dataclass(frozen=True)
class Figure:
    """A figure: its label (``fig:...``), file stem, sets (key -> directory under --sets), panels (task -> env
    options and curves by name), the expert lines to draw (set keys per panel) and a per-curve extra summary."""

    label: str
    stem: str
    sets: Mapping[str, str]
    env: Mapping[str, Mapping[str, Any]]
    panels: Mapping[str, Mapping[str, Curve]]
    experts: Mapping[str, Mapping[str, str]]
    """task -> {line label: set key}: each set's expert level drawn as a line"""
    default_tasks: tuple[str, ...]
    doc: str
    extra: Callable[[argparse.Namespace, str, str, Path], dict] | None = None
    """(args, task, curve name, run dir) -> more of the curve's summary (fig_oncl: the ring the agent ends in)"""


def parse(fig: Figure, argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=fig.doc.split("\n")[0])
    add_common_args(p, list(fig.panels), list(fig.default_tasks))
    add_run_args(p, set_help=f"another set: KEY one of {sorted(fig.sets)}", set_metavar="KEY=DIR")
    add_mode_args(p, "TASK/CURVE")
    p.add_argument("--list-curves", action="store_true", help="print the TASK/CURVE of each curve of --tasks, exit")
    return p.parse_args(argv)


def _panel_stages(fig: Figure, args, task: str, name: str, c: Curve) -> dict[str, tuple[str, dict]]:
    env = task_env(args, task, fig.env[task])
    out = {"bc": ("bc", bc_settings(args, task, env))}
    kind = stages.METHOD_STAGE.get(c.method)
    if kind == "subgoals":
        out["model"] = ("subgoals", subgoal_settings(args, c.n_goals, c.svdd, env))
    elif kind == "value":
        out["model"] = ("value", value_settings(args, task, env))
    return out


def _check(fig: Figure, args) -> None:
    bad = [o for o in args.only or [] if o.partition("/")[0] not in fig.panels or o.partition("/")[2] not in
           fig.panels[o.partition("/")[0]]]  # fmt: skip
    if bad:
        names = sorted(f"{t}/{c}" for t, cs in fig.panels.items() for c in cs)
        raise SystemExit(f"error: --only {bad}: expected TASK/CURVE, one of {names}")
    if args.seeds <= 0:
        raise SystemExit(f"error: --seeds must be positive, got {args.seeds}")
    check_frame_stack(args)
    a2c_fields(args)


def run_figure(fig: Figure, argv: list[str] | None = None) -> int:
    """The whole runner: stages, then curves (resumed, skipped when complete), then OUT/STEM.{json,png}."""
    import jax

    args = parse(fig, argv)
    _check(fig, args)
    if args.list_curves:
        print("\n".join(f"{t}/{c}" for t in args.tasks for c in fig.panels[t]))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    budget = budgets(args, {t: BUDGETS[t] for t in fig.panels})
    set_dirs = {key: Path(args.sets) / d for key, d in fig.sets.items()}
    given = pairs(args.set, "--set", fig.sets, "KEY")
    set_dirs.update({key: Path(d) for key, d in given.items()})
    used = {c.set for t in args.tasks for c in fig.panels[t].values()}
    check_sets(set_dirs, sorted(used), {key: d for key, d in fig.sets.items() if key not in given})
    tsets = {key: data.load(set_dirs[key]) for key in sorted(used)}
    if not args.plot_only:
        for task in args.tasks:
            for name, c in fig.panels[task].items():
                if args.only is not None and f"{task}/{name}" not in args.only:
                    continue  # another process's curve (a stage two curves share is built once: the second waits)
                st = ensure_stages(args, f"{task}/{name}", set_dirs[c.set], _panel_stages(fig, args, task, name, c),
                                   tset=tsets[c.set])  # fmt: skip
                if args.stages_only:
                    continue
                if "bc" not in st or (stages.METHOD_STAGE.get(c.method) and "model" not in st):
                    print(f"[{task}/{name}] not trained: --kinds left out a stage it needs", flush=True)
                    continue
                model = st["model"].path if "model" in st else None
                env = task_env(args, task, fig.env[task])
                cfg = curve_config(args, task, c.method, budget[task], env, st["bc"].path, model)
                run_curve(curve_dir(args, task, name), f"{task}/{name}", cfg)
    if args.stages_only or args.only:  # with --only, other processes may still train: `--plot-only` writes it
        return 0
    settings = {
        k: v for k, v in vars(args).items() if k not in ("out", "only", "plot_only", "stages_only", "list_curves")
    }
    result = {"figure": fig.label, "device": jax.devices()[0].device_kind, "settings": settings, "tasks": {}}
    for task in args.tasks:
        result["tasks"][task] = _summarise_panel(fig, args, task, budget[task], set_dirs, tsets)
    write_figure(out, fig.stem, result, lambda r, p: _plot(fig, r, p))
    return 0


def _summarise_panel(fig: Figure, args, task: str, budget: int, set_dirs, tsets) -> dict:
    env = task_env(args, task, fig.env[task])
    discount = train.make_config(task, "a2c", args.preset, env=env, a2c=a2c_fields(args)).a2c.discount
    keys = sorted({c.set for c in fig.panels[task].values()} | set(fig.experts.get(task, {}).values()))
    res: dict[str, Any] = {
        "sets": {k: set_summary(set_dirs[k], tsets[k]) for k in keys if k in tsets},
        "experts": {k: curves.expert_line(tsets[k], discount) for k in keys if k in tsets},
        "bc": {},
        "budget_env_steps_per_seed": budget,
        "env": env,
        "curves": {},
    }
    for key in res["sets"]:
        res["bc"][key] = bc_eval(args, bc_settings(args, task, env), res["sets"][key]["fingerprint"])
    for name, c in fig.panels[task].items():
        run = curve_dir(args, task, name)
        entry = {"method": c.method, "set": c.set, "n_goals": c.n_goals, "svdd_stage": c.svdd, "label": c.label,
                 **summarise_curve(run, budget)}  # fmt: skip
        if fig.extra is not None and entry["status"] != "not run":
            entry.update(fig.extra(args, task, name, run))
        res["curves"][name] = entry
    return res


def _plot(fig: Figure, result: dict, path: Path) -> None:
    rows = []
    styles = ("--", "-.", ":")
    for task, res in result["tasks"].items():
        obs = res["env"].get("obs_type", "")
        curves_ = [(e["label"], e, res["bc"].get(e["set"])) for e in res["curves"].values()]
        lines = [(label, res["experts"][key], styles[i % 3]) for i, (label, key) in
                 enumerate(fig.experts.get(task, {}).items()) if key in res["experts"]]  # fmt: skip
        rows.append({"title": f"{task}{' (' + obs + ')' if obs else ''}", "curves": curves_, "lines": lines})
    plot_rows(rows, path, f"{fig.label}, mean +- std over seeds, on {result['device']}")
