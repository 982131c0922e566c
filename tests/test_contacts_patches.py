"""A finger's contact is the centre of the patch its pad presses: hand-computed cases.

A flat pad touches a patch, not a point. The contact of each finger is the point of its patch
nearest to the patch's centre of pressure, with the direction of the patch's resultant pressure
force as its normal (see ``drake_grasp.scene.contacts``); the patch is the surface facing the
finger within the depth its compliant pad sinks to under the grip force.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose

import drake_grasp as dg
from drake_grasp.stability.presets import replace_preset

THETA = np.radians(10.0)  # the gripped faces' angle off vertical
HEIGHT, BOTTOM_WIDTH, LENGTH = 0.06, 0.07, 0.4  # m
PAD_BOTTOM_Z = 0.01  # m, where the pads' lower edges sit on the faces
MU = 0.4


@pytest.fixture(scope="module")
def wedge(tmp_path_factory):
    """A prism along y whose cross-section narrows upwards: faces at +-x lean in by THETA.

    One triangle pair per face, so the faces have vertices only at their ends: a contact taken
    at an extreme vertex lands wherever the mesh has one, not under the pad.
    """
    inset = HEIGHT * np.tan(THETA)
    half = 0.5 * BOTTOM_WIDTH
    section = trimesh.path.polygons.Polygon(
        [(-half, 0.0), (half, 0.0), (half - inset, HEIGHT), (-half + inset, HEIGHT)]
    )
    mesh = trimesh.creation.extrude_polygon(section, LENGTH)  # section in xy, extruded along z
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]  # section's y -> world z, extrusion -> -y
    T[:3, 3] = [0.0, 0.5 * LENGTH, 0.0]
    mesh.apply_transform(T)
    path = tmp_path_factory.mktemp("wedge") / "wedge.obj"
    mesh.export(path)
    return dg.load_object(path, mass=1.0, friction=MU)


def _wedge_pair(panda, y: float) -> np.ndarray:
    """Both hands from above, closing along x, at y = +-y, pads' lower edges at PAD_BOTTOM_Z."""
    pad_bottom_G = panda.closing_region_center_G[2] + 0.5 * panda.closing_region_size[2]
    poses = []
    for side in (1.0, -1.0):
        X_WG = fingertip_pose(panda, [0.0, side * y, 0.0], [0, 0, -1], [1, 0, 0])
        X_WG[2, 3] = PAD_BOTTOM_Z + pad_bottom_G  # z_G points down: the pad ends lowest
        poses.append(X_WG)
    return np.stack(poses)


def _flip_mass(c, obj, grippers) -> tuple[float, dg.stability.ForceClosureResult]:
    """Bisection on the object's mass: the largest mass in force closure, and its result."""
    low, high, held = 0.1, 30.0, None
    for _ in range(30):
        mass = 0.5 * (low + high)
        fc = dg.force_closure(
            c.points,
            c.normals,
            obj,
            preset=replace_preset("physical", mass=mass),
            grippers=grippers,
        )
        if fc.stable[0]:
            low, held = mass, fc
        else:
            high = mass
    assert held is not None, "the wedge is not held even at 0.1 kg"
    return low, held


def _hand_flip_mass(force_bound: str, F: float, g: float) -> float:
    """The wedge's flip mass for two hands, four contacts, by hand.

    Each contact's inward normal points down and in, THETA below horizontal (the faces lean
    in). By symmetry (the two hands at +-y about the centre of mass, each squeezing its two
    faces symmetrically) the horizontal components cancel pairwise and every contact carries
    a quarter of m g; the moments cancel. So m* g = 4 (largest upward component of one contact
    force). With f_n along the normal and f_t in the vertical plane, up to mu f_n:
      up = f_t cos(THETA) - f_n sin(THETA).
    * normal bound f_n <= F: up = F (mu cos THETA - sin THETA), m* = 4 F (mu cos THETA -
      sin THETA) / g (Franka, F = 70 N, mu 0.4, g 9.81: 6.287 kg);
    * norm bound ||f|| <= F: the force at the cone's edge, atan(mu) from the normal, tipped up:
      up = F sin(atan(mu) - THETA), m* = 4 F sin(atan(mu) - THETA) / g (5.837 kg).
    """
    if force_bound == "normal":
        return 4.0 * F * (MU * np.cos(THETA) - np.sin(THETA)) / g
    if force_bound == "norm":
        return 4.0 * F * np.sin(np.arctan(MU) - THETA) / g
    raise AssertionError(f"no hand value for force_bound={force_bound!r}")


@pytest.mark.parametrize("y", [0.12, 0.15, 0.173])
def test_wedge_flips_at_the_hand_value_with_the_weight_shared_equally(wedge, y):
    panda = dg.load_gripper("panda_hand")
    grippers = (panda, panda)
    scene = dg.GraspScene(wedge, grippers=grippers)
    c = scene.contacts(_wedge_pair(panda, y))
    assert c.graspable.all()
    # Each patch is the strip of the face that the pad, first touching it at its lower edge,
    # presses: penetration delta - s sin(THETA) along the slant s, so the push along x over the
    # pad's width b is (E / H) cos(THETA) b delta^2 / (2 sin(THETA)) = F, and the linear
    # pressure's centre lies a third of the way up the strip, under the pad's centre
    # (E = 1e7 Pa and H = 9 mm: the Franka pad of models/sdf/panda_hand.sdf).
    b = panda.closing_region_size[1]
    delta = np.sqrt(2.0 * panda.grip_force * np.tan(THETA) * 0.009 / (1.0e7 * b))
    z = PAD_BOTTOM_Z + delta / np.sin(THETA) / 3.0 * np.cos(THETA)
    x = 0.5 * BOTTOM_WIDTH - z * np.tan(THETA)
    expected = np.array([[x, y, z], [-x, y, z], [x, -y, z], [-x, -y, z]])
    np.testing.assert_allclose(c.points[0], expected, atol=1e-6)
    n = np.array([-np.cos(THETA), 0.0, -np.sin(THETA)])
    expected_normals = np.stack([n, n * [-1, 1, 1], n, n * [-1, 1, 1]])
    # The OBJ file keeps vertices to about 1e-8 m, so the face normals to about 1e-7.
    np.testing.assert_allclose(c.normals[0], expected_normals, atol=1e-6)

    mass, fc = _flip_mass(c, wedge, grippers)
    # The bound the preset resolved to (before presets recorded it, the norm bound).
    force_bound = getattr(fc.physics, "force_bound", "norm")
    hand = _hand_flip_mass(force_bound, panda.grip_force, fc.physics.gravity)
    assert mass == pytest.approx(hand, rel=0.02)
    lift = fc.forces[0, :, 2]
    np.testing.assert_allclose(lift[:2].sum() / lift.sum(), 0.5, atol=0.005)


def test_flat_box_contacts_are_the_pad_footprint_centroid(box_object, grippers):
    obj, X_WB = box_object
    R_WB, p_WB = X_WB[:3, :3], X_WB[:3, 3]
    scene = dg.GraspScene(obj, grippers=grippers)
    depth_inside = 0.02  # fingertip centre this far inside the box's end, m
    poses, expected_x = [], []
    for side, spec in zip((+1, -1), grippers, strict=True):
        p_BTcp = np.array([side * (0.15 - depth_inside), 0.0, 0.0])
        poses.append(fingertip_pose(spec, R_WB @ p_BTcp + p_WB, -side * R_WB[:, 0], R_WB[:, 2]))
        # The pad spans z_G in [low, high]; z_G grows towards the box's middle, and z_G =
        # tcp_offset is at |x_B| = 0.15 - depth_inside. The footprint on the top and bottom
        # faces runs from |x_B| = 0.13 - (high - tcp) out to the box's end 0.15 (the pad
        # overhangs it); its centroid is midway, centred across the pad.
        high = spec.closing_region_center_G[2] + 0.5 * spec.closing_region_size[2]
        inner = 0.15 - depth_inside - (high - spec.tcp_offset)
        expected_x.append(side * 0.5 * (inner + 0.15))
    c = scene.contacts(np.stack(poses))
    assert c.graspable.all()
    p_BC = (c.points[0] - p_WB) @ R_WB
    expected = np.array(
        [
            [expected_x[0], 0.0, 0.03],
            [expected_x[0], 0.0, -0.03],
            [expected_x[1], 0.0, 0.03],
            [expected_x[1], 0.0, -0.03],
        ]
    )
    np.testing.assert_allclose(p_BC, expected, atol=1e-9)
    n_BC = c.normals[0] @ R_WB
    np.testing.assert_allclose(n_BC, [[0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, 1]], atol=1e-12)


def test_cutting_triangles_by_a_plane_matches_trimesh():
    from drake_grasp.scene.contacts import _keep_positive_side

    rng = np.random.default_rng(0)
    triangles = rng.uniform(-1.0, 1.0, (200, 3, 3))
    normal, offset = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8]), 0.1
    kept = _keep_positive_side(triangles, triangles @ normal - offset)
    vertices, faces, _ = trimesh.intersections.slice_faces_plane(
        triangles.reshape(-1, 3),
        np.arange(600).reshape(-1, 3),
        plane_normal=normal,
        plane_origin=offset * normal,
    )
    reference = vertices[faces]
    assert (kept @ normal >= offset - 1e-12).all()
    # Same area, and the same area vector: the winding of every piece is its triangle's.
    assert trimesh.triangles.area(kept).sum() == pytest.approx(
        trimesh.triangles.area(reference).sum(), rel=1e-12
    )
    area_vector = np.cross(kept[:, 1] - kept[:, 0], kept[:, 2] - kept[:, 0]).sum(axis=0)
    reference_vector = np.cross(
        reference[:, 1] - reference[:, 0], reference[:, 2] - reference[:, 0]
    ).sum(axis=0)
    np.testing.assert_allclose(area_vector, reference_vector, atol=1e-12)
