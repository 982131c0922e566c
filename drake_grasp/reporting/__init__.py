"""Stability plots, the thesis' tables, grasp pictures and the one-folder report of a data set.

Reporting lays out measurements; it does not measure (``drake_grasp.evaluation`` does: the
lifts, Table 4.3's pairings and their scores). ``write_report(data_dir, out_dir)``
(``drake-grasp report``) asks the evaluation for the measurements and writes the pages
(``report_content``); generated-grasps files in the folder, which carry no labels, are scored by
the evaluator as ``drake-grasp evaluate`` scores them (``generated_files``). The modules can be
used alone: ``stability_plots`` (plots from ``PairRecords``; their numbers in
``stability_numbers``, the ROC curve in ``roc``), ``tables`` (the thesis' tables from evaluation
JSON; the table model and its Markdown/LaTeX in ``table_format``), ``pictures`` (an object's
pairs by label, the gallery), ``held_out_pages`` (the learners' held-out pages, embedding the
tables ``tables`` builds) and ``command_lines`` (a command as a committed page gives it).
"""

from drake_grasp.reporting.records import QUALITY_NAMES, CategoryCounts, PairRecords
from drake_grasp.reporting.report import Report, pair_records, print_headline, write_report
from drake_grasp.reporting.report_config import ReportConfig
from drake_grasp.reporting.roc import roc_auc
from drake_grasp.reporting.stability_numbers import StabilityPlots
from drake_grasp.reporting.stability_plots import write_stability_plots
from drake_grasp.reporting.table_format import Table
from drake_grasp.reporting.tables import (
    method_table,
    per_object_table,
    table_3_1,
    table_4_2,
    table_4_3,
    table_5_1,
    table_5_2,
    write_table,
)

__all__ = [
    "QUALITY_NAMES",
    "CategoryCounts",
    "PairRecords",
    "Report",
    "ReportConfig",
    "StabilityPlots",
    "Table",
    "method_table",
    "pair_records",
    "per_object_table",
    "print_headline",
    "roc_auc",
    "table_3_1",
    "table_4_2",
    "table_4_3",
    "table_5_1",
    "table_5_2",
    "write_report",
    "write_stability_plots",
    "write_table",
]
