"""A trained sub-goal model on disk: ``model.json`` + ``model.msgpack`` (what :mod:`sgd_jax.methods.subgoal_rewards`
loads).

``model.json`` holds the format tag and version, the per-step observation shape, what the observations are
(``obs``: ``{"type": "state" | "pixels", "rendered_from": null | "state", ...}``, the latter with the task and env
options the frames were rendered with, :meth:`sgd_jax.data.observations.ObsTransform.describe`; a model saved
before ``obs`` existed reads as ``state``, or ``pixels`` for ``[H, W, C]`` shapes), the classifier's
:class:`~sgd_jax.subgoals.config.SubgoalConfig`, the Deep SVDD config (or null) and its threshold ``delta``;
``model.msgpack`` the flax parameters (``classifier``: pi_phi's variables, ``svdd``: the
:class:`~sgd_jax.subgoals.svdd.SVDDModel`'s state dict, when there is one; ``obs_norm``: ``{"mean", "std"}``, the
classifier's input standardisation, when it was trained with ``standardize``). A model without ``obs_norm`` (saved
before it existed, or trained without it) takes the states raw.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import serialization

from sgd_jax.core.atomic import atomic_write, atomic_write_text
from sgd_jax.core.files import SUBGOAL_RUN, InputFileError, read_json, read_msgpack, require_dir
from sgd_jax.subgoals.config import SubgoalConfig
from sgd_jax.subgoals.networks import is_image, make_network
from sgd_jax.subgoals.svdd import SVDDConfig, SVDDModel
from sgd_jax.subgoals.svdd import make_network as svdd_network

__all__ = ["MODEL_FILE", "MODEL_META", "SubgoalModel", "load_model", "save_model"]

MODEL_META, MODEL_FILE = "model.json", "model.msgpack"


@dataclasses.dataclass(frozen=True)
class SubgoalModel:
    """A trained sub-goal model as the shaped rewards need it (:func:`save_model` / :func:`load_model`).

    Attributes:
      cfg: the classifier's config. obs_shape: per-step observation shape. params: pi_phi's flax variables.
      svdd_cfg, svdd, delta: the Deep SVDD config, :class:`sgd_jax.subgoals.svdd.SVDDModel` and threshold, or None.
      obs_mean, obs_std: ``[*obs_shape]``: pi_phi sees ``(s - obs_mean) / obs_std``
        (:func:`sgd_jax.subgoals.networks.standardize`); None: the raw states.
      obs: what the inputs of ``obs_shape`` are: ``{"type": "pixels", "rendered_from": "state", "task", "env",
        "stored_shape", ...}`` for frames rendered from a set's states (``--obs pixels``), ``{"type": "state" |
        "pixels", "rendered_from": None}`` for a set's own observations; None: read from ``obs_shape``
        (:attr:`obs_type`).
    """

    cfg: SubgoalConfig
    obs_shape: tuple[int, ...]
    params: Any
    svdd_cfg: SVDDConfig | None = None
    svdd: SVDDModel | None = None
    delta: float | None = None
    obs_mean: Any = None
    obs_std: Any = None
    obs: dict | None = None

    @property
    def obs_type(self) -> str:
        """``"pixels"`` (images ``[H, W, C]``) or ``"state"``."""
        if self.obs is not None:
            return str(self.obs["type"])
        return "pixels" if len(self.obs_shape) == 3 else "state"

    @property
    def rendered(self) -> bool:
        """Whether the model was trained on frames rendered from a set's states (``--obs pixels``)."""
        return self.obs is not None and self.obs.get("rendered_from") is not None

    def describe_obs(self) -> dict:
        """``obs``, or what ``obs_shape`` says when it is None."""
        return dict(self.obs) if self.obs is not None else {"type": self.obs_type, "rendered_from": None}


def save_model(run_dir: str | os.PathLike[str], model: SubgoalModel) -> Path:
    """Writes ``model.json`` (configs, shapes, delta) and ``model.msgpack`` (the parameters) into ``run_dir``."""
    run_dir = Path(run_dir)
    meta = {
        "format": "sgd-jax-subgoal-model",
        "version": 1,
        "obs_shape": list(model.obs_shape),
        "obs": model.describe_obs(),
        "subgoals": dataclasses.asdict(model.cfg),
        "delta": model.delta,
        "svdd": None if model.svdd_cfg is None else dataclasses.asdict(model.svdd_cfg),
    }
    payload = {"classifier": jax.device_get(model.params)}
    if model.svdd is not None:
        payload["svdd"] = serialization.to_state_dict(jax.device_get(model.svdd))
    if (model.obs_mean is None) != (model.obs_std is None):
        raise ValueError("obs_mean and obs_std go together: give both or neither")
    if model.obs_mean is not None:
        mean, std = np.asarray(model.obs_mean, np.float32), np.asarray(model.obs_std, np.float32)
        payload["obs_norm"] = {"mean": mean, "std": std}
    blob = serialization.msgpack_serialize(payload)
    atomic_write(run_dir / MODEL_FILE, lambda f: f.write(blob))
    atomic_write_text(run_dir / MODEL_META, json.dumps(meta, indent=2, allow_nan=True) + "\n")
    return run_dir / MODEL_META


def load_model(run_dir: str | os.PathLike[str], *, user: str = "load_model") -> SubgoalModel:
    """Reads what :func:`save_model` wrote, checking it on the way (``user`` names the taker in messages).

    Raises :class:`sgd_jax.core.files.InputFileError` (a ValueError) naming the path: ``run_dir`` is missing or not
    a sub-goal run, its model.json or model.msgpack is missing or does not parse, or they do not make a model (the
    parameters' shapes are checked against the network model.json describes).
    """
    run_dir = require_dir(Path(run_dir), SUBGOAL_RUN, user=user, hint=_HOW)
    meta_path, blob_path = run_dir / MODEL_META, run_dir / MODEL_FILE
    for path in (meta_path, blob_path):
        if not path.is_file():
            raise InputFileError(path, f"no such file: the sub-goal run has not finished ({_HOW}; --resume it)")
    meta = read_json(meta_path, "sub-goal model description")
    if meta.get("format") != "sgd-jax-subgoal-model" or meta.get("version") != 1:
        raise InputFileError(meta_path, "not an sgd-jax sub-goal model (version 1)")
    payload = read_msgpack(blob_path, "sub-goal model's parameters")
    try:
        model = _model_of(meta, payload)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputFileError(meta_path, f"not a valid sub-goal model ({type(exc).__name__}: {exc})") from None
    _check_shapes(model, blob_path)
    return model


_HOW = "python -m sgd_jax.subgoals --run-dir DIR writes one"


def _model_of(meta: dict[str, Any], payload: dict[str, Any]) -> SubgoalModel:
    svdd_cfg = svdd = None
    if meta["svdd"] is not None and "svdd" in payload:
        svdd_cfg = SVDDConfig(**meta["svdd"])
        svdd = SVDDModel(**payload["svdd"])
    delta = meta["delta"]
    norm = payload.get("obs_norm")
    return SubgoalModel(
        cfg=SubgoalConfig(**meta["subgoals"]),
        obs_shape=tuple(int(d) for d in meta["obs_shape"]),
        params=payload["classifier"],
        svdd_cfg=svdd_cfg,
        svdd=svdd,
        delta=None if delta is None else float(delta),
        obs_mean=None if norm is None else np.asarray(norm["mean"], np.float32),
        obs_std=None if norm is None else np.asarray(norm["std"], np.float32),
        obs=_obs_of(meta.get("obs")),
    )


def _obs_of(obs: Any) -> dict | None:
    """model.json's ``obs`` (None where a model saved before it has none); a ValueError unless it names a type."""
    if obs is None:
        return None
    if not isinstance(obs, dict) or obs.get("type") not in ("state", "pixels"):
        raise ValueError(f"obs must be an object with type 'state' or 'pixels', got {obs!r}")
    return dict(obs)


def _shapes(tree: Any) -> list[tuple[str, tuple[int, ...]]]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(path), tuple(jnp.shape(leaf))) for path, leaf in leaves]


def _check_shapes(model: SubgoalModel, blob_path: Path) -> None:
    """The parameters' tree and shapes are those of the networks the configs describe (nothing is run)."""
    obs = jax.ShapeDtypeStruct((1, *model.obs_shape), jnp.float32)
    key = jax.random.PRNGKey(0)
    want = {"classifier": jax.eval_shape(make_network(model.cfg, model.obs_shape).init, key, obs)}
    got = {"classifier": model.params}
    if model.svdd is not None:
        svdd_params = jax.eval_shape(svdd_network(model.svdd_cfg, model.obs_shape).init, key, obs)
        center = jax.ShapeDtypeStruct((model.svdd_cfg.rep_dim,), jnp.float32)
        stats = jax.ShapeDtypeStruct(model.obs_shape, jnp.float32)
        want["svdd"] = SVDDModel(params=svdd_params, center=center, mean=stats, std=stats)
        got["svdd"] = model.svdd
    if model.cfg.standardize and model.obs_mean is None and not is_image(model.obs_shape, model.cfg.network):
        raise InputFileError(blob_path, "model.json says standardize, yet the file holds no obs_norm statistics")
    if model.obs_mean is not None:
        stats = jax.ShapeDtypeStruct(model.obs_shape, jnp.float32)
        want["obs_norm"], got["obs_norm"] = (stats, stats), (model.obs_mean, model.obs_std)
    for name in want:
        if _shapes(got[name]) != _shapes(want[name]):
            raise InputFileError(blob_path, f"the {name} parameters do not match the network model.json describes")
