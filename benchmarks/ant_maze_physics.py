"""Where ant_maze's physics time goes, and what each wall lever buys: env-steps/s side by side with brax's ant.

    python benchmarks/ant_maze_physics.py [--batch-sizes 4096] [--steps 100] [--repeats 3] [--variants ...]
        [--profile-variants brax_ant ant_maze] [--profile-reps 20] [--out FILE.json]

Rates: for each variant and batch size, a jitted `lax.scan` of `--steps` control steps of the vmapped env under
random actions (`env_throughput.build`), compile apart (the first call), the median of `--repeats` calls after a
second, warm-up call (`_common.time_calls`); every rate also as a ratio to brax's ant and to the default ant_maze
at the same batch size. A variant is a task name with config overrides, `ant_maze:max_wall_pairs=6,...` (the
levers are `envs_mjx.ant.AntMazeConfig` options: `wall_collision="capsules"`, `max_wall_pairs`,
`hip_wall_contacts`; their docstrings say what each changes in the simulated world).

Profile (`--profile-variants`, at the first batch size): MJX's physics step cut into the pieces `mjx.step` runs,
each jitted and vmapped on its own over one fixed batch of states (the rate run's final states, made into fresh
`mjx.Data` by `mjx.forward`): kinematics (`fwd_position` without collision and constraints: kinematics, com, crb,
factor_m, transmission), collision (`collision_driver.collision`), make_constraint, velocity and actuation
(`fwd_velocity`, `fwd_actuation`, `fwd_acceleration`), the solver and the integrator; the whole `mjx.step` too.
Each collision function is timed alone on its own pairs (as many as the driver evaluates after MJX's
`max_geom_pairs` cull), so the driver's own work (contact parameters, the cull, the `max_contact_points` top-k,
concatenation) is the collision piece less their sum. A piece returns only the fields it writes; its time is the
median over `--repeats` of `--profile-reps` back-to-back calls, less the time of a call that does next to nothing
(`call_overhead_s`). Pieces jitted apart lose XLA's fusion across them, so their sum exceeds the whole step:
shares are of that sum. `--cull-check K ...` also counts how often `max_wall_pairs=K` would drop a touching pair,
`--contact-check K ...` how often `max_wall_contacts=K` would drop a touching wall contact. The variants (and so the
rates) can be none (`--variants` with no value) when only a check is wanted. After each variant the rows so far go
to `OUT.partial.json` beside the result (`"complete": false`, the variants measured in `variants_done`; the checks
run last), so a run stopped by a time limit keeps what it measured and never overwrites an earlier result; it is
removed once the whole result is written:

    python benchmarks/ant_maze_physics.py --variants --contact-check 4 8 12 16 --out /tmp/contacts.json
"""

from __future__ import annotations

import argparse
import ast
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jp
import mujoco

sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
from _common import default_out, describe_device, time_calls, write_json  # noqa: E402
from env_throughput import build, make_env  # noqa: E402

#: The default variants: references, the default ant_maze, each lever alone and all three together, and both Ant
#: tasks with the hip bodies separate (`fuse_static=False`, the default before it was measured here).
VARIANTS = (
    "brax_ant",
    "ant_target",
    "ant_target:fuse_static=False",
    "ant_maze",
    "ant_maze:fuse_static=False",
    "ant_maze:wall_collision=capsules",
    "ant_maze:max_wall_pairs=6",
    "ant_maze:hip_wall_contacts=False",
    "ant_maze:wall_collision=capsules,max_wall_pairs=6,hip_wall_contacts=False",
)
_TYPE_NAMES = {0: "plane", 1: "hfield", 2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


def parse_variant(spec: str) -> tuple[str, dict[str, Any]]:
    """`"task:key=value,key=value"` -> `(task, overrides)`; values are Python literals, else strings."""
    task, _, rest = spec.partition(":")
    overrides = {}
    for item in filter(None, rest.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"variant {spec!r}: expected key=value, got {item!r}")
        try:
            overrides[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            overrides[key] = value
    return task, overrides


def make_variant(spec: str):
    task, overrides = parse_variant(spec)
    if task == "brax_ant" or not overrides:
        if overrides:
            raise ValueError("brax_ant takes no overrides")
        return make_env(task)
    import envs_mjx

    return envs_mjx.make(task, **overrides)


def measure_rate(spec: str, env, batch: int, steps: int, repeats: int) -> tuple[dict, Any]:
    """One row of env-steps/s, and the final vmapped pipeline state of the timed calls (for the profile)."""
    from brax.envs.wrappers.training import VmapWrapper

    reset, run = build(VmapWrapper(env), batch, steps)
    key = jax.random.PRNGKey(0)
    t0 = time.perf_counter()
    state = jax.block_until_ready(reset(key))
    reset_s = time.perf_counter() - t0
    last = {}

    def chained(carry):
        last["carry"] = run(carry)
        return last["carry"]

    timing = time_calls(chained, (state, key), repeats)
    rate = batch * steps / timing["median_s"]
    print(f"{spec:75s} {batch:6d} envs {rate:12,.0f} env-steps/s  compile {timing['first_call_s']:.1f} s"
          f"  (2nd call {timing['second_call_s']:.2f} s)", file=sys.stderr, flush=True)  # fmt: skip
    row = {"variant": spec, "num_envs": batch, "steps_per_call": steps, "env_steps_per_s": rate,
           "control_step_s": timing["median_s"] / steps, "compile_s": timing["first_call_s"],
           "reset_compile_s": reset_s, **timing}  # fmt: skip
    return row, last["carry"][0].pipeline_state


# -- the profile ----------------------------------------------------------------------------------------------------
def _changed(d_in, d_out) -> list:
    """The leaves of `d_out` that are not `d_in`'s own (what a piece wrote), so that a piece returns only those."""
    return [o for i, o in zip(jax.tree.leaves(d_in), jax.tree.leaves(d_out), strict=True) if o is not i]


def physics_pieces(m) -> dict:
    """name -> `piece(d) -> written leaves` for the parts of `mjx.step` (MJX 3.17's `forward.step`, Euler)."""
    from mujoco import mjx
    from mujoco.mjx._src import collision_driver, constraint, forward, smooth, solver

    def kinematics(d):
        for fn in (smooth.kinematics, smooth.com_pos, smooth.camlight, smooth.tendon, smooth.crb,
                   smooth.tendon_armature, smooth.factor_m, smooth.transmission):  # fmt: skip
            d = fn(m, d)
        return d

    def velocity_actuation(d):
        for fn in (forward.fwd_velocity, forward.fwd_actuation, forward.fwd_acceleration):
            d = fn(m, d)
        return d

    if m.opt.integrator != mjx.IntegratorType.EULER:
        raise ValueError(f"the profile times the Euler integrator, the model has {m.opt.integrator}")
    fns = {
        "kinematics": kinematics,
        "collision": lambda d: collision_driver.collision(m, d),
        "make_constraint": lambda d: constraint.make_constraint(m, d),
        "velocity_actuation": velocity_actuation,
        "solver": lambda d: solver.solve(m, d),
        "integrate": lambda d: forward.euler(m, d),
    }
    pieces = {name: (lambda d, fn=fn: _changed(d, fn(d))) for name, fn in fns.items()}
    pieces["mjx_step"] = lambda d: _changed(d, mjx.step(m, d))
    return pieces


def collision_functions(m) -> list[tuple[dict, Any]]:
    """One `(description, piece(d) -> (dist, pos, frame))` per collision function group MJX's driver runs."""
    from mujoco.mjx._src import collision_driver

    cull = collision_driver._numeric(m, "max_geom_pairs")
    names = {id(v): k for k, v in vars(collision_driver).items() if callable(v)}
    out = []
    for key, geoms in collision_driver._geom_groups(m).items():
        geom = jp.array([g[:2] for g in geoms])
        culled = cull > -1 and len(geoms) > cull and not set(key.types) & collision_driver._GEOM_NO_BROADPHASE
        if culled:
            geom = geom[:cull]
        fn = collision_driver._COLLISION_FUNC[key.types]
        desc = {"types": "-".join(_TYPE_NAMES.get(int(t), str(int(t))) for t in key.types), "condim": int(key.condim),
                "pairs": len(geoms), "evaluated_pairs": int(geom.shape[0]), "contacts_per_pair": int(fn.ncon),
                "function": names.get(id(fn), "?")}  # fmt: skip
        out.append((desc, lambda d, key=key, geom=geom, fn=fn: fn(m, d, key, geom)))
    return out


def time_piece(fn, d, reps: int, repeats: int) -> dict:
    """Compile time, then the median over `repeats` of the mean time of `reps` back-to-back calls of `fn(d)`."""
    f = jax.jit(jax.vmap(fn))
    t0 = time.perf_counter()
    jax.block_until_ready(f(d))
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(reps):
            out = f(d)
        jax.block_until_ready(out)
        times.append((time.perf_counter() - t0) / reps)
    return {"s": statistics.median(times), "times_s": times, "compile_s": compile_s}


def profile(spec: str, env, pipeline_state, rate_row: dict, reps: int, repeats: int) -> dict:
    """The per-piece times of one physics step of `env` on the batch `pipeline_state` (see the module docstring)."""
    from mujoco import mjx

    m = env.sys
    batch = pipeline_state.qpos.shape[0]
    ctrl = jax.random.uniform(jax.random.PRNGKey(1), (batch, m.nu), minval=-1.0, maxval=1.0)

    def fresh(qpos, qvel, u):
        return mjx.forward(m, mjx.make_data(m).replace(qpos=qpos, qvel=qvel, ctrl=u))

    d = jax.block_until_ready(jax.jit(jax.vmap(fresh))(pipeline_state.qpos, pipeline_state.qvel, ctrl))
    overhead = time_piece(lambda d: d.qpos * 2.0, d, reps, repeats)["s"]  # one call that does next to nothing
    pieces = {name: time_piece(fn, d, reps, repeats) for name, fn in physics_pieces(m).items()}
    step_s = pieces.pop("mjx_step")
    net = {k: max(p["s"] - overhead, 0.0) for k, p in pieces.items()}
    total = sum(net.values())
    functions = []
    for desc, fn in collision_functions(m):
        timing = time_piece(fn, d, reps, repeats)
        functions.append({**desc, **timing, "net_s": max(timing["s"] - overhead, 0.0)})
    func_total = sum(f["net_s"] for f in functions)
    n_frames = int(round(float(env.dt) / float(env.sys.opt.timestep)))  # physics steps per control step
    physics_s = n_frames * step_s["s"]
    result = {
        "num_envs": batch,
        "call_overhead_s": overhead,
        "pieces_s": {k: p["s"] for k, p in pieces.items()},
        "pieces_net_s": net,
        "pieces_compile_s": {k: p["compile_s"] for k, p in pieces.items()},
        "share_of_pieces": {k: v / total for k, v in net.items()},
        "sum_of_pieces_net_s": total,
        "mjx_step_s": step_s["s"],
        "mjx_step_compile_s": step_s["compile_s"],
        "collision_functions": functions,
        "collision_functions_net_s": func_total,
        "collision_driver_rest_s": net["collision"] - func_total,
        "collision_function_share_of_collision": {
            f"{f['types']}/condim{f['condim']}": f["net_s"] / net["collision"] for f in functions
        },
        "env_control_step_s": rate_row["control_step_s"],
        "physics_steps_per_control_step": n_frames,
        "env_rest_s": rate_row["control_step_s"] - physics_s,
        "env_rest_share": 1.0 - physics_s / rate_row["control_step_s"],
    }
    line = "  ".join(f"{k} {v * 1e3:.3f}" for k, v in net.items())
    print(f"profile {spec} ({batch} envs, ms per physics step less {overhead * 1e3:.3f} ms a call): {line}"
          f"  | mjx.step {step_s['s'] * 1e3:.3f}", file=sys.stderr, flush=True)  # fmt: skip
    for f in functions:
        print(f"    {f['types']:15s} condim {f['condim']} {f['evaluated_pairs']:3d}/{f['pairs']:3d} pairs"
              f"  {f['net_s'] * 1e3:.3f} ms", file=sys.stderr, flush=True)  # fmt: skip
    return result


def pushed_states(env, state, num: int = 12):
    """`num` copies of `state` placed around the middle wall and the borders at spread yaws, each pushed (1 g on
    the torso) into its wall: `[num]` states."""
    push = float(env.mj_model.body_mass.sum()) * 9.81
    places = (((0.0, 0.0), (0, 1)), ((1.0, 0.0), (0, 1)), ((2.0, 0.0), (0, 1)), ((2.8, 0.0), (0, 1)),
              ((3.6, 2.0), (-1, 0)), ((3.6, 1.2), (-1, 0)), ((1.0, 4.0), (0, -1)), ((2.8, 4.0), (0, -1)),
              ((4.0, 2.0), (1, 0)), ((0.0, 0.0), (-1, 0)),
              ((3.5, 0.3), (-0.7, 0.7)), ((3.5, 3.7), (-0.7, -0.7)))  # fmt: skip
    out = []
    for i in range(num):
        (xy, direction), yaw, ps = places[i % len(places)], 0.6 * i, state.pipeline_state
        qpos = ps.qpos.at[0:2].set(jp.asarray(xy)).at[3:7].set(jp.array([jp.cos(yaw / 2), 0.0, 0.0, jp.sin(yaw / 2)]))
        torso = mujoco.mj_name2id(env.mj_model, mujoco.mjtObj.mjOBJ_BODY, "torso")
        xfrc = ps.xfrc_applied.at[torso, 0:2].set(push * jp.asarray(direction, dtype=jp.float32))
        out.append(state.replace(pipeline_state=ps.replace(qpos=qpos, xfrc_applied=xfrc)))
    return jax.tree.map(lambda *x: jp.stack(x), *out)


def cull_check(culls: list[int], steps: int = 60) -> dict:
    """How often MJX's `max_geom_pairs` cull (`max_wall_pairs`) would leave out a touching ant-wall pair.

    The default ant_maze, 12 ants pushed into the walls (`pushed_states`) under random torques (uniform in +-0.5)
    for `steps` control steps; after each, every non-plane wall pair group is evaluated whole and ranked the way
    MJX's cull ranks it (centre distance less both bounding radii). A step "misses" at K when some pair in contact
    (dist < 0) is not among the K nearest of its group: that contact would be lost with `max_wall_pairs=K`.
    """
    import numpy as np
    from mujoco.mjx._src import collision_driver

    env = make_variant("ant_maze")
    m = env.sys
    groups = [(k, jp.array([g[:2] for g in v])) for k, v in collision_driver._geom_groups(m).items()
              if not set(k.types) & collision_driver._GEOM_NO_BROADPHASE]  # fmt: skip

    def ranked(d):
        out = []
        for key, geom in groups:
            fn = collision_driver._COLLISION_FUNC[key.types]
            dist = fn(m, d, key, geom)[0].reshape(geom.shape[0], fn.ncon).min(axis=1)  # per pair
            pos1, pos2 = d.geom_xpos[geom.T]
            gap = jp.linalg.norm(pos2 - pos1, axis=-1) - m.geom_rbound[geom[:, 0]] - m.geom_rbound[geom[:, 1]]
            out.append((dist, gap))
        return out

    vstep = jax.vmap(env.step)

    def body(states, action):
        states = vstep(states, action)
        return states, jax.vmap(ranked)(states.pipeline_state)

    states = pushed_states(env, jax.jit(env.reset)(jax.random.PRNGKey(5)))
    actions = jax.random.uniform(jax.random.PRNGKey(0), (steps, 12, 8), minval=-0.5, maxval=0.5)
    per_group = jax.jit(lambda s, a: jax.lax.scan(body, s, a)[1])(states, actions)
    result = {"steps": steps, "envs": 12, "groups": {}}
    for (key, geom), (dist, gap) in zip(groups, per_group, strict=True):
        dist, gap = np.asarray(dist), np.asarray(gap)  # [T, 12, pairs]
        order = np.argsort(np.argsort(gap, axis=-1), axis=-1)  # each pair's place in the cull's ranking
        touching = dist < 0
        name = "-".join(_TYPE_NAMES.get(int(t), str(int(t))) for t in key.types)
        result["groups"][name] = {
            "pairs": int(geom.shape[0]),
            "env_steps_with_contact": int(touching.any(-1).sum()),
            "most_touching_at_once": int(touching.sum(-1).max()),
            "env_steps_missing_a_contact": {str(k): int((touching & (order >= k)).any(-1).sum()) for k in culls},
        }
    print(f"cull check: {result['groups']}", file=sys.stderr, flush=True)
    return result


def contact_check(caps: list[int], steps: int = 60) -> dict:
    """How often `max_wall_contacts=K` (MJX's `max_contact_points` top-k of the wall contacts) would drop an active
    wall contact, and what K does to one control step: the world is the same at K while no more than K touch at once.

    ant_maze with every wall contact kept (`max_wall_contacts=0`: all 125 slots), the 12 ants of `pushed_states`
    under the same random torques as `cull_check` for `steps` control steps; after each, the wall contacts (condim 1;
    the foot-floor ones, condim 3, are their own group and never dropped) that are active, `dist - includemargin <
    0` (MJX's test: an inactive row is zeroed and exerts nothing), are counted per env: a sample of the last of each
    control step's `physics_substeps`. Then, from every state of that rollout, one control step with the top-k at K
    against the same step with every contact kept (the same qpos, qvel, applied forces and solver warm start, the
    same action): the largest |qpos| difference after it (a whole rollout's would only measure chaos).
    """
    import numpy as np

    base = make_variant("ant_maze:max_wall_contacts=0")
    vstep = jax.vmap(base.step)

    def body(states, action):
        after = vstep(states, action)
        c = after.pipeline_state.contact
        active = jp.sum((c.dist - c.includemargin < 0) & (c.dim == 1), axis=-1)  # MJX's own test of a row
        return after, (states, active, after.pipeline_state.qpos)

    states = pushed_states(base, jax.jit(base.reset)(jax.random.PRNGKey(5)))
    actions = jax.random.uniform(jax.random.PRNGKey(0), (steps, 12, 8), minval=-0.5, maxval=0.5)
    before, counts, qpos_all = jax.jit(lambda s, a: jax.lax.scan(body, s, a)[1])(states, actions)
    counts = np.asarray(counts)  # [T, 12]

    def one_step(env):
        def step(state, action):
            ps = state.pipeline_state
            fresh = env.pipeline_init(ps.qpos, ps.qvel, ps.act, ps.ctrl)
            fresh = fresh.replace(xfrc_applied=ps.xfrc_applied, qacc_warmstart=ps.qacc_warmstart, time=ps.time)
            return env.step(state.replace(pipeline_state=fresh), action).pipeline_state.qpos

        return jax.jit(jax.vmap(jax.vmap(step)))

    dim = np.asarray(states.pipeline_state.contact.dim)  # [ncon] (static in MJX's Data) or [12, ncon]
    slots = int(np.sum(dim.reshape(-1, dim.shape[-1])[0] == 1))
    values, freq = np.unique(counts, return_counts=True)
    qpos_all = np.asarray(qpos_all)
    result = {
        "steps": steps,
        "envs": 12,
        "wall_contact_slots": slots,
        "most_touching_at_once": int(counts.max()),
        "env_steps_with_contact": int((counts > 0).sum()),
        "touching_histogram": {str(int(v)): int(n) for v, n in zip(values, freq, strict=True)},
        "env_steps_over_cap": {str(k): int((counts > k).sum()) for k in caps},
        "one_step_max_abs_qpos_diff": {},
    }
    reference = np.asarray(one_step(base)(before, actions))  # the same re-made states, every contact kept
    result["one_step_max_abs_qpos_diff"]["0"] = float(np.abs(reference - qpos_all).max())  # re-making alone
    for k in caps:
        got = np.asarray(one_step(make_variant(f"ant_maze:max_wall_contacts={k}"))(before, actions))
        result["one_step_max_abs_qpos_diff"][str(k)] = float(np.abs(got - reference).max())
    print(f"contact check: {result}", file=sys.stderr, flush=True)
    return result


def _ratios(rows: list[dict], reference: str) -> dict[str, float]:
    ref = {r["num_envs"]: r["env_steps_per_s"] for r in rows if r["variant"] == reference}
    return {f"{r['variant']}/{r['num_envs']}": r["env_steps_per_s"] / ref[r["num_envs"]]
            for r in rows if r["variant"] != reference and r["num_envs"] in ref}  # fmt: skip


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--variants", nargs="*", default=list(VARIANTS),
                   help="task[:key=value,...] (default: %(default)s; none: only the checks)")  # fmt: skip
    p.add_argument("--batch-sizes", nargs="+", type=int, default=[4096])
    p.add_argument("--steps", type=int, default=100, help="control steps per timed call")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--profile-variants", nargs="*", default=None,
                   help="variants (among --variants) profiled at the first batch size (default: brax_ant and "
                   "ant_maze, those of them among --variants)")  # fmt: skip
    p.add_argument("--profile-reps", type=int, default=20, help="back-to-back calls per timed profile sample")
    p.add_argument("--cull-check", nargs="*", type=int, default=[],
                   help="also count, for these max_wall_pairs values, how often the cull would drop a touching pair "
                   "(`cull_check`; the same on every device)")  # fmt: skip
    p.add_argument("--contact-check", nargs="*", type=int, default=[],
                   help="also count, for these max_wall_contacts values, how often the top-k would drop a touching "
                   "wall contact (`contact_check`; the same on every device)")  # fmt: skip
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    if any(k < 4 for k in args.contact_check):
        p.error("--contact-check values must be >= 4 (ant_maze's max_wall_contacts: 0 keeps every contact)")
    if args.profile_variants is None:
        args.profile_variants = [v for v in ("brax_ant", "ant_maze") if v in args.variants]
    missing = sorted(set(args.profile_variants) - set(args.variants))
    if missing:
        p.error(f"--profile-variants not among --variants: {', '.join(missing)}")
    rows, profiles, summaries = [], {}, {}
    t_start = time.perf_counter()
    out = Path(args.out or default_out("ant_maze_physics"))
    partial = out.with_name(out.stem + ".partial.json")  # beside (never over) `out`, removed once `out` is written

    def result(done: list[str], checks: bool) -> dict:
        return {
            "benchmark": "ant_maze_physics",
            "device": describe_device(),
            "args": vars(args),
            "complete": len(done) == len(args.variants) and checks,
            "variants_done": done,
            "contact_summary": summaries,
            "rows": rows,
            "ratio_to_brax_ant": _ratios(rows, "brax_ant"),
            "ratio_to_ant_maze": _ratios(rows, "ant_maze"),
            "profile": profiles,
            "cull_check": cull_check(args.cull_check) if checks and args.cull_check else None,
            "contact_check": contact_check(args.contact_check) if checks and args.contact_check else None,
            "wall_s": time.perf_counter() - t_start,
        }

    for i, spec in enumerate(args.variants):
        env = make_variant(spec)
        if hasattr(env, "contact_summary"):
            summaries[spec] = env.contact_summary()
        for batch in args.batch_sizes:
            row, pipeline_state = measure_rate(spec, env, batch, args.steps, args.repeats)
            rows.append(row)
            if spec in args.profile_variants and batch == args.batch_sizes[0]:
                profiles[spec] = profile(spec, env, pipeline_state, row, args.profile_reps, args.repeats)
        write_json(result(args.variants[: i + 1], checks=False), partial)  # a run stopped later keeps these
    final = result(list(args.variants), checks=True)
    for key, ratio in final["ratio_to_brax_ant"].items():
        print(f"{key:85s} {ratio:.3f}x brax ant", file=sys.stderr)
    write_json(final, out)
    partial.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
