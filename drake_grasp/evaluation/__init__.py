"""Evaluation of grasp pairs from any source: FCE, GCR, GSR and TG, per object and overall."""

from drake_grasp.evaluation.evaluate import (
    EvaluationReport,
    evaluate_file,
    evaluate_path,
    parse_target_region,
    select_pairs,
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
from drake_grasp.evaluation.report import (
    file_to_json,
    format_report,
    json_safe,
    json_text,
    report_to_json,
)
from drake_grasp.evaluation.sources import EvaluationSource, load_source
from drake_grasp.evaluation.statistics import auc_interval, roc_auc, wilson_interval

__all__ = [
    "INVALID_POSE",
    "METRICS",
    "TG_THRESHOLD_M",
    "EvaluationReport",
    "EvaluationSource",
    "FileEvaluation",
    "PairOutcomes",
    "Rate",
    "evaluate_file",
    "evaluate_pairs",
    "evaluate_path",
    "auc_interval",
    "evaluate_single_arm",
    "failure_counts",
    "file_to_json",
    "format_report",
    "json_safe",
    "json_text",
    "load_source",
    "parse_target_region",
    "report_to_json",
    "rigid_pose_mask",
    "roc_auc",
    "select_pairs",
    "target_distances",
    "wilson_interval",
]
