"""Throughput of sub-goal learning (sgd_jax.subgoals): the authors' 100k-iteration schedule, relabelling included.

The authors' PyTorch code needs ~0.11 s per iteration on an H100 (batches of 10 trajectories, a Python loop over
pairs), so its 100k-iteration schedule takes ~3 hours. This script runs the same amount of learning with the
sub-goal learner (the :class:`sgd_jax.loop.Learner` of :func:`sgd_jax.subgoals.make_learner`) and times it.

Cases:

``state``
    An Ant-like set (:func:`sgd_jax.data.synthetic.ant_like`: 400 trajectories of 200-1000 steps, obs dim 29, n_g = 15),
    the paper preset (batch 10, Adam 1e-4 + L2 5e-4, relabel at 8k then every 4k, 23 rounds, 4k on the final labels:
    100k iterations) with ``epsilon = 0``, so it never stops early: all 100k iterations and 23 DTW relabellings run.
``pixels``
    84x84x3 frames (:func:`sgd_jax.data.synthetic.pixel_like`: 40 trajectories of 100-200 frames, n_g = 4) through the
    conv net, a shorter schedule (no time goal; the per-iteration time is reported and extrapolated to 100k).
``pixel_set``
    A real ball_maze set (``--set``, default ``sets/ball_maze_mpc``: the paper-size MPC set), its states rendered to
    the pixel env's 84x84x3 frames on the device batch by batch (``python -m sgd_jax.subgoals --obs pixels``'s
    path, :func:`sgd_jax.data.observations.for_set`), n_g = 4, the paper preset with ``epsilon = 0``: all 100k
    iterations and 23 relabellings over every frame of the set, measured, not extrapolated (the preset's batch and
    chunk: ``--batch-size`` and ``--chunk`` are the state case's). Its JSON is ``..._<backend>_pixel_set.json``.

Three ways to run each (``--mode``): ``compute`` calls the learner's ``init`` / ``chunk`` / ``on_chunk`` /
``should_stop`` directly (what the device does, no disk), ``loop`` runs :func:`sgd_jax.loop.run` in a temporary run
directory (metrics, TensorBoard, an orbax checkpoint after every chunk: what ``python -m sgd_jax.subgoals`` does),
and ``profile`` cuts one SGD iteration into nested prefixes, each run ``--profile-iterations`` times in one jitted
``lax.scan`` (compiled by a first call, then the median of 3 calls; the parameters stay at their initial values
but for ``step``'s, which trains them through the call):
``draw`` (B distinct trajectories drawn and their stored observations, labels and masks gathered), ``render`` (+ the
classifier's inputs made from them: the frames, for ``pixel_set``; nothing for stored inputs), ``forward`` (+ the
network), ``loss`` (+ CE and CASL), ``grad`` (+ the backward pass) and ``step`` (the learner's whole iteration, Adam
included). Each prefix ends in a scalar it accumulates (the batch's labels and masks included), so nothing is dead
code; a piece's cost is its prefix less the one before (``pieces_ms``: they add up to ``step`` by construction).
XLA fuses each prefix on its own (``render``'s sum may fuse the frames away that ``forward`` must write), so a piece
can come out low, or negative where noise exceeds it: the pieces say what dominates, not a ledger.
``--space-to-depth on`` runs the image cases' strided convolutions in their space-to-depth form
(``SubgoalConfig.space_to_depth``: the same model and parameters, another program), ``off`` as given, ``both`` each
way in turn in the same process (rows say which), ``auto`` (the default) as the learner's default does: on but on
the CPU. Every time is wall-clock, with the device synchronised;
``total_s`` includes compilation (reported apart too).

Writes a JSON (``--out``, default ``benchmarks/results/subgoal_throughput_<backend>.json``) with the device name,
and prints a summary to stderr::

    python benchmarks/subgoal_throughput.py                                   # state + pixels, compute mode
    python benchmarks/subgoal_throughput.py --case state --mode compute loop  # both modes
    python benchmarks/subgoal_throughput.py --small                           # a CPU-sized smoke run
    python benchmarks/subgoal_throughput.py --case pixel_set                  # the 400 MPC trajectories' frames
    python benchmarks/subgoal_throughput.py --case pixel_set --mode profile   # where one iteration's time goes
    python benchmarks/subgoal_throughput.py --case pixel_set --space-to-depth both  # the two conv programs
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from sgd_jax import subgoals
from sgd_jax.data import synthetic
from sgd_jax.subgoals.networks import uses_space_to_depth

AUTHORS_S_PER_ITERATION = 0.11  # REFERENCE.md: the authors' PyTorch code on one H100


def log(*args: Any) -> None:
    print(*args, file=sys.stderr, flush=True)


def drive(learner: Any, seed: int) -> dict[str, Any]:
    """Runs ``learner`` to its stop with the loop's call sequence, no disk; times every chunk and relabelling."""
    t0 = time.perf_counter()
    state = jax.block_until_ready(learner.init(jax.random.PRNGKey(seed)))
    init_s = time.perf_counter() - t0
    chunks, relabels = [], []
    while True:
        t = time.perf_counter()
        state, metrics = learner.chunk(state)
        metrics = jax.device_get(metrics)  # synchronises, as the loop does
        chunks.append(time.perf_counter() - t)
        t = time.perf_counter()
        state, extra = learner.on_chunk(state, metrics)
        if extra:
            jax.block_until_ready(state)
            relabels.append(time.perf_counter() - t)
        if learner.should_stop(state, {}):
            break
    total_s = time.perf_counter() - t0
    return {"state": state, "init_s": init_s, "chunks_s": chunks, "relabels_s": relabels, "total_s": total_s}


def run_loop(learner: Any, seed: int, total: int) -> dict[str, Any]:
    """Runs ``learner`` through :func:`sgd_jax.loop.run` in a temporary directory (checkpoint after every chunk)."""
    from sgd_jax import loop

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        result = loop.run(
            learner, run_dir=Path(tmp) / "run", total_units=total, config={"benchmark": True}, seed=seed, progress=False
        )
        jax.block_until_ready(result.state)
        total_s = time.perf_counter() - t0
        lines = loop.read_metrics(Path(tmp) / "run")
    return {
        "state": result.state,
        "total_s": total_s,
        "chunks": result.chunks,
        "first_chunk_s": lines[0]["wall_time"] if lines else None,
    }


#: ``--mode profile``'s nested prefixes of one iteration, in order.
PROFILE_PIECES = ("draw", "render", "forward", "loss", "grad", "step")


def profile_iteration(
    cfg: subgoals.SubgoalConfig, data: subgoals.SubgoalData, seed: int, iterations: int, repeats: int = 3
) -> dict[str, Any]:
    """Seconds per iteration of each prefix of :func:`sgd_jax.subgoals.learner.sgd_step` (``PROFILE_PIECES``)."""
    import functools

    from sgd_jax.subgoals import learner as sg_learner
    from sgd_jax.subgoals import losses
    from sgd_jax.subgoals.networks import make_network

    network = make_network(cfg, data.input_shape)
    optimizer = sg_learner.make_optimizer(cfg)
    state = jax.jit(functools.partial(sg_learner.init_state, network=network, optimizer=optimizer, cfg=cfg))(
        jax.random.PRNGKey(seed), data
    )
    jnp = jax.numpy

    def total(tree: Any) -> jax.Array:
        return sum(jnp.sum(x.astype(jnp.float32)) for x in jax.tree.leaves(tree))

    def prefix(piece: str, key: jax.Array, data: subgoals.SubgoalData, st: Any) -> jax.Array:
        idx = jax.random.choice(key, data.lengths.shape[0], (cfg.batch_size,), replace=False)
        obs, labels, mask = data.obs[idx], st.labels[idx], data.mask[idx]
        if piece == "draw":
            return total(obs) + total(labels) + total(mask)
        inputs = data.inputs(obs)
        if piece == "render":
            return total(inputs) + total(labels) + total(mask)
        gathered = total(labels) + total(mask)  # as in the prefixes before: the same gathers in every prefix
        if piece == "forward":
            return total(network.apply(st.params, inputs)) + gathered
        if piece == "loss":
            return losses.loss_fn(st.params, network, inputs, labels, mask, cfg)[0] + gathered
        grads = jax.grad(lambda p: losses.loss_fn(p, network, inputs, labels, mask, cfg)[0])(st.params)
        return total(grads) + gathered

    def scan_of(piece: str):
        if piece == "step":

            def run(st, data):
                st = jax.lax.scan(
                    lambda c, _: (sg_learner.sgd_step(c, data, network, optimizer, cfg)[0], None),
                    st,
                    None,
                    length=iterations,
                    unroll=cfg.scan_unroll,  # as the learner's chunk scans
                )[0]
                return total(st.params)

            return jax.jit(run)

        def run(st, data):
            def body(carry, _):
                key, acc = carry
                key, k = jax.random.split(key)
                return (key, acc + prefix(piece, k, data, st)), None

            return jax.lax.scan(body, (st.key, jnp.float32(0)), None, length=iterations)[0][1]

        return jax.jit(run)

    out: dict[str, Any] = {"iterations_per_call": iterations, "repeats": repeats, "first_call_s": {}, "ms": {}}
    for piece in PROFILE_PIECES:
        fn = scan_of(piece)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(state, data))
        out["first_call_s"][piece] = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(fn(state, data))
            times.append(time.perf_counter() - t0)
        out["ms"][piece] = 1e3 * statistics.median(times) / iterations
        log(f"  {piece:<8} {out['ms'][piece]:8.4f} ms an iteration (first call {out['first_call_s'][piece]:.1f} s)")
    ms = out["ms"]
    out["pieces_ms"] = {
        piece: ms[piece] - (ms[PROFILE_PIECES[i - 1]] if i else 0.0) for i, piece in enumerate(PROFILE_PIECES[:-1])
    }
    out["pieces_ms"]["optimizer"] = ms["step"] - ms["grad"]
    return out


def summarise(
    case: str, mode: str, cfg: subgoals.SubgoalConfig, data: subgoals.SubgoalData, out: dict[str, Any]
) -> dict[str, Any]:
    state = out.pop("state")
    iterations = int(state.step)
    row: dict[str, Any] = {
        "case": case,
        "mode": mode,
        "iterations": iterations,
        "rounds": int(state.rounds),
        "n_trajectories": int(data.obs.shape[0]),
        "t_max": int(data.obs.shape[1]),
        "obs_shape": list(data.obs.shape[2:]),
        "states": int(np.asarray(data.mask).sum()),
        "batch_size": cfg.batch_size,
        "iterations_per_chunk": cfg.iterations_per_chunk,
        "scan_unroll": cfg.scan_unroll,
        "n_goals": cfg.n_goals,
        "total_s": out["total_s"],
    }
    if data.obs_fn is not None:  # the inputs are frames rendered from the stored states
        row["rendered"] = data.obs_fn.describe()
    if mode == "compute":
        chunks, relabels = out["chunks_s"], out["relabels_s"]
        steady = statistics.median(chunks[1:]) if len(chunks) > 1 else chunks[0]
        relabel_steady = statistics.median(relabels[1:]) if len(relabels) > 1 else (relabels or [0.0])[0]
        row.update(
            {
                "init_s": out["init_s"],
                "first_chunk_s": chunks[0],
                "first_relabel_s": relabels[0] if relabels else None,
                "compile_s_estimate": chunks[0] - steady + ((relabels[0] - relabel_steady) if relabels else 0.0),
                "chunk_s_median": steady,
                "relabel_s_median": relabel_steady if relabels else None,
                "relabel_s_total": float(sum(relabels)),
                "ms_per_iteration_steady": 1e3 * steady / cfg.iterations_per_chunk,
                "iterations_per_s_steady": cfg.iterations_per_chunk / steady,
            }
        )
        row["projected_100k_s"] = (
            row["ms_per_iteration_steady"] * 100
            + row["compile_s_estimate"]
            + (relabel_steady * 23 if relabels else 0.0)
        )
    else:
        row.update({"chunks": out["chunks"], "first_chunk_s": out["first_chunk_s"]})
    row["speedup_vs_authors"] = AUTHORS_S_PER_ITERATION * iterations / out["total_s"]
    return row


def make_case(args: argparse.Namespace, case: str) -> tuple[subgoals.SubgoalConfig, subgoals.SubgoalData]:
    if case == "state":
        if args.small:
            tset = synthetic.ant_like(40, min_length=50, max_length=120, obs_dim=29, seed=args.seed)
            sched = {"first_relabel": 400, "relabel_every": 200, "final_iterations": 200, "iterations_per_chunk": 200}
        else:
            tset = synthetic.ant_like(
                args.n, min_length=args.min_len, max_length=args.max_len, obs_dim=29, seed=args.seed
            )
            sched = {"iterations_per_chunk": args.chunk}
        cfg = subgoals.SubgoalConfig.preset(
            "paper", n_goals=15, epsilon=0.0, batch_size=args.batch_size, scan_unroll=args.unroll, **sched
        )
        if args.batch_size != 10:  # the same trajectories seen in fewer, larger batches: scale the schedule
            names = ("first_relabel", "relabel_every", "final_iterations")
            sched = {name: max(1, getattr(cfg, name) * 10 // args.batch_size) for name in names}
            chunk = math.gcd(*sched.values())
            cfg = dataclasses.replace(cfg, **sched, iterations_per_chunk=chunk if args.chunk % chunk else args.chunk)
    elif case == "pixel_set":
        from sgd_jax import data as sets
        from sgd_jax.data import observations

        tset = sets.load(args.set, require=("obs",))
        if args.small:  # a CPU: the first 8 trajectories, a 120-iteration schedule of batches of 4
            tset = tset.subset(np.arange(min(8, tset.num_trajectories)))
            sched = {"first_relabel": 40, "relabel_every": 40, "final_iterations": 40, "max_rounds": 2,
                     "iterations_per_chunk": 40, "batch_size": 4, "eval_batch": 4}  # fmt: skip
        else:
            sched = {}
        cfg = subgoals.SubgoalConfig.preset("paper", n_goals=4, epsilon=0.0, scan_unroll=args.unroll, **sched)
        return cfg, subgoals.prepare_data(tset, cfg, observations.for_set(tset, "pixels"))
    else:
        n, lo, hi, it = (10, 20, 30, 20) if args.small else (40, 100, 200, 500)
        tset = synthetic.pixel_like(n, min_length=lo, max_length=hi, n_regions=4, seed=args.seed)
        cfg = subgoals.SubgoalConfig.preset(
            "paper",
            n_goals=4,
            epsilon=0.0,
            first_relabel=2 * it,
            relabel_every=it,
            final_iterations=it,
            max_rounds=2,
            iterations_per_chunk=it,
            eval_batch=4,
            scan_unroll=args.unroll,
        )
    return cfg, subgoals.prepare_data(tset, cfg)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--case", nargs="+", choices=("state", "pixels", "pixel_set"), default=["state", "pixels"])
    p.add_argument("--set", default="sets/ball_maze_mpc", help="pixel_set case: the ball_maze set it learns from")
    p.add_argument("--mode", nargs="+", choices=("compute", "loop", "profile"), default=["compute"])
    p.add_argument(
        "--profile-iterations", type=int, default=500, help="profile mode: iterations per timed call of each prefix"
    )
    p.add_argument("--n", type=int, default=400, help="state case: trajectories")
    p.add_argument("--min-len", type=int, default=200, help="state case: shortest trajectory")
    p.add_argument("--max-len", type=int, default=1000, help="state case: longest trajectory")
    p.add_argument(
        "--batch-size",
        type=int,
        default=10,
        help="state case: trajectories per iteration (the "
        "schedule is divided by batch_size / 10: the same number of trajectories seen)",
    )
    p.add_argument("--chunk", type=int, default=4000, help="state case: iterations per chunk (divides 4000)")
    p.add_argument("--unroll", type=int, default=1, help="the chunk scan's unroll")
    p.add_argument(
        "--small",
        action="store_true",
        help="CPU-sized: state 40 short trajectories and a 4.6k-iteration schedule; pixel_set 8 trajectories, 120",
    )
    p.add_argument(
        "--space-to-depth",
        choices=("auto", "off", "on", "both"),
        default="auto",
        help="the image cases' conv net: strided convolutions as given (off), in their space-to-depth form (on, "
        "SubgoalConfig.space_to_depth: the same model), each in turn, side by side (both), or the default's choice "
        "(auto: on but on the CPU)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--out", default=None, help="JSON path (default benchmarks/results/subgoal_throughput_<backend>[_small].json)"
    )
    args = p.parse_args(argv)
    if args.profile_iterations < 1:
        p.error("--profile-iterations must be >= 1")
    backend = jax.default_backend()
    device = jax.devices()[0]
    log(f"backend {backend}, device {device.device_kind}, jax {jax.__version__}")
    rows = []
    s2d_values = {"auto": (None,), "off": (False,), "on": (True,), "both": (False, True)}[args.space_to_depth]
    for case in args.case:
        base_cfg, data = make_case(args, case)
        for s2d in s2d_values if case != "state" else (False,):  # the conv net's program; states take the MLP
            cfg = dataclasses.replace(base_cfg, space_to_depth=s2d)
            for mode in args.mode:
                tag = {"space_to_depth": uses_space_to_depth(s2d)} if case != "state" else {}
                if mode == "profile":
                    log(f"profile of one {case} iteration (batch {cfg.batch_size}, {args.profile_iterations} a call"
                        f"{', space-to-depth convolutions' if uses_space_to_depth(s2d) else ''}):")  # fmt: skip
                    row = {"case": case, "mode": mode, **tag, "batch_size": cfg.batch_size,
                           "t_max": int(data.obs.shape[1])}  # fmt: skip
                    row.update(profile_iteration(cfg, data, args.seed, args.profile_iterations))
                    if data.obs_fn is not None:
                        row["rendered"] = data.obs_fn.describe()
                    rows.append(row)
                    continue
                learner = subgoals.make_learner(data, cfg)  # fresh jit caches: every mode pays its own compile
                if mode == "compute":
                    out = drive(learner, args.seed)
                else:
                    out = run_loop(learner, args.seed, cfg.max_iterations)
                row = {**tag, **summarise(case, mode, cfg, data, out)}
                rows.append(row)
                log(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}))
    result = {
        "benchmark": "subgoal_throughput",
        "backend": backend,
        "device": device.device_kind,
        "device_count": jax.device_count(),
        "jax": jax.__version__,
        "python": platform.python_version(),
        "argv": sys.argv[1:] if argv is None else argv,
        "xla_flags": os.environ.get("XLA_FLAGS"),  # a run under other XLA flags says so
        "authors_s_per_iteration": AUTHORS_S_PER_ITERATION,
        "rows": rows,
    }
    cases = "_pixel_set" if "pixel_set" in args.case else ""  # its own file: the synthetic cases' stay as they are
    profile = "_profile" if args.mode == ["profile"] else ""
    default = f"subgoal_throughput_{backend}{cases}{profile}{'_small' if args.small else ''}.json"
    path = Path(args.out) if args.out else Path(__file__).resolve().parent / "results" / default
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2) + "\n")
    log(f"wrote {path}")


if __name__ == "__main__":
    main()
