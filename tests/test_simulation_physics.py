"""Physics of the lift simulation: the friction limit of a symmetric dual-arm hold on a box.

Two Panda hands grasp a 0.40 x 0.06 x 0.10 m box from above, 0.12 m either side of its centre of
mass, closing across its 0.06 m width. Each hand squeezes with its grip force F (70 N) on two
faces, so four contacts of normal force F and friction mu hold at most 4 mu F: the box holds when
m (g + a) < 4 mu F, a being the lift's peak acceleration (5% of g by design), and drops otherwise.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import fingertip_pose
from pydrake.multibody.plant import CoulombFriction

import drake_grasp as dg
from drake_grasp.simulation import LiftConfig, LiftSimulator, reference_lift_config

BOX_SIZE = (0.40, 0.06, 0.10)
GRASP_OFFSET = 0.12  # m, from the centre of mass along the box's long axis
G = 9.81


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    mesh = trimesh.creation.box(BOX_SIZE)
    T = trimesh.transformations.rotation_matrix(0.3, [0, 0, 1])
    T[:3, 3] = [0.1, -0.2, 0.5]
    mesh.apply_transform(T)
    path = tmp_path_factory.mktemp("lift_box") / "box.obj"
    mesh.export(path)
    return path


@pytest.fixture(scope="module")
def panda():
    return dg.load_gripper("panda_hand")


def box(box_path, mass: float):
    return dg.load_object(box_path, mass=mass)


def limit_mass(obj, gripper) -> float:
    """mu 4 F / g, kg: the heaviest box the four contacts hold statically."""
    return obj.friction * 4.0 * gripper.grip_force / G


def symmetric_pair(obj, gripper, *, offset: float = GRASP_OFFSET) -> np.ndarray:
    """(2, 4, 4): both hands from above, fingertips 3 cm below the top, closing across the box."""
    R = trimesh.transformations.rotation_matrix(0.3, [0, 0, 1])[:3, :3]
    long_W, across_W = R[:, 0], R[:, 1]
    top = obj.bounds[1][2]
    poses = []
    for side in (-1.0, 1.0):
        p = obj.com + side * offset * long_W
        p[2] = top - 0.03
        poses.append(fingertip_pose(gripper, p, [0, 0, -1], across_W))
    return np.stack(poses)


@pytest.fixture(scope="module")
def simulator(box_path, panda):
    return LiftSimulator(box(box_path, 1.0), (panda, panda), LiftConfig())


def run(simulator, obj, X_WG, **kwargs):
    simulator.set_object(obj)
    return simulator.simulate(X_WG[None], **kwargs)


def test_holds_with_margin_and_drops_short_of_it(simulator, box_path, panda):
    template = box(box_path, 1.0)
    m_star = limit_mass(template, panda)
    X_WG = symmetric_pair(template, panda)
    held = run(simulator, box(box_path, 0.8 * m_star), X_WG)
    assert held.reason[0] == "held" and held.success[0]
    assert held.displacement[0] < 2e-3 and held.rotation[0] < 0.01
    dropped = run(simulator, box(box_path, 1.2 * m_star), X_WG)
    assert not dropped.success[0]
    assert dropped.reason[0] == "dropped"
    assert dropped.displacement[0] > LiftConfig().drop_distance


def test_mass_at_which_the_hold_fails_is_the_friction_limit(simulator, box_path, panda):
    m_star = limit_mass(box(box_path, 1.0), panda)
    X_WG = symmetric_pair(box(box_path, 1.0), panda)
    low, high = 0.5 * m_star, 1.5 * m_star
    for _ in range(4):
        mass = 0.5 * (low + high)
        if run(simulator, box(box_path, mass), X_WG).success[0]:
            low = mass
        else:
            high = mass
    flip = 0.5 * (low + high)
    assert abs(flip / m_star - 1.0) < 0.15, f"flips at {flip:.2f} kg, mu 4 F / g = {m_star:.2f}"


def test_contact_forces_are_the_grip_force_and_carry_the_weight(simulator, box_path, panda):
    obj = box(box_path, 5.0)
    result = run(simulator, obj, symmetric_pair(obj, panda), record_forces=True)
    assert result.success[0]
    t, f_W = result.forces_time, result.forces[0]  # (T,), (T, 4, 3)
    hold = (t > simulator.config.hold_start + 0.2) & (t <= simulator.config.end_time)
    # Closing axes are horizontal: the normal force is the horizontal part.
    normal = np.linalg.norm(f_W[hold][:, :, :2], axis=2)
    np.testing.assert_allclose(normal, panda.grip_force, rtol=0.05)
    np.testing.assert_allclose(f_W[hold][:, :, 2].sum(axis=1), obj.mass * G, rtol=0.02)
    # Weightless while closing: the pads carry no vertical load, but for the one step in which
    # they strike the box (fingers at 0.2 m/s; its impulse, -2.5 N over 4 ms, has a vertical
    # part). The recorded force is that of the step starting at each check, and the first
    # check, 0.05 s, is the strike here.
    closing = t <= simulator.config.close_duration
    vertical = np.abs(f_W[closing][:, :, 2].sum(axis=1))
    assert vertical[0] < 0.1 * obj.mass * G
    assert vertical[1:].max() < 0.01 * obj.mass * G


def test_one_gripper_on_nothing_drops_a_6_kg_object(box_path, panda):
    obj = box(box_path, 6.0)
    X_WG = symmetric_pair(obj, panda)
    X_WG[1, 2, 3] += 0.5  # the right hand closes 0.5 m above the box
    config = LiftConfig(stop_on_failure=False)
    result = LiftSimulator(obj, (panda, panda), config).simulate(X_WG[None])
    assert not result.success[0]
    assert result.reason[0] == "empty_grasp"
    # One hand holds at most 2 mu F = 56 N < 58.9 N: the box slides out and falls.
    assert result.displacement[0] > config.drop_distance


def test_results_are_identical_on_rerun_and_independent_of_order(simulator, box_path, panda):
    obj = box(box_path, 9.0)  # near the limit, where a difference would show first
    pairs = np.stack([symmetric_pair(obj, panda), symmetric_pair(obj, panda, offset=0.08)])
    simulator.set_object(obj)
    first = simulator.simulate(pairs, record_forces=True)
    second = simulator.simulate(pairs[::-1], record_forces=True)
    np.testing.assert_array_equal(first.displacement, second.displacement[::-1])
    np.testing.assert_array_equal(first.rotation, second.rotation[::-1])
    np.testing.assert_array_equal(first.reason, second.reason[::-1])
    np.testing.assert_array_equal(first.forces, second.forces[::-1])


def test_a_gripper_inside_the_object_is_an_initial_penetration(simulator, box_path, panda):
    obj = box(box_path, 1.0)
    X_WG = symmetric_pair(obj, panda)
    X_WG[0, 2, 3] -= 0.04  # the left palm sinks into the top face
    result = run(simulator, obj, X_WG)
    assert result.reason[0] == "initial_penetration" and not result.success[0]


def test_contact_friction_is_the_objects_mu(box_path, panda):
    obj = dg.load_object(box_path, mass=1.0, friction=0.7)
    simulator = LiftSimulator(obj, (panda, panda), LiftConfig())
    inspector = simulator.lift.scene_graph.model_inspector()

    def mu(geometry_id) -> float:
        friction = inspector.GetProximityProperties(geometry_id).GetProperty(
            "material", "coulomb_friction"
        )
        assert isinstance(friction, CoulombFriction)
        assert friction.static_friction() == friction.dynamic_friction()
        return friction.dynamic_friction()

    mu_object = mu(simulator.lift.object_geometry_id)
    for arm in simulator.lift.arms:
        for geometry_id in arm.geometry_ids:
            mu_gripper = mu(geometry_id)
            # Drake's combination for a contact pair: the harmonic mean.
            combined = 2 * mu_object * mu_gripper / (mu_object + mu_gripper)
            assert combined == pytest.approx(0.7, abs=1e-12)


def test_fast_settings_agree_with_the_reference(box_path, panda):
    """Outcomes well inside and outside the limit match the 1 ms reference (a smaller version of
    the 100-pair agreement benchmark)."""
    template = box(box_path, 1.0)
    m_star = limit_mass(template, panda)
    X_WG = np.stack([symmetric_pair(template, panda), symmetric_pair(template, panda, offset=0.06)])
    fast = LiftSimulator(template, (panda, panda), LiftConfig())
    reference = LiftSimulator(template, (panda, panda), reference_lift_config())
    for fraction in (0.7, 1.3):
        obj = box(box_path, fraction * m_star)
        fast.set_object(obj)
        reference.set_object(obj)
        np.testing.assert_array_equal(fast.simulate(X_WG).reason, reference.simulate(X_WG).reason)
