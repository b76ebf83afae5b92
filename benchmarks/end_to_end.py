"""End to end: from demonstrations to a policy with `sgd_jax.learn`, timed stage by stage, and the env steps and wall
time until the sub-goal method's deterministic policy first reaches a success target.

    python benchmarks/end_to_end.py --task ant_maze --trajectories sets/ant_maze_suboptimal \\
        --record ant_maze_suboptimal --n-goals 10 --preset paper --compare a2c --budget 50000000 --seeds 3 \\
        --time-limit 200 --run-dir runs/e2e_ant_maze                                                 # one GPU
    python benchmarks/end_to_end.py --task point_mass --trajectories sets/pm --record point_mass --n-goals 3 \\
        --preset tiny --compare a2c --budget 1600 --run-dir runs/e2e_pm                               # seconds, a CPU

One call runs `sgd_jax.pipeline.learn.learn` (sub-goal discovery -> Deep SVDD -> behaviour cloning -> RL, then each
`--compare` method at the same budget), each RL run training at most `--time-limit` seconds in this call; rerun the
same command to continue until the JSON says `complete` (a GPU job may be cut off after minutes). A call takes up to
the stages + one `--time-limit` per RL run + each finished run's final evaluation (`--eval-episodes` a seed, mode and
sampled: about a minute for 3 seeds x 64 x 2 ant_maze episodes on an H100): leave that room inside a job's limit, or
the job's end cuts the evaluation and the JSON of that call. `--record NAME`
first records the committed expert's set NAME into `--trajectories` when it is missing (`sgd_jax.experts sets`);
that time is reported apart (`demonstrations_s`), since the demonstrations are the pipeline's input.

Clocks. Each call appends a segment to RUN/end_to_end_segments.json: the call's whole wall time (process start to
the end of `learn`, imports excluded) and what `learn` reported for it (seconds per stage, seconds per RL run). A
stage's build time is its own record's (`stage.json`, `wall_s_last_call`: from the first segment's start, since
stages are built once). An RL run's clock is its metrics' `wall_time`: the chunks' seconds summed over resumed
segments, its first chunk's compile included, its evaluations included. Each RL run evaluates its deterministic
policy every `eval_every` chunks (`--eval-episodes` fresh episodes a seed); the time to `--target` is

    stages' build seconds (the ones the method needs) + the RL run's wall_time at its first evaluation whose success
    rate, pooled over seeds, reaches the target

(`null` when none did; every evaluation is in the JSON's curve, per seed too). What the clocks leave out (process
start, loading a set, building the env and the train state before the first chunk, the final evaluation) is the
segments' wall time minus the recording's, the stages' and the RL runs' seconds: `overhead_s` in the JSON.

Writes `--out` (default `benchmarks/results/end_to_end_<device>_<task>.json`): the card and versions, the settings,
the segments, the stages, each method's curve, time to target and final evaluation (RUN/summary.json); and beside it
the curves as a PNG (same name, `.png`): the mode's success at each evaluation (seeds pooled, and each seed), the
training episodes' (sampled) success, and the share of finished episodes that end unhealthy (a fallen ant).
`--plot-only` redraws the PNG from `--out` and the run directory, training nothing.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path

T_START = time.perf_counter()

from _common import describe_device, device_tag, write_json  # noqa: E402

from sgd_jax import data, loop  # noqa: E402
from sgd_jax.core.atomic import atomic_write_text  # noqa: E402
from sgd_jax.core.errors import InputError  # noqa: E402
from sgd_jax.pipeline import figures, stages  # noqa: E402
from sgd_jax.pipeline.learn import LearnConfig, learn  # noqa: E402

SEGMENTS_FILE = "end_to_end_segments.json"


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", required=True)
    p.add_argument("--trajectories", required=True, help="the set (recorded there with --record when missing)")
    p.add_argument("--record", default=None, help="a committed expert's set name to record when the set is missing")
    p.add_argument("--record-batch", type=int, default=512, help="episodes simulated at once when recording")
    p.add_argument("--record-episodes", type=int, default=None, help="trajectories recorded (default: the paper's)")
    p.add_argument("--n-goals", type=int, required=True)
    p.add_argument("--method", default="subgoal_svdd")
    p.add_argument("--compare", nargs="*", default=[])
    p.add_argument("--preset", default="paper")
    p.add_argument("--budget", type=int, default=None, help="env steps per seed (default: the preset's)")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--eval-episodes", type=int, default=64)
    p.add_argument("--time-limit", type=float, default=0.0, help="seconds each RL run may train in this call")
    p.add_argument("--env", nargs="*", default=[], metavar="KEY=VALUE", help="the task's options (obs_type=state)")
    p.add_argument("--a2c", nargs="*", default=[], metavar="FIELD=VALUE", help="A2C fields of every RL run")
    p.add_argument("--target", type=float, default=0.5, help="success rate whose first crossing is timed")
    p.add_argument("--run-dir", required=True)
    p.add_argument("--out", default=None)
    p.add_argument("--plot-only", action="store_true", help="redraw the PNG from --out and --run-dir, train nothing")
    return p.parse_args(argv)


def _env(items: list[str]) -> dict:
    """``--env KEY=VALUE`` as the task's options, values parsed as JSON where they parse, else strings."""
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise InputError(f"--env takes KEY=VALUE pairs, got {item!r}")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out


def ensure_set(args: argparse.Namespace) -> float | None:
    """Records the expert's set when `--record` names one and the set is missing; its seconds (None: not recorded)."""
    path = Path(args.trajectories)
    if (path / data.META_FILE).is_file():
        return None
    if args.record is None:
        raise InputError(f"{path}: no trajectory set there (give --record NAME to record a committed expert's)")
    from sgd_jax.experts import rl

    if path.name != args.record:
        raise InputError(f"--record {args.record} writes PARENT/{args.record}: give --trajectories .../{args.record}")
    t0 = time.perf_counter()
    rl.regenerate_sets(str(path.parent), [args.record], episodes=args.record_episodes, batch_size=args.record_batch)
    seconds = time.perf_counter() - t0
    print(f"[end_to_end] recorded {path} in {seconds:.1f} s", file=sys.stderr, flush=True)
    return seconds


def curve(rl_dir: Path, seeds: int) -> list[dict]:
    """Every evaluation of one RL run: env steps a seed, wall_time, pooled and per-seed success and return."""
    out = []
    for line in loop.read_metrics(rl_dir):
        if "eval/success_rate" not in line:
            continue
        per_seed = line.get("eval/per_seed", {})
        out.append({
            "env_steps_per_seed": int(line["units"]) // seeds,
            "wall_time": float(line["wall_time"]),
            "success_rate": float(line["eval/success_rate"]),
            "discounted_return": line.get("eval/discounted_return"),
            "episode_length": line.get("eval/episode_length"),
            "per_seed_success_rate": per_seed.get("success_rate"),
            "train_recent_success_rate": line.get("recent/success_rate"),
        })  # fmt: skip
    return out


def time_to(points: list[dict], target: float, stage_s: float) -> dict | None:
    """The first point whose pooled success rate reaches `target`: its env steps a seed and clocks (None: none)."""
    for p in points:
        if p["success_rate"] >= target:
            return {"env_steps_per_seed": p["env_steps_per_seed"], "rl_wall_time_s": p["wall_time"],
                    "time_to_target_s": stage_s + p["wall_time"], "at": p.get("at", "evaluation")}  # fmt: skip
    return None


def plot(run_dir: Path, methods: list[str], seeds: int, out: Path, title: str, bc: dict | None = None) -> Path:
    """The curves of every method's RL run as one PNG (see the module docstring); `bc`: the clone's evaluation, drawn
    as the level every run starts from (its mode's success, and its sampled actions')."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sgd_jax.core.atomic import atomic_write

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    panels = [("the mode's success (evaluations)", None), ("training episodes' success (sampled)", "success_rate"),
              ("finished episodes ending unhealthy", "final/unhealthy")]  # fmt: skip
    for method in methods:
        rl = run_dir / f"rl-{method}"
        points = curve(rl, seeds)
        x = [p["env_steps_per_seed"] / 1e6 for p in points]
        (line,) = axes[0].plot(x, [p["success_rate"] for p in points], marker="o", label=method)
        for p in points:
            for v in p["per_seed_success_rate"] or []:
                axes[0].scatter(p["env_steps_per_seed"] / 1e6, v, s=8, color=line.get_color(), alpha=0.5)
        rows = loop.read_metrics(rl)
        for ax, (_, key) in zip(axes[1:], panels[1:], strict=True):
            pts = [(r["units"] / seeds / 1e6, r[key]) for r in rows if key in r]
            ax.plot([a for a, _ in pts], [b for _, b in pts], color=line.get_color(), label=method)
    if bc:
        axes[0].axhline(bc["success_rate"], color="grey", linestyle="--", linewidth=1, label="the clone")
        if "sampled" in bc:
            axes[1].axhline(bc["sampled"]["success_rate"], color="grey", linestyle="--", linewidth=1, label="the clone")
            axes[1].legend(fontsize=8)
    for ax, (name, _) in zip(axes, panels, strict=True):
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("env steps a seed (millions)")
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    try:
        atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=110))
    finally:
        plt.close(fig)
    print(f"wrote {out}", file=sys.stderr)
    return out


def _title(res: dict) -> str:
    learn_cfg = res["settings"]["learn"]
    return (f"{learn_cfg['task']} from {Path(learn_cfg['trajectories']).name}, n_g = {learn_cfg['n_goals']}, "
            f"{learn_cfg['seeds']} seeds ({res['device_kind']})")  # fmt: skip


def report(args: argparse.Namespace, cfg: LearnConfig, run_dir: Path, segments: list[dict], result: dict) -> dict:
    summary = result
    stage_records = {}
    for kind, entry in result["stages"].items():
        rec_file = Path(entry["path"]) / stages.STAGE_FILE
        if rec_file.is_file():
            rec = json.loads(rec_file.read_text())
            stage_records[kind] = {"path": str(rec_file.parent), "wall_s": rec.get("wall_s_last_call"),
                                   "resumed": rec.get("resumed"), "device": rec.get("device")}  # fmt: skip
    methods = {}
    for method in cfg.methods:
        kinds = ["bc"] + ([stages.METHOD_STAGE[method]] if stages.METHOD_STAGE.get(method) else [])
        stage_s = sum(float(stage_records[k]["wall_s"] or 0.0) for k in kinds if k in stage_records)
        points = curve(run_dir / f"rl-{method}", cfg.seeds)
        lines = loop.read_metrics(run_dir / f"rl-{method}")
        final = summary.get("methods", {}).get(method, {}).get("eval")
        timed = list(points)
        if final is not None and lines:  # the final evaluation (same episodes a seed) at the run's last clock
            last = lines[-1]
            timed.append({"env_steps_per_seed": int(last["units"]) // cfg.seeds, "at": "final",
                          "wall_time": float(last["wall_time"]), "success_rate": final["success_rate"]})  # fmt: skip
        methods[method] = {
            "stages": kinds,
            "stages_s": stage_s,
            "env_steps_per_seed": int(lines[-1]["units"]) // cfg.seeds if lines else 0,
            "rl_wall_time_s": float(lines[-1]["wall_time"]) if lines else 0.0,
            "curve": points,
            "time_to_target": time_to(timed, args.target, stage_s),
            "final": final,
        }
    accounted = sum(float(r["wall_s"] or 0.0) for r in stage_records.values())
    accounted += sum(m["rl_wall_time_s"] for m in methods.values())
    demonstrations_s = next((s["record_s"] for s in segments if s.get("record_s") is not None), None)
    accounted += demonstrations_s or 0.0
    total = sum(s["wall_s"] for s in segments if s.get("wall_s") is not None)
    return {
        "benchmark": "end_to_end",
        **describe_device(),
        "argv": sys.argv[1:],
        "settings": {**vars(args), "learn": cfg.__dict__ | {"rl_a2c": cfg.rl_a2c}},
        "complete": bool(summary.get("complete")),
        "demonstrations_s": demonstrations_s,
        "segments": segments,
        "wall_s_all_segments": total,
        "overhead_s": total - accounted,
        "stages": stage_records,
        "bc": summary.get("bc"),
        "target": args.target,
        "methods": methods,
    }


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    out = Path(args.out or Path(__file__).parent / "results" / f"end_to_end_{device_tag()}_{args.task}.json")
    if args.plot_only:
        if not out.is_file():
            print(f"end_to_end: error: {out}: no result to plot (give --out)", file=sys.stderr)
            return 2
        res = json.loads(out.read_text())
        plot(Path(args.run_dir), list(res["methods"]), int(res["settings"]["learn"]["seeds"]), out.with_suffix(".png"),
             _title(res), res.get("bc"))  # fmt: skip
        return 0
    try:
        cfg = LearnConfig(
            task=args.task, trajectories=args.trajectories, n_goals=args.n_goals, method=args.method,
            compare=tuple(args.compare), preset=args.preset, budget=args.budget, seeds=args.seeds,
            env=_env(args.env), a2c=figures.a2c_fields(args), eval_episodes=args.eval_episodes,
            time_limit=args.time_limit,
        )  # fmt: skip
        cfg.validate()
        record_s = ensure_set(args)
        run_dir = Path(args.run_dir)
        seg_file = run_dir / SEGMENTS_FILE
        segments = json.loads(seg_file.read_text()) if seg_file.is_file() else []
        started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        resume = (run_dir / "learn.json").is_file()
        result = learn(cfg, run_dir, resume=resume)
    except (InputError, ValueError) as e:
        print(f"end_to_end: error: {e}", file=sys.stderr)
        return 2
    except SystemExit as e:  # figures.a2c_fields names a bad --a2c field or value
        print(f"end_to_end: {e}", file=sys.stderr)
        return 2
    segments.append({
        "started_utc": started,
        "wall_s": time.perf_counter() - T_START,
        "record_s": record_s,
        "resumed": resume,
        "stages_s_this_call": {k: v["seconds_this_call"] for k, v in result["stages"].items()},
        "methods": {m: {k: v.get(k) for k in ("units", "wall_s_this_call", "complete")}
                    for m, v in result["methods"].items()},
    })  # fmt: skip
    atomic_write_text(seg_file, json.dumps(segments, indent=2) + "\n")
    res = report(args, cfg, run_dir, segments, result)
    write_json(res, out)
    plot(run_dir, list(res["methods"]), cfg.seeds, out.with_suffix(".png"), _title(res), res.get("bc"))
    for method, m in res["methods"].items():
        t = m["time_to_target"]
        when = f"{t['env_steps_per_seed'] / 1e6:.1f}M env steps, {t['time_to_target_s']:.0f} s" if t else "not reached"
        done = f"{m['env_steps_per_seed'] / 1e6:.2f}M env steps a seed"
        print(f"[end_to_end] {method}: {done}, success >= {args.target}: {when}", file=sys.stderr)
    print(f"[end_to_end] {'complete' if res['complete'] else 'not complete: rerun the same command to continue'}",
          file=sys.stderr)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
