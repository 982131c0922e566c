"""The parametric object library: large or complex objects at real scale, seeded.

Every library object is a manifold3d solid (so its mesh is watertight and 2-manifold) in the
world frame W with z up, resting on z = 0 and centred on the z axis in x and y (a long handle
may make it lopsided); the mesh is not re-centred on its centre of mass. A seed draws the
dimensions from plausible ranges with ``numpy.random.default_rng(seed)``: the same seed gives
bit-identical mesh bytes, different seeds give different dimensions, and ``seed=None`` gives the
nominal (mid-range) object. The drawn dimensions are kept in ``GraspObject.parameters``
(lengths in m, multiplied by any ``scale``; counts as int).

Geometry facts that tests may rely on (all in W, parameters as named). Round parts are
polygons with their vertices on the stated radius (48 segments, 64 for the tyre), so a flat
facet lies up to 0.3 % of the radius inside it: test a stated radius with that margin.

- tyre: a solid annulus about the z axis, ``inner_radius`` < r < ``outer_radius``,
  0 < z < ``width``; the hole r < ``inner_radius`` goes right through along z, so the z axis
  never meets the tyre. Also ``major_radius`` = (outer + inner) / 2, ``minor_radius`` =
  (outer - inner) / 2; the tread carries ``groove_count`` grooves ``groove_depth`` deep.
- bucket: open at the top (rim at z = ``height``) and hollow: every point with
  r < ``cavity_radius`` and ``bottom_thickness`` < z < ``height`` is outside the solid (in the
  cavity). The floor is 0 < z < ``bottom_thickness``. The outer wall runs from
  ``bottom_radius`` at z = 0 to ``top_radius`` at the rim, ``wall_thickness`` thick. The bail
  handle is a semicircle in the xz-plane above the opening, pivoting at z = ``handle_pivot_z``
  and crossing the z axis at its top, z = ``handle_apex_z`` (above the rim).
- chair: the seat is ``seat_width`` (x) by ``seat_depth`` (y), its top at z = ``seat_height``,
  its underside at z = ``seat_bottom_z``; four square legs ``leg_thickness`` wide are centred
  at (+-``leg_x``, +-``leg_y``); the rear legs rise into posts up to z = ``back_top_z`` (the
  top of the chair) carrying the back rest at -y. The space between the legs under the
  seat centre is empty: (0, 0, z) for 0 < z < ``seat_bottom_z`` is outside the solid (the side
  stretchers at z = ``stretcher_z`` run along y at x = +-``leg_x`` only).
- tray: a rounded rectangle ``length`` (x) by ``width`` (y), rim at z = ``height``, floor
  0 < z < ``base_thickness``; (0, 0, z) for ``base_thickness`` < z is outside the solid.
- saucepan, frying_pan: open vessels with (0, 0, z) outside the solid for
  ``bottom_thickness`` < z; the cavity holds r < ``cavity_radius`` above the floor. The handle
  extends along +x.
- basket: hollow, open at z = ``height``; (0, 0, z) for ``base_thickness`` < z < ``height`` is
  in the cavity; the strap handle arches across y, its top at z = ``handle_apex_z``.
- crate: hollow, open at z = ``height``; (0, 0, z) for ``base_thickness`` < z is outside.

Mass: each category has a realistic mass range; a seed draws the mass from it (uniformly)
after the dimensions. The density is uniform and set so the solid has that mass; a ``scale``
multiplies the mass by scale**3 unless ``mass`` or ``density`` is given.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from . import library_containers, library_equipment, library_furniture
from .grasp_object import DEFAULT_FRICTION, GraspObject, MeshError, require_positive_finite
from .library_parts import DimensionSampler, LibraryShape, manifold_to_trimesh

MAX_TRIANGLE_EDGE_M = 0.1
"""Library meshes have their long edges split to about this length, m.

Flat parts built from boxes would otherwise be a handful of slivers a metre long; split, every
object has 800-8000 triangles of comparable size, which suits surface sampling, vertex-based
distance checks and convex decomposition, and stays cheap for Drake's hydroelastic queries.
"""


@dataclass(frozen=True)
class LibraryEntry:
    """One category of the library.

    Attributes:
        name: The name ``load_object`` takes.
        description: One line on what the object is.
        mass_range_kg: (lightest, heaviest) mass the object is drawn with, kg.
        build_shape: Draws the dimensions and builds the solid.
        friction: Default Coulomb friction coefficient of the surface.
    """

    name: str
    description: str
    mass_range_kg: tuple[float, float]
    build_shape: Callable[[DimensionSampler], LibraryShape]
    friction: float = DEFAULT_FRICTION


LIBRARY_ENTRIES: tuple[LibraryEntry, ...] = (
    LibraryEntry(
        "tray",
        "serving tray 0.4-0.6 m long: shallow rimmed tub with raised, hand-holed end plates",
        (0.4, 1.5),
        library_containers.build_tray,
    ),
    LibraryEntry(
        "bucket",
        "tapered pail 0.26-0.36 m tall, open top, hollow, rolled rim, wire bail handle",
        (1.0, 3.0),
        library_containers.build_bucket,
    ),
    LibraryEntry(
        "saucepan",
        "straight-walled pot 0.16-0.24 m across, hollow, with a long rising handle along +x",
        (0.8, 2.0),
        library_containers.build_saucepan,
    ),
    LibraryEntry(
        "frying_pan",
        "shallow flared pan 0.23-0.35 m across with a long handle along +x",
        (0.9, 2.5),
        library_containers.build_frying_pan,
    ),
    LibraryEntry(
        "crate",
        "open-top plastic crate 0.4-0.6 m long with hand holes and vent slots",
        (1.5, 4.0),
        library_containers.build_crate,
    ),
    LibraryEntry(
        "monitor",
        "flat-panel monitor 0.5-0.72 m wide on a neck and base, screen facing -y",
        (3.0, 7.0),
        library_equipment.build_monitor,
    ),
    LibraryEntry(
        "table",
        "table 0.8-1.3 m long, 0.65-0.76 m high: top, four square legs, aprons",
        (8.0, 20.0),
        library_furniture.build_table,
    ),
    LibraryEntry(
        "chair",
        "dining chair: seat on four legs with a clear gap beneath, back rest at -y",
        (4.0, 8.0),
        library_furniture.build_chair,
    ),
    LibraryEntry(
        "stool",
        "round stool 0.45-0.75 m high on three or four splayed legs with a foot ring",
        (2.0, 5.0),
        library_furniture.build_stool,
    ),
    LibraryEntry(
        "bar",
        "training bar 0.9-1.2 m long along x: shaft, collars and sleeves",
        (2.0, 6.0),
        library_equipment.build_bar,
    ),
    LibraryEntry(
        "drone",
        "quadcopter frame 0.35-0.6 m motor to motor: arms, motors, ring rotor guards, legs",
        (0.8, 2.5),
        library_equipment.build_drone,
    ),
    LibraryEntry(
        "guitar",
        "guitar about 1 m long lying on its back, neck along +x: body, neck, headstock",
        (2.0, 4.5),
        library_equipment.build_guitar,
    ),
    LibraryEntry(
        "basket",
        "flared carrying basket 0.36-0.48 m long, hollow, strap handle arching over it",
        (0.5, 2.0),
        library_containers.build_basket,
    ),
    LibraryEntry(
        "suitcase",
        "upright suitcase 0.55-0.78 m tall with rounded edges, a top carry handle and feet",
        (3.0, 7.0),
        library_equipment.build_suitcase,
    ),
    LibraryEntry(
        "tyre",
        "car tyre 0.56-0.72 m across lying flat, hole through the middle along z, grooved tread",
        (6.0, 12.0),
        library_equipment.build_tyre,
    ),
    LibraryEntry(
        "shelf",
        "open bookshelf 0.8-1.5 m tall: two side panels and three to five boards",
        (10.0, 30.0),
        library_furniture.build_shelf,
    ),
    LibraryEntry(
        "ladder",
        "straight ladder 1.0-1.5 m long lying flat: two rails joined by round rungs",
        (4.0, 9.0),
        library_furniture.build_ladder,
    ),
)


def library_names() -> list[str]:
    """Names of the library's categories, in the library's order."""
    return [entry.name for entry in LIBRARY_ENTRIES]


def library_entry(name: str) -> LibraryEntry:
    """The library entry called ``name``.

    Raises:
        MeshError: If there is no such entry; the message lists the valid names.
    """
    for entry in LIBRARY_ENTRIES:
        if entry.name == name:
            return entry
    close = difflib.get_close_matches(name, library_names(), n=1)
    suggestion = f"did you mean '{close[0]}'? " if close else ""
    raise MeshError(
        f"unknown library object '{name}'; {suggestion}valid names: {', '.join(library_names())}"
        " (to load a mesh file, pass a path ending in .obj, .stl, .ply, .off or .glb)"
    )


def library_shape_mesh(shape: LibraryShape) -> trimesh.Trimesh:
    """The mesh of a library solid, long edges split to ``MAX_TRIANGLE_EDGE_M``, in W, m."""
    return manifold_to_trimesh(shape.solid.refine_to_length(MAX_TRIANGLE_EDGE_M))


def _scaled_parameters(parameters: dict[str, float | int], scale: float) -> dict[str, float | int]:
    """Lengths (floats) multiplied by ``scale``; counts (ints) unchanged."""
    return {
        key: value if isinstance(value, int) else float(value) * scale
        for key, value in parameters.items()
    }


def build_library_object(
    name: str,
    seed: int | None = 0,
    *,
    mass: float | None = None,
    friction: float | None = None,
    scale: float | None = None,
    density: float | None = None,
) -> GraspObject:
    """Build a library object with dimensions and mass drawn from ``seed``.

    Args:
        name: A name from ``library_names()``.
        seed: Seed of the dimension and mass draws; None for the nominal object.
        mass: Total mass, kg; overrides the drawn mass.
        friction: Coulomb friction coefficient; overrides the category's default (0.4).
        scale: Uniform scale about W's origin applied to the geometry (and to
            ``parameters``); the drawn mass is multiplied by scale**3.
        density: Uniform density, kg/m^3; the mass becomes density * volume.

    Returns:
        The object, with ``source`` "library:NAME".

    Raises:
        MeshError: For an unknown name, a seed that is not a non-negative integer, mass,
            friction, scale or density that is not a positive finite number, or both mass and
            density given.
    """
    entry = library_entry(name)
    scale = 1.0 if scale is None else require_positive_finite(scale, "scale")
    friction = entry.friction if friction is None else require_positive_finite(friction, "friction")
    if mass is not None and density is not None:
        raise MeshError(f"library object '{name}': pass mass= or density=, not both")
    mass = None if mass is None else require_positive_finite(mass, "mass")
    density = None if density is None else require_positive_finite(density, "density")

    if seed is not None and (
        isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0
    ):
        raise MeshError(f"seed must be a non-negative integer or None, got {seed!r}")
    draw = DimensionSampler(None if seed is None else np.random.default_rng(int(seed)))
    shape = entry.build_shape(draw)
    drawn_mass = round(draw.fraction(*entry.mass_range_kg), 3)
    mesh = library_shape_mesh(shape)
    if scale != 1.0:
        mesh.apply_scale(scale)
    if mass is None:
        mass = drawn_mass * scale**3 if density is None else density * float(mesh.volume)
    return GraspObject.from_mesh(
        mesh,
        name=name,
        mass=mass,
        friction=friction,
        category=name,
        source=f"library:{name}",
        scale=scale,
        seed=seed,
        parameters=_scaled_parameters(shape.parameters, scale),
    )


def describe_library() -> list[dict]:
    """One JSON-ready row per category, for ``drake-grasp objects list [--json]``.

    Returns:
        Dicts with keys ``name``, ``description``, ``mass_range_kg`` ([low, high], kg),
        ``friction``, ``nominal_extents_m`` (bounding-box size along x, y, z of the nominal,
        ``seed=None`` object, m), ``nominal_face_count`` and ``parameters`` (the nominal
        dimensions, m, and counts).
    """
    rows = []
    for entry in LIBRARY_ENTRIES:
        shape = entry.build_shape(DimensionSampler(None))
        mesh = library_shape_mesh(shape)
        rows.append(
            {
                "name": entry.name,
                "description": entry.description,
                "mass_range_kg": [float(entry.mass_range_kg[0]), float(entry.mass_range_kg[1])],
                "friction": float(entry.friction),
                "nominal_extents_m": [round(float(value), 4) for value in mesh.extents],
                "nominal_face_count": int(len(mesh.faces)),
                "parameters": dict(shape.parameters),
            }
        )
    return rows
