"""A sampling-based MPC expert for ball_maze (the paper's "sub-optimal MPC"): random shooting over discrete actions.

Every `replan_every` control steps each episode plans: it scores `samples` action sequences of `horizon` steps by
rolling them out in MJX from its current state (the unbatched `BallMaze.step`, vmapped over samples and episodes)
with the dense progress cost, keeps the cheapest, and executes its first `replan_every` actions. Cost of a rollout
s_1..s_H: sum_t discount^(t-1) potential(s_t) + terminal_weight * potential(s_H), where potential = ring index +
normalised angular distance to the next gate inward (0 in the goal, and from the first success on).

Proposals (per episode, per plan): the previous plan shifted by `replan_every` (warm start, padded with no-ops);
*tilt-target* sequences (move the tilt to a random target, hold it, switch to a second target at a random step:
`target_fraction` of the samples), which roll the ball somewhere on purpose; and *sticky random* sequences (each
step repeats the previous action with probability `stickiness`, else draws uniformly). Everything for the whole
episode batch runs inside one jitted `lax.scan` chunk of control steps; the host loop only reports progress.

    tset = generate_mpc_set(MPCConfig(), jax.random.PRNGKey(0))      # or: python -m sgd_jax.experts mpc ...

The trajectories end at success or at `max_steps`. Each holds T + 1 rows: the states s_0..s_T (s_T is the state
the last step reached: in the goal on success) with `action[t]` taken in s_t and a padding no-op (0) in the last
row; `reward[t]` / `dense_reward[t]` are what the step into s_t gave (0 in row 0). Pixel observations are not
stored: re-render them with `BallMaze.render_pixels(xy)`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from typing import Any, NamedTuple

import jax
import jax.numpy as jp
import numpy as np
from brax.envs.base import State

import envs_mjx
from envs_mjx.ball_maze import OBS_NAMES
from envs_mjx.board import BOARD_RADIUS
from sgd_jax.core.config import preset as config_preset
from sgd_jax.core.jsonable import jsonable
from sgd_jax.data import TrajectorySet


@dataclasses.dataclass(frozen=True)
class MPCConfig:
    """The MPC expert and the episodes it generates (planning cost per control step: samples x horizon env-steps)."""

    episodes: int = 16
    """Number of trajectories to generate."""
    batch_episodes: int = 0
    """Episodes simulated together in one vmapped batch (0: all of them)."""
    max_steps: int = 1000
    """Time limit of an episode in control steps (1/30 s each)."""
    samples: int = 32
    """Action sequences scored per plan (the warm start included)."""
    horizon: int = 20
    """Planning horizon in control steps."""
    replan_every: int = 2
    """Control steps executed from each plan before re-planning (divides the planning cost by this)."""
    target_fraction: float = 0.5
    """Fraction of the samples that are tilt-target sequences; the rest are sticky random sequences."""
    stickiness: float = 0.8
    """Probability that a sticky random sequence repeats its previous action."""
    discount: float = 0.97
    """Per-step weight of the running cost."""
    terminal_weight: float = 5.0
    """Weight of the last state's potential."""
    chunk_steps: int = 100
    """Control steps per jitted chunk (progress is printed between chunks); rounded up to replan_every."""
    start_xy: tuple[float, float] | None = None
    """Start every episode at this board-frame ball position (m) instead of the env's random start (for tests)."""
    env_overrides: tuple[tuple[str, Any], ...] = ()
    """`BallMazeConfig` overrides as (key, value) pairs (obs_type is always "state"; episode_length = max_steps)."""

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting."""
        for name in ("episodes", "max_steps", "samples", "horizon", "replan_every", "chunk_steps"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_episodes < 0:
            raise ValueError(f"batch_episodes must be >= 0, got {self.batch_episodes}")
        if self.samples < 2:
            raise ValueError(f"samples must be >= 2 (the warm start and at least one new sequence), got {self.samples}")
        if self.replan_every > self.horizon:
            raise ValueError(f"replan_every ({self.replan_every}) must be <= horizon ({self.horizon})")
        if not 0.0 <= self.target_fraction <= 1.0:
            raise ValueError(f"target_fraction must be in [0, 1], got {self.target_fraction}")
        if not 0.0 <= self.stickiness < 1.0:
            raise ValueError(f"stickiness must be in [0, 1), got {self.stickiness}")
        if not 0.0 < self.discount <= 1.0:
            raise ValueError(f"discount must be in (0, 1], got {self.discount}")
        if self.terminal_weight < 0:
            raise ValueError(f"terminal_weight must be >= 0, got {self.terminal_weight}")
        if self.start_xy is not None:
            xy = tuple(self.start_xy)
            if len(xy) != 2 or not all(math.isfinite(float(v)) for v in xy) or math.hypot(*xy) > BOARD_RADIUS:
                raise ValueError(f"start_xy must be a board-frame position (x, y) within the board's {BOARD_RADIUS} m "
                                 f"radius, got {self.start_xy}")  # fmt: skip
        keys = [k for k, _ in self.env_overrides]
        if "obs_type" in keys or "episode_length" in keys:
            raise ValueError("env_overrides must not set obs_type or episode_length (set max_steps)")


#: Presets: tiny (tests, seconds of compute on a CPU after compiling), default (a CPU), paper (400 trajectories on
#: one H100 in about 10 minutes).
PRESETS: dict[str, MPCConfig] = {
    "tiny": MPCConfig(episodes=4, max_steps=200, samples=16, horizon=10, replan_every=2, chunk_steps=50),
    "default": MPCConfig(),
    "paper": MPCConfig(episodes=400, max_steps=1000, samples=64, horizon=30, replan_every=2, chunk_steps=100),
}


def preset(name: str, **overrides: Any) -> MPCConfig:
    """The named preset (`PRESETS`) with `overrides` applied and validated."""
    cfg = config_preset(PRESETS, name, what="MPC preset", **overrides)
    cfg.validate()
    return cfg


def make_env(cfg: MPCConfig):
    """The state-observation ball_maze the expert plans and acts in."""
    return envs_mjx.make("ball_maze", obs_type="state", episode_length=cfg.max_steps, **dict(cfg.env_overrides))


# ---------------------------------------------------------------------------------------------------------------
# Proposals
# ---------------------------------------------------------------------------------------------------------------
def _tilt_target_actions(key: jax.Array, tilt_index: jax.Array, horizon: int, max_index: int) -> jax.Array:
    """A tilt-target sequence `[H]` int32 from the current tilt `tilt_index` `[2]` (in tilt steps).

    Moves one axis a step at a time toward target 1 (the axis with the larger error first), holds it, and from a
    random step on does the same toward target 2. Targets are uniform on the grid [-max_index, max_index]^2.
    """
    k_targets, k_switch = jax.random.split(key)
    targets = jax.random.randint(k_targets, (2, 2), -max_index, max_index + 1)
    switch = jax.random.randint(k_switch, (), 0, horizon + 1)

    def body(tilt, t):
        target = jp.where(t < switch, targets[0], targets[1])
        err = target - tilt
        use_x = (err[0] != 0) & (jp.abs(err[0]) >= jp.abs(err[1]))
        use_y = ~use_x & (err[1] != 0)
        action = jp.where(use_x, jp.where(err[0] > 0, 1, 2), jp.where(use_y, jp.where(err[1] > 0, 3, 4), 0))
        tilt = tilt + jp.where(use_x, jp.array([1, 0]) * jp.sign(err[0]), jp.array([0, 1]) * jp.sign(err[1]) * use_y)
        return tilt, action.astype(jp.int32)

    return jax.lax.scan(body, tilt_index, jp.arange(horizon))[1]


def _sticky_actions(key: jax.Array, horizon: int, stickiness: float, num_actions: int) -> jax.Array:
    """A sticky random sequence `[H]` int32: repeat the previous action with probability `stickiness`."""
    k_first, k_keep, k_new = jax.random.split(key, 3)
    keep = jax.random.uniform(k_keep, (horizon,)) < stickiness
    fresh = jax.random.randint(k_new, (horizon,), 0, num_actions)
    first = jax.random.randint(k_first, (), 0, num_actions)

    def body(prev, x):
        a = jp.where(x[0], prev, x[1])
        return a, a

    return jax.lax.scan(body, first, (keep, fresh))[1].astype(jp.int32)


class PlanCarry(NamedTuple):
    """What one episode carries between control steps."""

    state: State
    """Its env state (unbatched)."""
    plan: jax.Array
    """int32 `[H]`: the current best action sequence."""
    done: jax.Array
    """bool `[]`: the episode has ended (success, off the board or NaN)."""


class StepRecord(NamedTuple):
    """One executed control step of one episode (the state it reached and how)."""

    obs: jax.Array
    action: jax.Array
    xy: jax.Array
    ring: jax.Array
    reward: jax.Array
    dense_reward: jax.Array
    done: jax.Array
    valid: jax.Array
    """bool: the episode had not ended before this step (rows after the end are padding)."""


class MPCExpert:
    """The planner and episode runner for one `MPCConfig` (jitted functions built once)."""

    def __init__(self, cfg: MPCConfig, env=None):
        cfg.validate()
        self.cfg = cfg
        self.env = env if env is not None else make_env(cfg)
        self._max_index = int(round(self.env.config.max_tilt_deg / self.env.config.tilt_step_deg))
        self._tilt_step = math.radians(self.env.config.tilt_step_deg)
        self._chunk_plans = -(-cfg.chunk_steps // cfg.replan_every)
        self.run_chunk = jax.jit(jax.vmap(self._chunk, in_axes=(0, 0)))
        self.start = jax.jit(jax.vmap(self._start))

    # -- planning (one episode; vmapped outside) ----------------------------------------------------------------
    def _proposals(self, key: jax.Array, state: State, plan: jax.Array) -> jax.Array:
        """`[S, H]` int32 action sequences; row 0 is the warm start."""
        cfg = self.cfg
        n_new = cfg.samples - 1
        n_target = int(round(cfg.target_fraction * n_new))
        k_target, k_sticky = jax.random.split(key)
        tilt_index = jp.round(self.env.tilt(state) / self._tilt_step).astype(jp.int32)
        shifted = jp.concatenate([plan[cfg.replan_every :], jp.zeros(cfg.replan_every, jp.int32)])
        target = jax.vmap(lambda k: _tilt_target_actions(k, tilt_index, cfg.horizon, self._max_index))(
            jax.random.split(k_target, max(n_target, 1))
        )[:n_target]
        sticky = jax.vmap(lambda k: _sticky_actions(k, cfg.horizon, cfg.stickiness, self.env.num_actions))(
            jax.random.split(k_sticky, max(n_new - n_target, 1))
        )[: n_new - n_target]
        return jp.concatenate([shifted[None], target, sticky], axis=0)

    def _rollout(self, state: State, actions: jax.Array) -> tuple[jax.Array, State, StepRecord]:
        """Rolls `actions` `[H]` out from `state`: its cost (float32 `[]`), the state after the first `replan_every`
        steps and the records of all H steps (`[H, ...]`), so that executing a plan needs no second simulation."""
        cfg = self.cfg

        def body(carry, xs):
            s, saved, reached, weight = carry
            t, a = xs
            s = self.env.step(s, a)
            saved = jax.tree.map(lambda new, old: jp.where(t == cfg.replan_every - 1, new, old), s, saved)
            reached = reached | (s.metrics["success"] > 0)
            pot = jp.where(reached, 0.0, s.metrics["potential"])
            record = StepRecord(
                obs=s.obs,
                action=a,
                xy=s.info["ball_xy"],
                ring=s.info["ring"],
                reward=s.reward,
                dense_reward=s.metrics["dense_reward"],
                done=s.done > 0,
                valid=jp.ones((), bool),
            )
            return (s, saved, reached, weight * cfg.discount), (weight * pot, pot, record)

        init = (state, state, jp.zeros((), bool), jp.ones((), jp.float32))
        (_, saved, _, _), (running, pots, records) = jax.lax.scan(body, init, (jp.arange(cfg.horizon), actions))
        return jp.sum(running) + cfg.terminal_weight * pots[-1], saved, records

    def plan(self, key: jax.Array, state: State, plan: jax.Array) -> tuple[jax.Array, State, StepRecord]:
        """Scores `samples` proposed sequences from `state` (one episode) and returns the best `[H]` int32, the state
        after executing its first `replan_every` actions, and the records of those steps `[replan_every, ...]`."""
        candidates = self._proposals(key, state, plan)
        costs, saved, records = jax.vmap(self._rollout, in_axes=(None, 0))(state, candidates)
        best = jp.argmin(costs)
        pick = lambda x: x[best]
        return (
            candidates[best],
            jax.tree.map(pick, saved),
            jax.tree.map(lambda x: x[best, : self.cfg.replan_every], records),
        )

    # -- executing --------------------------------------------------------------------------------------------
    def _plan_and_act(self, carry: PlanCarry, key: jax.Array) -> tuple[PlanCarry, StepRecord]:
        """Plans, then executes the plan's first `replan_every` steps (taken from its rollout); an ended episode
        stays frozen and its records are marked invalid."""
        plan, state, records = self.plan(key, carry.state, carry.plan)
        ended_before = carry.done | (jp.cumsum(records.done) - records.done > 0)  # [r]: ended before step t
        valid = ~ended_before
        done = carry.done | jp.any(records.done)
        state = jax.tree.map(lambda new, old: jp.where(carry.done, old, new), state, carry.state)
        return PlanCarry(state=state, plan=plan, done=done), records._replace(valid=valid)

    def _chunk(self, carry: PlanCarry, key: jax.Array) -> tuple[PlanCarry, StepRecord]:
        """`chunk_steps` (rounded up to `replan_every`) control steps of one episode: records `[K, ...]`."""
        carry, records = jax.lax.scan(self._plan_and_act, carry, jax.random.split(key, self._chunk_plans))
        return carry, jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), records)

    def _start(self, key: jax.Array) -> PlanCarry:
        if self.cfg.start_xy is not None:
            state = self.env.state_at(jp.asarray(self.cfg.start_xy, jp.float32))
        else:
            state = self.env.reset(key)
        return PlanCarry(state=state, plan=jp.zeros(self.cfg.horizon, jp.int32), done=jp.zeros((), bool))

    # -- host loop --------------------------------------------------------------------------------------------
    def run_batch(self, key: jax.Array, num: int, log=None) -> list[dict[str, np.ndarray]]:
        """Runs `num` episodes together; returns one dict of per-step arrays `[T_i + 1, ...]` per episode."""
        cfg = self.cfg
        k_start, k_run = jax.random.split(key)
        carry = self.start(jax.random.split(k_start, num))
        first = dict(
            obs=np.asarray(carry.state.obs),
            xy=np.asarray(carry.state.info["ball_xy"]),
            ring=np.asarray(carry.state.info["ring"]),
        )
        chunks: list[StepRecord] = []
        steps, t0, t_first, first_steps = 0, time.perf_counter(), None, 0
        per_step = num * (cfg.samples * cfg.horizon / cfg.replan_every + 1)  # env-steps per control step
        while steps < cfg.max_steps:
            k_run, k_chunk = jax.random.split(k_run)
            carry, records = self.run_chunk(carry, jax.random.split(k_chunk, num))
            chunks.append(jax.tree.map(np.asarray, records))
            steps += records.action.shape[1]
            done = np.asarray(carry.done)
            if t_first is None:  # the first chunk compiles: rates are measured from its end
                t_first, first_steps = time.perf_counter(), steps
            if log is not None:
                now = time.perf_counter()
                successes = np.concatenate([c.reward for c in chunks], axis=1).sum(axis=1) > 0
                rate = (
                    f"{(steps - first_steps) * per_step / (now - t_first):,.0f} env-steps/s (planning included)"
                    if steps > first_steps
                    else f"first chunk (compile included) {now - t0:.1f} s"
                )
                log(
                    f"  step {min(steps, cfg.max_steps)}/{cfg.max_steps}: {int(done.sum())}/{num} episodes ended, "
                    f"success so far {successes.mean():.2f}, {rate}"
                )
            if done.all():
                break
        records = jax.tree.map(lambda *xs: np.concatenate(xs, axis=1)[:, : cfg.max_steps], *chunks)
        return [_episode(first, records, i) for i in range(num)]


def _episode(first: dict[str, np.ndarray], rec: StepRecord, i: int) -> dict[str, np.ndarray]:
    """Episode `i`'s rows: s_0 then every step it took (until it ended), actions shifted to the state they left."""
    valid = rec.valid[i]
    t = int(valid.sum())  # steps taken (the ending step included)
    obs = np.concatenate([first["obs"][i][None], rec.obs[i, :t]])
    return dict(
        obs=obs.astype(np.float32),
        action=np.concatenate([rec.action[i, :t], [0]]).astype(np.int32),
        xy=np.concatenate([first["xy"][i][None], rec.xy[i, :t]]).astype(np.float32),
        ring=np.concatenate([first["ring"][i][None], rec.ring[i, :t]]).astype(np.int32),
        reward=np.concatenate([[0.0], rec.reward[i, :t]]).astype(np.float32),
        dense_reward=np.concatenate([[0.0], rec.dense_reward[i, :t]]).astype(np.float32),
    )


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def generate_mpc_set(cfg: MPCConfig, key: jax.Array, *, log=_log) -> TrajectorySet:
    """Runs the MPC expert for `cfg.episodes` episodes and returns them as a `TrajectorySet` (task "ball_maze").

    Fields: obs (float32 [6], state observation), action (int32), xy (float32 [2]), ring (int32), reward and
    dense_reward (float32); see the module docstring for the row convention. Meta: per-trajectory returns and
    success, generator {"kind": "mpc", "config": ..., "env_steps": ..., "seconds": ...}. `log` (or None) receives
    progress lines.
    """
    cfg.validate()
    expert = MPCExpert(cfg)
    batch = cfg.batch_episodes or cfg.episodes
    episodes: list[dict[str, np.ndarray]] = []
    t0 = time.perf_counter()
    for b, start in enumerate(range(0, cfg.episodes, batch)):
        num = min(batch, cfg.episodes - start)
        if log is not None:
            log(f"batch {b}: episodes {start}..{start + num - 1}")
        episodes += expert.run_batch(jax.random.fold_in(key, b), num, log=log)
    seconds = time.perf_counter() - t0
    success = [bool(ep["reward"].sum() > 0) for ep in episodes]
    returns = [float(ep["reward"].sum()) for ep in episodes]
    lengths = np.array([len(ep["action"]) - 1 for ep in episodes])
    if log is not None:
        log(
            f"done: {len(episodes)} episodes in {seconds:.1f} s, success rate {np.mean(success):.3f}, mean length "
            f"{lengths.mean():.1f} steps (successful: {lengths[success].mean() if any(success) else float('nan'):.1f})"
        )
    env_cfg = dataclasses.asdict(expert.env.config)
    return TrajectorySet.from_list(
        episodes,
        task="ball_maze",
        task_config=env_cfg,
        obs_spec={"shape": [6], "dtype": "float32", "kind": "state", "names": list(OBS_NAMES)},
        generator={
            "kind": "mpc",
            "config": jsonable(dataclasses.asdict(cfg)),
            "seconds": seconds,
            "device": jax.devices()[0].device_kind,
            "mean_length": float(lengths.mean()),
            "success_rate": float(np.mean(success)),
        },
        returns=returns,
        success=success,
        extra={
            "rows": "T + 1 per trajectory: states s_0..s_T; action[T] is padding (0, no-op); reward[t] and "
            "dense_reward[t] came with the step into s_t (0 in row 0)",
        },
    )
