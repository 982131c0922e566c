"""CGDF end to end at ``tiny`` size: data, training, resume after SIGKILL, sampling, evaluation.

One small data set (the library bar, dimension seeds 0 and 1, about 5 s to build) serves every
test here.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
import trimesh

import drake_grasp as dg
from drake_grasp.cli import main
from drake_grasp.dataset import read_grasp_file
from drake_grasp.dataset.generated import GeneratedGrasps, write_generated_file
from drake_grasp.evaluation import evaluate_file
from drake_grasp.evaluation.sources import load_source
from drake_grasp.objects import export_object
from drake_grasp.poses import grasp_centers
from learning.cgdf.config import config_from_dict, load_config, preset_config
from learning.cgdf.generate import generate
from learning.cgdf.spec import build_model, draw_step, step_losses
from learning.data.objects import CACHE_FOLDER, ObjectDataset
from learning.generation.regions import TargetRegion
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint, train

torch.set_num_threads(1)
REPOSITORY = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def data(bar_learning_data):
    return bar_learning_data


@pytest.fixture(scope="module")
def tiny_yaml(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "tiny.yaml"
    path.write_text("preset: tiny\ntrain: {checkpoint_steps: 10}\n")
    return path


@pytest.fixture(scope="module")
def trained(data, tiny_yaml, tmp_path_factory):
    """A 100-step tiny run (its losses are the reference of the resume tests)."""
    out = tmp_path_factory.mktemp("run100")
    return train(data, out=out, config=tiny_yaml, steps=100, seed=0, progress=False)


def test_dataset_serves_the_passing_pairs_grasps_and_true_sdf(data):
    config = preset_config("tiny").data
    dataset = ObjectDataset(data, config, split="all")
    assert dataset.gripper == "panda_hand" and len(dataset) == 2
    obj = dataset.objects[0]
    with h5py.File(data / "bar_s0.h5") as f:  # an independent read of the file
        pairs = f["grasps/grasps"][()][f["grasps/fc_passing_indices"][()]]
    expected = np.unique(pairs.reshape(-1, 16).round(12), axis=0)
    assert len(obj.grasps) == len(expected)
    np.testing.assert_allclose(np.unique(obj.grasps.reshape(-1, 16).round(12), axis=0), expected)
    mesh = dg.load_object("bar", seed=0).mesh
    # SDF: beyond the bounds is outside (> 0); |sdf| is at most the distance to surface samples.
    outside = np.any((obj.sdf_points < mesh.bounds[0]) | (obj.sdf_points > mesh.bounds[1]), 1)
    assert outside.any() and (obj.sdf[outside] > 0).all() and (obj.sdf < 0).any()
    samples, _ = trimesh.sample.sample_surface(mesh, 20000, seed=0)
    nearest = np.linalg.norm(obj.sdf_points[:200, None] - samples[None], axis=-1).min(1)
    assert (np.abs(obj.sdf[:200]) <= nearest + 1e-9).all()
    assert np.median(nearest - np.abs(obj.sdf[:200])) < 0.005
    np.testing.assert_allclose(
        trimesh.proximity.closest_point(mesh, obj.surface[:50])[1], 0, atol=1e-9
    )
    # The cache beside the data set is read back as it was written.
    cached = sorted((data / CACHE_FOLDER).glob("bar_s0.*.npz"))
    assert len(cached) == 1
    again = ObjectDataset(data, config, split="all").objects[0]
    np.testing.assert_array_equal(again.sdf, obj.sdf)


def test_draws_are_centred_and_rotated_about_z(data):
    config = preset_config("tiny").data
    dataset = ObjectDataset(data, config, split="all")
    plain = ObjectDataset(
        data, config.__class__(**{**vars(config), "augment": "none"}), split="all"
    )
    a = dataset.draw(0, np.random.default_rng(5))
    b = plain.draw(0, np.random.default_rng(5))
    np.testing.assert_allclose(a["cloud"].mean(0), 0, atol=1e-6)
    # A rotation about z keeps z and the distances between cloud, grasps and SDF points.
    np.testing.assert_allclose(a["cloud"][:, 2], b["cloud"][:, 2], atol=1e-6)
    np.testing.assert_allclose(a["grasps"][:, 2, 3], b["grasps"][:, 2, 3], atol=1e-6)
    d_a = torch.cdist(a["grasps"][:, :3, 3], a["cloud"])
    np.testing.assert_allclose(d_a, torch.cdist(b["grasps"][:, :3, 3], b["cloud"]), atol=1e-5)
    np.testing.assert_allclose(a["sdf"], b["sdf"])
    assert not torch.allclose(a["cloud"], b["cloud"], atol=1e-3)


def test_splits_are_by_object_seed(data):
    config = preset_config("tiny").data
    config.held_out_seeds = [1]
    train_set = ObjectDataset(data, config, split="train")
    held_out = ObjectDataset(data, config, split="held_out")
    assert [o.name for o in train_set.objects] == ["bar_s0"]
    assert [o.name for o in held_out.objects] == ["bar_s1"]
    config.held_out_seeds = [0, 1]
    with pytest.raises(ValueError, match="no train object"):
        ObjectDataset(data, config, split="train")


def test_yaml_config_overrides_a_preset(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("preset: small\nsampler: {steps: 7}\ntrain: {sdf_clip: [-1.0, 0.1]}\n")
    config = load_config(path)
    assert config.preset == "small" and config.sampler.steps == 7
    assert config.train.sdf_clip == (-1.0, 0.1)
    assert config.model.c_dim == preset_config("small").model.c_dim
    assert config_from_dict(config.to_dict()) == config
    path.write_text("preset: tiny\nmodel: {c_dimm: 3}\n")
    with pytest.raises(ValueError, match="c_dimm"):
        load_config(path)


def test_training_lowers_the_loss(data, trained, tiny_yaml):
    config = load_config(tiny_yaml)
    dataset = ObjectDataset(data, config.data, split="train")
    batch = draw_step(dataset, config, 123, 0, range(8))  # a fixed evaluation batch
    torch.manual_seed(0)
    initial = build_model(config, dataset.gripper).eval()
    final, _, state = load_checkpoint(trained.checkpoint)
    before = [float(v.detach()) for v in step_losses(initial, batch, config)]
    after = [float(v.detach()) for v in step_losses(final, batch, config)]
    assert after[0] < 0.95 * before[0]
    # The SDF term carries the drop at this size: over 100-300 tiny steps the denoising term
    # stays within noise of its start (2.0457 -> 2.0459 on this batch, 2026-12-16), whatever
    # the translation scale; the small run's curve (learning/checkpoints/README.md) shows it fall.
    assert after[2] < 0.9 * before[2]
    assert trained.losses.shape == (100, 3) and state["step"] == 100
    assert state["dataset_hash"] == dataset.hash and state["gripper"] == "panda_hand"
    assert state["config"] == config.to_dict() and state["seed"] == 0
    assert (Path(trained.checkpoint).parent / "loss_curve.png").stat().st_size > 1000


def test_resume_continues_the_same_loss_curve(data, trained, tiny_yaml, tmp_path):
    first = train(data, out=tmp_path, config=tiny_yaml, steps=40, seed=0, progress=False)
    resumed = train(data, out=tmp_path, steps=70, resume=True, seed=0, progress=False)
    np.testing.assert_array_equal(first.losses, trained.losses[:40])
    np.testing.assert_array_equal(resumed.losses, trained.losses[:70])
    with pytest.raises(ValueError, match="seed"):
        train(data, out=tmp_path, steps=80, resume=True, seed=1, progress=False)


def test_a_run_killed_with_sigkill_resumes_with_the_same_losses(data, trained, tiny_yaml, tmp_path):
    command = [sys.executable, "-m", "drake_grasp.cli", "train", "cgdf", "--data", str(data)]
    command += ["--config", str(tiny_yaml), "--steps", "100000", "--out", str(tmp_path)]
    command += ["--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    process = subprocess.Popen(command, cwd=REPOSITORY, env=env, stderr=subprocess.PIPE)
    checkpoint = tmp_path / "checkpoint.pt"
    deadline = time.monotonic() + 120
    while not checkpoint.is_file() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert checkpoint.is_file(), process.stderr.read().decode()
    killed_at = read_checkpoint(checkpoint)["step"]
    assert killed_at % 10 == 0 and 10 <= killed_at < 90
    assert not list(tmp_path.glob(".checkpoint*"))  # no temporary file under the final name
    resumed = train(data, out=tmp_path, steps=killed_at + 10, resume=True, progress=False)
    np.testing.assert_array_equal(resumed.losses, trained.losses[: killed_at + 10])


def test_sampling_returns_valid_poses_deterministically(trained):
    a = generate(trained.checkpoint, object="bar", object_seed=0, n=12, seed=3, raw=True)
    b = generate(trained.checkpoint, object="bar", object_seed=0, n=12, seed=3, raw=True)
    c = generate(trained.checkpoint, object="bar", object_seed=0, n=12, seed=4, raw=True)
    np.testing.assert_array_equal(a.singles, b.singles)
    assert not np.allclose(a.singles, c.singles)
    R = a.singles[:, :3, :3]
    np.testing.assert_allclose(
        np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(a.singles[:, 3], np.broadcast_to([0, 0, 0, 1.0], (12, 4)))
    assert np.isfinite(a.energy).all()


def test_part_guided_generation_writes_the_part_and_pairs(trained, tmp_path):
    out = tmp_path / "g.h5"
    result = generate(
        trained.checkpoint, object="bar", n=6, pairs=True, target_region="0,0,0", out=out, raw=True
    )
    assert result.part.shape == (preset_config("tiny").sampler.part_points, 3)
    with h5py.File(out) as f:
        meta = json.loads(f["meta/config"][()])
        assert meta["part_guided"] and meta["generator"] == "cgdf"
        assert meta["checkpoint_steps"] == 100 and len(meta["checkpoint_sha256"]) == 64
        assert f["singles/transforms"].shape == (12, 4, 4)
        assert f["grasps/grasps"].shape[1:] == (2, 4, 4)


def test_two_target_regions_give_pairs_across_them(trained, tmp_path):
    gripper = dg.load_gripper("panda_hand")
    bar = dg.load_object("bar")
    low, high = bar.mesh.bounds
    ends = [
        np.where(np.arange(3) == np.argmax(high - low), v, 0.5 * (low + high)) for v in (low, high)
    ]
    regions = [TargetRegion(centre=end) for end in ends]
    out = tmp_path / "two.h5"
    result = generate(
        trained.checkpoint, object="bar", n=8, pairs=True, target_region=regions, out=out, raw=True
    )
    parts = [r.part(result.cloud, preset_config("tiny").sampler.part_points) for r in regions]
    assert len(result.singles) == 16 and len(result.pairs) > 0
    # Each pair's left grasp was sampled on the first region, its right on the second: part
    # guidance starts each region's chains about its part, at opposite ends of the bar.
    centres = grasp_centers(result.pairs, gripper.tcp_offset)
    for arm in (0, 1):
        d = [np.linalg.norm(centres[:, arm, None] - p[None], axis=-1).min(1) for p in parts]
        assert (d[arm] < d[1 - arm]).mean() >= 0.75
    with h5py.File(out) as f:
        assert json.loads(f["meta/config"][()])["pairs"] == "regions"
    with pytest.raises(ValueError, match="need --pairs"):
        generate(trained.checkpoint, object="bar", n=4, target_region=regions)


def test_region_filter_keeps_only_grasps_near_the_part(trained):
    gripper = dg.load_gripper("panda_hand")
    unguided = generate(trained.checkpoint, object="bar", n=24, raw=True)
    centres = unguided.singles[:, :3, 3] + gripper.tcp_offset * unguided.singles[:, :3, 2]
    # A region on the object (generate refuses one off it) at the cloud point nearest to the
    # sample nearest to the object: the filter keeps (at least) that sample.
    distance = np.linalg.norm(centres[:, None] - unguided.cloud[None], axis=-1)
    first = int(np.argmin(distance.min(1)))
    region = TargetRegion(points=unguided.cloud[[int(np.argmin(distance[first]))]])
    result = generate(
        trained.checkpoint, object="bar", n=24, target_region=region, region_mode="filter", raw=True
    )
    near = np.linalg.norm(centres[:, None] - region.points[None], axis=-1).min(1) <= 0.06
    assert near[first]
    np.testing.assert_array_equal(result.singles, unguided.singles[near])


def test_generated_file_is_read_and_scored_like_the_data_set(data, tmp_path, capsys):
    ours = read_grasp_file(data / "bar_s0.h5")
    pairs = ours.X_WG[:6]
    path = write_generated_file(
        tmp_path / "gen.h5",
        GeneratedGrasps(
            object_file="bar",
            object_seed=0,
            category="bar",
            gripper_names=("panda_hand", "panda_hand"),
            pairs=pairs,
            pairs_energy=np.arange(6.0),
            singles=ours.singles[:4],
            config={"generator": "test"},
        ),
    )
    read = read_grasp_file(path)
    assert read.format == "generated" and read.dual_arm
    np.testing.assert_array_equal(read.X_WG, pairs)
    np.testing.assert_array_equal(read.qualities["energy"], np.arange(6.0))
    np.testing.assert_array_equal(read.singles, ours.singles[:4])
    # The same pairs score the same through the generated file and through the data set file.
    generated = evaluate_file(path, metrics=("fce", "gcr"))
    original = evaluate_file(data / "bar_s0.h5", metrics=("fce", "gcr"), limit=6)
    for metric in ("fce", "gcr"):
        assert generated.rates[metric].count == original.rates[metric].count
        assert generated.rates[metric].total == 6
    assert generated.rates["fce"].count > 0
    assert main(["evaluate", str(path), "--metrics", "fce,gcr", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)


def test_generated_file_with_a_mesh_and_a_scale(tmp_path):
    obj = dg.load_object("bar", seed=0)
    mesh_mm = obj.mesh.copy()
    mesh_mm.apply_scale(1000.0)
    mesh_mm.export(tmp_path / "bar_mm.obj")
    X = np.eye(4)[None]
    path = write_generated_file(
        tmp_path / "g.h5",
        GeneratedGrasps(
            object_file=str(tmp_path / "bar_mm.obj"),
            scale=0.001,
            category="mesh",
            gripper_names=("panda_hand", "robotiq_2f85"),
            singles=X,
        ),
    )
    source = load_source(path)
    np.testing.assert_allclose(source.obj.mesh.bounds, obj.mesh.bounds, atol=1e-9)
    assert source.gripper_names == ("panda_hand", "robotiq_2f85")
    assert not read_grasp_file(path).dual_arm
    with pytest.raises(ValueError, match="singles"):
        write_generated_file(tmp_path / "bad.h5", GeneratedGrasps("bar", ("a", "b")))
    export_object(obj, tmp_path / "bar.obj")  # a plain export also resolves (scale 1)
    write_generated_file(
        tmp_path / "g1.h5",
        GeneratedGrasps(str(tmp_path / "bar.obj"), ("panda_hand",) * 2, category="mesh", singles=X),
    )
    np.testing.assert_allclose(load_source(tmp_path / "g1.h5").obj.mesh.bounds, obj.mesh.bounds)


def test_commands_train_generate_evaluate(data, tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "cgdf", "--data", str(data), "--config", "tiny", "--steps", "3"]
    assert main(argv + ["--out", str(run), "--no-progress"]) == 0
    out = tmp_path / "g.h5"
    argv = ["generate", "cgdf", "--ckpt", str(run / "checkpoint.pt"), "--object", "bar"]
    assert main(argv + ["--n", "4", "--pairs", "--out", str(out)]) == 0
    assert main(["evaluate", str(out), "--metrics", "gcr", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report  # the evaluator read the file, found the bar and scored its pairs
    assert main(argv + ["--n", "4", "--scale", "2", "--out", str(out)]) == 2
    argv = ["train", "cgdf", "--data", str(tmp_path / "nothing"), "--out", str(run)]
    assert main(argv) == 2


def test_torchrun_with_two_gloo_processes_gives_the_one_process_loss_curve(data, tmp_path):
    config = tmp_path / "ddp.yaml"
    config.write_text("preset: tiny\ntrain: {objects_per_batch: 4}\n")  # dropout 0 in tiny
    torchrun = Path(sys.executable).with_name("torchrun")
    args = ["train", "cgdf", "--data", str(data), "--config", str(config), "--steps", "4"]
    args += ["--no-progress"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    command = [str(torchrun), "--standalone", "--nproc-per-node", "2"]  # a free port
    command += ["-m", "drake_grasp.cli", *args, "--out", str(tmp_path / "two")]
    done = subprocess.run(command, cwd=REPOSITORY, env=env, capture_output=True, timeout=120)
    assert done.returncode == 0, done.stderr.decode()[-2000:]
    one = train(data, out=tmp_path / "one", config=config, steps=4, progress=False)
    two = read_checkpoint(tmp_path / "two" / "checkpoint.pt")
    assert two["world_size"] == 2
    # Gradients summed in another order: equal to float32 rounding, not bit for bit.
    np.testing.assert_allclose(np.array(two["losses"]), one.losses, rtol=1e-5)


def test_a_release_sets_sampler_fields_records_them_and_refuses_unknown_ones(trained, tmp_path):
    from learning.training.loop import release_checkpoint

    first = release_checkpoint(trained.checkpoint, tmp_path / "a.pt", command="drake-grasp x")
    again = release_checkpoint(first, tmp_path / "b.pt", sampler={"energy_quantile": 0.5})
    record = read_checkpoint(again)
    assert (
        record["released_from"] == trained.checkpoint.name and record["command"] == "drake-grasp x"
    )
    assert record["sampler_set_at_release"] == {"energy_quantile": 0.5}
    _, config, _ = load_checkpoint(again, learner="cgdf")
    assert config.sampler.energy_quantile == 0.5
    np.testing.assert_array_equal(
        record["model"]["energy_head.0.bias"], read_checkpoint(first)["model"]["energy_head.0.bias"]
    )
    with pytest.raises(ValueError, match="unknown field 'energy_quantil'"):
        release_checkpoint(first, tmp_path / "c.pt", sampler={"energy_quantil": 0.5})
    with pytest.raises(ValueError, match="rotation_update"):
        release_checkpoint(first, tmp_path / "c.pt", sampler={"rotation_update": "sideways"})
    assert not (tmp_path / "c.pt").exists()


def test_generate_from_a_bare_cloud_is_scored_with_a_mesh(trained, tmp_path, capsys):
    obj = dg.load_object("bar", seed=0)
    export_object(obj, tmp_path / "bar.obj")
    points, _ = trimesh.sample.sample_surface(obj.mesh, 300, seed=np.random.default_rng(0))
    np.save(tmp_path / "cloud.npy", points)
    out = tmp_path / "g.h5"
    argv = ["generate", "cgdf", "--ckpt", str(trained.checkpoint), "--points"]
    assert main(argv + [str(tmp_path / "cloud.npy"), "--n", "3", "--out", str(out)]) == 0
    assert main(["evaluate", str(out), "--metrics", "gcr"]) == 2  # no object: needs --mesh
    assert "--mesh" in capsys.readouterr().err
    argv = ["evaluate", str(out), "--metrics", "gcr", "--mesh", str(tmp_path / "bar.obj")]
    assert main(argv + ["--json"]) == 0


def test_released_checkpoint_generates_the_same_grasps_and_cannot_resume(trained, tmp_path):
    from learning.training.loop import release_checkpoint

    state = read_checkpoint(trained.checkpoint)
    assert state["train_seconds"] > 0 and "CPU" in state["machine"]
    released = release_checkpoint(trained.checkpoint, tmp_path / "r.pt", command="drake-grasp x")
    assert released.stat().st_size < trained.checkpoint.stat().st_size
    record = read_checkpoint(released)
    assert "optimizer" not in record and record["command"] == "drake-grasp x"
    assert record["step"] == 100 and record["losses"].shape == (100, 3)
    a = generate(trained.checkpoint, object="bar", n=5, seed=3)
    b = generate(released, object="bar", n=5, seed=3)
    np.testing.assert_array_equal(a.singles, b.singles)
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(released.read_bytes())
    with pytest.raises(ValueError, match="released"):
        train(trained.checkpoint.parent, out=run, steps=101, resume=True, progress=False)


def test_the_shipped_small_checkpoint_generates_on_a_library_object(tmp_path, capsys):
    from learning.registry import shipped_checkpoint

    SHIPPED_CHECKPOINT = shipped_checkpoint("cgdf")
    record = read_checkpoint(SHIPPED_CHECKPOINT)
    assert record["config"]["preset"] == "small" and "optimizer" not in record
    assert SHIPPED_CHECKPOINT.stat().st_size < 8 * 2**20
    assert record["command"].startswith("drake-grasp train cgdf")
    out = tmp_path / "g.h5"
    argv = ["generate", "cgdf", "--object", "bucket", "--n", "4", "--out", str(out)]
    assert main(argv + ["--threads", "1"]) == 0
    with h5py.File(out) as f:
        X = f["singles/transforms"][()]
        meta = json.loads(f["meta/config"][()])
    assert X.shape == (4, 4, 4) and meta["checkpoint"].endswith("cgdf_small.pt")
    R = X[:, :3, :3]
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-9)


def test_the_shipped_se3dif_checkpoint_generates_without_a_ckpt(tmp_path):
    from learning.registry import shipped_checkpoint

    record = read_checkpoint(shipped_checkpoint("se3dif"))
    assert record["learner"] == "se3dif" and record["config"]["model"]["encoder"] == "global"
    out = tmp_path / "s.h5"
    argv = ["generate", "se3dif", "--object", "bar", "--n", "3", "--threads", "1"]
    assert main(argv + ["--out", str(out)]) == 0
    with h5py.File(out) as f:
        assert json.loads(f["meta/config"][()])["generator"] == "se3dif"


@pytest.mark.parametrize("learner", ["vcgs", "dagdiff"])
def test_the_shipped_pair_learner_checkpoints_generate_without_a_ckpt(learner, tmp_path):
    from learning.registry import shipped_checkpoint

    record = read_checkpoint(shipped_checkpoint(learner))
    assert record["learner"] == learner and record["config"]["preset"] == "small"
    assert "optimizer" not in record  # released: weights only
    if learner == "dagdiff":
        # The FC stage ships (the recipe trains no collision head); its record names the
        # backbone run it was trained on.
        assert record["config"]["stage"] == "fc"
        assert record["backbone_record"]["learner"] == "dagdiff"
        assert record["backbone_record"]["step"] > 0
    out = tmp_path / f"{learner}.h5"
    argv = ["generate", learner, "--object", "bar", "--n", "3", "--threads", "1"]
    argv += ["--pairs"] if learner == "vcgs" else []
    assert main(argv + ["--out", str(out)]) == 0
    data = read_grasp_file(out)
    with h5py.File(out) as f:
        config = json.loads(f["meta/config"][()])
    assert config["generator"] == learner
    assert config["checkpoint"] == str(shipped_checkpoint(learner))
    X = np.asarray(data.X_WG)
    assert X.shape[1:] == (2, 4, 4) and 0 < len(X) <= 3 and np.isfinite(X).all()
    R = X[..., :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9
    )
