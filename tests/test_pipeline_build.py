"""The build pipeline end to end: CLI, seeds, pool, Ray, SIGKILL + resume, bad meshes, the
config a file stores, the residual modes, one physics resolution, the mass warning."""

from __future__ import annotations

import dataclasses
import importlib
import json
import logging
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh

from drake_grasp.cli import main
from drake_grasp.dataset import PARTIAL_SUFFIX, read_grasp_file
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, mesh_jobs, run_jobs
from drake_grasp.sampling import SamplingConfig

OBJECTS = ["chair", "bar"]
SINGLES = 30
REPO = Path(__file__).resolve().parents[1]


def _cli_args(out: Path, *extra: str) -> list[str]:
    return [
        "build",
        "--objects",
        *OBJECTS,
        "--out",
        str(out),
        "--singles",
        str(SINGLES),
        "--max-passing",
        "100",
        "--no-progress",
        *extra,
    ]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.glob("*.h5"))}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted in-process build (workers 1) through the CLI."""
    out = tmp_path_factory.mktemp("reference")
    assert main(_cli_args(out, "--workers", "1")) == 0
    return out


def test_build_writes_one_labelled_file_per_object(reference, capsys):
    files = _files(reference)
    assert sorted(files) == ["bar_s0.h5", "chair_s0.h5"]
    data = read_grasp_file(reference / "chair_s0.h5")
    assert data.format == "drake_grasp" and data.X_WG.shape[1:] == (2, 4, 4)
    assert 0 < data.labels.sum() <= 100
    assert data.singles.shape == (SINGLES, 4, 4)
    for name in ("q_volume", "min_singular", "ferrari_canny", "robust_margin", "rank"):
        assert data.qualities[name].shape == (len(data),)
    # Passing pairs have a positive Q(G) and a non-negative robust margin; failures margin 0.
    assert np.all(data.qualities["q_volume"][data.labels] > 0)
    assert np.all(data.qualities["robust_margin"][~data.labels] == 0)
    assert data.config["build"]["sampling"]["num_grasps"] == SINGLES
    log = [json.loads(line) for line in (reference / "build_log.jsonl").read_text().splitlines()]
    assert {entry["name"] for entry in log} == {"chair_s0", "bar_s0"}
    assert all(entry["status"] == "done" for entry in log)
    # The file counts every labelled candidate pair, not only the kept ones (as the log does).
    chair = next(entry for entry in log if entry["name"] == "chair_s0")
    assert data.counts["pairs_labelled"] == chair["num_pairs"] >= len(data)
    assert data.counts["pairs_passing"] == chair["num_passing"] >= data.labels.sum()
    assert data.category == "chair"


def test_same_seed_same_bytes_on_the_process_pool(reference, tmp_path, capsys):
    assert main(_cli_args(tmp_path, "--workers", "2")) == 0
    assert _files(tmp_path) == _files(reference)
    out = capsys.readouterr().out
    assert "objects: 2  done: 2" in out and "passing" in out


def test_another_seed_gives_other_labels(reference, tmp_path):
    assert main(_cli_args(tmp_path, "--workers", "1", "--seed", "1", "--objects", "chair")) == 0
    assert (tmp_path / "chair_s0.h5").read_bytes() != (reference / "chair_s0.h5").read_bytes()


def test_resume_skips_finished_objects(reference, tmp_path, capsys):
    for name, data in _files(reference).items():
        (tmp_path / name).write_bytes(data)
    (tmp_path / "bar_s0.h5").write_bytes(b"corrupt")  # not a file of ours: replaced on request
    (tmp_path / f"chair_s0.h5{PARTIAL_SUFFIX}").write_bytes(b"partial")
    assert main(_cli_args(tmp_path, "--workers", "1", "--resume", "--json")) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert (tmp_path / "bar_s0.h5").read_bytes() == b"corrupt"
    args = _cli_args(tmp_path, "--workers", "1", "--resume", "--overwrite", "--json")
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["skipped"] == 1 and summary["done"] == 1
    assert _files(tmp_path) == _files(reference)
    assert not list(tmp_path.glob(f"*{PARTIAL_SUFFIX}"))


def test_ray_tasks_give_the_same_files(reference, tmp_path):
    pytest.importorskip("ray")
    assert main(_cli_args(tmp_path, "--ray", "local", "--workers", "2")) == 0
    assert _files(tmp_path) == _files(reference)


def test_sigkill_then_resume_gives_the_same_files(reference, tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    command = [
        sys.executable,
        "-m",
        "drake_grasp.cli",
        *_cli_args(tmp_path, "--workers", "1", "--objects", "chair", "bar", "stool"),
    ]
    process = subprocess.Popen(
        command,
        env=env,
        cwd=REPO,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 240
        while not list(tmp_path.glob("*.h5")) and time.monotonic() < deadline:
            assert process.poll() is None, "the build ended before it could be killed"
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait()
    killed = _files(tmp_path)
    assert 1 <= len(killed) < 3
    for name in killed:  # nothing corrupt under a final name
        read_grasp_file(tmp_path / name)
    assert (
        main(
            _cli_args(tmp_path, "--workers", "1", "--resume", "--objects", "chair", "bar", "stool")
        )
        == 0
    )
    files = _files(tmp_path)
    assert len(files) == 3
    for name, data in _files(reference).items():
        assert files[name] == data


def test_bad_meshes_are_reported_and_good_ones_built(tmp_path, capsys):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((0.3, 0.05, 0.05)).export(meshes / "good_bar.obj")
    trimesh.creation.box((300.0, 50.0, 50.0)).export(meshes / "mm_bar.obj")
    (meshes / "empty.stl").write_bytes(b"")
    (meshes / "broken.obj").write_text("v 0 0 0\nv 1 0\nf 1 2 9\n")
    out = tmp_path / "out"
    status = main(
        [
            "build",
            "--meshes",
            str(meshes),
            "--out",
            str(out),
            "--singles",
            "20",
            "--workers",
            "2",
            "--no-progress",
            "--json",
        ]
    )
    assert status == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["done"] == 1 and summary["failed"] == 3
    assert sorted(p.name for p in out.glob("*.h5")) == ["good_bar.h5"]
    failures = summary["failures"]
    assert "millimetres" in failures["mm_bar"]
    assert "empty" in failures["empty"]
    assert "broken.obj" in failures["broken"]
    log = [json.loads(line) for line in (out / "build_log.jsonl").read_text().splitlines()]
    assert {e["name"]: e["status"] for e in log}["good_bar"] == "done"


def test_run_jobs_heterogeneous_grippers(tmp_path):
    config = BuildConfig(
        grippers=("panda_hand", "robotiq_2f85"),
        sampling=SamplingConfig(num_grasps=20),
        labels=LabelConfig(max_passing=50, metrics=("q_volume",)),
    )
    (result,) = run_jobs(library_jobs(["chair"], [0], tmp_path), config)
    assert result.status == "done" and result.num_singles == (20, 20)
    data = read_grasp_file(tmp_path / "chair_s0.h5")
    assert data.singles.shape == (40, 4, 4)
    assert data.singles_arm.tolist() == [0] * 20 + [1] * 20
    assert result.num_pairs <= 20 * 20


def _reference_config() -> BuildConfig:
    """What the reference's command line asks for, everything else the dataclass defaults."""
    return BuildConfig(
        sampling=SamplingConfig(num_grasps=SINGLES), labels=LabelConfig(max_passing=100)
    )


def _datasets(path: Path) -> dict[str, np.ndarray]:
    out = {}
    with h5py.File(path, "r") as f:
        f.visititems(
            lambda name, item: (
                out.__setitem__(name, item[()]) if isinstance(item, h5py.Dataset) else None
            )
        )
    return out


def test_meta_config_loads_back_and_rebuilds_the_same_file(reference, tmp_path):
    config = BuildConfig.from_data_file(reference / "chair_s0.h5")
    assert config == _reference_config()
    assert BuildConfig.from_yaml(reference / "chair_s0.h5") == config  # --config FILE.h5
    # Written as YAML and read again, then built: the same bytes.
    path = tmp_path / "build.yaml"
    config.to_yaml(path)
    loaded = BuildConfig.from_yaml(path)
    assert loaded == config
    out = tmp_path / "again"
    (result,) = run_jobs(library_jobs(["chair"], [0], out), loaded)
    assert result.status == "done"
    assert (out / "chair_s0.h5").read_bytes() == (reference / "chair_s0.h5").read_bytes()


def test_exact_residuals_on_every_candidate_change_only_meta(reference, tmp_path):
    config = _reference_config()
    config.labels.residuals = "all"
    (result,) = run_jobs(library_jobs(["chair"], [0], tmp_path), config)
    assert result.status == "done"
    kept, every = _datasets(reference / "chair_s0.h5"), _datasets(tmp_path / "chair_s0.h5")
    assert kept.keys() == every.keys()
    rounding = {"grasps/loss_values": 1e-12, "grasps/contact_forces": 1e-9}
    for name in sorted(kept):
        if name.startswith("meta/"):
            continue
        if name in rounding:  # the same optimum, to the solver's rounding
            np.testing.assert_allclose(kept[name], every[name], rtol=0, atol=rounding[name])
        else:
            np.testing.assert_array_equal(kept[name], every[name], err_msg=name)
    meta_kept = json.loads(kept["meta/config"])
    meta_every = json.loads(every["meta/config"])
    assert meta_kept["build"]["labels"].pop("residuals") == "kept"
    assert meta_every["build"]["labels"].pop("residuals") == "all"
    assert meta_kept == meta_every
    counts = json.loads(kept["meta/counts"]), json.loads(every["meta/counts"])
    assert [{k: v for k, v in c.items() if k != "solver_paths"} for c in counts] == [
        {k: v for k, v in counts[1].items() if k != "solver_paths"}
    ] * 2


def test_the_preset_is_resolved_once_per_object(tmp_path, monkeypatch):
    from drake_grasp.stability import resolve_physics

    # By module name: the packages re-export functions of the same names as the modules.
    modules = [
        importlib.import_module(f"drake_grasp.{name}")
        for name in ("pipeline.build_object", "pipeline.labelling", "stability.force_closure")
    ]

    calls = []

    def counting(*args, **kwargs):
        calls.append(args[1:2] or kwargs.get("preset"))
        return resolve_physics(*args, **kwargs)

    for module in modules:
        monkeypatch.setattr(module, "resolve_physics", counting)
    config = BuildConfig(sampling=SamplingConfig(num_grasps=20))
    (result,) = run_jobs(library_jobs(["chair"], [0], tmp_path), config)
    assert result.status == "done" and result.num_passing > 0
    assert len(calls) == 1


def test_an_object_too_heavy_for_the_grippers_is_built_with_a_warning(tmp_path, caplog):
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box((0.3, 0.05, 0.05)).export(meshes / "bar.obj")
    (job,) = mesh_jobs(meshes, tmp_path / "out")
    config = BuildConfig(sampling=SamplingConfig(num_grasps=20))
    heavy = dataclasses.replace(job, mass=30.0)  # 294 N > 4 mu F = 112 N (two Franka hands)
    with caplog.at_level(logging.WARNING, logger="drake_grasp.pipeline.build_object"):
        (result,) = run_jobs([heavy], config)
    assert result.status == "done"
    assert len(result.warnings) == 1 and "294.3 N" in result.warnings[0]
    assert [r.getMessage() for r in caplog.records] == result.warnings
    assert dataclasses.asdict(result)["warnings"] == result.warnings  # the build log's entry
    light_job = dataclasses.replace(job, mass=1.0, out_path=tmp_path / "light" / "bar.h5")
    (light,) = run_jobs([light_job], config)
    assert light.status == "done" and light.warnings == []
