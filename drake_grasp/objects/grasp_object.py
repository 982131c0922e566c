"""The object to be grasped: a watertight mesh in the world frame W with its mass properties.

The object frame is the world frame W: a mesh is used where it is (never re-centred), so the
centre of mass ``com`` is p_WBcm, the position of the object's centre of mass Bcm in W, and the
rotational inertia ``inertia`` is I_BBcm_W, about Bcm, expressed in W. Mass properties come from
the mesh itself: a uniform density chosen so that the solid weighs ``mass``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np
import trimesh

if TYPE_CHECKING:
    from pydrake.multibody.tree import SpatialInertia

DEFAULT_FRICTION = 0.4
"""Coulomb friction coefficient of an object that states none (DG16M's value)."""


class MeshError(ValueError):
    """An input that cannot become a ``GraspObject``.

    Raised for mesh files that are missing, unreadable or unusable (non-finite vertices, no faces,
    not watertight after repair, zero volume, millimetre units), for unknown library names and
    for non-positive or non-finite mass, friction, scale or density. The message names the file
    or argument, the problem, and where possible the fix.
    """


def require_positive_finite(value: float, argument_name: str) -> float:
    """Return ``value`` as a float, or raise if it is not a positive, finite number.

    Args:
        value: The number to check.
        argument_name: Name of the argument in the caller, used in the message.

    Returns:
        ``float(value)``.

    Raises:
        MeshError: If ``value`` is not a real number, or is zero, negative, NaN or infinite.
    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise MeshError(f"{argument_name} must be a positive number, got {value!r}") from None
    if isinstance(value, bool) or not math.isfinite(number) or number <= 0.0:
        raise MeshError(f"{argument_name} must be a positive finite number, got {value!r}")
    return number


def compute_mass_properties(mesh: trimesh.Trimesh, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """Centre of mass and central inertia of a uniform-density solid bounded by ``mesh``.

    The density is ``mass / mesh.volume``; both results are in the mesh's frame W.

    Args:
        mesh: Watertight, outward-oriented mesh in W, m.
        mass: Total mass, kg.

    Returns:
        (p_WBcm, I_BBcm_W): the centre of mass in W, shape (3,), m; and the rotational inertia
        about the centre of mass expressed in W, shape (3, 3), kg m^2.

    Raises:
        MeshError: If the mesh encloses no positive volume.
    """
    unit_density_properties = trimesh.triangles.mass_properties(
        mesh.triangles, density=1.0, skip_inertia=False
    )
    volume = float(unit_density_properties.volume)
    if not volume > 0.0:
        raise MeshError(f"mesh encloses no positive volume ({volume:.3g} m^3)")
    p_WBcm = np.asarray(unit_density_properties.center_mass, dtype=float)
    I_BBcm_W = np.asarray(unit_density_properties.inertia, dtype=float) * (mass / volume)
    return p_WBcm, 0.5 * (I_BBcm_W + I_BBcm_W.T)


def _require_watertight_mesh(mesh: Any, object_name: str) -> None:
    """Raise unless ``mesh`` is a non-empty, watertight ``trimesh.Trimesh``."""
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"object '{object_name}': mesh must be a non-empty trimesh.Trimesh")
    if not mesh.is_watertight:
        raise MeshError(f"object '{object_name}': mesh is not watertight")


def _read_only_copy(array: Any, shape: tuple[int, ...], field_name: str) -> np.ndarray:
    """A float64, read-only copy of ``array``, checked for ``shape`` and finiteness."""
    copy = np.array(array, dtype=float)
    if copy.shape != shape or not np.all(np.isfinite(copy)):
        raise MeshError(f"{field_name} must be a finite array of shape {shape}, got {copy.shape}")
    copy.flags.writeable = False
    return copy


@dataclass(frozen=True, eq=False)
class GraspObject:
    """A rigid object to grasp, in the world frame W (SI units).

    Build one with ``drake_grasp.objects.load_object`` (library name or mesh file) or with
    ``GraspObject.from_mesh``; the constructor takes the mass properties as given.

    Attributes:
        name: Short name: the library name ("bucket") or the file's stem ("chair").
        mesh: Watertight, outward-oriented triangle mesh in W, m. Used where it is (not
            re-centred). Treat it as read-only: the cached properties below assume it never
            changes.
        mass: Total mass, kg (positive, finite).
        com: p_WBcm, centre of mass in W, shape (3,), m.
        inertia: I_BBcm_W, rotational inertia about the centre of mass expressed in W,
            shape (3, 3), kg m^2.
        friction: Coulomb friction coefficient mu of the object's surface (positive, finite).
        category: Object category ("bucket", ...; "custom" for a mesh file).
        source: Where the geometry came from: the file path, or "library:NAME".
        scale: Uniform scale factor applied to the source geometry (about W's origin).
        seed: Seed of a library object's dimensions; None for files and for the nominal
            library object.
        parameters: The dimensions a library object was built from: float values are lengths
            in m (already multiplied by ``scale``), int values are counts. Empty for files.
    """

    name: str
    mesh: trimesh.Trimesh
    mass: float
    com: np.ndarray
    inertia: np.ndarray
    friction: float = DEFAULT_FRICTION
    category: str = "custom"
    source: str = ""
    scale: float = 1.0
    seed: int | None = None
    parameters: dict[str, float | int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        _require_watertight_mesh(self.mesh, self.name)
        object.__setattr__(self, "mass", require_positive_finite(self.mass, "mass"))
        object.__setattr__(self, "friction", require_positive_finite(self.friction, "friction"))
        object.__setattr__(self, "scale", require_positive_finite(self.scale, "scale"))
        object.__setattr__(self, "com", _read_only_copy(self.com, (3,), "com"))
        object.__setattr__(self, "inertia", _read_only_copy(self.inertia, (3, 3), "inertia"))
        object.__setattr__(self, "parameters", dict(self.parameters))

    def __repr__(self) -> str:
        # Short: the dataclass default would print the whole mesh and inertia arrays.
        size = "x".join(f"{e:.3f}" for e in self.mesh.extents)
        return (
            f"GraspObject({self.name!r}, {len(self.mesh.faces)} faces, {size} m, "
            f"mass={self.mass:.3g} kg, friction={self.friction:.3g}, source={self.source!r})"
        )

    def with_mass(self, mass: float) -> GraspObject:
        """The same object with another mass (kg): the com stays, the inertia scales with it.

        Raises:
            MeshError: If mass is not positive and finite.
        """
        mass = require_positive_finite(mass, "mass")
        return dataclasses.replace(self, mass=mass, inertia=self.inertia * (mass / self.mass))

    @classmethod
    def from_mesh(
        cls,
        mesh: trimesh.Trimesh,
        *,
        name: str,
        mass: float,
        friction: float = DEFAULT_FRICTION,
        category: str = "custom",
        source: str = "",
        scale: float = 1.0,
        seed: int | None = None,
        parameters: dict[str, float | int] | None = None,
    ) -> GraspObject:
        """An object whose com and inertia are those of ``mesh`` filled with uniform density.

        Args:
            mesh: Watertight, outward-oriented mesh in W, m.
            name: See the class attributes; likewise for the other arguments.
            mass: Total mass, kg.
            friction: Coulomb friction coefficient.
            category: Object category.
            source: File path or "library:NAME".
            scale: Scale factor already applied to ``mesh``.
            seed: Library seed, or None.
            parameters: Library dimensions (m) and counts.

        Returns:
            The object.

        Raises:
            MeshError: If mass or friction is not positive and finite, or the mesh is unusable.
        """
        _require_watertight_mesh(mesh, name)
        mass = require_positive_finite(mass, "mass")
        p_WBcm, I_BBcm_W = compute_mass_properties(mesh, mass)
        return cls(
            name=name,
            mesh=mesh,
            mass=mass,
            com=p_WBcm,
            inertia=I_BBcm_W,
            friction=friction,
            category=category,
            source=source,
            scale=scale,
            seed=seed,
            parameters=dict(parameters or {}),
        )

    @cached_property
    def mesh_hash(self) -> str:
        """sha256 (hex) of the vertex (float64) and face (int64) bytes: the geometry's identity.

        Two objects with the same hash have bit-identical geometry; derived data (convex
        decompositions, signed distance fields) may be cached under it.
        """
        digest = hashlib.sha256()
        digest.update(np.ascontiguousarray(self.mesh.vertices, dtype="<f8").tobytes())
        digest.update(np.ascontiguousarray(self.mesh.faces, dtype="<i8").tobytes())
        return digest.hexdigest()

    @cached_property
    def volume(self) -> float:
        """Volume enclosed by the mesh, m^3."""
        return float(self.mesh.volume)

    @property
    def density(self) -> float:
        """Uniform density implied by the mass and the mesh volume, kg/m^3."""
        return self.mass / self.volume

    @cached_property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounding box in W, shape (2, 3): [min xyz, max xyz], m (read-only)."""
        bounds_W = np.array(self.mesh.bounds, dtype=float)
        bounds_W.flags.writeable = False
        return bounds_W

    @property
    def extents(self) -> np.ndarray:
        """Edge lengths of the axis-aligned bounding box in W along x, y, z, shape (3,), m."""
        return self.bounds[1] - self.bounds[0]

    @cached_property
    def bounding_radius(self) -> float:
        """Radius of the smallest sphere about the centre of mass that holds the mesh, m."""
        return float(np.max(np.linalg.norm(self.mesh.vertices - self.com, axis=1)))

    def spatial_inertia(self) -> SpatialInertia:
        """M_BWo_W: Drake's spatial inertia of the object about W's origin, expressed in W.

        Use it for a body whose frame B coincides with W while the object is where its mesh
        is (the meshes are not re-centred, so B's origin is W's origin, not the com).

        Returns:
            A ``pydrake.multibody.tree.SpatialInertia``.
        """
        from pydrake.multibody.tree import RotationalInertia, SpatialInertia

        I_BBcm_W = RotationalInertia(*np.diag(self.inertia), *self.inertia[[0, 0, 1], [1, 2, 2]])
        return SpatialInertia.MakeFromCentralInertia(self.mass, self.com, I_BBcm_W)
