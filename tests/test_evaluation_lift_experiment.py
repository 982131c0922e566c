"""The lift experiment's tooling: pairings, intervals, analysis/lift_experiment.py end to end."""

from __future__ import annotations

import importlib.util
import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest, mannwhitneyu

from drake_grasp.cli import main as cli
from drake_grasp.dataset import read_grasp_file
from drake_grasp.evaluation import Rate, auc_interval, roc_auc, wilson_interval
from drake_grasp.evaluation.pairings import (
    PAIRINGS,
    farthest_distinct_pairs,
    margin_ranked_pairs,
    table_pairs,
)
from drake_grasp.poses import grasp_centers

SCRIPT = Path(__file__).resolve().parents[1] / "analysis" / "lift_experiment.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("lift_experiment", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """One small library object (the bar), Franka hands (about 10 s)."""
    out = tmp_path_factory.mktemp("experiment_data")
    argv = ["build", "--objects", "bar", "--singles", "30", "--max-passing", "40"]
    argv += ["--out", str(out), "--workers", "1", "--no-progress"]
    assert cli(argv) == 0
    return out


def test_wilson_interval_is_scipys_and_bounds_the_extremes():
    for count, total in ((0, 5), (1, 2), (41, 100), (73, 80), (500, 500), (3, 1000)):
        ci = binomtest(count, total).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(count, total) == pytest.approx((ci.low, ci.high), abs=1e-12)
        assert Rate(count, total).interval == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert wilson_interval(0, 5)[0] == 0.0 and wilson_interval(5, 5)[1] == 1.0
    assert wilson_interval(0, 0) is None and Rate.missing("x").interval is None
    with pytest.raises(ValueError, match="not a rate"):
        wilson_interval(3, 2)


def test_hanley_mcneil_at_chance_is_the_exact_mann_whitney_null_variance():
    # At A = 0.5, Q1 = Q2 = 1/3 and the Hanley-McNeil variance reduces to (m + n + 1) / (12 m n),
    # the exact variance of U / (m n) under the null hypothesis (continuous scores).
    m, n = 40, 25
    low, high = auc_interval(0.5, m, n)
    half = 1.959963984540054 * np.sqrt((m + n + 1) / (12 * m * n))
    assert (low, high) == pytest.approx((0.5 - half, 0.5 + half), abs=1e-12)
    assert auc_interval(float("nan"), m, n) is None and auc_interval(0.7, 0, n) is None
    hi = auc_interval(0.999, 30, 30)
    assert hi[1] == 1.0 and hi[0] < 0.999
    # A perfect separation of a handful of lifts is not certainty: the interval keeps a width
    # that shrinks with the counts.
    few, many = auc_interval(1.0, 1, 3), auc_interval(1.0, 100, 300)
    assert few[1] == 1.0 and few[0] < 0.6 and many[0] > 0.99 and many[1] == 1.0
    assert auc_interval(0.0, 1, 3)[1] > 0.4
    rng = np.random.default_rng(0)
    scores, positive = rng.normal(size=200), rng.random(200) < 0.4
    u = mannwhitneyu(scores[positive], scores[~positive]).statistic
    assert roc_auc(scores, positive) == pytest.approx(u / (positive.sum() * (~positive).sum()))


def test_farthest_pairs_reuse_no_single_and_are_greedy_farthest(grippers):
    rng = np.random.default_rng(3)
    poses = np.tile(np.eye(4), (9, 1, 1))
    poses[:, :3, 3] = rng.uniform(-0.5, 0.5, (9, 3))
    g = (grippers[0], grippers[0])
    for same_set in (True, False):
        right = poses if same_set else poses[:7]
        chosen = farthest_distinct_pairs(poses, right, g, 10, same_set=same_set)
        # Reference: brute force over the unused combinations, one pair at a time.
        c_l = grasp_centers(poses, g[0].tcp_offset)
        c_r = grasp_centers(right, g[1].tcp_offset)
        used_l, used_r, expected = set(), set(), []
        while True:
            best = None
            for i, j in itertools.product(range(len(poses)), range(len(right))):
                if (same_set and i >= j) or i in used_l or j in used_r:
                    continue
                if same_set and (i in used_r or j in used_l):
                    continue
                d = np.linalg.norm(c_l[i] - c_r[j])
                if best is None or d > best[0]:
                    best = (d, i, j)
            if best is None or len(expected) == 10:
                break
            expected.append(best[1:])
            used_l.add(best[1])
            used_r.add(best[2])
            if same_set:
                used_l.add(best[2])
                used_r.add(best[1])
        np.testing.assert_array_equal(chosen, np.array(expected).reshape(-1, 2))
        flat = chosen.ravel() if same_set else chosen[:, 0]
        assert len(set(flat.tolist())) == len(flat)
        assert len(chosen) == (len(poses) // 2 if same_set else len(right))


def test_margin_selected_pairs_are_the_passing_pairs_of_largest_robust_margin(built, grippers):
    data = read_grasp_file(built / "bar_s0.h5")
    margin = data.qualities["robust_margin"]
    chosen = margin_ranked_pairs(data, 5)
    assert data.labels[chosen].all()
    passing = np.flatnonzero(data.labels)
    fifth = np.sort(margin[passing])[::-1][min(4, len(passing) - 1)]
    assert np.all(margin[chosen] >= fifth) and np.all(np.diff(margin[chosen]) <= 0)
    pairs = table_pairs(data, (grippers[0], grippers[0]), count=5, seed=0)
    assert list(pairs) == list(PAIRINGS)
    np.testing.assert_array_equal(pairs["margin_selected"], data.X_WG[chosen])


def _page_rates(page: str) -> list[tuple[int, int, float, float]]:
    """Every "(count/total) [low, high]" printed on the page."""
    found = re.findall(r"\((\d+)/(\d+)\) \[(\d+\.\d), (\d+\.\d)\]", page)
    return [(int(c), int(t), float(lo), float(hi)) for c, t, lo, hi in found]


def test_lift_experiment_writes_both_protocols_end_to_end(built, tmp_path, capsys):
    harder = tmp_path / "harder.yaml"
    harder.write_text("hold_duration: 0.5\nlift_acceleration: 2.0\n")
    out = tmp_path / "experiment"
    argv = [str(built), "--out", str(out), "--protocol", f"harder={harder}", "--sim-pairs", "4"]
    argv += ["--table-pairs", "6", "--table-sim-pairs", "1", "--workers", "1", "--quiet"]
    script = _load_script()
    assert script.main(argv) == 0
    page = (out / "README.md").read_text()
    assert capsys.readouterr().out.strip() == page.strip()
    assert "## Protocol `default` (LiftConfig())" in page
    assert "## Protocol `harder` ($PROTOCOL)" in page
    # Paths outside the repository are named, not the machine's folders.
    assert "lift_experiment.py $DATA --out $OUT --protocol harder=$PROTOCOL" in page
    assert str(tmp_path) not in page and "Wall time of the run" in page
    for name in ("default", "harder"):
        summary = json.loads((out / name / "summary.json").read_text())
        assert set(summary["pairings"]) == set(PAIRINGS)
        for pairing, rates in summary["pairings"].items():
            assert rates["gsr"]["total"] == 1 and 0 < rates["fce"]["total"] <= 6, pairing
        # The confusion against the file's own labels and the measured lifts.
        (cache,) = (out / name / "objects").glob("*.json")
        measured = json.loads(cache.read_text())
        labels = read_grasp_file(built / "bar_s0.h5").labels[measured["sim_index"]]
        held = np.asarray(measured["sim_gsr"], bool)
        a = summary["agreement"]
        assert (a["tp"], a["fp"]) == (int((labels & held).sum()), int((labels & ~held).sum()))
        assert (a["fn"], a["tn"]) == (int((~labels & held).sum()), int((~labels & ~held).sum()))
        assert a["n"] == 4 and a["agreement"]["count"] == a["tp"] + a["tn"]
        assert {"q_volume", "robust_margin"} <= set(summary["aucs"])
        assert summary["aucs"]["q_volume"]["n_positive"] == int(held.sum())
    # Every printed rate carries scipy's Wilson interval.
    rates = _page_rates(page)
    assert len(rates) >= 2 * (3 * len(PAIRINGS) + 3)
    for count, total, low, high in rates:
        ci = binomtest(count, total).proportion_ci(method="wilson")
        assert (low, high) == (round(100 * ci.low, 1), round(100 * ci.high, 1))
    assert "Hanley & McNeil" in page and "ROC AUC" in page
    # A rerun reads the measurements back and writes the same tables.
    assert script.main(argv) == 0
    assert _page_rates((out / "README.md").read_text()) == rates
    # Bad input: a missing protocol file and a bad protocol argument are one-line errors.
    assert script.main([str(built), "--out", str(out), "--protocol", "x=nope.yaml"]) == 2
    assert "nope.yaml" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main([str(built), "--out", str(out), "--protocol", "noequals"])
