"""SO(3) and SE(3) tools in torch: exp/log, the diffusion coordinates [t, w], uniform rotations.

The learners diffuse a grasp X_WG in the coordinates x = [p_WG, w] (translation and the
axis-angle vector of R_WG, 6-d), not in the SE(3) twist: this is what the released CGDF,
DAGDiff and SE(3)-DiF code do, and the training target and the sampler's update both use it. A
pair is the 12-d [p_WG_left, w_left, p_WG_right, w_right] with one noise level for both.

exp and log switch to Taylor series where the closed forms divide by a vanishing sine (angle
near 0 for both, angle near pi for log), so that values and first and second derivatives stay
finite and accurate everywhere; the denoising loss differentiates exp twice.
"""

from __future__ import annotations

import math

import torch

# Below this angle (rad) the closed forms lose digits; the series are exact to float64 there.
_SMALL_ANGLE = 1e-3
# Within this of pi, log reads the axis from R + R^T instead of the vanishing skew part.
_NEAR_PI = 1e-2


def hat(w: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) skew-symmetric matrices [w]x of (..., 3) vectors."""
    zero = torch.zeros_like(w[..., 0])
    wx, wy, wz = w[..., 0], w[..., 1], w[..., 2]
    return torch.stack(
        [
            torch.stack([zero, -wz, wy], -1),
            torch.stack([wz, zero, -wx], -1),
            torch.stack([-wy, wx, zero], -1),
        ],
        -2,
    )


def so3_exp(w: torch.Tensor) -> torch.Tensor:
    """Rodrigues' formula: (..., 3) axis-angle vectors (rad) -> (..., 3, 3) rotations.

    Twice differentiable everywhere (a series below 1e-3 rad avoids 0/0 in sin(a)/a).
    """
    theta2 = (w * w).sum(-1)
    small = theta2 < _SMALL_ANGLE**2
    # The safe angle keeps the unused branch of torch.where finite (NaN gradients otherwise).
    theta2_safe = torch.where(small, torch.ones_like(theta2), theta2)
    theta = theta2_safe.sqrt()
    a = torch.where(small, 1 - theta2 / 6 + theta2**2 / 120, torch.sin(theta) / theta)
    b = torch.where(
        small, 0.5 - theta2 / 24 + theta2**2 / 720, (1 - torch.cos(theta)) / theta2_safe
    )
    K = hat(w)
    eye = torch.eye(3, dtype=w.dtype, device=w.device).expand(K.shape)
    return eye + a[..., None, None] * K + b[..., None, None] * (K @ K)


def so3_log(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations -> (..., 3) axis-angle vectors with angle in [0, pi] (rad).

    Three branches: the series near 0, the closed form theta / (2 sin theta) (R - R^T)^v in
    between, and near pi the axis from the largest column of (R + I) / 2 = cos-weighted
    outer product, with its sign taken from the skew part. Differentiable away from pi (the
    log itself is not smooth at pi, where the axis sign flips).
    """
    trace = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    cos = ((trace - 1) / 2).clamp(-1.0, 1.0)
    vee = torch.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]],
        -1,
    )
    # sin from the skew part is accurate near 0 and pi where acos(cos) is not.
    sin = 0.5 * vee.norm(dim=-1)
    theta = torch.atan2(sin, cos)
    small = theta < _SMALL_ANGLE
    near_pi = theta > math.pi - _NEAR_PI
    theta_safe = torch.where(small | near_pi, torch.ones_like(theta), theta)
    scale = torch.where(
        small, 0.5 + theta**2 / 12 + 7 * theta**4 / 720, theta_safe / (2 * torch.sin(theta_safe))
    )
    w = scale[..., None] * vee
    if bool(near_pi.any()):
        w = torch.where(near_pi[..., None], _log_near_pi(R, theta, vee), w)
    return w


def _log_near_pi(R: torch.Tensor, theta: torch.Tensor, vee: torch.Tensor) -> torch.Tensor:
    """Axis-angle for angles near pi: R + R^T = 2 cos I + 2 (1 - cos) u u^T gives u up to sign."""
    eye = torch.eye(3, dtype=R.dtype, device=R.device)
    cos = torch.cos(theta)[..., None, None]
    uu = (0.5 * (R + R.transpose(-1, -2)) - cos * eye) / (1 - cos)
    diagonal = torch.diagonal(uu, dim1=-2, dim2=-1)
    k = diagonal.argmax(-1)
    column = torch.gather(uu, -1, k[..., None, None].expand(*uu.shape[:-1], 1))[..., 0]
    u = column / column.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    # The skew part 2 sin(theta) u fixes the sign while sin(theta) is not yet zero.
    sign = torch.where((u * vee).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(R.dtype)
    return sign * u * theta[..., None]


def poses_to_coordinates(X: torch.Tensor, translation_scale: float = 1.0) -> torch.Tensor:
    """(..., 4, 4) poses -> (..., 6) diffusion coordinates [k p, w] (k = translation_scale / m,
    p in m, w in rad)."""
    return torch.cat([translation_scale * X[..., :3, 3], so3_log(X[..., :3, :3])], -1)


def coordinates_to_poses(x: torch.Tensor, translation_scale: float = 1.0) -> torch.Tensor:
    """(..., 6) [k p, w] -> (..., 4, 4) poses (p in m); twice differentiable in x."""
    R = so3_exp(x[..., 3:6])
    top = torch.cat([R, x[..., :3, None] / translation_scale], -1)
    bottom = torch.zeros(*x.shape[:-1], 1, 4, dtype=x.dtype, device=x.device)
    bottom[..., 0, 3] = 1
    return torch.cat([top, bottom], -2)


def pairs_to_coordinates(X: torch.Tensor) -> torch.Tensor:
    """(..., 2, 4, 4) pairs (left, right) -> (..., 12) [p_l, w_l, p_r, w_r]."""
    return poses_to_coordinates(X).flatten(-2)


def coordinates_to_pairs(x: torch.Tensor) -> torch.Tensor:
    """(..., 12) [p_l, w_l, p_r, w_r] -> (..., 2, 4, 4) pairs."""
    return coordinates_to_poses(x.unflatten(-1, (2, 6)))


def random_rotations(
    n: int, *, generator: torch.Generator | None = None, dtype=torch.float32
) -> torch.Tensor:
    """(n, 3, 3) rotations uniform on SO(3) (Haar), from normalised Gaussian quaternions."""
    q = torch.randn(n, 4, generator=generator, dtype=torch.float64)
    q = q / q.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    R = torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        -1,
    ).reshape(n, 3, 3)
    return R.to(dtype)


def nearest_rotation(M: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) the rotations nearest to M in Frobenius norm (SVD; removes float drift)."""
    U, _, Vh = torch.linalg.svd(M)
    d = torch.det(U @ Vh)
    D = torch.ones_like(U[..., 0])
    D[..., 2] = d
    return U @ (D[..., None] * Vh)
