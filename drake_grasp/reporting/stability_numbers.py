"""The numbers the stability plots show: frozen results, and their JSON-safe summary.

``QualitySeparation`` (Fig. 4.4 of one quality metric), ``ResidualSummary`` (the residual
plot), ``ConfusionCounts`` (force-closure label against the lift) and ``StabilityPlots`` (what
``drake_grasp.reporting.stability_plots.write_stability_plots`` wrote, with all of the above;
``to_dict`` gives NaN as None). The plotting itself is in ``stability_plots``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from drake_grasp.evaluation.report import json_safe

__all__ = ["ConfusionCounts", "QualitySeparation", "ResidualSummary", "StabilityPlots"]


@dataclass(frozen=True)
class QualitySeparation:
    """How one quality metric separates the outcomes (the numbers of Fig. 4.4).

    Attributes:
        quality: the metric's name (a key of ``PairRecords.qualities``).
        auc: ROC AUC of the metric as a predictor of simulated success, over simulated pairs
            with a finite value; NaN without both successes and failures.
        n_success: simulated pairs that held (with a finite value).
        n_failure: simulated pairs that failed (with a finite value).
        median_success: median of the metric over ``n_success`` pairs (NaN when none).
        median_failure: median over ``n_failure`` pairs (NaN when none).
        auc_force_closure: ROC AUC of the metric as a predictor of the force-closure label, over
            all pairs (simulated or not) with a finite value.
        n_fc_passing: pairs passing force closure (finite value).
        n_fc_failing: pairs failing force closure (finite value).
        auc_given_stable: ROC AUC for simulated success among the simulated pairs that pass
            force closure (the data set's positives, as in the thesis' Fig. 4.4): whether the
            metric ranks stable pairs by how well they execute. NaN without both outcomes.
        n_stable_success: simulated force-closure pairs that held (finite value).
        n_stable_failure: simulated force-closure pairs that failed (finite value).
    """

    quality: str
    auc: float
    n_success: int
    n_failure: int
    median_success: float
    median_failure: float
    auc_force_closure: float
    n_fc_passing: int
    n_fc_failing: int
    auc_given_stable: float = float("nan")
    n_stable_success: int = 0
    n_stable_failure: int = 0


@dataclass(frozen=True)
class ResidualSummary:
    """The numbers of the residual plot (residuals in N, wrench rows N and N·m together).

    Attributes:
        threshold: the force-closure threshold of the labels (N).
        floor: residuals below it are drawn at it (N); medians use the unclipped values.
        n_passing: pairs passing force closure. n_failing: pairs failing it.
        median_passing: median residual of passing pairs (NaN when none).
        median_failing: median residual of failing pairs (NaN when none).
        n_clipped: pairs whose residual lies below ``floor``.
        n_success: simulated pairs that held. n_failure: simulated pairs that failed.
        median_success: median residual of simulated successes (NaN when none).
        median_failure: median residual of simulated failures (NaN when none).
    """

    threshold: float
    floor: float
    n_passing: int
    n_failing: int
    median_passing: float
    median_failing: float
    n_clipped: int
    n_success: int
    n_failure: int
    median_success: float
    median_failure: float


@dataclass(frozen=True)
class ConfusionCounts:
    """Force-closure label (the prediction) against the lift simulation (the truth).

    "Positive" means stable by force closure (predicted) or held in the lift (actual):

    Attributes:
        tp: stable by force closure and held in simulation.
        fp: stable by force closure, failed in simulation (force closure over-promises).
        fn: not stable by force closure, held in simulation anyway.
        tn: not stable by force closure, failed in simulation.
    """

    tp: int
    fp: int
    fn: int
    tn: int

    @property
    def n(self) -> int:
        """Simulated pairs counted."""
        return self.tp + self.fp + self.fn + self.tn

    @property
    def agreement(self) -> float:
        """(tp + tn) / n: fraction of simulated pairs where label and outcome agree; NaN if n=0."""
        return (self.tp + self.tn) / self.n if self.n else float("nan")

    @property
    def success_given_stable(self) -> float:
        """tp / (tp + fp): the lift success rate of force-closure pairs; NaN when there are none."""
        return self.tp / (self.tp + self.fp) if self.tp + self.fp else float("nan")

    @property
    def success_given_unstable(self) -> float:
        """fn / (fn + tn): the lift success rate of pairs failing force closure; NaN if none."""
        return self.fn / (self.fn + self.tn) if self.fn + self.tn else float("nan")

    def to_dict(self) -> dict[str, Any]:
        """The counts and the derived rates."""
        return asdict(self) | {
            "n": self.n,
            "agreement": self.agreement,
            "success_given_stable": self.success_given_stable,
            "success_given_unstable": self.success_given_unstable,
        }


@dataclass(frozen=True)
class StabilityPlots:
    """What :func:`write_stability_plots` wrote, and the numbers in the pictures.

    Attributes:
        out_dir: the folder written.
        quality_paths: metric name -> its distribution plot (quality_<name>.png).
        roc_path, roc_given_stable_path, roc_force_closure_path, residuals_path,
            category_path, confusion_path: the other PNGs (names in FILE_NAMES).
        separation: metric name -> its QualitySeparation.
        roc_auc: metric name -> ROC AUC for simulated success (NaN where undefined).
        roc_auc_given_stable: metric name -> ROC AUC for simulated success among the
            simulated pairs that pass force closure.
        roc_auc_force_closure: metric name -> ROC AUC for the force-closure label.
        residuals: the residual plot's numbers.
        category_fraction: category -> passing fraction (NaN when nothing was labelled).
        confusion: force-closure label against simulated outcome.
    """

    out_dir: Path
    quality_paths: dict[str, Path]
    roc_path: Path
    roc_given_stable_path: Path
    roc_force_closure_path: Path
    residuals_path: Path
    category_path: Path
    confusion_path: Path
    separation: dict[str, QualitySeparation]
    roc_auc: dict[str, float]
    roc_auc_given_stable: dict[str, float]
    roc_auc_force_closure: dict[str, float]
    residuals: ResidualSummary
    category_fraction: dict[str, float]
    confusion: ConfusionCounts

    @property
    def paths(self) -> list[Path]:
        """Every PNG written."""
        return [
            *self.quality_paths.values(),
            self.roc_path,
            self.roc_given_stable_path,
            self.roc_force_closure_path,
            self.residuals_path,
            self.category_path,
            self.confusion_path,
        ]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable summary: file names relative to ``out_dir``, NaN as None."""

        def name(path: Path) -> str:
            return str(Path(path).relative_to(self.out_dir))

        return json_safe(
            {
                "out_dir": str(self.out_dir),
                "files": {
                    **{f"quality_{k}": name(p) for k, p in self.quality_paths.items()},
                    "roc": name(self.roc_path),
                    "roc_given_stable": name(self.roc_given_stable_path),
                    "roc_force_closure": name(self.roc_force_closure_path),
                    "residuals": name(self.residuals_path),
                    "category_passing": name(self.category_path),
                    "confusion": name(self.confusion_path),
                },
                "separation": {k: asdict(v) for k, v in self.separation.items()},
                "roc_auc": self.roc_auc,
                "roc_auc_given_stable": self.roc_auc_given_stable,
                "roc_auc_force_closure": self.roc_auc_force_closure,
                "residuals": asdict(self.residuals),
                "category_fraction": self.category_fraction,
                "confusion": self.confusion.to_dict(),
            }
        )
