"""learning.held_out: the learners' side of the held-out experiments."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import pytest

pytest.importorskip("torch")

import learning  # noqa: E402
from drake_grasp.evaluation.held_out import regions_digest  # noqa: E402
from learning.held_out import budget_line, held_out_regions, write_generated  # noqa: E402
from learning.registry import shipped_checkpoint  # noqa: E402

EVALUATIONS = Path(__file__).resolve().parent.parent / "analysis" / "cgdf_held_out" / "evaluations"


@pytest.mark.parametrize(
    ("stem", "category", "seed"), [("bar_s100", "bar", 100), ("chair_s0", "chair", 0)]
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
    assert line.startswith("CGDF `small` checkpoint `cgdf_small.pt` (sha256 ")
    assert "8000 steps of 2 objects x 32 grasps" in line and "(120 files)" in line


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
