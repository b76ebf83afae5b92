"""The paper's sub-goal maps (``fig:visualization``, printed Fig. 7): states on the x-y plane coloured by sub-goal."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from sgd_jax.core.atomic import atomic_write

__all__ = ["plot_subgoal_panels", "plot_subgoals"]


def _pyplot() -> Any:
    # matplotlib is imported here, not at the top: it keeps start-up (and every import of sgd_jax.subgoals) cheap.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _scatter(ax: Any, plt: Any, xy: np.ndarray, lab: np.ndarray, n_goals: int, title: str) -> Any:
    """States ``xy`` ``[S, 2]`` coloured by sub-goal ``lab`` ``[S]`` (one colour per sub-goal, turbo)."""
    cmap = plt.get_cmap("turbo", n_goals)
    sc = ax.scatter(xy[:, 0], xy[:, 1], c=lab, cmap=cmap, vmin=-0.5, vmax=n_goals - 0.5, s=3, linewidths=0)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x")
    ax.set_aspect("equal", adjustable="box")
    return sc


def _save(fig: Any, plt: Any, path: Path) -> None:
    def write(f: Any) -> None:
        fig.savefig(f, format="png", dpi=120)

    try:
        atomic_write(path, write)
    finally:
        plt.close(fig)


def plot_subgoals(
    path: Path, xy: np.ndarray, labels: np.ndarray, pred: np.ndarray, n_goals: int, title: str = ""
) -> None:
    """The paper's ``fig:visualization`` (printed Fig. 7): states on the x-y plane coloured by sub-goal; DTW labels
    left, argmax pi_phi right.

    Args:
      xy: ``[S, 2]``; labels, pred: ``[S]`` (the set's states, concatenated).
    """
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharex=True, sharey=True, layout="constrained")
    for ax, lab, name in ((axes[0], labels, "sub-goal labels (DTW)"), (axes[1], pred, "argmax pi_phi(g|s)")):
        sc = _scatter(ax, plt, xy, lab, n_goals, name)
    axes[0].set_ylabel("y")
    fig.colorbar(sc, ax=axes, label="sub-goal", ticks=range(n_goals))
    if title:
        fig.suptitle(title)
    _save(fig, plt, path)


def plot_subgoal_panels(path: Path, panels: list[dict[str, Any]], title: str = "") -> None:
    """``fig:visualization`` over several sets: a panel per set, its states on the x-y plane coloured by sub-goal.

    Args:
      panels: each ``{"xy": [S, 2] or None, "pred": [S], "n_goals": int, "title": str}`` (``pred``: e.g. argmax
        pi_phi); a panel without ``xy`` is left blank with a note.
    """
    plt = _pyplot()
    n = max(len(panels), 1)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.8), squeeze=False, layout="constrained")
    for ax, panel in zip(axes[0], panels, strict=False):
        if panel.get("xy") is None:
            ax.set_title(panel.get("title", ""), fontsize=9)
            ax.text(0.5, 0.5, "no 'xy' field in the set", ha="center", va="center", transform=ax.transAxes)
            continue
        sc = _scatter(ax, plt, np.asarray(panel["xy"]), np.asarray(panel["pred"]), panel["n_goals"], panel["title"])
        ax.set_ylabel("y")
        fig.colorbar(sc, ax=ax, label="sub-goal", ticks=range(panel["n_goals"]), shrink=0.8)
    if title:
        fig.suptitle(title, fontsize=10)
    _save(fig, plt, path)
