"""Plots of counts: force-closure passing fraction per category, label against lift outcome.

Each ``plot_*`` function writes one PNG and returns the numbers it shows; every rate carries its
95 % Wilson interval (error bars, or "[low, high]" in the text).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from drake_grasp.evaluation.statistics import wilson_interval
from drake_grasp.reporting.plot_helpers import (
    GOOD,
    message,
    new_figure,
    outcomes,
    rate_label,
    save_figure,
)
from drake_grasp.reporting.records import CategoryCounts, PairRecords
from drake_grasp.reporting.stability_numbers import ConfusionCounts

__all__ = ["plot_category_passing", "plot_confusion_matrix"]


def plot_category_passing(
    counts: Sequence[CategoryCounts], path: str | Path, *, note: str = ""
) -> dict[str, float]:
    """Writes the force-closure passing fraction of each category, as sorted horizontal bars.

    Each bar is annotated "passing/labelled (percent)"; a category with nothing labelled has no
    bar and says so. The pooled fraction over all categories is a dashed line.

    Args:
        counts: one CategoryCounts per category (may be empty: the picture says so).
        path: the PNG to write.
        note: a line under the title (e.g. that the counts are of a file's kept pairs only).

    Returns:
        category -> passing fraction (NaN when nothing was labelled).

    Raises:
        ValueError: ``counts`` holds something else than CategoryCounts or a category twice.
    """
    counts = list(counts)
    for c in counts:
        if not isinstance(c, CategoryCounts):
            raise ValueError(f"counts must hold CategoryCounts, got {type(c).__name__}")
    names = [c.category for c in counts]
    if len(set(names)) != len(names):
        twice = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"counts holds categories {twice} more than once; merge them first")
    fractions = {c.category: c.fraction for c in counts}
    ordered = sorted(counts, key=lambda c: (math.isnan(c.fraction), -np.nan_to_num(c.fraction)))
    labelled = sum(c.labelled for c in counts)
    passing = sum(c.passing for c in counts)
    pooled = passing / labelled if labelled else float("nan")

    fig = new_figure(8.0, 1.6 + 0.38 * max(len(counts), 3))
    ax = fig.subplots()
    title = (
        f"Force-closure passing fraction per category\n{len(counts)} categories, "
        f"{sum(c.objects for c in counts)} objects, {rate_label(passing, labelled)} of the "
        "pairs overall"
    )
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=10)
    if not counts:
        message(ax, "no categories")
    else:
        y = np.arange(len(ordered))[::-1]
        percent = np.array([100 * np.nan_to_num(c.fraction) for c in ordered])
        intervals = [wilson_interval(c.passing, c.labelled) or (0.0, 0.0) for c in ordered]
        low = np.array([100 * lo for lo, _ in intervals])
        high = np.array([100 * hi for _, hi in intervals])
        error = np.stack([percent - low, high - percent], axis=1)
        ax.barh(y, percent, color=GOOD, alpha=0.8, height=0.7)
        ax.errorbar(percent, y, xerr=np.clip(error.T, 0, None), fmt="none", ecolor="black", lw=1)
        # Room right of the bars and their error bars for the labels.
        right = max(float(high.max()), 1.0) * 1.8
        for yi, c, p in zip(y, ordered, high, strict=True):
            text = rate_label(c.passing, c.labelled) if c.labelled else "none labelled"
            ax.text(p + 0.01 * right, yi, text, va="center", fontsize=8)
        if math.isfinite(pooled):
            ax.axvline(
                100 * pooled,
                color="black",
                ls="--",
                lw=1,
                label=f"all categories: {100 * pooled:.1f} %",
            )
            ax.legend(loc="lower right", fontsize=8)
        ax.set_yticks(y, [f"{c.category} ({c.objects})" for c in ordered])
        ax.set_xlim(0, min(right, 100 * 1.8))
        ax.set_xlabel("labelled candidate pairs passing force closure (%), 95 % Wilson bars")
        ax.set_ylabel("category (objects)")
        ax.grid(axis="x", alpha=0.3)
    save_figure(fig, path)
    return fractions


def plot_confusion_matrix(records: PairRecords, path: str | Path) -> ConfusionCounts:
    """Writes force-closure label (rows) against lift outcome (columns) over simulated pairs.

    Each cell shows its count and its percentage of the row; the colour is the row percentage.
    The top row's "held" percentage is the GSR of force-closure pairs, the gap to 100 % being
    the thesis' "gap between FCE and GSR".

    Args:
        records: the labelled pairs (only simulated ones are counted).
        path: the PNG to write.

    Returns:
        The four counts (see ConfusionCounts for which is which).
    """
    success, failure = outcomes(records)
    stable = np.asarray(records.fc_stable, dtype=bool)
    result = ConfusionCounts(
        tp=int((stable & success).sum()),
        fp=int((stable & failure).sum()),
        fn=int((~stable & success).sum()),
        tn=int((~stable & failure).sum()),
    )
    table = np.array([[result.tp, result.fp], [result.fn, result.tn]], dtype=float)
    rows = table.sum(axis=1, keepdims=True)
    share = np.divide(table, rows, out=np.zeros_like(table), where=rows > 0)

    fig = new_figure(6.6, 5.2)
    ax = fig.subplots()
    ax.set_title(
        f"Force closure vs lift simulation: {result.n} simulated pairs\n"
        f"agreement {rate_label(result.tp + result.tn, result.n)}\nforce-closure pairs that held "
        f"{rate_label(result.tp, result.tp + result.fp)} (95 % Wilson)",
        fontsize=10,
    )
    if result.n == 0:
        message(ax, "no simulated pairs")
    else:
        image = ax.imshow(share, cmap="Blues", vmin=0.0, vmax=1.0)
        for i in range(2):
            for j in range(2):
                text = f"{int(table[i, j])}\n" + (
                    f"{100 * share[i, j]:.1f} % of row" if rows[i, 0] else "empty row"
                )
                ax.text(
                    j,
                    i,
                    text,
                    ha="center",
                    va="center",
                    fontsize=12,
                    color="white" if share[i, j] > 0.6 else "black",
                )
        ax.set_xticks([0, 1], ["held", "failed"])
        ax.set_yticks(
            [0, 1], [f"stable\n(n={int(rows[0, 0])})", f"not stable\n(n={int(rows[1, 0])})"]
        )
        ax.set_xlabel("lift simulation outcome")
        ax.set_ylabel("force-closure label")
        fig.colorbar(image, ax=ax, label="fraction of the row", shrink=0.8)
    save_figure(fig, path)
    return result
