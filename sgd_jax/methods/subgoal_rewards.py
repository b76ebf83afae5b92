"""Sub-goal shaped rewards: potential-based shaping by pi_phi's sub-goal index (eq:extreward, eq:1classextreward).

Potentials, with the sub-goals numbered ``0 .. n_g - 1`` so that ``Phi(s_0) = 0`` for a start state:

* ``eq:extreward``: ``Phi(s) = argmax_j pi_phi(j | s)`` (:func:`potential`);
* ``eq:1classextreward``: ``Phi(s) = 1{u_psi(s) <= delta} * argmax_j pi_phi(j | s)``, gated by the Deep SVDD utility
  of :mod:`sgd_jax.subgoals.svdd` (``use_utility=True``).

Shaped reward of a transition ``(s, a, s')``: ``r + gamma * Phi(s') - Phi(s)``, with ``r`` the task's (sparse)
reward, ``gamma`` the training loop's discount and ``s'`` the transition's *real* next observation
(``transition.next_obs``, which is ``info["final_obs"]`` at episode ends, never the next episode's first state).

Where an episode ends, ``Phi(s')`` is:

* time-limit truncation (``done`` and ``truncation``): ``Phi`` of the real last observation, as anywhere else (the
  loop bootstraps the value there, so the episode is, in effect, not over);
* a true terminal (``done`` and not ``truncation``), ``terminal_potential="goal_partition"`` (default): the goal is a
  partition of its own, after the learnt ones (the paper's Fig. 1b: the terminal state is "a separate state
  partition ... indicated by the environment and not learned"), so ``Phi = n_g`` on success (``info["success"]``):
  finishing from the last sub-goal earns ``gamma * n_g - (n_g - 1)``, about +1 like every other sub-goal step; and
  ``Phi = 0`` at a failure terminal (fallen over, NaN state): failing forfeits the progress made, ``-Phi(s)``;
* a true terminal, ``terminal_potential="zero"``: ``Phi = 0`` at every terminal, success or failure: the textbook
  episodic form of Ng et al. (1999), which keeps the optimal policies exactly, but pays ``-(n_g - 1)`` at once for
  finishing from the last sub-goal (the sparse reward +1 does not make up for it), so it discourages finishing.

Non-finite observations have ``Phi = 0``. Pass the env's raw observations, in the units of the trajectory set the
model was trained on, not the agent's normalised ones: a model trained with ``SubgoalConfig.standardize`` carries its
own input statistics (``reward_params["obs_norm"]``), applied here exactly as in training
(:func:`sgd_jax.subgoals.standardize`); one without them (or saved before they existed) takes the states as they
are (images: the env's uint8 frames and the set's float32 copies of them are the same input, see
:class:`sgd_jax.subgoals.ConvTorso`).

Pixels and frame stacks. The reward is given the env's single observation (the training program cuts a frame stack
to its newest frame, ``sgd_jax.train.steps.newest_frames``), so the model must take one env frame: a model trained
on pixels (``python -m sgd_jax.subgoals --obs pixels``: frames rendered from the set's states; model.json's
``obs``) reads a pixel env's frames (``--env.obs_type pixels``) as they are, and renders a state env's states the
same way it was trained (:mod:`sgd_jax.data.observations`, with the run's env options); a state model reads a
state env. Anything else (a state model on a pixel env, a model of stacked frames, a pixel model on a task that
cannot render) is refused by :func:`model_inputs`, naming both sides.

Everything here is pure and jittable: ``reward_fn(reward_params, transition) -> reward [...]`` over any leading dims,
with ``reward_params = {"classifier": params, "obs_norm": {"mean", "std"}, "svdd": SVDDModel, "delta": float32 []}``
(``obs_norm`` only for a standardised model, the last two only with ``use_utility``) a pytree argument.
:func:`make_subgoal_reward` builds a reward_fn; :func:`subgoal` and :func:`subgoal_svdd` are factories for
:data:`sgd_jax.methods.REWARDS` (``(cfg, env, **kw) -> (reward_fn, reward_params)``, loading a model saved by
``python -m sgd_jax.subgoals``); :func:`register` adds them to a registry.
Importing this module registers nothing.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, MutableMapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp

from envs_mjx.spec import obs_spec
from sgd_jax import subgoals
from sgd_jax.core.types import RewardFn
from sgd_jax.data import observations
from sgd_jax.data.observations import ObsTransform
from sgd_jax.subgoals import svdd as svdd_lib

__all__ = [
    "TERMINAL_POTENTIALS",
    "SubgoalRewardConfig",
    "make_potential",
    "make_subgoal_reward",
    "model_inputs",
    "potential",
    "register",
    "reward_params_of",
    "subgoal",
    "subgoal_svdd",
]

TERMINAL_POTENTIALS: tuple[str, ...] = ("goal_partition", "zero")


@dataclasses.dataclass(frozen=True)
class SubgoalRewardConfig:
    """The shaped reward (see the module docstring).

    Attributes:
      gamma: the discount of the training loop (``r' = gamma * Phi(s') - Phi(s)``).
      terminal_potential: ``"goal_partition"`` (Phi = n_g on success, 0 on failure) or ``"zero"`` (0 at every
        terminal). Truncations always use Phi of the real last observation.
      use_utility: gate the potential by ``u_psi(s) <= delta`` (``eq:1classextreward``).
    """

    gamma: float = 0.99
    terminal_potential: str = "goal_partition"
    use_utility: bool = False

    def __post_init__(self) -> None:
        if self.terminal_potential not in TERMINAL_POTENTIALS:
            raise ValueError(
                f"terminal_potential must be one of {TERMINAL_POTENTIALS}, got {self.terminal_potential!r}"
            )
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")


def _flat(obs: jax.Array, obs_shape: Sequence[int]) -> tuple[jax.Array, tuple[int, ...], jax.Array]:
    """``obs`` ``[..., *obs_shape]`` as ``[M, *obs_shape]`` (non-finite states zeroed), lead shape, finite ``[M]``."""
    k = len(obs_shape)
    if tuple(obs.shape[obs.ndim - k :]) != tuple(obs_shape):
        raise ValueError(f"observations of shape {tuple(obs.shape)} do not end in the model's {tuple(obs_shape)}")
    lead = tuple(obs.shape[: obs.ndim - k])
    x = obs.reshape((-1, *obs_shape))
    if jnp.issubdtype(x.dtype, jnp.floating):
        finite = jnp.all(jnp.isfinite(x.reshape(x.shape[0], -1)), axis=1)
    else:
        finite = jnp.ones(x.shape[:1], bool)
    x = jnp.where(finite.reshape((-1,) + (1,) * k), x, jnp.zeros_like(x))
    return x, lead, finite


def _inputs(
    obs: jax.Array, obs_shape: Sequence[int], obs_fn: ObsTransform | None
) -> tuple[jax.Array, tuple[int, ...], jax.Array]:
    """:func:`_flat` of ``obs`` ``[..., *obs_shape]``, or, with ``obs_fn``, of ``obs`` ``[..., *obs_fn.stored_shape]``
    then rendered (``[M, *obs_fn.shape]``; non-finite states rendered from zeros, and flagged)."""
    if obs_fn is None:
        return _flat(obs, obs_shape)
    x, lead, finite = _flat(obs, obs_fn.stored_shape)
    return obs_fn(x), lead, finite


def potential(
    classifier_params: Any,
    network: subgoals.SubgoalNet,
    obs: jax.Array,
    obs_shape: Sequence[int],
    obs_norm: Any = None,
    obs_fn: ObsTransform | None = None,
) -> jax.Array:
    """``eq:extreward``'s ``Phi(s) = argmax_j pi_phi(j | s)`` as float32 ``[...]`` for ``obs`` ``[..., *obs_shape]``
    (``[..., *obs_fn.stored_shape]`` with ``obs_fn``, which renders pi_phi's inputs of ``obs_shape`` from them).

    ``obs_norm``: ``{"mean", "std"}``, the model's input standardisation, or None (raw states). Non-finite states
    get 0.
    """
    x, lead, finite = _inputs(obs, obs_shape, obs_fn)
    if obs_norm is not None:
        x = subgoals.standardize(x, obs_norm["mean"], obs_norm["std"])
    logits, _ = network.apply(classifier_params, x)
    phi = jnp.where(finite, jnp.argmax(logits, axis=-1), 0).astype(jnp.float32)
    return phi.reshape(lead)


def make_support(
    obs_shape: Sequence[int], svdd: svdd_lib.SVDDConfig, obs_fn: ObsTransform | None = None
) -> Callable[[Any, jax.Array], jax.Array]:
    """``support_fn(reward_params, obs [..., *obs_shape]) -> bool [...]``: ``u_psi(s) <= delta`` (``obs_fn``: as
    :func:`potential`)."""
    obs_shape = tuple(obs_shape)
    svdd_net = svdd_lib.make_network(svdd, obs_shape)

    def support_fn(reward_params: Any, obs: jax.Array) -> jax.Array:
        x, lead, _ = _inputs(obs, obs_shape, obs_fn)
        return svdd_lib.score(reward_params["svdd"], svdd_net, x).reshape(lead) <= reward_params["delta"]

    return support_fn


def make_potential(
    classifier: subgoals.SubgoalConfig,
    obs_shape: Sequence[int],
    *,
    use_utility: bool = False,
    svdd: svdd_lib.SVDDConfig | None = None,
    obs_fn: ObsTransform | None = None,
) -> Callable[[Any, jax.Array], jax.Array]:
    """``potential_fn(reward_params, obs [..., *obs_shape]) -> Phi [...]``: ``eq:extreward``, or ``eq:1classextreward``
    (``use_utility``, needs ``svdd``): ``1{u_psi(s) <= delta} * argmax_j pi_phi(j | s)``. ``obs_fn``: the model's
    inputs of ``obs_shape`` are rendered from ``obs`` ``[..., *obs_fn.stored_shape]`` (see :func:`model_inputs`)."""
    obs_shape = tuple(obs_shape)
    network = subgoals.make_network(classifier, obs_shape)
    if use_utility and svdd is None:
        raise ValueError("use_utility needs the Deep SVDD config (svdd=...)")
    support_fn = make_support(obs_shape, svdd, obs_fn) if use_utility else None

    def potential_fn(reward_params: Any, obs: jax.Array) -> jax.Array:
        norm = reward_params.get("obs_norm")
        phi = potential(reward_params["classifier"], network, obs, obs_shape, norm, obs_fn)
        if support_fn is None:
            return phi
        return jnp.where(support_fn(reward_params, obs), phi, 0.0)

    return potential_fn


def make_subgoal_reward(
    cfg: SubgoalRewardConfig,
    *,
    classifier: subgoals.SubgoalConfig,
    obs_shape: Sequence[int],
    svdd: svdd_lib.SVDDConfig | None = None,
    obs_fn: ObsTransform | None = None,
) -> RewardFn:
    """The shaped reward ``reward_fn(reward_params, transition) -> r + gamma Phi(s') - Phi(s)``, float32 ``[...]``.

    ``transition`` needs ``obs``, ``next_obs`` (``[..., *obs_shape]``, or ``[..., *obs_fn.stored_shape]`` with
    ``obs_fn``: the model's inputs are rendered from them), ``reward``, ``done``, ``truncation`` (``[...]``) and
    ``info["success"]`` (``[...]``, with ``terminal_potential="goal_partition"``); terminal cases as in the module
    docstring.
    """
    potential_fn = make_potential(classifier, obs_shape, use_utility=cfg.use_utility, svdd=svdd, obs_fn=obs_fn)
    n_goals = float(classifier.n_goals)
    index_fn = make_potential(classifier, obs_shape, obs_fn=obs_fn)  # pi_phi's sub-goal index, ungated
    gate_fn = make_support(obs_shape, svdd, obs_fn) if cfg.use_utility else None

    def diagnostics(reward_params: Any, transition: Any) -> dict[str, jax.Array]:
        """What the reward sees, per step `[...]`: Phi(s) (`potential`), pi_phi's sub-goal of s (`subgoal`), with
        u_psi whether s lies in its support (`inside`), and `progress`: the sub-goal of s', n_g where s' is the goal
        (the training program keeps its highest value per finished episode)."""
        subgoal_next = index_fn(reward_params, transition.next_obs)
        reached = (transition.done > 0) & (transition.info.get("success", transition.reward) > 0)
        out = {
            "potential": potential_fn(reward_params, transition.obs),
            "subgoal": index_fn(reward_params, transition.obs),
            "progress": jnp.where(reached, n_goals, subgoal_next),
        }
        if gate_fn is not None:
            out["inside"] = gate_fn(reward_params, transition.obs).astype(jnp.float32)
        return out

    def reward_fn(reward_params: Any, transition: Any) -> jax.Array:
        phi = potential_fn(reward_params, transition.obs)
        phi_next = potential_fn(reward_params, transition.next_obs)
        terminal = (transition.done > 0) & ~(transition.truncation > 0)
        if cfg.terminal_potential == "goal_partition":
            if "success" not in transition.info:
                raise ValueError("terminal_potential='goal_partition' needs info['success'] in the transition")
            phi_end = jnp.where(transition.info["success"] > 0, n_goals, 0.0)
        else:
            phi_end = jnp.zeros_like(phi_next)
        phi_next = jnp.where(terminal, phi_end, phi_next)
        return (transition.reward + cfg.gamma * phi_next - phi).astype(jnp.float32)

    reward_fn.diagnostics = diagnostics
    return reward_fn


def reward_params_of(model: subgoals.SubgoalModel, *, use_utility: bool = False) -> dict[str, Any]:
    """``reward_params`` for a saved model: ``{"classifier"}``, plus ``{"obs_norm"}`` for a standardised model and
    ``{"svdd", "delta"}`` with ``use_utility``."""
    params: dict[str, Any] = {"classifier": jax.tree.map(jnp.asarray, model.params)}
    if model.obs_mean is not None:
        params["obs_norm"] = {"mean": jnp.asarray(model.obs_mean), "std": jnp.asarray(model.obs_std)}
    if use_utility:
        if model.svdd is None or model.delta is None:
            raise ValueError(
                "the sub-goal model has no Deep SVDD (trained with --no-svdd?); eq:1classextreward needs it"
            )
        params["svdd"] = jax.tree.map(jnp.asarray, model.svdd)
        params["delta"] = jnp.float32(model.delta)
    return params


def _factory(
    cfg: Any, env: Any, use_utility: bool, model_dir: Any, terminal_potential: str, **kw: Any
) -> tuple[RewardFn, dict[str, Any]]:
    if kw:
        raise ValueError(f"unknown sub-goal reward option(s) {sorted(kw)}; valid: model_dir, terminal_potential")
    if model_dir is None:
        raise ValueError("the sub-goal reward needs --reward-kw model_dir=RUN_DIR (a python -m sgd_jax.subgoals run)")
    model = subgoals.load_model(str(model_dir), user="--reward-kw model_dir=")
    obs_fn = model_inputs(
        model,
        env,
        task=getattr(cfg, "task", ""),
        env_options=getattr(cfg, "env", {}),
        frame_stack=int(getattr(cfg, "frame_stack", 1)),
        where=str(model_dir),
    )
    gamma = float(cfg.a2c.discount)
    reward_cfg = SubgoalRewardConfig(gamma=gamma, terminal_potential=terminal_potential, use_utility=use_utility)
    reward_fn = make_subgoal_reward(
        reward_cfg, classifier=model.cfg, obs_shape=model.obs_shape, svdd=model.svdd_cfg, obs_fn=obs_fn
    )
    return reward_fn, reward_params_of(model, use_utility=use_utility)


def model_inputs(
    model: subgoals.SubgoalModel,
    env: Any,
    *,
    task: str,
    env_options: Any = None,
    frame_stack: int = 1,
    where: str = "the sub-goal model",
) -> ObsTransform | None:
    """How the reward feeds the unbatched ``env``'s observations (one frame: the training program gives the reward
    the newest frame of a ``frame_stack``) to ``model``.

    None: it reads them as they are (their shape is the model's: a state model on a state env, a pixel model on a
    pixel env). The renderer of ``task`` (:func:`sgd_jax.data.observations.pixel_transform` with the run's
    ``env_options``): a model trained on frames rendered from states (model.json ``obs.rendered_from``) on an env
    that gives the task's states. Otherwise a ValueError naming both sides and the fix.
    """
    env_shape, want = tuple(obs_spec(env).shape), tuple(model.obs_shape)
    if env_shape == want:
        return None
    kind = model.obs_type
    sides = f"{where}: the sub-goal model takes observations {want} ({kind}), the task gives {env_shape}"
    if frame_stack > 1:
        sides += f" a frame (the reward reads the newest of the policy's {frame_stack} stacked frames)"
        if want == (*env_shape[:-1], env_shape[-1] * frame_stack):
            raise ValueError(f"{sides}: a model of stacked frames cannot shape it; train it on single frames")
    if kind == "pixels" and len(env_shape) == 1:
        if not model.rendered:
            raise ValueError(
                f"{sides}: the model saw a set's own frames, so the env must give them: --env.obs_type pixels"
            )
        observations.require_renderer(task)
        obs_fn = observations.pixel_transform(task, env, env_options)
        if obs_fn.stored_shape != env_shape or obs_fn.shape != want:
            raise ValueError(f"{sides}: {task} renders {obs_fn.shape} frames from {obs_fn.stored_shape} states")
        return obs_fn
    if kind == "state" and len(env_shape) == 3:
        raise ValueError(
            f"{sides}: it was trained on states; train it on the frames with python -m sgd_jax.subgoals --obs pixels, "
            "or run the env on states (--env.obs_type state)"
        )
    raise ValueError(sides)


def subgoal(
    cfg: Any, env: Any, *, model_dir: Any = None, terminal_potential: str = "goal_partition", **kw: Any
) -> tuple[RewardFn, dict[str, Any]]:
    """REWARDS factory of ``eq:extreward``: ``--reward-kw model_dir=RUN_DIR [--reward-kw terminal_potential=zero]``."""
    return _factory(cfg, env, False, model_dir, terminal_potential, **kw)


def subgoal_svdd(
    cfg: Any, env: Any, *, model_dir: Any = None, terminal_potential: str = "goal_partition", **kw: Any
) -> tuple[RewardFn, dict[str, Any]]:
    """REWARDS factory of ``eq:1classextreward`` (the potential gated by u_psi); options as :func:`subgoal`."""
    return _factory(cfg, env, True, model_dir, terminal_potential, **kw)


def register(registry: MutableMapping[str, Any]) -> MutableMapping[str, Any]:
    """Adds ``"subgoal"`` and ``"subgoal_svdd"`` to ``registry`` (e.g. :data:`sgd_jax.methods.REWARDS`)."""
    registry["subgoal"] = subgoal
    registry["subgoal_svdd"] = subgoal_svdd
    return registry
