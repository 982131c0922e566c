"""Hand-worked physics the force-closure labels must reproduce, per preset (issue 10).

Contacts are written by hand: a box 0.1 m wide along x, its centre of mass at the origin, held
by two parallel-jaw grasps squeezing along x at y = +-0.2 m. By symmetry each of the four
contacts carries a quarter of the weight as vertical friction, so the largest mass held is

* `physical` (f_n <= F, the grip force): friction up to mu F per contact, 4 mu F / g;
* `dg16m` (||f|| <= 60 N): the force can tilt at most atan(mu) from the normal, so its vertical
  part is at most 60 sin(atan mu) = 60 mu / sqrt(1 + mu^2) N = 22.28 N at mu 0.4, and
  4 * 22.28 N / (10 m/s^2) = 8.91 kg.

The flip is found by bisection on the mass. A flipped normal never holds (the bisection's
bracket fails), a wrong g moves the flip by 2 % (g = 10 for 9.81), a norm bound in place of the
normal bound by 7 % (F mu / sqrt(1 + mu^2) instead of F mu), and the grippers' 70 N in place of
dg16m's 60 N by 17 %: each is outside the tolerances below.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from drake_grasp.grippers import load_gripper
from drake_grasp.stability import (
    DG16M,
    force_closure,
    replace_preset,
    resolve_physics,
    robust_margin,
)

MU = 0.4
METHODS = ("batched", "mathematicalprogram")


def squeeze(y: float, *, half_width: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """One grasp closing along x at (0, y, 0): its two contacts and their inward normals."""
    p = np.array([[half_width, y, 0.0], [-half_width, y, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    return p, n


def symmetric_pair() -> tuple[np.ndarray, np.ndarray]:
    (p1, n1), (p2, n2) = squeeze(0.2), squeeze(-0.2)
    return np.concatenate([p1, p2])[None], np.concatenate([n1, n2])[None]


def flip_mass(holds, lo: float, hi: float, *, rel: float = 1e-5) -> float:
    """Returns the mass (kg) where `holds(mass)` turns False, by bisection on [lo, hi]."""
    assert holds(lo), f"does not hold even {lo} kg"
    assert not holds(hi), f"still holds {hi} kg"
    while hi - lo > rel * hi:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if holds(mid) else (lo, mid)
    return 0.5 * (lo + hi)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("gripper", ["panda_hand", "robotiq_2f85"])
def test_physical_box_squeeze_flips_at_4_mu_f_over_g(method, gripper):
    hand = load_gripper(gripper)
    grippers = (hand, hand)
    p, n = symmetric_pair()

    def holds(mass: float) -> bool:
        box = SimpleNamespace(com=np.zeros(3), mass=mass, friction=MU)
        fc = force_closure(p, n, box, preset="physical", grippers=grippers, method=method)
        return bool(fc.stable[0])

    expected = 4 * MU * hand.grip_force / 9.81  # 11.42 kg for two Franka hands (70 N)
    if gripper == "panda_hand":
        assert hand.grip_force == 70.0 and expected == pytest.approx(11.42, abs=5e-3)
    assert flip_mass(holds, 1.0, 40.0) == pytest.approx(expected, rel=0.01)


@pytest.mark.parametrize("method", METHODS)
def test_dg16m_symmetric_pair_flips_at_8_91_kg_with_the_grippers_passed(method):
    # 4 * 60 N * mu / sqrt(1 + mu^2) / g = 4 * 60 * 0.4 / 1.0770 / 10 = 8.913 kg. Were the
    # grippers' 70 N used, 10.40 kg; were the normal component bounded, 9.60 kg.
    expected = 4 * 60.0 * MU / np.sqrt(1 + MU**2) / 10.0
    assert expected == pytest.approx(8.91, abs=5e-3)
    franka = load_gripper("panda_hand")
    p, n = symmetric_pair()
    box = SimpleNamespace(com=np.zeros(3), mass=1.0, friction=0.9)  # dg16m reads neither

    def holds(mass: float) -> bool:
        preset = replace_preset(DG16M, mass=mass)
        fc = force_closure(p, n, box, preset=preset, grippers=(franka, franka), method=method)
        return bool(fc.stable[0])

    assert flip_mass(holds, 1.0, 20.0) == pytest.approx(expected, rel=1e-3)


def top_face_box() -> trimesh.Trimesh:
    """A 0.4 x 0.4 x 0.1 m box centred on the origin (its mesh centroid)."""
    return trimesh.creation.box(extents=(0.4, 0.4, 0.1))


@pytest.mark.parametrize("method", METHODS)
def test_top_face_push_is_rejected_except_by_the_released_convention(method):
    # Four contacts on the top face pushing down (inward normals -z) can only add to the
    # weight. The released DG16M code passes outward face normals (+z here), so its optimiser
    # lets the same contacts pull the box up: it "holds".
    a = 0.1
    p = np.array([[[a, a, 0.05], [-a, a, 0.05], [a, -a, 0.05], [-a, -a, 0.05]]])
    down = np.tile([0.0, 0.0, -1.0], (1, 4, 1))
    box = SimpleNamespace(com=np.zeros(3), mass=2.0, friction=MU, mesh=top_face_box())
    assert not force_closure(p, down, box, preset="dg16m", method=method).stable[0]
    assert not force_closure(p, down, box, preset="physical", f_max=70.0, method=method).stable[0]
    released = force_closure(p, down, box, preset="dg16m_released", method=method)
    assert released.stable[0]
    assert released.physics.normals == "outward" and released.physics.force_bound == "norm"


@pytest.mark.parametrize("method", METHODS)
def test_released_convention_takes_moments_about_the_mesh_centroid(method):
    # The centre of mass 0.19 m along y, almost under one grasp: that grasp must carry nearly
    # all of the 60 N, more than its two contacts' 2 * 22.28 N, so `dg16m` rejects the pair.
    # The released code takes moments about the mesh centroid (the origin), about which the
    # pair is symmetric: it holds up to 8.91 kg, so 6 kg passes.
    mesh = trimesh.creation.box(extents=(0.1, 0.6, 0.1))
    obj = SimpleNamespace(com=np.array([0.0, 0.19, 0.0]), mesh=mesh)
    p, n = symmetric_pair()
    assert not force_closure(p, n, obj, preset="dg16m", method=method).stable[0]
    released = force_closure(p, n, obj, preset="dg16m_released", method=method)
    assert released.stable[0]
    np.testing.assert_allclose(released.physics.p_WCm, mesh.centroid, atol=1e-12)


def test_released_preset_needs_a_mesh():
    p, n = symmetric_pair()
    with pytest.raises(ValueError, match="obj.mesh.centroid"):
        force_closure(p, n, SimpleNamespace(com=np.zeros(3)), preset="dg16m_released")


def test_resolved_physics_is_accepted_and_not_mixed_with_a_preset():
    p, n = symmetric_pair()
    box = SimpleNamespace(com=np.zeros(3), mass=11.0, friction=MU)
    franka = load_gripper("panda_hand")
    physics = resolve_physics(box, "physical", grippers=(franka, franka))
    assert physics.force_bound == "normal" and physics.to_dict()["force_bound"] == "normal"
    given = force_closure(p, n, None, physics=physics)
    again = force_closure(p, n, box, grippers=(franka, franka))
    assert given.stable[0] and again.stable[0] and given.physics is physics
    np.testing.assert_array_equal(given.residual, again.residual)
    with pytest.raises(ValueError, match="either physics= or preset="):
        force_closure(p, n, box, physics=physics, preset="dg16m")


def test_robust_margin_uses_the_presets_force_bound():
    # A downward disturbance on top of the weight is resisted up to the capacity: 4 mu F for the
    # normal bound of `physical` (112 N for two Franka hands), minus m g.
    franka = load_gripper("panda_hand")
    p, n = symmetric_pair()
    box = SimpleNamespace(com=np.zeros(3), mass=6.0, friction=MU)
    down = [[0.0, 0.0, -1.0, 0.0, 0.0, 0.0]]
    physics = resolve_physics(box, "physical", grippers=(franka, franka))
    margin = robust_margin(p, n, None, physics=physics, directions=down)
    assert margin[0] == pytest.approx(4 * MU * 70.0 - 6.0 * 9.81, abs=1e-3)
    norm = robust_margin(
        p,
        n,
        box,
        preset=replace_preset("physical", force_bound="norm"),
        grippers=(franka, franka),
        directions=down,
    )
    assert norm[0] == pytest.approx(4 * 70.0 * MU / np.sqrt(1 + MU**2) - 6.0 * 9.81, abs=1e-3)
