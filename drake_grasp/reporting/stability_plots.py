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

The two plots of counts (category passing, confusion) are in ``count_plots`` and the shared
figure helpers in ``plot_helpers``; both are re-exported here. :func:`write_stability_plots`
writes all of them into one folder under fixed names. Degenerate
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

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes

from drake_grasp.reporting.count_plots import plot_category_passing, plot_confusion_matrix
from drake_grasp.reporting.plot_helpers import (
    BAD,
    GOOD,
    auc_label,
    fmt,
    median_of,
    message,
    new_figure,
    outcomes,
    save_figure,
)
from drake_grasp.reporting.records import CategoryCounts, PairRecords
from drake_grasp.reporting.roc import roc_auc, roc_curve
from drake_grasp.reporting.stability_numbers import (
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

RESIDUAL_FLOOR = 1e-16
"""Residuals below this (N) are drawn at it on the log axis (solver round-off, and exact zeros)."""


# name -> (label, unit in legends, unit on the axis), units as in drake_grasp.stability.
_QUALITY_AXES = {
    "q_volume": (r"$Q(G)=\sqrt{\det(G G^\top)}$", "m³", "m³"),
    "min_singular": (r"$\sigma_{\min}(G)$", "", "force rows N/N, moment rows m"),
    "ferrari_canny": (r"Ferrari–Canny $\epsilon$", "", "N per N of normal force, moments at 1 m"),
    "robust_margin": (r"robust margin $\rho^*$", "N", "N; N·m for moment directions"),
}


# ---------------------------------------------------------------------------------------------
# Helpers


def _quality(records: PairRecords, name: str, argument: str = "quality") -> np.ndarray:
    if name not in records.qualities:
        raise ValueError(
            f"{argument}: {name!r} is not in the records, which hold "
            f"{sorted(records.qualities)}; choose one of those"
        )
    return np.asarray(records.qualities[name], dtype=float)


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
    median = median_of(x)
    text = f"{label} (n={x.size}, median {fmt(median, '.3g')}{' ' + unit if unit else ''})"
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
    success, failure = outcomes(records)
    success, failure = success & finite, failure & finite
    stable = np.asarray(records.fc_stable, dtype=bool)
    passing, failing = stable & finite, ~stable & finite
    simulated = success | failure
    result = QualitySeparation(
        quality=quality,
        auc=roc_auc(values[simulated], success[simulated]),
        n_success=int(success.sum()),
        n_failure=int(failure.sum()),
        median_success=median_of(values[success]),
        median_failure=median_of(values[failure]),
        auc_force_closure=roc_auc(values[finite], stable[finite]),
        n_fc_passing=int(passing.sum()),
        n_fc_failing=int(failing.sum()),
        auc_given_stable=roc_auc(values[simulated & stable], success[simulated & stable]),
        n_stable_success=int((success & stable).sum()),
        n_stable_failure=int((failure & stable).sum()),
    )
    label, unit, axis_unit = _QUALITY_AXES.get(quality, (quality, "", "as stored"))
    edges, log = _bins(values, bins)
    fig = new_figure(18.0, 4.8)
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
            f"{auc_label(auc, n_good, n_bad)} (95 %)",
            fontsize=10,
        )
        if n == 0:
            empty = "no pairs" if not len(records) else f"no finite {quality} values"
            message(ax, "no simulated pairs" if ax is not right else empty)
            continue
        _histogram(ax, values[good], edges, log, label=names[0], color=GOOD, unit=unit)
        _histogram(ax, values[bad], edges, log, label=names[1], color=BAD, unit=unit)
        if log:
            ax.set_xscale("log")
        ax.set_xlim(edges[0], edges[-1])
        ax.set_xlabel(f"{label} ({axis_unit})" + (", log scale" if log else ""))
        ax.set_ylabel("fraction of the group's pairs per bin")
        ax.set_ylim(0, ax.get_ylim()[1] * 1.25)  # room for the legend
        ax.legend(fontsize=8, loc="upper left")
        ax.grid(alpha=0.3)
    fig.suptitle(f"{label} of {len(records)} pairs ({records.preset} preset); dashed: medians")
    save_figure(fig, path)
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
        success, failure = outcomes(records)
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

    fig = new_figure(6.4, 6.0)
    ax = fig.subplots()
    ax.set_title(
        f"ROC of quality metrics predicting {target}\n{n_pos} {names[0]}, {n_neg} {names[1]} pairs"
    )
    if not columns:
        message(ax, "no quality metrics in the records")
    elif n_pos == 0 or n_neg == 0:
        what = (
            "no simulated pairs"
            if rows.sum() == 0 and against != "force_closure"
            else (f"only one class ({n_pos} {names[0]}, {n_neg} {names[1]}): ROC undefined")
        )
        message(ax, what)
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
                label = f"{name} (AUC {auc_label(aucs[name], n_p, n_n)}{note})"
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
    save_figure(fig, path)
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
    success, failure = outcomes(records)
    success, failure = success & finite, failure & finite
    result = ResidualSummary(
        threshold=float(records.threshold),
        floor=float(floor),
        n_passing=int(passing.sum()),
        n_failing=int(failing.sum()),
        median_passing=median_of(residual[passing]),
        median_failing=median_of(residual[failing]),
        n_clipped=int((finite & (residual < floor)).sum()),
        n_success=int(success.sum()),
        n_failure=int(failure.sum()),
        median_success=median_of(residual[success]),
        median_failure=median_of(residual[failure]),
    )
    clipped = np.maximum(residual, floor)
    top = max(float(clipped[finite].max()) if finite.any() else 1.0, 10 * records.threshold)
    edges = np.geomspace(floor, top * 1.0001, bins + 1)
    fig = new_figure(12.0, 4.8)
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
            message(ax, "no simulated pairs" if ax is right else empty)
            continue
        _histogram(ax, residual[good], edges, True, label=names[0], color=GOOD, unit="N")
        _histogram(ax, residual[bad], edges, True, label=names[1], color=BAD, unit="N")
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
    save_figure(fig, path)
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
            fig = new_figure(8.0, 4.0)
            ax = fig.subplots()
            ax.set_title(f"{name} of {len(records)} pairs")
            message(ax, f"the records hold no {name!r} values")
            save_figure(fig, path)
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
