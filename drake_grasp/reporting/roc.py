"""ROC analysis of a score predicting a binary label: the area under the curve and the curve.

The ROC AUC is the Mann-Whitney statistic: the probability that a random positive scores higher
than a random negative, ties counted one half. Pairs with a NaN score are left out; labels are
boolean or 0/1 (an unsimulated pair's NaN outcome is refused). The stability plots
(``drake_grasp.reporting.stability_plots``) use it to rate quality metrics as predictors.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import rankdata

__all__ = ["roc_auc", "roc_curve"]


def _scores_and_labels(scores: Any, positive: Any) -> tuple[np.ndarray, np.ndarray]:
    """Validated 1-D scores and boolean labels, pairs with a NaN score dropped."""
    s = np.asarray(scores, dtype=float)
    if s.ndim != 1:
        raise ValueError(f"scores must be one-dimensional, got shape {s.shape}")
    p = np.asarray(positive)
    if p.shape != s.shape:
        raise ValueError(
            f"positive has shape {p.shape} but scores has {s.shape}; pass one label per score"
        )
    if p.dtype != bool:
        if p.size and not np.all(np.isin(p, (0, 1))):
            raise ValueError(
                "positive must be boolean or 0/1 (mask out pairs that were not simulated, whose "
                "sim_success is NaN, before passing it)"
            )
        p = p.astype(bool)
    keep = ~np.isnan(s)
    return s[keep], p[keep]


def roc_auc(scores: Any, positive: Any) -> float:
    """Returns the area under the ROC curve of ``scores`` predicting ``positive``.

    The Mann-Whitney statistic: P(score of a random positive > score of a random negative), ties
    counted one half, from average ranks in O(N log N).

    Args:
        scores: (N,) predictor values, higher meaning "more likely positive"; pairs with a NaN
            score are left out.
        positive: (N,) bool (or 0/1) labels.

    Returns:
        The AUC in [0, 1]; NaN when either class is empty.

    Raises:
        ValueError: ``scores`` not 1-D, ``positive`` of another shape or not boolean.
    """
    s, p = _scores_and_labels(scores, positive)
    n_pos, n_neg = int(p.sum()), int((~p).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(s)  # average ranks of ties
    return float((ranks[p].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def roc_curve(scores: Any, positive: Any) -> tuple[np.ndarray, np.ndarray]:
    """Returns the ROC curve of ``scores`` predicting ``positive``.

    One point per distinct score (thresholds from high to low) plus (0, 0): a group of tied
    scores is one diagonal step, so the trapezoidal area under the curve equals :func:`roc_auc`.

    Args:
        scores: (N,) predictor values; pairs with a NaN score are left out.
        positive: (N,) bool (or 0/1) labels.

    Returns:
        (fpr, tpr): (K + 1,) false and true positive rates, from (0, 0) to (1, 1); two empty
        arrays when either class is empty.

    Raises:
        ValueError: as :func:`roc_auc`.
    """
    s, p = _scores_and_labels(scores, positive)
    n_pos, n_neg = int(p.sum()), int((~p).sum())
    if n_pos == 0 or n_neg == 0:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(-s, kind="stable")
    s, p = s[order], p[order]
    ends = np.flatnonzero(np.append(s[1:] != s[:-1], True))  # last index of each tie group
    tps = np.cumsum(p)[ends]
    fps = ends + 1 - tps
    return np.concatenate([[0.0], fps / n_neg]), np.concatenate([[0.0], tps / n_pos])
