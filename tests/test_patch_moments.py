"""What a pressed patch transmits beyond its point force, and the label variants that use it.

Hand-derived cases: a square and a rectangle under uniform pressure (torsion arm, second moments,
extents), then force closure with soft-finger torsion (the capacity in closed form), with the
pressure centre moving over the patch (one side only: a sign error flips the answer), and with
the squeeze along the closing axis fixed at 2F (a wedge steeper than the friction angle is
squeezed out), and under a lift protocol's loads (friction's limit in the tangent plane).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from drake_grasp.evaluation.contact_models import (
    ContactModel,
    PairPatches,
    model_capacity,
    model_stable,
)
from drake_grasp.evaluation.label_fidelity import protocol_loads
from drake_grasp.scene.contacts import ContactPatch
from drake_grasp.scene.patch_moments import patch_moments
from drake_grasp.simulation import LiftConfig
from drake_grasp.simulation.lift_protocol import DisturbanceConfig, ShakeConfig
from drake_grasp.stability.presets import resolve_physics

F, MU, G = 70.0, 0.4, 9.81
# The mean distance from a unit square's centre to its points: (sqrt 2 + asinh 1) / 6.
SQUARE_MEAN_DISTANCE = (np.sqrt(2.0) + np.arcsinh(1.0)) / 6.0


def _rectangle_facing_x(width: float, length: float, n: int) -> np.ndarray:
    """(T, 3, 3) a width (y) x length (z) rectangle centred on the origin in the plane x = 0,
    outward normal +x, in n x n cells."""
    y, z = np.meshgrid(
        np.linspace(-width / 2, width / 2, n + 1),
        np.linspace(-length / 2, length / 2, n + 1),
        indexing="ij",
    )
    grid = np.stack([np.zeros_like(y), y, z], axis=-1)
    a, b, c, d = grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]
    return np.concatenate([np.stack([a, b, c], -2), np.stack([a, c, d], -2)]).reshape(-1, 3, 3)


def _uniform_patch(triangles: np.ndarray) -> ContactPatch:
    centre = np.zeros(3)
    area = float(
        0.5
        * np.linalg.norm(
            np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]),
            axis=1,
        ).sum()
    )
    return ContactPatch(
        p_WC=centre,
        n_WC=np.array([-1.0, 0.0, 0.0]),
        p_WPcm=centre,
        area=area,
        p_WCp=centre,
        triangles_G=triangles,
        X_WG=np.eye(4),
        penetration=np.full((len(triangles), 3), 1e-4),
    )


@pytest.mark.parametrize(("cells", "rtol"), [(8, 1e-3), (1, 3e-2)])
def test_a_uniformly_pressed_square_twists_with_its_mean_distance_from_the_centre(cells, rtol):
    side = 0.02
    moments = patch_moments(_uniform_patch(_rectangle_facing_x(side, side, cells)))
    assert moments.torsion_arm == pytest.approx(SQUARE_MEAN_DISTANCE * side, rel=rtol)
    np.testing.assert_allclose(moments.second_moment, side**4 / 12.0, rtol=1e-9)
    np.testing.assert_allclose(moments.extent, side / 2.0, rtol=1e-9)


def test_a_rectangles_first_axis_is_its_long_side_and_the_axes_are_right_handed():
    width, length = 0.01, 0.04
    moments = patch_moments(_uniform_patch(_rectangle_facing_x(width, length, 4)))
    assert abs(moments.u_W[0, 2]) == pytest.approx(1.0)  # along z, the long side
    np.testing.assert_allclose(
        moments.second_moment, [width * length**3 / 12.0, length * width**3 / 12.0], rtol=1e-9
    )
    np.testing.assert_allclose(moments.extent[0], length / 2.0, rtol=1e-9)
    np.testing.assert_allclose(moments.extent[1], width / 2.0, rtol=1e-9)
    # The kern of a uniformly pressed rectangle: a third of its half size, I / (A c) = L / 6.
    np.testing.assert_allclose(moments.kern[0], length / 6.0, rtol=1e-9)
    np.testing.assert_allclose(moments.kern[1], width / 6.0, rtol=1e-9)
    np.testing.assert_allclose(np.cross(moments.u_W[0], moments.u_W[1]), [-1.0, 0.0, 0.0])


def test_no_patch_transmits_no_moment():
    moments = patch_moments(None)
    assert moments.torsion_arm == 0.0
    assert not moments.second_moment.any() and not moments.extent.any()


def _patches(n_WC, x_W, *, torsion_arm=0.0, u_W=None, stiffness=0.0, extent=0.0, rotation=0.1):
    return PairPatches(
        x_W=np.asarray(x_W, float)[None],
        torsion_arm=np.full((1, 4), torsion_arm),
        u_W=np.zeros((1, 4, 2, 3)) if u_W is None else np.asarray(u_W, float)[None],
        tilt_stiffness=np.broadcast_to(np.asarray(stiffness, float), (1, 4, 2)).copy(),
        extent=np.broadcast_to(np.asarray(extent, float), (1, 4, 2, 2)).copy(),
        kern=np.broadcast_to(np.asarray(extent, float), (1, 4, 2, 2)).copy(),
        rotation=np.array([rotation]),
    )


def _physics(mass, com):
    obj = SimpleNamespace(com=np.asarray(com, float), mass=mass, friction=MU)
    return resolve_physics(obj, "physical", f_max=F)


def _collinear_pair():
    """Both grippers close along x on the x axis, contacts [left f1, left f2, right f1, right f2]
    at x = -0.08, -0.12, 0.12, 0.08 (finger 1 at +x_G pushes along -x)."""
    p_WC = np.array([[-0.08, 0, 0], [-0.12, 0, 0], [0.12, 0, 0], [0.08, 0, 0]])
    n_WC = np.array([[-1.0, 0, 0], [1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    x_W = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    return p_WC[None], n_WC[None], x_W


@pytest.mark.parametrize("squeeze", ["finger", "axial_sum", "axial_equal"])
def test_torsion_alone_holds_a_weight_off_the_contacts_line_as_the_ellipse_says(squeeze):
    """Contacts on one line can resist no moment about it but by torsion. With the centre of
    mass y_c off the line, lambda m g y_c = 4 tau and each contact carries lambda m g / 4 of
    the weight: ellipse (f_t / mu F)^2 + (tau / mu e F)^2 = 1 gives
    lambda = 4 B / sqrt(A^2 + 16 B^2 C^2), A = m g y_c, B = mu e F, C = m g / (4 mu F)."""
    p_WC, n_WC, x_W = _collinear_pair()
    mass, y_c, e = 1.0, 0.02, 0.005
    physics = _physics(mass, [0.0, y_c, 0.0])
    patches = _patches(n_WC[0], x_W, torsion_arm=e)
    A, B, C = mass * G * y_c, MU * e * F, mass * G / (4 * MU * F)
    expected = 4 * B / np.sqrt(A**2 + 16 * B**2 * C**2)
    model = ContactModel(squeeze=squeeze, torsion=True)
    assert model_capacity(p_WC, n_WC, physics, model, patches)[0] == pytest.approx(
        expected, rel=1e-5
    )
    assert model_stable(p_WC, n_WC, physics, model, patches)[0]
    # Without torsion nothing resists the moment; with a torsion arm of 0.5 mm too little.
    assert not model_stable(p_WC, n_WC, physics, ContactModel(squeeze=squeeze), patches)[0]
    thin = _patches(n_WC[0], x_W, torsion_arm=0.0005)
    assert not model_stable(p_WC, n_WC, physics, model, thin)[0]


def _vertical_pinch():
    """Two grippers pinching a 2 mm plate vertically at x = -0.1 and 0.1: [upper, lower] per
    gripper, the lower finger (finger 2, x_G = +z) pushing up. Tangent axes u_1 = x for all;
    u_2 = +y below and -y above (u_1 x u_2 = n)."""
    h = 0.001
    p_WC = np.array([[-0.1, 0, h], [-0.1, 0, -h], [0.1, 0, h], [0.1, 0, -h]])
    n_WC = np.array([[0, 0, -1.0], [0, 0, 1.0], [0, 0, -1.0], [0, 0, 1.0]])
    x_W = np.array([[0, 0, 1.0], [0, 0, 1.0]])
    u_W = np.array(
        [[[1.0, 0, 0], [0, -1.0, 0]], [[1.0, 0, 0], [0, 1.0, 0]]] * 2
    )  # (4, 2, 3): upper, lower, upper, lower
    return p_WC[None], n_WC[None], x_W, u_W


@pytest.mark.parametrize("tilt", ["contact", "object"])
@pytest.mark.parametrize("y_c", [0.05, -0.05])
def test_the_pressure_centre_moving_toward_the_centre_of_mass_holds_it_and_away_does_not(y_c, tilt):
    """Weight 2 kg at y_c off the grasp line: 0.98 N m about x, which point contacts on a
    2 mm plate cannot carry (friction couples at most 4 mu F h = 0.11 N m). Each patch's
    pressure centre may move 10 mm along +u_2 only (toward +y below, -y above): both pads'
    normal forces then turn the plate about +x, which holds a centre of mass at +y, never at
    -y. A sign error in the tilt moments swaps the two. One rotation of the object about +x
    turns all four patches the same way, so ``tilt="object"`` agrees here."""
    p_WC, n_WC, x_W, u_W = _vertical_pinch()
    physics = _physics(2.0, [0.0, y_c, 0.0])
    one_side = np.array([[0.0, 0.0], [0.0, 0.01]])  # extents [minus, plus] along u_1, u_2
    patches = _patches(n_WC[0], x_W, u_W=u_W, stiffness=100.0, extent=one_side)
    model = ContactModel(tilt=tilt)
    assert not model_stable(p_WC, n_WC, physics, ContactModel(), patches)[0]
    assert model_stable(p_WC, n_WC, physics, model, patches)[0] == (y_c > 0)
    # The pad's stiffness at the tolerated rotation caps each moment: 1 N m / rad at 0.1 rad
    # gives 4 x 0.1 N m, too little.
    soft = _patches(n_WC[0], x_W, u_W=u_W, stiffness=1.0, extent=one_side)
    assert not model_stable(p_WC, n_WC, physics, model, soft)[0]


@pytest.mark.parametrize("tilt", ["contact", "object"])
def test_the_moments_grow_with_the_tolerated_rotation_at_the_pads_stiffness(tilt):
    """The plate of the test above, its centre of mass 0.05 m off the line: 0.98 N m about x.
    Four pads of 10 N m / rad each at theta give 40 theta N m (plus at most 4 mu F h = 0.11 N m
    of friction couple): held at theta = 0.05 rad (2 N m), not at 0.01 rad (0.51 N m)."""
    p_WC, n_WC, x_W, u_W = _vertical_pinch()
    physics = _physics(2.0, [0.0, 0.05, 0.0])
    model = ContactModel(tilt=tilt)
    for rotation, held in ((0.05, True), (0.01, False)):
        patches = _patches(n_WC[0], x_W, u_W=u_W, stiffness=10.0, extent=0.01, rotation=rotation)
        assert model_stable(p_WC, n_WC, physics, model, patches)[0] == held
        # The capacity says the same: the multiple of the weight the pads balance.
        capacity = model_capacity(p_WC, n_WC, physics, model, patches)[0]
        assert (capacity >= 1.0) == held


@pytest.mark.parametrize(("alpha_deg", "held"), [(10.0, True), (30.0, False)])
def test_a_fixed_squeeze_pushes_a_wedge_out_when_it_is_steeper_than_the_friction_angle(
    alpha_deg, held
):
    """Faces tilted by alpha so that both pads' normals push up: squeezed with 2F along the
    closing axis, friction must hold tan(alpha) of the push, possible for alpha below
    atan(0.4) = 21.8 degrees. With the squeeze only bounded, a weightless wedge is held by any
    small squeeze."""
    a = np.radians(alpha_deg)
    p_WC = np.array([[0.01, -0.1, 0], [-0.01, -0.1, 0], [0.01, 0.1, 0], [-0.01, 0.1, 0]])
    n_WC = np.array([[-np.cos(a), 0, np.sin(a)], [np.cos(a), 0, np.sin(a)]] * 2)
    x_W = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    physics = _physics(1e-3, [0.0, 0.0, 0.0])
    patches = _patches(n_WC, x_W)
    fixed = model_stable(p_WC[None], n_WC[None], physics, ContactModel("axial_equal"), patches)
    bounded = model_stable(p_WC[None], n_WC[None], physics, ContactModel("axial_sum"), patches)
    assert fixed[0] == held
    assert bounded[0]


def _loads_of(lift, mass, episodes=(0,)):
    return protocol_loads(lift, mass, G, 0, np.asarray(episodes))


def test_a_protocols_loads_are_the_weight_the_speed_up_and_each_pulse_at_its_peak():
    """Four point contacts on one line, the centre of mass on it: friction carries at most
    4 mu F = 112 N in the contacts' tangent plane. 90 N of weight holds, and with the default
    speed-up (0.5 m/s^2: 94.6 N) too; the 0.5 g speed-up of the disturbed protocol (135 N) does
    not. A pulse of half the weight sideways (|(45, 90)| = 100.6 N) holds, downward (135 N) not:
    a sign error in the weight or the pulse swaps them."""
    p_WC, n_WC, _ = _collinear_pair()
    mass = 90.0 / G
    physics = _physics(mass, [0.0, 0.0, 0.0])
    model = ContactModel()

    def held(lift):
        loads = _loads_of(lift, mass)
        return bool(model_stable(p_WC, n_WC, physics, model, loads=loads)[0])

    default = LiftConfig()
    loads = _loads_of(default, mass, episodes=(0, 1, 2))
    assert loads.shape == (3, 2, 6)
    np.testing.assert_allclose(loads[:, 0], [physics.w_ext] * 3)
    np.testing.assert_allclose(loads[0, 1, 2], -mass * (G + default.lift_acceleration))
    assert held(default)
    assert not held(LiftConfig(lift_acceleration=4.905, lift_speed=0.5))
    for direction, expected in (([0.0, 1.0, 0.0], True), ([0.0, 0.0, -1.0], False)):
        pulse = DisturbanceConfig(force_fraction=0.5, pulses=2, force_direction=direction)
        lift = LiftConfig(disturbance=pulse)
        pulses = _loads_of(lift, mass)[0, 2:] - physics.w_ext
        np.testing.assert_allclose(pulses[:, :3], [np.multiply(45.0, direction)] * 2)
        assert held(lift) == expected
    # Random pulses: each of its own seeded direction, of the configured magnitudes.
    twisting = DisturbanceConfig(force_fraction=0.5, torque_fraction=0.5, lever_arm=0.1, pulses=4)
    pulses = _loads_of(LiftConfig(disturbance=twisting), mass, (0, 7))[:, 2:] - physics.w_ext
    np.testing.assert_allclose(np.linalg.norm(pulses[..., :3], axis=-1), 45.0)
    np.testing.assert_allclose(np.linalg.norm(pulses[..., 3:], axis=-1), 4.5)
    assert not np.allclose(pulses[0], pulses[1])
    with pytest.raises(ValueError, match="shake"):
        _loads_of(LiftConfig(shake=ShakeConfig()), mass)
    with pytest.raises(ValueError, match="loads must be"):
        model_stable(p_WC, n_WC, physics, model, loads=np.zeros((1, 6)))
