"""Data set files: our writer (atomic, byte-identical), readers of each published layout, loader."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import trimesh

from drake_grasp.dataset import (
    PARTIAL_SUFFIX,
    GraspSampleLoader,
    ObjectRecord,
    read_grasp_file,
    write_object_file,
)


def _poses(n: int, rng, dual: bool = True) -> np.ndarray:
    X = np.tile(np.eye(4), (n, 2, 1, 1) if dual else (n, 1, 1))
    X[..., :3, 3] = rng.normal(size=X[..., :3, 3].shape)
    return X


def _record(n: int = 6, seed: int = 0) -> ObjectRecord:
    rng = np.random.default_rng(seed)
    stable = np.arange(n) % 2 == 0
    return ObjectRecord(
        object_file="bucket",
        scale=1.0,
        mass=2.0,
        com=np.array([0.0, 0.0, 0.1]),
        friction=0.4,
        category="bucket",
        gripper_names=("panda_hand", "robotiq_2f85"),
        max_width=np.array([0.08, 0.085]),
        grip_force=np.array([70.0, 100.0]),
        grasps=_poses(n, rng),
        contact_points=rng.normal(size=(n, 4, 3)),
        contact_normals=rng.normal(size=(n, 4, 3)),
        contact_forces=rng.normal(size=(n, 4, 3)),
        loss_values=rng.random(n),
        stable=stable,
        qualities={"q_volume": rng.random(n), "rank": np.full(n, 6)},
        singles_transforms=_poses(5, rng, dual=False),
        singles_contact_points=np.zeros((5, 2, 3)),
        singles_contact_normals=np.zeros((5, 2, 3)),
        singles_arm=np.zeros(5, np.int8),
        point_cloud=rng.normal(size=(50, 3)),
        config={"seed": 0, "preset": "physical"},
    )


def test_our_file_round_trips_and_is_byte_identical(tmp_path):
    record = _record()
    a = write_object_file(tmp_path / "a.h5", record)
    b = write_object_file(tmp_path / "b.h5", record)
    assert a.read_bytes() == b.read_bytes()
    assert not list(tmp_path.glob(f"*{PARTIAL_SUFFIX}"))
    data = read_grasp_file(a)
    assert data.format == "drake_grasp" and data.dual_arm and len(data) == 6
    np.testing.assert_array_equal(data.X_WG, record.grasps)
    np.testing.assert_array_equal(data.labels, record.stable)
    np.testing.assert_array_equal(data.contact_normals, record.contact_normals)
    np.testing.assert_array_equal(data.qualities["q_volume"], record.qualities["q_volume"])
    assert data.object_file == "bucket" and data.mass == 2.0 and data.config["seed"] == 0
    with h5py.File(a, "r") as f:
        np.testing.assert_array_equal(f["grasps/fc_passing_indices"][()], [0, 2, 4])
        np.testing.assert_array_equal(f["grasps/fc_failed_indices"][()], [1, 3, 5])
        assert [s.decode() for s in f["gripper/names"][()]] == ["panda_hand", "robotiq_2f85"]


def test_a_failed_write_leaves_no_file_under_the_final_name(tmp_path, monkeypatch):
    import drake_grasp.dataset.writer as writer

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(writer.os, "replace", boom)
    with pytest.raises(OSError):
        write_object_file(tmp_path / "x.h5", _record())
    assert not (tmp_path / "x.h5").exists()


def test_reads_a_dg16m_file(tmp_path):
    rng = np.random.default_rng(1)
    path = tmp_path / "dg16m.h5"
    with h5py.File(path, "w") as f:
        f["grasps/grasps"] = _poses(5, rng)
        f["grasps/contact_points"] = rng.normal(size=(5, 4, 3))
        f["grasps/contact_forces"] = rng.normal(size=(5, 4, 3))
        f["grasps/loss_values"] = rng.random(5)
        f["grasps/fc_passing_indices"] = np.array([1, 3])
        f["grasps/fc_failed_indices"] = np.array([0, 2, 4])
        f["object/file"] = "meshes/chair/abc.obj"
        f["object/scale"] = 0.5
        f["object/mass"] = 6.0
        f["object/com"] = np.array([0.1, 0.2, 0.3])
    data = read_grasp_file(path)
    assert data.format == "dg16m" and len(data) == 5 and data.scale == 0.5
    np.testing.assert_array_equal(data.labels, [False, True, False, True, False])
    np.testing.assert_array_equal(data.com, [0.1, 0.2, 0.3])
    assert data.contact_forces.shape == (5, 4, 3) and data.loss_values.shape == (5,)


def test_reads_a_da2_file(tmp_path):
    rng = np.random.default_rng(2)
    path = tmp_path / "da2.h5"
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = _poses(4, rng)
        f["grasps/qualities/Force_closure"] = np.array([[1.0], [0.0], [1.0], [0.0]])
        f["grasps/qualities/Dexterity"] = rng.random((4, 1))
        f["grasps/qualities/Torque_optimization"] = rng.random((4, 1))
        f["object/file"] = "meshes/x.obj"
        f["object/scale"] = 2.0
    data = read_grasp_file(path)
    assert data.format == "da2" and data.dual_arm and np.isnan(data.mass)
    np.testing.assert_array_equal(data.labels, [True, False, True, False])
    assert set(data.qualities) == {"Force_closure", "Dexterity", "Torque_optimization"}


def test_reads_an_acronym_file(tmp_path):
    rng = np.random.default_rng(3)
    path = tmp_path / "acronym.h5"
    with h5py.File(path, "w") as f:
        f["grasps/transforms"] = _poses(3, rng, dual=False)
        f["grasps/qualities/flex/object_in_gripper"] = np.array([1, 0, 1])
        f["object/file"] = "meshes/y.obj"
        f["object/scale"] = 0.01
        f["object/mass"] = 0.3
    data = read_grasp_file(path)
    assert data.format == "acronym" and not data.dual_arm and data.X_WG.shape == (3, 4, 4)
    np.testing.assert_array_equal(data.labels, [True, False, True])
    assert "flex/object_in_gripper" in data.qualities


def test_unknown_files_are_named(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["something"] = 1
    with pytest.raises(ValueError, match="other.h5"):
        read_grasp_file(path)
    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"not hdf5")
    with pytest.raises(ValueError, match="junk.h5"):
        read_grasp_file(junk)
    with pytest.raises(FileNotFoundError):
        read_grasp_file(tmp_path / "missing.h5")


def test_loader_yields_point_clouds_pairs_and_labels(tmp_path):
    ours = write_object_file(tmp_path / "ours.h5", _record())
    trimesh.creation.box((1.0, 1.0, 1.0)).export(tmp_path / "y.obj")
    with h5py.File(tmp_path / "acronym.h5", "w") as f:
        f["grasps/transforms"] = _poses(3, np.random.default_rng(0), dual=False)
        f["grasps/qualities/flex/object_in_gripper"] = np.array([1, 0, 1])
        f["object/file"] = "y.obj"
        f["object/scale"] = 0.1
    loader = GraspSampleLoader(
        [ours, tmp_path / "acronym.h5"], num_points=100, seed=0, mesh_root=tmp_path
    )
    samples = list(loader)
    assert len(samples) == 9
    assert samples[0].points.shape == (100, 3) and samples[0].X_WG.shape == (2, 4, 4)
    assert [s.label for s in samples[:6]] == [True, False] * 3
    assert "q_volume" in samples[0].qualities
    assert samples[-1].X_WG.shape == (4, 4)
    assert np.abs(samples[-1].points).max() <= 0.05 + 1e-9  # the box at scale 0.1
    again = list(GraspSampleLoader([ours], num_points=100, seed=0))
    np.testing.assert_array_equal(again[0].points, samples[0].points)
