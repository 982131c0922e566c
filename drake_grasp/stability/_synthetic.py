"""Synthetic dual-arm contact sets for validating and benchmarking the force-closure solvers.

This is test and benchmark support, not the project's grasp sampler: it casts antipodal rays on
the library objects (``drake_grasp.objects.load_object``; simple trimesh primitives stand in if
that package is unavailable) and pairs the resulting single grasps at random, which exercises
every branch of the solvers with the contact geometry the real pipeline produces, without the
gripper collision checks that only decide which grasps are kept.

A single grasp: a surface point p1 with inward normal n1, a ray from p1 along n1 tilted by a
random angle inside the friction cone, and its first exit through the surface, p2 with inward
normal n2. It is kept when the width is below the opening and the grasp axis lies inside both
friction cones (antipodal). A pair is two distinct single grasps, ordered
[left finger 1, left finger 2, right finger 1, right finger 2].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

__all__ = [
    "NotEnoughGraspsError",
    "SyntheticObject",
    "library_like_objects",
    "sample_antipodal_pairs",
    "sample_library_pairs",
    "validation_objects",
]


class NotEnoughGraspsError(RuntimeError):
    """Raised when a mesh has too few antipodal grasps within the opening."""


@dataclass
class SyntheticObject:
    """A mesh with the attributes the force-closure test reads (``com``, ``mass``, ``friction``).

    Attributes:
        name: Object name.
        mesh: Watertight triangle mesh in W (m).
        com: (3,) centre of mass in W (m).
        mass: Mass (kg).
        friction: Friction coefficient (-).
    """

    name: str
    mesh: trimesh.Trimesh
    com: np.ndarray
    mass: float
    friction: float = 0.4


def _hollow(outer: trimesh.Trimesh, inner: trimesh.Trimesh) -> trimesh.Trimesh:
    return trimesh.boolean.difference([outer, inner], engine="manifold")


def library_like_objects() -> list[SyntheticObject]:
    """Returns six watertight objects of library-like size and shape (uniform density COM)."""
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


def validation_objects(seed: int = 0) -> list[Any]:
    """Returns every library object (``load_object(name, seed)``), or the primitives if the
    objects package cannot be imported."""
    try:
        from drake_grasp.objects import library_names, load_object
    except ImportError:
        return library_like_objects()
    return [load_object(name, seed=seed) for name in library_names()]


def sample_library_pairs(
    num_pairs: int, *, seed: int = 0, objects: list[Any] | None = None
) -> list[tuple[Any, np.ndarray, np.ndarray]]:
    """Samples about `num_pairs` pairs spread evenly over the validation objects.

    Objects on which too few antipodal grasps fit the opening are skipped.

    Returns:
        A list of (object, p_WC (M, 4, 3), n_WC (M, 4, 3)), one entry per object used.
    """
    objects = validation_objects(seed) if objects is None else objects
    grasps = []
    for k, obj in enumerate(objects):
        rng = np.random.default_rng(seed + k)
        try:
            grasps.append(
                (obj, rng, *sample_antipodal_grasps(obj.mesh, 500, mu=obj.friction, rng=rng))
            )
        except NotEnoughGraspsError:
            continue
    if not grasps:
        raise NotEnoughGraspsError("no object has enough antipodal grasps")
    per_object = -(-num_pairs // len(grasps))
    return [(obj, *_pair_at_random(p, n, per_object, rng)) for obj, rng, p, n in grasps]


def _pair_at_random(
    p: np.ndarray, n: np.ndarray, num_pairs: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Pairs distinct single grasps at random (with replacement over the n-choose-2 pairs)."""
    m = len(p)
    left = rng.integers(0, m, num_pairs)
    right = (left + rng.integers(1, m, num_pairs)) % m
    return np.concatenate([p[left], p[right]], axis=1), np.concatenate([n[left], n[right]], axis=1)


def sample_antipodal_grasps(
    mesh: trimesh.Trimesh,
    num_grasps: int,
    *,
    mu: float = 0.4,
    max_width: float = 0.085,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Samples antipodal single grasps by ray casting.

    Args:
        mesh: Watertight mesh in W (m).
        num_grasps: Number of grasps wanted.
        mu: Friction coefficient bounding the tilt of the ray and the antipodal test.
        max_width: Largest allowed distance between the two contacts (m).
        rng: Random generator.

    Returns:
        (p_WC (M, 2, 3), n_WC (M, 2, 3)) contact points and inward unit normals, M = num_grasps.
    """
    half_angle = np.arctan(mu)
    points, normals = [], []
    have = 0
    for _ in range(100):
        count = max(4 * (num_grasps - have), 256)
        p1, face = trimesh.sample.sample_surface(mesh, count, seed=int(rng.integers(2**31)))
        n1 = -mesh.face_normals[face]
        # Tilt the ray within the friction cone: a uniform azimuth and a polar angle up to alpha.
        helper = np.where(np.abs(n1[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        u = np.cross(n1, helper)
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        v = np.cross(n1, u)
        phi = rng.uniform(0.0, 2.0 * np.pi, count)[:, None]
        theta = rng.uniform(0.0, half_angle, count)[:, None]
        axis = np.cos(theta) * n1 + np.sin(theta) * (np.cos(phi) * u + np.sin(phi) * v)
        origins = p1 + 1e-6 * axis
        hits, ray_index, hit_face = mesh.ray.intersects_location(origins, axis, multiple_hits=False)
        p2 = np.full_like(p1, np.nan)
        n2 = np.full_like(p1, np.nan)
        p2[ray_index] = hits
        n2[ray_index] = -mesh.face_normals[hit_face]
        width = np.linalg.norm(p2 - p1, axis=1)
        with np.errstate(invalid="ignore"):
            grasp_axis = (p2 - p1) / width[:, None]
            cos_limit = np.cos(half_angle)
            ok = (
                np.isfinite(width)
                & (width > 1e-4)
                & (width <= max_width)
                & (np.sum(grasp_axis * n1, axis=1) >= cos_limit)
                & (np.sum(-grasp_axis * n2, axis=1) >= cos_limit)
            )
        points.append(np.stack([p1[ok], p2[ok]], axis=1))
        normals.append(np.stack([n1[ok], n2[ok]], axis=1))
        have += int(ok.sum())
        if have >= num_grasps:
            break
    p_WC = np.concatenate(points)[:num_grasps]
    n_WC = np.concatenate(normals)[:num_grasps]
    if len(p_WC) < num_grasps:
        raise NotEnoughGraspsError(f"found only {len(p_WC)} of {num_grasps} antipodal grasps")
    return p_WC, n_WC


def sample_antipodal_pairs(
    obj: Any,
    num_pairs: int,
    *,
    num_grasps: int = 500,
    max_width: float = 0.085,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Samples dual-arm pairs of antipodal grasps on one object.

    Args:
        obj: The object: ``.mesh`` (m, in W) and ``.friction``.
        num_pairs: Number of pairs (sampled with replacement from the n-choose-2 pairs).
        num_grasps: Number of single grasps to pair.
        max_width: Gripper opening (m).
        seed: Random seed; the same seed gives the same pairs.

    Returns:
        (p_WC (N, 4, 3), n_WC (N, 4, 3)), contacts ordered [left f1, left f2, right f1,
        right f2], normals inward.
    """
    rng = np.random.default_rng(seed)
    p, n = sample_antipodal_grasps(
        obj.mesh, num_grasps, mu=obj.friction, max_width=max_width, rng=rng
    )
    return _pair_at_random(p, n, num_pairs, rng)
