"""Stability plots, the thesis' tables, grasp pictures and the one-folder report of a data set."""

from drake_grasp.reporting.records import QUALITY_NAMES, CategoryCounts, PairRecords

__all__ = ["QUALITY_NAMES", "CategoryCounts", "PairRecords"]
