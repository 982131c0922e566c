"""DAGDiff: one energy over dual-arm grasp pairs, with force-closure and collision heads (ch. 5).

The model is CGDF's (``learning.cgdf.model``: the encoder, the time-conditioned feature net, the SDF
channel) with three heads on its query-point descriptors:

* pair energy E(X_left, X_right, t): both grasps' descriptors (2 x 30 x 7 = 420 released)
  through a bias-free Linear + LayerNorm + ELU MLP (420 -> 512 -> 256 -> 128 -> 64 -> 1);
* force closure: the same MLP shape on the same descriptor, a logit of p(force closure);
* collision: per grasp (210 -> ... -> 1), a logit of p(collision-free).

Each arm's query points come from its own gripper (``gripper_query_points``), so a heterogeneous
pair (Franka hand + Robotiq 2F-85) moves the Franka's box with the left pose and the Robotiq's
with the right one; the feature net and the heads are shared. Poses in metres, in the cloud's
frame (the model centres on the cloud mean itself).
"""

from __future__ import annotations

import numpy as np
import torch

from learning.cgdf.model import CGDF, gripper_query_points
from learning.dagdiff.config import DAGDiffModelConfig
from learning.networks.heads import mlp_head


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
    """

    def __init__(self, config: DAGDiffModelConfig, query_points_G):
        left, right = (torch.as_tensor(np.asarray(q), dtype=torch.float32) for q in query_points_G)
        super().__init__(config, left)
        if right.shape != left.shape:
            raise ValueError(
                f"the right arm's query points have shape {tuple(right.shape)}, expected "
                f"{tuple(left.shape)} like the left arm's"
            )
        self.register_buffer("query_points_arms", torch.stack([left, right]))
        self.register_buffer("heads_trained", torch.zeros(2, dtype=torch.bool))
        # Set for a head stage (``learning.dagdiff.spec.build_model``): the backbone is frozen.
        self.backbone_frozen = False
        grasp_width = config.query_points * config.feature_out
        # Replaces CGDF's single-grasp energy head: the energy is the pair's.
        self.energy_head = mlp_head(2 * grasp_width, config.head_widths)
        self.fc_head = mlp_head(2 * grasp_width, config.head_widths)
        self.collision_head = mlp_head(grasp_width, config.head_widths)

    def train(self, mode: bool = True):
        # A frozen backbone's dropout stays off: its descriptor is a fixed function of the
        # pair (as the CGDF-Classifier's backbone).
        super().train(mode)
        if self.backbone_frozen:
            self.encoder.eval()
            self.features.eval()
        return self

    def set_query_points(self, query_points_G) -> None:
        """Uses other grippers' ((Q, 3), (Q, 3)) query points (generation with --gripper)."""
        left, right = (
            torch.as_tensor(np.asarray(q)).to(self.query_points_G) for q in query_points_G
        )
        self.query_points_G.copy_(left)
        self.query_points_arms.copy_(torch.stack([left, right]))

    def grasp_descriptor(
        self, context, X_WG: torch.Tensor, t: torch.Tensor, arm: torch.Tensor | int
    ) -> torch.Tensor:
        """(B, G, Q feature_out) descriptors of (B, G, 4, 4) grasps at times (B, G).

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
        p_WQ = (X_WG[..., None, :3, :3] @ q[..., None])[..., 0] + X_WG[..., None, :3, 3]
        p_WQ = p_WQ.reshape(B, G * Q, 3)
        t_Q = t[..., None].expand(B, G, Q).reshape(B, -1)
        return self.point_outputs(context, p_WQ, t_Q).reshape(B, G, -1)

    def pair_descriptor(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K, 2 Q feature_out) descriptors of (B, K, 2, 4, 4) pairs at times (B, K): the
        left grasp's then the right one's."""
        B, K = X_WG.shape[:2]
        arms = torch.arange(2, device=X_WG.device).repeat(K)
        t2 = t.repeat_interleave(2, dim=1)
        return self.grasp_descriptor(context, X_WG.reshape(B, 2 * K, 4, 4), t2, arms).reshape(
            B, K, -1
        )

    def energy(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K) energies of (B, K, 2, 4, 4) pairs at times (B, K) (low: a good pair)."""
        return self.energy_head(self.pair_descriptor(context, X_WG, t))[..., 0]

    def fc_logit(self, context, X_WG: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """(B, K) logit of p(force closure) of (B, K, 2, 4, 4) pairs at times (B, K)."""
        return self.fc_head(self.pair_descriptor(context, X_WG, t))[..., 0]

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
    ) -> torch.Tensor:
        """(B, K) w_E E - w_FC logit(p_fc) - w_C logit(p_free) of (B, K, 2, 4, 4) pairs at
        times (B, K), from one descriptor evaluation (the pair's is its grasps' side by side);
        logit(p_free) is ``pair_collision_logit``'s sum over the two grasps."""
        descriptor = self.pair_descriptor(context, X_WG, t)
        value = torch.zeros(descriptor.shape[:2], dtype=descriptor.dtype, device=descriptor.device)
        if energy_weight:
            value = value + energy_weight * self.energy_head(descriptor)[..., 0]
        if fc_weight:
            value = value - fc_weight * self.fc_head(descriptor)[..., 0]
        if collision_weight:
            grasps = descriptor.unflatten(-1, (2, -1))
            value = value - collision_weight * self.collision_head(grasps)[..., 0].sum(-1)
        return value

    def backbone_parameters(self):
        """The parameters the head stages freeze: encoder, feature net and energy head."""
        for module in (self.encoder, self.features, self.energy_head):
            yield from module.parameters()


def build_dagdiff(config, grippers) -> DAGDiff:
    """A fresh DAGDiff for (left, right) ``GripperSpec``, each arm's query points its own."""
    count = config.model.query_points
    return DAGDiff(config.model, [gripper_query_points(g, count) for g in grippers])
