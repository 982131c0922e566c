"""VCGS: a conditional VAE of grasp poses on a target region (Lundell et al., IROS 2023).

Constrained Generative Sampling of 6-DoF grasps conditions 6-DOF GraspNet's VAE on a target
region: every point of the object cloud carries a mask bit (1 on the region), and

* the encoder q(z | cloud, mask, grasp) is a PointNet over the points, each with its mask bit
  and the grasp (its translation, its 6-D rotation and the point in the gripper frame, so the
  shared MLP sees where the point lies relative to the gripper), max-pooled, and the pooled
  feature with the grasp's 9 numbers through an MLP to the mean and log-variance of z;
* the decoder p(grasp | cloud, mask, z) is a PointNet over the points, each with its mask bit,
  max-pooled, and the pooled feature with z through an MLP to a translation and a 6-D rotation
  (Zhou et al.'s two columns, made orthonormal by Gram-Schmidt, so every decoded R is a
  rotation). 6-DOF GraspNet concatenates z to every point instead;
  joined after the pool, one cloud pass serves all of an object's samples (and it trained
  faster: benchmarks/RESULTS.md, "VCGS design choices").
  The translation is predicted
  relative to the mean of the masked points: with the all-ones mask that is the cloud mean,
  with a region the region's centre, so that the region conditions where the samples land
  from the first step of training on (the way CGDF starts its chains about the part);
* the loss is the reconstruction's control-point L1 (the L1 distance of the gripper's 8
  bounding-box corners under the decoded and the target pose, mean over the corners, m; 6-DOF
  GraspNet's pose distance) plus ``kl_weight`` times the KL divergence to N(0, I);
* at test time z ~ N(0, I).

Kept from the paper: its grasp evaluator, a PointNet of the same form as the encoder giving one
logit of "a good grasp on the region" per (cloud, mask, grasp); it is trained in the same step
(its own parameters, so the summed loss trains the VAE and it independently) on the draw's
positives against perturbed positives and, in constrained draws, positives off the region.
Sampling decodes ceil(n / keep_fraction) grasps and keeps the n the evaluator scores best; the
negated logit is the "energy" the generated-grasps file stores and the dual-arm pairing ranks.
Dropped: VCGS's PointNet++ set abstraction (a plain PointNet here, the same at every size).
6-DOF GraspNet's evaluator-gradient refinement of the samples is the sampler's option
(``sampler.refine_steps``, off as released here; ``learning.vcgs.sampler.refined``), and
``model.canonical_frame`` reads the cloud and the grasps in the cloud's own frame about z
(``canonical_rotation``; off as released). Lengths enter the networks times
``model.input_scale`` (10 per m). The paper's KL weight 0.01 collapses the posterior on small
data and short runs (z unused: one mean grasp per region), hence 0.001 / 0.003 in the tiny /
small presets (``learning.vcgs.config``).

Frames: the cloud, the grasps and the mask are in the cloud's frame with its mean at the origin
(``learning.vcgs.spec`` centres them, ``learning.vcgs.generate`` undoes it). Units: m.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from learning.vcgs.config import VCGSModelConfig

GRASP_FEATURES = 9  # translation (3) and the 6-D rotation (the first two columns of R)


def gripper_control_points(gripper) -> np.ndarray:
    """(8, 3) control points p_GC: corners of the open gripper's bounding box, metres in G.

    The box bounds the gripper's open collision boxes; corner i under two poses is the same
    point only if the poses agree, so the mean corner distance is a pose distance.
    """
    corners = np.concatenate([box.corners_G() for box in gripper.boxes_open])
    low, high = corners.min(0), corners.max(0)
    signs = np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T
    return low + signs * (high - low)


def rotation_from_6d(r6: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations from (..., 6) two 3-vectors [a, b] by Gram-Schmidt (columns)."""
    a, b = r6[..., :3], r6[..., 3:]
    x = nn.functional.normalize(a, dim=-1)
    y = nn.functional.normalize(b - (x * b).sum(-1, keepdim=True) * x, dim=-1)
    return torch.stack([x, y, torch.cross(x, y, dim=-1)], dim=-1)


def pose_features(X: torch.Tensor) -> torch.Tensor:
    """(..., 9) [translation, first two columns of R] of (..., 4, 4) poses."""
    R = X[..., :3, :3]
    return torch.cat([X[..., :3, 3], R[..., :, 0], R[..., :, 1]], -1)


def poses_from_outputs(translation: torch.Tensor, r6: torch.Tensor) -> torch.Tensor:
    """(..., 4, 4) poses from (..., 3) translations and (..., 6) rotation outputs."""
    X = torch.zeros(*translation.shape[:-1], 4, 4, dtype=translation.dtype, device=r6.device)
    X[..., :3, :3] = rotation_from_6d(r6)
    X[..., :3, 3] = translation
    X[..., 3, 3] = 1
    return X


class PointNet(nn.Module):
    """Shared per-point MLP, max pool over the points, MLP head on [pool, extra].

    (..., P, c_in) per-point inputs and (..., c_extra) per-set inputs -> (..., c_out).
    """

    def __init__(self, c_in: int, c_extra: int, c_out: int, config: VCGSModelConfig):
        super().__init__()
        layers, width = [], c_in
        for w in config.point_widths:
            layers += [nn.Linear(width, w), nn.ReLU()]
            width = w
        self.points = nn.Sequential(*layers)
        self.head = nn.Sequential(
            nn.Linear(width + c_extra, config.head_width),
            nn.ReLU(),
            nn.Linear(config.head_width, config.head_width),
            nn.ReLU(),
            nn.Linear(config.head_width, c_out),
        )

    def pool(self, x: torch.Tensor) -> torch.Tensor:
        """(..., width) the max-pooled point features of (..., P, c_in) inputs."""
        return self.points(x).amax(-2)

    def forward(self, x: torch.Tensor, extra: torch.Tensor) -> torch.Tensor:
        return self.head(torch.cat([self.pool(x), extra], -1))


def masked_mean(cloud: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(B, 3) mean of the masked points of (B, P, 3) clouds under (B, P) masks (0/1)."""
    weight = mask[..., None]
    return (cloud * weight).sum(1) / weight.sum(1).clamp_min(1.0)


def canonical_rotation(cloud: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) R_CW, a rotation about z that turns (B, P, 3) clouds (about their mean, m) into
    their own frame C: x_C along the principal axis of the points' xy spread, pointing where
    their third moment along it is positive.

    Equivariant: a cloud turned about z by R_z has R_CW R_z^T, so the cloud and any pose read in
    C are the same whatever the turn (where the spread has one principal axis and a skew; a
    round or a centrally symmetric object's frame is as ambiguous as its shape).
    """
    xy = cloud[..., :2] - cloud[..., :2].mean(1, keepdim=True)
    sxx, syy = (xy[..., 0] ** 2).mean(1), (xy[..., 1] ** 2).mean(1)
    sxy = (xy[..., 0] * xy[..., 1]).mean(1)
    angle = 0.5 * torch.atan2(2 * sxy, sxx - syy)
    axis = torch.stack([angle.cos(), angle.sin()], -1)
    skew = ((xy * axis[:, None]).sum(-1) ** 3).mean(1)
    axis = torch.where(skew[:, None] < 0, -axis, axis)
    R_CW = torch.zeros(len(cloud), 3, 3, dtype=cloud.dtype, device=cloud.device)
    R_CW[:, 0, :2] = axis
    R_CW[:, 1, 0], R_CW[:, 1, 1] = -axis[:, 1], axis[:, 0]
    R_CW[:, 2, 2] = 1
    return R_CW


def turned_poses(R: torch.Tensor, X: torch.Tensor) -> torch.Tensor:
    """(B, G, 4, 4) poses X turned by (B, 3, 3) rotations R about the origin: [R | 0] X, as
    ``learning.data.transforms.moved_poses`` moves a draw's poses (here batched, in torch)."""
    out = X.clone()
    out[..., :3, :] = R[:, None] @ X[..., :3, :]
    return out


class VCGS(nn.Module):
    """The conditional VAE and its grasp evaluator for one gripper.

    Args:
        config: the sizes.
        control_points_G: (C, 3) the gripper's control points in G, m
            (``gripper_control_points``).
    """

    def __init__(self, config: VCGSModelConfig, control_points_G: np.ndarray | torch.Tensor):
        super().__init__()
        self.config = config
        control = torch.as_tensor(np.asarray(control_points_G), dtype=torch.float32)
        if control.ndim != 2 or control.shape[1] != 3:
            raise ValueError(f"control_points_G has shape {tuple(control.shape)}, expected (C, 3)")
        self.register_buffer("control_points_G", control)
        self.register_buffer("identity_6d", torch.tensor([1.0, 0, 0, 0, 1, 0]))
        # Per point: p (3), mask (1), then the grasp's 9 features and p in G (3), or z.
        self.scale = float(config.input_scale)
        grasp_in = 4 + GRASP_FEATURES + 3
        self.encoder = PointNet(grasp_in, GRASP_FEATURES, 2 * config.latent_dim, config)
        self.decoder = PointNet(4, config.latent_dim, 3 + 6, config)
        self.evaluator = PointNet(grasp_in, GRASP_FEATURES, 1, config)

    def _grasp_inputs(self, cloud, mask, X) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, G, P, 16) per-point and (B, G, 9) per-grasp inputs of (B, G, 4, 4) grasps on
        (B, P, 3) clouds."""
        B, G = X.shape[:2]
        P = cloud.shape[1]
        R, t = X[..., :3, :3], X[..., :3, 3]
        # p_G = R^T (p - t): the point in the gripper's frame, per grasp.
        p_G = (cloud[:, None] - t[:, :, None]) @ R
        points = self._points(cloud, mask)[:, None].expand(B, G, P, 4)
        features = pose_features(X)
        features = torch.cat([self.scale * features[..., :3], features[..., 3:]], -1)
        per_point = features[:, :, None].expand(B, G, P, GRASP_FEATURES)
        return torch.cat([points, per_point, self.scale * p_G], -1), features

    def _points(self, cloud, mask) -> torch.Tensor:
        """(B, P, 4) per-point inputs [input_scale p, mask]."""
        return torch.cat([self.scale * cloud, mask[..., None]], -1)

    def _canonical(self, cloud: torch.Tensor, X: torch.Tensor | None = None):
        """(cloud, X, R_CW): the (B, P, 3) clouds and (B, G, 4, 4) poses as the networks read
        them, turned into ``canonical_rotation``'s frame where ``config.canonical_frame`` (R_CW
        None: as given)."""
        if not self.config.canonical_frame:
            return cloud, X, None
        R_CW = canonical_rotation(cloud)
        return cloud @ R_CW.transpose(1, 2), None if X is None else turned_poses(R_CW, X), R_CW

    def encode(self, cloud, mask, X) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, log-variance), each (B, G, latent), of q(z | cloud, mask, grasp)."""
        cloud, X, _ = self._canonical(cloud, X)
        out = self.encoder(*self._grasp_inputs(cloud, mask, X))
        mean, log_var = out.chunk(2, -1)
        return mean, log_var.clamp(-10.0, 10.0)

    def decode(self, cloud, mask, z) -> torch.Tensor:
        """(B, G, 4, 4) grasps X_OG of (B, G, latent) codes on (B, P, 3) clouds, (B, P) masks."""
        cloud, _, R_CW = self._canonical(cloud)
        pooled = self.decoder.pool(self._points(cloud, mask))[:, None].expand(*z.shape[:2], -1)
        out = self.decoder.head(torch.cat([pooled, z], -1))
        translation = masked_mean(cloud, mask)[:, None] + out[..., :3] / self.scale
        # About the identity at initialisation: Gram-Schmidt of near-zero columns is unstable.
        X = poses_from_outputs(translation, out[..., 3:] + self.identity_6d)
        return X if R_CW is None else turned_poses(R_CW.transpose(1, 2), X)

    def score(self, cloud, mask, X) -> torch.Tensor:
        """(B, G) evaluator logits (high: a good grasp on the masked region)."""
        cloud, X, _ = self._canonical(cloud, X)
        return self.evaluator(*self._grasp_inputs(cloud, mask, X))[..., 0]

    def control_points(self, X: torch.Tensor) -> torch.Tensor:
        """(..., C, 3) the control points under (..., 4, 4) poses, m."""
        p = self.control_points_G.to(X.dtype)
        return p @ X[..., :3, :3].transpose(-1, -2) + X[..., None, :3, 3]


def control_point_l1(model: VCGS, X: torch.Tensor, X_target: torch.Tensor) -> torch.Tensor:
    """|p_pred - p_target|_1 (m) of the control points, averaged over points and grasps.

    6-DOF GraspNet's convention (L1 over x, y, z, mean over the points), under which the
    paper's KL weight 0.01 was chosen.
    """
    error = (model.control_points(X) - model.control_points(X_target)).abs().sum(-1)
    return error.mean()


def kl_divergence(mean: torch.Tensor, log_var: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, exp(log_var)) || N(0, I)), summed over the latent, averaged over grasps."""
    return (-0.5 * (1 + log_var - mean**2 - log_var.exp()).sum(-1)).mean()


def vcgs_losses(model: VCGS, batch: dict, *, kl_weight: float, evaluator_weight: float):
    """(total, reconstruction, KL, evaluator) losses of a batch.

    Args:
        batch: cloud (B, P, 3), mask (B, P), grasps (B, G, 4, 4) targets on the region,
            eps (B, G, latent) the reparametrisation noise, negatives (B, G, 4, 4).
    """
    cloud, mask, X = batch["cloud"], batch["mask"], batch["grasps"]
    mean, log_var = model.encode(cloud, mask, X)
    z = mean + (0.5 * log_var).exp() * batch["eps"]
    reconstruction = control_point_l1(model, model.decode(cloud, mask, z), X)
    kl = kl_divergence(mean, log_var)
    candidates = torch.cat([X, batch["negatives"]], 1)
    labels = torch.cat([torch.ones(X.shape[:2]), torch.zeros(batch["negatives"].shape[:2])], 1)
    logits = model.score(cloud, mask, candidates)
    evaluator = nn.functional.binary_cross_entropy_with_logits(logits, labels.to(logits))
    total = reconstruction + kl_weight * kl + evaluator_weight * evaluator
    return total, reconstruction, kl, evaluator
