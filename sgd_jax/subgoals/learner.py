"""The sub-goal learner (Algorithm 1's loop) for the one training loop, :func:`sgd_jax.loop.run`.

:func:`make_learner` returns a :class:`sgd_jax.loop.Learner` whose ``chunk`` runs ``iterations_per_chunk`` SGD
iterations in a ``lax.scan`` (minibatches drawn on device from the padded set), whose ``on_chunk`` runs the jitted
relabelling (:func:`sgd_jax.subgoals.inference.relabel`) when a chunk ends on a scheduled relabel iteration (chunk
boundaries are required to fall on them), and whose ``should_stop`` is the convergence rule. Everything is a pure
function of the state, which holds the PRNG key: a run is deterministic given its key, and resumes exactly from a
checkpoint.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from sgd_jax.core.keys import raw_key
from sgd_jax.loop import Learner
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.inference import relabel
from sgd_jax.subgoals.losses import equipartition, loss_fn
from sgd_jax.subgoals.networks import SubgoalNet, make_network
from sgd_jax.subgoals.state import RelabelHistory, SubgoalData, SubgoalState
from sgd_jax.subgoals.training import host_loop_chunk, l2_adam, uses_host_loop

__all__ = ["history_records", "init_state", "make_learner", "make_optimizer", "sgd_step", "train_chunk"]


def make_optimizer(cfg: SubgoalConfig) -> optax.GradientTransformation:
    """Adam with PyTorch-style (coupled, L2) weight decay: ``wd * param`` joins the gradient before the moments."""
    return l2_adam(cfg.learning_rate, cfg.weight_decay)


def sgd_step(
    state: SubgoalState,
    data: SubgoalData,
    network: SubgoalNet,
    optimizer: optax.GradientTransformation,
    cfg: SubgoalConfig,
) -> tuple[SubgoalState, dict[str, jax.Array]]:
    """One iteration: draw B distinct trajectories, one Adam step on :func:`loss_fn`."""
    key, k_batch = jax.random.split(state.key)
    idx = jax.random.choice(k_batch, data.lengths.shape[0], (cfg.batch_size,), replace=False)
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)
    obs = data.inputs(data.obs[idx])  # rendered here, one minibatch at a time, with --obs pixels
    (_, metrics), grads = grad_fn(state.params, network, obs, state.labels[idx], data.mask[idx], cfg)
    updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
    params = optax.apply_updates(state.params, updates)
    return state.replace(step=state.step + 1, params=params, opt_state=opt_state, key=key), metrics


def train_chunk(
    state: SubgoalState,
    data: SubgoalData,
    *,
    network: SubgoalNet,
    optimizer: optax.GradientTransformation,
    cfg: SubgoalConfig,
) -> tuple[SubgoalState, dict[str, jax.Array]]:
    """``cfg.iterations_per_chunk`` SGD iterations in a ``lax.scan``; metrics are ``[K]`` per iteration."""

    def body(carry: SubgoalState, _: None) -> tuple[SubgoalState, dict[str, jax.Array]]:
        return sgd_step(carry, data, network, optimizer, cfg)

    return jax.lax.scan(body, state, None, length=cfg.iterations_per_chunk, unroll=cfg.scan_unroll)


def init_state(
    key: jax.Array,
    data: SubgoalData,
    *,
    network: SubgoalNet,
    optimizer: optax.GradientTransformation,
    cfg: SubgoalConfig,
) -> SubgoalState:
    """A fresh run: initialised pi_phi, equipartition labels (``eq:initgoal``), empty history."""
    k_params, k_run = jax.random.split(raw_key(key))
    params = network.init(k_params, data.inputs(data.obs[0, :1]))
    return SubgoalState(
        step=jnp.int32(0),
        params=params,
        opt_state=optimizer.init(params),
        labels=equipartition(data.lengths, cfg.n_goals, data.obs.shape[1]),
        key=k_run,
        rounds=jnp.int32(0),
        done=jnp.bool_(False),
        stop_at=jnp.int32(cfg.max_iterations),
        history=RelabelHistory.empty(cfg.max_rounds),
    )


def _compiled(network: SubgoalNet, cfg: SubgoalConfig) -> tuple[Any, Any, Any]:
    """The jitted ``init(key, data)``, ``chunk(state, data)`` (a scan, or a host loop of jitted steps) and
    ``relabel(state, data, loss)`` of a run."""
    optimizer = make_optimizer(cfg)
    init_jit = jax.jit(functools.partial(init_state, network=network, optimizer=optimizer, cfg=cfg))
    if uses_host_loop(cfg.host_loop, network.conv):
        step_jit = jax.jit(functools.partial(sgd_step, network=network, optimizer=optimizer, cfg=cfg))
        chunk_jit = host_loop_chunk(step_jit, cfg.iterations_per_chunk)
    else:
        chunk_jit = jax.jit(functools.partial(train_chunk, network=network, optimizer=optimizer, cfg=cfg))
    relabel_jit = jax.jit(functools.partial(relabel, network=network, cfg=cfg))
    return init_jit, chunk_jit, relabel_jit


def make_learner(data: SubgoalData, cfg: SubgoalConfig) -> Learner:
    """The sub-goal learner for the one training loop (:func:`sgd_jax.loop.run`).

    ``chunk``: ``cfg.iterations_per_chunk`` jitted SGD iterations (:func:`train_chunk`, or a host loop of jitted
    steps, see ``host_loop``; a no-op with NaN metrics once ``step >= stop_at``, so resuming a finished run trains no
    further); ``on_chunk``: the jitted :func:`sgd_jax.subgoals.inference.relabel` when the chunk ended on a scheduled
    relabel iteration and the run has not converged; ``should_stop``: ``step >= stop_at``. ``data`` is passed to the
    jitted functions as an argument (never baked in as a constant).
    """
    network = make_network(cfg, data.input_shape)
    init_jit, chunk_jit, relabel_jit = _compiled(network, cfg)

    def init(key: jax.Array) -> SubgoalState:
        return init_jit(key, data)

    def chunk(state: SubgoalState) -> tuple[SubgoalState, dict[str, jax.Array]]:
        if int(state.step) >= int(state.stop_at):  # a resumed run that had stopped: train no further
            nan = np.full(cfg.iterations_per_chunk, np.nan, np.float32)
            return state, {name: nan for name in ("loss", "ce", "casl", "accuracy")}
        return chunk_jit(state, data)

    def host_metrics(state: SubgoalState, metrics: dict[str, Any]) -> dict[str, float]:
        return {**{k: float(np.mean(v)) for k, v in metrics.items()}, "rounds": int(state.rounds)}

    def on_chunk(state: SubgoalState, metrics: dict[str, Any]) -> tuple[SubgoalState, dict[str, float]]:
        if bool(state.done) or int(state.step) < cfg.relabel_iteration(int(state.rounds)):
            return state, {}
        state, info = relabel_jit(state, data, jnp.mean(metrics["loss"]))
        return state, {"labels_changed": float(info["changed"]), **{f"relabel/{k}": float(v) for k, v in info.items()}}

    def should_stop(state: SubgoalState, metrics: dict[str, Any]) -> bool:
        return int(state.step) >= int(state.stop_at)

    return Learner(
        name="subgoals",
        init=init,
        chunk=chunk,
        units_per_chunk=cfg.iterations_per_chunk,
        unit_name="iterations",
        host_metrics=host_metrics,
        on_chunk=on_chunk,
        should_stop=should_stop,
    )


def history_records(state: SubgoalState) -> list[dict[str, float]]:
    """The relabelling history as JSON-able records, one per round that ran."""
    h = jax.device_get(state.history)
    return [
        {
            "round": r + 1,
            "iteration": int(h.iteration[r]),
            "changed": float(h.changed[r]),
            "loss": float(h.loss[r]),
            "accuracy": float(h.accuracy[r]),
            "accuracy_new": float(h.accuracy_new[r]),
            "cost": float(h.cost[r]),
        }
        for r in range(int(state.rounds))
    ]
