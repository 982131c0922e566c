"""Bad input raises a clear error naming the argument; presets resolve as documented."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.stability import (
    DG16M,
    force_closure,
    get_preset,
    grasp_matrix,
    replace_preset,
    resolve_physics,
)

OBJ = SimpleNamespace(com=np.zeros(3), mass=6.0, friction=0.4)


def good_pair():
    p = np.array([[[0.05, 0.2, 0], [-0.05, 0.2, 0], [0.05, -0.2, 0], [-0.05, -0.2, 0]]])
    n = np.array([[[-1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]]])
    return p, n


def test_nan_points_name_p_WC():
    p, n = good_pair()
    p[0, 2, 1] = np.nan
    with pytest.raises(
        ValueError, match=r"p_WC has non-finite entries \(first at index \(0, 2\)\)"
    ):
        force_closure(p, n, OBJ, preset="dg16m")


def test_zero_normals_name_n_WC():
    p, n = good_pair()
    n[0, 1] = 0.0
    with pytest.raises(ValueError, match="n_WC has zero-length normals"):
        force_closure(p, n, OBJ, preset="dg16m")


def test_infinite_normals_name_n_WC():
    p, n = good_pair()
    n[0, 3, 0] = np.inf
    with pytest.raises(ValueError, match="n_WC has non-finite entries"):
        force_closure(p, n, OBJ, preset="dg16m")


@pytest.mark.parametrize(
    "p_shape, n_shape, message",
    [
        ((2, 3, 3), (2, 3, 3), r"p_WC must have shape \(N, 4, 3\)"),
        ((2, 4, 2), (2, 4, 2), r"p_WC must have shape \(N, 4, 3\)"),
        ((2, 4, 3), (3, 4, 3), "p_WC and n_WC must have the same shape"),
        ((2, 4, 3), (2, 4, 2), r"n_WC must have shape \(N, 4, 3\)"),
    ],
)
def test_mismatched_shapes_are_named(p_shape, n_shape, message):
    with pytest.raises(ValueError, match=message):
        force_closure(np.ones(p_shape), np.ones(n_shape), OBJ, preset="dg16m")


def test_a_single_pair_may_be_given_without_the_batch_axis():
    p, n = good_pair()
    assert len(force_closure(p[0], n[0], OBJ, preset="dg16m")) == 1
    assert len(force_closure(np.zeros((0, 4, 3)), np.zeros((0, 4, 3)), OBJ, preset="dg16m")) == 0


@pytest.mark.parametrize(
    "obj, message",
    [
        (SimpleNamespace(mass=6.0, friction=0.4), "obj.com is missing"),
        (SimpleNamespace(com=[0, 0, np.nan], mass=6.0, friction=0.4), "obj.com must be finite"),
        (SimpleNamespace(com=[0, 0], mass=6.0, friction=0.4), r"obj.com must have shape \(3,\)"),
        (None, "obj.com is missing"),
    ],
)
def test_missing_or_bad_centre_of_mass_is_named(obj, message):
    p, n = good_pair()
    with pytest.raises(ValueError, match=message):
        force_closure(p, n, obj, preset="dg16m")


def test_physical_preset_names_what_it_needs():
    p, n = good_pair()
    with pytest.raises(ValueError, match="pass grippers=.*or f_max="):
        force_closure(p, n, OBJ)
    with pytest.raises(ValueError, match="obj.mass is missing"):
        force_closure(p, n, SimpleNamespace(com=np.zeros(3), friction=0.4), f_max=60.0)
    with pytest.raises(ValueError, match="obj.mass must be positive"):
        force_closure(p, n, SimpleNamespace(com=np.zeros(3), mass=-1.0, friction=0.4), f_max=60.0)
    with pytest.raises(ValueError, match="obj.friction must be positive"):
        force_closure(p, n, SimpleNamespace(com=np.zeros(3), mass=1.0, friction=np.nan), f_max=60.0)
    with pytest.raises(ValueError, match=r"grippers\['left'\] has no .grip_force"):
        force_closure(p, n, OBJ, grippers=(object(), SimpleNamespace(grip_force=70.0)))
    with pytest.raises(ValueError, match="f_max must be a float or a"):
        force_closure(p, n, OBJ, f_max=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="f_max must be positive"):
        force_closure(p, n, OBJ, f_max=0.0)


def test_unknown_names_are_rejected():
    p, n = good_pair()
    with pytest.raises(ValueError, match="preset='dg17m' is not known"):
        force_closure(p, n, OBJ, preset="dg17m")
    with pytest.raises(ValueError, match="method='cvxpy' is not known"):
        force_closure(p, n, OBJ, preset="dg16m", method="cvxpy")
    with pytest.raises(ValueError, match="solver='mosek' is not supported"):
        force_closure(p, n, OBJ, preset="dg16m", solver="mosek")


def test_grasp_matrix_names_a_bad_centre_of_mass():
    p, n = good_pair()
    with pytest.raises(ValueError, match="p_WCm must be a finite"):
        grasp_matrix(p, n, np.array([np.nan, 0.0, 0.0]))


def test_presets_resolve_to_the_documented_numbers():
    dg16m = resolve_physics(SimpleNamespace(com=[0.1, 0.0, 0.0]), "dg16m")  # needs only the com
    assert (dg16m.mu, dg16m.mass, dg16m.gravity, dg16m.threshold) == (0.4, 6.0, 10.0, 1e-5)
    np.testing.assert_array_equal(dg16m.f_max, [60.0] * 4)
    np.testing.assert_array_equal(dg16m.w_ext, [0, 0, -60.0, 0, 0, 0])
    physical = resolve_physics(
        SimpleNamespace(com=np.zeros(3), mass=2.0, friction=0.7), f_max=(50, 30)
    )
    assert (physical.mu, physical.mass, physical.gravity) == (0.7, 2.0, 9.81)
    np.testing.assert_array_equal(physical.f_max, [50.0, 50.0, 30.0, 30.0])
    np.testing.assert_allclose(physical.w_ext, [0, 0, -19.62, 0, 0, 0])
    assert get_preset(DG16M) is DG16M


def test_presets_load_from_yaml_and_constants_stay_unchanged():
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

    from drake_grasp.stability import StabilityPreset, replace_preset

    loaded = yaml_load_typed(
        schema=StabilityPreset, data="name: heavy\nmass: 12.0\nf_max: [50.0, 30.0]\n"
    )
    assert (loaded.name, loaded.mass, loaded.f_max, loaded.gravity) == (
        "heavy",
        12.0,
        [50.0, 30.0],
        9.81,
    )
    assert yaml_load_typed(schema=StabilityPreset, data=yaml_dump_typed(DG16M)) == DG16M
    physics = resolve_physics(SimpleNamespace(com=np.zeros(3), friction=0.5), loaded)
    np.testing.assert_array_equal(physics.f_max, [50.0, 50.0, 30.0, 30.0])
    changed = replace_preset("dg16m", mass=9.0)
    changed.gravity = 1.0
    assert get_preset("dg16m").mass == 6.0 and get_preset("dg16m").gravity == 10.0
    assert StabilityPreset(f_max=40).f_max == [40.0]


def test_a_preset_that_fixes_f_max_is_never_overridden_by_the_grippers():
    # DESIGN.md, "Physics presets": explicit f_max= first, then a preset that fixes f_max, then
    # the grippers.
    grippers = (SimpleNamespace(grip_force=70.0), SimpleNamespace(grip_force=100.0))
    for name in ("dg16m", "dg16m_released"):
        obj = SimpleNamespace(com=np.zeros(3), mesh=SimpleNamespace(centroid=np.zeros(3)))
        physics = resolve_physics(obj, name, grippers=grippers)
        np.testing.assert_array_equal(physics.f_max, [60.0] * 4)
        assert physics.force_bound == "norm"
        explicit = resolve_physics(obj, name, grippers=grippers, f_max=(50.0, 40.0))
        np.testing.assert_array_equal(explicit.f_max, [50.0, 50.0, 40.0, 40.0])
        assert explicit.force_bound == "norm"  # f_max= changes the value, not what it bounds
    physical = resolve_physics(OBJ, "physical", grippers=grippers)
    np.testing.assert_array_equal(physical.f_max, [70.0, 70.0, 100.0, 100.0])
    assert physical.force_bound == "normal"
    assert (
        resolve_physics(OBJ, "physical", grippers=grippers, f_max=30.0).f_max.tolist() == [30.0] * 4
    )


def test_preset_choices_are_validated_and_recorded():
    with pytest.raises(ValueError, match="force_bound='ball' is not known"):
        resolve_physics(OBJ, replace_preset("dg16m", force_bound="ball"))
    with pytest.raises(ValueError, match="normals='up' is not known"):
        resolve_physics(OBJ, replace_preset("dg16m", normals="up"))
    with pytest.raises(ValueError, match="moment_point='origin' is not known"):
        resolve_physics(OBJ, replace_preset("dg16m", moment_point="origin"))
    record = resolve_physics(OBJ, "dg16m").to_dict()
    assert record["force_bound"] == "norm" and record["normals"] == "inward"
    assert record["moment_point"] == "com" and record["f_max"] == [60.0] * 4
