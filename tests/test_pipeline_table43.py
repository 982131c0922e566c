"""Thesis Table 4.3 on two library objects: FCE of random < farthest < force-closure selected."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parents[1] / "analysis" / "table_4_3.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("table_4_3", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_random_below_farthest_below_force_closure_selected():
    table = _load_script()
    rows = [table.compare_pairings(name, singles=60, pairs=500) for name in ("chair", "bucket")]
    mean = {m: np.mean([r[m][0] for r in rows]) for m in table.METHODS}
    assert mean["random"] < mean["farthest"] < mean["fc_selected"]
    for r in rows:
        assert r["fc_selected"][0] == 1.0  # by construction
        assert r["random"][0] < 1.0


def test_gsr_column_simulates_a_seeded_subset_per_method():
    table = _load_script()
    row = table.compare_pairings("chair", singles=60, pairs=300, gsr_pairs=3, workers=1)
    for m in table.METHODS:
        assert row[m].gsr_total == 3 and 0.0 <= row[m].gsr <= 1.0
        assert row[m].fce == row[m][0]  # the FCE columns are unchanged by the GSR subset
    assert table.pooled_gsr({"chair": row}, "random") == row["random"].gsr
