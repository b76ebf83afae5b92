#!/bin/bash
# fig:baselines on one GPU within one job of limited length, continued by rerunning it (every stage and curve
# resumes where it stopped): the MPC set if missing, the stages of both tasks in parallel (one process per task and
# kind), then the 8 curves as 8 processes sharing the GPU, each stopped with a checkpoint before the job's end, then
# the figure. Usage: experiments/fig_baselines_gpu.sh [SECONDS_FOR_THIS_JOB (default 540)] [OUT (runs/fig_baselines)]
# Run it from the directory holding sets/ (the repository root). Extra fig_baselines flags through FB_FLAGS (e.g. FB_FLAGS="--budget ant_target=5000000");
# the tasks through FB_TASKS (default "ball_maze ant_target"; FB_TASKS=ball_maze runs that panel alone).
# The same as `experiments/fig_gpu.sh baselines SECONDS OUT` (which runs the other figures too).
HERE=$(cd "$(dirname "$0")" && pwd)
FIG_TASKS=${FB_TASKS:-ball_maze ant_target} FIG_FLAGS=${FB_FLAGS:-} exec "$HERE/fig_gpu.sh" baselines "${1:-540}" "${2:-runs/fig_baselines}"
