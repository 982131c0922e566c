"""Uncertainty of the evaluation's numbers: Wilson intervals of rates, ROC AUC with its interval.

Every rate of the evaluation (FCE, GCR, GSR, TG, the agreement of a label with the lift) is a
count of passes out of independent trials, so its 95 % interval is the Wilson score interval
(Wilson 1927): unlike the normal approximation it stays inside [0, 1] and keeps close to its
nominal coverage down to a handful of trials, which is where a report's per-object cells live.

The ROC AUC of a score predicting a binary outcome is the Mann-Whitney statistic; its interval is
Hanley & McNeil's (1982): the standard error from the AUC and the two class sizes, through their
exponential approximations Q1 = A / (2 - A) and Q2 = 2 A^2 / (1 + A), clipped to [0, 1]. It needs
no resampling (so the report is deterministic); at A = 0.5 its variance is exactly the
Mann-Whitney null variance (m + n + 1) / (12 m n).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.stats import norm, rankdata

__all__ = ["CONFIDENCE", "auc_interval", "roc_auc", "scores_and_labels", "wilson_interval"]

CONFIDENCE = 0.95


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    return float(norm.ppf(0.5 + confidence / 2.0))


def wilson_interval(
    count: int, total: int, *, confidence: float = CONFIDENCE
) -> tuple[float, float] | None:
    """The Wilson score interval of ``count`` passes in ``total`` trials.

    Returns:
        (low, high) in [0, 1]; None when ``total`` is 0 (nothing to estimate).

    Raises:
        ValueError: a count outside [0, total].
    """
    if not 0 <= count <= total:
        raise ValueError(f"count {count} of total {total} is not a rate")
    if total == 0:
        return None
    z = _z(confidence)
    p = count / total
    denominator = 1.0 + z * z / total
    centre = (p + z * z / (2 * total)) / denominator
    half = z * np.sqrt(p * (1.0 - p) / total + z * z / (4 * total * total)) / denominator
    # At p = 0 (p = 1) the bound is exactly 0 (1); say so instead of leaving round-off.
    low = 0.0 if count == 0 else max(0.0, float(centre - half))
    high = 1.0 if count == total else min(1.0, float(centre + half))
    return low, high


def scores_and_labels(scores: Any, positive: Any) -> tuple[np.ndarray, np.ndarray]:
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
    s, p = scores_and_labels(scores, positive)
    n_pos, n_neg = int(p.sum()), int((~p).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(s)  # average ranks of ties
    return float((ranks[p].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def auc_interval(
    auc: float, n_positive: int, n_negative: int, *, confidence: float = CONFIDENCE
) -> tuple[float, float] | None:
    """Hanley & McNeil's interval of an ROC AUC from ``n_positive`` and ``n_negative`` cases.

    Returns:
        (low, high) in [0, 1]; None when the AUC is undefined (NaN, or a class is empty).
    """
    if n_positive <= 0 or n_negative <= 0 or not np.isfinite(auc):
        return None
    a = float(auc)
    # At a perfect separation (A = 0 or 1) the variance is 0 and the interval would have no
    # width however few the cases; the variance is then taken half a comparison inside the
    # bound, so the interval shrinks with the counts instead.
    edge = 0.5 / (n_positive * n_negative)
    v = min(max(a, edge), 1.0 - edge)
    q1, q2 = v / (2.0 - v), 2.0 * v * v / (1.0 + v)
    variance = (
        v * (1.0 - v) + (n_positive - 1) * (q1 - v * v) + (n_negative - 1) * (q2 - v * v)
    ) / (n_positive * n_negative)
    half = _z(confidence) * float(np.sqrt(max(variance, 0.0)))
    return max(0.0, a - half), min(1.0, a + half)
