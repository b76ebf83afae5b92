"""TrainConfig (one training run: the A2C and network settings nested), its presets and how a run's config is read.

Presets go through the one mechanism of `sgd_jax.core.config.preset`: a plain dict, preset name -> the fields that
preset sets (by section) for a task.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import jax

from envs_mjx.wrappers import RESET_MODES
from sgd_jax import methods
from sgd_jax.agents.a2c import A2CConfig
from sgd_jax.agents.a2c.networks import NetworkConfig
from sgd_jax.core.config import PRESETS, from_fields, replace_checked
from sgd_jax.core.config import preset as lookup_preset
from sgd_jax.core.files import TRAINING_RUN, InputFileError, read_json, require_dir
from sgd_jax.core.keys import check_seed
from sgd_jax.train.tasks import all_tasks, task_config_class

#: XLA options that halve CPU compile times for slower code: for programs that run once (init) or briefly (tiny).
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run (the A2C and network settings are nested)."""

    task: str = "ant_target"
    """Task name: one of envs_mjx.list_tasks() (point_mass among them)."""
    method: str = "dense"
    """Training reward: a name registered in sgd_jax.methods.REWARDS (sparse, dense, ...)."""
    preset: str = "default"
    """Size preset the other fields start from: tiny (tests), default (a CPU, minutes), paper (a GPU)."""
    seeds: int = 1
    """Independent seeds, trained together as a vmapped axis of one compiled program."""
    seed: int = 0
    """Base PRNG seed (seed i of --seeds uses a key split from it)."""
    total_steps: int = 2_000_000
    """Env steps to train, summed over envs and seeds (rounded up to whole chunks)."""
    updates_per_chunk: int = 20
    """A2C updates per jitted chunk (one metrics line, one progress tick)."""
    checkpoint_every: int = 10
    """Checkpoint every this many chunks (and at the end, and at a new best)."""
    keep_checkpoints: int = 3
    """Latest checkpoints kept (the best one is kept besides)."""
    best_metric: str = "auto"
    """Metrics-line key whose best value's checkpoint is kept: "auto" (dense_return for the dense method, else the
    task's sparse return), "" for none, prefix "-" to minimise."""
    eval_every: int = 0
    """Evaluate the deterministic policy every this many chunks (0: never)."""
    eval_episodes: int = 16
    """Episodes per seed of each evaluation."""
    reset_mode: str = "fresh"
    """How finished envs restart: "fresh" (a new reset per env) or "pool" (from a pool of pre-drawn starts)."""
    pool_size: int = 256
    """Starts in the pool (reset_mode pool)."""
    pool_refresh: int = 4
    """Pool starts redrawn per step (reset_mode pool)."""
    time_limit: float = 0.0
    """Stop, with a checkpoint, after the first chunk that ends this many seconds into the run (0: no limit);
    --resume continues it exactly."""
    devices: int = 0
    """Devices the env batch is sharded over (the first N of jax.devices(); 0: all). a2c.num_envs is the global
    env count per seed and must divide by it; parameters are replicated and the compiler averages the gradients."""
    fast_compile: bool = False
    """Compile with XLA's backend optimisations off: about half the compile time, slower steps (tests, tiny runs)."""
    frame_stack: int = 1
    """The policy sees the last k env observations, newest last on the channel (last) axis
    (`envs_mjx.wrappers.FrameStackWrapper`; restarted with the first frame at every reset), so a single pixel frame's
    missing velocity and tilt can be inferred. The methods' rewards (the sub-goal classifier, u_psi, V_hat) read the
    newest frame only. 1: no stack."""
    init_policy: str = ""
    """Start every seed from a saved policy's parameters and observation statistics: an exported policy
    (`.msgpack`), a directory holding `policy.msgpack` (a `python -m sgd_jax.pretrain` run) or a committed expert's
    name; "" starts from scratch. Checked against the run (task, observations, actions, network) before compiling."""
    a2c: A2CConfig = dataclasses.field(default_factory=A2CConfig)
    network: NetworkConfig = dataclasses.field(default_factory=NetworkConfig)
    env: dict = dataclasses.field(default_factory=dict)
    """Overrides of the task's config fields (--env.FIELD VALUE)."""
    reward: dict = dataclasses.field(default_factory=dict)
    """Keyword options of the method's reward factory (--reward-kw KEY=VALUE)."""

    @property
    def best_metric_key(self) -> str | None:
        """`best_metric` resolved ("auto" by method; None when empty)."""
        if self.best_metric == "auto":
            return "dense_return" if self.method == "dense" else "return"
        return self.best_metric or None

    @property
    def units_per_chunk(self) -> int:
        """Env steps one chunk advances: updates x unroll x envs x seeds."""
        return self.updates_per_chunk * self.a2c.unroll_length * self.a2c.num_envs * self.seeds

    def validate(self) -> None:
        """Raises ValueError naming the field of an impossible setting (tasks and methods included)."""
        for name in (
            "seeds",
            "total_steps",
            "updates_per_chunk",
            "checkpoint_every",
            "keep_checkpoints",
            "eval_episodes",
            "pool_size",
            "pool_refresh",
            "frame_stack",
        ):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        check_seed(self.seed)
        if self.eval_every < 0:
            raise ValueError(f"eval_every must be >= 0, got {self.eval_every}")
        if not self.time_limit >= 0:
            raise ValueError(f"time_limit must be >= 0 seconds, got {self.time_limit}")
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {PRESETS}, got {self.preset!r}")
        if self.reset_mode not in RESET_MODES:
            raise ValueError(f"reset_mode must be one of {RESET_MODES}, got {self.reset_mode!r}")
        if self.reset_mode == "pool" and self.pool_refresh > self.pool_size:
            raise ValueError(f"pool_refresh ({self.pool_refresh}) must be <= pool_size ({self.pool_size})")
        if self.task not in all_tasks():
            raise ValueError(f"task {self.task!r} is unknown; valid tasks: {', '.join(all_tasks())}")
        if self.method not in methods.REWARDS:
            raise ValueError(f"method {self.method!r} is not registered; valid methods: {', '.join(methods.REWARDS)}")
        self.a2c.validate("a2c")
        self.network.validate("network")
        available = jax.device_count()
        if not 0 <= self.devices <= available:
            raise ValueError(f"devices must be in [0, {available}] (0: all {available} devices), got {self.devices}")
        devices = self.num_devices
        if self.a2c.num_envs % devices:
            raise ValueError(
                f"a2c.num_envs ({self.a2c.num_envs}) must be divisible by the device count ({devices}); "
                f"use a multiple of {devices} or pass --devices"
            )

    @property
    def num_devices(self) -> int:
        """The devices the run uses: `devices`, or all of them when 0."""
        return self.devices or jax.device_count()

    def layout(self) -> dict:
        """How the batch is spread: devices used, envs per device (per seed), global envs and batch per update."""
        n = self.num_devices
        return {
            "devices": n,
            "device_kind": jax.devices()[0].device_kind,
            "envs_per_device": self.a2c.num_envs // n,
            "envs_global": self.a2c.num_envs * self.seeds,
            "batch_per_update_global": self.a2c.num_envs * self.a2c.unroll_length * self.seeds,
        }

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """The inverse of `to_dict` (tuples restored from JSON lists)."""
        d = dict(d)
        a2c_cfg = from_fields(A2CConfig, d.pop("a2c", {}))
        net_cfg = from_fields(NetworkConfig, d.pop("network", {}))
        return from_fields(cls, d, a2c=a2c_cfg, network=net_cfg)


def _entropy(task: str) -> dict:
    # Gaussian policies (the Ant tasks) learn best here without an entropy bonus; ball_maze's categorical keeps A3C's.
    return {} if task == "ball_maze" else {"entropy_coef": 0.0}


def _tiny(task: str) -> dict[str, dict]:
    del task
    return {
        "train": {
            "total_steps": 800,
            "updates_per_chunk": 5,
            "checkpoint_every": 2,
            "eval_episodes": 4,
            "fast_compile": True,
        },
        "a2c": {"num_envs": 8, "unroll_length": 5, "learning_rate": 3e-3},
        "network": {"policy_hidden_sizes": (32, 32), "value_hidden_sizes": (32, 32)},
        "env": {},
    }


def _default(task: str) -> dict[str, dict]:
    return {
        "train": {"total_steps": 1_000_000, "updates_per_chunk": 20, "checkpoint_every": 10, "eval_every": 0},
        "a2c": {"num_envs": 64, "unroll_length": 5, **_entropy(task)},
        "network": {},
        "env": {},
    }


def _paper(task: str) -> dict[str, dict]:
    env = {"obs_type": "pixels"} if task == "ball_maze" else {}
    return {
        "train": {
            "total_steps": 100_000_000,
            "updates_per_chunk": 50,
            "checkpoint_every": 20,
            "eval_every": 20,
            "eval_episodes": 64,
            "reset_mode": "pool",
            "pool_size": 1024,
            "pool_refresh": 16,
        },
        "a2c": {"num_envs": 2048, "unroll_length": 5, "gae_lambda": 1.0, **_entropy(task)},
        "network": {"policy_hidden_sizes": (256, 256), "value_hidden_sizes": (256, 256)},
        "env": env,
    }


#: preset name -> task -> the fields that preset sets, by section (the names are `sgd_jax.core.config.PRESETS`).
PRESET_SECTIONS = {"tiny": _tiny, "default": _default, "paper": _paper}
assert tuple(PRESET_SECTIONS) == PRESETS


def preset_overrides(preset: str, task: str) -> dict[str, dict]:
    """The fields a preset sets, by section: "train" (TrainConfig), "a2c", "network", "env" (the task's config).

    tiny: tests (seconds on a CPU). default: a CPU in minutes (the README's ant_target dense run). paper: the
    paper's scale for one GPU (100M env steps a seed, A3C's n-step returns).
    """
    return lookup_preset(PRESET_SECTIONS, preset)(task)


def make_config(task: str, method: str, preset: str = "default", **sections: dict) -> TrainConfig:
    """The preset's config for (task, method) with overrides: `train={...}, a2c={...}, network={...}, env={...}`.

    Unknown field names raise ValueError naming them. The result is validated.
    """
    unknown = sorted(set(sections) - {"train", "a2c", "network", "env", "reward"})
    if unknown:
        raise ValueError(f"unknown config section(s) {unknown}: use train, a2c, network, env or reward")
    base = preset_overrides(preset, task)
    a2c_cfg = replace_checked(A2CConfig(), {**base["a2c"], **sections.get("a2c", {})}, "a2c")
    net_cfg = replace_checked(NetworkConfig(), {**base["network"], **sections.get("network", {})}, "network")
    train = {**base["train"], **sections.get("train", {})}
    env = {**base["env"], **sections.get("env", {})}
    cfg = replace_checked(
        TrainConfig(
            task=task,
            method=method,
            preset=preset,
            a2c=a2c_cfg,
            network=net_cfg,
            env=env,
            reward=dict(sections.get("reward", {})),
        ),
        train,
        "",
    )
    cfg.validate()
    return cfg


RUN_LENGTH_FIELDS = ("total_steps", "devices", "time_limit")
"""TrainConfig fields that say how long and where a run trains, not what it trains: left out of a run's config.json
(a resumed run may train longer, on other devices) and of an exported policy's .json (its env steps are in `meta`)."""


RUN_CONFIG_KIND = "training-run config"

#: Task-config fields whose default changed after runs were recorded: field -> the value every run recorded before
#: the field existed ran at (a run's config.json holds its task's full config under "task_config"). The Ant tasks'
#: `fuse_static` became True; the runs before it had the hip bodies separate.
CHANGED_TASK_DEFAULTS = {"fuse_static": False}


def pin_changed_defaults(task: str, env: dict, recorded: dict | None = None) -> dict:
    """`env` (task-config overrides) with each `CHANGED_TASK_DEFAULTS` field of `task`'s config that it leaves to
    the default set explicitly: to its value in `recorded` (a run's recorded task config; the old value when the
    record predates the field), so that a run is evaluated, exported and resumed in the model it trained in, or
    without `recorded` to today's default, so that a stage's key names the model."""
    fields = {f.name: f.default for f in dataclasses.fields(task_config_class(task))}
    out = dict(env)
    for name, old in CHANGED_TASK_DEFAULTS.items():
        if name in fields and name not in out:
            out[name] = fields[name] if recorded is None else recorded.get(name, old)
    return out


def load_run_config(run_dir: str | Path, *, user: str = "this command") -> TrainConfig:
    """The TrainConfig a training run directory was trained with (from its config.json).

    Raises `sgd_jax.core.files.InputFileError` (a ValueError) naming the path: `run_dir` is missing or of another
    kind (a sub-goal run, a trajectory set, ...: "`user` takes a training run directory"), or its config.json does
    not parse or does not hold a TrainConfig.
    """
    run_dir = require_dir(Path(run_dir), TRAINING_RUN, user=user, config_kind=RUN_CONFIG_KIND)
    path = run_dir / "config.json"
    data = read_json(path, RUN_CONFIG_KIND)
    try:
        train_dict = dict(data["train"])
        train_dict.setdefault("total_steps", TrainConfig.total_steps)
        recorded = data.get("task_config")
        if recorded is not None:
            train_dict["env"] = pin_changed_defaults(train_dict["task"], train_dict.get("env") or {}, recorded)
        return TrainConfig.from_dict(train_dict)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(path, f"not a valid {RUN_CONFIG_KIND} ({type(exc).__name__}: {exc})") from None
