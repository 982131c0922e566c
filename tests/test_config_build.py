"""BuildConfig as data: YAML with Drake's yaml_load_typed, defaults, errors, pickling."""

from __future__ import annotations

import dataclasses
import json
import pickle

import pytest
from pydrake.multibody.plant import MultibodyPlantConfig

from drake_grasp.pairing import PairingConfig
from drake_grasp.pipeline import BuildConfig, LabelConfig
from drake_grasp.sampling import SamplingConfig
from drake_grasp.scene import SceneConfig


def _custom() -> BuildConfig:
    """A config with a non-default value in every section."""
    return BuildConfig(
        grippers=("panda_hand", "robotiq_2f85"),
        sampling=SamplingConfig(num_grasps=37, mu=0.35, prune_distance=0.003),
        pairing=PairingConfig(min_distance=0.12),
        labels=LabelConfig(preset="dg16m", residuals="all", metrics=("q_volume",)),
        scene=SceneConfig(
            plant=MultibodyPlantConfig(
                time_step=2e-3,
                discrete_contact_approximation="sap",
                contact_model="hydroelastic_with_fallback",
            ),
            contact_band=3e-5,
            approach_sweep=0.04,
        ),
        point_cloud_points=100,
        seed=7,
    )


def test_a_partial_file_sets_its_fields_and_keeps_every_other_default(tmp_path):
    path = tmp_path / "build.yaml"
    path.write_text(
        "labels:\n  preset: dg16m\nsampling: {num_grasps: 50}\nscene: {contact_band: 2e-5}\n"
    )
    config = BuildConfig.from_yaml(path)
    assert config.labels.preset == "dg16m" and config.sampling.num_grasps == 50
    assert config.scene.contact_band == 2e-5
    # Left out: the defaults, the build scene's 5 cm approach sweep included.
    assert config.scene.approach_sweep == 0.05
    assert config.labels.max_passing == 2000 and config.labels.residuals == "kept"
    assert config.sampling.num_surface_points == 6000
    assert config.scene.plant.discrete_contact_approximation == "sap"
    assert config == dataclasses.replace(
        BuildConfig(),
        labels=LabelConfig(preset="dg16m"),
        sampling=SamplingConfig(num_grasps=50),
        scene=SceneConfig(contact_band=2e-5, approach_sweep=0.05),
    )


def test_yaml_and_dict_round_trips_keep_every_field(tmp_path):
    config = _custom()
    path = tmp_path / "custom.yaml"
    text = config.to_yaml(path)
    assert path.read_text() == text and "approach_sweep: 0.04" in text
    loaded = BuildConfig.from_yaml(path)
    assert loaded == config and loaded != BuildConfig()
    assert loaded.scene.plant.time_step == 2e-3 and loaded.grippers == [
        "panda_hand",
        "robotiq_2f85",
    ]
    assert loaded.labels.metrics == ["q_volume"]
    # The dict view is JSON (what meta/config stores) and loads back.
    data = json.loads(json.dumps(config.to_dict()))
    assert BuildConfig.from_dict(data) == config
    # A meta/config document (JSON text, the build under "build") loads as its build entry.
    meta = tmp_path / "meta_config.json"
    meta.write_text(json.dumps({"build": data, "versions": {"drake": "x"}}, sort_keys=True))
    assert BuildConfig.from_yaml(meta) == config


def test_pickled_configs_reach_workers_whole():
    config = _custom()
    again = pickle.loads(pickle.dumps(config))
    assert again == config and again.scene.plant.time_step == 2e-3


def test_unknown_or_malformed_fields_are_errors_naming_them(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("labels: {max_pasing: 10}\n")
    with pytest.raises(ValueError, match="max_pasing"):
        BuildConfig.from_yaml(path)
    path.write_text("labels: {residuals: some}\n")
    with pytest.raises(ValueError, match="residuals"):
        BuildConfig.from_yaml(path)
    path.write_text("sampling: {num_grasps: many}\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        BuildConfig.from_yaml(path)
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        BuildConfig.from_yaml(tmp_path / "missing.yaml")


def test_approach_sweep_has_one_owner_the_scene():
    assert "approach_sweep" not in {f.name for f in dataclasses.fields(SamplingConfig)}
    with pytest.raises(ValueError, match="approach_sweep"):
        BuildConfig(scene=SceneConfig(approach_sweep=0.0))
    with pytest.raises(ValueError, match="grippers"):
        BuildConfig(grippers=["panda_hand"])
