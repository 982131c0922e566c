"""Library builders for open containers: tray, bucket, saucepan, frying_pan, crate, basket.

Each builder draws its dimensions from a ``DimensionSampler`` (in a fixed order, so a seed fixes
the object) and returns a ``LibraryShape``: a closed solid in the world frame W (z up, resting on
z = 0, centred on the z axis) and the dimensions as ``parameters`` (lengths in m). Every
container is open at the top and hollow around the z axis: its cavity is cut out after the walls
and their attachments are joined, so nothing pokes into it; handles that arch over the opening
are added after the cut.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .library_parts import (
    CrossSection,
    DimensionSampler,
    LibraryShape,
    Manifold,
    arch_in_xz_plane,
    box_from_corners,
    extruded,
    frustum,
    radius_on_line,
    rectangular_bar_between,
    rod_between,
    rounded_rectangle,
    subtract_all,
    torus,
    union_all,
    vertical_cylinder,
    vessel_cavity,
)

Y_AXIS_W = (0.0, 1.0, 0.0)
Z_AXIS_W = (0.0, 0.0, 1.0)


def stadium_slot_cutter(
    p_WStart: Sequence[float],
    p_WEnd: Sequence[float],
    *,
    slot_length: float,
    slot_width: float,
    long_axis_W: Sequence[float],
) -> Manifold:
    """A cutter punching a slot with round ends (a stadium) along the line Start -> End.

    Args:
        p_WStart: Centre of the slot on the cutter's first face, in W, m.
        p_WEnd: Centre of the slot on the cutter's second face, in W, m.
        slot_length: Length of the slot, tip to tip, m.
        slot_width: Width of the slot (the diameter of its round ends), m.
        long_axis_W: Unit vector in W along which the slot is long (orthogonal to the punch
            direction), e.g. ``Y_AXIS_W`` for a horizontal hand hole in an end wall.

    Returns:
        The cutter solid.
    """
    half_straight_W = 0.5 * (slot_length - slot_width) * np.asarray(long_axis_W, dtype=float)
    start, end = np.asarray(p_WStart, dtype=float), np.asarray(p_WEnd, dtype=float)
    end_rods = [
        rod_between(start + sign * half_straight_W, end + sign * half_straight_W, 0.5 * slot_width)
        for sign in (-1.0, 1.0)
    ]
    return Manifold.batch_hull(end_rods)


def rounded_box_cavity(
    *, length: float, width: float, corner_radius: float, wall_thickness: float, floor_z: float
) -> Manifold:
    """The cutter that hollows a rounded box (``length`` x ``width``, corners ``corner_radius``).

    It leaves walls ``wall_thickness`` thick and a floor up to z = ``floor_z``, and reaches high
    enough above any rim (1 m) to open the top.
    """
    inner_section = rounded_rectangle(
        length - 2 * wall_thickness, width - 2 * wall_thickness, corner_radius - wall_thickness
    )
    return extruded(inner_section, floor_z, floor_z + 1.0)


def handle_pivot_lugs(
    *,
    wall_radius: float,
    reach_radius: float,
    pivot_z: float,
    lug_width: float,
    lug_height: float,
    on_y_axis: bool = False,
) -> list[Manifold]:
    """Two lugs on opposite sides of a wall that hold the ends of an arched handle.

    Each lug is a block that starts inside the wall (its inner face at ``wall_radius`` from the
    z axis, so the later cavity cut trims it flush) and reaches out to ``reach_radius``.

    Args:
        wall_radius: Distance from the z axis where the lugs start (inside the wall), m.
        reach_radius: Distance from the z axis where they end, m.
        pivot_z: Height of the lugs' centres in W, m.
        lug_width: Lug size along the wall (horizontal, tangential), m.
        lug_height: Lug size along z, m.
        on_y_axis: Place the lugs at +-y instead of +-x.

    Returns:
        The two lug solids.
    """
    lugs = []
    for sign in (-1.0, 1.0):
        x_near, x_far = sign * wall_radius, sign * reach_radius
        lug = box_from_corners(
            (min(x_near, x_far), -0.5 * lug_width, pivot_z - 0.5 * lug_height),
            (max(x_near, x_far), 0.5 * lug_width, pivot_z + 0.5 * lug_height),
        )
        lugs.append(lug.rotate((0.0, 0.0, 90.0)) if on_y_axis else lug)
    return lugs


def build_tray(draw: DimensionSampler) -> LibraryShape:
    """A serving tray: a shallow rounded-rectangular tub with raised, hand-holed end plates."""
    length = draw.uniform(0.40, 0.60)
    width = draw.uniform(0.28, 0.40)
    height = draw.uniform(0.025, 0.05)
    wall = draw.uniform(0.004, 0.008)
    base = draw.uniform(0.003, 0.006)
    corner = draw.uniform(0.02, 0.04)
    handle_rise = draw.uniform(0.035, 0.05)
    hand_hole_width = draw.uniform(0.09, 0.12)
    hand_hole_height = draw.uniform(0.018, 0.024)

    tub = extruded(rounded_rectangle(length, width, corner), 0.0, height) - rounded_box_cavity(
        length=length, width=width, corner_radius=corner, wall_thickness=wall, floor_z=base
    )
    hand_hole_z = height + 0.5 * handle_rise
    parts = [tub]
    for sign in (-1.0, 1.0):
        # The plate sits inside the straight part of the end wall (slightly thinner than it, so
        # no faces coincide) and rises handle_rise above the rim.
        x_inner, x_outer = sign * (0.5 * length - 0.9 * wall), sign * (0.5 * length - 0.1 * wall)
        plate = box_from_corners(
            (min(x_inner, x_outer), -(0.5 * width - corner), 0.5 * base),
            (max(x_inner, x_outer), 0.5 * width - corner, height + handle_rise),
        )
        hand_hole = stadium_slot_cutter(
            (sign * (0.5 * length - 2 * wall), 0.0, hand_hole_z),
            (sign * (0.5 * length + wall), 0.0, hand_hole_z),
            slot_length=hand_hole_width,
            slot_width=hand_hole_height,
            long_axis_W=Y_AXIS_W,
        )
        parts.append(plate - hand_hole)
    parameters = {
        "length": length,
        "width": width,
        "height": height,
        "wall_thickness": wall,
        "base_thickness": base,
        "corner_radius": corner,
        "handle_rise": handle_rise,
        "hand_hole_width": hand_hole_width,
        "hand_hole_height": hand_hole_height,
    }
    return LibraryShape(union_all(parts), parameters)


def build_crate(draw: DimensionSampler) -> LibraryShape:
    """A plastic crate: open-top box with hand holes in the end walls, vent slots in the sides."""
    length = draw.uniform(0.40, 0.60)
    width = draw.uniform(0.30, 0.40)
    height = draw.uniform(0.22, 0.32)
    wall = draw.uniform(0.006, 0.012)
    base = draw.uniform(0.008, 0.014)
    corner = draw.uniform(0.02, 0.03)
    hand_hole_width = draw.uniform(0.09, 0.12)
    hand_hole_height = draw.uniform(0.025, 0.035)
    hand_hole_top_gap = draw.uniform(0.02, 0.03)
    vent_slot_count = draw.integer(3, 5)
    vent_slot_width = draw.uniform(0.02, 0.03)

    hand_hole_z = height - hand_hole_top_gap - 0.5 * hand_hole_height
    vent_slot_bottom_z = base + 0.025
    vent_slot_top_z = height - 0.04
    cutters = [
        rounded_box_cavity(
            length=length, width=width, corner_radius=corner, wall_thickness=wall, floor_z=base
        )
    ]
    for sign in (-1.0, 1.0):
        cutters.append(
            stadium_slot_cutter(
                (sign * (0.5 * length - 2 * wall), 0.0, hand_hole_z),
                (sign * (0.5 * length + wall), 0.0, hand_hole_z),
                slot_length=hand_hole_width,
                slot_width=hand_hole_height,
                long_axis_W=Y_AXIS_W,
            )
        )
    # Vertical vent slots, evenly spaced along x, punched through both long (y) walls.
    vent_pitch = (length - 2 * corner - 0.06) / vent_slot_count
    vent_z = 0.5 * (vent_slot_bottom_z + vent_slot_top_z)
    for index in range(vent_slot_count):
        x = (index - 0.5 * (vent_slot_count - 1)) * vent_pitch
        cutters.append(
            stadium_slot_cutter(
                (x, -0.5 * width - wall, vent_z),
                (x, 0.5 * width + wall, vent_z),
                slot_length=vent_slot_top_z - vent_slot_bottom_z,
                slot_width=vent_slot_width,
                long_axis_W=Z_AXIS_W,
            )
        )
    solid = subtract_all(extruded(rounded_rectangle(length, width, corner), 0.0, height), cutters)
    parameters = {
        "length": length,
        "width": width,
        "height": height,
        "wall_thickness": wall,
        "base_thickness": base,
        "corner_radius": corner,
        "hand_hole_width": hand_hole_width,
        "hand_hole_height": hand_hole_height,
        "hand_hole_top_z": height - hand_hole_top_gap,
        "vent_slot_count": vent_slot_count,
        "vent_slot_width": vent_slot_width,
        "vent_slot_bottom_z": vent_slot_bottom_z,
        "vent_slot_top_z": vent_slot_top_z,
    }
    return LibraryShape(solid, parameters)


def build_bucket(draw: DimensionSampler) -> LibraryShape:
    """A tapered pail with a rolled rim and a wire bail handle arching over the opening."""
    top_radius = draw.uniform(0.13, 0.17)
    bottom_radius = round(top_radius - draw.uniform(0.02, 0.04), 4)
    height = draw.uniform(0.26, 0.36)
    wall = draw.uniform(0.003, 0.006)
    bottom = draw.uniform(0.004, 0.008)
    rim_bead_radius = draw.uniform(0.004, 0.007)
    handle_rod_radius = draw.uniform(0.003, 0.005)
    handle_pivot_z = round(height - draw.uniform(0.02, 0.035), 4)

    handle_arch_radius = round(top_radius + rim_bead_radius + 0.008, 4)
    pivot_wall_radius = radius_on_line(bottom_radius, top_radius, height, handle_pivot_z)
    body_parts = [
        frustum(bottom_radius, top_radius, 0.0, height),
        torus(top_radius, rim_bead_radius, center_xyz=(0.0, 0.0, height - 1.3 * rim_bead_radius)),
    ]
    body_parts += handle_pivot_lugs(
        wall_radius=pivot_wall_radius - 0.5 * wall,
        reach_radius=handle_arch_radius + 0.008,
        pivot_z=handle_pivot_z,
        lug_width=0.018,
        lug_height=0.024,
    )
    cavity = vessel_cavity(
        bottom_radius=bottom_radius,
        top_radius=top_radius,
        height=height,
        wall_thickness=wall,
        bottom_thickness=bottom,
    )
    body = union_all(body_parts) - cavity
    bail = arch_in_xz_plane(handle_arch_radius, CrossSection.circle(handle_rod_radius, 16))
    solid = body + bail.translate((0.0, 0.0, handle_pivot_z))
    parameters = {
        "top_radius": top_radius,
        "bottom_radius": bottom_radius,
        "height": height,
        "wall_thickness": wall,
        "bottom_thickness": bottom,
        "cavity_radius": round(radius_on_line(bottom_radius, top_radius, height, bottom) - wall, 6),
        "rim_bead_radius": rim_bead_radius,
        "handle_rod_radius": handle_rod_radius,
        "handle_pivot_z": handle_pivot_z,
        "handle_arch_radius": handle_arch_radius,
        "handle_apex_z": round(handle_pivot_z + handle_arch_radius + handle_rod_radius, 6),
    }
    return LibraryShape(solid, parameters)


def pan_with_long_handle(
    *,
    bottom_radius: float,
    top_radius: float,
    height: float,
    wall: float,
    bottom: float,
    handle_length: float,
    handle_width: float,
    handle_thickness: float,
    handle_rise: float,
    handle_attach_z: float,
    hang_hole_radius: float,
) -> Manifold:
    """A round open pan with one straight handle rising along +x from just below the rim.

    Args:
        bottom_radius: Outer radius at z = 0, m.
        top_radius: Outer radius at the rim (z = height), m.
        height: Rim height, m.
        wall: Horizontal wall thickness, m.
        bottom: Floor thickness, m.
        handle_length: Length of the handle beyond the outer wall, m.
        handle_width: Handle width (along y), m.
        handle_thickness: Handle thickness (near-vertical), m.
        handle_rise: How much higher the handle's end is than where it joins the wall, m.
        handle_attach_z: Height of the handle's centre line at the wall, m.
        hang_hole_radius: Radius of the hanging hole near the handle's end, m.

    Returns:
        The pan solid.
    """
    # The handle starts inside the cavity so that it is fused with the slanted wall over its
    # whole section; the cavity cut then trims it flush with the inner wall.
    wall_radius = radius_on_line(bottom_radius, top_radius, height, handle_attach_z)
    handle_start_x = (
        radius_on_line(bottom_radius, top_radius, height, handle_attach_z - handle_thickness)
        - wall
        - 0.005
    )
    handle_end_x = wall_radius + handle_length
    handle_end_z = handle_attach_z + handle_rise
    handle = rectangular_bar_between(
        (handle_start_x, 0.0, handle_attach_z),
        (handle_end_x, 0.0, handle_end_z),
        thickness=handle_thickness,
        width=handle_width,
    )
    hole_x = handle_end_x - 2.5 * hang_hole_radius
    hang_hole = vertical_cylinder(
        hang_hole_radius,
        handle_end_z - 0.05,
        handle_end_z + 0.05,
        center_xy=(hole_x, 0.0),
        segments=24,
    )
    cavity = vessel_cavity(
        bottom_radius=bottom_radius,
        top_radius=top_radius,
        height=height,
        wall_thickness=wall,
        bottom_thickness=bottom,
    )
    return subtract_all(
        frustum(bottom_radius, top_radius, 0.0, height) + handle, [cavity, hang_hole]
    )


def build_saucepan(draw: DimensionSampler) -> LibraryShape:
    """A straight-walled saucepan with a long, slightly rising handle along +x."""
    radius = draw.uniform(0.08, 0.12)
    height = draw.uniform(0.08, 0.14)
    wall = draw.uniform(0.002, 0.004)
    bottom = draw.uniform(0.004, 0.008)
    handle_length = draw.uniform(0.16, 0.24)
    handle_width = draw.uniform(0.022, 0.03)
    handle_thickness = draw.uniform(0.008, 0.014)
    handle_rise = draw.uniform(0.02, 0.05)
    handle_attach_z = round(height - draw.uniform(0.012, 0.025), 4)
    hang_hole_radius = round(0.3 * handle_width, 4)

    solid = pan_with_long_handle(
        bottom_radius=radius,
        top_radius=radius,
        height=height,
        wall=wall,
        bottom=bottom,
        handle_length=handle_length,
        handle_width=handle_width,
        handle_thickness=handle_thickness,
        handle_rise=handle_rise,
        handle_attach_z=handle_attach_z,
        hang_hole_radius=hang_hole_radius,
    )
    parameters = {
        "radius": radius,
        "height": height,
        "wall_thickness": wall,
        "bottom_thickness": bottom,
        "cavity_radius": round(radius - wall, 6),
        "handle_length": handle_length,
        "handle_width": handle_width,
        "handle_thickness": handle_thickness,
        "handle_rise": handle_rise,
        "handle_attach_z": handle_attach_z,
        "hang_hole_radius": hang_hole_radius,
    }
    return LibraryShape(solid, parameters)


def build_frying_pan(draw: DimensionSampler) -> LibraryShape:
    """A shallow pan with flared walls and a long handle along +x."""
    bottom_radius = draw.uniform(0.09, 0.13)
    top_radius = round(bottom_radius + draw.uniform(0.025, 0.045), 4)
    height = draw.uniform(0.04, 0.06)
    wall = draw.uniform(0.003, 0.005)
    bottom = draw.uniform(0.004, 0.007)
    handle_length = draw.uniform(0.18, 0.26)
    handle_width = draw.uniform(0.025, 0.032)
    handle_thickness = draw.uniform(0.010, 0.016)
    handle_rise = draw.uniform(0.03, 0.06)
    handle_attach_z = round(height - draw.uniform(0.010, 0.016), 4)
    hang_hole_radius = round(0.25 * handle_width, 4)

    solid = pan_with_long_handle(
        bottom_radius=bottom_radius,
        top_radius=top_radius,
        height=height,
        wall=wall,
        bottom=bottom,
        handle_length=handle_length,
        handle_width=handle_width,
        handle_thickness=handle_thickness,
        handle_rise=handle_rise,
        handle_attach_z=handle_attach_z,
        hang_hole_radius=hang_hole_radius,
    )
    parameters = {
        "bottom_radius": bottom_radius,
        "top_radius": top_radius,
        "height": height,
        "wall_thickness": wall,
        "bottom_thickness": bottom,
        "cavity_radius": round(radius_on_line(bottom_radius, top_radius, height, bottom) - wall, 6),
        "handle_length": handle_length,
        "handle_width": handle_width,
        "handle_thickness": handle_thickness,
        "handle_rise": handle_rise,
        "handle_attach_z": handle_attach_z,
        "hang_hole_radius": hang_hole_radius,
    }
    return LibraryShape(solid, parameters)


def build_basket(draw: DimensionSampler) -> LibraryShape:
    """A flared rounded-rectangular basket with a strap handle arching across its width (y)."""
    length = draw.uniform(0.36, 0.48)
    width = draw.uniform(0.24, 0.32)
    height = draw.uniform(0.18, 0.26)
    flare = draw.fraction(1.08, 1.18)
    wall = draw.uniform(0.005, 0.008)
    base = draw.uniform(0.006, 0.010)
    corner = draw.uniform(0.04, 0.06)
    strap_thickness = draw.uniform(0.008, 0.012)
    strap_width = draw.uniform(0.025, 0.035)
    handle_pivot_z = round(height - draw.uniform(0.03, 0.05), 4)

    def flare_at(z: float) -> float:
        return 1.0 + (flare - 1.0) * z / height

    top_margin = 1.05
    outer = extruded(rounded_rectangle(length, width, corner), 0.0, height, scale_top=flare)
    # The cavity flares like the outside (so the walls stay about ``wall`` thick), starts at
    # z = 0 with the same scaling, and is trimmed to leave the floor.
    cavity = extruded(
        rounded_rectangle(length - 2 * wall, width - 2 * wall, corner - wall),
        0.0,
        top_margin * height,
        scale_top=flare_at(top_margin * height),
    ).trim_by_plane((0.0, 0.0, 1.0), base)
    pivot_wall_y = 0.5 * width * flare_at(handle_pivot_z)
    handle_arch_radius = round(pivot_wall_y + 0.5 * strap_thickness + 0.012, 4)
    lugs = handle_pivot_lugs(
        wall_radius=pivot_wall_y - 0.5 * wall,
        reach_radius=handle_arch_radius + 0.5 * strap_thickness + 0.006,
        pivot_z=handle_pivot_z,
        lug_width=0.04,
        lug_height=0.03,
        on_y_axis=True,
    )
    body = union_all([outer, *lugs]) - cavity
    strap = CrossSection.square((strap_thickness, strap_width), center=True)
    handle = arch_in_xz_plane(handle_arch_radius, strap).rotate((0.0, 0.0, 90.0))
    solid = body + handle.translate((0.0, 0.0, handle_pivot_z))
    parameters = {
        "length": length,
        "width": width,
        "height": height,
        "top_length": round(length * flare, 4),
        "top_width": round(width * flare, 4),
        "wall_thickness": wall,
        "base_thickness": base,
        "corner_radius": corner,
        "handle_strap_thickness": strap_thickness,
        "handle_strap_width": strap_width,
        "handle_pivot_z": handle_pivot_z,
        "handle_arch_radius": handle_arch_radius,
        "handle_apex_z": round(handle_pivot_z + handle_arch_radius + 0.5 * strap_thickness, 6),
    }
    return LibraryShape(solid, parameters)
