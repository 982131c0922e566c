"""The evaluation report as JSON and as a Markdown table.

JSON (``report_to_json``)::

    {
      "fce": {"value": 0.41, "count": 41, "total": 100},   # overall, pooled over pairs
      "gcr": {...}, "gsr": {...},
      "tg": {"value": null, "count": 0, "total": 0, "note": "no target region given ..."},
      "pairs": 100,                                        # pairs evaluated, all files
      "objects": [                                         # one entry per file
        {"object": "bar_s0", "file": "...", "format": "drake_grasp",
         "grippers": ["panda_hand", "panda_hand"], "preset": "physical",
         "pairs_in_file": 230, "pairs": 100,
         "fce": {...}, "gcr": {...}, "gsr": {...}, "tg": {...},
         "failures": {"fce": {"object_collision": 3, "unstable": 50},
                      "gsr": {"dropped": 4}, "gcr": {...}, "tg": {...}},
         "notes": [...],
         "per_pair": {...}}                                # only with per_pair=True
      ],
      "errors": [{"file": "...", "error": "..."}]
    }

``value`` is ``count / total``, or null when the metric was not computed (not requested, no
target region, a single-arm file's FCE/GSR: see ``note``); ``interval`` its 95 % Wilson score
interval [low, high] (null with the value). The text is strict JSON: ``json_text`` writes NaN
and infinity as null and refuses anything else that JSON cannot hold (``allow_nan=False``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from drake_grasp.evaluation.evaluate import EvaluationReport
from drake_grasp.evaluation.metrics import METRICS, FileEvaluation, Rate

# Lower is better for GCR; the others are pass rates.
HEADERS = {"fce": "FCE %", "gcr": "GCR % (lower better)", "gsr": "GSR %", "tg": "TG %"}


def json_safe(value: Any) -> Any:
    """``value`` with NaN/inf floats as None, numpy values as Python ones, Paths as str."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.integer | np.bool_ | np.str_):
        return value.item()
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def json_text(value: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (NaN and infinity as null; ``allow_nan=False``)."""
    return json.dumps(json_safe(value), indent=indent, allow_nan=False)


def _per_pair(row: FileEvaluation) -> dict:
    o = row.outcomes
    out: dict = {"index": o.index.tolist()}
    for key in ("valid", "fce", "fce_reason", "collision", "gsr", "gsr_reason", "tg"):
        value = getattr(o, key)
        if value is not None:
            out[key] = np.asarray(value).tolist()
    if o.residual is not None:
        out["residual"] = [None if not np.isfinite(r) else float(r) for r in o.residual]
    return out


def file_to_json(row: FileEvaluation, *, per_pair: bool = False) -> dict:
    """One file's entry of the JSON report."""
    out = {
        "object": row.name,
        "file": row.file,
        "format": row.format,
        "grippers": list(row.grippers),
        "preset": row.preset,
        "pairs_in_file": row.pairs_in_file,
        "pairs": len(row.outcomes.index),
    }
    out.update({m: row.rates[m].to_dict() for m in METRICS})
    out["failures"] = row.failures
    out["notes"] = row.notes
    if per_pair:
        out["per_pair"] = _per_pair(row)
    return json_safe(out)


def report_to_json(report: EvaluationReport, *, per_pair: bool = False) -> dict:
    """The report as a JSON-serialisable dict (schema in the module docstring)."""
    out: dict = {m: report.overall[m].to_dict() for m in METRICS}
    out["pairs"] = sum(len(row.outcomes.index) for row in report.files)
    out["objects"] = [file_to_json(row, per_pair=per_pair) for row in report.files]
    out["errors"] = [{"file": f, "error": e} for f, e in report.errors]
    return json_safe(out)


def _cell(rate: Rate) -> str:
    if rate.value is None:
        return "-"
    low, high = rate.interval
    return f"{100 * rate.value:.1f} ({rate.count}/{rate.total}) [{100 * low:.1f}, {100 * high:.1f}]"


def format_report(report: EvaluationReport, metrics: tuple[str, ...] = METRICS) -> str:
    """A Markdown table: one row per object and an overall row, with counts and 95 % Wilson
    intervals ("41.0 (41/100) [31.9, 50.8]"); then notes."""
    shown = [m for m in METRICS if m in metrics]
    lines = [
        "| object | format | pairs | " + " | ".join(HEADERS[m] for m in shown) + " |",
        "|---|---|---|" + "---|" * len(shown),
    ]
    for row in report.files:
        cells = [_cell(row.rates[m]) for m in shown]
        lines.append(
            f"| {row.name} | {row.format} | {len(row.outcomes.index)} | " + " | ".join(cells) + " |"
        )
    if len(report.files) != 1:
        total = sum(len(row.outcomes.index) for row in report.files)
        cells = [f"**{_cell(report.overall[m])}**" for m in shown]
        lines.append(f"| **overall** | | {total} | " + " | ".join(cells) + " |")
    notes = []
    for row in report.files:
        for metric in shown:
            failures = row.failures.get(metric)
            if failures and metric in ("fce", "gsr"):
                listed = ", ".join(f"{k} {v}" for k, v in sorted(failures.items()))
                notes.append(f"{row.name}: {metric.upper()} failures: {listed}")
        for m in shown:
            if row.rates[m].value is None and row.rates[m].note:
                notes.append(f"{row.name}: {m.upper()}: {row.rates[m].note}")
        notes.extend(f"{row.name}: {note}" for note in row.notes)
    notes.extend(f"error: {file}: {error}" for file, error in report.errors)
    if notes:
        lines.append("")
        lines.extend(f"- {note}" for note in notes)
    return "\n".join(lines)
