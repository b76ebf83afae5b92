"""Algorithm 1's inference step (pure, jitted by :func:`sgd_jax.subgoals.learner.make_learner`): relabel the set by
order-constrained DTW (:mod:`sgd_jax.subgoals.dtw`) of pi_phi's p.m.f.s, and the convergence rule."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from sgd_jax.subgoals import dtw
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.networks import SubgoalNet, predict_logits
from sgd_jax.subgoals.state import RelabelHistory, SubgoalData, SubgoalState

__all__ = ["relabel"]


def relabel(
    state: SubgoalState, data: SubgoalData, loss: jax.Array, *, network: SubgoalNet, cfg: SubgoalConfig
) -> tuple[SubgoalState, dict[str, jax.Array]]:
    """The inference step: DTW-relabel the whole set with pi_phi's p.m.f.s and apply the convergence rule.

    Records round ``state.rounds`` in the history; sets ``done`` when the fraction changed is below ``epsilon`` or
    this was round ``max_rounds``, and then ``stop_at = step + final_iterations``.

    Args:
      loss: ``[]``, the mean training loss of the chunk before (for the history).
    Returns:
      (new state, this round's metrics: ``changed``, ``accuracy``, ``accuracy_new``, ``cost``, ``round``, ``done``).
    """
    logits = predict_logits(state.params, network, data.obs, cfg.eval_batch, data.obs_fn)
    alignment = dtw.alignment_batch(
        jax.nn.softmax(logits, axis=-1), data.lengths, method=cfg.dtw_method, unroll=cfg.dtw_unroll
    )
    new, mask = alignment.labels, data.mask
    n_states = jnp.sum(mask).astype(jnp.float32)
    pred = jnp.argmax(logits, axis=-1)
    info = {
        "changed": jnp.sum((new != state.labels) & mask) / n_states,
        "accuracy": jnp.sum((pred == state.labels) & mask) / n_states,
        "accuracy_new": jnp.sum((pred == new) & mask) / n_states,
        "cost": jnp.sum(alignment.cost) / n_states,
    }
    r = state.rounds
    done = (info["changed"] < cfg.epsilon) | (r + 1 >= cfg.max_rounds)
    h = state.history
    history = RelabelHistory(
        iteration=h.iteration.at[r].set(state.step),
        changed=h.changed.at[r].set(info["changed"]),
        loss=h.loss.at[r].set(loss.astype(jnp.float32)),
        accuracy=h.accuracy.at[r].set(info["accuracy"]),
        accuracy_new=h.accuracy_new.at[r].set(info["accuracy_new"]),
        cost=h.cost.at[r].set(info["cost"]),
    )
    stop_at = jnp.where(done, state.step + cfg.final_iterations, state.stop_at).astype(jnp.int32)
    state = state.replace(labels=new, rounds=r + 1, done=done, stop_at=stop_at, history=history)
    return state, {**info, "round": r + 1, "done": done}
