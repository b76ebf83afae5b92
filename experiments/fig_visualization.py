"""The paper's `fig:visualization`: the states of each task's trajectory set on the x-y plane, coloured by the
sub-goal pi_phi assigns them (argmax pi_phi(g|s), what the shaped reward uses).

    python experiments/fig_visualization.py --out runs/fig_visualization [--tasks ball_maze ant_target ant_maze]
        [--set TASK=DIR ...] [--sets sets] [--subgoal-preset default] [--subgoal FIELD=VALUE ...] [--seed 0]
        [--obs state [pixels]]

Per task (:data:`TASKS`: its set and n_g) the sub-goal model is the `subgoals` stage of `sgd_jax.pipeline.stages`
(keyed by the set's fingerprint and the stage's settings, under OUT/stages/, no u_psi), the same stage the other
figures and the pipeline use: computed once, reused by every rerun. The script then writes OUT/fig_visualization.png
(a panel per task, the set's `xy` field coloured by the classifier's sub-goal, NMI and best-match accuracy against
the true sub-goals in the panel's title where the set has them, e.g. ball_maze's `ring`) and
OUT/fig_visualization.json (per task: the set's path and fingerprint, the stage directory, n_g, the stage's own
scores.json, i.e. NMI / best-match accuracy / purity of the DTW labels and of the classifier against the truth
field and the monotonicity of both along the trajectories, the relabelling history's summary; the device).
`--subgoal FIELD=VALUE` overrides a `SubgoalConfig` field of the preset (it joins the stage's settings).

`--obs state pixels` adds, for each task that can render its frames from its states (ball_maze:
`sgd_jax.data.observations.RENDERERS`), a second stage learning from the set's states rendered as the pixel env's
`[84, 84, 3]` frames (the stage's settings gain ``obs: pixels``), drawn beside the state one; its JSON entry is
``TASK:pixels``, and ``pixels_vs_state`` holds the classifier's and the DTW labels' NMI / best-match accuracy of both
side by side with each stage's wall time. `--obs pixels` alone draws the pixel stages only.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from sgd_jax import data
from sgd_jax.core.atomic import atomic_write_text
from sgd_jax.core.jsonable import jsonable
from sgd_jax.pipeline import stages

#: task -> its set (relative to --sets) and n_g (the paper's: ball_maze 4 as in the MPC figure, Ant 10 and 15)
TASKS = {
    "ball_maze": {"set": "ball_maze_mpc", "n_goals": 4},
    "ant_target": {"set": "ant_target", "n_goals": 10},
    "ant_maze": {"set": "ant_maze_suboptimal", "n_goals": 15},
}


def parse(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="results directory (stages/, the figure and its JSON)")
    p.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    p.add_argument("--sets", default="sets", help="where the tasks' trajectory sets are")
    p.add_argument("--set", action="append", default=[], metavar="TASK=DIR", help="another set for a task")
    p.add_argument("--subgoal-preset", default="default", help="sub-goal discovery preset (tiny, default, paper)")
    p.add_argument("--subgoal", action="append", default=[], metavar="FIELD=VALUE", help="a SubgoalConfig override")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--obs",
        nargs="+",
        default=["state"],
        choices=["state", "pixels"],
        help="what the classifier learns from: the set's states, and/or the frames rendered from them",
    )
    return p.parse_args(argv)


def _set_dirs(args: argparse.Namespace) -> dict[str, Path]:
    out = {task: Path(args.sets) / spec["set"] for task, spec in TASKS.items()}
    for item in args.set:
        task, sep, value = item.partition("=")
        if not sep or task not in TASKS:
            raise SystemExit(f"error: --set {item!r}: expected TASK=DIR with TASK one of {sorted(TASKS)}")
        out[task] = Path(value)
    return out


def overrides(args: argparse.Namespace) -> dict:
    """`--subgoal FIELD=VALUE` as SubgoalConfig overrides (values parsed as JSON where they parse, else strings)."""
    from sgd_jax.subgoals.config import SubgoalConfig

    fields = {f for f in SubgoalConfig.__dataclass_fields__ if f != "n_goals"}
    out = {}
    for item in args.subgoal:
        name, sep, value = item.partition("=")
        if not sep or name not in fields:
            raise SystemExit(f"error: --subgoal {item!r}: expected FIELD=VALUE with FIELD one of {sorted(fields)}")
        try:
            out[name] = json.loads(value)
        except json.JSONDecodeError:
            out[name] = value
    return out


def stage_settings(args: argparse.Namespace, task: str, obs: str = "state") -> dict:
    """The `subgoals` stage's settings (fig_baselines' form: the preset, n_g, no u_psi, the seed; overrides; and
    ``obs: pixels`` for the stage on rendered frames)."""
    settings = {"preset": args.subgoal_preset, "n_goals": TASKS[task]["n_goals"], "svdd": False, "seed": args.seed}
    extra = overrides(args)
    settings = {**settings, "subgoals": extra} if extra else settings
    return {**settings, "obs": "pixels"} if obs == "pixels" else settings


def run_task(args: argparse.Namespace, task: str, set_dir: Path, obs: str = "state") -> tuple[dict, dict]:
    """Ensures the task's stage (on `obs`); returns its JSON entry and what its panel draws."""
    tset = data.load(set_dir, require=("obs",))  # sub-goals need the states alone
    name = task if obs == "state" else f"{task}:pixels"
    t0 = time.perf_counter()
    st = stages.ensure(Path(args.out) / "stages", "subgoals", set_dir, stage_settings(args, task, obs), tset=tset)
    wall = time.perf_counter() - t0
    print(f"[{name}] stage subgoals {'built' if st.built else 'reused'}: {st.path} ({wall:.1f} s)", flush=True)
    scores = json.loads((st.path / "scores.json").read_text())
    history = json.loads((st.path / "history.json").read_text())
    entry = {
        "set": {"path": str(set_dir), "fingerprint": st.record["trajectories"]["fingerprint"]},
        "trajectories": tset.num_trajectories,
        "states": tset.total_steps,
        "n_goals": TASKS[task]["n_goals"],
        "stage": {"path": str(st.path), "built": st.built, "wall_s_this_call": wall, **_stage_info(st.record)},
        "history": {k: history[k] for k in ("iterations", "rounds", "converged")},
        "scores": scores,
    }
    panel = {
        "task": name,
        "xy": np.asarray(tset.fields["xy"]) if "xy" in tset.fields else None,
        "pred": np.load(st.path / "predictions.npy"),
        "n_goals": TASKS[task]["n_goals"],
        "scores": scores,
    }
    return entry, panel


def _stage_info(record: dict) -> dict:
    return {k: record.get(k) for k in ("key", "settings", "device", "wall_s_last_call")}


def panel_title(panel: dict) -> str:
    """`task, n_g = K`, and the classifier's (and the DTW labels') NMI / best-match accuracy where scored."""
    title = f"{panel['task']}, n_g = {panel['n_goals']}"
    scores = panel["scores"]
    if scores.get("classifier_vs_truth"):
        c, lab = scores["classifier_vs_truth"], scores["labels_vs_truth"]
        truth = scores["truth_field"]
        title += (
            f"\npi_phi vs {truth}: NMI {c['nmi']:.2f}, best-match {c['best_match_accuracy']:.2f}"
            f"\n(DTW labels: NMI {lab['nmi']:.2f}, best-match {lab['best_match_accuracy']:.2f})"
        )
    return title


def pixels_vs_state(tasks: dict) -> dict:
    """Per task run on both: the classifier's and the DTW labels' NMI / best-match accuracy against the truth, and
    the stage's wall time (the call that built it), states beside pixels."""

    def brief(entry: dict) -> dict:
        scores = entry["scores"]
        pick = lambda part: {k: part[k] for k in ("nmi", "best_match_accuracy")} if part else None
        return {
            "classifier_vs_truth": pick(scores.get("classifier_vs_truth")),
            "labels_vs_truth": pick(scores.get("labels_vs_truth")),
            "stage_wall_s": entry["stage"]["wall_s_last_call"],
            "iterations": entry["history"]["iterations"],
        }

    return {
        task: {"state": brief(tasks[task]), "pixels": brief(tasks[f"{task}:pixels"])}
        for task in tasks
        if f"{task}:pixels" in tasks
    }


def main(argv: list[str] | None = None) -> int:
    import jax

    from sgd_jax.data.observations import RENDERERS
    from sgd_jax.subgoals.plots import plot_subgoal_panels

    args = parse(argv)
    out = Path(args.out)
    set_dirs = _set_dirs(args)
    for task in args.tasks:
        if not (set_dirs[task] / data.META_FILE).is_file():
            raise SystemExit(f"error: {task}'s trajectory set {set_dirs[task]} does not exist (see the README's sets)")
    out.mkdir(parents=True, exist_ok=True)
    device = jax.devices()[0].device_kind
    result = {"figure": "fig:visualization", "device": device, "settings": vars(args), "tasks": {}}
    panels = []
    for task in args.tasks:
        for obs in args.obs:
            if obs == "pixels" and task not in RENDERERS:
                print(f"[{task}] no pixel stage: it cannot render frames from its states", file=sys.stderr)
                continue
            name = task if obs == "state" else f"{task}:pixels"
            result["tasks"][name], panel = run_task(args, task, set_dirs[task], obs)
            panels.append({**panel, "title": panel_title(panel)})
    if "pixels" in args.obs and "state" in args.obs:
        result["pixels_vs_state"] = pixels_vs_state(result["tasks"])
    atomic_write_text(out / "fig_visualization.json", json.dumps(jsonable(result), indent=2) + "\n")
    title = f"fig:visualization: states by argmax pi_phi(g|s)\n(sub-goal preset {args.subgoal_preset}, {device})"
    plot_subgoal_panels(out / "fig_visualization.png", panels, title=title)
    print(f"wrote {out / 'fig_visualization.json'} and {out / 'fig_visualization.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
