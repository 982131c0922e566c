"""The fit gate (issue 25, item 1): its verdict, its zero-score loss, and a tiny CGDF that learns.

The tiny CGDF (``preset: tiny``) trained 400 steps on one object learns part of the score at
large t: measured on the library bar (seed 0, the learners' tiny data set), the loss ratio to a
zero score in 0.1 <= t < 1 went 1.000 (untrained) -> 0.993 (100 steps) -> 0.941 (200) -> 0.933
(300) -> 0.889 (400) -> 0.872 (600), while t < 0.01 stayed at 0.996-1.000 and the tiny sampler
(6 annealing steps) closed 0 of 64 samples at every step count: at this size the loss, not the
samples, is the gate's signal of learning.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from learning.diffusion.losses import denoising_loss
from learning.fit_gate import (
    T_BANDS,
    CheckpointFit,
    FitGate,
    LossBand,
    SampleScore,
    fit_gate,
    gate_objects,
    train_snapshots,
    zero_score_loss,
)
from learning.training.checkpoints import read_checkpoint

ANALYSIS = Path(__file__).resolve().parents[1] / "analysis"


def _fit(closing: int, singles: int = 10, pairs: int = 0, colliding: int = 0, seconds=0.0):
    score = SampleScore("box", singles, closing, pairs, colliding)
    return CheckpointFit("ckpt", 0, seconds, [score], None)


def test_the_verdict_holds_over_the_last_three_checkpoints_only():
    good, bad = _fit(9), _fit(7)
    assert FitGate("cgdf", "single-arm", [bad, good, good, good], ["box"], 10, 0).passed
    # One lucky checkpoint, or a late drop, is not a fit.
    assert not FitGate("cgdf", "single-arm", [bad, bad, good], ["box"], 10, 0).passed
    assert not FitGate("cgdf", "single-arm", [good, good, good, bad], ["box"], 10, 0).passed
    # 8 of 10 is the threshold itself (>= 80 %).
    assert FitGate("cgdf", "single-arm", [_fit(8)], ["box"], 10, 0).passed


def test_a_dual_arm_learner_is_judged_by_its_pair_collision_rate():
    clear_pairs = _fit(2, singles=20, pairs=10, colliding=1)  # few singles close, GCR 10 %
    colliding_pairs = _fit(20, singles=20, pairs=10, colliding=2)
    assert FitGate("dagdiff", "dual-arm", [clear_pairs], ["box"], 10, 0).passed
    assert not FitGate("dagdiff", "dual-arm", [colliding_pairs], ["box"], 10, 0).passed


def test_the_zero_score_loss_is_the_denoising_loss_of_a_constant_energy():
    generator = torch.Generator().manual_seed(0)
    t = torch.rand(3, 5, generator=generator) * 0.5 + 1e-3
    z = torch.randn(3, 5, 6, generator=generator)
    X = torch.eye(4).repeat(3, 5, 1, 1)
    X[..., :3, 3] = torch.randn(3, 5, 3, generator=generator)

    def constant(X_WG, t):
        return 0.0 * X_WG[..., 0, 3]  # depends on the pose, so autograd has a path: gradient 0

    expected = denoising_loss(constant, X, sigma=0.5, t=t, z=z, translation_scale=8.0)
    assert float(zero_score_loss(t, z, 0.5)) == pytest.approx(float(expected.detach()), rel=1e-5)
    band = LossBand(1e-3, 1e-2, model=0.5, zero=2.0, examples=15)
    assert band.ratio == 0.25 and band.label == "0.001 <= t < 0.01"


@pytest.fixture(scope="module")
def tiny_run(bar_learning_data, tmp_path_factory):
    """(the data file, checkpoints of a tiny CGDF on it after 0 and 400 steps)."""
    files = [bar_learning_data / "bar_s0.h5"]
    folder = tmp_path_factory.mktemp("tiny_run")
    config = folder / "tiny.yaml"
    config.write_text("preset: tiny\n")
    checkpoints = train_snapshots(files, folder / "run", (0, 400), config=str(config), threads=1)
    assert [p.name for p in checkpoints] == ["step_0.pt", "step_400.pt"]
    return files[0], checkpoints


def test_a_tiny_cgdf_trained_on_one_object_learns_the_score_the_untrained_one_lacks(tiny_run):
    data_file, checkpoints = tiny_run
    objects = gate_objects([data_file])
    assert [(o.name, o.category, o.object_seed) for o in objects] == [("bar_s0", "bar", 0)]
    # Given newest first: the gate orders checkpoints by training time.
    gate = fit_gate("cgdf", checkpoints[::-1], objects, n=16, loss_batches=8)
    untrained, trained = gate.checkpoints
    assert (untrained.step, trained.step) == (0, 400)
    assert untrained.singles == trained.singles == 16
    assert not gate.passed  # the tiny sampler does not close (module docstring)
    assert [(b.t_low, b.t_high) for b in trained.bands[1:]] == list(T_BANDS)
    # Same batches and same t for every checkpoint: the zero-score rows are identical.
    assert [b.zero for b in untrained.bands] == [b.zero for b in trained.bands]
    large_t = -1  # 0.1 <= t < 1
    assert untrained.bands[large_t].ratio == pytest.approx(1.0, abs=0.01)
    assert trained.bands[large_t].ratio < 0.95
    assert np.isfinite(gate.to_dict()["checkpoints"][1]["bands"][large_t]["ratio"])


def test_the_script_writes_the_records_and_keeps_the_pages_notes(tiny_run, tmp_path):
    data_file, checkpoints = tiny_run
    script = importlib.util.spec_from_file_location("fit_gate_script", ANALYSIS / "fit_gate.py")
    module = importlib.util.module_from_spec(script)
    script.loader.exec_module(module)
    out = tmp_path / "page"
    argv = ["--data", str(data_file.parent), "--objects", "bar_s0", "--learners", "cgdf"]
    argv += ["--ckpt", *map(str, checkpoints), "--n", "4", "--loss-batches", "1", "--out", str(out)]
    assert module.main(argv) == 0
    record = json.loads((out / "fit_gate_cgdf.json").read_text())
    assert [c["step"] for c in record["checkpoints"]] == [0, 400]
    assert record["objects"] == ["bar_s0"] and record["window_held"] == 2
    page = (out / "README.md").read_text()
    rows = [line for line in page.splitlines() if line.startswith("| CGDF | `")]
    assert len(rows) == 2 and "bar_s0 " in rows[0]
    assert "--data $DATA" in page and str(tmp_path) not in page  # no machine path on the page
    (out / "README.md").write_text(page + "\n## Notes\n\nmeasured by hand\n")
    assert module.main(argv) == 0
    assert (out / "README.md").read_text().endswith("\n## Notes\n\nmeasured by hand\n")
    assert (out / "fit_gate.png").stat().st_size > 0


def test_the_recipe_script_samples_trained_weights_under_another_sampler_only(tiny_run, tmp_path):
    data_file, checkpoints = tiny_run
    script = importlib.util.spec_from_file_location(
        "recipe_ablations_script", ANALYSIS / "recipe_ablations.py"
    )
    module = importlib.util.module_from_spec(script)
    script.loader.exec_module(module)
    configs, runs, out = tmp_path / "configs", tmp_path / "runs", tmp_path / "page"
    configs.mkdir()
    (configs / "tiny.yaml").write_text("preset: tiny\n")
    (configs / "tiny_chart.yaml").write_text("preset: tiny\nsampler: {rotation_update: chart}\n")
    (configs / "tiny_wider.yaml").write_text("preset: tiny\ndata: {grasps_per_object: 16}\n")
    (runs / "tiny" / "snapshots").mkdir(parents=True)
    for path in checkpoints:
        (runs / "tiny" / "snapshots" / path.name).write_bytes(path.read_bytes())
    argv = ["--data", str(data_file), "--runs", str(runs), "--configs", str(configs)]
    argv += ["--steps", "0", "400", "--n", "4", "--out", str(out), "--weights-of", "tiny"]
    assert module.main(argv + ["--variants", "tiny_chart"]) == 0
    record = json.loads((out / "tiny_chart.json").read_text())
    assert record["weights_of"] == "tiny" and record["preset"] == "tiny"
    assert record["changes"] == ["sampler.rotation_update: chart"]
    assert [c["step"] for c in record["checkpoints"]] == [0, 400]
    sampled = read_checkpoint(runs / "tiny_chart" / "sampler" / "step_400.pt")
    assert sampled["config"]["sampler"]["rotation_update"] == "chart"
    trained = read_checkpoint(checkpoints[1])
    assert all(torch.equal(v, trained["model"][k]) for k, v in sampled["model"].items())
    page = (out / "README.md").read_text().splitlines()
    row = next(line for line in page if "`tiny_chart`" in line)
    assert "weights of `tiny`" in row and "0 / 400" in row
    # Trained differently: not the same weights under another sampler.
    with pytest.raises(ValueError, match="beyond the sampler"):
        module.main(argv + ["--variants", "tiny_wider"])


def test_a_tiny_dagdiff_trained_on_one_object_learns_the_score_the_untrained_one_lacks(
    bar_learning_data, tmp_path
):
    # The same direction at DAGDiff's tiny size (its backbone stage, the FC head in its own
    # stage as in the small preset): the pair energy's loss at large t falls below a zero
    # score's, and the pairs are scored as pairs.
    files = [bar_learning_data / "bar_s0.h5"]
    config = tmp_path / "tiny.yaml"
    config.write_text("preset: tiny\nfc_stage: after\n")
    checkpoints = train_snapshots(
        files, tmp_path / "run", (0, 400), learner="dagdiff", config=str(config), threads=1
    )
    gate = fit_gate("dagdiff", checkpoints, gate_objects(files), n=8, loss_batches=8)
    untrained, trained = gate.checkpoints
    assert gate.kind == "dual-arm" and untrained.pairs == trained.pairs == 8
    assert [b.zero for b in untrained.bands] == [b.zero for b in trained.bands]
    assert untrained.bands[-1].ratio == pytest.approx(1.0, abs=0.01)
    assert trained.bands[-1].ratio < 0.95
