"""Stability plots: ROC AUC against independent computations, every PNG opened and its numbers
recomputed from the records, degenerate and bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import imread
from scipy.stats import mannwhitneyu

from drake_grasp.reporting import CategoryCounts, PairRecords
from drake_grasp.reporting.roc import roc_auc, roc_curve
from drake_grasp.reporting.stability_plots import (
    DEFAULT_PREDICTORS,
    FILE_NAMES,
    plot_category_passing,
    plot_confusion_matrix,
    plot_quality_distributions,
    plot_residual_distributions,
    plot_roc_curves,
    write_stability_plots,
)


def brute_force_auc(scores, positive) -> float:
    """P(positive score > negative score) + P(tie) / 2 over every (positive, negative) pair."""
    s, p = np.asarray(scores, float), np.asarray(positive, bool)
    keep = ~np.isnan(s)
    s, p = s[keep], p[keep]
    pos, neg = s[p][:, None], s[~p][None, :]
    if pos.size == 0 or neg.size == 0:
        return float("nan")
    return float(np.mean((pos > neg) + 0.5 * (pos == neg)))


def synthetic_records(n: int = 600, seed: int = 0, simulated: int = 400) -> PairRecords:
    """Pairs whose lift success grows with Q(G) (a known separation), labels ~60 % stable."""
    rng = np.random.default_rng(seed)
    stable = rng.random(n) < 0.6
    q_volume = 10.0 ** rng.normal(-2.0, 0.7, n)
    q_volume[rng.choice(n, 5, replace=False)] = 0.0  # rank-deficient pairs
    margin = np.where(stable, rng.gamma(2.0, 0.4, n), 0.0)
    ferrari = np.round(rng.uniform(0, 0.01, n), 3)  # coarse: many ties
    singular = rng.uniform(0.005, 0.05, n)
    residual = np.where(stable, 10.0 ** rng.normal(-14, 0.5, n), 10.0 ** rng.normal(0, 0.7, n))
    residual[np.flatnonzero(stable)[:3]] = 0.0
    sim = np.full(n, np.nan)
    index = rng.choice(n, simulated, replace=False)
    p_hold = np.where(
        stable[index], 1 / (1 + np.exp(-2.5 * (np.log10(q_volume[index] + 1e-9) + 2))), 0.1
    )
    sim[index] = (rng.random(simulated) < p_hold).astype(float)
    categories = np.array(["bucket", "chair", "tray"], dtype=object)[rng.integers(0, 3, n)]
    return PairRecords(
        object_name=np.array([f"{c}_s0" for c in categories], dtype=object),
        category=categories,
        fc_stable=stable,
        residual=residual,
        qualities={
            "q_volume": q_volume,
            "min_singular": singular,
            "ferrari_canny": ferrari,
            "robust_margin": margin,
        },
        sim_success=sim,
        threshold=1e-5,
        preset="physical",
    )


CATEGORIES = [
    CategoryCounts("bucket", objects=2, labelled=40000, passing=1800),
    CategoryCounts("chair", objects=1, labelled=20000, passing=5000),
    CategoryCounts("tray", objects=1, labelled=0, passing=0),
]


def assert_png(path, *, min_ink: float = 0.01) -> np.ndarray:
    """Opens a PNG and checks its size and that a fraction of its pixels is not background."""
    assert path.is_file(), path
    image = imread(path)
    height, width = image.shape[:2]
    assert 300 <= height <= 3000 and 400 <= width <= 3000, image.shape
    rgb = image[..., :3]
    ink = np.any(np.abs(rgb - 1.0) > 0.02, axis=-1).mean()  # background is white
    assert ink > min_ink, f"{path.name}: only {ink:.2%} non-white pixels"
    return image


@pytest.fixture(scope="module")
def records() -> PairRecords:
    return synthetic_records()


@pytest.fixture(scope="module")
def plots(records, tmp_path_factory):
    return write_stability_plots(records, CATEGORIES, tmp_path_factory.mktemp("plots"))


# ROC ------------------------------------------------------------------------------------------


def test_roc_auc_matches_brute_force_and_mann_whitney():
    rng = np.random.default_rng(1)
    for trial in range(20):
        n = int(rng.integers(2, 200))
        scores = rng.integers(0, 6 if trial % 2 else 1000, n).astype(float)  # ties, or few
        positive = rng.random(n) < rng.uniform(0.1, 0.9)
        if positive.all() or not positive.any():
            continue
        auc = roc_auc(scores, positive)
        assert auc == pytest.approx(brute_force_auc(scores, positive), abs=1e-12)
        u = mannwhitneyu(scores[positive], scores[~positive]).statistic
        assert auc == pytest.approx(u / (positive.sum() * (~positive).sum()), abs=1e-12)


def test_roc_auc_analytic_cases():
    positive = np.array([True, True, False, False, False])
    assert roc_auc([5, 4, 3, 2, 1], positive) == 1.0
    assert roc_auc([1, 2, 3, 4, 5], positive) == 0.0
    assert roc_auc(np.full(5, 0.3), positive) == 0.5
    assert roc_auc([1, 0, 1, 0], [1, 1, 0, 0]) == 0.5  # 0/1 labels accepted
    assert np.isnan(roc_auc([1, 2, 3], [True, True, True]))
    assert np.isnan(roc_auc([], np.zeros(0, bool)))
    # NaN scores are left out.
    assert roc_auc([5, np.nan, 3, 1], [True, False, False, False]) == 1.0


def test_roc_curve_endpoints_area_and_ties():
    rng = np.random.default_rng(2)
    scores = rng.integers(0, 10, 300).astype(float)
    positive = rng.random(300) < 0.4
    fpr, tpr = roc_curve(scores, positive)
    assert (fpr[0], tpr[0]) == (0.0, 0.0) and (fpr[-1], tpr[-1]) == (1.0, 1.0)
    assert np.all(np.diff(fpr) >= 0) and np.all(np.diff(tpr) >= 0)
    assert len(fpr) == len(np.unique(scores)) + 1  # one point per distinct score
    area = float(np.sum(np.diff(fpr) * (tpr[1:] + tpr[:-1]) / 2))
    assert area == pytest.approx(roc_auc(scores, positive), abs=1e-12)
    # All tied: the diagonal, one step.
    fpr, tpr = roc_curve(np.ones(4), [True, False, True, False])
    np.testing.assert_allclose(fpr, [0, 1])
    np.testing.assert_allclose(tpr, [0, 1])
    assert roc_curve([1.0, 2.0], [True, True])[0].size == 0


def test_roc_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="positive"):
        roc_auc([1, 2, 3], [True, False])
    with pytest.raises(ValueError, match="positive"):
        roc_auc([1, 2, 3], [1.0, np.nan, 0.0])  # unsimulated NaN outcome passed as a label
    with pytest.raises(ValueError, match="scores"):
        roc_curve(np.zeros((2, 2)), np.zeros((2, 2), bool))


# Plots and their numbers ----------------------------------------------------------------------


def test_every_png_is_written_under_its_fixed_name(plots):
    names = {p.name for p in plots.paths}
    assert names == {f"quality_{q}.png" for q in DEFAULT_PREDICTORS} | set(FILE_NAMES.values())
    for path in plots.paths:
        assert path.parent == plots.out_dir
        assert_png(path)


def test_quality_separation_equals_recomputed(records, plots):
    sim = records.sim_success
    simulated = np.isfinite(sim)
    held, failed = simulated & (sim == 1.0), simulated & (sim == 0.0)
    for name in DEFAULT_PREDICTORS:
        q = records.qualities[name]
        s = plots.separation[name]
        assert s.quality == name
        assert s.auc == pytest.approx(brute_force_auc(q[simulated], held[simulated]), abs=1e-12)
        assert plots.roc_auc[name] == s.auc
        assert (s.n_success, s.n_failure) == (held.sum(), failed.sum())
        assert s.median_success == pytest.approx(np.median(q[held]))
        assert s.median_failure == pytest.approx(np.median(q[failed]))
        fc = brute_force_auc(q, records.fc_stable)
        assert s.auc_force_closure == pytest.approx(fc, abs=1e-12)
        assert plots.roc_auc_force_closure[name] == pytest.approx(fc, abs=1e-12)
        assert (s.n_fc_passing, s.n_fc_failing) == (
            records.fc_stable.sum(),
            (~records.fc_stable).sum(),
        )
        stable = simulated & records.fc_stable
        given_stable = brute_force_auc(q[stable], held[stable])
        assert s.auc_given_stable == pytest.approx(given_stable, abs=1e-12)
        assert plots.roc_auc_given_stable[name] == s.auc_given_stable
        assert (s.n_stable_success, s.n_stable_failure) == (
            (held & records.fc_stable).sum(),
            (failed & records.fc_stable).sum(),
        )
    # The known separation: Q(G) predicts success, and the robust margin is 1 for the label.
    assert plots.separation["q_volume"].auc > 0.7
    assert plots.roc_auc_force_closure["robust_margin"] == 1.0


def test_confusion_counts_equal_masks(records, plots):
    sim = records.sim_success
    held, failed = sim == 1.0, sim == 0.0
    stable = records.fc_stable
    c = plots.confusion
    assert c.tp == np.sum(stable & held) and c.fp == np.sum(stable & failed)
    assert c.fn == np.sum(~stable & held) and c.tn == np.sum(~stable & failed)
    assert c.n == np.isfinite(sim).sum()
    assert c.agreement == pytest.approx((c.tp + c.tn) / c.n)
    assert c.success_given_stable == pytest.approx(np.mean(sim[stable & np.isfinite(sim)]))


def test_residual_summary_equals_recomputed(records, plots):
    r, stable, sim = records.residual, records.fc_stable, records.sim_success
    s = plots.residuals
    assert (s.n_passing, s.n_failing) == (stable.sum(), (~stable).sum())
    assert s.median_passing == pytest.approx(np.median(r[stable]))
    assert s.median_failing == pytest.approx(np.median(r[~stable]))
    assert s.median_success == pytest.approx(np.median(r[sim == 1.0]))
    assert s.median_failure == pytest.approx(np.median(r[sim == 0.0]))
    assert s.n_clipped == np.sum(r < s.floor) >= 3
    assert s.threshold == records.threshold


def test_category_fractions(plots):
    assert plots.category_fraction["bucket"] == pytest.approx(1800 / 40000)
    assert plots.category_fraction["chair"] == pytest.approx(0.25)
    assert np.isnan(plots.category_fraction["tray"])  # nothing labelled


def test_summary_is_json(plots):
    summary = json.loads(json.dumps(plots.to_dict(), allow_nan=False))
    assert summary["files"]["roc"] == "roc.png"
    assert summary["category_fraction"]["tray"] is None
    assert summary["confusion"]["tp"] == plots.confusion.tp
    assert summary["separation"]["q_volume"]["auc"] == pytest.approx(
        plots.separation["q_volume"].auc
    )


def test_single_plots_return_what_write_returns(records, plots, tmp_path):
    assert plot_quality_distributions(records, tmp_path / "q.png") == plots.separation["q_volume"]
    aucs = plot_roc_curves(records, tmp_path / "roc.png", ("q_volume", "min_singular"))
    assert aucs == {k: plots.roc_auc[k] for k in ("q_volume", "min_singular")}
    assert plot_confusion_matrix(records, tmp_path / "c.png") == plots.confusion
    assert plot_residual_distributions(records, tmp_path / "r.png") == plots.residuals
    fractions = plot_category_passing(CATEGORIES, tmp_path / "k.png")
    np.testing.assert_equal(fractions, plots.category_fraction)  # NaN equals NaN here
    for name in ("q.png", "roc.png", "c.png", "r.png", "k.png"):
        assert_png(tmp_path / name)


def test_no_pyplot_figures_left_open(plots):
    import matplotlib.pyplot as plt

    assert plt.get_fignums() == []


# Degenerate and bad input -----------------------------------------------------------------------


def test_no_simulated_pairs_still_writes_every_picture(tmp_path):
    records = synthetic_records(n=200, seed=3, simulated=0)
    plots = write_stability_plots(records, [], tmp_path)
    for path in plots.paths:
        assert_png(path, min_ink=0.005)
    assert all(np.isnan(v) for v in plots.roc_auc.values())
    assert all(np.isfinite(v) for v in plots.roc_auc_force_closure.values())
    assert np.isnan(plots.separation["q_volume"].auc)
    assert plots.separation["q_volume"].n_success == 0
    assert (plots.confusion.n, np.isnan(plots.confusion.agreement)) == (0, True)
    assert np.isnan(plots.residuals.median_success)
    assert plots.category_fraction == {}
    json.dumps(plots.to_dict(), allow_nan=False)


def test_one_class_only(tmp_path):
    records = synthetic_records(n=200, seed=4, simulated=120)
    records.sim_success = np.where(np.isfinite(records.sim_success), 1.0, np.nan)  # all held
    aucs = plot_roc_curves(records, tmp_path / "roc.png")
    assert all(np.isnan(v) for v in aucs.values())
    separation = plot_quality_distributions(records, tmp_path / "q.png")
    assert np.isnan(separation.auc) and separation.n_failure == 0
    assert separation.median_success == pytest.approx(
        np.median(records.qualities["q_volume"][records.simulated])
    )
    confusion = plot_confusion_matrix(records, tmp_path / "c.png")
    assert confusion.fp == confusion.tn == 0
    assert confusion.agreement == pytest.approx(np.mean(records.fc_stable[records.simulated]))
    for name in ("roc.png", "q.png", "c.png"):
        assert_png(tmp_path / name, min_ink=0.005)


def test_empty_records_and_missing_metrics(tmp_path):
    empty = PairRecords(
        object_name=np.zeros(0, object),
        category=np.zeros(0, object),
        fc_stable=np.zeros(0, bool),
        residual=np.zeros(0),
    )
    plots = write_stability_plots(empty, [CategoryCounts("mesh", 1, 0, 0)], tmp_path)
    for path in plots.paths:
        assert_png(path, min_ink=0.002)
    assert np.isnan(plots.separation["q_volume"].auc)
    assert plots.residuals.n_passing == 0 and np.isnan(plots.residuals.median_passing)
    assert np.isnan(plots.category_fraction["mesh"])
    json.dumps(plots.to_dict(), allow_nan=False)


def test_bad_input_names_the_argument(records, tmp_path):
    with pytest.raises(ValueError, match="quality"):
        plot_quality_distributions(records, tmp_path / "x.png", quality="epsilon")
    with pytest.raises(ValueError, match="predictors"):
        plot_roc_curves(records, tmp_path / "x.png", ("q_volume", "grasp_score"))
    with pytest.raises(ValueError, match="against"):
        plot_roc_curves(records, tmp_path / "x.png", against="labels")
    with pytest.raises(ValueError, match="floor"):
        plot_residual_distributions(records, tmp_path / "x.png", floor=0.0)
    with pytest.raises(ValueError, match="counts"):
        plot_category_passing([CATEGORIES[0], CATEGORIES[0]], tmp_path / "x.png")
    with pytest.raises(ValueError, match="counts"):
        plot_category_passing([("bucket", 1, 2, 3)], tmp_path / "x.png")
    with pytest.raises(ValueError, match="sim_success"):  # records.py checks the lengths
        PairRecords(
            object_name=np.zeros(2, object),
            category=np.zeros(2, object),
            fc_stable=np.zeros(2, bool),
            residual=np.zeros(2),
            sim_success=np.zeros(3),
        )


# analysis/stability_plots.py ------------------------------------------------------------------


def _write_file(path, *, category: str, n: int, seed: int, counts: dict, sim: bool) -> None:
    from drake_grasp.dataset.writer import ObjectRecord, write_object_file

    r = synthetic_records(n=n, seed=seed, simulated=n // 2)
    qualities = dict(r.qualities)
    if sim:
        qualities["sim_success"] = r.sim_success
    write_object_file(
        path,
        ObjectRecord(
            object_file=category,
            scale=1.0,
            mass=1.0,
            com=np.zeros(3),
            friction=0.4,
            category=category,
            gripper_names=("panda_hand", "panda_hand"),
            max_width=np.array([0.08, 0.08]),
            grip_force=np.array([70.0, 70.0]),
            grasps=np.tile(np.eye(4), (n, 2, 1, 1)),
            contact_points=np.zeros((n, 4, 3)),
            contact_normals=np.zeros((n, 4, 3)),
            contact_forces=np.zeros((n, 4, 3)),
            loss_values=r.residual,
            stable=r.fc_stable,
            qualities=qualities,
            config={"build": {"labels": {"preset": "physical"}}},
            counts=counts,
        ),
    )


def test_analysis_script_on_data_set_files(tmp_path, capsys):
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "analysis" / "stability_plots.py"
    spec = importlib.util.spec_from_file_location("analysis_stability_plots", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    data = tmp_path / "data"
    counts = {"pairs_labelled": 5000, "pairs_passing": 700, "solver_paths": {}}
    _write_file(data / "bucket_s0.h5", category="bucket", n=80, seed=5, counts=counts, sim=True)
    _write_file(data / "chair_s0.h5", category="chair", n=60, seed=6, counts={}, sim=False)
    assert module.main([str(data), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "kept pairs only" in printed and "chair_s0" in printed  # chair has no counts
    # Every AUC is printed with its interval and the class sizes behind it.
    bucket = synthetic_records(n=80, seed=5, simulated=40)
    held = bucket.sim_success == 1
    q = bucket.qualities["q_volume"]
    sim = np.isfinite(bucket.sim_success) & np.isfinite(q)
    auc = brute_force_auc(q[sim], held[sim])
    n_pos, n_neg = int((held & sim).sum()), int((~held & sim).sum())
    low, high = module.auc_interval(auc, n_pos, n_neg)
    (line,) = [x for x in printed.splitlines() if x.startswith("q_volume ")]
    assert f"{auc:.3f} [{low:.3f}, {high:.3f}] ({n_pos}/{n_neg})" in line
    summary = json.loads((tmp_path / "out" / "stability_plots.json").read_text())
    assert summary["category_fraction"]["bucket"] == pytest.approx(700 / 5000)
    chair = synthetic_records(n=60, seed=6, simulated=30)
    assert summary["category_fraction"]["chair"] == pytest.approx(np.mean(chair.fc_stable))
    # Only the bucket file has simulation results: the confusion counts are its.
    bucket = synthetic_records(n=80, seed=5, simulated=40)
    assert summary["confusion"]["n"] == 40
    assert summary["confusion"]["tp"] == np.sum(bucket.fc_stable & (bucket.sim_success == 1))
    for name in summary["files"].values():
        assert_png(tmp_path / "out" / name)
