"""The admissible contact-force set K = friction cone capped by a force ball, checked by brute
force; and the second-order-cone algebra and batched linear algebra of the batched solver."""

from __future__ import annotations

import numpy as np
import pytest

from drake_grasp.stability._batched_linalg import (
    BlockCholesky,
    GramPlusBlocks,
    cholesky,
    cholesky_solve,
)
from drake_grasp.stability._second_order_cone import (
    jordan_inverse_product,
    jordan_product,
    max_step,
    nt_scaling,
)
from drake_grasp.stability.bounded_cone import (
    bounded_cone_contains,
    bounded_cone_project,
    bounded_cone_support,
    bounded_cone_support_point,
)

MU, R = 0.4, 60.0


def boundary_points(mu: float, r: float, resolution: int = 200) -> np.ndarray:
    """A dense sample of the boundary of K(mu, r): spherical cap, cone side, rim and apex."""
    alpha = np.arctan(mu)
    azimuth = np.linspace(0.0, 2.0 * np.pi, 4 * resolution, endpoint=False)
    polar = np.linspace(0.0, alpha, resolution)
    P, A = np.meshgrid(polar, azimuth)
    cap = r * np.stack([np.sin(P) * np.cos(A), np.sin(P) * np.sin(A), np.cos(P)], -1).reshape(-1, 3)
    radius = np.linspace(0.0, r, resolution)
    Q, A = np.meshgrid(radius, azimuth)
    side = np.stack(
        [Q * np.sin(alpha) * np.cos(A), Q * np.sin(alpha) * np.sin(A), Q * np.cos(alpha)], -1
    ).reshape(-1, 3)
    return np.concatenate([cap, side])


@pytest.fixture(scope="module")
def boundary():
    return boundary_points(MU, R)


def test_support_function_matches_brute_force(boundary):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(300, 3))
    d[:20, :2] = 0.0  # along +-normal
    d[20:40] *= [[1.0, 1.0, 0.0]]  # tangential
    h = bounded_cone_support(d, MU, R)
    brute = (d @ boundary.T).max(axis=1)
    scale = R * np.linalg.norm(d, axis=1)
    assert np.all(brute <= h + 1e-9 * scale)  # h is an upper bound on every point of K ...
    assert np.all(brute >= h - 1e-3 * scale)  # ... attained up to the grid resolution


def test_support_function_cases_by_hand():
    c = 1.0 / np.sqrt(1.0 + MU**2)
    cases = {
        (0.0, 0.0, 1.0): R,  # along the normal: the top of the cap
        (0.0, 0.0, -1.0): 0.0,  # against the normal: the apex
        (1.0, 0.0, 0.0): R * MU * c,  # tangential: the rim
        (MU, 0.0, 1.0): R * np.sqrt(1.0 + MU**2),  # on the cone's boundary: |d| R
    }
    for d, expected in cases.items():
        assert bounded_cone_support(np.array(d), MU, R) == pytest.approx(expected, abs=1e-12)


def test_support_point_is_admissible_and_attains_the_support(boundary):
    rng = np.random.default_rng(1)
    d = rng.normal(size=(500, 3))
    f = bounded_cone_support_point(d, MU, R)
    assert bounded_cone_contains(f, MU, R, slack=1e-9).all()
    np.testing.assert_allclose(np.sum(f * d, axis=1), bounded_cone_support(d, MU, R), atol=1e-9)


def test_projection_is_the_nearest_admissible_point(boundary):
    rng = np.random.default_rng(2)
    x = rng.normal(scale=80.0, size=(300, 3))
    p = bounded_cone_project(x, MU, R)
    assert bounded_cone_contains(p, MU, R, slack=1e-9).all()
    inside = bounded_cone_contains(x, MU, R)
    np.testing.assert_array_equal(p[inside], x[inside])
    # Outside K the nearest point is on the boundary: no boundary point is closer.
    outside = ~inside
    distance = np.linalg.norm(x - p, axis=1)[outside]
    squared = (
        np.sum(x[outside] ** 2, 1)[:, None]
        - 2.0 * x[outside] @ boundary.T
        + np.sum(boundary**2, 1)[None, :]
    )
    brute = np.sqrt(np.maximum(squared.min(axis=1), 0.0))
    assert np.all(distance <= brute + 1e-6)
    assert np.all(distance >= brute - 0.5)  # the grid spacing is about 0.3 N
    # Variational inequality: (x - p) . (f - p) <= 0 for every f in K characterises P_K.
    f = boundary[rng.integers(0, len(boundary), 2000)] * rng.random((2000, 1))
    assert (np.einsum("ni,mi->nm", x - p, f) - np.sum((x - p) * p, 1)[:, None]).max() <= 1e-6


def test_projection_order_matters():
    # P_ball(P_cone(x)) is the projection; P_cone(P_ball(x)) falls short of the rim for points
    # far outside the cone.
    x = np.array([300.0, 0.0, 10.0])
    rim = R * np.array([MU, 0.0, 1.0]) / np.sqrt(1.0 + MU**2)
    np.testing.assert_allclose(bounded_cone_project(x, MU, R), rim, atol=1e-12)
    ball_first = x * R / np.linalg.norm(x)
    wrong = bounded_cone_project(ball_first, MU, np.inf)
    assert np.linalg.norm(wrong) < R - 1.0


def test_functions_accept_a_coordinate_axis():
    rng = np.random.default_rng(3)
    x = rng.normal(scale=50.0, size=(7, 3))
    radii = np.linspace(20.0, 70.0, 7)
    np.testing.assert_allclose(
        bounded_cone_project(x.T, MU, radii, axis=0), bounded_cone_project(x, MU, radii).T
    )
    np.testing.assert_allclose(
        bounded_cone_support(x.T, MU, radii, axis=0), bounded_cone_support(x, MU, radii)
    )


def _interior(rng, k, n):
    u = rng.normal(size=(k, n))
    u[0] = np.linalg.norm(u[1:], axis=0) * (1.0 + rng.random(n)) + 1e-3
    return u


def test_nesterov_todd_scaling_identities():
    rng = np.random.default_rng(4)
    s, z, u = _interior(rng, 4, 500), _interior(rng, 4, 500), rng.normal(size=(4, 500))
    W = nt_scaling(s, z)
    np.testing.assert_allclose(W.apply(z), W.apply_inverse(s), atol=1e-12)  # lambda
    np.testing.assert_allclose(W.lam, W.apply(z), atol=1e-12)
    np.testing.assert_allclose(W.apply(W.apply_inverse(u)), u, atol=1e-12)
    np.testing.assert_allclose(
        W.apply_inverse(W.apply_inverse(u)), W.apply_inverse_squared(u), atol=1e-10
    )
    np.testing.assert_allclose(W.apply(W.apply(u)), W.apply_squared(u), atol=1e-10)
    np.testing.assert_allclose(
        jordan_product(W.lam, jordan_inverse_product(W.lam, u)), u, atol=1e-10
    )


def test_max_step_reaches_the_cone_boundary():
    rng = np.random.default_rng(5)
    u, d = _interior(rng, 4, 2000), rng.normal(scale=3.0, size=(4, 2000))
    alpha = max_step(u, d)
    finite = np.isfinite(alpha)
    assert 0.2 < finite.mean() < 1.0
    end = u + np.where(finite, alpha, 0.0) * d
    margin = lambda v: v[0] - np.linalg.norm(v[1:], axis=0)  # noqa: E731
    np.testing.assert_allclose(margin(end)[finite], 0.0, atol=1e-9)
    assert (margin(u + 0.999 * np.where(finite, alpha, 1.0) * d) >= 0).all()
    assert (margin(u + 1e6 * d)[~finite] >= 0).all()


def test_batched_cholesky_with_block_diagonal():
    rng = np.random.default_rng(6)
    A = rng.normal(size=(12, 6, 300))
    P = np.einsum("ikn,jkn->ijn", A, A)  # rank 6, like G^T G
    B = rng.normal(size=(4, 3, 3, 300))
    D = np.einsum("bikn,bjkn->bijn", B, B) + 0.1 * np.eye(3)[None, :, :, None]
    H = P.copy()
    for b in range(4):
        H[3 * b : 3 * b + 3, 3 * b : 3 * b + 3] += D[b]
    L, ok = cholesky(P, D)
    assert ok.all()
    rhs = rng.normal(size=(12, 300))
    x = cholesky_solve(L, rhs)
    np.testing.assert_allclose(np.einsum("ijn,jn->in", H, x), rhs, atol=1e-8)
    _, ok = cholesky(-H)
    assert not ok.any()


@pytest.mark.parametrize("dtype, atol", [(np.float64, 1e-8), (np.float32, 1e-3)])
def test_woodbury_and_block_cholesky_solve_the_newton_system(dtype, atol):
    # (G^T G + blockdiag(D)) x = b with G 6 x 12 and four 3 x 3 blocks, the force-closure Newton
    # system, by the Woodbury identity and by the Cholesky factor of the sum.
    rng = np.random.default_rng(7)
    G = rng.normal(size=(6, 12, 300))
    B = rng.normal(size=(3, 3, 4, 300))
    D = np.einsum("ikbn,jkbn->ijbn", B, B) + 0.1 * np.eye(3)[:, :, None, None]
    H = np.einsum("aim,ajm->ijm", G, G)
    for b in range(4):
        H[3 * b : 3 * b + 3, 3 * b : 3 * b + 3] += D[:, :, b]
    rhs = rng.normal(size=(4, 3, 300))
    woodbury = GramPlusBlocks(G.reshape(6, 4, 3, 300).astype(dtype), D.astype(dtype))
    full = BlockCholesky(np.einsum("aim,ajm->ijm", G, G), D)
    assert woodbury.ok.all() and full.ok.all()
    for x in (woodbury.solve(rhs.astype(dtype)), full.solve(rhs)):
        assert x.shape == (4, 3, 300)
        residual = np.einsum("ijn,jn->in", H, x.reshape(12, 300).astype(float))
        np.testing.assert_allclose(residual, rhs.reshape(12, 300), atol=atol * np.abs(H).max())
    assert woodbury.solve(rhs.astype(dtype)).dtype == dtype
    # An indefinite block is reported per entry, not raised.
    D[2, 2, 1, :5] = -1e3
    with np.errstate(invalid="ignore"):
        assert not GramPlusBlocks(G.reshape(6, 4, 3, 300), D).ok[:5].any()
