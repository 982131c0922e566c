"""What the pipeline's stages read of an object and of a scene, as structural types.

The stages take the concrete ``GraspObject`` and ``GraspScene`` in practice, but each reads only
a few of their attributes; these protocols name those few, so that a signature says what it
needs and a test may pass a small stand-in (a ``types.SimpleNamespace`` or
:class:`drake_grasp.testing.SyntheticObject`) without building a Drake scene. Nothing here is
checked at run time (the stages validate what they read, with errors that name the input).

* :class:`PhysicalObject`: the force-closure test and the quality metrics (``com``, ``mass``,
  ``friction``); :func:`drake_grasp.stability.resolve_physics` validates them.
* :class:`MeshObject`: samplers on the surface (adds ``name`` and ``mesh``).
* :class:`ContactScene`: evaluation and the lift simulation's entry point (``obj``, the two
  grippers, the exact contact queries); implemented by :class:`drake_grasp.scene.GraspScene`.

Frames: W is the world frame, which is also the object frame (meshes are used where they are).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

import numpy as np

if TYPE_CHECKING:
    import trimesh

    from drake_grasp.grippers import GripperSpec
    from drake_grasp.objects import GraspObject
    from drake_grasp.scene.contacts import Contacts

__all__ = ["ContactScene", "MeshObject", "PhysicalObject"]


class PhysicalObject(Protocol):
    """What the force-closure test reads of an object.

    Attributes:
        com: (3,) p_WCm, the centre of mass in W, m.
        mass: kg (read when the preset takes the mass from the object, as ``physical`` does).
        friction: Coulomb coefficient mu of the surface (read when the preset takes mu from
            the object).

    The ``dg16m_released`` preset also reads ``mesh.centroid`` (a :class:`MeshObject`).
    """

    @property
    def com(self) -> np.ndarray: ...

    @property
    def mass(self) -> float: ...

    @property
    def friction(self) -> float: ...


class MeshObject(PhysicalObject, Protocol):
    """An object with its surface: what samplers on the mesh read.

    Attributes:
        name: short name, used in messages and file names.
        mesh: watertight, outward-oriented triangle mesh in W, m.
    """

    @property
    def name(self) -> str: ...

    @property
    def mesh(self) -> trimesh.Trimesh: ...


class ContactScene(Protocol):
    """What the stages above the scene read of it (``GraspScene`` implements it).

    Attributes:
        obj: the object in the scene (a ``GraspObject``: the lift simulation builds its body
            from the mesh, mass and inertia).
        grippers: the (left, right) gripper specs.
    """

    @property
    def obj(self) -> GraspObject: ...

    @property
    def grippers(self) -> tuple[GripperSpec, GripperSpec]: ...

    def contacts(self, X_WG: np.ndarray) -> Contacts:
        """Contacts and collisions of dual-arm poses X_WG (N, 2, 4, 4)."""
        ...

    def single_contacts(self, X_WG: np.ndarray, *, arm: int = 0) -> Contacts:
        """Contacts and collisions of one arm's poses X_WG (N, 4, 4)."""
        ...
