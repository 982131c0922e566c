"""drake_grasp.testing's contact sets, and the protocols of drake_grasp.protocols.

The contacts are checked against trimesh's closest-point query (an independent path from the
ray casts that produced them): on the surface, with the face's inward normal, antipodal within
the friction cone, narrower than the gripper's opening.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

import drake_grasp as dg
from drake_grasp.protocols import ContactScene, MeshObject, PhysicalObject
from drake_grasp.testing import (
    NotEnoughGraspsError,
    library_like_objects,
    sample_antipodal_pairs,
    sample_library_pairs,
)

MU = 0.4
ROBOTIQ_OPENING = 0.085  # m, models/sdf/robotiq_2f85.sdf


def protocol_members(protocol: type) -> set[str]:
    names = set()
    for cls in protocol.__mro__:
        if cls in (object,) or not getattr(cls, "_is_protocol", False):
            continue
        names |= {n for n in vars(cls) if not n.startswith("_")}
    return names


@pytest.mark.parametrize("index", [1, 3, 5])  # tray, tyre, bucket: non-convex objects
def test_contacts_are_antipodal_points_on_the_surface(index):
    obj = library_like_objects()[index]
    p_WC, n_WC = sample_antipodal_pairs(obj, 200, num_grasps=100, seed=2)
    assert p_WC.shape == n_WC.shape == (200, 4, 3)
    points, normals = p_WC.reshape(-1, 3), n_WC.reshape(-1, 3)
    closest, distance, triangle = trimesh.proximity.closest_point(obj.mesh, points)
    assert distance.max() < 1e-6
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-9)
    # Inward: against the outward normal of the face the point lies on (where it is not on an
    # edge, whose closest face may be either neighbour).
    on_face = np.einsum("ij,ij->i", normals, -obj.mesh.face_normals[triangle]) > 1 - 1e-9
    assert on_face.mean() > 0.95
    for arm in (0, 1):
        p1, p2 = p_WC[:, 2 * arm], p_WC[:, 2 * arm + 1]
        n1, n2 = n_WC[:, 2 * arm], n_WC[:, 2 * arm + 1]
        width = np.linalg.norm(p2 - p1, axis=1)
        assert np.all((width > 0) & (width < ROBOTIQ_OPENING))
        axis = (p2 - p1) / width[:, None]
        cos_alpha = np.cos(np.arctan(MU)) - 1e-9
        assert np.all(np.einsum("ij,ij->i", axis, n1) >= cos_alpha)  # into the object at p1
        assert np.all(np.einsum("ij,ij->i", -axis, n2) >= cos_alpha)  # into it at p2
    # Two distinct single grasps per pair.
    assert np.all(np.abs(p_WC[:, :2] - p_WC[:, 2:]).max(axis=(1, 2)) > 0)


def test_the_same_seed_gives_the_same_pairs():
    obj = library_like_objects()[0]
    a = sample_antipodal_pairs(obj, 50, seed=4)
    b = sample_antipodal_pairs(obj, 50, seed=4)
    c = sample_antipodal_pairs(obj, 50, seed=5)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_a_narrow_gripper_finds_no_grasps_and_says_why():
    thick = SimpleNamespace(
        name="thick", mesh=trimesh.creation.box((0.2, 0.2, 0.2)), com=np.zeros(3), friction=0.4
    )
    with pytest.raises(NotEnoughGraspsError, match="robotiq_2f85's opening"):
        sample_antipodal_pairs(thick, 10, num_grasps=10)


def test_library_pairs_skip_objects_wider_than_the_opening():
    thick = SimpleNamespace(
        name="thick", mesh=trimesh.creation.box((0.2, 0.2, 0.2)), com=np.zeros(3), friction=0.4
    )
    bar = library_like_objects()[2]
    groups = sample_library_pairs(30, objects=[thick, bar], seed=1)
    assert [obj.name for obj, _, _ in groups] == ["bar"]
    assert groups[0][1].shape == (30, 4, 3)


@pytest.fixture(scope="module")
def scene():
    obj = library_like_objects()[2]
    bar = dg.GraspObject.from_mesh(obj.mesh, mass=obj.mass, name="bar")
    return dg.GraspScene(bar, grippers=("panda_hand", "robotiq_2f85"))


def test_the_library_types_have_every_member_of_their_protocols(scene):
    assert protocol_members(PhysicalObject) == {"com", "mass", "friction"}
    assert protocol_members(MeshObject) == {"com", "mass", "friction", "name", "mesh"}
    for obj in (scene.obj, library_like_objects()[0]):
        for name in protocol_members(MeshObject):
            assert hasattr(obj, name), (type(obj).__name__, name)
    for name in protocol_members(ContactScene):
        assert hasattr(scene, name), name
    c = scene.single_contacts(np.eye(4)[None], arm=1)
    assert c.points.shape[0] == 1
