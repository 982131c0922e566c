"""Contact queries where a convex hull gives the wrong answer, against independent references.

References, computed without Drake:
- closing contacts: the object's mesh clipped to the gripper's closing region by six plane cuts
  (trimesh), whose extreme vertices along x_G are the first-touch points of the two fingers;
- collisions: python-fcl's exact triangle-mesh-versus-box test, plus a point-in-mesh test of the
  box centre for a box wholly inside the object.
"""

from __future__ import annotations

import fcl
import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose

import drake_grasp as dg
from drake_grasp.sampling import antipodal_candidate_poses


def reference_closing_extremes(mesh, spec, X_WG):
    """Returns (x_max, x_min) along x_G of the surface inside the closing region, or None."""
    X_GW = np.linalg.inv(X_WG)
    local = mesh.copy()
    local.apply_transform(X_GW)
    low = spec.closing_region_center_G - 0.5 * spec.closing_region_size
    high = spec.closing_region_center_G + 0.5 * spec.closing_region_size
    for axis in range(3):
        normal = np.eye(3)[axis]
        local = trimesh.intersections.slice_mesh_plane(local, normal, low[axis] * normal)
        if len(local.faces) == 0:
            return None
        local = trimesh.intersections.slice_mesh_plane(local, -normal, high[axis] * normal)
        if len(local.faces) == 0:
            return None
    x = local.vertices[np.unique(local.faces)][:, 0]
    return x.max(), x.min()


def reference_patch(mesh, spec, X_WG, finger_sign, band):
    """The contact point and inward normal of a finger's patch, from trimesh plane cuts of the
    object's mesh in G: the region, then the band below the extreme; None if nothing is in it.

    The point is the patch's point nearest to its area-weighted centroid, the normal minus the
    area-weighted mean outward normal of the faces that face the finger.
    """
    extremes = reference_closing_extremes(mesh, spec, X_WG)
    if extremes is None:
        return None
    local = mesh.copy()
    local.apply_transform(np.linalg.inv(X_WG))
    low = spec.closing_region_center_G - 0.5 * spec.closing_region_size
    high = spec.closing_region_center_G + 0.5 * spec.closing_region_size
    if finger_sign > 0:
        low[0] = extremes[0] - band
    else:
        high[0] = extremes[1] + band
    facing = local.face_normals[:, 0] * finger_sign > 1e-6
    local = trimesh.Trimesh(local.vertices, local.faces[facing], process=False)
    for axis in range(3):
        normal = np.eye(3)[axis]
        for n, origin in ((normal, low[axis] * normal), (-normal, high[axis] * normal)):
            local = trimesh.intersections.slice_mesh_plane(local, n, origin)
            if len(local.faces) == 0:
                return None
    areas = local.area_faces
    centroid = (areas[:, None] * local.triangles_center).sum(axis=0) / areas.sum()
    point, _, _ = trimesh.proximity.closest_point(local, centroid[None])
    outward = (areas[:, None] * local.face_normals).sum(axis=0)
    R_WG, p_WG = X_WG[:3, :3], X_WG[:3, 3]
    return R_WG @ point[0] + p_WG, -R_WG @ (outward / np.linalg.norm(outward))


def reference_collisions(mesh, spec, X_WG):
    """Returns (palm, finger) collision flags from python-fcl and a point-in-mesh test."""
    model = fcl.BVHModel()
    model.beginModel(len(mesh.vertices), len(mesh.faces))
    model.addSubModel(mesh.vertices, mesh.faces)
    model.endModel()
    mesh_object = fcl.CollisionObject(model, fcl.Transform())
    flags = {"palm": False, "finger": False}
    for box in spec.boxes_open:
        X_WB = X_WG @ box.X_GB
        box_object = fcl.CollisionObject(
            fcl.Box(*box.size), fcl.Transform(X_WB[:3, :3], X_WB[:3, 3])
        )
        hit = fcl.collide(mesh_object, box_object, fcl.CollisionRequest(), fcl.CollisionResult())
        hit = hit > 0 or bool(mesh.contains(X_WB[None, :3, 3])[0])
        flags["finger" if box.is_finger_pad else "palm"] |= hit
    return flags["palm"], flags["finger"]


def hull_contains_any_box_centre(mesh, spec, X_WG) -> bool:
    centres_W = np.array([(X_WG @ b.X_GB)[:3, 3] for b in spec.boxes_open])
    return bool(mesh.convex_hull.contains(centres_W).any())


@pytest.fixture(scope="module")
def ring(tmp_path_factory):
    """A thin torus (R = 0.15 m, r = 0.025 m) lying in the xy plane."""
    path = tmp_path_factory.mktemp("ring") / "ring.obj"
    trimesh.creation.torus(
        major_radius=0.15, minor_radius=0.025, major_sections=96, minor_sections=48
    ).export(path)
    return dg.load_object(path, mass=1.0)


def test_grasp_through_the_hole_of_a_torus(ring, grippers):
    # The 0.1 mm band, whose patch is the two edge pieces below (pressed with the grip force,
    # the pad reaches the wall across its whole width).
    scene = dg.GraspScene(ring, grippers=grippers, config=dg.SceneConfig(contact_band=1.0e-4))
    # Each gripper comes down over the ring's tube, its inner finger in the hole.
    X_WG = np.stack(
        [
            fingertip_pose(spec, [side * 0.15, 0.0, 0.0], [0, 0, -1], [side, 0, 0])
            for spec, side in zip(grippers, (+1, -1), strict=True)
        ]
    )
    c = scene.contacts(X_WG)
    assert c.graspable.all()
    # The flat inner pad (half width b along y) meets the hole's wall at its two edges.
    for arm, spec in enumerate(grippers):
        b = 0.5 * spec.closing_region_size[1]
        inner_x = np.sqrt(0.125**2 - b**2)
        assert c.widths[0, arm] == pytest.approx(0.175 - inner_x, abs=2e-4)
        np.testing.assert_allclose(
            np.abs(c.points[0, 2 * arm : 2 * arm + 2, 0]), [0.175, inner_x], atol=2e-4
        )
        expected = reference_closing_extremes(ring.mesh, spec, X_WG[arm])
        assert c.widths[0, arm] == pytest.approx(expected[0] - expected[1], abs=1e-6)
    _, distance, _ = trimesh.proximity.closest_point(ring.mesh, c.points[0])
    assert distance.max() < 1e-6
    # The inner fingers' inward normals point away from the ring's centre.
    assert c.normals[0, 1, 0] > 0.9 and c.normals[0, 3, 0] < -0.9
    for arm, spec in enumerate(grippers):
        assert hull_contains_any_box_centre(ring.mesh, spec, X_WG[arm])


def test_gripper_inside_the_tyre_hole_touches_nothing(grippers):
    tyre = dg.load_object("tyre", seed=0)
    scene = dg.GraspScene(tyre, grippers=grippers)
    mid_height = 0.5 * tyre.parameters["width"]
    X_WG = np.stack(
        [
            fingertip_pose(spec, [0.0, y, mid_height], [0, 0, -1], [1, 0, 0])
            for spec, y in zip(grippers, (-0.08, 0.08), strict=True)
        ]
    )
    c = scene.contacts(X_WG)
    assert not c.found.any() and not c.object_collision.any()
    for arm, spec in enumerate(grippers):
        assert hull_contains_any_box_centre(tyre.mesh, spec, X_WG[arm])


def test_fingers_inside_a_bucket_and_on_its_wall(grippers):
    bucket = dg.load_object("bucket", seed=0)
    p = bucket.parameters
    scene = dg.GraspScene(bucket, grippers=grippers)
    panda = grippers[0]
    # Fingers hang in the cavity beside the handle's plane (y = 0), palm above the rim.
    in_cavity = fingertip_pose(panda, [0.0, 0.06, p["height"] - 0.03], [0, 0, -1], [1, 0, 0])
    c = scene.single_contacts(in_cavity, arm=0)
    assert not c.found[0, 0] and not c.object_collision[0, 0]
    assert hull_contains_any_box_centre(bucket.mesh, panda, in_cavity)
    # Closing on the wall, one finger inside and one outside, below the rim bead.
    wall_radius = 0.5 * (p["top_radius"] + p["cavity_radius"])
    on_wall = fingertip_pose(panda, [0.0, wall_radius, p["height"] - 0.06], [0, 0, -1], [0, -1, 0])
    c = scene.single_contacts(on_wall, arm=0)
    expected = reference_closing_extremes(bucket.mesh, panda, on_wall)
    assert c.found[0, 0] and expected is not None
    assert c.widths[0, 0] == pytest.approx(expected[0] - expected[1], abs=1e-6)
    assert c.widths[0, 0] < 0.03  # a thin wall, not the bucket's diameter as its hull would say


def test_chair_gap_between_legs_and_a_leg_grasp(grippers):
    chair = dg.load_object("chair", seed=0)
    p = chair.parameters
    scene = dg.GraspScene(chair, grippers=grippers)
    panda = grippers[0]
    under_seat = fingertip_pose(panda, [0.0, 0.0, 0.25], [0, 0, -1], [1, 0, 0])
    c = scene.single_contacts(under_seat, arm=0)
    assert not c.found[0, 0] and not c.object_collision[0, 0]
    assert hull_contains_any_box_centre(chair.mesh, panda, under_seat)
    # Reaching out of the gap towards a leg and closing across it.
    leg = [p["leg_x"], p["leg_y"], 0.5 * (p["stretcher_z"] + p["seat_bottom_z"])]
    leg_grasp = fingertip_pose(panda, leg, [0, 1, 0], [1, 0, 0])
    c = scene.single_contacts(leg_grasp, arm=0)
    assert c.found[0, 0] and not c.object_collision[0, 0]
    assert c.widths[0, 0] == pytest.approx(p["leg_thickness"], abs=1e-4)


@pytest.mark.parametrize("name", ["bucket", "chair", "tyre", "basket", "drone", "shelf"])
def test_sampled_poses_agree_with_independent_references(name, grippers):
    obj = dg.load_object(name, seed=1)
    # The fixed-band patch, which the reference below re-derives (the pressed patch has its
    # own tests in test_contacts_pressed_patch.py).
    scene = dg.GraspScene(obj, grippers=grippers, config=dg.SceneConfig(contact_band=1.0e-4))
    for arm, spec in enumerate(grippers):
        poses = antipodal_candidate_poses(obj.mesh, spec, num_surface_points=12, seed=arm)
        # Shift half of them along their approach axis so that many collide.
        poses[::2, :3, 3] += 0.03 * poses[::2, :3, 2]
        c = scene.single_contacts(poses, arm=arm)
        for i, X_WG in enumerate(poses):
            expected = reference_closing_extremes(obj.mesh, spec, X_WG)
            assert c.found[i, arm] == (expected is not None)
            if expected is not None:
                assert c.widths[i, arm] == pytest.approx(expected[0] - expected[1], abs=1e-6)
                # A contact lies within the contact band of its finger's first touch (to the
                # 1e-6 m that Drake's and the reference's extremes share), at the patch's point
                # nearest to its centroid, with the patch's mean normal.
                p_GC = (c.points[i, 2 * arm : 2 * arm + 2] - X_WG[:3, 3]) @ X_WG[:3, :3]
                band = scene.config.contact_band
                np.testing.assert_allclose(p_GC[:, 0], expected, atol=band + 1e-6)
                for finger, sign in enumerate((1.0, -1.0)):
                    ref = reference_patch(obj.mesh, spec, X_WG, sign, band)
                    if ref is not None:
                        np.testing.assert_allclose(c.points[i, 2 * arm + finger], ref[0], atol=1e-5)
                        np.testing.assert_allclose(
                            c.normals[i, 2 * arm + finger], ref[1], atol=1e-4
                        )
            palm, finger = reference_collisions(obj.mesh, spec, X_WG)
            assert c.palm_collision[i, arm] == palm
            assert c.finger_collision[i, arm] == finger
