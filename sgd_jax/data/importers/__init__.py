"""Importers: trajectory sets from other layouts, converted to the one format (:mod:`sgd_jax.data.format`).

- :mod:`~sgd_jax.data.importers.authors`: the paper's public code, one states-only ``.npy`` per trajectory.
- :mod:`~sgd_jax.data.importers.minari` / :mod:`~sgd_jax.data.importers.minari_export`: Minari datasets (the
  offline-RL format, D4RL's successor) in, and sets out as Minari datasets; needs the optional ``minari`` package
  (``pip install -e ".[minari]"``), imported only when these functions run.
"""

from sgd_jax.data.importers.authors import import_state_folder
from sgd_jax.data.importers.minari import import_minari
from sgd_jax.data.importers.minari_export import export_minari

__all__ = ["export_minari", "import_minari", "import_state_folder"]
