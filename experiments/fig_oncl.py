"""The paper's `fig:oncl`: ours with u_psi (`subgoal_svdd`, eq:1classextreward) against ours without it
(`subgoal`, eq:extreward) on ball_maze from the optimal (RL expert's) set and on ant_target, with `value_reward` on
ant_target too (the tex compares it there); every curve starts from the same behaviour-cloned policy.

    python experiments/fig_oncl.py --out runs/fig_oncl [--tasks ball_maze ant_target]
        [--budget TASK=STEPS ...] [--seeds 3] [--time-limit SECONDS] [--only TASK/CURVE ...]
        [--stages-only | --plot-only] [--set TASK=DIR ...]

With and without u_psi read the same sub-goal stage (one classifier phi, u_psi trained beside it), so the curves
differ in the reward's u_psi term alone. n_g: 4 on ball_maze (its rings), 10 on ant_target. The paper explains the
ball_maze panel by the agent, without u_psi and from the optimal set, being trapped in the outermost ring: the JSON
therefore records, for each ball_maze curve, the distribution of the ring its episodes end in (0 = the goal ...
4 = the outer channel; the env's final `ring` metric) under the curve's latest checkpoint, `--eval-episodes`
deterministic episodes a seed ("final_ring": per seed and mean +- std; the sampled actions' the same under its
"sampled"), besides the eval's mean final ring at every point ("final_ring_mean_curve"). Budgets: 10M env steps a
seed; 3 seeds; the paper preset. The machinery is fig_baselines' (`sgd_jax.pipeline.figures`); OUT/fig_oncl.{json,png}
at the end.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sgd_jax import loop
from sgd_jax.pipeline import figures
from sgd_jax.pipeline.figures import Curve

#: task -> the final metric whose distribution over episodes the JSON records, and its values
FINAL = {"ball_maze": ("ring", (0, 1, 2, 3, 4)), "point_mass": ("success", (0, 1))}


def _oncl(task: str, n: int, value: bool) -> dict[str, Curve]:
    out = {
        "subgoal_svdd": Curve("subgoal_svdd", task, "ours with u_psi", n_goals=n),
        "subgoal": Curve("subgoal", task, "ours without u_psi", n_goals=n),
    }
    if value:
        out["value_reward"] = Curve("value_reward", task, "ValueReward")
    return out


def final_state(args: argparse.Namespace, task: str, name: str, run: Path) -> dict:
    """fig_oncl's extra per curve: where the agent ends (see the module docstring)."""
    if task not in FINAL:
        return {}
    key, values = FINAL[task]
    lines = [line for line in loop.read_metrics(run) if "eval/per_seed" in line] if (
        run / "metrics.jsonl").is_file() else []  # fmt: skip
    return {
        f"final_{key}": figures.final_distribution(run, key, args.eval_episodes, list(values)),
        f"final_{key}_mean_curve": [line.get(f"eval/final/{key}") for line in lines],
    }


FIGURE = figures.Figure(
    label="fig:oncl",
    stem="fig_oncl",
    sets={"ball_maze": "ball_maze_rl", "ant_target": "ant_target", "point_mass": "point_mass"},
    env={"ball_maze": {"obs_type": "state"}, "ant_target": {}, "point_mass": {}},
    panels={
        "ball_maze": _oncl("ball_maze", 4, value=False),
        "ant_target": _oncl("ant_target", 10, value=True),
        "point_mass": _oncl("point_mass", 3, value=True),  # the pure-JAX task, for tests
    },
    experts={t: {"expert (the set's sampled policy)": t} for t in ("ball_maze", "ant_target", "point_mass")},
    default_tasks=("ball_maze", "ant_target"),
    doc=__doc__,
    extra=final_state,
)


def main(argv: list[str] | None = None) -> int:
    return figures.run_figure(FIGURE, argv)


if __name__ == "__main__":
    raise SystemExit(main())
