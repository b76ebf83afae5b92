"""Scoring discovered sub-goals (host side, NumPy / SciPy; SciPy comes with jax).

:func:`score_subgoals` is what a run writes to ``scores.json``: the monotonicity of the classifier's argmax (and of
the DTW labels, monotone by construction: a check) along the trajectories, and where the set has a true sub-goal
field (``ring``, ``region``) NMI, best-match accuracy and purity of the DTW labels and of the classifier against it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["best_match_accuracy", "monotonicity", "nmi", "purity", "score_subgoals"]


def _contingency(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    _, p = np.unique(pred, return_inverse=True)
    _, t = np.unique(truth, return_inverse=True)
    table = np.zeros((p.max() + 1, t.max() + 1), np.float64)
    np.add.at(table, (p, t), 1.0)
    return table


def nmi(pred: np.ndarray, truth: np.ndarray) -> float:
    """Normalised mutual information ``2 I(P; T) / (H(P) + H(T))`` of two labellings ``[S]`` (1 if both constant)."""
    table = _contingency(np.ravel(pred), np.ravel(truth))
    joint = table / table.sum()
    pp, pt = joint.sum(1), joint.sum(0)
    nz = joint > 0
    mi = float(np.sum(joint[nz] * np.log(joint[nz] / np.outer(pp, pt)[nz])))
    h = float(-np.sum(pp * np.log(pp)) - np.sum(pt * np.log(pt)))
    return 1.0 if h == 0.0 else max(0.0, 2.0 * mi / h)


def best_match_accuracy(pred: np.ndarray, truth: np.ndarray) -> float:
    """Accuracy under the best one-to-one map of predicted to true labels (Hungarian, ``scipy.optimize``)."""
    from scipy.optimize import linear_sum_assignment  # (deferred: keeps importing the package cheap)

    table = _contingency(np.ravel(pred), np.ravel(truth))
    rows, cols = linear_sum_assignment(-table)
    return float(table[rows, cols].sum() / table.sum())


def purity(pred: np.ndarray, truth: np.ndarray) -> float:
    """Accuracy when each predicted label maps to its majority true label (many-to-one; for n_g > #true)."""
    table = _contingency(np.ravel(pred), np.ravel(truth))
    return float(table.max(axis=1).sum() / table.sum())


def monotonicity(pred: np.ndarray, mask: np.ndarray) -> dict[str, float]:
    """How monotone per-step sub-goals ``pred`` ``[N, T]`` are along each trajectory (real steps ``mask``).

    Returns ``nondecreasing``: the fraction of consecutive real steps with ``pred[t+1] >= pred[t]``, pooled;
    ``spearman``: the mean over trajectories of the Spearman rank correlation of ``pred`` with time (trajectories
    with constant ``pred`` are left out; ``spearman_defined`` counts the others).
    """
    from scipy.stats import spearmanr  # (deferred: keeps importing the package cheap)

    pred, mask = np.asarray(pred), np.asarray(mask, bool)
    pairs = mask[:, 1:] & mask[:, :-1]
    steps = int(pairs.sum())
    up = float(((pred[:, 1:] >= pred[:, :-1]) & pairs).sum() / steps) if steps else float("nan")
    rhos = []
    for row, m in zip(pred, mask, strict=True):
        p = row[m]
        if p.size > 1 and np.ptp(p) > 0:
            rhos.append(float(spearmanr(np.arange(p.size), p).statistic))
    return {
        "nondecreasing": up,
        "spearman": float(np.mean(rhos)) if rhos else float("nan"),
        "spearman_defined": len(rhos),
    }


def score_subgoals(
    labels: np.ndarray, pred: np.ndarray, mask: np.ndarray, truth: np.ndarray | None = None
) -> dict[str, Any]:
    """Scores of a run: monotonicity of the classifier's argmax and of the DTW labels; against ``truth`` if given.

    Args:
      labels: DTW labels ``[N, T]``. pred: argmax pi_phi ``[N, T]``. mask: bool ``[N, T]``. truth: true sub-goal
        (e.g. ball_maze's ring) ``[N, T]`` or None.
    """
    out: dict[str, Any] = {
        "classifier_monotonicity": monotonicity(pred, mask),
        "labels_monotonicity": monotonicity(labels, mask),
    }
    if truth is not None:
        for name, lab in (("labels", labels), ("classifier", pred)):
            a, b = np.asarray(lab)[mask], np.asarray(truth)[mask]
            out[f"{name}_vs_truth"] = {
                "nmi": nmi(a, b),
                "best_match_accuracy": best_match_accuracy(a, b),
                "purity": purity(a, b),
                "identity_accuracy": float(np.mean(a == b)),
            }
    return out
