"""Caches keyed by what a measurement reads: a rebuilt file with other metadata hits, a changed
pose or label misses and says so; the one keyed JSON cache helper."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from drake_grasp.cli import main as cli
from drake_grasp.evaluation import cache_keys
from drake_grasp.evaluation.measurements import (
    MeasurementConfig,
    measure_file,
    measure_folder,
    measurement_key,
)
from drake_grasp.evaluation.sources import load_source
from drake_grasp.simulation import LiftConfig

# One lift: the cache's behaviour, not the lift, is under test.
TINY = MeasurementConfig(
    sim_pairs=1, table_pairs=2, table_sim_pairs=0, pairings=("random",), workers=1
)


@pytest.fixture(scope="module")
def data_file(tmp_path_factory) -> Path:
    """One small library object (the bar), Franka hands."""
    out = tmp_path_factory.mktemp("cache_data")
    argv = ["build", "--objects", "bar", "--singles", "20", "--max-passing", "10"]
    argv += ["--out", str(out), "--workers", "1", "--no-progress"]
    assert cli(argv) == 0
    (path,) = sorted(out.glob("*.h5"))
    return path


def _copy(path: Path, folder: Path, edit) -> Path:
    """A copy of the data set file (same stem, so the same cache record) edited by ``edit``."""
    folder.mkdir(parents=True, exist_ok=True)
    copy = folder / path.name
    shutil.copy(path, copy)
    with h5py.File(copy, "r+") as f:
        edit(f)
    return copy


def _new_metadata(f: h5py.File) -> None:
    # What a rebuild at a later commit changes: config fields and versions, not the arrays.
    config = json.loads(f["meta/config"][()])
    config["versions"] = {"drake_grasp": "9.9.9", "note": "rebuilt elsewhere"}
    config.setdefault("build", {})["a_field_added_later"] = 1
    del f["meta/config"]
    f["meta/config"] = json.dumps(config)
    # And which solver answered the labels (the tilt's batched certificate moved these).
    counts = json.loads(f["meta/counts"][()])
    counts["solver_paths"] = {"batched": 1, "tilt_primal": 2}
    del f["meta/counts"]
    f["meta/counts"] = json.dumps(counts)


def _other_counts(f: h5py.File) -> None:
    counts = json.loads(f["meta/counts"][()])
    counts["pairs_passing"] += 1
    del f["meta/counts"]
    f["meta/counts"] = json.dumps(counts)


def _moved_pose(f: h5py.File) -> None:
    grasps = f["grasps/grasps"][()]
    grasps[0, 0, 0, 3] += 1e-6  # one micrometre
    f["grasps/grasps"][...] = grasps


def _flipped_label(f: h5py.File) -> None:
    passing = f["grasps/fc_passing_indices"][()]
    failed = f["grasps/fc_failed_indices"][()]
    passing[0] = failed[0]
    f["grasps/fc_passing_indices"][...] = passing


def test_a_rebuild_with_other_metadata_hits_and_a_changed_pose_or_label_misses_naming_it(
    data_file, tmp_path
):
    cache = tmp_path / "objects"
    first, cached = measure_file(data_file, TINY, cache_dir=cache)
    assert not cached and (cache / f"{data_file.stem}.json").is_file()

    rebuilt = _copy(data_file, tmp_path / "rebuilt", _new_metadata)
    assert cache_keys.file_digest(rebuilt) != cache_keys.file_digest(data_file)
    again, cached = measure_file(rebuilt, TINY, cache_dir=cache)
    assert cached and again.key == first.key
    np.testing.assert_array_equal(again.sim_gsr, first.sim_gsr)

    for folder, edit, part in (
        ("moved", _moved_pose, "poses"),
        ("flip", _flipped_label, "labels"),
        ("counts", _other_counts, "counts"),
    ):
        changed = _copy(data_file, tmp_path / folder, edit)
        reasons: list[str] = []
        key = measurement_key(load_source(changed), TINY)
        assert cache_keys.changed_parts(first.key, key) == [part]
        # Measured again (into a scratch cache, so the first record stays for the next edit).
        scratch = tmp_path / f"scratch_{folder}"
        shutil.copytree(cache, scratch)
        _, cached = measure_file(changed, TINY, cache_dir=scratch, on_miss=reasons.append)
        assert not cached and reasons == [f"{part} changed"]


def test_folder_progress_names_the_changed_part_one_line_per_object(data_file, tmp_path):
    cache = tmp_path / "objects"
    measure_file(data_file, TINY, cache_dir=cache)
    changed = _copy(data_file, tmp_path / "flip", _flipped_label)
    lines, log = [], []
    measured = measure_folder(
        changed.parent, TINY, cache_dir=cache, progress=lines.append, log=log.append
    )
    assert measured.cached == [False]
    assert len(lines) == 1 and "(cache: labels changed)" in lines[0]
    assert log[0]["cache"] == "labels changed"


def test_a_record_of_the_whole_file_key_is_a_miss_that_says_so(data_file, tmp_path):
    cache = tmp_path / "objects"
    first, _ = measure_file(data_file, TINY, cache_dir=cache)
    record = json.loads((cache / f"{data_file.stem}.json").read_text())
    record["key"] = {"file_sha256": cache_keys.file_digest(data_file), "version": 2}
    (cache / f"{data_file.stem}.json").write_text(json.dumps(record))
    found = cache_keys.read_cached(cache / f"{data_file.stem}.json", first.key)
    assert not found.hit and found.reason == "cached with key version 2, now 3"


def test_digests_see_dtype_shape_and_values_and_mappings_in_any_order():
    a = np.arange(6, dtype=np.float64)
    assert cache_keys.array_digest(a) == cache_keys.array_digest(a.copy())
    assert cache_keys.array_digest(a) != cache_keys.array_digest(a.astype(np.float32))
    assert cache_keys.array_digest(a) != cache_keys.array_digest(a.reshape(2, 3))
    b = a.copy()
    b[3] = np.nextafter(b[3], 10.0)  # one unit in the last place
    assert cache_keys.array_digest(a) != cache_keys.array_digest(b)
    assert cache_keys.array_digest(None) != cache_keys.array_digest(np.zeros(0))
    forward, backward = {"x": a, "y": b}, {"y": b, "x": a}
    assert cache_keys.mapping_digest(forward) == cache_keys.mapping_digest(backward)
    assert cache_keys.mapping_digest({"x": a}) != cache_keys.mapping_digest({"z": a})
    assert cache_keys.value_digest({"a": 1, "b": [1.0, None]}) == cache_keys.value_digest(
        {"b": [1.0, None], "a": 1}
    )


def test_the_lift_key_ignores_sampled_output_ports_only():
    base = cache_keys.lift_physics_key(LiftConfig())
    sampled = LiftConfig().with_plant(use_sampled_output_ports=True)
    assert cache_keys.lift_physics_key(sampled) == base
    assert cache_keys.lift_physics_key(LiftConfig().with_plant(time_step=1e-3)) != base
    assert cache_keys.lift_physics_key(LiftConfig(hold_duration=2.0)) != base


def test_changed_parts_and_miss_reasons():
    key = {"version": 3, "poses": "a", "labels": "b"}
    assert cache_keys.changed_parts(key, dict(key)) == []
    assert cache_keys.changed_parts({**key, "labels": "c"}, key) == ["labels"]
    assert cache_keys.changed_parts({"version": 3, "old": 1}, key) == ["poses", "labels", "old"]
    assert cache_keys.miss_reason(None, key) == "no cached record"
    assert cache_keys.miss_reason({**key, "poses": "z"}, key) == "poses changed"
    assert cache_keys.miss_reason(key, key) == ""


def test_cached_record_computes_once_and_an_unreadable_record_is_recomputed(tmp_path):
    path = tmp_path / "c" / "r.json"
    calls = []

    def compute():
        calls.append(1)
        return {"key": {"version": 1, "x": "a"}, "value": len(calls)}

    key = {"version": 1, "x": "a"}
    assert cache_keys.cached_record(path, key, compute)["value"] == 1
    assert cache_keys.cached_record(path, key, compute)["value"] == 1 and len(calls) == 1
    assert path.read_text().endswith("}\n")
    path.write_text("{not json")
    found = cache_keys.read_cached(path, key)
    assert not found.hit and found.reason.startswith("cached record unreadable")
    assert cache_keys.cached_record(path, key, compute)["value"] == 2
    with pytest.raises(ValueError, match="no 'key'"):
        cache_keys.write_cached(tmp_path / "x.json", {"value": 1})


def test_float_digests_ignore_round_off_and_see_a_real_change():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(200, 4, 4))
    step = cache_keys.POSE_STEP
    # Round-off of the size two builds differ by (1e-17 m), and a tenth of a micrometre.
    noisy = X + rng.uniform(-1e-16, 1e-16, X.shape)
    assert cache_keys.grid_digest(noisy, step=step) == cache_keys.grid_digest(X, step=step)
    moved = X.copy()
    moved[7, 0, 3] += 1e-7
    assert cache_keys.grid_digest(moved, step=step) != cache_keys.grid_digest(X, step=step)
    q = np.abs(rng.normal(size=300)) * 50.0  # margins, N
    bits = cache_keys.QUALITY_BITS
    solver = q * (1.0 + rng.uniform(-1e-8, 1e-8, q.shape))  # a conic solver's tolerance
    assert cache_keys.significant_digest(solver, bits=bits) == cache_keys.significant_digest(
        q, bits=bits
    )
    rescaled = q.copy()
    rescaled[11] *= 1.01  # a change of definition moves a margin by far more
    assert cache_keys.significant_digest(rescaled, bits=bits) != cache_keys.significant_digest(
        q, bits=bits
    )
    special = [np.array([0.0]), np.array([np.nan]), np.array([np.inf]), np.array([-np.inf])]
    assert len({cache_keys.significant_digest(v, bits=bits) for v in special}) == 4
    assert len({cache_keys.grid_digest(v, step=step) for v in special}) == 4
    # Exactly a power of two, and the value just below it that rounds up to it: one spelling.
    below = np.nextafter(1.0, 0.0)
    assert cache_keys.significant_digest(np.array([below]), bits=bits) == (
        cache_keys.significant_digest(np.array([1.0]), bits=bits)
    )


def test_read_cached_parses_a_hit_and_misses_on_a_record_parse_cannot_read(tmp_path):
    path, key = tmp_path / "r.json", {"version": 1, "poses": "a"}
    cache_keys.write_cached(path, {"key": key, "value": 3})
    found = cache_keys.read_cached(path, key, parse=lambda record: record["value"] * 2)
    assert found.hit and found.value == 6 and found.record["value"] == 3
    assert cache_keys.read_cached(path, key).value == found.record
    found = cache_keys.read_cached(path, key, parse=lambda record: record["missing"])
    assert not found.hit and found.value is None
    assert found.reason.startswith("cached record unreadable")
    assert cache_keys.read_cached(path, {"version": 1, "poses": "b"}, parse=int).reason == (
        "poses changed"
    )


def test_a_keyed_measurement_record_that_cannot_be_read_is_measured_again(data_file, tmp_path):
    cache = tmp_path / "objects"
    first, _ = measure_file(data_file, TINY, cache_dir=cache)
    path = cache / f"{data_file.stem}.json"
    record = json.loads(path.read_text())
    del record["pairings"]  # the key matches, the body does not parse
    path.write_text(json.dumps(record))
    reasons: list[str] = []
    again, cached = measure_file(data_file, TINY, cache_dir=cache, on_miss=reasons.append)
    assert not cached and len(reasons) == 1 and reasons[0].startswith("cached record unreadable")
    assert again.key == first.key and "pairings" in json.loads(path.read_text())


def test_the_contact_grid_ignores_another_machines_round_off_over_a_whole_file():
    # A file's contacts: 4,000 pairs x 4 contacts x (point, normal), about 1e5 values. Drake's
    # queries on another machine moved them by about 1e-14 m (benchmarks/RESULTS.md,
    # 2026-12-25); here 1e-13, ten times that.
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.3, 0.3, size=(4000, 4, 3))
    normals = rng.normal(size=(4000, 4, 3))
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    noisy = [a + rng.uniform(-1e-13, 1e-13, a.shape) for a in (points, normals)]
    step = cache_keys.CONTACT_STEP
    assert cache_keys.grid_digest(*noisy, step=step) == cache_keys.grid_digest(
        points, normals, step=step
    )
    # On the pose grid the same noise crosses a grid line somewhere in the file.
    fine = cache_keys.POSE_STEP
    assert cache_keys.grid_digest(*noisy, step=fine) != cache_keys.grid_digest(
        points, normals, step=fine
    )
    # A contact model that moves one contact by a tenth of a millimetre is seen.
    moved = points.copy()
    moved[123, 2, 0] += 1e-4
    assert cache_keys.grid_digest(moved, normals, step=step) != cache_keys.grid_digest(
        points, normals, step=step
    )
