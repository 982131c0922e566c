"""learning.held_out: the learners' side of the held-out experiments."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import h5py
import pytest

torch = pytest.importorskip("torch")

import learning  # noqa: E402
from drake_grasp.evaluation.cache_keys import file_digest, read_cached  # noqa: E402
from drake_grasp.evaluation.held_out import evaluation_key, regions_digest  # noqa: E402
from learning.held_out import (  # noqa: E402
    budget_line,
    chamfer_key,
    checkpoint_digest,
    generated_by,
    held_out_regions,
    write_generated,
)
from learning.registry import shipped_checkpoint  # noqa: E402
from learning.training.checkpoints import read_checkpoint, save_checkpoint  # noqa: E402

EVALUATIONS = Path(__file__).resolve().parent.parent / "analysis" / "cgdf_held_out" / "evaluations"


@pytest.mark.parametrize(
    ("stem", "category", "seed"), [("bar_s100", "bar", 100), ("tray_s100", "tray", 100)]
)
def test_regions_are_the_ones_the_committed_evaluations_are_keyed_by(stem, category, seed):
    _, config, _ = learning.load_checkpoint(shipped_checkpoint("cgdf"))
    data = SimpleNamespace(category=category, object_seed=seed)
    regions = held_out_regions(data, config, 0)
    assert [r.shape for r in regions] == [(config.sampler.part_points, 3)] * 2
    pairs = json.loads((EVALUATIONS / "cgdf_regions" / f"{stem}.json").read_text())["key"]
    singles = json.loads((EVALUATIONS / "cgdf_guided" / f"{stem}.json").read_text())["key"]
    # Pairs are scored against both regions, the guided singles against the first alone.
    assert regions_digest(regions) == pairs["regions"]
    assert regions_digest(regions[:1]) == singles["regions"]


def test_budget_line_reads_the_checkpoint_record():
    line = budget_line(shipped_checkpoint("cgdf"))
    steps = read_checkpoint(shipped_checkpoint("cgdf"))["step"]
    assert line.startswith("CGDF `small` checkpoint `cgdf_small.pt` (sha256 ")
    assert f"{steps} steps of 2 objects x 128 grasps" in line and "(120 files)" in line
    # A head stage's line also gives the backbone it was trained on (most of the budget).
    record = read_checkpoint(shipped_checkpoint("dagdiff"))["backbone_record"]
    line = budget_line(shipped_checkpoint("dagdiff"))
    assert "2000 steps of 2 objects x 64 pairs" in line
    assert line.endswith(
        f"its fc stage on a frozen backbone of {record['step']} steps, "
        f"{record['train_seconds'] / 60:.1f} min"
    )


def test_a_file_of_another_check_or_checkpoint_is_sampled_again(tmp_path):
    from learning.cgdf.generate import generate

    checked, raw = tmp_path / "checked.h5", tmp_path / "raw.h5"
    ckpt = shipped_checkpoint("cgdf")
    generate(ckpt, object="bar", n=2, seed=0, out=checked)
    generate(ckpt, object="bar", n=2, seed=0, out=raw, raw=True)
    assert generated_by(checked, ckpt) and generated_by(raw, ckpt)
    assert not generated_by(checked, shipped_checkpoint("se3dif"))
    # A checked file written before centring (its record has no "centred") is stale.
    with h5py.File(checked, "r+") as f:
        config = json.loads(f["meta/config"][()])
        del config["check"]["centred"], f["meta/config"]
        f["meta/config"] = json.dumps(config)
    assert not generated_by(checked, ckpt)
    assert not generated_by(tmp_path / "missing.h5", ckpt)


def test_region_methods_need_regions(tmp_path):
    data = SimpleNamespace(category="bar", object_seed=100, path=str(tmp_path / "bar_s100.h5"))
    with pytest.raises(ValueError, match="cgdf_regions samples on target regions"):
        write_generated(
            data,
            tmp_path,
            None,
            checkpoints={"cgdf": shipped_checkpoint("cgdf")},
            methods={"cgdf_regions"},
            pairs=2,
            singles=0,
            seed=0,
        )


def test_checkpoint_digest_reads_weights_and_config_not_the_files_bytes(tmp_path):
    shipped = shipped_checkpoint("cgdf")
    record = read_checkpoint(shipped)
    resaved = save_checkpoint(tmp_path / "resaved.pt", record | {"train_seconds": 1.0})
    assert file_digest(resaved) != file_digest(shipped)
    assert checkpoint_digest(resaved) == checkpoint_digest(shipped)
    name = sorted(record["model"])[0]
    weights = dict(record["model"]) | {name: record["model"][name] + 1e-7}
    moved = save_checkpoint(tmp_path / "moved.pt", record | {"model": weights})
    assert checkpoint_digest(moved) != checkpoint_digest(shipped)
    config = record["config"] | {"preset": "other"}
    other = save_checkpoint(tmp_path / "other.pt", record | {"config": config})
    assert checkpoint_digest(other) != checkpoint_digest(shipped)


@pytest.mark.parametrize(
    ("method", "learner", "count"),
    # Both from the checkpoints of issue 25's item 4 on the held-out instances of seed 100.
    [("cgdf_chamfer", "cgdf", 12), ("se3dif_chamfer", "se3dif", 12)],
)
def test_the_committed_chamfer_records_are_hits_for_the_shipped_checkpoints(method, learner, count):
    key = chamfer_key(shipped_checkpoint(learner), seed=0)
    records = sorted((EVALUATIONS / method).glob("*.json"))
    assert len(records) == count
    assert all(read_cached(path, key).hit for path in records)


def test_a_file_sampled_again_from_the_shipped_checkpoint_reads_its_committed_record(tmp_path):
    # The committed record was keyed by the bytes of a file sampled from the checkpoint before
    # its re-save; the file sampled today from the shipped one has other bytes (its checkpoint's
    # path and sha256) and the same poses, so the record is read back, not evaluated again.
    _, config, _ = learning.load_checkpoint(shipped_checkpoint("cgdf"))
    data = SimpleNamespace(category="bar", object_seed=100, path=str(tmp_path / "bar_s100.h5"))
    regions = held_out_regions(data, config, 0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as the scripts sample (two threads sum in another order)
    try:
        files = write_generated(
            data,
            tmp_path,
            regions,
            checkpoints={"cgdf": shipped_checkpoint("cgdf")},
            methods={"cgdf_farthest"},
            pairs=20,
            singles=0,
            seed=0,
        )
    finally:
        torch.set_num_threads(threads)
    record = EVALUATIONS / "cgdf_farthest" / "bar_s100.json"
    found = read_cached(record, evaluation_key(files["cgdf_farthest"], regions, seed=0))
    if found.reason == "grasps changed":
        # Every other part of the key matched (a miss names each part that changed): this
        # environment's libraries sample other poses from the same checkpoint and cloud seed
        # (seen in a venv made on 2026-12-23: numpy 2.4.6, scipy 1.17.1, trimesh 5.2.5, torch
        # 2.13.0), so the record cannot be read.
        pytest.skip("the shipped CGDF samples other poses here than when the record was keyed")
    # The record was scored from the shipped checkpoint under the label of record (issue 23's
    # object tilt included), so the file sampled again here reads it back.
    assert found.hit, found.reason
    with h5py.File(files["cgdf_farthest"], "r") as f:
        assert found.record["pairs"] == len(f["grasps/grasps"])
