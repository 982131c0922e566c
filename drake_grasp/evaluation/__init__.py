"""Evaluation of grasp pairs from any source: FCE, GCR, GSR and TG, per object and overall.

The one place that measures: the metrics of any grasp file (``evaluate_path``), the report's and
the lift experiment's measurements of data set files (``measure_folder``: Table 4.3's pairings
of ``pairings``, lifts of kept pairs), their pooled numbers (``summaries``), the held-out
experiments' cached evaluations of grasp files, pooled per split (``held_out``), and the
statistics behind every printed number (``statistics``: Wilson intervals, ROC AUC with its
interval).
"""

from drake_grasp.evaluation.evaluate import (
    EvaluationReport,
    evaluate_file,
    evaluate_path,
    parse_region_points,
    select_pairs,
)
from drake_grasp.evaluation.measurements import (
    MeasurementConfig,
    ObjectMeasurements,
    measure_file,
    measure_folder,
    resolve_lift_config,
)
from drake_grasp.evaluation.metrics import (
    INVALID_POSE,
    METRICS,
    TG_THRESHOLD_M,
    FileEvaluation,
    PairOutcomes,
    Rate,
    evaluate_pairs,
    evaluate_single_arm,
    failure_counts,
    rigid_pose_mask,
    target_distances,
)
from drake_grasp.evaluation.pairings import PAIRINGS, table_pairs
from drake_grasp.evaluation.report import (
    file_to_json,
    format_report,
    json_safe,
    json_text,
    report_to_json,
)
from drake_grasp.evaluation.sources import EvaluationSource, load_source
from drake_grasp.evaluation.statistics import auc_interval, roc_auc, wilson_interval
from drake_grasp.evaluation.summaries import LabelAgreement, ProtocolSummary, summarize

__all__ = [
    "INVALID_POSE",
    "METRICS",
    "PAIRINGS",
    "TG_THRESHOLD_M",
    "EvaluationReport",
    "EvaluationSource",
    "FileEvaluation",
    "LabelAgreement",
    "MeasurementConfig",
    "ObjectMeasurements",
    "PairOutcomes",
    "ProtocolSummary",
    "Rate",
    "auc_interval",
    "evaluate_file",
    "evaluate_pairs",
    "evaluate_path",
    "evaluate_single_arm",
    "failure_counts",
    "file_to_json",
    "format_report",
    "json_safe",
    "json_text",
    "load_source",
    "measure_file",
    "measure_folder",
    "parse_region_points",
    "report_to_json",
    "resolve_lift_config",
    "rigid_pose_mask",
    "roc_auc",
    "select_pairs",
    "summarize",
    "table_pairs",
    "target_distances",
    "wilson_interval",
]
