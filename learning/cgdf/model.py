"""CGDF: an energy over grasp poses from features of the gripper's query points (thesis 3.4.1.3).

A grasp X_WG moves the gripper's 30 query points p_GQ into the object frame; each point's
feature is the encoder's (tri-plane) feature there, concatenated with the point and a Fourier
embedding of the diffusion time, through the feature net F (weight-normed MLP with one skip) to
7 outputs, channel 0 the signed distance of the point to the object. The 30 x 7 outputs are the
grasp descriptor, and the energy head maps it to one scalar (low energy: a good grasp).

Everything is translation invariant by construction: the model subtracts the cloud mean from the
cloud, the grasps and the SDF points. Units: metres, rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn.utils.parametrizations import weight_norm

from learning.cgdf.config import ModelConfig
from learning.diffusion.schedule import DiffusionConfig, noise_std
from learning.networks.encoders import make_encoder

# Margin around the open gripper's collision boxes, m: docs/design.md's query box
# (x +-0.0875, y +-0.0625, z -0.025..0.15 for the Robotiq 2F-85) is its bounds grown by ~2.5 cm.
QUERY_BOX_MARGIN = 0.025
QUERY_POINTS_SEED = 0


def gripper_query_points(gripper, count: int, *, seed: int = QUERY_POINTS_SEED) -> np.ndarray:
    """(count, 3) points p_GQ uniform in the gripper's query box, metres in G.

    The box is the bounding box of the open gripper's collision boxes (from its SDF file) grown
    by ``QUERY_BOX_MARGIN`` in x, y and below the base; it ends at the fingertips.

    Args:
        gripper: a ``drake_grasp.GripperSpec``.
        count: number of points (CGDF: 30). seed: of the uniform draw (fixed: part of the model).
    """
    corners = np.concatenate([box.corners_G() for box in gripper.boxes_open])
    low, high = corners.min(0), corners.max(0)
    low = low - QUERY_BOX_MARGIN
    high = high + np.array([QUERY_BOX_MARGIN, QUERY_BOX_MARGIN, 0.0])
    return np.random.default_rng(seed).uniform(low, high, size=(count, 3))


class FourierTime(nn.Module):
    """Gaussian Fourier features of t: [sin(2 pi t W), cos(2 pi t W)], W ~ N(0, scale^2)."""

    def __init__(self, dim: int, scale: float):
        super().__init__()
        self.register_buffer("W", torch.randn(dim // 2) * scale)

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        angle = 2 * math.pi * t[..., None] * self.W
        return torch.cat([torch.sin(angle), torch.cos(angle)], -1)


class TimeCoordinate(nn.Module):
    """What the Fourier time embedding reads: t ("t", released) or
    tau = log(std(t) / std(t_min)) / log(std(1) / std(t_min)) in [0, 1] ("log_std").

    Under the released schedule t = 1e-5 and t = 1e-3 differ by 0.06 rad in the released
    embedding's typical phase while the noise std differs tenfold; tau spreads the decades of
    std evenly over [0, 1] (EDM's c_noise = log(sigma) / 4 plays the same role).
    """

    def __init__(self, config: ModelConfig, diffusion: DiffusionConfig):
        super().__init__()
        if config.time_input not in TIME_INPUTS:
            raise ValueError(
                f"model.time_input is {config.time_input!r}; choose from {', '.join(TIME_INPUTS)}"
            )
        self.kind, self.sigma, self.t_min = config.time_input, diffusion.sigma, diffusion.t_min

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        if self.kind == "t":
            return t
        t = t.clamp(min=self.t_min)
        ends = torch.tensor([self.t_min, 1.0], dtype=torch.float64)
        low, high = noise_std(ends, self.sigma).log().tolist()
        return (noise_std(t, self.sigma).log() - low) / (high - low)


TIME_INPUTS = ("t", "log_std")


class QueryCoordinates(nn.Module):
    """What the feature net reads of a query point q (m, about the cloud mean): q itself, and
    with K frequencies also sin and cos of 2^k pi q / half_extent for k < K."""

    def __init__(self, frequencies: int, half_extent: float):
        super().__init__()
        scales = math.pi * 2.0 ** torch.arange(frequencies, dtype=torch.float32) / half_extent
        # Not in the state dict: checkpoints of K = 0 (every one before the field) load as saved.
        self.register_buffer("scales", scales, persistent=False)
        self.width = 3 + 6 * frequencies

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        if not len(self.scales):
            return q
        angle = (q[..., None] * self.scales).flatten(-2)
        return torch.cat([q, torch.sin(angle), torch.cos(angle)], -1)


class FeatureNet(nn.Module):
    """Weight-normed MLP with ReLU, dropout and the input concatenated again before ``skip``.

    Its input is a point's features that do not depend on the diffusion time (the encoder's,
    the coordinates: ``static``, c_static wide) and the time embedding, concatenated in that
    order. Each layer that reads the input splits its weight along the same columns, so a
    point's static part is projected once for all the times it is read at, and the time's once
    per grasp, not once per query point: ``project`` then ``at_time``, or ``forward``.
    """

    def __init__(self, c_static: int, c_time: int, config: ModelConfig):
        super().__init__()
        self.skip = config.feature_skip
        self.c_static = c_static
        width = config.feature_width
        c_in = c_static + c_time
        layers = []
        for i in range(config.feature_layers):
            d_in = c_in if i == 0 else width
            if i == self.skip and i > 0:
                d_in = width + c_in
            layers.append(weight_norm(nn.Linear(d_in, width)))
        self.layers = nn.ModuleList(layers)
        self.out = nn.Linear(width, config.feature_out)
        self.dropout = nn.Dropout(config.dropout)

    def _input_start(self, i: int) -> int | None:
        """The column of layer i's weight where its copy of the input starts (the first
        layer's at 0, the skip layer's after the hidden width), or None: it reads no input."""
        if i == 0:
            return 0
        return self.layers[0].out_features if i == self.skip else None

    def project(self, static: torch.Tensor) -> torch.Tensor:
        """(..., P, L width) the static part's contribution to each of the L layers that read
        the input (the first, and the skip layer), of (..., P, c_static) features."""
        columns = [
            layer.weight[:, start : start + self.c_static]
            for i, layer in enumerate(self.layers)
            if (start := self._input_start(i)) is not None
        ]
        return nn.functional.linear(static, torch.cat(columns))

    def at_time(self, projected: torch.Tensor, time: torch.Tensor) -> torch.Tensor:
        """(..., P, feature_out) outputs of ``project``'s (..., P, L width) at time embeddings
        (..., P or 1, c_time) (one per grasp, broadcast over its points)."""
        parts = iter(projected.split(self.layers[0].out_features, -1))
        h = None
        for i, layer in enumerate(self.layers):
            start = self._input_start(i)
            if start is None:
                h = layer(h)
            else:
                weight = layer.weight
                read = next(parts) + nn.functional.linear(
                    time, weight[:, start + self.c_static :], layer.bias
                )
                h = read if h is None else read + nn.functional.linear(h, weight[:, :start])
            h = self.dropout(torch.relu(h))
        return self.out(h)

    def forward(self, static: torch.Tensor, time: torch.Tensor) -> torch.Tensor:
        """(..., P, feature_out) of (..., P, c_static) features at (..., P or 1, c_time) time
        embeddings."""
        return self.at_time(self.project(static), time)


@dataclass
class Context:
    """An encoded cloud: the encoder's latent and the cloud mean (B, 3) it is relative to."""

    latent: torch.Tensor
    centre: torch.Tensor

    def expand(self, repeats: int) -> Context:
        """The context repeated along the batch (each cloud ``repeats`` times in a row)."""
        return Context(
            self.latent.repeat_interleave(repeats, 0), self.centre.repeat_interleave(repeats, 0)
        )


class CGDF(nn.Module):
    """Constrained Grasp Diffusion Fields for one gripper.

    Args:
        config: the sizes.
        query_points_G: (Q, 3) the gripper's query points in G, metres (``gripper_query_points``).
        diffusion: the noise schedule (read by the "log_std" time input; default: the released).
    """

    def __init__(
        self,
        config: ModelConfig,
        query_points_G: np.ndarray | torch.Tensor,
        diffusion: DiffusionConfig | None = None,
    ):
        super().__init__()
        self.config = config
        query = torch.as_tensor(np.asarray(query_points_G), dtype=torch.float32)
        if query.shape != (config.query_points, 3):
            raise ValueError(
                f"query_points_G has shape {tuple(query.shape)}, expected "
                f"({config.query_points}, 3) as model.query_points says"
            )
        self.register_buffer("query_points_G", query)
        self.encoder = make_encoder(config)
        self.time_coordinate = TimeCoordinate(config, diffusion or DiffusionConfig())
        self.time = FourierTime(config.time_dim, config.time_scale)
        self.coordinates = QueryCoordinates(config.query_frequencies, config.plane_half_extent)
        self.features = FeatureNet(
            self.encoder.channels + self.coordinates.width, config.time_dim, config
        )
        width = config.query_points * config.feature_out
        self.energy_head = nn.Sequential(
            nn.Linear(width, config.energy_width),
            nn.LayerNorm(config.energy_width),
            nn.ReLU(),
            nn.Linear(config.energy_width, 1),
        )

    def encode(self, cloud: torch.Tensor) -> Context:
        """(B, N, 3) clouds in W, metres -> their context."""
        centre = cloud.mean(1)
        return Context(self.encoder.encode(cloud - centre[:, None]), centre)

    def point_static(self, context: Context, p: torch.Tensor) -> torch.Tensor:
        """(B, K, c_static) what the feature net reads of (B, K, 3) points in W that does not
        depend on the time: the encoder's features and the coordinates."""
        q = p - context.centre[:, None]
        z = self.encoder.query(context.latent, q)
        coordinates = self.coordinates(self.encoder.query_coordinates(context.latent, q))
        return torch.cat([z, coordinates], -1)

    def time_features(self, t: torch.Tensor) -> torch.Tensor:
        """(..., time_dim) the time embedding of times t (...)."""
        return self.time(self.time_coordinate(t))

    def point_outputs(self, context: Context, p: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K, feature_out) outputs of the feature net at (B, K, 3) points in W, times (B, K)."""
        return self.features(self.point_static(context, p), self.time_features(t))

    def query_outputs(
        self, context: Context, p_WQ: torch.Tensor, times: list[torch.Tensor]
    ) -> list[torch.Tensor]:
        """(B, G, Q feature_out) descriptors of grasps whose query points are p_WQ (B, G, Q, 3)
        (W, m), one per entry of ``times`` ((B, G) each): the points' static features read and
        projected once for all the times."""
        B, G, Q = p_WQ.shape[:3]
        static = self.point_static(context, p_WQ.reshape(B, G * Q, 3)).reshape(B, G, Q, -1)
        projected = self.features.project(static)
        return [
            self.features.at_time(projected, self.time_features(t)[..., None, :]).reshape(B, G, -1)
            for t in times
        ]

    def descriptor(self, context: Context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, G, Q feature_out) grasp descriptors of (B, G, 4, 4) poses at times (B, G)."""
        p_WQ = X_WG[..., None, :3, :3] @ self.query_points_G[..., None] + X_WG[..., None, :3, 3:]
        return self.query_outputs(context, p_WQ[..., 0], [t])[0]

    def energy(self, context: Context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, G) energies of (B, G, 4, 4) poses X_WG (m, in the cloud's frame) at times (B, G)."""
        return self.energy_head(self.descriptor(context, X_WG, t))[..., 0]

    def sdf(self, context: Context, p: torch.Tensor) -> torch.Tensor:
        """(B, S) predicted signed distance (m, positive outside) at (B, S, 3) points in W."""
        # One time for every point: its embedding is projected once, not once per point.
        time = self.time_features(p.new_zeros(p.shape[0], 1))
        return self.features(self.point_static(context, p), time)[..., 0]
