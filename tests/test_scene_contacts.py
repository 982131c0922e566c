"""Exact contact queries on primitives whose contacts can be worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose

import drake_grasp as dg
from drake_grasp.sampling import antipodal_candidate_poses
from drake_grasp.scene import grasp_scene
from drake_grasp.scene.grasp_scene import mid_plane_offsets


@pytest.fixture(scope="module")
def box_scene(box_object, grippers):
    obj, _ = box_object
    return dg.GraspScene(obj, grippers=grippers)


def _box_pair(box_object, grippers, depth_inside: float):
    """Left and right grippers grasp the box's 0.06 m thickness at either end, from outside."""
    obj, X_WB = box_object
    R_WB, p_WB = X_WB[:3, :3], X_WB[:3, 3]
    poses = []
    for side, spec in zip((+1, -1), grippers, strict=True):
        p_BTcp = np.array([side * (0.15 - depth_inside), 0.0, 0.0])
        poses.append(fingertip_pose(spec, R_WB @ p_BTcp + p_WB, -side * R_WB[:, 0], R_WB[:, 2]))
    return np.stack(poses), R_WB, p_WB


def test_box_contacts_widths_and_normals_for_both_grippers(box_scene, box_object, grippers):
    X_WG, R_WB, p_WB = _box_pair(box_object, grippers, depth_inside=0.02)
    c = box_scene.contacts(X_WG)
    assert c.found.all() and not c.object_collision.any() and not c.gripper_collision.any()
    np.testing.assert_allclose(c.widths, [[0.06, 0.06]], atol=1e-6)
    p_BC = (c.points[0] - p_WB) @ R_WB
    # Finger 1 (+x_G = +z_B) touches the top face z_B = +0.03, finger 2 the bottom face.
    np.testing.assert_allclose(p_BC[:, 2], [0.03, -0.03, 0.03, -0.03], atol=1e-6)
    n_BC = c.normals[0] @ R_WB
    np.testing.assert_allclose(n_BC, [[0, 0, -1], [0, 0, 1], [0, 0, -1], [0, 0, 1]], atol=1e-6)
    # Contacts lie on the pads' footprint: within 0.02 m of the box ends, centred in y.
    assert np.all(np.abs(np.abs(p_BC[:, 0]) - 0.13) < 0.03)
    np.testing.assert_allclose(p_BC[:, 1], 0.0, atol=1e-6)


def test_cylinder_width_matches_diameter(cylinder_object, grippers):
    scene = dg.GraspScene(cylinder_object, grippers=grippers)
    poses = []
    for spec, y in zip(grippers, (0.1, -0.1), strict=True):
        # From above, the palm 5 mm clear of the cylinder's top (z = 0.23).
        palm_top_G = max(b.corners_G()[:, 2].max() for b in spec.boxes_open if not b.is_finger_pad)
        tcp_z = 0.235 - (spec.tcp_offset - palm_top_G)
        poses.append(fingertip_pose(spec, [0.0, y, tcp_z], [0, 0, -1], [1, 0, 0]))
    X_WG = np.stack(poses)
    c = scene.contacts(X_WG)
    assert c.graspable.all()
    np.testing.assert_allclose(c.widths, [[0.06, 0.06]], atol=1e-4)
    np.testing.assert_allclose(c.points[0, :, 0], [0.03, -0.03, 0.03, -0.03], atol=1e-4)
    np.testing.assert_allclose(c.points[0, :, 2], 0.2, atol=1e-4)
    np.testing.assert_allclose(c.normals[0, :, 0], [-1, 1, -1, 1], atol=1e-3)


def test_centred_moves_each_gripper_onto_the_mid_plane_of_its_contacts(
    box_scene, box_object, grippers
):
    # Centred by hand: the box's faces z_B = +-0.03 are parallel to the pads, so the contacts'
    # midpoint is on z_B = 0 and each gripper's centre must end there, having moved along its
    # own x_G only (a sign error would double the offsets instead).
    X_WG, R_WB, p_WB = _box_pair(box_object, grippers, depth_inside=0.02)
    off_centre = X_WG.copy()
    for arm, offset in ((0, 0.008), (1, -0.006)):
        off_centre[arm, :3, 3] += offset * off_centre[arm, :3, 0]
    assert box_scene.contacts(off_centre).graspable.all()
    centred = box_scene.centred(off_centre)
    assert centred.shape == (1, 2, 4, 4)
    np.testing.assert_allclose(centred[0], X_WG, atol=1e-6)
    # A gripper that closes on nothing stays where it is; the other is still centred.
    off_centre[1, :3, 3] += 0.5 * R_WB[:, 1]
    centred = box_scene.centred(off_centre)[0]
    np.testing.assert_allclose(centred[1], off_centre[1], atol=1e-12)
    np.testing.assert_allclose(centred[0], X_WG[0], atol=1e-6)
    # One gripper alone: the same move.
    single = box_scene.centred_singles(off_centre[0], arm=0)
    np.testing.assert_allclose(single, X_WG[None, 0], atol=1e-6)


# A pair the shipped DAGDiff sampled on the bar (seed 0): its first centring move brings other
# surface between the left pads, whose contacts then lie 8 mm off the mid-plane again.
BAR_PAIR_TWO_MOVES = [
    [
        [-0.010987919275327773, 0.9915530764743029, 0.12923529767189562, 0.13331927359104156],
        [-0.4952375332634437, -0.11767504030663452, 0.8607510502671325, -0.10070455074310303],
        [0.8686881208334425, -0.05454430697310747, 0.4923473035365228, -0.006462302058935165],
        [0.0, 0.0, 0.0, 1.0],
    ],
    [
        [-0.14611540618800226, -0.9881334003574472, 0.04735684926749034, 0.3474969267845154],
        [-0.8175917290773689, 0.14757116187722813, 0.5565667226186655, -0.06948555260896683],
        [-0.5569506734162306, 0.042604404469887114, -0.8294521156166714, 0.10756843537092209],
        [0.0, 0.0, 0.0, 1.0],
    ],
]


def test_centred_repeats_the_move_until_the_contacts_are_on_the_mid_plane(monkeypatch):
    scene = dg.GraspScene(dg.load_object("bar"), ("panda_hand", "panda_hand"))
    X_WG = np.array(BAR_PAIR_TWO_MOVES)[None]

    def worst_offset(X):
        c = scene.contacts(X)
        assert c.found.all()
        return max(
            np.abs(
                mid_plane_offsets(scene.grippers[a], X[:, a], c.points[:, 2 * a : 2 * a + 2])
            ).max()
            for a in (0, 1)
        )

    monkeypatch.setattr(grasp_scene, "CENTRING_MOVES", 1)
    assert worst_offset(scene.centred(X_WG)) > 1e-3
    monkeypatch.undo()
    centred = scene.centred(X_WG)
    assert worst_offset(centred) < 1e-6
    # Along each gripper's own closing axis only: the rotations are untouched.
    np.testing.assert_allclose(centred[..., :3, :3], X_WG[..., :3, :3], atol=1e-12)
    along_x = np.einsum("nai,nai->na", centred[..., :3, 3] - X_WG[..., :3, 3], X_WG[..., :3, 0])
    np.testing.assert_allclose(
        np.linalg.norm(centred[..., :3, 3] - X_WG[..., :3, 3], axis=-1), np.abs(along_x), atol=1e-12
    )
    single = scene.centred_singles(X_WG[:, 0], arm=0)
    c = scene.single_contacts(single, arm=0)
    assert abs(mid_plane_offsets(scene.grippers[0], single, c.points[:, :2])[0]) < 1e-6


def test_palm_collision_when_pushed_too_deep(box_scene, box_object, grippers):
    X_WG, _, _ = _box_pair(box_object, grippers, depth_inside=0.08)
    c = box_scene.contacts(X_WG)
    assert c.palm_collision.all() and not c.finger_collision.any()
    assert c.found.all() and not c.graspable.any()


def test_finger_collision_when_object_is_wider_than_the_opening(box_scene, box_object, grippers):
    obj, X_WB = box_object
    R_WB, p_WB = X_WB[:3, :3], X_WB[:3, 3]
    # Close across the 0.20 m width: the open fingers already cut into the box.
    X_WG = np.stack(
        [
            fingertip_pose(
                spec, R_WB @ [0.0, 0.0, side * 0.02] + p_WB, -side * R_WB[:, 2], R_WB[:, 1]
            )
            for spec, side in zip(grippers, (+1, -1), strict=True)
        ]
    )
    c = box_scene.contacts(X_WG)
    assert c.finger_collision.all()


def test_nothing_between_the_fingers(box_scene, grippers):
    X_WG = np.stack(
        [
            fingertip_pose(spec, [5.0, 5.0 * arm, 0.0], [0, 0, -1], [1, 0, 0])
            for arm, spec in enumerate(grippers)
        ]
    )
    c = box_scene.contacts(X_WG)
    assert not c.found.any() and not c.object_collision.any()
    assert np.isnan(c.points).all() and np.isnan(c.widths).all()


def test_gripper_wholly_inside_the_object_collides(tmp_path, grippers):
    # No surface crosses any gripper box here: only the inside test can see the collision.
    path = tmp_path / "block.stl"
    trimesh.creation.box((1.0, 1.0, 1.0)).export(path)
    scene = dg.GraspScene(dg.load_object(path, mass=50.0), grippers=grippers)
    X_WG = np.stack([np.eye(4), np.eye(4)])
    X_WG[:, :3, 3] = [[0.0, -0.1, -0.05], [0.0, 0.1, -0.05]]
    c = scene.contacts(X_WG)
    assert c.palm_collision.all() and c.finger_collision.all() and not c.found.any()


def test_gripper_gripper_collision(box_scene, grippers):
    X = fingertip_pose(grippers[0], [5.0, 0.0, 0.0], [0, 0, -1], [1, 0, 0])
    assert box_scene.contacts(np.stack([X, X])).gripper_collision.all()
    X_far = X.copy()
    X_far[:3, 3] += [0.0, 0.5, 0.0]
    assert not box_scene.contacts(np.stack([X, X_far])).gripper_collision.any()


def test_single_contacts_match_pair_contacts(box_scene, box_object, grippers):
    X_WG, _, _ = _box_pair(box_object, grippers, depth_inside=0.02)
    for arm in (0, 1):
        single = box_scene.single_contacts(X_WG[arm], arm=arm)
        pair = box_scene.contacts(X_WG)
        np.testing.assert_allclose(
            single.points[0, 2 * arm : 2 * arm + 2], pair.points[0, 2 * arm : 2 * arm + 2]
        )
        assert not single.found[0, 1 - arm]


@pytest.mark.parametrize("arm", [0, 1])
def test_sampled_contacts_lie_on_surface_with_inward_normals(
    box_scene, box_object, cylinder_object, grippers, arm
):
    for obj, scene in ((box_object[0], box_scene), (cylinder_object, None)):
        scene = scene or dg.GraspScene(obj, grippers=grippers)
        poses = antipodal_candidate_poses(obj.mesh, grippers[arm], num_surface_points=60, seed=arm)
        c = scene.single_contacts(poses, arm=arm)
        found = c.found[:, arm]
        assert found.sum() > 20
        points = c.points[found, 2 * arm : 2 * arm + 2].reshape(-1, 3)
        normals = c.normals[found, 2 * arm : 2 * arm + 2].reshape(-1, 3)
        _, distance, _ = trimesh.proximity.closest_point(obj.mesh, points)
        assert distance.max() < 1e-3
        # trimesh's signed distance is positive inside: a step along an inward normal enters.
        inside = trimesh.proximity.signed_distance(obj.mesh, points + 5e-4 * normals)
        outside = trimesh.proximity.signed_distance(obj.mesh, points - 5e-4 * normals)
        assert (inside > 0).all() and (outside < 0).all()
        assert (c.widths[found, arm] <= grippers[arm].max_width + 1e-9).all()


def test_invalid_poses_are_rejected_with_the_argument_named(box_scene):
    with pytest.raises(ValueError, match=r"X_WG must have shape"):
        box_scene.contacts(np.eye(4))
    bad = np.stack([np.eye(4), np.eye(4)])
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="X_WG has non-finite"):
        box_scene.contacts(bad)
    scaled = np.stack([np.eye(4), np.eye(4)])
    scaled[1, :3, :3] *= 1000.0
    with pytest.raises(ValueError, match="not a rigid transform"):
        box_scene.contacts(scaled)
    with pytest.raises(ValueError, match="arm must be"):
        box_scene.single_contacts(np.eye(4), arm=2)
