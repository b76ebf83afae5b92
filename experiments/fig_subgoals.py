"""The paper's `fig:subgoals`: ours (`subgoal_svdd`, the sub-goal reward with u_psi, eq:1classextreward) with
several numbers of sub-goals n_g per task, every curve starting from the same behaviour-cloned policy.

    python experiments/fig_subgoals.py --out runs/fig_subgoals [--tasks ant_maze ant_target ball_maze]
        [--budget TASK=STEPS ...] [--seeds 3] [--time-limit SECONDS] [--only TASK/CURVE ...]
        [--stages-only | --plot-only] [--set TASK=DIR ...]

The tex names only n_g = 5 against n_g >= 10 on AntMaze ("n_g >= 10 learns much faster than n_g = 5; elsewhere n_g
hardly matters"); the values drawn here, n_g in {5, 10, 15, 20} on every task and also 4 on ball_maze (its ring
count), are this project's choice. Sets: ant_maze from the sub-optimal (early checkpoint) expert, ant_target from
its 250 RL-expert trajectories, ball_maze from the MPC set, on states (`--set TASK=DIR` for another). Budgets (env
steps per seed): 10M on ball_maze and ant_target, 50M on ant_maze; 3 seeds; the paper preset.

The machinery is fig_baselines' (`sgd_jax.pipeline.figures`): one sub-goal stage per n_g (classifier and u_psi)
and one BC stage per set under OUT/stages/, a curve per n_g in OUT/curves/TASK-nN/, resumed across calls
(`--time-limit`), skipped when complete; OUT/fig_subgoals.{json,png} at the end (every point, mean +- std over
seeds and per seed, the expert's line, the budget, the card). `--preset tiny --budget TASK=2000` is a CPU smoke.
"""

from __future__ import annotations

from sgd_jax.pipeline import figures
from sgd_jax.pipeline.figures import Curve


def _ng(task: str, values: tuple[int, ...]) -> dict[str, Curve]:
    return {f"n{n}": Curve("subgoal_svdd", task, f"ours, n_g = {n}", n_goals=n) for n in values}


FIGURE = figures.Figure(
    label="fig:subgoals",
    stem="fig_subgoals",
    sets={
        "ant_maze": "ant_maze_suboptimal",
        "ant_target": "ant_target",
        "ball_maze": "ball_maze_mpc",
        "point_mass": "point_mass",
    },  # fmt: skip
    env={"ant_maze": {}, "ant_target": {}, "ball_maze": {"obs_type": "state"}, "point_mass": {}},
    panels={
        "ant_maze": _ng("ant_maze", (5, 10, 15, 20)),
        "ant_target": _ng("ant_target", (5, 10, 15, 20)),
        "ball_maze": _ng("ball_maze", (4, 5, 10, 15, 20)),
        "point_mass": _ng("point_mass", (2, 3)),  # the pure-JAX task, for tests
    },
    experts={
        t: {"expert (the set's sampled policy)": t} for t in ("ant_maze", "ant_target", "ball_maze", "point_mass")
    },
    default_tasks=("ant_maze", "ant_target", "ball_maze"),
    doc=__doc__,
)


def main(argv: list[str] | None = None) -> int:
    return figures.run_figure(FIGURE, argv)


if __name__ == "__main__":
    raise SystemExit(main())
