"""Trajectory sets: the one on-disk format, validation, disk I/O, padding, importers and synthetic sets.

The format is described in :mod:`sgd_jax.data.format`. Modules, from the bottom up:

- ``format``: the spec, its constants, :class:`TrajectoryFormatError`;
- ``checks``: the checks a set is made of (lengths, JSON objects, fields, obs_spec, the NaN/inf scan);
- ``trajectory_set``: :class:`TrajectorySet`, :func:`validate`, :func:`summary`;
- ``padding``: :func:`padded`, :class:`PaddedBatch`;
- ``io``: :func:`load`, :func:`save`;
- ``importers``: :func:`import_state_folder` (the authors' one-.npy-per-trajectory layout);
- ``synthetic``: sets with known sub-goals (import it as ``from sgd_jax.data import synthetic``);
- ``observations``: the learners' observations made from the stored ones on the device, batch by batch (ball_maze's
  pixel frames from its states, ``--obs pixels``; import it as ``from sgd_jax.data import observations``).

The CLI is :mod:`sgd_jax.cli.trajectories` (``python -m sgd_jax.trajectories``). Its code uses NumPy only (no JAX),
but for ``observations``, which this package does not import.
"""

from sgd_jax.data.conventions import fingerprint, has_final_row
from sgd_jax.data.format import (
    DTYPES,
    FORMAT,
    LENGTHS_FILE,
    META_FILE,
    REQUIRED_FIELDS,
    VERSION,
    TrajectoryFormatError,
)
from sgd_jax.data.importers import import_state_folder
from sgd_jax.data.io import load, save
from sgd_jax.data.padding import PaddedBatch, padded
from sgd_jax.data.trajectory_set import TrajectorySet, summary, validate

__all__ = [
    "DTYPES",
    "FORMAT",
    "LENGTHS_FILE",
    "META_FILE",
    "REQUIRED_FIELDS",
    "VERSION",
    "PaddedBatch",
    "TrajectoryFormatError",
    "TrajectorySet",
    "fingerprint",
    "has_final_row",
    "import_state_folder",
    "load",
    "padded",
    "save",
    "summary",
    "validate",
]
