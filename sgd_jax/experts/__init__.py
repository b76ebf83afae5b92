"""Experts that generate demonstration trajectories: a sampling-based MPC for ball_maze (`sgd_jax.experts.mpc`).

`python -m sgd_jax.experts mpc --episodes 400 --out DIR [--preset tiny|default|paper]` writes a trajectory set
(`sgd_jax.trajectories`). Importing this package imports nothing heavy (no JAX, no MuJoCo).
"""

from __future__ import annotations

__all__ = ["mpc"]
