"""A2C hyperparameters (one seed) and the optimisers they name."""

from __future__ import annotations

import dataclasses

OPTIMIZERS = ("adam", "rmsprop")
OBS_STATS = ("auto", "refit", "freeze")


@dataclasses.dataclass(frozen=True)
class A2CConfig:
    """A2C hyperparameters (one seed)."""

    num_envs: int = 64
    """Parallel envs per seed (vmapped; sharded over devices when there are several)."""
    unroll_length: int = 5
    """Env steps per env between two updates (A3C's t_max)."""
    discount: float = 0.99
    """Discount gamma."""
    gae_lambda: float = 0.95
    """GAE lambda; 1.0 gives A3C's n-step returns."""
    learning_rate: float = 3e-4
    """Optimiser step size."""
    optimizer: str = "adam"
    """"adam" or "rmsprop" (A3C's, decay `rmsprop_decay`)."""
    rmsprop_decay: float = 0.99
    """RMSProp's squared-gradient decay (A3C's alpha)."""
    optimizer_eps: float = 1e-5
    """Epsilon of Adam / RMSProp."""
    max_grad_norm: float = 0.5
    """Gradients are clipped to this global norm (0 disables clipping)."""
    value_coef: float = 0.5
    """Weight of the value loss 0.5 * (target - V)^2."""
    entropy_coef: float = 0.01
    """Weight of the entropy bonus."""
    reward_scale: float = 1.0
    """Rewards are multiplied by this before the advantages."""
    normalize_observations: bool = True
    """Normalise state observations with running mean and variance (pixel observations are scaled to [0, 1])."""
    obs_clip: float = 10.0
    """Normalised observations are clipped to [-obs_clip, obs_clip]."""
    obs_stats: str = "auto"
    """How the observation statistics move during RL: "refit" adds every batch to them (brax's running statistics);
    "freeze" keeps those the run starts with; "auto" freezes a run that starts from a saved policy (`--init-policy`:
    a cloned policy's statistics are its set's, and refitting them from RL's own states moves the clone with no
    gradient step at all, RESULTS.md) and refits a fresh one. `update` alone reads "auto" as "refit"; the training
    program (`sgd_jax.train.make_train`) resolves it."""
    normalize_advantages: bool = False
    """Standardise the advantages of each batch (mean 0, std 1) in the policy loss."""
    value_warmup_updates: int = 0
    """Updates at the start of a run in which only the critic learns: the policy's parameters (for the conv torso,
    the shared torso too) stay as they started and their optimiser state stays fresh, so that a cloned policy
    (`--init-policy`) is not moved by the advantages of a critic that has not learnt yet. 0: none (the default).
    During the warm-up the value's gradient is clipped by its own norm; after it, the optimiser is A2C's usual one
    (`make_optimizer`)."""

    def validate(self, prefix: str = "a2c") -> None:
        """Raises ValueError naming the field (`a2c.FIELD`) of an impossible setting."""
        for name in ("num_envs", "unroll_length"):
            if int(getattr(self, name)) <= 0:
                raise ValueError(f"{prefix}.{name} must be positive, got {getattr(self, name)}")
        for name in ("learning_rate", "optimizer_eps", "obs_clip"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{prefix}.{name} must be positive, got {getattr(self, name)}")
        for name in ("discount", "gae_lambda", "rmsprop_decay"):
            if not 0.0 <= float(getattr(self, name)) <= 1.0:
                raise ValueError(f"{prefix}.{name} must be in [0, 1], got {getattr(self, name)}")
        for name in ("max_grad_norm", "value_coef", "entropy_coef"):
            if float(getattr(self, name)) < 0:
                raise ValueError(f"{prefix}.{name} must be >= 0, got {getattr(self, name)}")
        if int(self.value_warmup_updates) < 0:
            raise ValueError(f"{prefix}.value_warmup_updates must be >= 0, got {self.value_warmup_updates}")
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"{prefix}.optimizer must be one of {OPTIMIZERS}, got {self.optimizer!r}")
        if self.obs_stats not in OBS_STATS:
            raise ValueError(f"{prefix}.obs_stats must be one of {OBS_STATS}, got {self.obs_stats!r}")
