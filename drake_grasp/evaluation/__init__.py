"""Evaluation of grasp pairs from any source: FCE, GCR, GSR and TG, per object and overall."""

from drake_grasp.evaluation.evaluate import (
    EvaluationReport,
    evaluate_file,
    evaluate_path,
    parse_target_region,
    select_pairs,
)
from drake_grasp.evaluation.metrics import (
    METRICS,
    TG_THRESHOLD_M,
    FileEvaluation,
    PairOutcomes,
    Rate,
    evaluate_pairs,
    evaluate_single_arm,
    grasp_centres,
    target_distances,
)
from drake_grasp.evaluation.report import file_to_json, format_report, report_to_json
from drake_grasp.evaluation.sources import EvaluationSource, load_source

__all__ = [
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
    "evaluate_single_arm",
    "file_to_json",
    "format_report",
    "grasp_centres",
    "load_source",
    "parse_target_region",
    "report_to_json",
    "select_pairs",
    "target_distances",
]
