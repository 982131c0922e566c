"""SE(3)-DiF as a named learner at ``tiny`` size: presets, training, checkpoints, generation.

SE(3)-DiF is CGDF's model with the global encoder (one VN-PointNet code per cloud, no planes,
no U-Net); these tests check that the name picks that model and nothing else, and that a
checkpoint of one learner is never used as the other's. One small data set (the library bar,
dimension seeds 0 and 1, a few seconds to build) serves every test here.
"""

from __future__ import annotations

import dataclasses
import json

import h5py
import numpy as np
import pytest
import torch

import drake_grasp as dg
import learning
from drake_grasp.cli import main
from learning.cgdf.config import LEARNER_ENCODERS, PRESETS, load_config, preset_config
from learning.cgdf.generate import generate
from learning.cgdf.model import gripper_query_points
from learning.cgdf.spec import build_model
from learning.networks.encoders import GlobalEncoder, TriPlaneEncoder
from learning.registry import CHECKPOINTS, learner_spec
from learning.training.checkpoints import read_checkpoint
from learning.training.loop import load_checkpoint, train

torch.set_num_threads(1)
STEPS = 60


@pytest.fixture(scope="module")
def data(bar_learning_data):
    return bar_learning_data


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    """A tiny SE(3)-DiF run through the Python API."""
    out = tmp_path_factory.mktemp("se3dif_run")
    return learning.train(
        data, out=out, learner="se3dif", config="tiny", steps=STEPS, seed=0, progress=False
    )


@pytest.fixture(scope="module")
def cgdf_checkpoint(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("cgdf_run")
    return train(data, out=out, config="tiny", steps=2, progress=False).checkpoint


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_se3dif_presets_are_the_cgdf_presets_with_the_global_encoder(name):
    cgdf = preset_config(name).to_dict()
    se3dif = preset_config(name, learner="se3dif").to_dict()
    assert cgdf["model"]["encoder"] == "local" and se3dif["model"]["encoder"] == "global"
    se3dif["model"]["encoder"] = "local"
    assert se3dif == cgdf  # every other size, loss weight and sampler setting is CGDF's
    assert load_config(name, learner="se3dif").model.encoder == "global"
    assert load_config(None, learner="se3dif").preset == "small"


def test_a_config_must_use_its_learners_encoder(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text("preset: small\nsampler: {steps: 7}\n")
    config = load_config(path, learner="se3dif")
    assert config.model.encoder == "global" and config.sampler.steps == 7
    assert config.model.c_dim == preset_config("small").model.c_dim
    path.write_text("preset: tiny\nmodel: {encoder: local}\n")
    with pytest.raises(ValueError, match="se3dif learner uses 'global'; train cgdf instead"):
        load_config(path, learner="se3dif")
    with pytest.raises(ValueError, match="cgdf learner uses 'local'; train se3dif instead"):
        load_config(preset_config("tiny", learner="se3dif"), learner="cgdf")
    with pytest.raises(ValueError, match="unknown learner 'vcgs'"):
        preset_config("tiny", learner="vcgs")
    assert set(LEARNER_ENCODERS) == {"cgdf", "se3dif"}


def test_se3dif_model_is_cgdfs_without_planes_or_unet():
    config = preset_config("tiny", learner="se3dif")
    se3dif = build_model(config, "panda_hand")
    cgdf = build_model(preset_config("tiny"), "panda_hand")
    assert isinstance(se3dif.encoder, GlobalEncoder)
    assert isinstance(cgdf.encoder, TriPlaneEncoder)
    assert not [key for key in se3dif.state_dict() if "unet" in key]
    # The same query points (from the gripper's geometry), feature net and energy head.
    expected = gripper_query_points(dg.load_gripper("panda_hand"), config.model.query_points)
    np.testing.assert_allclose(se3dif.query_points_G.numpy(), expected, atol=1e-7)
    np.testing.assert_array_equal(se3dif.query_points_G, cgdf.query_points_G)

    def shapes(model):
        return {
            k: tuple(v.shape) for k, v in model.state_dict().items() if not k.startswith("encoder.")
        }

    assert shapes(se3dif) == shapes(cgdf)
    # One code per cloud: the feature of every query point is the same before the MLP.
    cloud = torch.randn(2, 64, 3)
    code = se3dif.encoder.encode(cloud)
    z = se3dif.encoder.query(code, torch.randn(2, 5, 3))
    torch.testing.assert_close(z, code[:, None].expand(-1, 5, -1))


def _rotated(cloud, X_WG, R, offset):
    """The cloud and the poses X_WG turned by R about the origin, then moved by offset (m)."""
    X = X_WG.clone()
    X[..., :3, :3] = R @ X_WG[..., :3, :3]
    X[..., :3, 3] = X_WG[..., :3, 3] @ R.T + offset
    return cloud @ R.T + offset, X


def test_the_code_frame_makes_the_energy_invariant_where_the_released_decoder_is_not():
    from learning.cgdf.config import config_from_dict
    from learning.diffusion.se3 import random_rotations
    from learning.networks.encoders import CodeFrameEncoder

    generator = torch.Generator().manual_seed(0)
    cloud = torch.randn(1, 200, 3, generator=generator, dtype=torch.float64)
    cloud = cloud * torch.tensor([0.2, 0.05, 0.03], dtype=torch.float64) + 0.1
    X = torch.eye(4, dtype=torch.float64).repeat(1, 6, 1, 1)
    X[0, :, :3, :3] = random_rotations(6, generator=generator, dtype=torch.float64)
    X[0, :, :3, 3] = 0.1 + 0.1 * torch.randn(6, 3, generator=generator, dtype=torch.float64)
    t = torch.full((1, 6), 0.3, dtype=torch.float64)
    # A turn about a tilted axis (not only the training's z) and a shift.
    R = random_rotations(1, generator=generator, dtype=torch.float64)[0]
    cloud_turned, X_turned = _rotated(cloud, X, R, torch.tensor([0.5, 0.2, -0.1]).double())

    def energies(config):
        torch.manual_seed(0)
        model = build_model(config, "panda_hand").double().eval()
        scenes = ((cloud, X), (cloud_turned, X_turned))
        return [model.energy(model.encode(c), x, t) for c, x in scenes]

    frame = config_from_dict(
        {"preset": "tiny", "model": {"code_frame": True, "query_frequencies": 4}}, learner="se3dif"
    )
    assert isinstance(build_model(frame, "panda_hand").encoder, CodeFrameEncoder)
    before, after = energies(frame)
    torch.testing.assert_close(before, after, atol=1e-10, rtol=0)
    before, after = energies(preset_config("tiny", learner="se3dif"))
    assert (before - after).abs().max() > 1e-3  # released: the MLP reads q in W
    # The frame's rows are a rotation (det +1, up to the normalisation's 1e-6 m guard), turned
    # with the cloud: R_FW' = R_FW R^T.
    model = build_model(frame, "panda_hand").double()
    codes = [model.encoder.encode(c - c.mean(1, keepdim=True)) for c in (cloud, cloud_turned)]
    R_FW, R_FW_turned = (code[0, model.encoder.channels :].reshape(3, 3) for code in codes)
    torch.testing.assert_close(R_FW @ R_FW.T, torch.eye(3, dtype=torch.float64), atol=1e-3, rtol=0)
    assert float(torch.linalg.det(R_FW)) == pytest.approx(1.0, abs=1e-3)
    torch.testing.assert_close(R_FW_turned, R_FW @ R.T)
    with pytest.raises(ValueError, match="code_frame"):
        config_from_dict({"preset": "tiny", "model": {"code_frame": True}}, learner="cgdf")


def test_se3dif_trains_and_its_checkpoint_names_the_learner(trained):
    state = read_checkpoint(trained.checkpoint)
    assert state["learner"] == "se3dif" and state["step"] == STEPS
    assert state["config"]["model"]["encoder"] == "global"
    assert (trained.checkpoint.parent / "loss_curve.png").is_file()
    sdf = trained.losses[:, 2]
    assert sdf[-10:].mean() < 0.5 * sdf[:10].mean()
    model, config, record = load_checkpoint(trained.checkpoint)
    assert isinstance(model.encoder, GlobalEncoder) and config.preset == "tiny"
    assert record["learner"] == "se3dif"


def test_resume_continues_se3dif_and_refuses_the_other_learner(data, trained, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(trained.checkpoint.read_bytes())
    with pytest.raises(
        ValueError, match="is a se3dif run; resume it with drake-grasp train se3dif"
    ):
        train(data, out=run, steps=STEPS + 2, resume=True, progress=False)
    resumed = train(data, out=run, learner="se3dif", steps=STEPS + 2, resume=True, progress=False)
    assert resumed.steps == STEPS + 2
    np.testing.assert_array_equal(resumed.losses[:STEPS], trained.losses)


def test_se3dif_samples_are_valid_poses_deterministically(trained):
    a = generate(trained.checkpoint, learner="se3dif", object="bar", n=10, seed=3, raw=True)
    b = generate(trained.checkpoint, learner="se3dif", object="bar", n=10, seed=3, raw=True)
    np.testing.assert_array_equal(a.singles, b.singles)
    R = a.singles[:, :3, :3]
    np.testing.assert_allclose(
        np.swapaxes(R, 1, 2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(a.singles[:, 3], np.broadcast_to([0, 0, 0, 1.0], (10, 4)))
    assert np.isfinite(a.energy).all()


def test_generate_refuses_a_checkpoint_of_another_learner(trained, cgdf_checkpoint, tmp_path):
    with pytest.raises(ValueError, match="is a se3dif checkpoint, not cgdf"):
        generate(trained.checkpoint, object="bar", n=2)
    with pytest.raises(ValueError, match="is a cgdf checkpoint, not se3dif"):
        generate(cgdf_checkpoint, learner="se3dif", object="bar", n=2)
    # A record from before the "learner" field is CGDF's.
    state = read_checkpoint(cgdf_checkpoint)
    del state["learner"]
    old = tmp_path / "old.pt"
    torch.save(state, old)
    assert len(generate(old, object="bar", n=2, raw=True).singles) == 2
    with pytest.raises(ValueError, match="is a cgdf checkpoint"):
        generate(old, learner="se3dif", object="bar", n=2)


def test_commands_train_generate_evaluate_se3dif(data, trained, tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "se3dif", "--data", str(data), "--config", "tiny", "--steps", "3"]
    assert main(argv + ["--out", str(run), "--no-progress", "--threads", "1"]) == 0
    assert read_checkpoint(run / "checkpoint.pt")["learner"] == "se3dif"
    out = tmp_path / "g.h5"
    argv = ["generate", "se3dif", "--ckpt", str(trained.checkpoint), "--object", "bar"]
    assert main(argv + ["--n", "4", "--pairs", "--raw", "--out", str(out)]) == 0
    with h5py.File(out) as f:
        meta = json.loads(f["meta/config"][()])
        assert meta["generator"] == "se3dif" and meta["checkpoint_steps"] == STEPS
        assert f["singles/transforms"].shape == (8, 4, 4)
    capsys.readouterr()
    assert main(["evaluate", str(out), "--metrics", "gcr", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)  # scored like any generated file
    argv = ["generate", "cgdf", "--ckpt", str(trained.checkpoint), "--object", "bar"]
    assert main(argv + ["--n", "4", "--out", str(tmp_path / "x.h5")]) == 2
    assert "se3dif checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_each_learner_has_its_shipped_checkpoint_path(tmp_path, monkeypatch):
    import learning.cgdf.spec

    assert learner_spec("cgdf").shipped_checkpoint == CHECKPOINTS / "cgdf_small.pt"
    assert learner_spec("se3dif").shipped_checkpoint == CHECKPOINTS / "se3dif_small.pt"
    # An install without the file (a stripped wheel) names the fix.
    missing = dataclasses.replace(learner_spec("se3dif"), shipped_checkpoint=tmp_path / "x.pt")
    monkeypatch.setattr(learning.cgdf.spec, "SE3DIF_SPEC", missing)
    with pytest.raises(FileNotFoundError, match="no shipped se3dif checkpoint.*--ckpt"):
        generate(None, learner="se3dif", object="bar", n=2)
