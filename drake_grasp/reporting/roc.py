"""ROC analysis of a score predicting a binary label: the area under the curve and the curve.

The ROC AUC is the Mann-Whitney statistic: the probability that a random positive scores higher
than a random negative, ties counted one half. Pairs with a NaN score are left out; labels are
boolean or 0/1 (an unsimulated pair's NaN outcome is refused). The stability plots
(``drake_grasp.reporting.stability_plots``) use it to rate quality metrics as predictors. The
AUC and its interval are measurements, in ``drake_grasp.evaluation.statistics``; the curve,
which only the plots draw, is here.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from drake_grasp.evaluation.statistics import roc_auc, scores_and_labels

__all__ = ["roc_auc", "roc_curve"]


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
    s, p = scores_and_labels(scores, positive)
    n_pos, n_neg = int(p.sum()), int((~p).sum())
    if n_pos == 0 or n_neg == 0:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(-s, kind="stable")
    s, p = s[order], p[order]
    ends = np.flatnonzero(np.append(s[1:] != s[:-1], True))  # last index of each tie group
    tps = np.cumsum(p)[ends]
    fps = ends + 1 - tps
    return np.concatenate([[0.0], fps / n_neg]), np.concatenate([[0.0], tps / n_pos])
