"""The sub-goal classifier's configuration (:class:`SubgoalConfig`) and its presets (:data:`PRESETS`)."""

from __future__ import annotations

import dataclasses
from typing import Any

from sgd_jax.core import config as core_config

__all__ = ["PRESETS", "SubgoalConfig"]


def check_sizes(*, hidden: tuple[int, ...], prefix: str = "", **sizes: int) -> None:
    """ValueError naming the field unless `hidden` is a non-empty tuple of positive widths and every size is >= 1."""
    if not hidden or min(hidden) < 1:
        raise ValueError(f"{prefix}hidden must be a non-empty list of positive widths, got {hidden}")
    for name, value in sizes.items():
        if value < 1:
            raise ValueError(f"{prefix}{name} must be >= 1, got {value}")


@dataclasses.dataclass(frozen=True)
class SubgoalConfig:
    """Sub-goal learning (Algorithm 1). Defaults are the authors' (REFERENCE.md); see :data:`PRESETS`.

    Attributes:
      n_goals: n_g, the number of sub-goals.
      network: ``"auto"`` (MLP for ``[obs_dim]`` states, conv net for ``[H, W, C]`` images), ``"mlp"`` or ``"conv"``.
      hidden: the MLP's hidden widths (ReLU; bias-free unless ``bias``); the last is the feature layer CASL uses.
      bias: give the MLP's hidden layers biases. Without them the MLP is positively homogeneous (``f(c s) = c f(s)``
        for ``c > 0``), so its argmax is constant along every ray from the origin of the input space: it cannot tell
        apart concentric regions such as ball_maze's rings (states only; the conv net stays bias-free).
      standardize: feed the MLP the states standardised by the set's per-feature mean and standard deviation
        (computed once by :func:`sgd_jax.subgoals.state.prepare_data`, fixed, saved with the model and applied by
        the shaped rewards). States only: images are scaled by the conv torso.
      conv_fc: the conv net's fully connected feature width (after conv 16 8x8/4, conv 32 4x4/2).
      space_to_depth: run the conv net's strided convolutions in their space-to-depth form
        (:func:`sgd_jax.subgoals.networks.space_to_depth_conv`): the same model and parameters, another program.
        None: on every backend but the CPU, where it is slower (:func:`sgd_jax.subgoals.networks.uses_space_to_depth`).
      batch_size: B, trajectories per SGD iteration (>= 2: CASL compares pairs).
      learning_rate: Adam's step size.
      weight_decay: L2 coefficient added to the gradients, PyTorch ``Adam(weight_decay)`` semantics.
      ce_weight: weight of the cross-entropy term (``eq:cent``).
      casl_weight: weight of the CASL term.
      casl_margin: CASL's hinge margin.
      first_relabel: SGD iterations before the first relabelling (inference step).
      relabel_every: SGD iterations between later relabellings.
      final_iterations: SGD iterations on the final labels after the last relabelling.
      max_rounds: relabellings at most; the run stops after ``final_iterations`` more.
      epsilon: converged when the fraction of labels a relabelling changes is below this.
      iterations_per_chunk: SGD iterations per jitted chunk; must divide ``first_relabel``, ``relabel_every`` and
        ``final_iterations``.
      eval_batch: trajectories per forward pass when relabelling (bounds memory).
      scan_unroll: ``unroll`` of the chunk's ``lax.scan``.
      host_loop: run a chunk's iterations as a host loop of one jitted SGD step instead of one ``lax.scan`` (the
        same iterations and keys). None: only for the conv net on the CPU backend, where XLA runs convolution
        gradients inside a loop body about 25x slower than outside one (measured on 2 cores: 8 s vs 0.3 s per
        iteration of 10 x 30 frames).
      dtw_method: :func:`sgd_jax.subgoals.dtw.align_batch`'s ``method`` (None: the backend's default).
      dtw_unroll: its ``unroll`` (None: the backend's default).
    """

    n_goals: int = 15
    network: str = "auto"
    hidden: tuple[int, ...] = (200, 200, 128)
    conv_fc: int = 256
    space_to_depth: bool | None = None
    bias: bool = False
    standardize: bool = False
    batch_size: int = 10
    learning_rate: float = 1e-4
    weight_decay: float = 5e-4
    ce_weight: float = 0.5
    casl_weight: float = 0.5
    casl_margin: float = 0.5
    first_relabel: int = 8000
    relabel_every: int = 4000
    final_iterations: int = 4000
    max_rounds: int = 23
    epsilon: float = 0.01
    iterations_per_chunk: int = 4000
    eval_batch: int = 32
    scan_unroll: int = 1
    host_loop: bool | None = None
    dtw_method: str | None = None
    dtw_unroll: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if self.n_goals < 1:
            raise ValueError(f"n_goals must be >= 1, got {self.n_goals}")
        if self.network not in ("auto", "mlp", "conv"):
            raise ValueError(f"network must be 'auto', 'mlp' or 'conv', got {self.network!r}")
        if self.batch_size < 2:
            raise ValueError(f"batch_size must be >= 2 (CASL compares pairs of trajectories), got {self.batch_size}")
        check_sizes(hidden=self.hidden, conv_fc=self.conv_fc, eval_batch=self.eval_batch, scan_unroll=self.scan_unroll)
        if not self.learning_rate > 0:
            raise ValueError(f"learning_rate must be > 0, got {self.learning_rate}")
        for name in ("weight_decay", "ce_weight", "casl_weight", "casl_margin"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.dtw_method not in (None, "time", "goal"):
            raise ValueError(f"dtw_method must be 'time', 'goal' or none, got {self.dtw_method!r}")
        if self.dtw_unroll is not None and self.dtw_unroll < 1:
            raise ValueError(f"dtw_unroll must be >= 1 (or none), got {self.dtw_unroll}")
        if self.ce_weight == 0 and self.casl_weight == 0:
            raise ValueError("ce_weight and casl_weight are both 0: the classifier would learn nothing")
        if self.max_rounds < 1 or not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"need max_rounds >= 1 and epsilon in [0, 1], got {self.max_rounds}, {self.epsilon}")
        k = self.iterations_per_chunk
        sizes = {
            "first_relabel": self.first_relabel,
            "relabel_every": self.relabel_every,
            "final_iterations": self.final_iterations,
        }
        if k < 1 or any(v < 1 or v % k for v in sizes.values()):
            raise ValueError(f"iterations_per_chunk = {k} must be >= 1 and divide {sizes} (chunks end on relabels)")

    @property
    def max_iterations(self) -> int:
        """SGD iterations of a run that never converges: last relabelling plus ``final_iterations``."""
        return self.relabel_iteration(self.max_rounds - 1) + self.final_iterations

    def relabel_iteration(self, round_index: int) -> int:
        """The iteration after which relabelling ``round_index`` (0-based) runs."""
        return self.first_relabel + round_index * self.relabel_every

    @classmethod
    def preset(cls, name: str, **overrides: Any) -> SubgoalConfig:
        """The preset ``name`` (``tiny``, ``default``, ``paper``) with ``overrides`` applied.

        :func:`sgd_jax.core.config.preset` of :data:`PRESETS`: an unknown name or field raises ValueError.
        """
        return core_config.preset(PRESETS, name, **overrides)


PRESETS: dict[str, SubgoalConfig] = {
    # Tests: a few hundred iterations on small sets; a narrower MLP and a larger step size to learn in them.
    "tiny": SubgoalConfig(
        n_goals=5,
        hidden=(64, 64, 32),
        batch_size=8,
        learning_rate=1e-3,
        first_relabel=400,
        relabel_every=200,
        final_iterations=200,
        max_rounds=8,
        iterations_per_chunk=100,
    ),
    # A CPU: the authors' optimiser and batch, an eighth of the schedule at three times the step size; biases and
    # standardised states (the authors' bias-free MLP on raw states cannot separate ball_maze's concentric rings:
    # classifier NMI vs the rings 0.25 -> 0.83 on 100 RL-expert trajectories, n_g = 4, issue 18).
    "default": SubgoalConfig(
        bias=True,
        standardize=True,
        learning_rate=3e-4,
        first_relabel=1000,
        relabel_every=500,
        final_iterations=500,
        max_rounds=23,
        iterations_per_chunk=500,
    ),
    # The authors' code: 100k iterations at most (8k, then a relabel every 4k, 23 rounds, 4k on the final labels).
    "paper": SubgoalConfig(),
}
