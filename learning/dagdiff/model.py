"""DAGDiff: one energy over dual-arm grasp pairs, with force-closure and collision heads (ch. 5).

The model is CGDF's (``learning.cgdf.model``: the encoder, the time-conditioned feature net, the SDF
channel) with three heads on its query-point descriptors:

* pair energy E(X_left, X_right, t): both grasps' descriptors (2 x 30 x 7 = 420 released)
  through a bias-free Linear + LayerNorm + ELU MLP (420 -> 512 -> 256 -> 128 -> 64 -> 1); with
  ``model.pair_energy`` "sum" plus each grasp's own term by a shared single-grasp head;
* force closure: a classifier of nearly clean pairs (``ForceClosureHead``): the descriptor read
  at a low noise level (t <= ``FC_MAX_T``) beside explicit geometric features of the pair and the
  cloud (``pair_features``), each input standardised by statistics kept in the checkpoint, through
  the same MLP shape, a logit of p(force closure);
* collision: per grasp (210 -> ... -> 1), a logit of p(collision-free).

The released FC head read the descriptor of pairs noised at t ~ U(0, 1) against the clean pair's
label, unstandardised (channel std 0.01-0.03): it output a constant (AUC 0.50, issue 25), so its
guidance did nothing. Checkpoints written before the new head load with their FC head dropped
and marked untrained (``heads_trained[0]`` False: no FC guidance), everything else as it was.

Each arm's query points come from its own gripper (``gripper_query_points``), so a heterogeneous
pair (Franka hand + Robotiq 2F-85) moves the Franka's box with the left pose and the Robotiq's
with the right one; the feature net and the heads are shared. Poses in metres, in the cloud's
frame (the model centres on the cloud mean itself).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from learning.cgdf.model import CGDF, Context, gripper_query_points
from learning.dagdiff.config import DAGDiffModelConfig
from learning.diffusion.schedule import FINAL_PHASE
from learning.networks.heads import mlp_head

# The FC head reads pairs at t <= this (std(1e-3) = 4 mm, 1.8 degrees): it is trained there, so a
# pair at a larger noise level is read as its current estimate, at this time.
FC_MAX_T = FINAL_PHASE
PAIR_FEATURES = (
    "centre distance",
    "cos approach angle",
    "|cos closing angle|",
    "left centre to cloud mean",
    "right centre to cloud mean",
    "cos angle of the centres about the mean",
    "cloud mean to the line of centres",
    "horizontal part of it",
    "midpoint to cloud mean",
    "midpoint height above the mean",
    "left approach towards the mean",
    "right approach towards the mean",
    "|left closing . line|",
    "|right closing . line|",
    "left approach . line",
    "right approach . -line",
    "left approach z",
    "right approach z",
    "|left closing z|",
    "|right closing z|",
    "left centre height",
    "right centre height",
    "|line z|",
    "cloud principal std 1",
    "cloud principal std 2",
    "cloud principal std 3",
    "cloud radius",
)


@dataclass
class PairContext(Context):
    """CGDF's context plus the cloud's shape: ``extent`` (B, 4), the principal standard
    deviations of the cloud (m, largest first) and its largest distance from the mean (m)."""

    extent: torch.Tensor

    def expand(self, repeats: int) -> PairContext:
        base = super().expand(repeats)
        return PairContext(base.latent, base.centre, self.extent.repeat_interleave(repeats, 0))


def cloud_extent(cloud: torch.Tensor) -> torch.Tensor:
    """(B, 4) principal standard deviations (largest first) and radius of (B, P, 3) clouds, m:
    invariant to rotations of the cloud."""
    q = cloud - cloud.mean(1, keepdim=True)
    covariance = q.transpose(1, 2) @ q / q.shape[1]
    principal = torch.linalg.eigvalsh(covariance).clamp(min=0).sqrt().flip(-1)
    return torch.cat([principal, q.norm(dim=-1).amax(1, keepdim=True)], -1)


def pair_features(
    context: PairContext, X_WG: torch.Tensor, grasp_centre_G: torch.Tensor
) -> torch.Tensor:
    """(B, K, F) geometric features of (B, K, 2, 4, 4) pairs (``PAIR_FEATURES``, F = 27).

    Lengths in m, the rest cosines. Every feature is invariant to translations of the scene and
    to rotations about W's z through the cloud mean (the training augmentation): gravity is -z_W,
    so heights and vertical components are kept. The cloud mean stands for the centre of mass.

    Args:
        context: the cloud's (``DAGDiff.encode``). X_WG: the pairs' poses, m.
        grasp_centre_G: (2, 3) each arm's closing-region centre in its G, m.
    """
    R, p = X_WG[..., :3, :3], X_WG[..., :3, 3]
    g = (R @ grasp_centre_G[:, :, None])[..., 0] + p  # (B, K, 2, 3) grasp centres p_WC
    r = g - context.centre[:, None, None]  # centres relative to the cloud mean
    approach, closing = R[..., 2], R[..., 0]
    line = g[..., 1, :] - g[..., 0, :]
    distance = line.norm(dim=-1)
    u = line / distance.clamp(min=1e-9)[..., None]
    r_norm = r.norm(dim=-1)
    r_unit = r / r_norm.clamp(min=1e-9)[..., None]
    # The mean's offset from the line of centres: gravity's moment arm about the grasp axis.
    offset = -r[..., 0, :] - (-r[..., 0, :] * u).sum(-1, keepdim=True) * u
    mid = 0.5 * (r[..., 0, :] + r[..., 1, :])

    def dot(a, b):
        return (a * b).sum(-1)

    B, K = X_WG.shape[:2]
    columns = [
        distance,
        dot(approach[..., 0, :], approach[..., 1, :]),
        dot(closing[..., 0, :], closing[..., 1, :]).abs(),
        r_norm[..., 0],
        r_norm[..., 1],
        dot(r_unit[..., 0, :], r_unit[..., 1, :]),
        offset.norm(dim=-1),
        offset[..., :2].norm(dim=-1),
        mid.norm(dim=-1),
        mid[..., 2],
        -dot(approach[..., 0, :], r_unit[..., 0, :]),
        -dot(approach[..., 1, :], r_unit[..., 1, :]),
        dot(closing[..., 0, :], u).abs(),
        dot(closing[..., 1, :], u).abs(),
        dot(approach[..., 0, :], u),
        -dot(approach[..., 1, :], u),
        approach[..., 0, 2],
        approach[..., 1, 2],
        closing[..., 0, 2].abs(),
        closing[..., 1, 2].abs(),
        r[..., 0, 2],
        r[..., 1, 2],
        u[..., 2].abs(),
    ]
    extent = context.extent[:, None, :].expand(B, K, -1)
    return torch.cat([torch.stack(columns, -1), extent], -1)


class RunningStandardiser(nn.Module):
    """(x - mean) / std with the mean and variance of every input seen in training mode.

    The statistics are buffers (saved in the checkpoint, applied as they are in eval mode). In
    training mode each batch first updates them: the plain average of the batches while fewer
    than 1 / ``momentum`` have been seen, then an exponential average with weight ``momentum``
    (a backbone trained jointly changes its descriptor slowly). They are detached: the head
    learns on standardised inputs, nothing learns through the statistics.
    """

    def __init__(self, width: int, momentum: float = 0.01, eps: float = 1e-8):
        super().__init__()
        self.momentum, self.eps = momentum, eps
        self.register_buffer("mean", torch.zeros(width))
        self.register_buffer("var", torch.ones(width))
        self.register_buffer("count", torch.zeros((), dtype=torch.long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.training:
            with torch.no_grad():
                flat = x.detach().reshape(-1, x.shape[-1]).to(self.mean)
                weight = max(1.0 / (int(self.count) + 1), self.momentum)
                self.mean.lerp_(flat.mean(0), weight)
                self.var.lerp_(flat.var(0, unbiased=False), weight)
                self.count += 1
        return (x - self.mean) / (self.var + self.eps).sqrt()


class ForceClosureHead(nn.Module):
    """logit p(force closure) of a pair from its standardised descriptor and geometric features
    (``pair_features``), concatenated, through the heads' MLP (``mlp_head``)."""

    def __init__(self, descriptor_width: int, widths: tuple[int, ...]):
        super().__init__()
        self.descriptor_scale = RunningStandardiser(descriptor_width)
        self.feature_scale = RunningStandardiser(len(PAIR_FEATURES))
        self.mlp = mlp_head(descriptor_width + len(PAIR_FEATURES), widths)

    def forward(self, descriptor: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        """(..., 1) logits of (..., D) descriptors and (..., F) features."""
        x = torch.cat([self.descriptor_scale(descriptor), self.feature_scale(features)], -1)
        return self.mlp(x)


class DAGDiff(CGDF):
    """Dual-arm grasp diffusion: CGDF's backbone with pair energy, FC and collision heads.

    Args:
        config: the sizes (``DAGDiffConfig.model``).
        query_points_G: ((Q, 3) left, (Q, 3) right) query points of each arm's gripper in its
            frame G, metres (``gripper_query_points``).

    Attributes:
        query_points_G: the left arm's points (CGDF's buffer); ``query_points_arms`` (2, Q, 3)
            both arms'.
        heads_trained: (2,) bool buffer, whether the force-closure and the collision head were
            trained (set by the training stages, read by the sampler).
        grasp_centre_G: (2, 3) buffer, each arm's closing-region centre in its G (m), where
            ``pair_features`` puts a grasp.
    """

    def __init__(
        self, config: DAGDiffModelConfig, query_points_G, grasp_centre_G=None, diffusion=None
    ):
        left, right = (torch.as_tensor(np.asarray(q), dtype=torch.float32) for q in query_points_G)
        super().__init__(config, left, diffusion)
        if right.shape != left.shape:
            raise ValueError(
                f"the right arm's query points have shape {tuple(right.shape)}, expected "
                f"{tuple(left.shape)} like the left arm's"
            )
        self.register_buffer("query_points_arms", torch.stack([left, right]))
        self.register_buffer("heads_trained", torch.zeros(2, dtype=torch.bool))
        centre = torch.zeros(2, 3) if grasp_centre_G is None else torch.as_tensor(grasp_centre_G)
        self.register_buffer("grasp_centre_G", centre.to(torch.float32).reshape(2, 3))
        # Set for a head stage (``learning.dagdiff.spec.build_model``): the backbone is frozen.
        self.backbone_frozen = False
        grasp_width = config.query_points * config.feature_out
        # Replaces CGDF's single-grasp energy head: the energy is the pair's.
        self.energy_head = mlp_head(2 * grasp_width, config.head_widths)
        # "sum": the single grasps' terms learn each grasp's marginal as CGDF's head does.
        self.single_energy_head = (
            mlp_head(grasp_width, config.head_widths) if config.pair_energy == "sum" else None
        )
        self.fc_head = ForceClosureHead(2 * grasp_width, config.head_widths)
        self.collision_head = mlp_head(grasp_width, config.head_widths)

    def encode(self, cloud: torch.Tensor) -> PairContext:
        """CGDF's context of (B, P, 3) clouds with their extent (``PairContext``)."""
        base = super().encode(cloud)
        return PairContext(base.latent, base.centre, cloud_extent(cloud))

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """Loads a state; one written before ``ForceClosureHead`` (no ``fc_head.feature_scale``
        keys) keeps this model's fresh FC head, marked untrained, and its grasp centres."""
        state = dict(state_dict)
        if "fc_head.feature_scale.mean" not in state:
            own = self.state_dict()
            state = {k: v for k, v in state.items() if not k.startswith("fc_head.")}
            state |= {k: v for k, v in own.items() if k.startswith("fc_head.")}
            state.setdefault("grasp_centre_G", own["grasp_centre_G"])
            if "heads_trained" in state:
                trained = state["heads_trained"].clone()
                trained[0] = False
                state["heads_trained"] = trained
        return super().load_state_dict(state, strict=strict, assign=assign)

    def train(self, mode: bool = True):
        # A frozen backbone's dropout stays off: its descriptor is a fixed function of the
        # pair (as the CGDF-Classifier's backbone).
        super().train(mode)
        if self.backbone_frozen:
            self.encoder.eval()
            self.features.eval()
        return self

    def set_grippers(self, grippers) -> None:
        """Samples for other (left, right) ``GripperSpec`` (generation with --gripper): their
        query points and closing-region centres (the FC head's pair features read them)."""
        left, right = (
            torch.as_tensor(gripper_query_points(g, self.config.query_points)).to(
                self.query_points_G
            )
            for g in grippers
        )
        self.query_points_G.copy_(left)
        self.query_points_arms.copy_(torch.stack([left, right]))
        centres = np.stack([g.closing_region_center_G for g in grippers])
        self.grasp_centre_G.copy_(torch.as_tensor(centres).to(self.grasp_centre_G))

    def grasp_descriptors(
        self, context, X_WG: torch.Tensor, times: list[torch.Tensor], arm: torch.Tensor | int
    ) -> list[torch.Tensor]:
        """(B, G, Q feature_out) descriptors of (B, G, 4, 4) grasps, one per entry of ``times``
        ((B, G) each; the query points read once for all of them, ``CGDF.query_outputs``).

        ``arm``: 0 or 1 for all grasps, or a (G,) / (B, G) integer tensor: whose gripper's query
        points each grasp moves.
        """
        B, G = X_WG.shape[:2]
        Q = self.config.query_points
        arm = torch.as_tensor(arm, device=X_WG.device)
        q = (
            self.query_points_arms[arm].expand(B, G, Q, 3)
            if arm.ndim
            else self.query_points_arms[arm]
        )
        # Float32 whatever the caller's autocast: a bfloat16 point is ~1 mm off at 0.3 m.
        with torch.autocast(X_WG.device.type, enabled=False):
            p_WQ = (X_WG[..., None, :3, :3] @ q[..., None])[..., 0] + X_WG[..., None, :3, 3]
        return self.query_outputs(context, p_WQ, times)

    def grasp_descriptor(
        self, context, X_WG: torch.Tensor, t: torch.Tensor, arm: torch.Tensor | int
    ) -> torch.Tensor:
        """(B, G, Q feature_out) descriptors of (B, G, 4, 4) grasps at times (B, G) of ``arm``
        (``grasp_descriptors``)."""
        return self.grasp_descriptors(context, X_WG, [t], arm)[0]

    def pair_descriptors(
        self, context, X_WG: torch.Tensor, times: list[torch.Tensor]
    ) -> list[torch.Tensor]:
        """(B, K, 2 Q feature_out) descriptors of (B, K, 2, 4, 4) pairs, one per entry of
        ``times`` ((B, K) each): the left grasp's then the right one's."""
        B, K = X_WG.shape[:2]
        arms = torch.arange(2, device=X_WG.device).repeat(K)
        grasp_times = [t.repeat_interleave(2, dim=1) for t in times]
        return [
            descriptor.reshape(B, K, -1)
            for descriptor in self.grasp_descriptors(
                context, X_WG.reshape(B, 2 * K, 4, 4), grasp_times, arms
            )
        ]

    def pair_descriptor(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K, 2 Q feature_out) descriptors of (B, K, 2, 4, 4) pairs at times (B, K)."""
        return self.pair_descriptors(context, X_WG, [t])[0]

    def pair_energy(self, descriptor: torch.Tensor) -> torch.Tensor:
        """(B, K) energies of (B, K, 2 Q F) pair descriptors (``config.pair_energy``)."""
        value = self.energy_head(descriptor)[..., 0]
        if self.single_energy_head is not None:
            grasps = descriptor.unflatten(-1, (2, -1))
            value = value + self.single_energy_head(grasps)[..., 0].sum(-1)
        return value

    def energy(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K) energies of (B, K, 2, 4, 4) pairs at times (B, K) (low: a good pair)."""
        return self.pair_energy(self.pair_descriptor(context, X_WG, t))

    def fc_inputs(self, context, X_WG: torch.Tensor, t: torch.Tensor):
        """(descriptor (B, K, 2 Q F) at min(t, ``FC_MAX_T``), features (B, K, 27)) of
        (B, K, 2, 4, 4) pairs at times (B, K): what the FC head reads."""
        descriptor = self.pair_descriptor(context, X_WG, t.clamp(max=FC_MAX_T))
        return descriptor, pair_features(context, X_WG, self.grasp_centre_G)

    def fc_logit(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K) logit of p(force closure) of (B, K, 2, 4, 4) pairs at times (B, K) (read at
        min(t, ``FC_MAX_T``): the head is a classifier of nearly clean pairs)."""
        return self.fc_head(*self.fc_inputs(context, X_WG, t))[..., 0]

    def collision_logit(
        self, context, X_WG: torch.Tensor, t: torch.Tensor, arm: torch.Tensor | int
    ) -> torch.Tensor:
        """(B, G) logit of p(collision-free) of (B, G, 4, 4) grasps of ``arm``
        (``grasp_descriptor``) at times (B, G)."""
        return self.collision_head(self.grasp_descriptor(context, X_WG, t, arm))[..., 0]

    def pair_collision_logit(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K) summed collision-free logits of both grasps of (B, K, 2, 4, 4) pairs: each
        arm's gradient is its own grasp's."""
        B, K = X_WG.shape[:2]
        arms = torch.arange(2, device=X_WG.device).repeat(K)
        logits = self.collision_logit(
            context, X_WG.reshape(B, 2 * K, 4, 4), t.repeat_interleave(2, dim=1), arms
        )
        return logits.reshape(B, K, 2).sum(-1)

    def potential(
        self,
        context,
        X_WG: torch.Tensor,
        t: torch.Tensor,
        *,
        energy_weight: float,
        fc_weight: float,
        collision_weight: float,
        collision_term: str = "hinge",
    ) -> torch.Tensor:
        """(B, K) w_E E - w_FC logit(p_fc) + w_C sum max(0, -logit(p_free)) of (B, K, 2, 4, 4)
        pairs at times (B, K), the last sum over the pair's two grasps (``collision_term``
        "hinge"; "logit": the released - w_C sum logit(p_free)).

        The hinge pushes a grasp only while the head calls it colliding (p_free < 1/2) and
        stops where the head calls it clear. The released term, -w_C logit(p_free), pushes
        every grasp, clear ones too: on clear data pairs it moved them by a median 21 mm and put
        10 of 64 into collision (``analysis/dagdiff_heads``); log p_free, whose gradient fades
        as the head grows sure, still moved them by a median 5-12 mm. One descriptor evaluation
        serves all terms where t <= ``FC_MAX_T`` (the pair's is its grasps' side by side);
        above it the FC head reads its own at ``FC_MAX_T``, from the same query points' static
        features (``pair_descriptors``: only the time's part and the layers after it again).
        """
        fc_t = t.clamp(max=FC_MAX_T)
        times = [t, fc_t] if fc_weight and not torch.equal(fc_t, t) else [t]
        descriptors = self.pair_descriptors(context, X_WG, times)
        descriptor, fc_descriptor = descriptors[0], descriptors[-1]
        value = torch.zeros(descriptor.shape[:2], dtype=X_WG.dtype, device=descriptor.device)
        if energy_weight:
            value = value + energy_weight * self.pair_energy(descriptor)
        if fc_weight:
            with torch.autocast(X_WG.device.type, enabled=False):
                features = pair_features(context, X_WG, self.grasp_centre_G)
            value = value - fc_weight * self.fc_head(fc_descriptor, features)[..., 0]
        if collision_weight:
            grasps = descriptor.unflatten(-1, (2, -1))
            logit = self.collision_head(grasps)[..., 0]
            term = torch.relu(-logit) if collision_term == "hinge" else -logit
            value = value + collision_weight * term.sum(-1)
        return value

    def backbone_parameters(self):
        """The parameters the head stages freeze: encoder, feature net and energy head."""
        for module in (self.encoder, self.features, self.energy_head, self.single_energy_head):
            if module is not None:
                yield from module.parameters()


def build_dagdiff(config, grippers) -> DAGDiff:
    """A fresh DAGDiff for (left, right) ``GripperSpec``, each arm's query points and grasp
    centre (its closing region's) its own."""
    count = config.model.query_points
    return DAGDiff(
        config.model,
        [gripper_query_points(g, count) for g in grippers],
        np.stack([g.closing_region_center_G for g in grippers]),
        diffusion=config.diffusion,
    )
