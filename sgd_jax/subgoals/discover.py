"""One sub-goal model from one trajectory set: Algorithm 1 through the loop, its outputs, Deep SVDD, the model file.

:func:`discover` is what ``python -m sgd_jax.subgoals`` runs (:mod:`sgd_jax.cli.subgoals` parses and checks the
flags) and what the pipeline's ``subgoals`` stage runs (:mod:`sgd_jax.pipeline.stages`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

from sgd_jax import data as tj
from sgd_jax import loop
from sgd_jax.data.observations import ObsTransform
from sgd_jax.subgoals import svdd
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.learner import make_learner
from sgd_jax.subgoals.model_io import SubgoalModel, save_model
from sgd_jax.subgoals.outputs import write_outputs
from sgd_jax.subgoals.state import prepare_data

__all__ = ["discover"]


def discover(
    tset: tj.TrajectorySet,
    run_dir: str | os.PathLike[str],
    cfg: SubgoalConfig,
    svdd_cfg: svdd.SVDDConfig | None,
    *,
    trajectories: str | os.PathLike[str] | None = None,
    preset: str = "default",
    iterations: int | None = None,
    seed: int = 0,
    resume: bool = False,
    progress: bool = True,
    obs_fn: ObsTransform | None = None,
) -> dict[str, Any]:
    """Discovers `cfg.n_goals` sub-goals in `tset` (loaded from `trajectories`, recorded in config.json) and, unless
    `svdd_cfg` is None, fits u_psi; writes the run directory and `model.json`. Returns {"history", "scores"}.

    `obs_fn` (:mod:`sgd_jax.data.observations`, e.g. ``for_env`` of the task's pixel env): pi_phi and f_psi learn
    from `obs_fn` of the set's states, rendered on the device batch by batch, and `model.json` records it (its
    ``obs``), so that the reward built from the model reads (or renders) the same frames.

    Every input is checked before anything is written (:func:`sgd_jax.subgoals.state.prepare_data` and
    :func:`sgd_jax.loop.run` raise ValueError / FileExistsError first).
    """
    data = prepare_data(tset, cfg, obs_fn)
    states = None if svdd_cfg is None else svdd.prepare_states(tset, svdd_cfg, obs_fn)
    run_dir = Path(run_dir).absolute()
    total = cfg.max_iterations if iterations is None else min(iterations, cfg.max_iterations)
    config = {  # (not the iteration count: a resumed run may go on for longer)
        "trajectories": None if trajectories is None else str(Path(trajectories).absolute()),
        "preset": preset,
        "seed": seed,
        "subgoals": dataclasses.asdict(cfg),
    }
    if obs_fn is not None:  # (only then: a state run's config.json, and so its --resume check, stay as they were)
        config["obs"] = obs_fn.describe()
    result = loop.run(  # a ValueError or FileExistsError here is raised before anything is written (its contract)
        make_learner(data, cfg),
        run_dir=run_dir,
        total_units=total,
        config=config,
        config_defaults={"subgoals.space_to_depth": None},  # added since: a run recorded before it resumes
        resume=resume,
        seed=seed,
        progress=progress,
    )
    scores = write_outputs(run_dir, tset, data, result.state, cfg)
    model = SubgoalModel(
        cfg=cfg,
        obs_shape=data.input_shape,
        params=result.state.params,
        obs_mean=data.obs_mean,
        obs_std=data.obs_std,
        obs=None if obs_fn is None else obs_fn.describe(),
    )
    if svdd_cfg is not None:
        svdd_state = svdd.fit(
            states, svdd_cfg, run_dir=run_dir / "svdd", resume=resume, seed=seed, progress=progress, obs_fn=obs_fn
        )
        model = dataclasses.replace(model, svdd_cfg=svdd_cfg, svdd=svdd_state.model, delta=float(svdd_state.delta))
        scores["svdd"] = {"delta": float(svdd_state.delta), "quantile": svdd_cfg.quantile}
    scores["model"] = str(save_model(run_dir, model))
    history = json.loads((run_dir / "history.json").read_text())
    return {"history": history, "scores": scores}
