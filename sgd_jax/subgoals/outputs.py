"""What a sub-goal run writes into its run directory once training ends (besides the model, :mod:`.model_io`).

``labels.npy`` and ``predictions.npy`` (int32 ``[sum T]``, concatenated like the set's fields: the final DTW labels
and argmax pi_phi), ``history.json`` (per relabelling: fraction changed, loss, accuracy), ``scores.json``
(:func:`sgd_jax.subgoals.scores.score_subgoals`) and the paper's ``fig:visualization`` (printed Fig. 7) as
``subgoals.png`` (:func:`sgd_jax.subgoals.plots.plot_subgoals`; skipped with a note without an ``xy`` field).
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from sgd_jax import data as tj
from sgd_jax.core.atomic import atomic_write, atomic_write_text
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.learner import history_records
from sgd_jax.subgoals.networks import make_network, predict_logits
from sgd_jax.subgoals.plots import plot_subgoals
from sgd_jax.subgoals.scores import score_subgoals
from sgd_jax.subgoals.state import SubgoalData, SubgoalState

__all__ = ["write_outputs"]


def _write_json(path: Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, allow_nan=True) + "\n")


def write_outputs(
    run_dir: Path, tset: tj.TrajectorySet, data: SubgoalData, state: SubgoalState, cfg: SubgoalConfig
) -> dict[str, Any]:
    """Writes labels.npy, predictions.npy (``[sum T]`` int32, like the set's fields), history.json, scores.json and
    subgoals.png (if the set has ``xy``). Returns the scores, with ``plot`` set to the PNG path or None."""
    network = make_network(cfg, data.input_shape)
    predict = functools.partial(predict_logits, network=network, eval_batch=cfg.eval_batch, obs_fn=data.obs_fn)
    logits = jax.jit(predict)(state.params, obs=data.obs)
    mask = np.asarray(data.mask)
    labels, pred = np.asarray(state.labels), np.asarray(jnp.argmax(logits, axis=-1)).astype(np.int32)
    truth_field = next((f for f in ("ring", "region") if f in tset.fields), None)
    truth = None if truth_field is None else tj.padded(tset, fields=[truth_field]).data[truth_field]
    scores = {"truth_field": truth_field, **score_subgoals(labels, pred, mask, truth)}
    atomic_write(run_dir / "labels.npy", lambda f: np.save(f, labels[mask].astype(np.int32)))
    atomic_write(run_dir / "predictions.npy", lambda f: np.save(f, pred[mask]))
    records = history_records(state)
    _write_json(
        run_dir / "history.json",
        {
            "n_goals": cfg.n_goals,
            "iterations": int(state.step),
            "rounds": int(state.rounds),
            "converged": bool(records and records[-1]["changed"] < cfg.epsilon),
            "epsilon": cfg.epsilon,
            "max_rounds": cfg.max_rounds,
            "history": records,
        },
    )
    _write_json(run_dir / "scores.json", scores)
    scores["plot"] = None
    if "xy" in tset.fields:
        plot = run_dir / "subgoals.png"
        plot_subgoals(
            plot,
            np.asarray(tset.fields["xy"]),
            labels[mask],
            pred[mask],
            cfg.n_goals,
            title=f"{tset.task}: {cfg.n_goals} sub-goals, {int(state.rounds)} relabellings",
        )
        scores["plot"] = str(plot)
    else:
        print("note: the set has no 'xy' field; skipping the sub-goal plot (subgoals.png)", file=sys.stderr)
    return scores
