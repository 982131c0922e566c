"""Library builders for equipment and closed objects: monitor, bar, drone, guitar, suitcase, tyre.

Each builder draws its dimensions from a ``DimensionSampler`` (in a fixed order, so a seed fixes
the object) and returns a ``LibraryShape``: a closed solid in the world frame W (z up, resting on
z = 0, roughly centred on the z axis) and the dimensions as ``parameters`` (lengths in m, counts
as int). Closed objects (monitor, guitar, suitcase, tyre) are solid: their mass is spread
uniformly through the volume.
"""

from __future__ import annotations

import numpy as np

from .library_parts import (
    LARGE_CIRCLE_SEGMENTS,
    CrossSection,
    DimensionSampler,
    LibraryShape,
    Manifold,
    box,
    box_from_corners,
    extruded,
    rectangular_bar_between,
    rod_between,
    rounded_rectangle,
    subtract_all,
    torus,
    union_all,
    vertical_cylinder,
)

# Parts that meet overlap by this much so that their union is a single solid, m.
JOINT_OVERLAP = 0.002
# Segments around a tyre's axis: its 0.3 m radius needs more than the library default for a
# smooth tread (chord sag 0.36 mm), and the groove cutters must use the same count.
TYRE_SEGMENTS = 64


def build_monitor(draw: DimensionSampler) -> LibraryShape:
    """A flat-panel monitor: screen facing -y, electronics housing behind, neck and base."""
    screen_width = draw.uniform(0.50, 0.72)
    screen_height = round(screen_width * draw.fraction(0.56, 0.62), 4)
    screen_thickness = draw.uniform(0.015, 0.03)
    housing_thickness = draw.uniform(0.02, 0.04)
    screen_bottom_z = draw.uniform(0.08, 0.15)
    neck_width = draw.uniform(0.04, 0.07)
    neck_depth = draw.uniform(0.015, 0.03)
    base_width = draw.uniform(0.18, 0.28)
    base_depth = draw.uniform(0.14, 0.22)
    base_thickness = draw.uniform(0.01, 0.02)

    screen_center_z = screen_bottom_z + 0.5 * screen_height
    # The panel is extruded along z and turned (+90 deg about x) so its thickness runs along -y.
    panel = extruded(rounded_rectangle(screen_width, screen_height, 0.008), 0.0, screen_thickness)
    panel = panel.rotate((90.0, 0.0, 0.0)).translate((0.0, 0.5 * screen_thickness, screen_center_z))
    back_y = 0.5 * screen_thickness
    housing = box_from_corners(
        (-0.3 * screen_width, back_y - JOINT_OVERLAP, screen_center_z - 0.3 * screen_height),
        (0.3 * screen_width, back_y + housing_thickness, screen_center_z + 0.2 * screen_height),
    )
    neck_front_y = back_y + housing_thickness - 0.005
    neck = box_from_corners(
        (-0.5 * neck_width, neck_front_y, base_thickness - JOINT_OVERLAP),
        (0.5 * neck_width, neck_front_y + neck_depth, screen_center_z),
    )
    base_center_y = neck_front_y + 0.5 * neck_depth
    base = extruded(rounded_rectangle(base_width, base_depth, 0.03), 0.0, base_thickness)
    parts = [panel, housing, neck, base.translate((0.0, base_center_y, 0.0))]
    parameters = {
        "screen_width": screen_width,
        "screen_height": screen_height,
        "screen_thickness": screen_thickness,
        "screen_bottom_z": screen_bottom_z,
        "housing_thickness": housing_thickness,
        "neck_width": neck_width,
        "neck_depth": neck_depth,
        "base_width": base_width,
        "base_depth": base_depth,
        "base_thickness": base_thickness,
        "base_center_y": round(base_center_y, 6),
    }
    return LibraryShape(union_all(parts), parameters)


def build_bar(draw: DimensionSampler) -> LibraryShape:
    """A training bar along x: a knurl-free shaft, collars, and thicker sleeves at both ends."""
    length = draw.uniform(0.90, 1.20)
    shaft_radius = draw.uniform(0.012, 0.016)
    sleeve_radius = draw.uniform(0.022, 0.027)
    sleeve_length = draw.uniform(0.15, 0.22)
    collar_radius = round(sleeve_radius + draw.uniform(0.008, 0.012), 4)
    collar_length = draw.uniform(0.015, 0.025)

    axis_z = collar_radius  # the bar rests on its collars
    sleeve_inner_x = 0.5 * length - sleeve_length
    parts = [
        rod_between(
            (-sleeve_inner_x - JOINT_OVERLAP, 0.0, axis_z),
            (sleeve_inner_x + JOINT_OVERLAP, 0.0, axis_z),
            shaft_radius,
            segments=LARGE_CIRCLE_SEGMENTS,
        )
    ]
    for sign in (-1.0, 1.0):
        parts.append(
            rod_between(
                (sign * sleeve_inner_x, 0.0, axis_z),
                (sign * 0.5 * length, 0.0, axis_z),
                sleeve_radius,
                segments=LARGE_CIRCLE_SEGMENTS,
            )
        )
        parts.append(
            rod_between(
                (sign * (sleeve_inner_x - collar_length), 0.0, axis_z),
                (sign * (sleeve_inner_x + JOINT_OVERLAP), 0.0, axis_z),
                collar_radius,
                segments=LARGE_CIRCLE_SEGMENTS,
            )
        )
    parameters = {
        "length": length,
        "shaft_radius": shaft_radius,
        "sleeve_radius": sleeve_radius,
        "sleeve_length": sleeve_length,
        "collar_radius": collar_radius,
        "collar_length": collar_length,
        "axis_z": axis_z,
    }
    return LibraryShape(union_all(parts), parameters)


def build_drone(draw: DimensionSampler) -> LibraryShape:
    """A quadcopter frame: body, four diagonal arms, motors, ring rotor guards, landing legs."""
    motor_spacing = draw.uniform(0.35, 0.60)
    body_size = draw.uniform(0.08, 0.12)
    body_height = draw.uniform(0.035, 0.055)
    arm_width = draw.uniform(0.018, 0.026)
    arm_thickness = draw.uniform(0.008, 0.014)
    motor_radius = draw.uniform(0.014, 0.02)
    motor_height = draw.uniform(0.018, 0.028)
    guard_fraction = draw.fraction(0.75, 0.90)
    guard_tube_radius = draw.uniform(0.004, 0.006)
    leg_height = draw.uniform(0.04, 0.07)
    leg_rod_radius = draw.uniform(0.004, 0.006)

    arm_reach = 0.5 * motor_spacing
    # Guards of neighbouring motors must not touch each other, nor the body (turned 45 deg so
    # that its faces, not its corners, point along the arms).
    guard_limit_neighbours = motor_spacing / (2.0 * np.sqrt(2.0)) - guard_tube_radius - 0.005
    guard_limit_body = arm_reach - 0.5 * body_size - guard_tube_radius - 0.01
    guard_radius = round(guard_fraction * min(guard_limit_neighbours, guard_limit_body), 4)
    arm_z = leg_height + 0.5 * body_height
    parts = [box((body_size, body_size, body_height), (0.0, 0.0, arm_z)).rotate((0.0, 0.0, 45.0))]
    for index in range(4):
        angle = 0.5 * np.pi * index + 0.25 * np.pi
        direction = np.array([np.cos(angle), np.sin(angle), 0.0])
        p_WMotor = arm_reach * direction + [0.0, 0.0, arm_z]
        parts.append(
            rectangular_bar_between(
                (0.0, 0.0, arm_z),
                p_WMotor + guard_radius * direction,
                thickness=arm_thickness,
                width=arm_width,
            )
        )
        parts.append(
            vertical_cylinder(
                motor_radius,
                arm_z + 0.5 * arm_thickness - JOINT_OVERLAP,
                arm_z + 0.5 * arm_thickness + motor_height,
                center_xy=p_WMotor[:2],
                segments=24,
            )
        )
        parts.append(torus(guard_radius, guard_tube_radius, center_xyz=p_WMotor))
        p_WLegTop = 0.3 * body_size * direction + [0.0, 0.0, leg_height + JOINT_OVERLAP]
        parts.append(
            rod_between(
                p_WLegTop - [0.0, 0.0, leg_height + JOINT_OVERLAP], p_WLegTop, leg_rod_radius
            )
        )
    parameters = {
        "motor_spacing": motor_spacing,
        "body_size": body_size,
        "body_height": body_height,
        "body_bottom_z": leg_height,
        "arm_width": arm_width,
        "arm_thickness": arm_thickness,
        "motor_radius": motor_radius,
        "motor_height": motor_height,
        "guard_radius": guard_radius,
        "guard_tube_radius": guard_tube_radius,
        "leg_rod_radius": leg_rod_radius,
    }
    return LibraryShape(union_all(parts), parameters)


def guitar_body_outline(
    *,
    lower_bout_radius: float,
    upper_bout_radius: float,
    bout_distance: float,
    waist_half_width: float,
) -> CrossSection:
    """The guitar body's outline in the xy-plane: two bouts joined by a waist, lower bout at x = 0.

    Args:
        lower_bout_radius: Radius of the lower (larger) bout, centred at the origin, m.
        upper_bout_radius: Radius of the upper bout, centred at (bout_distance, 0), m.
        bout_distance: Distance between the bout centres along +x, m.
        waist_half_width: Half width of the body at its narrowest, m.

    Returns:
        The outline as a cross-section.
    """
    lower = CrossSection.circle(lower_bout_radius, LARGE_CIRCLE_SEGMENTS)
    upper = CrossSection.circle(upper_bout_radius, LARGE_CIRCLE_SEGMENTS).translate(
        (bout_distance, 0.0)
    )
    hull = CrossSection.batch_hull([lower, upper])
    waist_x = 0.55 * bout_distance
    cut_radius = 0.6 * bout_distance
    cuts = [
        CrossSection.circle(cut_radius, LARGE_CIRCLE_SEGMENTS).translate(
            (waist_x, sign * (waist_half_width + cut_radius))
        )
        for sign in (-1.0, 1.0)
    ]
    return hull - cuts[0] - cuts[1]


def build_guitar(draw: DimensionSampler) -> LibraryShape:
    """A guitar lying on its back, neck along +x: solid body with a sound-hole recess, neck, head.

    The body is solid (its mass spread through it), not a hollow acoustic box.
    """
    total_length = draw.uniform(0.95, 1.05)
    lower_bout_radius = draw.uniform(0.17, 0.20)
    upper_bout_radius = round(lower_bout_radius * draw.fraction(0.72, 0.82), 4)
    bout_distance = draw.uniform(0.20, 0.24)
    waist_half_width = round(upper_bout_radius * draw.fraction(0.78, 0.88), 4)
    body_thickness = draw.uniform(0.045, 0.11)
    neck_width = draw.uniform(0.045, 0.055)
    neck_thickness = draw.uniform(0.02, 0.025)
    headstock_length = draw.uniform(0.16, 0.20)
    headstock_width = draw.uniform(0.07, 0.09)
    sound_hole_radius = draw.uniform(0.04, 0.05)

    body_start_x = -0.5 * total_length
    lower_bout_x = body_start_x + lower_bout_radius
    body_end_x = lower_bout_x + bout_distance + upper_bout_radius
    neck_end_x = 0.5 * total_length - headstock_length
    outline = guitar_body_outline(
        lower_bout_radius=lower_bout_radius,
        upper_bout_radius=upper_bout_radius,
        bout_distance=bout_distance,
        waist_half_width=waist_half_width,
    )
    body = extruded(outline, 0.0, body_thickness).translate((lower_bout_x, 0.0, 0.0))
    neck_bottom_z = body_thickness - neck_thickness
    neck = box_from_corners(
        (body_end_x - 0.05, -0.5 * neck_width, neck_bottom_z),
        (neck_end_x + JOINT_OVERLAP, 0.5 * neck_width, body_thickness),
    )
    headstock_thickness = round(0.7 * neck_thickness, 4)
    headstock = box_from_corners(
        (neck_end_x, -0.5 * headstock_width, neck_bottom_z),
        (0.5 * total_length, 0.5 * headstock_width, neck_bottom_z + headstock_thickness),
    )
    sound_hole_depth = 0.008
    sound_hole_x = lower_bout_x + 0.75 * bout_distance
    sound_hole = vertical_cylinder(
        sound_hole_radius,
        body_thickness - sound_hole_depth,
        body_thickness + 0.01,
        center_xy=(sound_hole_x, 0.0),
    )
    solid = subtract_all(union_all([body, neck, headstock]), [sound_hole])
    parameters = {
        "total_length": total_length,
        "body_length": round(body_end_x - body_start_x, 6),
        "body_thickness": body_thickness,
        "lower_bout_radius": lower_bout_radius,
        "upper_bout_radius": upper_bout_radius,
        "bout_distance": bout_distance,
        "waist_half_width": waist_half_width,
        "neck_width": neck_width,
        "neck_thickness": neck_thickness,
        "headstock_length": headstock_length,
        "headstock_width": headstock_width,
        "headstock_thickness": headstock_thickness,
        "sound_hole_radius": sound_hole_radius,
        "sound_hole_depth": sound_hole_depth,
    }
    return LibraryShape(solid, parameters)


def build_suitcase(draw: DimensionSampler) -> LibraryShape:
    """An upright suitcase: a shell rounded on its edges, a carry handle on top, four feet."""
    width = draw.uniform(0.38, 0.50)
    depth = draw.uniform(0.20, 0.30)
    height = draw.uniform(0.55, 0.78)
    corner_radius = draw.uniform(0.03, 0.05)
    foot_height = draw.uniform(0.02, 0.035)
    grip_length = draw.uniform(0.11, 0.15)
    handle_clearance = draw.uniform(0.03, 0.045)
    grip_thickness = draw.uniform(0.02, 0.026)

    shell_height = height - foot_height
    # Rounded vertical edges (extrusion along z) intersected with rounded edges seen along y.
    rounded_in_plan = extruded(rounded_rectangle(width, depth, corner_radius), foot_height, height)
    rounded_in_front = extruded(rounded_rectangle(width, shell_height, corner_radius), 0.0, depth)
    rounded_in_front = rounded_in_front.rotate((90.0, 0.0, 0.0)).translate(
        (0.0, 0.5 * depth, foot_height + 0.5 * shell_height)
    )
    shell = rounded_in_plan ^ rounded_in_front
    parts = [shell]
    grip_z = height + handle_clearance + 0.5 * grip_thickness
    for sign in (-1.0, 1.0):
        post_x = sign * 0.5 * grip_length
        parts.append(
            box_from_corners(
                (post_x - 0.012, -0.5 * grip_thickness, height - 0.01),
                (post_x + 0.012, 0.5 * grip_thickness, grip_z),
            )
        )
        for sign_y in (-1.0, 1.0):
            foot_xy = (sign * (0.5 * width - 0.05), sign_y * (0.5 * depth - 0.05))
            parts.append(
                vertical_cylinder(0.02, 0.0, foot_height + 0.01, center_xy=foot_xy, segments=24)
            )
    parts.append(
        rod_between(
            (-0.5 * grip_length - 0.012, 0.0, grip_z),
            (0.5 * grip_length + 0.012, 0.0, grip_z),
            0.5 * grip_thickness,
            segments=24,
        )
    )
    parameters = {
        "width": width,
        "depth": depth,
        "height": height,
        "body_bottom_z": foot_height,
        "corner_radius": corner_radius,
        "grip_length": grip_length,
        "handle_clearance": handle_clearance,
        "grip_thickness": grip_thickness,
        "handle_top_z": round(grip_z + 0.5 * grip_thickness, 6),
    }
    return LibraryShape(union_all(parts), parameters)


def build_tyre(draw: DimensionSampler) -> LibraryShape:
    """A car tyre lying flat (axis along z): solid rubber annulus with circumferential grooves."""
    outer_radius = draw.uniform(0.28, 0.36)
    section_height = draw.uniform(0.085, 0.13)
    width = draw.uniform(0.155, 0.245)
    shoulder_radius = draw.uniform(0.02, 0.03)
    groove_count = draw.integer(2, 4)
    groove_depth = draw.uniform(0.006, 0.01)
    groove_width = draw.uniform(0.008, 0.012)

    inner_radius = round(outer_radius - section_height, 4)
    section = rounded_rectangle(section_height, width, shoulder_radius, segments=32)
    section = section.translate((0.5 * (outer_radius + inner_radius), 0.5 * width))
    tyre = Manifold.revolve(section, TYRE_SEGMENTS)
    tread_half_width = 0.5 * width - shoulder_radius - groove_width
    grooves = []
    for index in range(groove_count):
        groove_z = (
            0.5 * width + (index - 0.5 * (groove_count - 1)) * 2 * tread_half_width / groove_count
        )
        ring = vertical_cylinder(
            outer_radius + 0.01,
            groove_z - 0.5 * groove_width,
            groove_z + 0.5 * groove_width,
            segments=TYRE_SEGMENTS,
        )
        ring_core = vertical_cylinder(
            outer_radius - groove_depth,
            groove_z - groove_width,
            groove_z + groove_width,
            segments=TYRE_SEGMENTS,
        )
        grooves.append(ring - ring_core)
    parameters = {
        "outer_radius": outer_radius,
        "inner_radius": inner_radius,
        "width": width,
        "major_radius": round(0.5 * (outer_radius + inner_radius), 6),
        "minor_radius": round(0.5 * (outer_radius - inner_radius), 6),
        "shoulder_radius": shoulder_radius,
        "groove_count": groove_count,
        "groove_depth": groove_depth,
        "groove_width": groove_width,
    }
    return LibraryShape(subtract_all(tyre, grooves), parameters)
