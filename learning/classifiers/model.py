"""Stability classifiers of dual-arm pairs: Dual-PointNetGPD and the CGDF-Classifier (thesis 4.4).

Both map an object cloud and K candidate pairs to K logits (``forward(cloud, pairs)``: cloud
(B, P, 3) and pairs X_OG (B, K, 2, 4, 4), metres, in the cloud's frame O); the probability that
a pair is stable is ``sigmoid(logit)`` (``probability``). They are trained with BCE on either
label source (``learning.classifiers.spec``).

* ``DualPointNetGPD`` (Liang et al., PointNetGPD, ICRA 2019, made dual-arm as in the thesis):
  per gripper, the ``region_points`` cloud points nearest to its closing region (distance 0
  inside it), expressed in the gripper frame G, together with points sampled on the gripper's
  open collision boxes, each point with a label channel (0 object, 1 gripper); a PointNet++
  encoder (two set abstractions and a group-all layer, plain torch: farthest point sampling,
  ball query, shared MLP, max) shared by both grippers; the two features concatenated into an
  MLP head. Each view is local to its gripper, so the head also gets, per gripper, the cloud
  mean and the other gripper's origin in its frame (``PointNetGPDConfig.pair_context``; on a
  uniform bar every pair's local views are alike, and only the pair's spread tells them apart).
* ``CGDFClassifier``: an MLP head on the pair's CGDF descriptor (each gripper's 30 query points
  x 7 feature-net outputs, 420 values per pair) of a trained CGDF whose weights stay frozen;
  the descriptor is standardised per value with statistics of the first training batch.
"""

from __future__ import annotations

import numpy as np
import torch
import trimesh
from torch import nn

from learning.classifiers.config import CGDFHeadConfig, PointNetGPDConfig, SetAbstractionConfig
from learning.networks.heads import mlp_head

# Values of ``DualPointNetGPD.pair_context`` per gripper.
PAIR_CONTEXT = 6


def gripper_surface_points(gripper, count: int, *, seed: int = 0) -> np.ndarray:
    """(count, 3) points uniform (by area) on the surfaces of a gripper's open collision boxes,
    metres in G.

    Args:
        gripper: a ``drake_grasp.GripperSpec`` (its ``boxes_open``).
        count: number of points. seed: of the draw (fixed: part of the model).
    """
    boxes = [
        trimesh.creation.box(extents=box.size, transform=box.X_GB) for box in gripper.boxes_open
    ]
    mesh = trimesh.util.concatenate(boxes)
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=np.random.default_rng(seed))
    return np.asarray(points, float)


def farthest_points_from_first(points: torch.Tensor, count: int) -> torch.Tensor:
    """(B, count) indices of farthest-point samples of (B, N, 3) points, starting at index 0
    (deterministic, so a resumed run computes what an uninterrupted one would)."""
    B, N, _ = points.shape
    chosen = torch.zeros(B, count, dtype=torch.long, device=points.device)
    distance = torch.full((B, N), float("inf"), device=points.device)
    latest = torch.zeros(B, dtype=torch.long, device=points.device)
    rows = torch.arange(B, device=points.device)
    for i in range(count):
        chosen[:, i] = latest
        step = ((points - points[rows, latest][:, None]) ** 2).sum(-1)
        distance = torch.minimum(distance, step)
        latest = distance.argmax(1)
    return chosen


def ball_query(points: torch.Tensor, centres: torch.Tensor, radius: float, count: int):
    """(B, S, count) indices of the first ``count`` points (by index) within ``radius`` of each
    centre; groups with fewer repeat their first member (the centre itself is always in it).

    Args:
        points: (B, N, 3). centres: (B, S, 3), each one of the points. radius: m.
    """
    N = points.shape[1]
    inside = torch.cdist(centres, points) <= radius  # (B, S, N)
    index = torch.arange(N, device=points.device).expand_as(inside)
    masked = torch.where(inside, index, torch.full_like(index, N))
    # The smallest indices (N marks "outside"); topk is about twice as fast as a full sort.
    ordered = torch.topk(masked, min(count, N), dim=-1, largest=False, sorted=True).values
    if ordered.shape[-1] < count:  # fewer points than the group size
        pad = ordered[..., :1].expand(*ordered.shape[:-1], count - ordered.shape[-1])
        ordered = torch.cat([ordered, pad], -1)
    return torch.where(ordered == N, ordered[..., :1], ordered)


def gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """values (B, N, C) at index (B, ...) -> (B, ..., C)."""
    B = values.shape[0]
    flat = index.reshape(B, -1)
    picked = torch.gather(values, 1, flat[..., None].expand(-1, -1, values.shape[-1]))
    return picked.reshape(*index.shape, values.shape[-1])


def shared_mlp(c_in: int, widths: list[int]) -> nn.Sequential:
    """Per-point Linear, ReLU layers. No normalisation: PointNet++'s BatchNorm would make a
    candidate's score depend on the other candidates of its batch, and a per-point LayerNorm
    of a few coordinates would forget their scale (points at r and 2 r along one direction)."""
    layers: list[nn.Module] = []
    for width in widths:
        layers += [nn.Linear(c_in, width), nn.ReLU()]
        c_in = width
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """PointNet++'s set abstraction (single scale); ``config`` None: the group-all layer.

    ``scale``: the points' unit per metre (the radius is given in metres).
    """

    def __init__(
        self,
        c_in: int,
        widths: list[int],
        config: SetAbstractionConfig | None,
        *,
        scale: float = 1.0,
    ):
        super().__init__()
        self.config = config
        self.radius = None if config is None else config.radius * scale
        self.mlp = shared_mlp(c_in + 3, widths)
        self.channels = widths[-1]

    def forward(self, xyz: torch.Tensor, features: torch.Tensor):
        """(B, N, 3) points and (B, N, C) features -> (B, S, 3) centres, (B, S, C')."""
        if self.config is None:
            grouped = torch.cat([xyz, features], -1)[:, None]  # (B, 1, N, 3 + C)
            return xyz.mean(1, keepdim=True), self.mlp(grouped).max(2).values
        centres = gather(xyz, farthest_points_from_first(xyz, self.config.centres))
        group = ball_query(xyz, centres, self.radius, self.config.neighbours)
        local = gather(xyz, group) - centres[:, :, None]
        grouped = torch.cat([local, gather(features, group)], -1)
        return centres, self.mlp(grouped).max(2).values


def closing_region_distance(p_GP: torch.Tensor, centre_G, size) -> torch.Tensor:
    """(...,) distance (m) of points in G to the closing region box (0 inside)."""
    centre = torch.as_tensor(centre_G, dtype=p_GP.dtype, device=p_GP.device)
    half = 0.5 * torch.as_tensor(size, dtype=p_GP.dtype, device=p_GP.device)
    return torch.clamp((p_GP - centre).abs() - half, min=0.0).norm(dim=-1)


def pose_inverse_apply(X_OG: torch.Tensor, p_O: torch.Tensor) -> torch.Tensor:
    """p_G = X_OG^-1 p_O for (..., 4, 4) poses and (..., N, 3) points."""
    R, t = X_OG[..., :3, :3], X_OG[..., :3, 3]
    return (p_O - t[..., None, :]) @ R


class DualPointNetGPD(nn.Module):
    """Dual-PointNetGPD (see the module docstring).

    Args:
        config: the sizes.
        grippers: the (left, right) ``drake_grasp.GripperSpec`` of the pairs.
    """

    def __init__(self, config: PointNetGPDConfig, grippers):
        super().__init__()
        self.config = config
        points = [
            gripper_surface_points(g, config.gripper_points, seed=config.gripper_points_seed)
            for g in grippers
        ]
        self.register_buffer(
            "gripper_points_G", torch.as_tensor(np.stack(points), dtype=torch.float32)
        )
        self.register_buffer(
            "region_centre_G",
            torch.as_tensor(
                np.stack([g.closing_region_center_G for g in grippers]), dtype=torch.float32
            ),
        )
        self.register_buffer(
            "region_size",
            torch.as_tensor(
                np.stack([g.closing_region_size for g in grippers]), dtype=torch.float32
            ),
        )
        scale = config.coordinate_scale
        self.sa1 = SetAbstraction(1, config.sa1.widths, config.sa1, scale=scale)
        self.sa2 = SetAbstraction(self.sa1.channels, config.sa2.widths, config.sa2, scale=scale)
        self.group_all = SetAbstraction(self.sa2.channels, config.global_widths, None)
        layers: list[nn.Module] = []
        context = PAIR_CONTEXT if config.pair_context else 0
        c_in = 2 * (self.group_all.channels + context)
        for width in config.head_widths:
            layers += [nn.Linear(c_in, width), nn.ReLU()]
            c_in = width
        layers.append(nn.Linear(c_in, 1))
        self.head = nn.Sequential(*layers)

    def gripper_input(self, cloud: torch.Tensor, X_OG: torch.Tensor, arm: int) -> torch.Tensor:
        """(B K, R + M, 4) points in G with their label channel, for arm ``arm``'s poses
        (B, K, 4, 4): the ``region_points`` nearest to the closing region, then the gripper's."""
        B, K = X_OG.shape[:2]
        p_G = pose_inverse_apply(X_OG, cloud[:, None])  # (B, K, P, 3)
        distance = closing_region_distance(p_G, self.region_centre_G[arm], self.region_size[arm])
        # A stable sort: ties (points inside the region, distance 0) keep the smaller index.
        nearest = torch.sort(distance, dim=-1, stable=True).indices[
            ..., : self.config.region_points
        ]
        region = torch.gather(p_G, 2, nearest[..., None].expand(-1, -1, -1, 3))
        region = region.reshape(B * K, -1, 3)
        gripper = self.gripper_points_G[arm].expand(B * K, -1, -1)
        xyz = torch.cat([region, gripper], 1)
        label = torch.cat(
            [
                region.new_zeros(B * K, region.shape[1], 1),
                gripper.new_ones(B * K, gripper.shape[1], 1),
            ],
            1,
        )
        return torch.cat([xyz, label], -1)

    def encode(self, points: torch.Tensor) -> torch.Tensor:
        """(N, M, 4) points with label -> (N, C) features."""
        xyz, features = self.config.coordinate_scale * points[..., :3], points[..., 3:]
        xyz, features = self.sa1(xyz, features)
        xyz, features = self.sa2(xyz, features)
        return self.group_all(xyz, features)[1][:, 0]

    def forward(self, cloud: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, K) logits of (B, K, 2, 4, 4) pairs X_OG on (B, P, 3) clouds (m, frame O)."""
        B, K = pairs.shape[:2]
        features = []
        for arm in (0, 1):
            local = self.encode(self.gripper_input(cloud, pairs[:, :, arm], arm))
            features.append(local.reshape(B, K, -1))
            if self.config.pair_context:
                features.append(self.pair_context(cloud, pairs, arm))
        return self.head(torch.cat(features, -1))[..., 0]

    def pair_context(self, cloud: torch.Tensor, pairs: torch.Tensor, arm: int) -> torch.Tensor:
        """(B, K, 6) where the cloud mean and the other gripper's origin are in arm ``arm``'s
        frame G (scaled like the points): what the local views lack to judge a pair."""
        X = pairs[:, :, arm]
        centre = pose_inverse_apply(X, cloud.mean(1)[:, None, None].expand(-1, X.shape[1], 1, 3))
        other = pose_inverse_apply(X, pairs[:, :, 1 - arm, None, :3, 3])
        return self.config.coordinate_scale * torch.cat([centre[:, :, 0], other[:, :, 0]], -1)

    def probability(self, cloud: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, K) sigmoid of the logits: the predicted probability that a pair is stable."""
        return torch.sigmoid(self(cloud, pairs))


class CGDFClassifier(nn.Module):
    """A classification head on the CGDF descriptor of a pair; the backbone stays frozen.

    Args:
        config: the head's sizes and the descriptor time.
        backbone: a ``learning.cgdf.model.CGDF`` (its weights are loaded by the trainer's
            ``prepare_model`` or with the classifier's own state).
    """

    def __init__(self, config: CGDFHeadConfig, backbone: nn.Module):
        super().__init__()
        self.config = config
        self.backbone = backbone
        self.backbone.requires_grad_(False)
        width = 2 * backbone.config.query_points * backbone.config.feature_out
        self.head = mlp_head(width, list(config.widths))
        # Per-value shift and scale of the descriptor, set from the first training batch
        # (data-dependent initialisation, kept in the state): the descriptor's values vary
        # across pairs by a fraction of their common offset, which a bias-free first layer
        # followed by LayerNorm would otherwise take many steps to remove.
        self.register_buffer("descriptor_mean", torch.zeros(width))
        self.register_buffer("descriptor_scale", torch.ones(width))
        self.register_buffer("descriptor_set", torch.zeros((), dtype=torch.bool))

    def train(self, mode: bool = True):
        # The backbone's dropout stays off: its descriptor is a fixed function of the pair.
        super().train(mode)
        self.backbone.eval()
        return self

    def descriptor(self, cloud: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, K, 2 Q C) descriptors of (B, K, 2, 4, 4) pairs on (B, P, 3) clouds."""
        B, K = pairs.shape[:2]
        with torch.no_grad():
            context = self.backbone.encode(cloud)
            poses = pairs.reshape(B, 2 * K, 4, 4)
            t = torch.full((B, 2 * K), self.config.descriptor_time, device=cloud.device)
            return self.backbone.descriptor(context, poses, t).reshape(B, K, -1)

    def forward(self, cloud: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, K) logits of (B, K, 2, 4, 4) pairs X_OG on (B, P, 3) clouds (m, frame O)."""
        descriptor = self.descriptor(cloud, pairs)
        if self.training and not bool(self.descriptor_set):
            flat = descriptor.reshape(-1, descriptor.shape[-1])
            self.descriptor_mean.copy_(flat.mean(0))
            self.descriptor_scale.copy_(flat.std(0).clamp(min=1e-4) if len(flat) > 1 else 1.0)
            self.descriptor_set.fill_(True)
        return self.head((descriptor - self.descriptor_mean) / self.descriptor_scale)[..., 0]

    def probability(self, cloud: torch.Tensor, pairs: torch.Tensor) -> torch.Tensor:
        """(B, K) sigmoid of the logits: the predicted probability that a pair is stable."""
        return torch.sigmoid(self(cloud, pairs))
