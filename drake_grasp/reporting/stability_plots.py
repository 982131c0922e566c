"""Stability plots of a labelled data set: how well force closure and the quality metrics predict
what happens when a pair is lifted.

Each ``plot_*`` function writes one PNG and returns the numbers it shows:

* :func:`plot_quality_distributions`: thesis Fig. 4.4, the distribution of a quality metric
  (Q(G) by default) for pairs that held in the lift simulation and pairs that did not, beside
  the same split by the force-closure label, with the separation measured by the ROC AUC.
* :func:`plot_roc_curves`: ROC curves of the quality metrics as predictors of simulated success
  (or of the force-closure label).
* :func:`plot_residual_distributions`: the SOCP residuals of passing and failing pairs against
  the threshold, and of simulated successes and failures.
* :func:`plot_category_passing`: the force-closure passing fraction of each object category.
* :func:`plot_confusion_matrix`: force-closure label against simulated outcome, the thesis'
  "gap between FCE and GSR".

:func:`write_stability_plots` writes all of them into one folder under fixed names. Degenerate
input (no simulated pairs, one class only, no categories) still gives a picture that says what is
missing, and NaN (``None`` in :meth:`StabilityPlots.to_dict`) for the numbers it cannot have.

Every rate drawn carries its 95 % Wilson interval (error bars, or "[low, high]" in the text) and
every ROC AUC its 95 % Hanley-McNeil interval with the class sizes behind it
(``drake_grasp.evaluation.statistics``).

The ROC AUC (Mann-Whitney) is computed in ``drake_grasp.evaluation.statistics``; the returned
numbers are the dataclasses of ``drake_grasp.reporting.stability_numbers``. Figures are
``matplotlib.figure.Figure`` objects rendered by Agg; pyplot's global figure registry is never
touched.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from drake_grasp.evaluation.statistics import auc_interval, wilson_interval
from drake_grasp.files import atomic_output
from drake_grasp.reporting.records import CategoryCounts, PairRecords
from drake_grasp.reporting.roc import roc_auc, roc_curve
from drake_grasp.reporting.stability_numbers import (
    ConfusionCounts,
    QualitySeparation,
    ResidualSummary,
    StabilityPlots,
)

__all__ = [
    "DEFAULT_PREDICTORS",
    "FILE_NAMES",
    "plot_category_passing",
    "plot_confusion_matrix",
    "plot_quality_distributions",
    "plot_residual_distributions",
    "plot_roc_curves",
    "write_stability_plots",
]

DEFAULT_PREDICTORS = ("q_volume", "robust_margin", "ferrari_canny", "min_singular")
"""Quality metrics compared as predictors of simulated success (records.QUALITY_NAMES)."""

FILE_NAMES = {
    "roc": "roc.png",
    "roc_force_closure": "roc_force_closure.png",
    "roc_given_stable": "roc_given_stable.png",
    "residuals": "residuals.png",
    "category_passing": "category_passing.png",
    "confusion": "confusion.png",
}
"""Fixed file names of :func:`write_stability_plots`; quality plots are quality_<name>.png."""

DPI = 130
RESIDUAL_FLOOR = 1e-16
"""Residuals below this (N) are drawn at it on the log axis (solver round-off, and exact zeros)."""

# Colour-blind-safe pair: blue for "holds / passes", orange for "fails".
_GOOD, _BAD = "#1f77b4", "#ff7f0e"
_MESSAGE_COLOR = "0.35"

# name -> (label, unit in legends, unit on the axis), units as in drake_grasp.stability.
_QUALITY_AXES = {
    "q_volume": (r"$Q(G)=\sqrt{\det(G G^\top)}$", "m³", "m³"),
    "min_singular": (r"$\sigma_{\min}(G)$", "", "force rows N/N, moment rows m"),
    "ferrari_canny": (r"Ferrari–Canny $\epsilon$", "", "N per N of normal force, moments at 1 m"),
    "robust_margin": (r"robust margin $\rho^*$", "N", "N; N·m for moment directions"),
}


# ---------------------------------------------------------------------------------------------
# Helpers


def _median(x: np.ndarray) -> float:
    return float(np.median(x)) if x.size else float("nan")


def _fmt(value: float, spec: str = ".3f") -> str:
    return "n/a" if not math.isfinite(value) else format(value, spec)


def _percent(fraction: float) -> str:
    return "n/a" if not math.isfinite(fraction) else f"{100 * fraction:.1f} %"


def _rate(count: int, total: int) -> str:
    """ "41.0 % (41/100) [31.9, 50.8]", the 95 % Wilson interval; "n/a" when total is 0."""
    interval = wilson_interval(count, total)
    if interval is None:
        return "n/a"
    low, high = interval
    return f"{100 * count / total:.1f} % ({count}/{total}) [{100 * low:.1f}, {100 * high:.1f}]"


def _auc(auc: float, n_positive: int, n_negative: int) -> str:
    """ "0.540 [0.470, 0.610]" (Hanley-McNeil 95 %), "n/a" when undefined."""
    interval = auc_interval(auc, n_positive, n_negative)
    if interval is None:
        return "n/a"
    return f"{auc:.3f} [{interval[0]:.3f}, {interval[1]:.3f}]"


def _new_figure(width: float, height: float) -> Figure:
    return Figure(figsize=(width, height), layout="constrained")


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    with atomic_output(path) as temporary:
        fig.savefig(temporary, dpi=DPI, facecolor="white")
    return path


def _message(ax: Axes, text: str) -> None:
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
        color=_MESSAGE_COLOR,
        bbox={"boxstyle": "round", "facecolor": "0.95", "edgecolor": "0.7"},
    )
    ax.set_xticks([])
    ax.set_yticks([])


def _quality(records: PairRecords, name: str, argument: str = "quality") -> np.ndarray:
    if name not in records.qualities:
        raise ValueError(
            f"{argument}: {name!r} is not in the records, which hold "
            f"{sorted(records.qualities)}; choose one of those"
        )
    return np.asarray(records.qualities[name], dtype=float)


def _outcomes(records: PairRecords) -> tuple[np.ndarray, np.ndarray]:
    """(success, failure) masks over the simulated pairs."""
    sim = np.asarray(records.sim_success, dtype=float)
    simulated = np.isfinite(sim)
    return simulated & (sim >= 0.5), simulated & (sim < 0.5)


def _bins(values: np.ndarray, count: int) -> tuple[np.ndarray, bool]:
    """Common histogram bins and whether the axis is logarithmic.

    Logarithmic when the values are non-negative and span more than two decades above the
    0.5th percentile of the positive ones; the axis then starts at that percentile, and smaller
    values (zeros, round-off) are drawn in the first bin (see :func:`_histogram`).
    """
    finite = values[np.isfinite(values)]
    positive = finite[finite > 0]
    if positive.size and finite.min() >= 0:
        low = float(np.percentile(positive, 0.5))
        if positive.max() > 100 * low:
            return np.geomspace(low, float(positive.max()), count + 1), True
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if hi <= lo:
        lo, hi = lo - 0.5, hi + 0.5
    return np.linspace(lo, hi, count + 1), False


def _histogram(
    ax: Axes, x: np.ndarray, bins: np.ndarray, log: bool, *, label: str, color: str, unit: str
) -> None:
    """One group's histogram as a fraction of its pairs per bin, with its median dashed.

    On a log axis, values below the first edge are drawn in the first bin and counted in the
    legend.
    """
    if not x.size:
        return
    median = _median(x)
    text = f"{label} (n={x.size}, median {_fmt(median, '.3g')}{' ' + unit if unit else ''})"
    low = x < bins[0]
    if log and low.any():
        zeros = int((x == 0).sum())
        text += (
            f"\n  {int(low.sum())} below {bins[0]:.2g}"
            + (f" ({zeros} zero{'s' if zeros > 1 else ''})" if zeros else "")
            + " drawn in the first bin"
        )
        x = np.maximum(x, bins[0])
    weights = np.full(x.size, 1.0 / x.size)
    ax.hist(x, bins=bins, weights=weights, histtype="stepfilled", alpha=0.3, color=color)
    ax.hist(x, bins=bins, weights=weights, histtype="step", lw=1.6, color=color, label=text)
    if median >= bins[0] or not log:
        ax.axvline(median, color=color, ls="--", lw=1.2)


# ---------------------------------------------------------------------------------------------
# Plots


def plot_quality_distributions(
    records: PairRecords, path: str | Path, quality: str = "q_volume", *, bins: int = 40
) -> QualitySeparation:
    """Writes thesis Fig. 4.4: a quality metric for simulated successes vs failures.

    Left panel: simulated pairs that held vs failed (or a note when there are none); middle
    panel: the same among the simulated pairs that pass force closure; right panel: the metric
    for pairs passing vs failing force closure. Histograms show the
    fraction of each group's pairs per bin (the groups are of very different sizes), on common
    bins; the x axis is logarithmic when the values span more than two decades. Pairs whose
    value is NaN are left out.

    Args:
        records: the labelled pairs.
        path: the PNG to write.
        quality: a key of ``records.qualities`` (e.g. "q_volume", "robust_margin").
        bins: histogram bins.

    Returns:
        The separation numbers shown.

    Raises:
        ValueError: ``quality`` is not in the records.
    """
    values = _quality(records, quality)
    finite = np.isfinite(values)
    success, failure = _outcomes(records)
    success, failure = success & finite, failure & finite
    stable = np.asarray(records.fc_stable, dtype=bool)
    passing, failing = stable & finite, ~stable & finite
    simulated = success | failure
    result = QualitySeparation(
        quality=quality,
        auc=roc_auc(values[simulated], success[simulated]),
        n_success=int(success.sum()),
        n_failure=int(failure.sum()),
        median_success=_median(values[success]),
        median_failure=_median(values[failure]),
        auc_force_closure=roc_auc(values[finite], stable[finite]),
        n_fc_passing=int(passing.sum()),
        n_fc_failing=int(failing.sum()),
        auc_given_stable=roc_auc(values[simulated & stable], success[simulated & stable]),
        n_stable_success=int((success & stable).sum()),
        n_stable_failure=int((failure & stable).sum()),
    )
    label, unit, axis_unit = _QUALITY_AXES.get(quality, (quality, "", "as stored"))
    edges, log = _bins(values, bins)
    fig = _new_figure(18.0, 4.8)
    left, middle, right = fig.subplots(1, 3)
    panels = (
        (left, "lift simulation", success, failure, ("held", "failed"), result.auc),
        (
            middle,
            "force-closure pairs in the lift",
            success & stable,
            failure & stable,
            ("held", "failed"),
            result.auc_given_stable,
        ),
        (
            right,
            "force-closure label",
            passing,
            failing,
            ("passing", "failing"),
            result.auc_force_closure,
        ),
    )
    for ax, title, good, bad, names, auc in panels:
        n_good, n_bad = int(good.sum()), int(bad.sum())
        n = n_good + n_bad
        ax.set_title(
            f"{title}: {n_good} {names[0]}, {n_bad} {names[1]}\nROC AUC "
            f"{_auc(auc, n_good, n_bad)} (95 %)",
            fontsize=10,
        )
        if n == 0:
            empty = "no pairs" if not len(records) else f"no finite {quality} values"
            _message(ax, "no simulated pairs" if ax is not right else empty)
            continue
        _histogram(ax, values[good], edges, log, label=names[0], color=_GOOD, unit=unit)
        _histogram(ax, values[bad], edges, log, label=names[1], color=_BAD, unit=unit)
        if log:
            ax.set_xscale("log")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_xlabel(f"{label} ({axis_unit})" + (", log scale" if log else ""))
        ax.set_ylabel("fraction of the group's pairs per bin")
        ax.set_ylim(0, ax.get_ylim()[1] * 1.25)  # room for the legend
        ax.legend(fontsize=8, loc="upper left")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{label} of {len(records)} pairs ({records.preset} preset); dashed: medians")
    _save(fig, path)
    return result


def plot_roc_curves(
    records: PairRecords,
    path: str | Path,
    predictors: Sequence[str] = DEFAULT_PREDICTORS,
    *,
    against: str = "simulation",
) -> dict[str, float]:
    """Writes the ROC curves of quality metrics as predictors of an outcome, AUC in the legend.

    Args:
        records: the labelled pairs.
        path: the PNG to write.
        predictors: keys of ``records.qualities`` to compare (may be empty: the picture says so).
        against: "simulation" (simulated success, over simulated pairs only),
            "simulation_given_stable" (simulated success, over the simulated pairs that pass
            force closure) or "force_closure" (the force-closure label, over all pairs).

    Returns:
        predictor -> ROC AUC (NaN without both classes, or where the metric has no values).

    Raises:
        ValueError: ``against`` unknown, or a predictor not in the records.
    """
    if against not in ("simulation", "simulation_given_stable", "force_closure"):
        raise ValueError(
            f"against={against!r}; choose 'simulation', 'simulation_given_stable' or "
            "'force_closure'"
        )
    columns = {name: _quality(records, name, "predictors") for name in predictors}
    if against in ("simulation", "simulation_given_stable"):
        success, failure = _outcomes(records)
        rows, positive = success | failure, success
        target, names = "simulated success", ("held", "failed")
        if against == "simulation_given_stable":
            rows = rows & np.asarray(records.fc_stable, dtype=bool)
            target = "simulated success of force-closure pairs"
    else:
        rows = np.ones(len(records), dtype=bool)
        positive = np.asarray(records.fc_stable, dtype=bool)
        target, names = "the force-closure label", ("passing", "failing")
    n_pos, n_neg = int((positive & rows).sum()), int((~positive & rows).sum())
    aucs = {name: roc_auc(v[rows], positive[rows]) for name, v in columns.items()}

    fig = _new_figure(6.4, 6.0)
    ax = fig.subplots()
    ax.set_title(
        f"ROC of quality metrics predicting {target}\n{n_pos} {names[0]}, {n_neg} {names[1]} pairs"
    )
    if not columns:
        _message(ax, "no quality metrics in the records")
    elif n_pos == 0 or n_neg == 0:
        what = (
            "no simulated pairs"
            if rows.sum() == 0 and against != "force_closure"
            else (f"only one class ({n_pos} {names[0]}, {n_neg} {names[1]}): ROC undefined")
        )
        _message(ax, what)
    else:
        ax.plot([0, 1], [0, 1], ls=":", color="0.5", label="chance (AUC 0.5); [95 % interval]")
        for name, v in columns.items():
            fpr, tpr = roc_curve(v[rows], positive[rows])
            note = ""
            if name == "robust_margin" and against == "force_closure":
                note = "; 0 for failing pairs by definition"
            finite = rows & np.isfinite(v)
            n_p, n_n = int((positive & finite).sum()), int((~positive & finite).sum())
            if fpr.size:
                label = f"{name} (AUC {_auc(aucs[name], n_p, n_n)}{note})"
                ax.plot(fpr, tpr, lw=1.8, label=label)
            else:
                ax.plot([], [], label=f"{name} (no values)")
        ax.set_xlim(-0.01, 1.01)
        ax.set_ylim(-0.01, 1.01)
        ax.set_aspect("equal")
        ax.set_xlabel(f"false positive rate ({names[1]} pairs scored above a threshold)")
        ax.set_ylabel(f"true positive rate ({names[0]} pairs scored above a threshold)")
        ax.legend(loc="lower right", fontsize=9)
        ax.grid(alpha=0.3)
    _save(fig, path)
    return aucs


def plot_residual_distributions(
    records: PairRecords, path: str | Path, *, floor: float = RESIDUAL_FLOOR, bins: int = 50
) -> ResidualSummary:
    """Writes the SOCP residual distributions, threshold marked, on a log axis.

    Left: pairs passing vs failing force closure. Right: simulated successes vs failures (or a
    note when nothing was simulated). Residuals below ``floor`` (round-off and exact zeros) are
    drawn at the floor, and their number is given; NaN residuals are left out.

    Args:
        records: the labelled pairs.
        path: the PNG to write.
        floor: smallest residual drawn (N), > 0.
        bins: histogram bins.

    Returns:
        The counts and medians shown (medians of the unclipped residuals).

    Raises:
        ValueError: ``floor`` is not positive.
    """
    if not floor > 0:
        raise ValueError(f"floor={floor!r}; pass a positive residual floor in N, e.g. 1e-16")
    residual = np.asarray(records.residual, dtype=float)
    finite = np.isfinite(residual)
    stable = np.asarray(records.fc_stable, dtype=bool)
    passing, failing = stable & finite, ~stable & finite
    success, failure = _outcomes(records)
    success, failure = success & finite, failure & finite
    result = ResidualSummary(
        threshold=float(records.threshold),
        floor=float(floor),
        n_passing=int(passing.sum()),
        n_failing=int(failing.sum()),
        median_passing=_median(residual[passing]),
        median_failing=_median(residual[failing]),
        n_clipped=int((finite & (residual < floor)).sum()),
        n_success=int(success.sum()),
        n_failure=int(failure.sum()),
        median_success=_median(residual[success]),
        median_failure=_median(residual[failure]),
    )
    clipped = np.maximum(residual, floor)
    top = max(float(clipped[finite].max()) if finite.any() else 1.0, 10 * records.threshold)
    edges = np.geomspace(floor, top * 1.0001, bins + 1)
    fig = _new_figure(12.0, 4.8)
    left, right = fig.subplots(1, 2)
    panels = (
        (left, "force-closure label", passing, failing, ("passing", "failing")),
        (right, "lift simulation", success, failure, ("held", "failed")),
    )
    for ax, title, good, bad, names in panels:
        n = int(good.sum() + bad.sum())
        ax.set_title(f"{title}: {n} pairs")
        if n == 0:
            empty = "no pairs" if not len(records) else "no finite residuals"
            _message(ax, "no simulated pairs" if ax is right else empty)
            continue
        _histogram(ax, residual[good], edges, True, label=names[0], color=_GOOD, unit="N")
        _histogram(ax, residual[bad], edges, True, label=names[1], color=_BAD, unit="N")
        ax.axvline(
            records.threshold, color="black", lw=1.5, label=f"threshold {records.threshold:.0e} N"
        )
        ax.set_xscale("log")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_xlabel(f"SOCP residual |G f + w_ext| (N; below {floor:.0e} drawn at it)")
        ax.set_ylabel("fraction of the group's pairs per bin")
        ax.set_ylim(0, ax.get_ylim()[1] * 1.25)  # room for the legend
        ax.legend(fontsize=8, loc="upper center")
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"Force-closure residuals of {len(records)} pairs ({records.preset} preset, "
        f"{result.n_clipped} below {floor:.0e} N); dashed: medians"
    )
    _save(fig, path)
    return result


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

    fig = _new_figure(8.0, 1.6 + 0.38 * max(len(counts), 3))
    ax = fig.subplots()
    title = (
        f"Force-closure passing fraction per category\n{len(counts)} categories, "
        f"{sum(c.objects for c in counts)} objects, {passing}/{labelled} pairs "
        f"({_percent(pooled)}) overall"
    )
    ax.set_title(title + (f"\n{note}" if note else ""), fontsize=10)
    if not counts:
        _message(ax, "no categories")
    else:
        y = np.arange(len(ordered))[::-1]
        percent = np.array([100 * np.nan_to_num(c.fraction) for c in ordered])
        intervals = [wilson_interval(c.passing, c.labelled) or (0.0, 0.0) for c in ordered]
        low = np.array([100 * lo for lo, _ in intervals])
        high = np.array([100 * hi for _, hi in intervals])
        error = np.stack([percent - low, high - percent], axis=1)
        ax.barh(y, percent, color=_GOOD, alpha=0.8, height=0.7)
        ax.errorbar(percent, y, xerr=np.clip(error.T, 0, None), fmt="none", ecolor="black", lw=1)
        right = max(float(percent.max()), 1.0) * 1.45
        for yi, c, p in zip(y, ordered, percent, strict=True):
            text = _rate(c.passing, c.labelled) if c.labelled else "none labelled"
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
        ax.set_xlim(0, min(right, 100 * 1.45))
        ax.set_xlabel("labelled candidate pairs passing force closure (%), 95 % Wilson bars")
        ax.set_ylabel("category (objects)")
        ax.grid(axis="x", alpha=0.3)
    _save(fig, path)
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
    success, failure = _outcomes(records)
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

    fig = _new_figure(6.6, 5.2)
    ax = fig.subplots()
    ax.set_title(
        f"Force closure vs lift simulation: {result.n} simulated pairs\n"
        f"agreement {_rate(result.tp + result.tn, result.n)}\nforce-closure pairs that held "
        f"{_rate(result.tp, result.tp + result.fp)} (95 % Wilson)",
        fontsize=10,
    )
    if result.n == 0:
        _message(ax, "no simulated pairs")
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
    _save(fig, path)
    return result


def write_stability_plots(
    records: PairRecords,
    category_counts: Sequence[CategoryCounts],
    out_dir: str | Path,
    *,
    predictors: Sequence[str] = DEFAULT_PREDICTORS,
    category_note: str = "",
) -> StabilityPlots:
    """Writes every stability plot of a data set into ``out_dir`` under fixed names.

    quality_<name>.png for each predictor (a picture saying the metric is missing where the
    records do not hold it), then the files of FILE_NAMES: roc.png (simulated success),
    roc_given_stable.png (simulated success of force-closure pairs), roc_force_closure.png,
    residuals.png, category_passing.png and confusion.png.

    Args:
        records: the labelled pairs (sim_success NaN where not simulated).
        category_counts: per-category counts of labelled and passing candidate pairs.
        out_dir: the folder to write (created).
        predictors: quality metrics to plot and compare; those the records lack are skipped
            in the ROC plots.
        category_note: a line under the category plot's title.

    Returns:
        The paths written and the numbers shown.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    present = [name for name in predictors if name in records.qualities]
    quality_paths, separation = {}, {}
    for name in predictors:
        path = out_dir / f"quality_{name}.png"
        if name in records.qualities:
            separation[name] = plot_quality_distributions(records, path, name)
        else:
            fig = _new_figure(8.0, 4.0)
            ax = fig.subplots()
            ax.set_title(f"{name} of {len(records)} pairs")
            _message(ax, f"the records hold no {name!r} values")
            _save(fig, path)
            nan = float("nan")
            separation[name] = QualitySeparation(name, nan, 0, 0, nan, nan, nan, 0, 0)
        quality_paths[name] = path
    nan_aucs = {name: float("nan") for name in predictors}
    roc_path = out_dir / FILE_NAMES["roc"]
    roc_stable_path = out_dir / FILE_NAMES["roc_given_stable"]
    roc_fc_path = out_dir / FILE_NAMES["roc_force_closure"]
    aucs = nan_aucs | plot_roc_curves(records, roc_path, present)
    aucs_stable = nan_aucs | plot_roc_curves(
        records, roc_stable_path, present, against="simulation_given_stable"
    )
    aucs_fc = nan_aucs | plot_roc_curves(records, roc_fc_path, present, against="force_closure")
    residuals_path = out_dir / FILE_NAMES["residuals"]
    category_path = out_dir / FILE_NAMES["category_passing"]
    confusion_path = out_dir / FILE_NAMES["confusion"]
    return StabilityPlots(
        out_dir=out_dir,
        quality_paths=quality_paths,
        roc_path=roc_path,
        roc_given_stable_path=roc_stable_path,
        roc_force_closure_path=roc_fc_path,
        residuals_path=residuals_path,
        category_path=category_path,
        confusion_path=confusion_path,
        separation=separation,
        roc_auc=aucs,
        roc_auc_given_stable=aucs_stable,
        roc_auc_force_closure=aucs_fc,
        residuals=plot_residual_distributions(records, residuals_path),
        category_fraction=plot_category_passing(category_counts, category_path, note=category_note),
        confusion=plot_confusion_matrix(records, confusion_path),
    )
