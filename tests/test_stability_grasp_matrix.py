"""Contact frames, the PCWF grasp matrix (thesis eq. 4.2) and its numerical rank (eq. 4.3)."""

from __future__ import annotations

import numpy as np
import pytest

from drake_grasp.stability import (
    contact_frames,
    grasp_matrix,
    grasp_matrix_rank,
    grasp_quality_volume,
    min_singular_value,
)


def random_contacts(rng, n=50, k=4):
    return rng.normal(scale=0.2, size=(n, k, 3)), rng.normal(size=(n, k, 3))


def test_contact_frames_are_right_handed_with_z_along_the_normal():
    rng = np.random.default_rng(0)
    n = rng.normal(size=(200, 3))
    n[:3] = np.eye(3)  # axis-aligned normals too
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    R = contact_frames(n)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R[..., 2], n, atol=1e-12)


def test_grasp_matrix_gives_force_and_moment_about_the_centre_of_mass():
    rng = np.random.default_rng(1)
    p_WC, n_WC = random_contacts(rng)
    p_WCm = np.array([0.1, -0.2, 0.05])
    G = grasp_matrix(p_WC, n_WC, p_WCm)
    assert G.shape == (50, 6, 12)
    f_C = rng.normal(size=(50, 4, 3))
    R_WC = contact_frames(n_WC / np.linalg.norm(n_WC, axis=-1, keepdims=True))
    f_W = np.einsum("nkij,nkj->nki", R_WC, f_C)
    force = f_W.sum(axis=1)
    moment = np.cross(p_WC - p_WCm, f_W).sum(axis=1)
    np.testing.assert_allclose(
        np.einsum("nij,nj->ni", G, f_C.reshape(50, 12)),
        np.concatenate([force, moment], 1),
        atol=1e-12,
    )


def test_normal_force_pushes_along_the_inward_normal():
    # A contact on the +x face of a box, inward normal -x: a pure normal force of 5 N pushes the
    # object toward -x, and applied 0.03 m above the centre of mass it has the moment
    # p x f = (0.1, 0, 0.03) x (-5, 0, 0) = (0, -0.15, 0) N*m.
    G = grasp_matrix(np.array([[0.1, 0.0, 0.03]]), np.array([[-2.0, 0.0, 0.0]]), np.zeros(3))
    wrench = G @ np.array([0.0, 0.0, 5.0])
    np.testing.assert_allclose(wrench, [-5.0, 0.0, 0.0, 0.0, -0.15, 0.0], atol=1e-12)


def test_rank_of_generic_collinear_and_coincident_contacts():
    rng = np.random.default_rng(2)
    p_WC, n_WC = random_contacts(rng, n=20)
    assert (grasp_matrix_rank(grasp_matrix(p_WC, n_WC, np.zeros(3))) == 6).all()
    line = np.array([[0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [-0.1, 0.0, 0.0], [-0.3, 0.0, 0.0]])
    G = grasp_matrix(line[None], rng.normal(size=(1, 4, 3)), np.zeros(3))
    assert grasp_matrix_rank(G)[0] == 5  # no moment about the line through the contacts
    same = np.repeat(rng.normal(size=(1, 1, 3)), 4, axis=1)
    assert grasp_matrix_rank(grasp_matrix(same, rng.normal(size=(1, 4, 3)), np.zeros(3)))[0] == 3


def test_rank_fast_path_agrees_with_the_svd_definition():
    rng = np.random.default_rng(3)
    p_WC, n_WC = random_contacts(rng, n=400)
    # Nearly collinear contacts probe the tolerance.
    p_WC[:200] = p_WC[:200, :1] + np.linspace(0, 1, 4)[None, :, None] * rng.normal(size=(200, 1, 3))
    p_WC[:200] += 10.0 ** rng.uniform(-14, -6, size=(200, 1, 1)) * rng.normal(size=(200, 4, 3))
    G = grasp_matrix(p_WC, n_WC, np.zeros(3))
    sigma = np.linalg.svd(G, compute_uv=False)
    expected = np.sum(sigma > 1e-9 * sigma[:, :1], axis=1)
    np.testing.assert_array_equal(grasp_matrix_rank(G), expected)
    assert 0 < (expected < 6).sum() < 200


def test_quality_metrics_ignore_the_tangent_basis():
    rng = np.random.default_rng(4)
    p_WC, n_WC = random_contacts(rng)
    G = grasp_matrix(p_WC, n_WC, np.zeros(3))
    # Rotating each contact's tangent axes about its normal is G -> G blockdiag(Rz(theta_i)).
    theta = rng.uniform(0, 2 * np.pi, size=(50, 4))
    Rz = np.zeros((50, 4, 3, 3))
    Rz[..., 0, 0] = Rz[..., 1, 1] = np.cos(theta)
    Rz[..., 0, 1], Rz[..., 1, 0] = -np.sin(theta), np.sin(theta)
    Rz[..., 2, 2] = 1.0
    G_rot = np.concatenate([G[:, :, 3 * i : 3 * i + 3] @ Rz[:, i] for i in range(4)], axis=2)
    np.testing.assert_allclose(grasp_quality_volume(G_rot), grasp_quality_volume(G), rtol=1e-10)
    np.testing.assert_allclose(min_singular_value(G_rot), min_singular_value(G), rtol=1e-10)


def test_quality_volume_by_hand():
    # Four contacts at the corners of a square of half-side a in the z = 0 plane about Cm:
    # G G^T = sum_i [I, [p_i]x^T; [p_i]x, [p_i]x [p_i]x^T] = diag(4, 4, 4, 4a^2, 4a^2, 8a^2),
    # the force/moment blocks cancelling by symmetry, so Q = sqrt(4^3 * 4a^2 * 4a^2 * 8a^2).
    a = 0.1
    p = np.array([[a, a, 0], [-a, a, 0], [-a, -a, 0], [a, -a, 0]], float)
    G = grasp_matrix(p[None], np.tile([0.0, 0.0, 1.0], (1, 4, 1)), np.zeros(3))
    expected = np.sqrt(4.0**3 * (4 * a * a) * (4 * a * a) * (8 * a * a))
    assert grasp_quality_volume(G)[0] == pytest.approx(expected, rel=1e-12)
    assert min_singular_value(G)[0] == pytest.approx(2 * a, rel=1e-12)
    assert grasp_quality_volume(np.zeros((6, 12))) == 0.0
