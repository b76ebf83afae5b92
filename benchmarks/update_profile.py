"""Where our A2C update spends its time: its parts timed alone on one real unroll, beside the chunk they sit in.

Method `dense` (no model to train first). Per unroll, the chunk computes the method's reward and then calls the
update (`sgd_jax.agents.a2c.update`); the parts, in order:

* `stats`: the running observation statistics updated with the unroll's observations (`update_stats`);
* `reward`: the method's reward on the unroll (`static.reward_fn`; the dense method's is a lookup, a sub-goal
  method's runs its classifier and Deep SVDD);
* `forward`: the network on `obs` (policy and value) and the value on `next_obs`, normalised (`forward` twice);
* `advantages`: GAE / n-step returns by the reverse `lax.scan` (`compute_advantages`);
* `loss`: the whole loss, forward included (`a2c.loss`);
* `grad`: its gradient (`jax.grad` of the loss: forward + backward);
* `optimizer`: clipping + Adam / RMSProp on a given gradient and applying it (`optimizer.update`, `apply_updates`);
* `update`: `a2c.update`, statistics first, as the chunk calls it.

Each part is one jitted function called back to back on the same inputs (one seed, the unroll of a real rollout
from the setup's initial state; `stats` only where the update runs it: float observations, `normalize_observations`
on). A part's figure (`ms`) is its median call time less its own `floor`: the median of a jitted call with the same
inputs returning zeros of the same outputs (the host's launch, argument and result handling, which a chunk's
`lax.scan` does not pay per update; `dispatch` is the floor of a scalar call). Beside them, the same setup's chunk
(`updates_per_chunk` x (rollout + reward + update), `a2c_chunk` of `train_throughput.py`) and its rollouts alone:
(chunk - rollouts) / chunk is the share of everything that is not acting (the reward, its diagnostics, the episode
metrics and the update), `non_rollout_ms_per_update` the same per update. Beside them, on the same card, the same
rollouts on the chunk's seeds axis of 1 (`rollouts_on_seed_axis`: the chunk vmaps its program over the seeds) and
the wrapped env alone under random actions for the same env steps (`raw_env`, `train_throughput.py`'s `raw`) and
replaying the actions the rollouts took (`replayed_actions`: the physics of the policy's actions without its
forward, sampling and transition record; `rollouts_vs_replay` is the acting's own cost, `replay_vs_raw` what the
actions do to the physics) and the policy alone on the observations the rollouts saw (`policy_on_recorded_obs`:
its forward and a sample at each step, in a scan as the rollouts run them, no env: how much of the acting's cost
is the policy's); `--trace` adds, per span, what the device ran in one call (the profiler's events summed by
kernel name: `chunk.trace`), so
`chunk_vs_raw` is the loop's chunk against the env in one run. Parts overlap (`loss` contains `forward`
and `advantages`, `grad` contains `loss`, `update` contains every part but `reward`): they say what dominates, not
a sum. Compile events are counted per part (`_common.CompileLog`; each part is jitted afresh, so its first call
compiles); `steady_compiles` sums the timed calls' backend compiles (0 is the claim).

    python benchmarks/update_profile.py --task ant_target --num-envs 4096            # one GPU
    python benchmarks/update_profile.py --task point_mass --num-envs 16 --repeats 5  # a CPU, seconds
    python benchmarks/update_profile.py --task ant_target --num-envs 16384 --sections chunk  # the chunk split only

Writes a JSON (`--out`, default `benchmarks/results/update_profile_<device>_<task>_<envs>.json`: device, versions,
settings, every part's milliseconds and share of `update`, the chunk split) and prints a table to stderr. The two
sections (`--sections`, default both: `parts`, the update's parts; `chunk`, the chunk against its rollouts and the
env) each compile their own programs (on ant_target, about 8 and 6 env-sized compiles); the JSON is written after
each section with `sections_done` and each section's `wall_s`, so a run stopped by a time limit keeps what it
finished (`complete` false).
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import optax

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import CompileLog, device_tag, write_json  # noqa: E402
from _trace import kernel_summary  # noqa: E402
from train_throughput import _random_chunk, _rollout_chunk, _versions, a2c_config  # noqa: E402

from sgd_jax import train  # noqa: E402
from sgd_jax.agents import a2c  # noqa: E402
from sgd_jax.train.steps import newest_frames, unroll_batch  # noqa: E402

#: The update's parts, in the order they are timed and reported.
PARTS = ("stats", "reward", "forward", "advantages", "loss", "grad", "optimizer", "update")
#: The script's sections (`--sections`: these, in the order given).
SECTIONS = ("parts", "chunk")
#: The chunk's spans, each timed with its compile events.
CHUNK_SPANS = ("chunk", "rollouts", "rollouts_on_seed_axis", "raw_env", "replayed_actions", "policy_on_recorded_obs")


def log(*args) -> None:
    print(*args, file=sys.stderr, flush=True)


def time_part(fn, args: tuple, repeats: int) -> dict:
    """The first call (compile + run) and the median of `repeats` later calls of `fn(*args)` (seconds), with the
    compile events of each span."""
    with CompileLog() as compiles:
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        first = time.perf_counter() - t0
        first_compiles = compiles.cut()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*args))
            times.append(time.perf_counter() - t0)
        timed = compiles.cut()
    return {
        "first_call_s": first,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "repeats": repeats,
        "compiles": {"first_call": first_compiles, "timed_calls": timed},
    }


def one_unroll(fns: train.TrainFns, reward_params: Any) -> tuple[Any, a2c.Batch, Any]:
    """(one seed's state, the `a2c.Batch` the update would get from its next unroll, that unroll's transitions)."""
    state = jax.tree.map(lambda x: x[0], jax.block_until_ready(fns.init(jax.random.PRNGKey(0))))
    state, tr, _ = fns.rollout(state, jax.random.PRNGKey(1))
    static = fns.static
    policy_tr, tr = tr, newest_frames(tr, static.cfg.frame_stack)
    reward = jax.jit(static.reward_fn)(reward_params, tr).astype(jnp.float32)
    return state, unroll_batch(policy_tr, tr, reward), tr  # the dense method gives no policy advantages


def profile_update(fns: train.TrainFns, reward_params: Any, repeats: int) -> dict:
    """Every part of the update, timed alone on one real unroll (module docstring)."""
    static, cfg = fns.static, fns.cfg.a2c
    state, batch, tr = one_unroll(fns, reward_params)
    params, stats, key = state.params, state.obs_stats, jax.random.PRNGKey(2)
    network, optimizer = static.network, static.optimizer
    learned = a2c.Learned(params=params, opt_state=state.opt_state, obs_stats=stats)
    loss = functools.partial(a2c.loss, network=network, cfg=cfg)

    def forward(p, s, b):
        out = a2c.forward(network, p, s, b.obs, cfg)
        return out.value, out.dist.log_prob(b.raw_action), a2c.forward(network, p, s, b.next_obs, cfg).value

    values, _, next_values = jax.jit(forward)(params, stats, batch)
    grads = jax.jit(jax.grad(loss, has_aux=True))(params, stats, batch, key)[0]

    def optimizer_step(g, opt_state, p):
        updates, opt_state = optimizer.update(g, opt_state, p)
        return optax.apply_updates(p, updates), opt_state

    advantages = functools.partial(a2c.compute_advantages, discount=cfg.discount, gae_lambda=cfg.gae_lambda)
    parts = {
        "stats": (a2c.update_stats, (stats, batch.obs)),
        "reward": (static.reward_fn, (reward_params, tr)),
        "forward": (forward, (params, stats, batch)),
        "advantages": (advantages, (batch.reward, values, next_values, batch.termination, batch.done)),
        "loss": (loss, (params, stats, batch, key)),
        "grad": (jax.grad(loss, has_aux=True), (params, stats, batch, key)),
        "optimizer": (optimizer_step, (grads, state.opt_state, params)),
        "update": (
            functools.partial(a2c.update, network=network, optimizer=optimizer, cfg=cfg),
            (learned, batch, key),
        ),
    }
    if not (cfg.normalize_observations and jnp.issubdtype(batch.obs.dtype, jnp.floating)):
        del parts["stats"]  # the update does not run it
    out = {"dispatch": time_part(jax.jit(lambda x: x + 1), (jnp.zeros(()),), repeats)}
    for name, (fn, args) in parts.items():
        out[name] = time_part(jax.jit(lambda *a, fn=fn: fn(*a)), args, repeats)  # a fresh function: it compiles
        out[name]["floor"] = time_part(_floor(fn, args), args, repeats)
        out[name]["ms"] = 1e3 * (out[name]["median_s"] - out[name]["floor"]["median_s"])
        log(f"  {name:<10} {1e3 * out[name]['median_s']:9.3f} ms, floor {1e3 * out[name]['floor']['median_s']:.3f}")
    for name in parts:
        out[name]["share_of_update"] = out[name]["ms"] / out["update"]["ms"] if out["update"]["ms"] > 0 else None
    return out


def _floor(fn, args: tuple):
    """A jitted call taking `args` and returning zeros shaped like `fn(*args)`: the part's cost without its work."""
    shapes = jax.eval_shape(fn, *args)
    return jax.jit(lambda *a: jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes))


def _rollout_actions(state, key, *, fns, updates):
    """The actions `_rollout_chunk(state, key)` takes and the observations it acts on, each `[updates * unroll, B,
    ...]` in time order."""

    def body(carry, k):
        carry, tr, _ = train.rollout(carry, k, static=fns.static)
        return carry, (tr.action, tr.obs)

    _, (actions, obs) = jax.lax.scan(body, state, jax.random.split(key, updates))
    return actions.reshape((-1, *actions.shape[2:])), obs.reshape((-1, *obs.shape[2:]))


def _policy_on(params, obs_stats, obs, key, *, fns):
    """The rollouts' acting without the env: the policy's forward (normalised) and a sample from it at each of the
    recorded observations `[steps, B, ...]`, one step after the other in a `lax.scan` as the rollouts run them
    (a key split per step, as `train.rollout` does); returns a sum of the actions, so none is dead code."""
    static = fns.static

    def body(total, step):
        o, k = step
        output = a2c.forward(static.network, params, obs_stats, o, static.cfg.a2c)
        action, _ = output.dist.sample(k)
        return total + jnp.sum(action.astype(jnp.float32)), None

    keys = jax.random.split(key, obs.shape[0])
    return jax.lax.scan(body, jnp.float32(0), (obs, keys))[0]


def _replay(env_state, actions, *, env):
    """The wrapped env stepped from `env_state` with `actions` `[steps, B, ...]`, nothing else."""
    return jax.lax.scan(lambda s, a: (env.step(s, a), None), env_state, actions)[0]


def profile_chunk(fns: train.TrainFns, reward_params: Any, repeats: int, trace: bool = False) -> dict:
    """The setup's whole chunk (seeds axis of 1) and its rollouts alone: seconds per chunk call."""
    state = jax.block_until_ready(fns.init(jax.random.PRNGKey(0)))
    times = []
    with CompileLog() as compiles:  # the chunk donates its state: each call takes the last one's
        t0 = time.perf_counter()
        state = jax.block_until_ready(fns.chunk(state, reward_params)[0])
        first = time.perf_counter() - t0
        first_compiles = compiles.cut()
        for _ in range(repeats):
            t0 = time.perf_counter()
            state = jax.block_until_ready(fns.chunk(state, reward_params)[0])
            times.append(time.perf_counter() - t0)
        timed = compiles.cut()
    chunk = {"first_call_s": first, "compiles": {"first_call": first_compiles, "timed_calls": timed}}
    chunk.update(median_s=statistics.median(times), min_s=min(times), repeats=repeats)
    one = jax.tree.map(lambda x: x[0], state)
    updates = fns.cfg.updates_per_chunk
    rollouts = functools.partial(_rollout_chunk, fns=fns, updates=updates)
    roll_fn = jax.jit(rollouts)
    roll = time_part(roll_fn, (one, jax.random.PRNGKey(3)), repeats)
    # the same rollouts on the seeds axis of 1 the chunk runs them on (its vmap), and the wrapped env alone
    seeds_roll = time_part(jax.jit(jax.vmap(rollouts, in_axes=(0, None))), (state, jax.random.PRNGKey(3)), repeats)
    task = train.make_env(fns.cfg.task, fns.cfg.env)  # the action space; the env stepped is the run's wrapped one
    raw = jax.jit(
        functools.partial(
            _random_chunk,
            env=fns.static.env,
            steps=updates * fns.cfg.a2c.unroll_length,
            num_actions=getattr(task, "num_actions", None),
            action_size=task.action_size,
        )
    )
    raw_part = time_part(raw, ((one.env_state, jax.random.PRNGKey(4)),), repeats)
    # the env alone from the same state stepped with the actions the rollouts took (same key): the physics of the
    # policy's actions without the policy's forward, sampling and transition record
    actions, obs = jax.jit(functools.partial(_rollout_actions, fns=fns, updates=updates))(one, jax.random.PRNGKey(3))
    replay = jax.jit(functools.partial(_replay, env=fns.static.env))
    replay_part = time_part(replay, (one.env_state, actions), repeats)
    # and the acting without the env: the policy's forward and sampling on the observations the rollouts saw
    policy = jax.jit(functools.partial(_policy_on, fns=fns))
    policy_part = time_part(policy, (one.params, one.obs_stats, obs, jax.random.PRNGKey(5)), repeats)
    per_update_ms = 1e3 * (chunk["median_s"] - roll["median_s"]) / updates
    traces = None
    if trace:  # what the device ran in one call of each span (each compiled above: no compile in a trace)
        with CompileLog() as compiles:
            traces = {
                "rollouts": kernel_summary(roll_fn, (one, jax.random.PRNGKey(3))),
                "replayed_actions": kernel_summary(replay, (one.env_state, actions)),
                "policy_on_recorded_obs": kernel_summary(
                    policy, (one.params, one.obs_stats, obs, jax.random.PRNGKey(5))
                ),
                "chunk": kernel_summary(lambda st: fns.chunk(st, reward_params)[0], (state,)),  # last: it donates
            }
            traces["compiles"] = compiles.cut()
    return {
        "chunk": chunk,
        "rollouts": roll,
        "rollouts_on_seed_axis": seeds_roll,
        "raw_env": raw_part,
        "replayed_actions": replay_part,
        "policy_on_recorded_obs": policy_part,
        "rollouts_vs_raw": raw_part["median_s"] / roll["median_s"],
        "replay_vs_raw": raw_part["median_s"] / replay_part["median_s"],
        "rollouts_vs_replay": replay_part["median_s"] / roll["median_s"],
        "chunk_vs_raw": raw_part["median_s"] / chunk["median_s"],
        "updates_per_chunk": updates,
        "non_rollout_share_of_chunk": (chunk["median_s"] - roll["median_s"]) / chunk["median_s"],
        "non_rollout_ms_per_update": per_update_ms,
        **({"trace": traces} if traces is not None else {}),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--task", default="ant_target", help="task (envs_mjx.list_tasks() or point_mass)")
    parser.add_argument("--num-envs", type=int, default=4096, help="parallel envs (one seed)")
    parser.add_argument("--unroll", type=int, default=5, help="unroll length")
    parser.add_argument("--updates-per-chunk", type=int, default=20, help="A2C updates per jitted chunk")
    parser.add_argument("--repeats", type=int, default=50, help="timed calls per part (median)")
    parser.add_argument("--out", default=None, help="output JSON path")
    parser.add_argument(
        "--sections",
        nargs="+",
        choices=SECTIONS,
        default=list(SECTIONS),
        help="what to time, in this order (default: both)",
    )
    parser.add_argument(
        "--trace",
        action="store_true",
        help="chunk section: also trace one call of the rollouts, the replay, the policy alone and the chunk, and "
        "write what the device ran, summed by kernel name (_trace.kernel_summary), under chunk.trace",
    )
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.num_envs < 1 or args.unroll < 1 or args.updates_per_chunk < 1:
        parser.error("--repeats, --num-envs, --unroll and --updates-per-chunk must be positive")
    sections = list(dict.fromkeys(args.sections))  # in the order given, each once

    t_start = time.perf_counter()
    cfg = a2c_config(args.task, args.num_envs, args.unroll, args.updates_per_chunk, "pool")
    fns, reward_params = train.build(cfg)
    device = jax.devices()[0]
    result = {
        "device": getattr(device, "device_kind", str(device)),
        "backend": jax.default_backend(),
        "versions": _versions(),
        "xla_flags": os.environ.get("XLA_FLAGS"),  # a run under other XLA flags (command buffers, ...) says so
        "task": args.task,
        "method": "dense",
        "num_envs": args.num_envs,
        "unroll_length": args.unroll,
        "updates_per_chunk": args.updates_per_chunk,
        "network": {"policy": list(cfg.network.policy_hidden_sizes), "value": list(cfg.network.value_hidden_sizes)},
        "optimizer": cfg.a2c.optimizer,
        "sections": sections,
        "sections_done": [],
        "wall_s": {"build": time.perf_counter() - t_start},
        "complete": False,
    }
    out = Path(
        args.out
        or Path(__file__).resolve().parent
        / "results"
        / f"update_profile_{device_tag()}_{args.task}_{args.num_envs}.json"
    )
    log(f"device {result['device']} ({result['backend']}), {args.task}, {args.num_envs} envs, unroll {args.unroll}")
    for name in sections:
        t0 = time.perf_counter()
        if name == "parts":
            result["parts"] = profile_update(fns, reward_params, args.repeats)
        else:
            result["chunk"] = profile_chunk(fns, reward_params, max(3, args.repeats // 10), trace=args.trace)
        result["wall_s"][name] = time.perf_counter() - t0
        result["sections_done"].append(name)
        result["complete"] = len(result["sections_done"]) == len(sections)
        result["steady_compiles"] = _steady_compiles(result)
        write_json(result, out)  # after each section: a run stopped later keeps this one
        log(f"[{name}] {result['wall_s'][name]:.1f} s; wrote {out}")
    _report(result)
    return 0


def _steady_compiles(result: dict) -> int:
    """The backend compiles of every timed call of the sections done (0 is the claim)."""
    spans = []
    if "parts" in result:
        parts = result["parts"]
        spans.append(parts["dispatch"]["compiles"]["timed_calls"])
        spans += [s["compiles"]["timed_calls"] for n in PARTS if n in parts for s in (parts[n], parts[n]["floor"])]
    if "chunk" in result:
        spans += [result["chunk"][n]["compiles"]["timed_calls"] for n in CHUNK_SPANS]
    return sum(span["backend_compiles"] for span in spans)


def _report(result: dict) -> None:
    """The summary lines on stderr."""
    if "parts" in result:
        log(
            f"dispatch {1e3 * result['parts']['dispatch']['median_s']:.3f} ms; update alone "
            f"{result['parts']['update']['ms']:.3f} ms"
        )
    log(f"steady compiles {result['steady_compiles']} (sections {', '.join(result['sections_done'])})")
    if "chunk" in result:
        c = result["chunk"]
        log(
            f"in the chunk, all but the rollouts {c['non_rollout_ms_per_update']:.3f} ms an update "
            f"({100 * c['non_rollout_share_of_chunk']:.1f}% of the chunk)"
        )
        log(
            f"seconds a chunk's worth of env steps: raw env {c['raw_env']['median_s']:.4f}, rollouts "
            f"{c['rollouts']['median_s']:.4f}, the env replaying their actions "
            f"{c['replayed_actions']['median_s']:.4f}, rollouts on the seed axis "
            f"{c['rollouts_on_seed_axis']['median_s']:.4f}, the policy alone on their observations "
            f"{c['policy_on_recorded_obs']['median_s']:.4f}, chunk {c['chunk']['median_s']:.4f} (chunk / raw rate "
            f"{c['chunk_vs_raw']:.3f})"
        )
    for name in [n for n in PARTS if n in result.get("parts", {})]:
        share = result["parts"][name]["share_of_update"]
        log(f"  {name:<10} {result['parts'][name]['ms']:9.3f} ms  {'' if share is None else f'{100 * share:5.1f}%'}")


if __name__ == "__main__":
    raise SystemExit(main())
