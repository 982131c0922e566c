"""Library builders for furniture and frames: table, chair, stool, shelf, ladder.

Each builder draws its dimensions from a ``DimensionSampler`` (in a fixed order, so a seed fixes
the object) and returns a ``LibraryShape``: a closed solid in the world frame W (z up, resting on
z = 0, centred on the z axis) and the dimensions as ``parameters`` (lengths in m, counts as int).
Legs, rails and boards overlap the parts they join by a few millimetres, so the union is one
solid.
"""

from __future__ import annotations

import numpy as np

from .library_parts import (
    DimensionSampler,
    LibraryShape,
    box_from_corners,
    extruded,
    rod_between,
    rounded_rectangle,
    torus,
    trimmed_at_ground,
    union_all,
    vertical_cylinder,
)

# Parts that meet overlap by this much so that their union is a single solid, m.
JOINT_OVERLAP = 0.002


def build_table(draw: DimensionSampler) -> LibraryShape:
    """A four-legged table: a rounded top on square legs joined by aprons under the top."""
    length = draw.uniform(0.80, 1.30)
    width = draw.uniform(0.50, 0.80)
    height = draw.uniform(0.65, 0.76)
    top_thickness = draw.uniform(0.02, 0.04)
    leg_thickness = draw.uniform(0.04, 0.07)
    leg_inset = draw.uniform(0.03, 0.08)
    apron_height = draw.uniform(0.06, 0.10)
    apron_thickness = draw.uniform(0.018, 0.025)

    top_bottom_z = height - top_thickness
    leg_x = round(0.5 * length - leg_inset - 0.5 * leg_thickness, 6)
    leg_y = round(0.5 * width - leg_inset - 0.5 * leg_thickness, 6)
    parts = [extruded(rounded_rectangle(length, width, 0.02, segments=48), top_bottom_z, height)]
    half_leg = 0.5 * leg_thickness
    for sign_x in (-1.0, 1.0):
        for sign_y in (-1.0, 1.0):
            center = (sign_x * leg_x, sign_y * leg_y)
            parts.append(
                box_from_corners(
                    (center[0] - half_leg, center[1] - half_leg, 0.0),
                    (center[0] + half_leg, center[1] + half_leg, top_bottom_z + JOINT_OVERLAP),
                )
            )
    apron_z = (top_bottom_z - apron_height, top_bottom_z + JOINT_OVERLAP)
    apron_reveal = 0.003  # the aprons sit this far inside the legs' outer faces
    for sign in (-1.0, 1.0):
        apron_y = sign * (leg_y + half_leg - 0.5 * apron_thickness - apron_reveal)
        parts.append(
            box_from_corners(
                (-leg_x, apron_y - 0.5 * apron_thickness, apron_z[0]),
                (leg_x, apron_y + 0.5 * apron_thickness, apron_z[1]),
            )
        )
        apron_x = sign * (leg_x + half_leg - 0.5 * apron_thickness - apron_reveal)
        parts.append(
            box_from_corners(
                (apron_x - 0.5 * apron_thickness, -leg_y, apron_z[0]),
                (apron_x + 0.5 * apron_thickness, leg_y, apron_z[1]),
            )
        )
    parameters = {
        "length": length,
        "width": width,
        "height": height,
        "top_thickness": top_thickness,
        "leg_thickness": leg_thickness,
        "leg_inset": leg_inset,
        "leg_x": leg_x,
        "leg_y": leg_y,
        "apron_height": apron_height,
        "apron_thickness": apron_thickness,
    }
    return LibraryShape(union_all(parts), parameters)


def build_chair(draw: DimensionSampler) -> LibraryShape:
    """A dining chair: seat on four square legs, rear legs rising into posts with a back rest.

    The back is at -y. Side stretchers join front and rear legs along y at ``x = +-leg_x``; nothing
    crosses the space under the seat centre.
    """
    seat_width = draw.uniform(0.40, 0.48)
    seat_depth = draw.uniform(0.38, 0.46)
    seat_height = draw.uniform(0.43, 0.48)
    seat_thickness = draw.uniform(0.02, 0.04)
    leg_thickness = draw.uniform(0.03, 0.045)
    back_height = draw.uniform(0.35, 0.45)
    back_rest_height = draw.uniform(0.10, 0.16)
    back_thickness = draw.uniform(0.02, 0.03)
    stretcher_z = draw.uniform(0.12, 0.20)
    stretcher_thickness = draw.uniform(0.018, 0.025)

    seat_bottom_z = round(seat_height - seat_thickness, 6)
    back_top_z = round(seat_height + back_height, 6)
    leg_x = round(0.5 * seat_width - 0.5 * leg_thickness - 0.01, 6)
    leg_y = round(0.5 * seat_depth - 0.5 * leg_thickness - 0.01, 6)
    half_leg = 0.5 * leg_thickness
    parts = [extruded(rounded_rectangle(seat_width, seat_depth, 0.03), seat_bottom_z, seat_height)]
    for sign_x in (-1.0, 1.0):
        for sign_y in (-1.0, 1.0):
            top_z = back_top_z if sign_y < 0 else seat_bottom_z + JOINT_OVERLAP
            parts.append(
                box_from_corners(
                    (sign_x * leg_x - half_leg, sign_y * leg_y - half_leg, 0.0),
                    (sign_x * leg_x + half_leg, sign_y * leg_y + half_leg, top_z),
                )
            )
        half_stretcher = 0.5 * stretcher_thickness
        parts.append(
            box_from_corners(
                (sign_x * leg_x - half_stretcher, -leg_y, stretcher_z - half_stretcher),
                (sign_x * leg_x + half_stretcher, leg_y, stretcher_z + half_stretcher),
            )
        )
    back_rest_top_z = back_top_z - 0.005  # just below the post tops, so no faces coincide
    parts.append(
        box_from_corners(
            (-leg_x, -leg_y - 0.5 * back_thickness, back_rest_top_z - back_rest_height),
            (leg_x, -leg_y + 0.5 * back_thickness, back_rest_top_z),
        )
    )
    parameters = {
        "seat_width": seat_width,
        "seat_depth": seat_depth,
        "seat_height": seat_height,
        "seat_bottom_z": seat_bottom_z,
        "seat_thickness": seat_thickness,
        "leg_thickness": leg_thickness,
        "leg_x": leg_x,
        "leg_y": leg_y,
        "back_height": back_height,
        "back_top_z": back_top_z,
        "back_rest_height": back_rest_height,
        "back_thickness": back_thickness,
        "stretcher_z": stretcher_z,
        "stretcher_thickness": stretcher_thickness,
    }
    return LibraryShape(union_all(parts), parameters)


def build_stool(draw: DimensionSampler) -> LibraryShape:
    """A round stool (low to bar height) on three or four splayed legs with a foot ring."""
    seat_radius = draw.uniform(0.15, 0.20)
    seat_height = draw.uniform(0.45, 0.75)
    seat_thickness = draw.uniform(0.025, 0.04)
    leg_radius = draw.uniform(0.012, 0.018)
    leg_count = draw.integer(3, 4)
    leg_splay = draw.uniform(0.03, 0.07)
    ring_z = round(seat_height * draw.fraction(0.30, 0.40), 4)
    ring_tube_radius = draw.uniform(0.007, 0.010)

    seat_bottom_z = round(seat_height - seat_thickness, 6)
    leg_top_radius = round(0.7 * seat_radius, 6)
    leg_foot_radius = round(leg_top_radius + leg_splay, 6)
    ring_radius = round(leg_foot_radius - leg_splay * ring_z / seat_bottom_z, 6)
    parts = [
        vertical_cylinder(seat_radius, seat_bottom_z, seat_height),
        torus(ring_radius, ring_tube_radius, center_xyz=(0.0, 0.0, ring_z)),
    ]
    for index in range(leg_count):
        angle = 2.0 * np.pi * (index + 0.5) / leg_count
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        p_WTop = leg_top_radius * direction + [0.0, 0.0, seat_bottom_z + JOINT_OVERLAP]
        p_WFootOnFloor = leg_foot_radius * direction
        # Extended 5 % below the floor and trimmed there, so the foot stands flat on z = 0.
        p_WFoot = p_WFootOnFloor + 0.05 * (p_WFootOnFloor - p_WTop)
        parts.append(rod_between(p_WFoot, p_WTop, leg_radius, segments=24))
    parameters = {
        "seat_radius": seat_radius,
        "seat_height": seat_height,
        "seat_bottom_z": seat_bottom_z,
        "seat_thickness": seat_thickness,
        "leg_radius": leg_radius,
        "leg_count": leg_count,
        "leg_top_radius": leg_top_radius,
        "leg_foot_radius": leg_foot_radius,
        "ring_z": ring_z,
        "ring_radius": ring_radius,
        "ring_tube_radius": ring_tube_radius,
    }
    return LibraryShape(trimmed_at_ground(union_all(parts)), parameters)


def build_shelf(draw: DimensionSampler) -> LibraryShape:
    """An open bookshelf: two side panels and evenly spaced boards, the lowest on a kick plinth."""
    width = draw.uniform(0.60, 1.00)
    depth = draw.uniform(0.25, 0.35)
    height = draw.uniform(0.80, 1.50)
    panel_thickness = draw.uniform(0.016, 0.025)
    board_count = draw.integer(3, 5)
    plinth_height = draw.uniform(0.03, 0.08)

    side_x = 0.5 * width - 0.5 * panel_thickness
    parts = [
        box_from_corners(
            (sign * side_x - 0.5 * panel_thickness, -0.5 * depth, 0.0),
            (sign * side_x + 0.5 * panel_thickness, 0.5 * depth, height),
        )
        for sign in (-1.0, 1.0)
    ]
    board_pitch = (height - plinth_height - panel_thickness) / (board_count - 1)
    inner_x = side_x - 0.5 * panel_thickness + JOINT_OVERLAP
    for index in range(board_count):
        board_bottom_z = plinth_height + index * board_pitch
        parts.append(
            box_from_corners(
                (-inner_x, -0.5 * depth + 0.005, board_bottom_z),
                (inner_x, 0.5 * depth - 0.005, board_bottom_z + panel_thickness),
            )
        )
    parameters = {
        "width": width,
        "depth": depth,
        "height": height,
        "panel_thickness": panel_thickness,
        "board_count": board_count,
        "plinth_height": plinth_height,
        "board_pitch": round(board_pitch, 6),
    }
    return LibraryShape(union_all(parts), parameters)


def build_ladder(draw: DimensionSampler) -> LibraryShape:
    """A straight ladder lying flat on the floor: two rails along x joined by round rungs."""
    length = draw.uniform(1.00, 1.50)
    width = draw.uniform(0.35, 0.45)
    rail_height = draw.uniform(0.05, 0.07)
    rail_thickness = draw.uniform(0.02, 0.03)
    rung_radius = draw.uniform(0.014, 0.018)
    rung_pitch = draw.uniform(0.25, 0.30)

    rung_count = int((length - 0.1) // rung_pitch)
    rail_y = 0.5 * width - 0.5 * rail_thickness
    parts = [
        box_from_corners(
            (-0.5 * length, sign * rail_y - 0.5 * rail_thickness, 0.0),
            (0.5 * length, sign * rail_y + 0.5 * rail_thickness, rail_height),
        )
        for sign in (-1.0, 1.0)
    ]
    for index in range(rung_count):
        x = (index - 0.5 * (rung_count - 1)) * rung_pitch
        parts.append(
            rod_between(
                (x, -rail_y, 0.5 * rail_height),
                (x, rail_y, 0.5 * rail_height),
                rung_radius,
                segments=24,
            )
        )
    parameters = {
        "length": length,
        "width": width,
        "rail_height": rail_height,
        "rail_thickness": rail_thickness,
        "rung_radius": rung_radius,
        "rung_pitch": rung_pitch,
        "rung_count": rung_count,
    }
    return LibraryShape(union_all(parts), parameters)
