"""``generate`` checks its inputs before sampling and says what it did; ``evaluate`` checks the
object of a generated file (issue 24, items 5, 7, 9, 10, 12, 14 and 15).

The shipped ``small`` checkpoints serve every test (no training); where a check must come
before any sampling, the sampler is replaced by one that fails the test if it is reached.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import trimesh

import drake_grasp as dg
import learning.cgdf.generate as cgdf_generate
import learning.generation.single_arm as single_arm
from drake_grasp.cli import main
from drake_grasp.dataset.generated import mesh_sha256, read_target_regions
from drake_grasp.evaluation import evaluate_file
from drake_grasp.objects import export_object
from learning.cgdf.generate import generate
from learning.generation.inputs import MIN_CLOUD_SHARE
from learning.generation.objects import GenerationObject, generation_object
from learning.generation.output import write_generation
from learning.generation.single_arm import single_arm_result

torch.set_num_threads(1)
GENERATE = ["generate", "cgdf", "--threads", "1", "--no-progress"]


def meta_of(path) -> dict:
    with h5py.File(path) as f:
        return json.loads(f["meta/config"][()])


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("drake-grasp: error: ")
    return err[0]


@pytest.fixture
def no_sampling(monkeypatch):
    """Makes reaching the sampler fail the test: the checks must come before it."""

    def sampler(*args, **kwargs):
        raise AssertionError("sampling started before the input was checked")

    monkeypatch.setattr(cgdf_generate, "sample_grasps", sampler)


@pytest.fixture(scope="module")
def bucket_cloud():
    mesh = dg.load_object("bucket").mesh
    points, _ = trimesh.sample.sample_surface(mesh, 1000, seed=np.random.default_rng(0))
    return np.asarray(points)


# Item 14 and item 9's second half: the output is checked first and never replaced unasked.


def test_an_existing_out_is_kept_without_overwrite(tmp_path, capsys):
    out = tmp_path / "g.h5"
    argv = [*GENERATE, "--object", "bar", "--n", "2", "--out", str(out)]
    assert main(argv) == 0
    before = out.read_bytes()
    capsys.readouterr()
    assert main([*argv[:-4], "--n", "3", "--out", str(out)]) == 2
    assert "exists; pass --overwrite" in one_error_line(capsys)
    assert out.read_bytes() == before
    assert main([*argv[:-4], "--n", "3", "--out", str(out), "--overwrite"]) == 0
    assert meta_of(out)["n"] == 3


@pytest.mark.parametrize("where", ["folder", "below_a_file"])
def test_an_out_that_cannot_be_written_is_refused_before_sampling(
    where, tmp_path, capsys, no_sampling
):
    (tmp_path / "a_file").write_text("x")
    out = tmp_path if where == "folder" else tmp_path / "a_file" / "g.h5"
    assert main([*GENERATE, "--object", "bar", "--n", "2", "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert "--out" in line and ("is a folder" in line or "is a file" in line)
    with pytest.raises(OSError, match="--out"):
        generate(None, object="bar", n=2, out=out)


# Item 7: a single-arm checkpoint's gripper.


def test_a_gripper_the_checkpoint_was_not_trained_for_is_refused(tmp_path, capsys, no_sampling):
    for learner in ("cgdf", "vcgs"):
        argv = ["generate", learner, "--object", "bar", "--n", "2", "--no-progress"]
        argv += ["--gripper", "robotiq_2f85", "robotiq_2f85", "--out", str(tmp_path / "g.h5")]
        assert main(argv) == 2
        line = one_error_line(capsys)
        assert "--gripper robotiq_2f85 robotiq_2f85" in line
        assert "trained for panda_hand only" in line
    assert not (tmp_path / "g.h5").exists()


def test_the_checkpoint_gripper_may_be_named(tmp_path):
    out = tmp_path / "g.h5"
    argv = [*GENERATE, "--object", "bar", "--n", "2", "--gripper", "panda_hand", "panda_hand"]
    assert main([*argv, "--out", str(out)]) == 0
    with h5py.File(out) as f:
        assert [n.decode() for n in f["gripper/names"][()]] == ["panda_hand", "panda_hand"]


# Item 10: a --points cloud is checked as a mesh is.


@pytest.mark.parametrize(
    "case, expected",
    [
        ("millimetres", "is in millimetres"),
        ("five_points", "has 5 points; the model expects 1000 and accepts at least 250"),
        ("nan_row", "has 1 of 1000 rows with NaN or inf"),
        ("inf_row", "has 1 of 1000 rows with NaN or inf"),
        ("two_columns", "has shape (1000, 2); expected (P, 3)"),
        ("not_npy", "cannot be read as a .npy array"),
        ("missing", "does not exist"),
    ],
)
def test_a_points_cloud_that_cannot_be_used_is_refused(
    case, expected, bucket_cloud, tmp_path, capsys, no_sampling
):
    cloud = bucket_cloud.copy()
    path = tmp_path / f"{case}.npy"
    if case == "millimetres":
        np.save(path, cloud * 1000)
    elif case == "five_points":
        np.save(path, cloud[:5])
    elif case in ("nan_row", "inf_row"):
        cloud[7, 1] = np.nan if case == "nan_row" else np.inf
        np.save(path, cloud)
    elif case == "two_columns":
        np.save(path, cloud[:, :2])
    elif case == "not_npy":
        path.write_text("0 0 0\n")
    out = tmp_path / "g.h5"
    assert main([*GENERATE, "--points", str(path), "--n", "2", "--out", str(out)]) == 2
    line = one_error_line(capsys)
    assert f"--points '{path}'" in line and expected in line
    assert not out.exists()


def test_the_smallest_cloud_accepted_is_stated_and_used(bucket_cloud):
    minimum = int(np.ceil(MIN_CLOUD_SHARE * 1000))
    source = generation_object(points=bucket_cloud[:minimum], num_points=1000, seed=0)
    assert len(source.cloud) == minimum and source.mesh_sha256 == ""
    with pytest.raises(ValueError, match=f"accepts at least {minimum}"):
        generation_object(points=bucket_cloud[: minimum - 1], num_points=1000, seed=0)


# Item 12: target regions are checked, stored, and give TG from the file alone.


@pytest.mark.parametrize(
    "region, expected",
    [
        ("10,0,0", "9.83 m outside the object's bounding box"),
        ("nan,0,0", "has NaN or inf coordinates"),
        ("0,0,0.1,inf", "has NaN or inf coordinates"),
        ("far_points.npy", "m from the object, more than 0.06 m (TG's threshold)"),
    ],
)
def test_a_target_region_off_the_object_or_not_finite_is_refused(
    region, expected, bucket_cloud, tmp_path, capsys, no_sampling
):
    if region.endswith(".npy"):
        points = bucket_cloud[:20].copy()
        points[3] += [0.0, 2.0, 0.0]  # one point 2 m off a bucket of ~0.3 m
        region = str(tmp_path / region)
        np.save(region, points)
    argv = [*GENERATE, "--object", "bucket", "--n", "2", f"--target-region={region}"]
    assert main([*argv, "--out", str(tmp_path / "g.h5")]) == 2
    line = one_error_line(capsys)
    assert expected in line, line


def test_the_target_region_is_stored_and_evaluate_computes_tg_from_it(tmp_path, capsys):
    out = tmp_path / "g.h5"
    # The middle of the empty bucket: a seed point whose nearest cloud points are its floor.
    argv = [*GENERATE, "--object", "bucket", "--n", "3", "--target-region", "0,0,0.1", "--raw"]
    assert main([*argv, "--out", str(out)]) == 0
    (stored,) = read_target_regions(out)
    assert stored.shape == (100, 3) and meta_of(out)["regions"] == 1
    from_file = evaluate_file(out, metrics=("tg",))
    given = evaluate_file(out, metrics=("tg",), target_regions=[stored])
    assert from_file.rates["tg"].total == 3
    assert from_file.rates["tg"].count == given.rates["tg"].count
    np.testing.assert_array_equal(from_file.outcomes.tg_distance, given.outcomes.tg_distance)
    assert any("stored target region" in note for note in from_file.notes)
    # Without a stored region TG stays "not computed", as before.
    capsys.readouterr()
    plain = tmp_path / "plain.h5"
    assert main([*GENERATE, "--object", "bucket", "--n", "2", "--out", str(plain)]) == 0
    assert read_target_regions(plain) == []
    assert evaluate_file(plain, metrics=("tg",)).rates["tg"].total == 0


# Item 9: fewer pairs than asked are said, with the reason, on stderr and in the file.


def test_fewer_pairs_than_asked_are_said_in_the_result_and_the_file(tmp_path):
    gripper = dg.load_gripper("panda_hand")
    cloud = dg.load_object("bar").mesh.vertices
    source = GenerationObject(np.asarray(cloud), "bar_s0", "bar", 0, "bar", 1.0)
    X = np.repeat(np.eye(4)[None], 4, axis=0)  # four copies of one grasp: every pair collides

    def sample_part(part, seed):
        return X, np.zeros(4), 4

    out = tmp_path / "g.h5"
    result = single_arm_result(
        sample_part,
        [],
        seed=0,
        source=source,
        gripper=gripper,
        n=2,
        pairs=True,
        regions=2,
        out=out,
        meta={},
    )
    assert len(result.pairs) == 0
    assert result.shortfall.startswith("only 0 of 2 pairs: the 4 grasps kept of 4 sampled")
    meta = meta_of(out)
    assert (meta["pairs_asked"], meta["pairs_made"]) == (2, 0)
    assert meta["pairs_short"] == result.shortfall


def test_the_command_says_when_it_made_fewer_pairs(tmp_path, capsys, monkeypatch):
    pair_singles = single_arm.pair_singles

    def one_pair(*args, **kwargs):
        X, energy = pair_singles(*args, **kwargs)
        return X[:1], energy[:1]

    monkeypatch.setattr(single_arm, "pair_singles", one_pair)
    out = tmp_path / "g.h5"
    argv = [*GENERATE, "--object", "bar", "--n", "3", "--pairs", "--raw", "--out", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    # The shipped recipe keeps the lowest-energy quarter: 6 singles kept of 24 chains.
    assert "drake-grasp: generate: only 1 of 3 pairs: the 6 grasps kept of 24 sampled" in err
    meta = meta_of(out)
    assert (meta["pairs_asked"], meta["pairs_made"]) == (3, 1)
    assert "1 pairs ->" in err


# Item 15: sampling in bounded chunks, with progress and the cost said up front.


def test_sampling_in_chunks_gives_the_count_asked_and_one_random_stream(capsys):
    # The CGDF shipped until issue 25's item 4 keeps every chain, so n grasps are n chains.
    older = Path(__file__).resolve().parent / "fixtures" / "cgdf_small_2026_12_16.pt"
    chunked = generate(older, object="bar", n=7, chunk=3, progress=True, raw=True)
    err = capsys.readouterr().err
    assert "7 grasps to sample, 3 at a time (3 chunks)" in err
    assert "the first 3 grasps took" in err and "for the other 4" in err
    X = chunked.singles
    assert X.shape == (7, 4, 4) and np.isfinite(X).all() and np.isfinite(chunked.energy).all()
    R = X[:, :3, :3]
    np.testing.assert_allclose(
        R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)
    # One generator runs through the chunks: the first chunk is the batch of its size alone.
    first = generate(older, object="bar", n=3, raw=True)
    np.testing.assert_array_equal(X[:3], first.singles)
    assert not np.allclose(X[3:6], first.singles)
    assert "chunks" not in capsys.readouterr().err  # one chunk: nothing said


def test_dagdiff_samples_in_chunks_too(tmp_path):
    from learning.dagdiff.generate import generate as generate_pairs

    # The checked path runs at least sampler.checked_chains (1,024) chains whatever n: chunks of
    # 512 make two of them (chunks of 2, as this test had before that pool, took 412 s).
    out = tmp_path / "d.h5"
    result = generate_pairs(None, object="bar", n=3, chunk=512, out=out)
    assert result.pairs.shape == (3, 2, 4, 4) and np.isfinite(result.pairs).all()
    assert result.shortfall is None
    meta = meta_of(out)
    assert meta["chunk"] == 512 and (meta["pairs_asked"], meta["pairs_made"]) == (3, 3)


def test_the_sampler_precision_is_dagdiffs_and_reaches_its_sampler(tmp_path, capsys, monkeypatch):
    import learning.dagdiff.generate as dagdiff_generate
    from drake_grasp.commands.generate import SAMPLER_PRECISIONS
    from learning.dagdiff.config import SAMPLER_PRECISIONS as CONFIG_PRECISIONS

    assert SAMPLER_PRECISIONS == CONFIG_PRECISIONS
    argv = ["generate", "cgdf", "--object", "bar", "--n", "2", "--precision", "bfloat16"]
    assert main([*argv, "--out", str(tmp_path / "c.h5")]) == 2
    assert "--precision" in one_error_line(capsys)
    seen = []
    sample_chains = dagdiff_generate.sample_chains

    def recorded(*args, **kwargs):
        seen.append(kwargs["config"].sampler.precision)
        return sample_chains(*args, **kwargs)

    monkeypatch.setattr(dagdiff_generate, "sample_chains", recorded)
    out = tmp_path / "d.h5"
    argv = ["generate", "dagdiff", "--object", "bar", "--n", "2", "--raw", "--chunk", "8"]
    assert main([*argv, "--precision", "bfloat16", "--no-progress", "--out", str(out)]) == 0
    assert set(seen) == {"bfloat16"} and meta_of(out)["sampler"]["precision"] == "bfloat16"


# Item 5: the mesh's hash and scale are stored; evaluate refuses another mesh.


def write_on_mesh(tmp_path, mesh_path, *, scale=None, name="g.h5"):
    """A generated file of one far-away grasp on ``mesh_path`` (no sampling needed)."""
    source = generation_object(mesh=mesh_path, scale=scale, num_points=50, seed=0)
    X = np.eye(4)
    X[:3, 3] = [2.0, 0.0, 0.0]
    return write_generation(tmp_path / name, source, ("panda_hand",) * 2, {}, singles=X[None])


@pytest.fixture
def meshes(tmp_path):
    folder = tmp_path / "meshes"
    folder.mkdir()
    bucket = export_object(dg.load_object("bucket"), folder / "bucket.obj")
    tray = export_object(dg.load_object("tray"), folder / "tray.obj")
    return bucket, tray


def test_a_generated_file_stores_the_mesh_hash_and_scale(tmp_path, meshes):
    bucket, _ = meshes
    path = write_on_mesh(tmp_path, bucket)
    stored = meta_of(path)["object"]
    assert stored["scale"] == 1.0
    assert stored["mesh_sha256"] == mesh_sha256(dg.load_object(bucket).mesh)
    assert len(stored["mesh_sha256"]) == 64
    library = generation_object(object="bucket", num_points=50, seed=0)
    assert library.mesh_sha256 == mesh_sha256(dg.load_object("bucket").mesh)
    assert library.mesh_sha256 != stored["mesh_sha256"]  # the export is repaired on reading


def test_evaluate_refuses_another_mesh_unless_allowed(tmp_path, meshes, capsys):
    bucket, tray = meshes
    path = write_on_mesh(tmp_path, bucket)
    assert evaluate_file(path, metrics=("gcr",)).notes == [
        "single-arm generated file: grasps of the left gripper (panda_hand) alone; FCE and "
        "GSR not applicable"
    ]
    assert evaluate_file(path, metrics=("gcr",), mesh=bucket).rates["gcr"].total == 1
    with pytest.raises(ValueError, match="is not the mesh its grasps were generated on"):
        evaluate_file(path, metrics=("gcr",), mesh=tray)
    argv = ["evaluate", str(path), "--metrics", "gcr", "--no-progress", "--mesh", str(tray)]
    assert main(argv) == 2
    line = one_error_line(capsys)
    assert "--allow-mesh-mismatch" in line and str(tray) in line
    assert main([*argv, "--allow-mesh-mismatch"]) == 0
    captured = capsys.readouterr()
    assert "drake-grasp: warning: mesh mismatch allowed" in captured.err
    assert "mesh mismatch allowed" in captured.out  # the row's note
    # Another scale of the same file is another mesh.
    with pytest.raises(ValueError, match="at scale 1"):
        evaluate_file(path, metrics=("gcr",), mesh=bucket, mesh_overrides={"scale": 0.5})


def test_a_changed_mesh_next_to_the_file_is_refused(tmp_path, meshes):
    bucket, tray = meshes
    beside = tmp_path / "b.obj"
    beside.write_bytes(bucket.read_bytes())
    path = write_on_mesh(tmp_path, beside)
    assert evaluate_file(path, metrics=("gcr",)).rates["gcr"].total == 1
    beside.write_bytes(tray.read_bytes())  # another b.obj, as the issue found one
    with pytest.raises(ValueError, match="'b.obj'|b.obj' is not the mesh"):
        evaluate_file(path, metrics=("gcr",))


def test_a_file_without_a_mesh_hash_is_evaluated_with_a_note(tmp_path, meshes):
    bucket, tray = meshes
    path = write_on_mesh(tmp_path, bucket)
    with h5py.File(path, "r+") as f:  # as an older file: no hash
        meta = json.loads(f["meta/config"][()])
        del meta["object"]["mesh_sha256"]
        del f["meta/config"]
        f.create_dataset("meta/config", data=json.dumps(meta), dtype=h5py.string_dtype())
    row = evaluate_file(path, metrics=("gcr",), mesh=tray)
    assert row.rates["gcr"].total == 1
    assert "--mesh not checked: the file stores no mesh hash (an older file)" in row.notes
    assert not any("not checked" in n for n in evaluate_file(path, metrics=("gcr",)).notes)
