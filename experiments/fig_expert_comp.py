"""The paper's `fig:expert_comp`: ours (`subgoal_svdd`, the sub-goal reward with u_psi, eq:1classextreward)
learnt from the optimal against the sub-optimal expert's set, each expert's level drawn as a line.

    python experiments/fig_expert_comp.py --out runs/fig_expert_comp [--tasks ball_maze ant_maze]
        [--budget TASK=STEPS ...] [--seeds 3] [--time-limit SECONDS] [--only TASK/CURVE ...]
        [--stages-only | --plot-only] [--set TASK:optimal=DIR --set TASK:suboptimal=DIR ...]

ball_maze (states): the RL expert's set (`ball_maze_rl`, optimal) against the MPC one (`ball_maze_mpc`,
sub-optimal), n_g = 4; ant_maze: the converged expert's set (`ant_maze_optimal`) against the early checkpoint's
(`ant_maze_suboptimal`), n_g = 15. Each curve starts from the BC policy of its own set and reads the sub-goal stage
of its own set; the lines are the success rate and discounted return of the policy that recorded each set
(`sgd_jax.pipeline.curves.expert_line`). Budgets (env steps per seed): 10M on ball_maze, 50M on ant_maze; 3 seeds;
the paper preset. The machinery is fig_baselines' (`sgd_jax.pipeline.figures`); OUT/fig_expert_comp.{json,png}.
"""

from __future__ import annotations

from sgd_jax.pipeline import figures
from sgd_jax.pipeline.figures import Curve


def _comp(task: str, n: int) -> dict[str, Curve]:
    return {
        "optimal": Curve("subgoal_svdd", f"{task}:optimal", "ours from the optimal set", n_goals=n),
        "suboptimal": Curve("subgoal_svdd", f"{task}:suboptimal", "ours from the sub-optimal set", n_goals=n),
    }


FIGURE = figures.Figure(
    label="fig:expert_comp",
    stem="fig_expert_comp",
    sets={
        "ball_maze:optimal": "ball_maze_rl",
        "ball_maze:suboptimal": "ball_maze_mpc",
        "ant_maze:optimal": "ant_maze_optimal",
        "ant_maze:suboptimal": "ant_maze_suboptimal",
        "point_mass:optimal": "point_mass_optimal",  # the pure-JAX task, for tests
        "point_mass:suboptimal": "point_mass_suboptimal",
    },
    env={"ball_maze": {"obs_type": "state"}, "ant_maze": {}, "point_mass": {}},
    panels={
        "ball_maze": _comp("ball_maze", 4),
        "ant_maze": _comp("ant_maze", 15),
        "point_mass": _comp("point_mass", 3),
    },
    experts={
        t: {"optimal expert": f"{t}:optimal", "sub-optimal expert": f"{t}:suboptimal"}
        for t in ("ball_maze", "ant_maze", "point_mass")
    },
    default_tasks=("ball_maze", "ant_maze"),
    doc=__doc__,
)


def main(argv: list[str] | None = None) -> int:
    return figures.run_figure(FIGURE, argv)


if __name__ == "__main__":
    raise SystemExit(main())
