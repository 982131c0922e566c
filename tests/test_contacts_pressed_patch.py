"""A finger's contact patch is where its compliant pad presses, as the lift simulation has it.

The pad sinks below its first touch until Drake's compliant-box pressure field, p = E d / H,
pushes back with the grip force; the patch is the surface within that depth, the contact its
centre of pressure, the normal its resultant's direction (``drake_grasp.scene.contacts``).
Hand-derived cases (a flat face, a tilted face, a cylinder), then the simulation's own contact
surfaces at the closed pose on kept pairs of a small build across library categories.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose

import drake_grasp as dg
from drake_grasp.pipeline import BuildConfig, LabelConfig, library_jobs, run_jobs
from drake_grasp.sampling import SamplingConfig
from drake_grasp.scene.contacts import PadPress, pressed_depth
from drake_grasp.simulation import LiftSimulator

PANDA_PAD = PadPress(grip_force=70.0, modulus=1.0e7, half_thickness=0.009)  # models/sdf
THETA = np.radians(10.0)


def _square_facing_x(side: float, n: int = 4) -> np.ndarray:
    """(T, 3, 3) a side x side square in the plane x = 0, outward normal +x, in n x n cells."""
    y, z = np.meshgrid(np.linspace(0, side, n + 1), np.linspace(0, side, n + 1), indexing="ij")
    grid = np.stack([np.zeros_like(y), y, z], axis=-1)
    a, b, c, d = grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]
    # (b - a) x (c - a) = +x for the y, z ordering: outward +x.
    return np.concatenate([np.stack([a, b, c], -2), np.stack([a, c, d], -2)]).reshape(-1, 3, 3)


def test_a_face_parallel_to_the_pad_sinks_to_force_over_stiffness_times_area():
    side = 0.02
    delta = pressed_depth(_square_facing_x(side), 1.0, 0.0, PANDA_PAD)
    # Uniform penetration: F = (E / H) delta A.
    assert delta == pytest.approx(70.0 * 0.009 / (1.0e7 * side**2), rel=1e-6)


def test_the_pressed_depth_scales_with_the_grip_force_as_the_geometry_says():
    square = _square_facing_x(0.02)
    light = PadPress(grip_force=35.0, modulus=1.0e7, half_thickness=0.009)
    # Flat: delta is linear in F.
    assert pressed_depth(square, 1.0, 0.0, light) == pytest.approx(
        0.5 * pressed_depth(square, 1.0, 0.0, PANDA_PAD), rel=1e-6
    )


def test_a_cylinder_under_the_pad_sinks_as_the_parabola_says():
    radius, length = 0.03, 0.04
    cylinder = trimesh.creation.cylinder(radius=radius, height=length, sections=2048)
    triangles = np.asarray(cylinder.triangles)
    normals = cylinder.face_normals
    facing = normals[:, 0] > 1e-6
    # Axis along z, the pad at +x: d = delta - (R - x), and near the top x ~ R - y^2 / (2 R),
    # so F = (E / H) L (4 / 3) delta sqrt(2 R delta).
    delta = pressed_depth(triangles[facing], 1.0, float(triangles[..., 0].max()), PANDA_PAD)
    k = 1.0e7 / 0.009
    expected = (3.0 * 70.0 / (4.0 * k * length * np.sqrt(2.0 * radius))) ** (2.0 / 3.0)
    assert delta == pytest.approx(expected, rel=0.02)


@pytest.fixture(scope="module")
def wedge(tmp_path_factory):
    """A prism along y whose faces at +-x lean in by THETA (as in test_contacts_patches)."""
    height, bottom, length = 0.06, 0.07, 0.4
    inset, half = height * np.tan(THETA), 0.5 * bottom
    section = trimesh.path.polygons.Polygon(
        [(-half, 0.0), (half, 0.0), (half - inset, height), (-half + inset, height)]
    )
    mesh = trimesh.creation.extrude_polygon(section, length)
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    T[:3, 3] = [0.0, 0.5 * length, 0.0]
    mesh.apply_transform(T)
    path = tmp_path_factory.mktemp("wedge") / "wedge.obj"
    mesh.export(path)
    return dg.load_object(path, mass=1.0, friction=0.4), half


def test_a_tilted_face_is_pressed_in_a_strip_whose_pressure_centre_is_a_third_up(wedge):
    obj, half = wedge
    panda = dg.load_gripper("panda_hand")
    scene = dg.GraspScene(obj, grippers=(panda, panda))
    pad_bottom_G = panda.closing_region_center_G[2] + 0.5 * panda.closing_region_size[2]
    z0 = 0.01  # the pads' lower edges, where each pad first touches its face
    poses = []
    for side in (1.0, -1.0):
        X_WG = fingertip_pose(panda, [0.0, side * 0.15, 0.0], [0, 0, -1], [1, 0, 0])
        X_WG[2, 3] = z0 + pad_bottom_G
        poses.append(X_WG)
    patches = scene.contact_patches(np.stack(poses))
    # Penetration d = delta - s sin(THETA) along the face's slant s from the lower edge, over
    # the pad's width b: F = (E / H) cos(THETA) b delta^2 / (2 sin(THETA)).
    b = panda.closing_region_size[1]
    delta = np.sqrt(2.0 * 70.0 * np.tan(THETA) * 0.009 / (1.0e7 * b))
    strip = delta / np.sin(THETA)  # slant width of the pressed strip
    z = z0 + strip / 3.0 * np.cos(THETA)  # the linear pressure's centre, a third up the strip
    for k, patch in enumerate(patches):
        sign = 1.0 if k % 2 == 0 else -1.0
        assert patch.depth == pytest.approx(delta, rel=1e-5)
        assert patch.area == pytest.approx(b * strip, rel=1e-5)
        np.testing.assert_allclose(
            patch.p_WC, [sign * (half - z * np.tan(THETA)), 0.15 * (1 - 2 * (k // 2)), z], atol=1e-6
        )
        np.testing.assert_allclose(
            patch.n_WC, [-sign * np.cos(THETA), 0.0, -np.sin(THETA)], atol=1e-6
        )
    c = scene.contacts(np.stack(poses))
    np.testing.assert_allclose(c.points[0], [p.p_WC for p in patches], atol=0.0)


def test_exactly_one_of_press_and_band():
    from drake_grasp.scene.contacts import ObjectSurface, closing_contact_patches

    surface = ObjectSurface(trimesh.creation.box((0.05, 0.05, 0.05)))
    with pytest.raises(ValueError, match="exactly one"):
        closing_contact_patches(
            surface, np.eye(4), region_center_G=np.zeros(3), region_size=np.full(3, 0.1)
        )


@pytest.fixture(scope="module")
def small_build(tmp_path_factory):
    """Kept pairs of a 20-single build of three library categories."""
    out = tmp_path_factory.mktemp("pressed_patch_build")
    config = BuildConfig(
        sampling=SamplingConfig(num_grasps=20),
        labels=LabelConfig(max_passing=10, metrics=("q_volume",)),
    )
    results = run_jobs(library_jobs(["crate", "bucket", "chair"], [0], out), config)
    assert all(r.status == "done" for r in results)
    return out


def test_patches_match_the_simulations_contact_surfaces_at_the_closed_pose(small_build):
    from drake_grasp.evaluation.sources import load_source

    distances, area_ratios, band_distances = [], [], []
    for path in sorted(small_build.glob("*.h5")):
        source = load_source(path)
        scene = dg.GraspScene(source.obj, source.gripper_names)
        band = dg.GraspScene(
            source.obj, source.gripper_names, config=dg.SceneConfig(contact_band=1.0e-4)
        )
        simulator = LiftSimulator(source.obj, scene.grippers)
        for i in np.random.default_rng(0).permutation(len(source.data))[:3]:
            closed = simulator.closed_contacts(source.data.X_WG[i])
            assert closed is not None  # kept pairs do not overlap the object when open
            # At the poses the surfaces were pressed at: the closing pushes the free object.
            patches = scene.contact_patches(closed.X_OG)
            band_patches = band.contact_patches(closed.X_OG)
            for k, (patch, old) in enumerate(zip(patches, band_patches, strict=True)):
                if not closed.touching[k] or patch is None or patch.area <= 0.0:
                    continue
                distances.append(np.linalg.norm(patch.p_WC - closed.p_OCp[k]))
                area_ratios.append(patch.area / closed.area[k])
                band_distances.append(np.linalg.norm(old.p_WC - closed.p_OCp[k]))
    assert len(distances) >= 24
    assert np.median(distances) <= 2.0e-3
    assert 0.5 <= np.median(area_ratios) <= 2.0
    # The test tells the models apart: the 0.1 mm band's contacts sit on the first-touch edge.
    assert np.median(band_distances) > 2.0e-3


def test_the_fidelity_measurement_tells_the_pressed_patch_from_the_band(small_build):
    from drake_grasp.evaluation.label_fidelity import QUANTITIES, patches_against_simulation
    from drake_grasp.evaluation.sources import load_source

    source = load_source(small_build / "crate_s0.h5")
    rows, skipped = patches_against_simulation(source, np.arange(2), [None, 1.0e-4])
    assert skipped == 0 and set(rows) == {"pressed", "band 0.1 mm"}
    for model in rows.values():
        assert set(model) == set(QUANTITIES) and len(model["area_ratio"]) >= 6
    pressed, band = rows["pressed"], rows["band 0.1 mm"]
    assert np.median(pressed["point_to_pressure"]) < np.median(band["point_to_pressure"])
    assert np.median(band["area_ratio"]) < 0.2 < np.median(pressed["area_ratio"])
