"""Synthetic dual-arm contact sets for validating and benchmarking the force-closure solvers.

The single grasps are the project's own antipodal candidates
(:func:`drake_grasp.sampling.antipodal_candidates`: ray casts on the object's true mesh, grasp
axis inside the friction cone at both contacts, width below the gripper's opening), without the
Drake scene's collision checks, which only decide which grasps a data set keeps. Pairing two
distinct single grasps at random then gives contact sets with the geometry the real pipeline
produces, both stable and unstable ones, at a fraction of a build's cost: what the solver tests
and benchmarks need.

Contacts of a pair are ordered [left finger 1, left finger 2, right finger 1, right finger 2],
finger 1 at +x_G; points p_WC in W (m), normals n_WC inward and unit.

Objects: :func:`library_like_objects` builds six trimesh primitives of library-like size (fast,
no Drake); :func:`validation_objects` loads every library object (``load_object``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from drake_grasp.grippers import GripperSpec, load_gripper
from drake_grasp.objects import GraspObject, library_names, load_object
from drake_grasp.protocols import MeshObject
from drake_grasp.sampling import antipodal_candidates

# The DG16M / DA2 gripper: its 0.085 m opening bounds the grasp width by default.
DEFAULT_GRIPPER = "robotiq_2f85"
# Rounds of fresh candidates before giving up on the number of grasps asked for.
MAX_ROUNDS = 100

__all__ = [
    "DEFAULT_GRIPPER",
    "NotEnoughGraspsError",
    "SyntheticObject",
    "library_like_objects",
    "sample_antipodal_grasps",
    "sample_antipodal_pairs",
    "sample_library_pairs",
    "validation_objects",
]


class NotEnoughGraspsError(RuntimeError):
    """Raised when a mesh has too few antipodal grasps within the gripper's opening."""


@dataclass
class SyntheticObject:
    """A mesh with what the force-closure test and the samplers read of an object.

    Satisfies :class:`drake_grasp.protocols.MeshObject`.

    Attributes:
        name: Object name.
        mesh: Watertight triangle mesh in W (m).
        com: (3,) centre of mass p_WCm in W (m).
        mass: Mass (kg).
        friction: Coulomb friction coefficient (-).
    """

    name: str
    mesh: trimesh.Trimesh
    com: np.ndarray
    mass: float
    friction: float = 0.4


def _hollow(outer: trimesh.Trimesh, inner: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([outer, inner], engine="manifold")


def library_like_objects() -> list[SyntheticObject]:
    """Returns six watertight objects of library-like size and shape.

    A plate, a tray, a bar, a tyre, a capsule and a bucket, built from trimesh primitives in W
    (m), each with a uniform-density centre of mass and a fixed mass (kg), friction 0.4. The bar
    (index 2) is mostly held by random pairs; the plate (index 0) mostly not.
    """
    tray = _hollow(
        trimesh.creation.box((0.50, 0.35, 0.06)),
        trimesh.creation.box((0.46, 0.31, 0.06)).apply_translation((0.0, 0.0, 0.02)),
    )
    bucket = _hollow(
        trimesh.creation.cylinder(radius=0.15, height=0.30, sections=48),
        trimesh.creation.cylinder(radius=0.14, height=0.30, sections=48).apply_translation(
            (0.0, 0.0, 0.01)
        ),
    )
    meshes = {
        "plate": trimesh.creation.box((0.50, 0.35, 0.03)),
        "tray": tray,
        "bar": trimesh.creation.cylinder(radius=0.025, height=0.9, sections=32),
        "tyre": trimesh.creation.annulus(r_min=0.18, r_max=0.23, height=0.07, sections=64),
        "capsule": trimesh.creation.capsule(radius=0.035, height=0.6, count=(16, 16)),
        "bucket": bucket,
    }
    masses = {"plate": 3.0, "tray": 2.0, "bar": 4.0, "tyre": 8.0, "capsule": 2.5, "bucket": 1.5}
    return [
        SyntheticObject(name=name, mesh=mesh, com=np.asarray(mesh.center_mass), mass=masses[name])
        for name, mesh in meshes.items()
    ]


def validation_objects(seed: int = 0) -> list[GraspObject]:
    """Returns every library object, ``load_object(name, seed=seed)``, in library order."""
    return [load_object(name, seed=seed) for name in library_names()]


def _gripper_spec(gripper: GripperSpec | str) -> GripperSpec:
    return gripper if isinstance(gripper, GripperSpec) else load_gripper(gripper)


def sample_antipodal_grasps(
    mesh: trimesh.Trimesh,
    num_grasps: int,
    *,
    mu: float = 0.4,
    gripper: GripperSpec | str = DEFAULT_GRIPPER,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Antipodal single grasps from the project's sampler, without the scene's collision checks.

    Rounds of :func:`drake_grasp.sampling.antipodal_candidates` (one approach angle each: the
    approach does not move the contacts) are drawn until ``num_grasps`` are found.

    Args:
        mesh: Watertight mesh in W (m).
        num_grasps: Number of grasps wanted.
        mu: Friction coefficient of the sampling cone (-).
        gripper: The gripper (or its name) whose opening bounds the grasp width.
        rng: Random generator; the same state gives the same grasps.

    Returns:
        (p_WC (M, 2, 3), n_WC (M, 2, 3)): contacts [finger 1 at +x_G, finger 2] in W (m) and
        their inward unit normals, M = num_grasps.

    Raises:
        NotEnoughGraspsError: If fewer than ``num_grasps`` are found in ``MAX_ROUNDS`` rounds.
    """
    spec = _gripper_spec(gripper)
    points, normals = [], []
    have = 0
    for _ in range(MAX_ROUNDS):
        candidates = antipodal_candidates(
            mesh,
            spec,
            num_surface_points=max(4 * (num_grasps - have), 256),
            num_approach_angles=1,
            mu=mu,
            seed=int(rng.integers(2**31)),
        )
        points.append(candidates.p_WC)
        normals.append(candidates.n_WC)
        have += len(candidates)
        if have >= num_grasps:
            break
    p_WC = np.concatenate(points)[:num_grasps]
    n_WC = np.concatenate(normals)[:num_grasps]
    if len(p_WC) < num_grasps:
        raise NotEnoughGraspsError(
            f"found only {len(p_WC)} of {num_grasps} antipodal grasps narrower than "
            f"{spec.name}'s opening ({spec.max_width} m); ask for fewer or use a wider gripper"
        )
    return p_WC, n_WC


def _pair_at_random(
    p: np.ndarray, n: np.ndarray, num_pairs: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs distinct single grasps at random (with replacement over the n-choose-2 pairs)."""
    m = len(p)
    left = rng.integers(0, m, num_pairs)
    right = (left + rng.integers(1, m, num_pairs)) % m
    return np.concatenate([p[left], p[right]], axis=1), np.concatenate([n[left], n[right]], axis=1)


def sample_antipodal_pairs(
    obj: MeshObject,
    num_pairs: int,
    *,
    num_grasps: int = 500,
    gripper: GripperSpec | str = DEFAULT_GRIPPER,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Samples dual-arm pairs of antipodal grasps on one object.

    Args:
        obj: The object: ``.mesh`` (m, in W) and ``.friction`` (the sampling cone's mu).
        num_pairs: Number of pairs (sampled with replacement from the n-choose-2 pairs).
        num_grasps: Number of single grasps to pair.
        gripper: The gripper (or its name) whose opening bounds the grasp width.
        seed: Random seed; the same seed gives the same pairs.

    Returns:
        (p_WC (N, 4, 3), n_WC (N, 4, 3)) in W (m), contacts ordered [left f1, left f2,
        right f1, right f2], normals inward.

    Raises:
        NotEnoughGraspsError: If the object has fewer than ``num_grasps`` antipodal grasps.
    """
    rng = np.random.default_rng(seed)
    p, n = sample_antipodal_grasps(obj.mesh, num_grasps, mu=obj.friction, gripper=gripper, rng=rng)
    return _pair_at_random(p, n, num_pairs, rng)


def sample_library_pairs(
    num_pairs: int,
    *,
    seed: int = 0,
    objects: list[MeshObject] | None = None,
    gripper: GripperSpec | str = DEFAULT_GRIPPER,
) -> list[tuple[MeshObject, np.ndarray, np.ndarray]]:
    """Samples about ``num_pairs`` pairs spread evenly over the objects.

    Objects on which fewer than 500 antipodal grasps fit the opening are skipped.

    Args:
        num_pairs: Pairs wanted in all; each object used gets ceil(num_pairs / objects used).
        seed: Random seed (object k uses seed + k) and the library objects' seed.
        objects: The objects (``.mesh``, ``.friction``); None: :func:`validation_objects`.
        gripper: The gripper (or its name) whose opening bounds the grasp width.

    Returns:
        A list of (object, p_WC (M, 4, 3), n_WC (M, 4, 3)), one entry per object used.

    Raises:
        NotEnoughGraspsError: If no object has enough antipodal grasps.
    """
    objects = validation_objects(seed) if objects is None else objects
    spec = _gripper_spec(gripper)
    grasps = []
    for k, obj in enumerate(objects):
        rng = np.random.default_rng(seed + k)
        try:
            p, n = sample_antipodal_grasps(obj.mesh, 500, mu=obj.friction, gripper=spec, rng=rng)
        except NotEnoughGraspsError:
            continue
        grasps.append((obj, rng, p, n))
    if not grasps:
        raise NotEnoughGraspsError(
            f"none of the {len(objects)} objects has 500 antipodal grasps within "
            f"{spec.name}'s opening ({spec.max_width} m)"
        )
    per_object = -(-num_pairs // len(grasps))
    return [(obj, *_pair_at_random(p, n, per_object, rng)) for obj, rng, p, n in grasps]
