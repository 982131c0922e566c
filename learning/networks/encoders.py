"""Point cloud encoders: VN-PointNet with local pooling onto tri-planes (CGDF), or a global code.

Vector neurons (Deng et al. 2021) carry per-point features as 3-vectors, shape (B, C, 3, N);
linear maps mix channels only and the nonlinearity acts along a learned direction, so the
features rotate with the cloud. The first layer sees kNN cross features [p_j - p_i, p_i,
p_j x p_i]. Between ResNet blocks each point also gets its cell's pooled feature on the xy, xz
and yz planes (the local pooling of Convolutional Occupancy Networks); the VN pooling keeps, per
channel, the vector of largest norm, so it stays equivariant for rotations that keep the cells.

The last VN features are flattened (3 C scalars), averaged into the cells of the three planes and
refined by one shared 2-D U-Net. A query point's feature is the sum of the three planes' bilinear
samples. In training mode that sample is ``bilinear_sample``, written with plain torch ops,
because the denoising loss differentiates the energy with respect to the query points and then
again with respect to the weights, and ``torch.nn.functional.grid_sample`` has no double
backward. In eval mode (sampling, ranking, evaluation: one derivative at most) it is
``grid_sample`` itself, the same values up to float rounding at about half the cost
(``TriPlaneEncoder.query``).

All coordinates are metres, relative to the cloud mean (the model subtracts it).
"""

from __future__ import annotations

import torch
from torch import nn

PLANES = ((0, 1), (0, 2), (1, 2))  # xy, xz, yz: (width axis, height axis)
_EPS = 1e-6


class VNLinear(nn.Module):
    """Channel mixing of vector features (B, C_in, 3, ...) -> (B, C_out, 3, ...)."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.weight = nn.Parameter(torch.randn(c_out, c_in) / c_in**0.5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.einsum("oc,bc...->bo...", self.weight, x)


class VNLeakyReLU(nn.Module):
    """Leaky ReLU along a learned direction d = U x: the part of x against d is removed.

    ``shared``: one direction for all channels (cheaper where features are many, as on the
    kNN edges).
    """

    def __init__(self, channels: int, slope: float = 0.2, *, shared: bool = False):
        super().__init__()
        self.direction = VNLinear(channels, 1 if shared else channels)
        self.slope = slope

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        d = self.direction(x)
        dot = (x * d).sum(2, keepdim=True)
        norm2 = (d * d).sum(2, keepdim=True)
        # Where x points against d, remove its component along d (scaled by 1 - slope).
        against = (dot < 0).to(x.dtype) * (1 - self.slope)
        return x - against * (dot / (norm2 + _EPS)) * d


class VNLinearLeakyReLU(nn.Module):
    def __init__(self, c_in: int, c_out: int, *, shared: bool = False):
        super().__init__()
        self.linear = VNLinear(c_in, c_out)
        self.act = VNLeakyReLU(c_out, shared=shared)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.linear(x))


class VNResnetBlock(nn.Module):
    """x + fc1(act(fc0(act(x)))) with a linear shortcut where the widths differ."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        self.act0, self.fc0 = VNLeakyReLU(c_in), VNLinear(c_in, c_out)
        self.act1, self.fc1 = VNLeakyReLU(c_out), VNLinear(c_out, c_out)
        self.shortcut = VNLinear(c_in, c_out) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.shortcut(x) + self.fc1(self.act1(self.fc0(self.act0(x))))


def knn_cross_features(p: torch.Tensor, k: int) -> torch.Tensor:
    """(B, N, 3) points -> (B, 3, 3, N, k) VN features [p_j - p_i, p_i, p_j x p_i]."""
    k = min(k, p.shape[1])
    index = torch.cdist(p, p).topk(k, dim=-1, largest=False).indices  # (B, N, k)
    B, N, _ = p.shape
    offset = torch.arange(B, device=p.device)[:, None, None] * N
    neighbours = p.reshape(B * N, 3)[index + offset]  # (B, N, k, 3)
    centre = p[:, :, None].expand_as(neighbours)
    feature = torch.stack(
        [neighbours - centre, centre, torch.cross(neighbours, centre, dim=-1)], 1
    )  # (B, 3, N, k, 3)
    return feature.permute(0, 1, 4, 2, 3)


def plane_cells(p: torch.Tensor, half_extent: float, resolution: int) -> list[torch.Tensor]:
    """Cell index (B, N) of each point on the xy, xz and yz planes (clamped to the window)."""
    uv = normalised_plane_coordinates(p, half_extent)
    out = []
    for plane in uv:
        ij = (plane * resolution).long().clamp(0, resolution - 1)
        out.append(ij[..., 0] + resolution * ij[..., 1])
    return out


def normalised_plane_coordinates(p: torch.Tensor, half_extent: float) -> list[torch.Tensor]:
    """(..., 3) points (m, about the cloud mean) -> three (..., 2) plane coordinates in [0, 1]."""
    u = (p / (2 * half_extent) + 0.5).clamp(0.0, 1.0 - _EPS)
    return [u[..., list(axes)] for axes in PLANES]


def vn_max_pool_cells(x: torch.Tensor, cells: torch.Tensor, num_cells: int) -> torch.Tensor:
    """Per cell and channel, the vector of largest norm, given back to every point of the cell.

    Args:
        x: (B, C, 3, N) vector features. cells: (B, N) cell index of each point.

    Returns:
        (B, C, 3, N).
    """
    B, C, _, N = x.shape
    # (B, C, N) squared norms: the choice, not the value, is non-differentiable.
    norm = (x.detach() ** 2).sum(2)
    index = cells[:, None].expand(B, C, N)
    best = torch.full((B, C, num_cells), -1.0, dtype=norm.dtype, device=x.device)
    best = best.scatter_reduce(2, index, norm, "amax")
    is_best = norm >= torch.gather(best, 2, index)
    point = torch.arange(N, device=x.device).expand(B, C, N)
    winner = torch.full((B, C, num_cells), -1, dtype=torch.long, device=x.device)
    winner = winner.scatter_reduce(2, index, torch.where(is_best, point, -1), "amax")
    chosen = torch.gather(winner, 2, index)  # (B, C, N): the winning point of each point's cell
    return torch.gather(x, 3, chosen[:, :, None].expand(B, C, 3, N))


class UNet2d(nn.Module):
    """A small 2-D U-Net (conv-ReLU pairs, max pooling, transposed convolutions, skips)."""

    def __init__(self, channels: int, *, depth: int, filters: int):
        super().__init__()

        def block(c_in, c_out):
            return nn.Sequential(
                nn.Conv2d(c_in, c_out, 3, padding=1),
                nn.ReLU(),
                nn.Conv2d(c_out, c_out, 3, padding=1),
                nn.ReLU(),
            )

        widths = [filters * 2**i for i in range(depth)]
        self.down = nn.ModuleList()
        c_in = channels
        for w in widths:
            self.down.append(block(c_in, w))
            c_in = w
        self.up = nn.ModuleList()
        self.merge = nn.ModuleList()
        for w in reversed(widths[:-1]):
            self.up.append(nn.ConvTranspose2d(c_in, w, 2, stride=2))
            self.merge.append(block(2 * w, w))
            c_in = w
        self.out = nn.Conv2d(c_in, channels, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, block in enumerate(self.down):
            x = block(x)
            if i < len(self.down) - 1:
                skips.append(x)
                x = nn.functional.max_pool2d(x, 2)
        for up, merge in zip(self.up, self.merge, strict=True):
            x = merge(torch.cat([up(x), skips.pop()], 1))
        return self.out(x)


def bilinear_sample(planes: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """Bilinear interpolation of (B, C, H, W) planes at (B, Q, 2) points uv in [0, 1].

    u runs along W, v along H; u = 0 and 1 are the centres of the first and last cells, and
    points outside are clamped to the border: ``grid_sample(planes, 2 uv - 1,
    align_corners=True, padding_mode="border")``. Twice differentiable in planes and uv.

    Returns:
        (B, C, Q).
    """
    B, C, H, W = planes.shape
    x = (uv[..., 0] * (W - 1)).clamp(0, W - 1)
    y = (uv[..., 1] * (H - 1)).clamp(0, H - 1)
    x0 = x.detach().floor().clamp(max=W - 2).long()
    y0 = y.detach().floor().clamp(max=H - 2).long()
    wx, wy = (x - x0)[:, None], (y - y0)[:, None]
    flat = planes.flatten(2)

    def at(i, j):
        return torch.gather(flat, 2, (j * W + i)[:, None].expand(B, C, -1))

    return (
        (1 - wx) * (1 - wy) * at(x0, y0)
        + wx * (1 - wy) * at(x0 + 1, y0)
        + (1 - wx) * wy * at(x0, y0 + 1)
        + wx * wy * at(x0 + 1, y0 + 1)
    )


def grid_lookup(planes: torch.Tensor, uv: torch.Tensor) -> torch.Tensor:
    """``bilinear_sample``'s (B, C, Q) by ``torch.nn.functional.grid_sample``: once
    differentiable only, in planes and uv."""
    grid = (2 * uv - 1)[:, :, None]  # (B, Q, 1, 2): x along W, y along H
    sampled = nn.functional.grid_sample(
        planes, grid, mode="bilinear", padding_mode="border", align_corners=True
    )
    return sampled[..., 0]


class VNPointNet(nn.Module):
    """The VN-PointNet trunk: cross features, VN ResNet blocks with optional pooling between.

    Args:
        c_dim: output vector channels. hidden: hidden vector channels. blocks: ResNet blocks.
        knn: neighbours of the cross features.
        pool: "local" (cells of the three planes, needs ``half_extent`` and ``resolution``),
            "global" (over the whole cloud) or "none".
    """

    def __init__(
        self,
        *,
        c_dim: int,
        hidden: int,
        blocks: int,
        knn: int,
        pool: str,
        half_extent: float = 0.8,
        resolution: int = 32,
    ):
        super().__init__()
        if pool not in ("local", "global", "none"):
            raise ValueError(f"pool must be 'local', 'global' or 'none', got {pool!r}")
        self.knn, self.pool = knn, pool
        self.half_extent, self.resolution = half_extent, resolution
        # On the N x k edges: ``hidden`` channels with one shared direction keep it affordable.
        self.conv_pos = VNLinearLeakyReLU(3, hidden, shared=True)
        self.fc_pos = VNLinear(hidden, 2 * hidden)
        self.blocks = nn.ModuleList(VNResnetBlock(2 * hidden, hidden) for _ in range(blocks))
        self.fc_c = VNLinear(hidden, c_dim)

    def _pooled(self, net: torch.Tensor, cells: list[torch.Tensor] | None) -> torch.Tensor:
        if self.pool == "global":
            return vn_max_pool_cells(net, torch.zeros_like(net[:, 0, 0], dtype=torch.long), 1)
        return sum(vn_max_pool_cells(net, c, self.resolution**2) for c in cells)

    def forward(self, p: torch.Tensor) -> torch.Tensor:
        """(B, N, 3) points about their mean -> (B, c_dim, 3, N) vector features."""
        net = self.conv_pos(knn_cross_features(p, self.knn)).mean(-1)
        net = self.fc_pos(net)
        cells = plane_cells(p, self.half_extent, self.resolution) if self.pool == "local" else None
        for i, block in enumerate(self.blocks):
            if i > 0:
                pooled = self._pooled(net, cells) if self.pool != "none" else net
                net = torch.cat([net, pooled], 1)
            net = block(net)
        return self.fc_c(net)


def _trunk(config, **pooling) -> VNPointNet:
    """The VN-PointNet of a ``ModelConfig`` with the given pooling keywords."""
    return VNPointNet(
        c_dim=config.c_dim,
        hidden=config.hidden,
        blocks=config.blocks,
        knn=config.knn,
        **pooling,
    )


class TriPlaneEncoder(nn.Module):
    """CGDF's encoder: VN-PointNet local pool, features on xy/xz/yz planes, shared U-Net.

    ``encode`` gives the planes (B, 3, C, R, R) with C = 3 c_dim; ``query`` the (B, Q, C)
    features at (B, Q, 3) points.
    """

    def __init__(self, config):
        super().__init__()
        self.half_extent = config.plane_half_extent
        self.resolution = config.plane_resolution
        self.channels = 3 * config.c_dim
        self.trunk = _trunk(
            config,
            pool="local",
            half_extent=config.plane_half_extent,
            resolution=config.plane_resolution,
        )
        self.unet = UNet2d(self.channels, depth=config.unet_depth, filters=config.unet_filters)

    def encode(self, p: torch.Tensor) -> torch.Tensor:
        features = self.trunk(p).flatten(1, 2)  # (B, 3 c_dim, N)
        B, C, _ = features.shape
        R = self.resolution
        planes = []
        for cells in plane_cells(p, self.half_extent, R):
            index = cells[:, None].expand(B, C, -1)
            total = features.new_zeros(B, C, R * R).scatter_add(2, index, features)
            count = features.new_zeros(B, 1, R * R).scatter_add(
                2, cells[:, None], torch.ones_like(features[:, :1])
            )
            planes.append(total / count.clamp_min(1.0))
        stacked = torch.stack(planes, 1).view(B * 3, C, R, R)
        return self.unet(stacked).view(B, 3, C, R, R)

    def query(self, planes: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, Q, C) features of (B, 3, C, R, R) planes at (B, Q, 3) points (m, about the mean).

        Training mode samples with ``bilinear_sample`` (twice differentiable, for the denoising
        loss); eval mode with ``grid_lookup``, which a Langevin step differentiates once, the
        features equal to float rounding: 64 checked DAGDiff pairs in 0.80-0.86x the time end to
        end (``benchmarks/bench_generation.py --checked``, ``benchmarks/RESULTS.md``).
        """
        lookup = bilinear_sample if self.training else grid_lookup
        out = 0
        for i, uv in enumerate(normalised_plane_coordinates(q, self.half_extent)):
            out = out + lookup(planes[:, i], uv)
        return out.transpose(1, 2)

    def query_coordinates(self, planes: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, Q, 3) the query points as the feature net reads them: q itself."""
        return q


class GlobalEncoder(nn.Module):
    """SE(3)-DiF style: VN-PointNet with global pooling, one code per cloud (the w/o-conv model).

    ``encode`` gives (B, 3 c_dim); ``query`` repeats it for every query point.
    """

    def __init__(self, config):
        super().__init__()
        self.channels = 3 * config.c_dim
        self.trunk = _trunk(config, pool="global")

    def encode(self, p: torch.Tensor) -> torch.Tensor:
        return self.trunk(p).mean(-1).flatten(1)

    def query(self, code: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        return code[:, None].expand(-1, q.shape[1], -1)

    def query_coordinates(self, code: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, Q, 3) the query points as the feature net reads them: q itself."""
        return q


class CodeFrameEncoder(GlobalEncoder):
    """``GlobalEncoder`` read in a frame of its own code: rotation-invariant features.

    The code's c_dim vectors V (B, c_dim, 3) rotate with the cloud. Two learned channel
    mixtures of them, orthonormalised (Gram-Schmidt, the third the cross product of the first
    two), give a rotation R_FW (B, 3, 3) that turns with the cloud too; the feature net reads
    the code as V R_FW^T and each query point as R_FW q (m, about the cloud mean), both
    unchanged when the cloud and the points rotate together. The released decoder
    (``GlobalEncoder``) concatenates the equivariant code with q in W, so under the training's
    rotations about z the feature net must learn the rotation itself, and on the fit gate's
    objects SE(3)-DiF did not fit. Measured, it fits worse still (row ``se3dif_code_frame`` of
    ``analysis/recipe_ablations/README.md``: 5.8-9.3 % against 49-53 % closing-and-clear
    singles); it stays an option, off.

    ``encode`` gives (B, 3 c_dim + 9): the code in its frame, then R_FW's rows.
    """

    def __init__(self, config):
        super().__init__(config)
        self.frame = VNLinear(config.c_dim, 2)

    def encode(self, p: torch.Tensor) -> torch.Tensor:
        vectors = self.trunk(p).mean(-1)  # (B, c_dim, 3)
        a, b = self.frame(vectors).unbind(1)
        e1 = a / (a.norm(dim=-1, keepdim=True) + _EPS)
        b = b - (b * e1).sum(-1, keepdim=True) * e1
        e2 = b / (b.norm(dim=-1, keepdim=True) + _EPS)
        R_FW = torch.stack([e1, e2, torch.linalg.cross(e1, e2)], 1)
        code_F = vectors @ R_FW.transpose(1, 2)
        return torch.cat([code_F.flatten(1), R_FW.flatten(1)], 1)

    def query(self, code: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        return super().query(code[:, : self.channels], q)

    def query_coordinates(self, code: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
        """(B, Q, 3) the query points in the code's frame, R_FW q."""
        R_FW = code[:, self.channels :].reshape(-1, 3, 3)
        return q @ R_FW.transpose(1, 2)


def make_encoder(config) -> nn.Module:
    """The encoder a ``ModelConfig`` names ("local" or "global")."""
    if config.encoder == "local":
        return TriPlaneEncoder(config)
    if config.encoder == "global":
        return CodeFrameEncoder(config) if config.code_frame else GlobalEncoder(config)
    raise ValueError(f"model.encoder must be 'local' or 'global', got {config.encoder!r}")
