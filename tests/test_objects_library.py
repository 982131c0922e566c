"""The parametric object library: every category is a plausible, seeded, watertight solid."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from drake_grasp.objects import (
    GraspObject,
    MeshError,
    describe_library,
    library_entry,
    library_names,
    load_object,
)

REQUIRED_CATEGORIES = (
    "tray", "bucket", "saucepan", "frying_pan", "crate", "monitor", "table", "chair", "stool",
    "bar", "drone", "guitar", "basket", "suitcase", "tyre", "shelf",
)  # fmt: skip
SEEDS = (0, 1, None)
REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def objects_by_name_and_seed() -> dict[tuple[str, int | None], GraspObject]:
    """Every category built with every seed of SEEDS, built once for the module."""
    return {(name, seed): load_object(name, seed) for name in library_names() for seed in SEEDS}


def test_library_holds_the_required_categories():
    assert set(REQUIRED_CATEGORIES) <= set(library_names())
    assert len(library_names()) >= 16
    assert len(set(library_names())) == len(library_names())


@pytest.mark.parametrize("name", library_names())
def test_every_category_is_a_single_watertight_solid(name, objects_by_name_and_seed):
    for seed in SEEDS:
        obj = objects_by_name_and_seed[(name, seed)]
        assert obj.mesh.is_watertight, (name, seed)
        assert obj.mesh.is_winding_consistent, (name, seed)
        assert obj.volume > 0.0, (name, seed)
        assert obj.mesh.body_count == 1, (name, seed)
        assert 500 <= len(obj.mesh.faces) <= 20_000, (name, seed, len(obj.mesh.faces))


@pytest.mark.parametrize("name", library_names())
def test_every_category_is_at_real_scale_resting_on_the_ground(name, objects_by_name_and_seed):
    for seed in SEEDS:
        obj = objects_by_name_and_seed[(name, seed)]
        largest_extent = float(np.max(obj.extents))
        assert 0.2 <= largest_extent <= 2.0, (name, seed, obj.extents)
        assert obj.bounds[0, 2] == pytest.approx(0.0, abs=1e-9), (name, seed)
        center_xy = 0.5 * (obj.bounds[0, :2] + obj.bounds[1, :2])
        assert np.all(np.abs(center_xy) <= 0.3 * largest_extent), (name, seed, center_xy)


@pytest.mark.parametrize("name", library_names())
def test_mass_is_within_the_category_range(name, objects_by_name_and_seed):
    low, high = library_entry(name).mass_range_kg
    for seed in SEEDS:
        obj = objects_by_name_and_seed[(name, seed)]
        assert low <= obj.mass <= high, (name, seed, obj.mass)
        assert obj.friction == pytest.approx(0.4)
        assert obj.category == name and obj.name == name
        assert obj.source == f"library:{name}" and obj.seed == seed and obj.scale == 1.0
    nominal = objects_by_name_and_seed[(name, None)]
    assert nominal.mass == pytest.approx(0.5 * (low + high), abs=1e-3)


@pytest.mark.parametrize("name", library_names())
def test_inertia_is_a_physical_central_inertia(name, objects_by_name_and_seed):
    for seed in SEEDS:
        obj = objects_by_name_and_seed[(name, seed)]
        assert obj.inertia.shape == (3, 3) and np.all(np.isfinite(obj.inertia))
        np.testing.assert_allclose(obj.inertia, obj.inertia.T, atol=1e-12)
        principal_moments = np.linalg.eigvalsh(obj.inertia)
        assert principal_moments[0] > 0.0, (name, seed)
        smallest_two_sum = principal_moments[0] + principal_moments[1]
        assert smallest_two_sum >= principal_moments[2] * (1 - 1e-9), (name, seed)


@pytest.mark.parametrize("name", library_names())
def test_com_lies_inside_the_bounding_box(name, objects_by_name_and_seed):
    for seed in SEEDS:
        obj = objects_by_name_and_seed[(name, seed)]
        assert obj.com.shape == (3,)
        assert np.all(obj.com > obj.bounds[0]) and np.all(obj.com < obj.bounds[1]), (name, seed)


def test_spatial_inertia_is_accepted_by_drake(objects_by_name_and_seed):
    for (name, seed), obj in objects_by_name_and_seed.items():
        M_BWo_W = obj.spatial_inertia()
        assert M_BWo_W.IsPhysicallyValid(), (name, seed)
        assert M_BWo_W.get_mass() == pytest.approx(obj.mass)
        np.testing.assert_allclose(M_BWo_W.get_com(), obj.com, atol=1e-12)


@pytest.mark.parametrize("name", library_names())
def test_same_seed_gives_identical_mesh_bytes(name, objects_by_name_and_seed):
    rebuilt = load_object(name, seed=1)
    original = objects_by_name_and_seed[(name, 1)]
    assert rebuilt.mesh_hash == original.mesh_hash
    np.testing.assert_array_equal(rebuilt.mesh.vertices, original.mesh.vertices)
    np.testing.assert_array_equal(rebuilt.mesh.faces, original.mesh.faces)
    assert rebuilt.parameters == original.parameters and rebuilt.mass == original.mass


@pytest.mark.parametrize("name", library_names())
def test_different_seeds_give_different_dimensions(name, objects_by_name_and_seed):
    first, second = objects_by_name_and_seed[(name, 0)], objects_by_name_and_seed[(name, 1)]
    assert first.parameters.keys() == second.parameters.keys()
    assert first.parameters != second.parameters
    assert first.mesh_hash != second.mesh_hash
    assert not np.allclose(first.extents, second.extents)


def test_seeded_meshes_are_identical_in_a_fresh_process(objects_by_name_and_seed):
    script = (
        "from drake_grasp.objects import library_names, load_object\n"
        "print(' '.join(load_object(name, 1).mesh_hash for name in library_names()))\n"
    )
    environment = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
    completed = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=environment, check=True
    )
    expected = [objects_by_name_and_seed[(name, 1)].mesh_hash for name in library_names()]
    assert completed.stdout.split() == expected


def test_parameters_are_lengths_in_metres_and_counts():
    for name in library_names():
        parameters = load_object(name, seed=0).parameters
        assert parameters, name
        for key, value in parameters.items():
            assert isinstance(value, (int, float)), (name, key)
            if isinstance(value, float):
                assert 0.0 < value < 2.0, (name, key, value)


def test_mass_friction_scale_and_density_override():
    reference = load_object("bucket", seed=2)
    heavier = load_object("bucket", seed=2, mass=4.5, friction=0.9)
    assert heavier.mass == 4.5 and heavier.friction == 0.9
    assert heavier.mesh_hash == reference.mesh_hash
    np.testing.assert_allclose(heavier.inertia, reference.inertia * 4.5 / reference.mass)
    np.testing.assert_allclose(heavier.com, reference.com)

    scaled = load_object("bucket", seed=2, scale=1.5)
    np.testing.assert_allclose(scaled.extents, 1.5 * reference.extents)
    assert scaled.mass == pytest.approx(reference.mass * 1.5**3)
    assert scaled.scale == 1.5
    assert scaled.parameters["height"] == pytest.approx(1.5 * reference.parameters["height"])
    tyre, big_tyre = load_object("tyre", seed=2), load_object("tyre", seed=2, scale=2.0)
    assert big_tyre.parameters["groove_count"] == tyre.parameters["groove_count"]

    dense = load_object("bucket", seed=2, density=2000.0)
    assert dense.mass == pytest.approx(2000.0 * reference.volume)


@pytest.mark.parametrize(
    ("keyword", "value"),
    [("mass", -1.0), ("mass", float("nan")), ("friction", 0.0), ("friction", float("inf")),
     ("scale", 0.0), ("scale", -2.0), ("density", float("nan"))],
)  # fmt: skip
def test_bad_override_values_name_the_argument(keyword, value):
    with pytest.raises(MeshError, match=keyword):
        load_object("chair", seed=0, **{keyword: value})


@pytest.mark.parametrize("seed", [-1, 1.5, "3"])
def test_bad_seed_is_rejected(seed):
    with pytest.raises(MeshError, match="seed"):
        load_object("chair", seed=seed)


def test_mass_and_density_together_are_rejected():
    with pytest.raises(MeshError, match="mass= or density="):
        load_object("chair", mass=5.0, density=500.0)


def test_unknown_library_name_lists_the_valid_names():
    with pytest.raises(MeshError) as raised:
        load_object("toaster")
    message = str(raised.value)
    assert "'toaster'" in message
    assert all(name in message for name in library_names())
    with pytest.raises(MeshError, match="did you mean 'bucket'"):
        load_object("buckt")


def test_describe_library_rows_are_json_ready():
    rows = describe_library()
    assert [row["name"] for row in rows] == library_names()
    json.dumps(rows)
    for row in rows:
        assert row["description"] and "\n" not in row["description"]
        low, high = row["mass_range_kg"]
        assert 0.0 < low < high
        assert 0.2 <= max(row["nominal_extents_m"]) <= 2.0
        assert row["parameters"] == load_object(row["name"], seed=None).parameters


def test_grasp_object_is_frozen_with_read_only_arrays():
    obj = load_object("stool", seed=0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        obj.mass = 1.0
    with pytest.raises(ValueError):
        obj.com[0] = 1.0
    assert len(obj.mesh_hash) == 64 and int(obj.mesh_hash, 16) >= 0
    assert obj.bounding_radius >= 0.5 * float(np.max(obj.extents))
    assert obj.density == pytest.approx(obj.mass / obj.volume)


# Geometry facts the module docstring of drake_grasp.objects.library promises.


@pytest.mark.parametrize("seed", SEEDS)
def test_tyre_has_a_through_hole_along_z(seed, objects_by_name_and_seed):
    tyre = objects_by_name_and_seed[("tyre", seed)]
    parameters = tyre.parameters
    mid_z = 0.5 * parameters["width"]
    assert not tyre.mesh.contains([[0.0, 0.0, mid_z]])[0]
    assert tyre.mesh.contains([[parameters["major_radius"], 0.0, mid_z]])[0]
    assert not tyre.mesh.ray.intersects_any([[0.0, 0.0, -1.0]], [[0.0, 0.0, 1.0]])[0]
    radial_distance = np.linalg.norm(tyre.mesh.vertices[:, :2], axis=1)
    assert radial_distance.min() == pytest.approx(parameters["inner_radius"], rel=0.01)
    assert radial_distance.max() == pytest.approx(parameters["outer_radius"], rel=1e-6)
    assert tyre.extents[2] == pytest.approx(parameters["width"])


@pytest.mark.parametrize("seed", SEEDS)
def test_bucket_is_hollow_around_the_z_axis_and_open_at_the_top(seed, objects_by_name_and_seed):
    bucket = objects_by_name_and_seed[("bucket", seed)]
    parameters = bucket.parameters
    heights = np.linspace(parameters["bottom_thickness"] + 1e-3, parameters["height"] - 1e-3, 25)
    angles = np.linspace(0.0, 2.0 * np.pi, 25)
    radius = 0.98 * parameters["cavity_radius"]
    axis_points = np.column_stack([np.zeros(25), np.zeros(25), heights])
    cavity_edge = np.column_stack([radius * np.cos(angles), radius * np.sin(angles), heights])
    assert not bucket.mesh.contains(axis_points).any()
    assert not bucket.mesh.contains(cavity_edge).any()
    assert bucket.mesh.contains([[0.0, 0.0, 0.5 * parameters["bottom_thickness"]]])[0]
    wall_radius = parameters["top_radius"] - 0.5 * parameters["wall_thickness"]
    assert bucket.mesh.contains([[0.0, wall_radius, parameters["height"] - 0.002]])[0]
    assert bucket.bounds[1, 2] == pytest.approx(parameters["handle_apex_z"])
    assert parameters["handle_apex_z"] > parameters["height"]


@pytest.mark.parametrize("seed", SEEDS)
def test_chair_has_a_clear_gap_between_its_legs(seed, objects_by_name_and_seed):
    chair = objects_by_name_and_seed[("chair", seed)]
    parameters = chair.parameters
    under_seat = [[0.0, 0.0, z] for z in np.linspace(0.01, parameters["seat_bottom_z"] - 0.01, 9)]
    assert not chair.mesh.contains(under_seat).any()
    seat_center = [0.0, 0.0, parameters["seat_height"] - 0.5 * parameters["seat_thickness"]]
    legs = [
        [
            sign_x * parameters["leg_x"],
            sign_y * parameters["leg_y"],
            0.5 * parameters["seat_bottom_z"],
        ]
        for sign_x in (-1, 1)
        for sign_y in (-1, 1)
    ]
    assert chair.mesh.contains([seat_center, *legs]).all()
    assert chair.bounds[1, 2] == pytest.approx(parameters["back_top_z"])


@pytest.mark.parametrize("name", ["tray", "crate", "basket", "saucepan", "frying_pan"])
def test_containers_are_open_and_hollow_above_their_floor(name, objects_by_name_and_seed):
    for seed in SEEDS:
        container = objects_by_name_and_seed[(name, seed)]
        parameters = container.parameters
        floor = parameters.get("base_thickness", parameters.get("bottom_thickness"))
        height = parameters["height"]
        assert container.mesh.contains([[0.0, 0.0, 0.5 * floor]])[0], (name, seed)
        cavity_axis = [[0.0, 0.0, z] for z in np.linspace(floor + 1e-3, height - 1e-3, 9)]
        assert not container.mesh.contains(cavity_axis).any(), (name, seed)
