"""Solid building blocks for the parametric object library, built with manifold3d.

Every function here returns a ``manifold3d.Manifold``: a closed, oriented 2-manifold solid, so
that unions and differences of parts stay watertight. Positions and sizes are in metres in the
world frame W (z up). The number of segments on every circle is passed explicitly (never through
manifold3d's global default), so a part is a pure function of its arguments.

The category builders (``library_containers``, ``library_furniture``, ``library_equipment``)
compose these parts; ``manifold_to_trimesh`` turns a finished solid into a ``trimesh.Trimesh``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import manifold3d
import numpy as np
import trimesh

Manifold = manifold3d.Manifold
CrossSection = manifold3d.CrossSection

# Segments on the circles of large round parts (vessel walls, tyres, seats): 48 keeps the chord
# error of a 0.3 m radius below 0.7 mm while a revolved part stays at a few thousand triangles.
LARGE_CIRCLE_SEGMENTS = 48
# Segments on the cross-sections of thin tubes (handles, rods, rings of a few mm radius).
SMALL_CIRCLE_SEGMENTS = 16


@dataclass(frozen=True)
class LibraryShape:
    """A library object's solid and the dimensions it was built from.

    Attributes:
        solid: The closed solid in W, m, resting on z = 0.
        parameters: Drawn dimensions: float values are lengths in m, int values are counts.
    """

    solid: Manifold
    parameters: dict[str, float | int]


@dataclass(frozen=True)
class DimensionSampler:
    """Draws the dimensions of a library object, or returns nominal values.

    With a generator, ``uniform(low, high)`` draws from U(low, high); without one (``rng=None``)
    it returns the midpoint, so that a library object built with ``seed=None`` has its nominal
    dimensions. Draws are rounded to 0.1 mm (lengths) so that parameters read well.

    Attributes:
        rng: numpy generator the draws come from, or None for the nominal (mid-range) values.
    """

    rng: np.random.Generator | None

    def uniform(self, low: float, high: float) -> float:
        """A length drawn from U(low, high), rounded to 0.1 mm; the midpoint when nominal.

        Args:
            low: Smallest value, m.
            high: Largest value, m.

        Returns:
            The drawn value, m.
        """
        value = 0.5 * (low + high) if self.rng is None else self.rng.uniform(low, high)
        return round(float(value), 4)

    def fraction(self, low: float, high: float) -> float:
        """A dimensionless number drawn from U(low, high) (not rounded); the midpoint if nominal."""
        return float(0.5 * (low + high) if self.rng is None else self.rng.uniform(low, high))

    def integer(self, low: int, high: int) -> int:
        """An integer drawn uniformly from [low, high] (both included); nominal: the midpoint."""
        if self.rng is None:
            return (low + high) // 2
        return int(self.rng.integers(low, high + 1))


def box(size_xyz: Sequence[float], center_xyz: Sequence[float] = (0.0, 0.0, 0.0)) -> Manifold:
    """An axis-aligned box.

    Args:
        size_xyz: Edge lengths along x, y, z of W, m.
        center_xyz: p_WBo, the box centre in W, m.

    Returns:
        The box solid.
    """
    return Manifold.cube(tuple(map(float, size_xyz)), center=True).translate(
        tuple(map(float, center_xyz))
    )


def box_from_corners(min_xyz: Sequence[float], max_xyz: Sequence[float]) -> Manifold:
    """An axis-aligned box spanning two opposite corners given in W, m."""
    low, high = np.asarray(min_xyz, dtype=float), np.asarray(max_xyz, dtype=float)
    return box(high - low, 0.5 * (low + high))


def vertical_cylinder(
    radius: float,
    z_bottom: float,
    z_top: float,
    *,
    center_xy: Sequence[float] = (0.0, 0.0),
    segments: int = LARGE_CIRCLE_SEGMENTS,
) -> Manifold:
    """A cylinder with its axis along z of W.

    Args:
        radius: Radius, m.
        z_bottom: Height of the bottom face in W, m.
        z_top: Height of the top face in W, m.
        center_xy: x, y of the axis in W, m.
        segments: Segments around the circle.

    Returns:
        The cylinder solid.
    """
    return Manifold.cylinder(z_top - z_bottom, radius, radius, segments).translate(
        (float(center_xy[0]), float(center_xy[1]), z_bottom)
    )


def frame_with_z_along(
    direction: Sequence[float], up: Sequence[float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """R_WA of a frame A whose z axis is along ``direction`` and whose x axis leans to ``up``.

    A's x axis is ``up`` made orthogonal to ``direction`` (so a bar's "thickness" axis stays as
    vertical as it can), and y = z cross x. If ``direction`` is parallel to ``up``, W's x axis
    is used as ``up`` instead.

    Args:
        direction: A non-zero vector in W (any length).
        up: The vector A's x axis should lean towards, in W.

    Returns:
        (3, 3) rotation matrix whose columns are A's x, y, z axes expressed in W.
    """
    z_A = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    up_W = np.asarray(up, dtype=float)
    if np.linalg.norm(np.cross(z_A, up_W)) < 1e-9 * np.linalg.norm(up_W):
        up_W = np.array([1.0, 0.0, 0.0])
    x_A = up_W - (up_W @ z_A) * z_A
    x_A /= np.linalg.norm(x_A)
    return np.column_stack([x_A, np.cross(z_A, x_A), z_A])


def transformed(solid: Manifold, R_WA: np.ndarray, p_WA: Sequence[float]) -> Manifold:
    """The solid, given in frame A, re-expressed in W through the pose X_WA = (R_WA, p_WA)."""
    matrix_3x4 = np.hstack([np.asarray(R_WA, dtype=float), np.reshape(p_WA, (3, 1))])
    return solid.transform(matrix_3x4)


def rod_between(
    p_WStart: Sequence[float],
    p_WEnd: Sequence[float],
    radius: float,
    *,
    segments: int = SMALL_CIRCLE_SEGMENTS,
) -> Manifold:
    """A round rod (cylinder) whose axis runs from p_WStart to p_WEnd, with flat ends.

    Args:
        p_WStart: Centre of the first end face in W, m.
        p_WEnd: Centre of the second end face in W, m.
        radius: Rod radius, m.
        segments: Segments around the circle.

    Returns:
        The rod solid.
    """
    start, end = np.asarray(p_WStart, dtype=float), np.asarray(p_WEnd, dtype=float)
    length = float(np.linalg.norm(end - start))
    rod_A = Manifold.cylinder(length, radius, radius, segments)
    return transformed(rod_A, frame_with_z_along(end - start), start)


def rectangular_bar_between(
    p_WStart: Sequence[float], p_WEnd: Sequence[float], *, thickness: float, width: float
) -> Manifold:
    """A bar of rectangular section whose axis runs from p_WStart to p_WEnd, with flat ends.

    The section's ``thickness`` lies along the most vertical direction orthogonal to the axis,
    its ``width`` along the horizontal one (see ``frame_with_z_along``): a handle tilted in the
    xz-plane is ``width`` wide along y.

    Args:
        p_WStart: Centre of the first end face in W, m.
        p_WEnd: Centre of the second end face in W, m.
        thickness: Section size along the (near-)vertical axis, m.
        width: Section size along the horizontal axis, m.

    Returns:
        The bar solid.
    """
    start, end = np.asarray(p_WStart, dtype=float), np.asarray(p_WEnd, dtype=float)
    length = float(np.linalg.norm(end - start))
    bar_A = Manifold.cube((thickness, width, length), center=True).translate(
        (0.0, 0.0, 0.5 * length)
    )
    return transformed(bar_A, frame_with_z_along(end - start), start)


def torus(
    major_radius: float,
    tube_radius: float,
    *,
    center_xyz: Sequence[float] = (0.0, 0.0, 0.0),
    segments: int = LARGE_CIRCLE_SEGMENTS,
    tube_segments: int = SMALL_CIRCLE_SEGMENTS,
) -> Manifold:
    """A ring torus with its axis along z of W.

    Args:
        major_radius: Distance from the axis to the tube centre, m.
        tube_radius: Radius of the tube, m (below ``major_radius``).
        center_xyz: Centre of the torus in W, m.
        segments: Segments around the axis.
        tube_segments: Segments around the tube.

    Returns:
        The torus solid.
    """
    tube_section = CrossSection.circle(tube_radius, tube_segments).translate((major_radius, 0.0))
    return Manifold.revolve(tube_section, segments).translate(tuple(map(float, center_xyz)))


def arch_in_xz_plane(
    arch_radius: float,
    section: CrossSection,
    *,
    segments: int = LARGE_CIRCLE_SEGMENTS,
) -> Manifold:
    """A half ring over the top: the sweep of ``section`` along a semicircle in the xz-plane.

    The semicircle has its centre at the origin, radius ``arch_radius`` and runs from
    (+arch_radius, 0, 0) over (0, 0, +arch_radius) to (-arch_radius, 0, 0); its two flat ends
    lie in the plane z = 0. Translate the result to place it.

    Args:
        arch_radius: Radius of the centre line of the arch, m.
        section: The profile swept along the arch, in (radial, y) coordinates centred on the
            centre line (e.g. a circle for a round handle, a rectangle for a strap), m.
        segments: Segments along a full circle of the arch.

    Returns:
        The arch solid.
    """
    half_ring = Manifold.revolve(section.translate((arch_radius, 0.0)), segments, 180.0)
    # The revolve sweeps the xy-plane over angles 0..180 deg (y >= 0); +90 deg about x takes y
    # onto z, so the half ring stands up over the xz-plane.
    return half_ring.rotate((90.0, 0.0, 0.0))


def frustum(
    bottom_radius: float,
    top_radius: float,
    z_bottom: float,
    z_top: float,
    *,
    segments: int = LARGE_CIRCLE_SEGMENTS,
) -> Manifold:
    """A solid conical frustum about the z axis of W.

    Args:
        bottom_radius: Radius at z_bottom, m.
        top_radius: Radius at z_top, m.
        z_bottom: Height of the bottom face in W, m.
        z_top: Height of the top face in W, m.
        segments: Segments around the axis.

    Returns:
        The frustum solid.
    """
    return Manifold.cylinder(z_top - z_bottom, bottom_radius, top_radius, segments).translate(
        (0.0, 0.0, z_bottom)
    )


def radius_on_line(bottom_radius: float, top_radius: float, height: float, z: float) -> float:
    """Radius at height z of a straight wall from bottom_radius (z = 0) to top_radius, m."""
    return bottom_radius + (top_radius - bottom_radius) * z / height


def vessel_cavity(
    *,
    bottom_radius: float,
    top_radius: float,
    height: float,
    wall_thickness: float,
    bottom_thickness: float,
    segments: int = LARGE_CIRCLE_SEGMENTS,
) -> Manifold:
    """The cutter that hollows a frustum (bottom_radius at z = 0, top_radius at z = height).

    The cutter's wall runs parallel to the outer wall, ``wall_thickness`` inside it (measured
    horizontally), from the floor at z = ``bottom_thickness`` to beyond the rim, so that
    subtracting it leaves an open-topped vessel.

    Args:
        bottom_radius: Outer radius of the vessel at z = 0, m.
        top_radius: Outer radius at the rim, z = height, m.
        height: Height of the rim, m.
        wall_thickness: Horizontal wall thickness, m.
        bottom_thickness: Floor thickness, m.
        segments: Segments around the axis.

    Returns:
        The cavity solid (subtract it from the vessel's outer solid).
    """
    z_above_rim = 1.05 * height
    return frustum(
        radius_on_line(bottom_radius, top_radius, height, bottom_thickness) - wall_thickness,
        radius_on_line(bottom_radius, top_radius, height, z_above_rim) - wall_thickness,
        bottom_thickness,
        z_above_rim,
        segments=segments,
    )


def rounded_rectangle(
    length_x: float, width_y: float, corner_radius: float, *, segments: int = 32
) -> CrossSection:
    """A rectangle centred at the origin with rounded corners.

    Args:
        length_x: Extent along x, m.
        width_y: Extent along y, m.
        corner_radius: Radius of the corner arcs, m (at most half the smaller side).
        segments: Segments of a full circle at the corners.

    Returns:
        The cross-section.
    """
    inner = CrossSection.square(
        (length_x - 2.0 * corner_radius, width_y - 2.0 * corner_radius), center=True
    )
    return inner.offset(corner_radius, manifold3d.JoinType.Round, 2.0, segments)


def extruded(
    section: CrossSection,
    z_bottom: float,
    z_top: float,
    *,
    scale_top: float = 1.0,
) -> Manifold:
    """The prism (or, with ``scale_top`` != 1, the tapered prism) of a section along z of W.

    Args:
        section: Cross-section in the xy-plane of W, m.
        z_bottom: Height of the bottom face in W, m.
        z_top: Height of the top face in W, m.
        scale_top: Scale of the top face relative to the bottom one, about the z axis.

    Returns:
        The extruded solid.
    """
    return Manifold.extrude(section, z_top - z_bottom, 0, 0.0, (scale_top, scale_top)).translate(
        (0.0, 0.0, z_bottom)
    )


def trimmed_at_ground(solid: Manifold) -> Manifold:
    """``solid`` with everything below the ground plane z = 0 of W removed."""
    return solid.trim_by_plane((0.0, 0.0, 1.0), 0.0)


def union_all(parts: Sequence[Manifold]) -> Manifold:
    """The boolean union of all ``parts`` (overlapping parts fuse into one solid)."""
    return Manifold.batch_boolean(list(parts), manifold3d.OpType.Add)


def subtract_all(solid: Manifold, cutters: Sequence[Manifold]) -> Manifold:
    """``solid`` with every one of ``cutters`` removed."""
    return Manifold.batch_boolean([solid, *cutters], manifold3d.OpType.Subtract)


def manifold_to_trimesh(solid: Manifold) -> trimesh.Trimesh:
    """Convert a manifold3d solid into a ``trimesh.Trimesh`` in the same frame (W), metres.

    Args:
        solid: A non-empty manifold3d solid.

    Returns:
        A watertight mesh with float64 vertices, outward-facing triangles, no processing applied
        (the vertex and face order is the one manifold3d produced, so it is reproducible).

    Raises:
        ValueError: If the solid is empty or manifold3d reports an error status.
    """
    if solid.is_empty() or solid.status() != manifold3d.Error.NoError:
        raise ValueError(f"manifold3d produced an invalid solid (status {solid.status()})")
    mesh64 = solid.to_mesh64()
    vertices = np.ascontiguousarray(mesh64.vert_properties[:, :3], dtype=np.float64)
    faces = np.ascontiguousarray(mesh64.tri_verts, dtype=np.int64)
    return trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
