"""Shared pieces of the report's plots: figures, colours, empty-panel messages, number labels.

Every rate label carries its 95 % Wilson interval and every AUC label its 95 % Hanley-McNeil
interval (``drake_grasp.evaluation.statistics``). Figures are ``matplotlib.figure.Figure``
objects rendered by Agg; pyplot's global figure registry is never touched.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from drake_grasp.evaluation.statistics import auc_interval, wilson_interval
from drake_grasp.files import atomic_output
from drake_grasp.reporting.records import PairRecords

DPI = 130
# Colour-blind-safe pair: blue for "holds / passes", orange for "fails".
GOOD, BAD = "#1f77b4", "#ff7f0e"
MESSAGE_COLOR = "0.35"


def median_of(x: np.ndarray) -> float:
    """The median of ``x``; NaN when empty."""
    return float(np.median(x)) if x.size else float("nan")


def fmt(value: float, spec: str = ".3f") -> str:
    """``value`` formatted with ``spec``; "n/a" when not finite."""
    return "n/a" if not math.isfinite(value) else format(value, spec)


def percent_text(fraction: float) -> str:
    """A fraction as "41.0 %"; "n/a" when not finite."""
    return "n/a" if not math.isfinite(fraction) else f"{100 * fraction:.1f} %"


def rate_label(count: int, total: int) -> str:
    """ "41.0 % (41/100) [31.9, 50.8]", the 95 % Wilson interval; "n/a" when total is 0."""
    interval = wilson_interval(count, total)
    if interval is None:
        return "n/a"
    low, high = interval
    return f"{100 * count / total:.1f} % ({count}/{total}) [{100 * low:.1f}, {100 * high:.1f}]"


def auc_label(auc: float, n_positive: int, n_negative: int) -> str:
    """ "0.540 [0.470, 0.610]" (Hanley-McNeil 95 %), "n/a" when undefined."""
    interval = auc_interval(auc, n_positive, n_negative)
    if interval is None:
        return "n/a"
    return f"{auc:.3f} [{interval[0]:.3f}, {interval[1]:.3f}]"


def new_figure(width: float, height: float) -> Figure:
    """A figure of ``width`` x ``height`` inches with a constrained layout."""
    return Figure(figsize=(width, height), layout="constrained")


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Writes ``fig`` to ``path`` atomically (temporary file, then rename); returns the path."""
    path = Path(path)
    with atomic_output(path) as temporary:
        fig.savefig(temporary, dpi=DPI, facecolor="white")
    return path


def message(ax: Axes, text: str) -> None:
    """Writes ``text`` in the middle of an empty panel."""
    ax.text(
        0.5,
        0.5,
        text,
        transform=ax.transAxes,
        ha="center",
        va="center",
        wrap=True,
        fontsize=12,
        color=MESSAGE_COLOR,
        bbox={"boxstyle": "round", "facecolor": "0.95", "edgecolor": "0.7"},
    )
    ax.set_xticks([])
    ax.set_yticks([])


def outcomes(records: PairRecords) -> tuple[np.ndarray, np.ndarray]:
    """(success, failure) masks over the simulated pairs."""
    sim = np.asarray(records.sim_success, dtype=float)
    simulated = np.isfinite(sim)
    return simulated & (sim >= 0.5), simulated & (sim < 0.5)
